"""The whole vineyard: the navigator's inputs and camera hand-over, the planner service running
the lane state machine, deviations split as the papers do, and a lane switch in the simulator
on perception."""

import asyncio
import math

import numpy as np
import pytest

from schemas import ODOM, CmdVel, DetectedPath, GnssFix, LaneState, Odometry
from vinenav.autonomy.navigator import TICK_NS, Navigator, NavParams
from vinenav.autonomy.supervisor import plan_sequence
from vinenav.geometry.trajectory import deviation_table, downsample_1hz, split
from vinenav.mapping.fieldmap import parse_field_map
from vinenav.sim.field import Field
from vinenav.sim.spec import load_spec

FM = parse_field_map(Field(load_spec("crt")).field_map())


def _along(lane, s, left, backwards=False):
    d = lane.direction
    nrm = np.array([-d[1], d[0]])
    p = lane.start + d * s + nrm * left
    yaw = math.atan2(d[1], d[0]) + (math.pi if backwards else 0.0)
    return p[0], p[1], yaw


def test_deviation_split_by_12m_circles_with_known_values():
    l1, l2 = FM.lane("L1"), FM.lane("L2")
    pts = [_along(l1, 5.0, 0.10), _along(l1, 60.0, -0.05), _along(l1, 115.0, 0.20),  # L1 east: in, mid, out
           _along(l2, 115.0, 0.30, True), _along(l2, 60.0, 0.0, True),  # L2 west: the east end is its entry
           (l1.end[0] + 2.0, l1.end[1] + 1.5, 1.57)]  # the headland: no lane
    e, n, yaw = (np.array(c) for c in zip(*pts))
    yaw[1] += math.radians(2.0)  # 2 deg left of the lane direction
    s = split(FM, e, n, yaw)
    assert list(s.part) == ["entering", "tracking", "exiting", "entering", "tracking", ""]
    assert list(s.lane) == ["L1", "L1", "L1", "L2", "L2", ""]
    # left of the driving direction is positive: driving west, the lane's left is the robot's right
    np.testing.assert_allclose(s.position_m[:5], [0.10, -0.05, 0.20, -0.30, 0.0], atol=1e-9)
    assert math.degrees(s.heading_rad[1]) == pytest.approx(2.0)
    t = deviation_table(s)
    assert t["position_m"]["entering"] == {"mean": 0.2, "std": 0.1, "max": -0.3, "samples": 2}
    assert t["position_m"]["tracking"]["mean"] == pytest.approx(0.025)
    assert t["heading_deg"]["tracking"]["max"] == pytest.approx(2.0)


def test_downsample_to_1hz_keeps_the_first_sample_of_each_second():
    t = np.arange(0, 3.0, 1 / 15)
    assert list(downsample_1hz(t)) == [0, 15, 30]


def _odom(yaw, travel, t=0):
    return Odometry(stamp_ns=t, yaw_rad=yaw, left_travel_m=travel, right_travel_m=travel)


def test_navigator_integrates_odometry_across_the_yaw_wrap():
    nav = Navigator(FM, plan_sequence(FM, "L1", 2))
    for k, yaw in enumerate([3.0, 3.1, -3.1, -3.0]):  # +0.28 rad through +-pi
        nav.on_odom(_odom(yaw, 0.5 * k))
    assert nav.yaw == pytest.approx(0.1 + (2 * math.pi - 6.2) + 0.1)
    assert nav.dist == pytest.approx(1.5)


def _path(cam, t, found=True, offset=0.0, near=0.4):
    return DetectedPath(stamp_ns=t, camera=cam, ref_stamp_ns=t, found=found, confidence=0.9 if found else 0.0,
                        offset_m=offset, near_fraction=near, valid=True)


def _fix_at(nav, e, n):
    """A DGPS fix at ENU (e, n) of the crt field, given to the navigator."""
    lat, lon, _ = FM.enu.to_geodetic(e, n)
    nav.on_dgps(GnssFix(lat_deg=lat, lon_deg=lon, quality=1, valid=True))


