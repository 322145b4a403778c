"""The simulator stepping: base, receivers, interventions, lockstep with the RTK navigator."""

import asyncio
import math

import numpy as np
import pytest

from schemas import CMD_VEL, DGPS, NAV_STATE, ODOM, RTK, SIM_EVENT, SIM_TRUTH, CmdVel
from vinenav.autonomy.rtk_follower import Follower, plan_route
from vinenav.autonomy.rtk_route import navigate
from vinenav.geometry.frames import rpy_matrix, rtk_base_pose
from vinenav.hardware.robot import load_robot
from vinenav.mapping.fieldmap import FieldMapError, parse_field_map
from vinenav.mapping.geo import heading_to_yaw
from vinenav.runtime import MemoryBus, SteppedClock, serve
from vinenav.sim.core import SimOptions, Simulator, lane_index
from vinenav.sim.loop import run_sim
from vinenav.sim.spec import load_spec


def sim_for(name="rn", **kw):
    return Simulator(load_spec(name), SimOptions(**kw), render=False)


@pytest.mark.integration
def test_rates_of_what_the_sim_publishes():
    sim = sim_for()
    counts: dict[str, int] = {}
    for _ in range(150):  # 10 s
        for topic, _, msg in sim.tick(0.5, 0.0):
            counts[topic.pattern] = counts.get(topic.pattern, 0) + 1
    assert counts["odom"] == 500 and counts["gps/rtk"] == 100 and counts["gps/dgps"] == 100
    assert counts["base/status"] == 10 and counts["clock"] == 150 and counts["sim/truth"] == 150
    assert sim.now_ns == 10_000_000_000


@pytest.mark.integration
def test_base_limits_and_odometry():
    sim = sim_for()
    r = load_robot()
    speeds = []
    for _ in range(45):  # 3 s at a command beyond the limit
        sim.tick(3.0, 0.0)
        speeds.append(sim.base.state.v)
    assert max(speeds) <= r.max_speed_mps * 1.1
    assert speeds[0] <= r.max_accel_mps2 / 15 * 1.1  # accelerates, does not jump
    s = sim.base.state
    travelled = math.hypot(s.e - sim.field.to_enu(1.0, sim.field.lane_center_y(0))[0],
                           s.n - sim.field.to_enu(1.0, sim.field.lane_center_y(0))[1])
    assert s.odom_x == pytest.approx(travelled, rel=0.05)  # wheel odometry with slip


@pytest.mark.integration
@pytest.mark.parametrize("target_deg", [90, -90, 180])
def test_in_place_turns(target_deg):
    """Commanded vs achieved angle of an open-loop in-place turn at 0.5 rad/s."""
    sim = sim_for()
    yaw0 = sim.base.state.yaw
    e0, n0 = sim.base.state.e, sim.base.state.n
    w = math.copysign(0.5, target_deg)
    for _ in range(round(abs(math.radians(target_deg)) / 0.5 * 15)):
        sim.tick(0.0, w)
    for _ in range(15):
        sim.tick(0.0, 0.0)
    achieved = math.degrees((sim.base.state.yaw - yaw0 + math.pi) % (2 * math.pi) - math.pi)
    if target_deg == 180:
        achieved = achieved % 360
    assert achieved == pytest.approx(target_deg, rel=0.15)  # skid and the acceleration ramp lose some
    assert math.hypot(sim.base.state.e - e0, sim.base.state.n - n0) < 0.05  # on the spot


