"""The BEV controller on known geometric cases, and lane tracking in the simulator."""

import math

import pytest

from vinenav.autonomy.control import (
    ControlParams,
    RateLimiter,
    errors,
    pd_feedback_linearized,
    speed_for,
    track,
)
from vinenav.experiments.tracking import track_lane, truth_path

P = ControlParams()


def test_errors_of_simple_geometry():
    # path straight ahead, 0.5 m to the left: the robot is 0.5 m right of it
    assert errors(0.0, 0.5) == pytest.approx((-0.5, 0.0))
    # path turned 10 deg left through the robot: robot heading -10 deg to it, the look-ahead point drifts right
    e_y, e_psi = errors(math.radians(10), 0.0, lookahead_m=1.0)
    assert e_psi == pytest.approx(-math.radians(10)) and e_y == pytest.approx(-math.sin(math.radians(10)))
    # a setpoint 0.3 m to the left: on the path counts as 0.3 m too far right
    assert errors(0.0, 0.0, d=0.3)[0] == pytest.approx(-0.3)


def test_robot_left_of_the_lane_steers_right_and_vice_versa():
    _, w_left = track(0.0, -0.4, 0.0, 1.0, P)  # path 0.4 m to the right: the robot is left of it
    _, w_right = track(0.0, 0.4, 0.0, 1.0, P)
    assert w_left < 0 < w_right
    assert w_left == pytest.approx(-w_right)


def test_heading_error_alone_turns_back_onto_the_path():
    _, w = track(math.radians(15), 0.0, 0.0, 1.0, P)  # path heads 15 deg left of the robot
    assert w > 0
    _, w0 = track(0.0, 0.0, 0.0, 1.0, P)
    assert w0 == pytest.approx(0.0)


def test_feedback_linearization_gives_the_pd_lateral_acceleration():
    v = 0.7
    for e_y, e_psi in ((0.2, 0.0), (-0.1, 0.2), (0.05, -0.3)):
        w = pd_feedback_linearized(e_y, e_psi, v, ControlParams(omega_max_radps=10))
        lat_acc = v * math.cos(e_psi) * w
        kp, kd = P.natural_freq**2, 2 * P.natural_freq
        assert lat_acc == pytest.approx(-kp * e_y - kd * v * math.sin(e_psi))


def test_speed_falls_with_curvature_and_low_confidence():
    assert speed_for(0.0, 1.0, P) == pytest.approx(P.v_max_mps)
    assert speed_for(0.2, 1.0, P) < P.v_max_mps
    assert speed_for(0.0, 0.4, P) < P.v_max_mps
    assert speed_for(0.0, 0.0, P) == pytest.approx(P.v_min_mps)


def test_rate_limiter_bounds_speed_and_acceleration():
    lim = RateLimiter(P)
    v, w = lim(5.0, 5.0, 0.1)
    assert v == pytest.approx(P.accel_mps2 * 0.1) and w == pytest.approx(P.alpha_radps2 * 0.1)
    for _ in range(100):
        v, w = lim(5.0, -5.0, 0.1)
    assert v == pytest.approx(P.v_max_mps) and w == pytest.approx(-P.omega_max_radps)


def test_truth_path_in_base_link():
    from vinenav.sim.field import Field
    from vinenav.sim.spec import load_spec

    f = Field(load_spec("crt"))
    e, n = f.to_enu(50.0, f.lane_center_y(2) - 0.3)  # 0.3 m right of the centre line
    psi, c = truth_path(f, 2, float(e), float(n), f.yaw + math.radians(5))
    assert psi == pytest.approx(-math.radians(5)) and c * math.cos(psi) == pytest.approx(0.3, abs=1e-6)


def test_controller_alone_tracks_the_true_lane():
    r = track_lane("vg3", "truth")
    s = r.summary(length_m=90)
    assert s["interventions"] == 0 and s["mean_pos_dev_m"] < 0.05 and s["mean_head_dev_deg"] < 1.5
    assert max(r.along) > 90  # to the end of the lane


def test_lateral_setpoint_keeps_a_constant_distance():
    r = track_lane("rn", "truth", params=ControlParams(offset_setpoint_m=0.4), max_s=60)
    late = [d for d, a in zip(r.pos_dev, r.along) if a > 15]
    assert sum(late) / len(late) == pytest.approx(0.4, abs=0.05)