def test_lane_end_hands_over_to_the_back_and_side_cameras_after_a_warm_up():
    plan = plan_sequence(FM, "L1", 2)
    nav = Navigator(FM, plan, NavParams(handover_ticks=3))
    lane = FM.lane("L1")
    e, n = lane.end - lane.direction * 4.0  # 4 m before the end of L1
    _fix_at(nav, e, n)
    assert nav.wanted(0) == ["front"]
    v, w, st = nav.step(0, {"front": _path("front", 0)})
    assert st.state == LaneState.TRACK_BACK and st.lane_id == "L1"
    assert set(st.active_cameras) == {"front", "back", "left"}  # front stays on while back and left warm up
    for k in (1, 2):
        assert nav.wanted(k * TICK_NS) == ["front"]  # not yet: their frames may not flow
        nav.step(k * TICK_NS, {"front": _path("front", k * TICK_NS)})
    t = 3 * TICK_NS
    assert sorted(nav.wanted(t)) == ["back", "front", "left"]
    _, _, st = nav.step(t, {c: _path(c, t) for c in ("front", "back", "left")})
    assert st.active_cameras == ["back", "left"]  # handed over: the front camera is off
    # the side camera's depth rises past the last vines: after rise_frames open frames, the turn
    for k in range(4, 4 + nav.p.rise_frames):
        t = k * TICK_NS
        v, w, st = nav.step(t, {c: _path(c, t, near=0.0) for c in ("back", "left")})
    assert st.state == LaneState.TURN_OUT and st.lane_id == "L2"  # heading for the next lane now
    v, w, st = nav.step(t + TICK_NS, {"left": _path("left", t + TICK_NS, near=0.0)})
    assert w > 0 and st.active_cameras == ["left"]  # turning left, in place, toward L2


def test_a_depth_rise_far_from_the_lane_end_is_not_the_turning_point():
    """A D435 that loses the vines' depth (sun, thin trunks) "rises" too: 10 m before the
    surveyed end it is not the turning point; the open frames must come within
    ``rise_max_dist_m`` of it."""
    plan = plan_sequence(FM, "L1", 2)
    nav = Navigator(FM, plan, NavParams(handover_ticks=1))
    lane = FM.lane("L1")
    e, n = lane.end - lane.direction * 10.0
    _fix_at(nav, e, n)
    for k in range(0, 4 + 3 * nav.p.rise_frames):
        t = k * TICK_NS
        _, _, st = nav.step(t, {c: _path(c, t, near=0.0) for c in ("front", "back", "left")})
    assert st.state == LaneState.TRACK_BACK and st.lane_id == "L1"


def test_planner_service_runs_the_state_machine_in_lockstep():
    """``supervise`` on the in-memory bus: it waits for this tick's odometry and path, answers
    every tick, and says its state and active cameras on nav/state."""
    from schemas import CLOCK, CMD_VEL, NAV_STATE, PATH, SimClock
    from vinenav.autonomy.planner import supervise
    from vinenav.runtime import MemoryBus, SteppedClock

    bus = MemoryBus(SteppedClock())
    feed = bus.peer(SteppedClock())
    nav = Navigator(FM, plan_sequence(FM, "L1", 2))

    async def scenario():
        task = asyncio.ensure_future(supervise(bus, nav, path_timeout_s=0.5))
        await asyncio.sleep(0.05)
        clk, path, odom = feed.publisher(CLOCK), feed.publisher(PATH, cam="front"), feed.publisher(ODOM)
        for k in range(4):
            t = k * TICK_NS
            bus.clock.set_ns(t)
            clk.publish(SimClock(stamp_ns=t, tick=k, lockstep=True, inputs_ns={ODOM.key(): t}))
            await asyncio.sleep(0.02)
            odom.publish(_odom(0.01 * k, 0.05 * k, t))
            path.publish(_path("front", t, offset=0.3))  # the lane 0.3 m to the left
            await asyncio.sleep(0.05)
        task.cancel()

    asyncio.run(scenario())
    cmds: list[CmdVel] = bus.messages(CMD_VEL)
    assert [c.ref_stamp_ns for c in cmds] == [k * TICK_NS for k in range(4)]
    assert cmds[-1].angular_radps > 0 < cmds[-1].linear_mps  # steers left, toward the lane
    st = bus.messages(NAV_STATE)[0]
    assert st.state == LaneState.TRACK_FRONT and st.lane_id == "L1" and st.active_cameras == ["front"]
    assert nav.dist == pytest.approx(0.15)