@pytest.mark.integration
def test_receivers():
    sim = sim_for("crt")
    rtk, dgps, truth = [], [], []
    for _ in range(15 * 120):  # two minutes standing still
        for topic, _, msg in sim.tick(0.0, 0.0):
            if topic is RTK:
                rtk.append(msg)
            elif topic is DGPS:
                dgps.append(msg)
            elif topic is SIM_TRUTH:
                truth.append(msg)
    enu = sim.field.enu
    s = sim.base.state
    lever = sim.robot.ins.position
    r_err = [math.hypot(*(rtk_base_pose(m, enu, lever)[0][:2] - [s.e, s.n])) for m in rtk]
    # what the receiver reports is the INS output point, off base_link by the lever arm (tilted)
    raw = np.mean([np.array(enu.to_enu(m.lat_deg, m.lon_deg, m.height_m)) for m in rtk], axis=0)
    expect = np.array([s.e, s.n, s.z]) + rpy_matrix(s.roll, s.pitch, s.yaw) @ lever
    assert np.linalg.norm(raw - expect) < 0.01 and np.linalg.norm(raw[:2] - [s.e, s.n]) > 0.15
    d_err = [math.hypot(*(np.array(enu.to_enu(m.lat_deg, m.lon_deg)[:2]) - [s.e, s.n])) for m in dgps]
    assert np.mean(r_err) < 0.03
    assert max(d_err) <= 5.0 + 1e-6 and np.mean(d_err) > 0.3
    steps = np.abs(np.diff(d_err))
    assert steps.max() < 0.5  # wanders slowly, does not jump
    assert abs(np.mean([m.roll_deg for m in rtk]) - math.degrees(s.roll)) < 0.1
    assert all(m.pos_type == "INS_RTKFIXED" for m in rtk)


@pytest.mark.integration
def test_interventions_collision_departure_stall_wrong_lane():
    sim = sim_for("rn", stall_s=5.0)
    # steer into the right vine line: lane departure first, then put back on the centre
    events = []
    for _ in range(15 * 20):
        out = sim.tick(0.6, -0.25)
        events += [m for t, _, m in out if t is SIM_EVENT]
        if events:
            break
    assert events and events[0].kind == "intervention" and events[0].detail.split(":")[0] in ("lane_departure", "collision")
    x, y = sim.field.to_field(sim.base.state.e, sim.base.state.n)
    assert abs(float(y) - sim.field.lane_center_y(0)) < 1e-6 and sim.base.state.v == 0.0
    # standing still for longer than stall_s
    events = [m for _ in range(15 * 6) for t, _, m in sim.tick(0.0, 0.0) if t is SIM_EVENT]
    assert any(e.detail.startswith("no_progress") for e in events)
    # a collision with a trunk: drive sideways into the vine line, out of the lane tracking zone
    sim2 = sim_for("rn")
    trunk = next(p for p in sim2.field.plants if p.line == 0 and p.alive and p.x > 1.0)
    sim2.base.place(*map(float, sim2.field.to_enu(trunk.x, sim2.field.lane_center_y(0))), sim2.field.yaw - math.pi / 2)
    events = [m for _ in range(15 * 5) for t, _, m in sim2.tick(0.4, 0.0) if t is SIM_EVENT]
    assert events and events[0].detail.startswith("collision")
    # wrong lane: heading for lane 3 but entering lane 1
    sim3 = sim_for("rn", start_x_m=-3.0)
    sim3.nav_lane = 2
    events = [m for _ in range(15 * 8) for t, _, m in sim3.tick(0.6, 0.0) if t is SIM_EVENT]
    assert events and events[0].detail.startswith("wrong_lane: entered lane 1 instead of lane 3")
    assert len(sim3.interventions) >= 1


@pytest.mark.integration
@pytest.mark.slow
def test_rtk_waypoint_run_through_every_lane_without_interventions():
    sim = sim_for("rn")
    fm = parse_field_map(sim.field.field_map())
    fol = Follower(plan_route(fm))
    v = w = 0.0
    offsets = []
    visited = set()
    while not fol.done and sim.now_ns < 1200e9:
        for topic, _, msg in sim.tick(v, w):
            if topic is RTK:
                p, _ = rtk_base_pose(msg, fm.enu, sim.robot.ins.position)
                v, w = fol.command(p[0], p[1], heading_to_yaw(msg.azimuth_deg))
                sim.nav_lane = lane_index(fol.leg.lane_id) if fol.leg else None
                if fol.leg and fol.leg.in_lane:
                    x, y = sim.field.to_field(sim.base.state.e, sim.base.state.n)
                    lane = sim.monitor.lane_at(float(x), float(y))
                    if lane is not None:
                        visited.add(lane)
                        offsets.append(float(y) - sim.field.lane_center_y(lane))
    assert fol.done
    assert sim.interventions == []
    assert np.mean(np.abs(offsets)) < 0.08
    assert visited == set(range(sim.spec.lanes))