@pytest.mark.integration
@pytest.mark.slow
def test_camera_only_tracking_over_zenoh(tmp_path, zenoh_env):
    """compose/track.yaml as a user runs it: sim (lockstep) -> perception -> planner -> cmd_vel."""
    import json
    import subprocess

    import yaml
    from conftest import ROOT, vinenav_cmd

    from schemas import CMD_VEL, PATH, SIM_EVENT, SIM_TRUTH, decode
    from vinenav.recording.mcapio import read_messages

    spec = tmp_path / "small.yaml"
    spec.write_text(yaml.safe_dump({"preset": "crt", "line_length_m": 40, "vine_lines": 3, "ditches": []}))
    out = tmp_path / "track"
    env = dict(zenoh_env, VINEYARD=str(spec), TRACK_OUT=str(out), TRACK_SECONDS="16", VINENAV_CACHE=str(tmp_path / "cache"))
    r = subprocess.run(vinenav_cmd("up", str(ROOT / "compose" / "track.yaml"), "--abort-on-exit"), env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    paths, cmds, truth, events = [], [], [], []
    for m in read_messages(out / "run.mcap"):
        if m.key == PATH.key(cam="front"):
            paths.append(decode(m.key, m.payload))
        elif m.key == CMD_VEL.key():
            cmds.append(decode(m.key, m.payload))
        elif m.key == SIM_TRUTH.key():
            truth.append(decode(m.key, m.payload))
        elif m.key == SIM_EVENT.key():
            events.append(decode(m.key, m.payload))
    assert len(paths) > 200 and sum(p.found for p in paths) > 0.95 * len(paths)
    # lockstep: every command answers a frame whose path it used
    found_at = {p.ref_stamp_ns for p in paths if p.found}
    assert sum(c.ref_stamp_ns in found_at for c in cmds) > 0.95 * len(cmds)
    travelled = truth[-1].x_m - truth[0].x_m
    assert travelled > 9.0, json.dumps([truth[0].x_m, truth[-1].x_m])  # 16 s, from standstill
    assert not [e for e in events if e.kind == "intervention"]


def test_line_filter_averages_noise_follows_motion_and_refuses_outliers():
    import numpy as np

    from vinenav.autonomy.control import LineFilter

    rng = np.random.default_rng(0)
    f = LineFilter()
    est, raw = [], []
    for _ in range(200):  # standing still 0.2 m right of a straight line, noisy back-camera paths
        f.predict(0.0, 0.0, 1 / 15)
        c = 0.2 + rng.normal(0, 0.08)
        f.update(0.0 + rng.normal(0, 0.01), c, 0.8, "back")
        est.append(f.line()[1])
        raw.append(c)
    assert abs(np.mean(est[50:]) - 0.2) < 0.02 and np.std(est[50:]) < 0.3 * np.std(raw[50:])
    # driving 1 m at 10 deg towards the line with no measurement: odometry carries the estimate
    f = LineFilter()
    f.update(math.radians(-10), 0.5, 1.0)  # path 0.5 m left, robot heading 10 deg left of it
    for _ in range(15):
        f.predict(1.0, 0.0, 1 / 15)
    ey = f.x[0]
    assert ey == pytest.approx(-0.5 * math.cos(math.radians(10)) + math.sin(math.radians(10)), abs=1e-3)
    # a path 2 m off the estimate is refused; a run of them means the estimate was wrong
    assert f.update(0.0, 2.5, 1.0) is False and f.rejected == 1
    for _ in range(f.reset_after):
        f.update(0.0, 2.5, 1.0)
    assert f.line()[1] == pytest.approx(2.5)
    # a run of wild paths that disagree among themselves (a camera blinded near a lane end) is
    # not a reason to give up the estimate
    for k in range(3 * f.reset_after):
        f.update(math.radians(20 if k % 2 else -5), 2.5 - (1.2 if k % 3 else 0.0), 0.5, "back")
    psi, c = f.line()
    assert abs(c - 2.5) < 0.1 and abs(math.degrees(psi)) < 3.0
    # nor is a long run of doubtful paths that agree among themselves (vg3: a front camera
    # looking into a gap of dead vines saw one wrong line at confidence 0.3-0.5)
    for _ in range(5 * f.reset_after):
        f.update(math.radians(7), 2.9, 0.4)
    psi, c = f.line()
    assert abs(c - 2.5) < 0.1 and abs(math.degrees(psi)) < 3.0


def test_planner_answers_each_tick_with_the_path_of_its_frame():
    """The planner service on the in-memory bus: lockstep, no Zenoh."""
    import asyncio

    from schemas import CLOCK, CMD_VEL, NAV_STATE, PATH, DetectedPath, SimClock
    from vinenav.autonomy.planner import plan
    from vinenav.runtime import MemoryBus, SteppedClock

    bus = MemoryBus(SteppedClock())
    feed = bus.peer(SteppedClock())

    async def scenario():
        task = asyncio.ensure_future(plan(bus))
        await asyncio.sleep(0.05)
        clk, path = feed.publisher(CLOCK), feed.publisher(PATH, cam="front")
        for k in range(3):
            t = k * 66_666_667
            bus.clock.set_ns(t)
            clk.publish(SimClock(stamp_ns=t, tick=k, lockstep=True))
            await asyncio.sleep(0.02)
            path.publish(DetectedPath(stamp_ns=t, camera="front", ref_stamp_ns=t, found=True, confidence=0.9,
                                      offset_m=-0.3))  # the lane 0.3 m to the right
            await asyncio.sleep(0.05)
        task.cancel()

    asyncio.run(scenario())
    cmds = bus.messages(CMD_VEL)
    assert [c.ref_stamp_ns for c in cmds] == [0, 66_666_667, 133_333_334]
    assert cmds[-1].angular_radps < 0 < cmds[-1].linear_mps  # steers right, toward the lane
    assert bus.messages(NAV_STATE)[0].active_cameras == ["front"]


def test_in_the_real_time_simulator_a_path_is_answered_when_it_comes_not_at_the_next_tick():
    """The simulator in real time (its clock without lockstep): the loop is paced as on the robot,
    by the controller's input; a path that comes between two clock ticks gets its command at once."""
    import asyncio
    import time

    from schemas import CLOCK, CMD_VEL, PATH, DetectedPath, SimClock
    from vinenav.autonomy.planner import plan
    from vinenav.runtime import MemoryBus, SteppedClock

    bus = MemoryBus(SteppedClock())
    feed = bus.peer(SteppedClock())
    sent, got = [], []

    async def scenario():
        task = asyncio.ensure_future(plan(bus))
        await asyncio.sleep(0.05)
        clk, path = feed.publisher(CLOCK), feed.publisher(PATH, cam="front")
        cmds = bus.subscribe(CMD_VEL)
        t = 0
        bus.clock.set_ns(t)
        clk.publish(SimClock(stamp_ns=t, tick=0, lockstep=False))
        await asyncio.sleep(0.02)
        for k in range(3):  # paths 0.1 s after their tick, the next tick 0.4 s away
            t = k * 66_666_667
            bus.clock.set_ns(t)
            sent.append(time.monotonic())
            path.publish(DetectedPath(stamp_ns=t, camera="front", ref_stamp_ns=t, found=True, confidence=0.9))
            c = await asyncio.wait_for(cmds.recv(), 0.3)
            got.append((time.monotonic(), c.ref_stamp_ns))
            await asyncio.sleep(0.4)
        task.cancel()

    asyncio.run(scenario())
    assert [r for _, r in got] == [0, 66_666_667, 133_333_334]
    assert all(g - s < 0.1 for s, (g, _) in zip(sent, got))
    assert len(bus.messages(CMD_VEL)) == 3  # one command a path, none between


def test_the_real_time_loop_is_paced_by_a_camera_whose_frames_flow():
    """Handed over to the back camera, the loop waits for the front camera's paths until the
    back camera's frames surely flow (``Navigator.ready``): a path that cannot come yet is not
    waited for (a command a period and a half late at every hand-over)."""
    from test_navigate import FM

    from vinenav.autonomy.navigator import Navigator
    from vinenav.autonomy.planner import Supervise
    from vinenav.autonomy.supervisor import Action, plan_sequence
    from vinenav.runtime import MemoryBus, SteppedClock

    import asyncio

    async def made():  # its subscriptions want a running loop
        return Supervise(MemoryBus(SteppedClock()), nav, False, 2.0, (), None)

    nav = Navigator(FM, plan_sequence(FM, "L1", 2))
    sup = asyncio.run(made())
    tick = round(1e9 / 15)
    nav.step(0, {})
    assert sup.paced_by(tick) == "front"  # on from the start
    now = 10 * tick
    nav.action = Action("track", "back")
    nav._set_active(("back", "left"), now)
    assert set(nav.active) == {"back", "left", "front"}  # the front camera stays on meanwhile
    assert [sup.paced_by(now + k * tick) for k in range(nav.p.handover_ticks + 1)] == \
        ["front"] * nav.p.handover_ticks + ["back"]


def test_track_lane_measures_perception_against_the_truth():
    """track-lane's perception figures: the slope of the perceived line's lateral position (at
    its points) on the true one, the residual about it, and the heading's slope and bias."""
    import numpy as np

    from vinenav.experiments.tracking import TrackResult

    rng = np.random.default_rng(1)
    r = TrackResult("rn", "perception (back)", "L3")
    for y_t, p_t in zip(rng.uniform(-0.4, 0.4, 300), rng.uniform(-0.05, 0.05, 300)):
        r.seen.append((0.6 * y_t + rng.normal(0, 0.02), y_t, 0.7 * p_t + math.radians(0.5), p_t))
    fit = r.perception_fit()
    assert fit["lateral_gain"] == pytest.approx(0.6, abs=0.02) and fit["lateral_resid_m"] == pytest.approx(0.02, abs=0.004)
    assert fit["heading_gain"] == pytest.approx(0.7, abs=0.01) and fit["heading_bias_deg"] == pytest.approx(0.5, abs=0.01)
    assert TrackResult("crt", "truth", "L1").perception_fit() == {}  # no perception, no figures


def test_back_camera_line_measured_where_it_is_seen_does_not_turn_heading_bias_into_offset():
    """A back camera that sees the lane turned by 1.5 deg: its line, right where the camera sees
    it (5 m behind), is correct; extended to the robot it is 0.13 m off. Measured at its points,
    with the camera's heading bias in the filter's state, the offset stays right: the offsets
    seen while driving, with the odometry, show the heading is not what the camera says."""
    import numpy as np

    from vinenav.autonomy.control import LineFilter

    bias, at_x = math.radians(1.5), -5.0
    psi_meas = bias  # the robot drives exactly along the line; the camera sees it turned by bias
    c_meas = -at_x * math.tan(bias)  # and right at its points: y(at_x) = c + at_x tan(psi) = 0
    extended, measured = LineFilter(), LineFilter()
    for _ in range(15 * 25):  # 25 s at 0.8 m/s, 15 Hz
        for f in (extended, measured):
            f.predict(0.8, 0.0, 1 / 15)
        extended.update(psi_meas, c_meas, 0.9, "back")
        measured.update(psi_meas, c_meas, 0.9, "back", at_x=at_x)
    assert abs(extended.x[0]) > 0.1  # the paper's extension: the bias becomes 0.13 m at the robot
    assert abs(measured.x[0]) < 0.03
    assert abs(measured.x[1]) < 0.3 * bias  # the heading comes from the offsets' trend, not the camera
    assert measured.heading_bias == pytest.approx(-bias, abs=0.3 * bias)
    # the front camera's line is still taken at the robot: same estimate with or without at_x
    a, b = LineFilter(), LineFilter()
    for f, kw in ((a, {}), (b, {"at_x": 4.0})):
        f.update(0.02, 0.3, 0.9, "front", **kw)
        f.predict(0.8, 0.01, 1 / 15)
        f.update(0.01, 0.28, 0.9, "front", **kw)
    assert np.allclose(a.x, b.x) and np.allclose(a.P, b.P) and a.heading_bias is None


def test_front_then_back_hands_over_twelve_metres_before_the_lane_end(tmp_path):
    """``track-lane --camera front+back`` (the paper's state 1 alone): the front camera until
    12 m before the lane's end, then the back camera to the end, and the deviation over that
    last stretch."""
    import numpy as np
    import yaml

    from vinenav.experiments.tracking import STATE1_M
    from vinenav.model.path import Path

    class StraightAhead:  # sees the lane straight and centred, where each camera looks
        judged = {"whole": 0, "part": 0, "held": 0}  # PathModel's count, logged by perception

        def detect_many(self, frames):  # perception's one call a tick (PathModel.detect_many)
            return [self.detect(rgb, depth, cam) for rgb, depth, cam, *_ in frames]

        def detect(self, rgb, depth, cam, calibrated=True):
            side = 1.0 if cam.t_bc[0] > 0 else -1.0
            xs = side * np.linspace(2.0, 8.0, 7)
            return Path(found=True, bev=np.column_stack([xs, np.zeros(7)]), confidence=0.9), None

    spec = tmp_path / "short.yaml"
    spec.write_text(yaml.safe_dump({"preset": "crt", "line_length_m": 30, "vine_lines": 3, "ditches": []}))
    r = track_lane(str(spec), "perception", model=StraightAhead(), size=(32, 24), camera="front+back")
    along = np.array(r.along)
    cams = np.array(r.cams)
    assert set(cams[along < 30 - STATE1_M - 1]) == {"front"} and set(cams[along > 30 - STATE1_M + 1]) == {"back"}
    assert along.max() >= 29.5  # driven to the end on the back camera (this blind model drifts off, is put back)
    ex = r.exit_figures(30.0)
    last = np.abs(np.array(r.pos_dev))[along > 30 - STATE1_M]
    assert ex["exit_mean_pos_dev_m"] == pytest.approx(last.mean(), abs=1e-4)
    assert ex["exit_max_pos_dev_m"] == pytest.approx(last.max(), abs=1e-4)
    with pytest.raises(ValueError, match="front, back or front\\+back"):
        track_lane(str(spec), "perception", model=StraightAhead(), camera="left")