def test_lane_range_of_the_command_line():
    from vinenav.cliargs import lane_range as _lane_range

    assert _lane_range("1-4") == ("L1", 4)
    assert _lane_range("2-6", skip=1) == ("L2", 3)  # L2, L4, L6
    assert _lane_range("all") == (None, None)
    with pytest.raises(ValueError, match="--lanes"):
        _lane_range("4-2")
    with pytest.raises(ValueError, match="--lanes"):
        _lane_range("one-two")


SMALL = {"preset": "crt", "vine_lines": 5, "line_length_m": 30.0, "ditches": []}


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.timeout(400)
def test_a_lane_switch_in_the_simulator_on_perception(tmp_path):
    """Short lanes of crt, from lane 1 to lane 3 skipping lane 2 (as a sprayer does), cameras
    only: the state machine goes through every state, counts the lane it passes, no
    intervention, close to the lane centre on the way out and in."""
    import yaml

    from vinenav.experiments.trials import drive_inprocess
    from vinenav.model.infer import DEFAULT_WEIGHTS, PathModel

    spec = tmp_path / "small.yaml"
    spec.write_text(yaml.safe_dump(SMALL))
    # the packaged weights with their calibration (floor 0.93): the transit drives on to the
    # lane's centre line before turning in, and L3's entrance is accepted (turned in at the
    # band's edge, 0.2 m off the line, its paths stayed under the floor and the robot asked)
    model = PathModel(str(DEFAULT_WEIGHTS), "onnx")
    assert model.calibration is not None and model.calibration.floor > 0.5
    res = drive_inprocess(str(spec), "L1", 2, skip=1, max_s=250.0, size=(320, 240), model=model)
    assert res.lanes == ("L1", "L3")
    states = [s for _, s, _, _ in res.transitions]
    assert states == ["TRACK_BACK", "TURN_OUT", "TRANSIT", "TURN_IN", "TRACK_FRONT", "TRACK_BACK", "DONE"], \
        res.transitions
    assert res.interventions == [] and res.help_requests == []
    fm = parse_field_map(Field(load_spec(spec)).field_map())
    lanes = split(fm, res.e, res.n, res.yaw).lane
    assert [k for i, k in enumerate(lanes) if k and (i == 0 or lanes[i - 1] != k)] == ["L1", "L3"]  # never in L2
    dev = res.deviations(fm)["position_m"]
    assert dev["exiting"]["samples"] > 5 and dev["entering"]["samples"] > 5
    assert dev["exiting"]["mean"] < 0.2 and dev["entering"]["mean"] < 0.1


def test_a_failed_trial_still_reports_and_says_what_could_not_be_measured():
    """A trial that stood still and never left its first lane: no crash, every gap named."""
    from vinenav.experiments.metrics import format_table, not_measured
    from vinenav.experiments.trials import TrialResult, format_trial

    r = TrialResult("stuck", "crt", ("L1", "L2"), 1)
    lane = FM.lane("L1")
    for k in range(30):  # 30 s standing 40 m into L1
        e, n, yaw = _along(lane, 40.0, 0.0)
        r.t.append(float(k))
        r.e.append(e)
        r.n.append(n)
        r.yaw.append(yaw)
    s = r.summary(FM)
    s["heading_deg"]["tracking"] = {"mean": None, "std": None, "max": None, "samples": 0}  # gps heading: standing
    text = format_trial(s)
    assert "NOT completed (no nav/state recorded)" in text and "heading not measured (standing still)" in text
    assert "exiting   - (not measured: no sample within 12 m of the end" in text
    table = format_table([s])
    why = not_measured(s)
    assert len(why) == 3 and all(f"  - stuck: {w}" in table for w in why)
    empty = TrialResult("nothing", "crt", ("L1",), 1).summary(FM)  # no samples at all
    assert len(not_measured(empty)) == 3 and "Row tracking not measured" in format_table([empty])