def _run_lockstep(seconds: float):
    async def main():
        sim = sim_for("rn")
        path = "/tmp/_vinenav_test_rn.geojson"
        sim.field.write_field_map(path)
        simbus = MemoryBus()
        navbus = simbus.peer(SteppedClock())
        nav = asyncio.create_task(serve("rtk_nav", lambda b: navigate(b, path), navbus))
        await run_sim(simbus, sim, "lockstep", duration_s=seconds)
        nav.cancel()
        return simbus

    return asyncio.run(main())


@pytest.mark.integration
def test_lockstep_is_reproducible_and_every_tick_is_covered():
    a, b = _run_lockstep(8.0), _run_lockstep(8.0)
    ta = [(m.x_m, m.y_m, m.yaw_rad) for m in a.messages(SIM_TRUTH)]
    tb = [(m.x_m, m.y_m, m.yaw_rad) for m in b.messages(SIM_TRUTH)]
    assert len(ta) == 120 and ta == tb  # bit for bit
    assert ta[-1][0] != ta[0][0] or ta[-1][1] != ta[0][1]  # and it moved
    cmds = a.messages(CMD_VEL)
    assert max(c.ref_stamp_ns for c in cmds) >= 119 * 1e9 / 15 - 1
    assert a.messages(NAV_STATE)[0].lane_id == "L1"
    assert len(a.messages(ODOM)) == 400


@pytest.mark.integration
def test_realtime_mode_stops_without_fresh_commands():
    async def main():
        sim = sim_for("rn")
        bus = MemoryBus()
        pub = bus.publisher(CMD_VEL)

        async def drive():
            for _ in range(10):
                pub.publish(CmdVel(linear_mps=0.8))
                await asyncio.sleep(0.1)

        await asyncio.gather(run_sim(bus, sim, "realtime", duration_s=2.5), drive())
        return bus

    bus = asyncio.run(main())
    v = [m.linear_mps for m in bus.messages(SIM_TRUTH)]
    assert max(v) > 0.3  # it drove while commands came
    assert v[-1] == pytest.approx(0.0, abs=0.02)  # and stopped once they were older than 0.5 s


def test_field_map_errors_name_the_problem():
    with pytest.raises(FieldMapError, match="not a GeoJSON FeatureCollection"):
        parse_field_map({"type": "Feature"}, "f.geojson")
    bad = {"type": "FeatureCollection", "features": [{"geometry": {"type": "Point", "coordinates": [0, 0]}, "properties": {}}]}
    with pytest.raises(FieldMapError, match="feature 0: geometry must be a LineString"):
        parse_field_map(bad, "f.geojson")
    bad["features"][0]["geometry"] = {"type": "LineString", "coordinates": [[0, 0], [0, 95]]}
    with pytest.raises(FieldMapError, match=r"\(0.0, 95.0\) is not a longitude/latitude"):
        parse_field_map(bad, "f.geojson")
    bad["features"][0]["geometry"] = {"type": "LineString", "coordinates": [[0, 0], [0, 0.001]]}
    with pytest.raises(FieldMapError, match="properties 'id' and 'order' are required"):
        parse_field_map(bad, "f.geojson")


@pytest.mark.integration
def test_put_back_facing_the_way_nav_state_says_the_lane_is_driven():
    """A robot that has turned away from its lane (a bad lane entry) is put back facing the way
    ``nav/state`` says the lane is driven; without it, the way the robot was facing."""
    for forward, expected in ((True, 0.0), (None, math.pi)):
        sim = sim_for("rn")
        f = sim.field
        sim.base.place(*map(float, f.to_enu(30.0, f.lane_center_y(0))), f.yaw + math.pi)  # facing back along the lane
        sim.nav_lane, sim.nav_forward = 0, forward
        events = []
        for _ in range(15 * 20):
            events += [m for t, _, m in sim.tick(0.6, 0.25) if t is SIM_EVENT]
            if events:
                break
        assert events and events[0].kind == "intervention"
        turned = (sim.base.state.yaw - f.yaw + math.pi) % (2 * math.pi) - math.pi
        assert abs(abs(turned) - expected) < 1e-6, (forward, turned)