def test_the_in_process_stack_stops_a_task_that_swallowed_its_cancellation():
    """Python 3.11's ``wait_for`` loses a cancellation that comes as its message arrives; the
    simulator's wait for the last command then ran on alone and the trial never ended."""
    import asyncio

    from vinenav.launcher.inprocess import _stop

    async def stubborn(log):
        try:
            await asyncio.sleep(10)
        except asyncio.CancelledError:  # swallowed, as the lost one is: it waits on
            log.append("cancelled once")
        await asyncio.sleep(10)
        log.append("ran on")

    async def main():
        log = []
        t = asyncio.create_task(stubborn(log))
        await asyncio.sleep(0)
        await asyncio.wait_for(_stop(t), 5.0)
        return log, t

    log, t = asyncio.run(main())
    assert log == ["cancelled once"] and t.cancelled()


def test_a_trial_counts_the_accepted_paths_that_were_wrong_against_the_truth():
    """``TrialResult.judged``: each accepted front or back path against the nearest lane's centre
    line at the true pose of its frame; over 5 deg or 0.25 m off is wrong."""
    import math

    import numpy as np

    from vinenav.experiments.trials import TrialResult, lanes_from
    from vinenav.mapping.fieldmap import FieldMap, Lane
    from vinenav.model.quality import judge

    # two lanes along +45 deg, 2.5 m apart; the robot on the first's centre line, turned 10 deg left of it
    d = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4)])
    left = np.array([-d[1], d[0]])
    fm = FieldMap(None, [Lane("L1", 0, np.zeros(2), 50 * d), Lane("L2", 1, 2.5 * left, 2.5 * left + 50 * d)])
    at = 10 * d + 0.2 * left  # 0.2 m left of L1's centre line
    yaw = math.pi / 4 + math.radians(10)
    # in base_link the lane runs at -10 deg; its centre line crosses x = 0 0.2 m to the right, over cos 10 deg
    truth = (-math.radians(10), -0.2 / math.cos(math.radians(10)))
    _, _, dh, do = judge(*truth, lanes_from(*at, yaw, fm))
    assert dh == pytest.approx(0, abs=1e-9) and do == pytest.approx(0, abs=1e-9)
    # the next lane, seen right, is right too; 6 deg or 0.3 m off it is not
    nxt = (truth[0], truth[1] + 2.5 / math.cos(math.radians(10)))
    assert judge(*nxt, lanes_from(*at, yaw, fm))[2:] == pytest.approx((0, 0), abs=1e-9)
    r = TrialResult("t", "v", ("L1",), 1, t=[0.0, 1.0], e=[at[0]] * 2, n=[at[1]] * 2, yaw=[yaw] * 2)
    r.accepted = [(0.5, "front", *truth), (0.6, "back", *nxt), (0.7, "front", truth[0] + math.radians(6), truth[1]),
                  (0.8, "front", truth[0], truth[1] + 0.3)]
    got = r.judged(fm)
    assert got["paths_accepted"] == 4 and got["paths_wrong"] == 2
    assert [w["t_s"] for w in got["paths_wrong_at"]] == [0.7, 0.8]


def test_past_the_lane_end_without_back_paths_the_navigator_creeps_on_and_the_rise_still_turns_it():
    """0.5 m past L1's surveyed end by the fix, the back camera's paths refused for over 3 s: the
    robot goes on straight at the slow speed (not a stop), the turn-side camera still on, and
    that camera's depth rise is the turning point."""
    plan = plan_sequence(FM, "L1", 2)
    nav = Navigator(FM, plan, NavParams(handover_ticks=1))
    lane = FM.lane("L1")
    e, n = lane.end + lane.direction * 0.5
    _fix_at(nav, e, n)
    ticks = int(4.0 * 1e9 / TICK_NS)
    for k in range(ticks):
        t = k * TICK_NS
        v, w, st = nav.step(t, {"front": _path("front", t), "back": _path("back", t, found=False),
                                "left": _path("left", t)})
    assert st.state == LaneState.TRACK_BACK and "creeping" in st.reason
    assert v > 0 and "left" in st.active_cameras
    for k in range(ticks, ticks + nav.p.rise_frames + 2):
        t = k * TICK_NS
        v, w, st = nav.step(t, {"back": _path("back", t, found=False), "left": _path("left", t, near=0.0)})
    assert st.state == LaneState.TURN_OUT
