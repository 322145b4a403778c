"""Fail-safe when a service dies: liveliness tokens go with their process, the planner stops the
base when a service it drives on is gone, the base (Husky driver) stops when the planner is
gone, a restarted planner picks its sequence up, the simulator's fault flags."""

from __future__ import annotations

import asyncio
import math
import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import vinenav_cmd

from schemas import CMD_VEL, NAV_STATE, PATH, CmdVel, DetectedPath, LaneState
from vinenav.runtime import MemoryBus, MonotonicClock, ZenohBus, open_session


@pytest.mark.integration
def test_a_killed_process_loses_its_token_at_once(zenoh_env):
    """kill -9: the session's link drops and every watcher sees the service gone."""
    proc = subprocess.Popen(vinenav_cmd("camera", "--cams", "front", "--size", "64x48", "--rate", "5"), env=zenoh_env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)

    async def scenario():
        bus = ZenohBus(open_session())
        try:
            w = bus.watch_services()
            t0 = time.monotonic()
            while "camera" not in w.alive and time.monotonic() - t0 < 20:
                await asyncio.sleep(0.01)
            assert "camera" in w.alive and not w.lost("camera")
            t_kill = time.monotonic()
            os.kill(proc.pid, signal.SIGKILL)
            while not w.lost("camera") and time.monotonic() - t_kill < 5:
                await asyncio.sleep(0.001)
            return time.monotonic() - t_kill, w.lost("camera")
        finally:
            bus.close()

    try:
        dt, lost = asyncio.run(scenario())
    finally:
        proc.kill()
        proc.wait(timeout=10)
    assert lost and dt < 0.2, dt


def _path(t: int) -> DetectedPath:
    return DetectedPath(stamp_ns=t, camera="front", ref_stamp_ns=t, found=True, confidence=0.9, heading_rad=0.0,
                        offset_m=0.0, u_px=[1.0], v_px=[1.0], score=[0.9], bev_x_m=[1.0, 5.0], bev_y_m=[0.0, 0.0])


def test_planner_stops_the_base_when_perception_dies_and_carries_on_when_it_is_back():
    from test_navigate import FM

    from vinenav.autonomy.planner import supervise
    from vinenav.autonomy.navigator import Navigator
    from vinenav.autonomy.supervisor import plan_sequence

    clock = MonotonicClock()
    bus = MemoryBus(clock)
    nav = Navigator(FM, plan_sequence(FM, "L1", 2))

    async def scenario():
        perc = bus.peer(clock)
        perc.declare_token("perception")
        pub = perc.publisher(PATH, cam="front")
        task = asyncio.ensure_future(supervise(bus, nav, require=("perception",)))
        marks = {}

        async def feed(seconds):
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                pub.publish(_path(clock.now_ns()))
                await asyncio.sleep(1 / 15)

        await feed(1.0)
        marks["killed"] = len(bus.messages(CMD_VEL))
        perc.close()  # perception dies: its token goes
        await asyncio.sleep(0.3)
        marks["back"] = len(bus.messages(CMD_VEL))
        perc2 = bus.peer(clock)
        perc2.declare_token("perception")
        pub = perc2.publisher(PATH, cam="front")
        await feed(1.0)
        task.cancel()
        return marks

    marks = asyncio.run(scenario())
    cmds = bus.messages(CMD_VEL)
    assert cmds[marks["killed"] - 1].linear_mps > 0.1  # driving before
    assert cmds[marks["killed"] + 2].linear_mps == 0.0 == cmds[marks["killed"] + 2].angular_radps  # stopped at once
    assert all(c.linear_mps == 0.0 for c in cmds[marks["killed"] + 2:marks["back"]])
    assert cmds[-1].linear_mps > 0.0  # carries on
    reasons = [s.reason for s in bus.messages(NAV_STATE)]
    assert any("perception gone" in r for r in reasons)


def test_a_restarted_planner_picks_the_sequence_up(tmp_path):
    from test_navigate import FM

    from vinenav.autonomy.navigator import Navigator
    from vinenav.autonomy.persistence import resume_state, save_state
    from vinenav.autonomy.supervisor import plan_sequence

    f = str(tmp_path / "state.json")
    plan = plan_sequence(FM, "L1", 3)
    nav = Navigator(FM, plan)
    assert resume_state(f, Navigator(FM, plan)) is None  # nothing saved yet
    from dataclasses import replace

    nav.mem = replace(nav.mem, state=LaneState.TRACK_BACK, lane=1)
    save_state(f, nav)
    again = Navigator(FM, plan)
    assert "carrying on" in resume_state(f, again)
    assert again.state == LaneState.TRACK_FRONT and again.mem.lane == 1
    nav.mem = replace(nav.mem, state=LaneState.TRANSIT, lane=1)
    save_state(f, nav)
    again = Navigator(FM, plan)
    assert "put me in L3" in resume_state(f, again) and again.state == LaneState.HELP
    assert resume_state(f, Navigator(FM, plan_sequence(FM, "L2", 2))) is None  # another sequence: start afresh


def test_husky_driver_stops_when_the_planner_is_gone(tmp_path):
    from services.base_driver.main import drive
    from vinenav.hardware.husky import BaseParams
    from vinenav.hardware.husky_emulator import HuskyEmulator

    link = tmp_path / "husky"
    clock = MonotonicClock()
    bus = MemoryBus(clock)
    with HuskyEmulator(link, timeout_s=5.0) as emu:
        async def scenario():
            planner = bus.peer(clock)
            planner.declare_token("planner")
            cmd = planner.publisher(CMD_VEL)
            task = asyncio.ensure_future(drive(bus, str(link), BaseParams(watchdog_s=0.5)))
            for _ in range(30):
                cmd.publish(CmdVel(linear_mps=0.4, angular_radps=0.0, valid=True))
                await asyncio.sleep(0.03)
            moving = list(emu.target)
            t_gone = time.monotonic()
            planner.close()
            while emu.target != [0.0, 0.0] and time.monotonic() - t_gone < 2:
                await asyncio.sleep(0.005)
            dt = time.monotonic() - t_gone
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
            return moving, dt

        moving, dt = asyncio.run(scenario())
    assert moving == [0.4, 0.4]
    assert dt < 0.2, dt  # well before the 0.5 s watchdog
    from schemas import BASE_STATUS, ODOM

    assert bus.messages(ODOM) and bus.messages(BASE_STATUS)[-1].connected  # drive() publishes the base's side


@pytest.mark.integration
def test_sim_fault_flags_say_what_is_wrong():
    from vinenav.sim.loop import parse_faults

    got = parse_faults(["frames-stop@15:2", "gnss-jump@20.5:10", "dgps-loss@end-25m:40"])
    assert [(f.kind, f.start_s, f.end_s, f.before_end_m) for f in got] == [
        ("frames-stop", 15.0, 17.0, None), ("gnss-jump", 20.5, 30.5, None), ("dgps-loss", math.inf, math.inf, 25.0)]
    for bad in ("frames-stop", "lightning@1:2", "depth-zero@x:1", "dgps-loss@5:0", "gnss-jump@end-x:3",
                "gnss-jump@end-0:3"):
        with pytest.raises(ValueError, match="KIND@START:SECONDS"):
            parse_faults([bad])
    r = subprocess.run([sys.executable, "-m", "vinenav", "sim", "run", "--fault", "nope@1:1"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "KIND@START:SECONDS" in r.stdout + r.stderr


def test_a_starved_perception_slows_the_robot():
    from test_navigate import FM

    from vinenav.autonomy.navigator import Navigator
    from vinenav.autonomy.supervisor import plan_sequence

    def cap_after(interval_s):
        nav = Navigator(FM, plan_sequence(FM, "L1", 2))
        for k in range(20):
            t = int(k * interval_s * 1e9)
            nav._obs("front", {"front": _path(t)}, t)
        return nav.rate_limit("front").mps

    assert cap_after(1 / 15) == pytest.approx(0.8)  # every frame: full speed
    assert cap_after(0.5) == pytest.approx(0.24, abs=0.01)  # 2 Hz: 30 %
    assert 0.24 < cap_after(0.25) < 0.8


def test_one_path_timer_per_camera_is_read_by_the_state_machine_and_the_tracker():
    """The navigator's cameras each have one record (``path_ages.PathAges``), handed to its lane
    tracker: the same paths give the state machine's age of the front camera and the tracker's
    line age, and their thresholds act on them: slow after 1 s without a path, help after 3 s."""
    from test_navigate import FM

    from vinenav.autonomy.navigator import Navigator
    from vinenav.autonomy.supervisor import plan_sequence

    nav = Navigator(FM, plan_sequence(FM, "L1", 2))
    assert nav.tracker.ages is nav.ages
    tick = round(1e9 / 15)
    seen = {}
    for k in range(15 * 5):
        t = k * tick
        paths = {"front": _path(t)} if k < 15 else {}  # a path for 1 s, then none
        v, _, state = nav.step(t, paths)
        seen[k] = (v, state.state, nav.inputs.front.age_s, nav.ages.line_age_s(t), nav.tracker.limited_by)
    v1, s1, age1, line1, _ = seen[14]
    assert s1 == LaneState.TRACK_FRONT and age1 == 0.0 and line1 == 0.0 and v1 > 0.3
    # 1.5 s without a path: the front's age and the line's are one record's; the state and the tracker slow
    v2, s2, age2, line2, bound = seen[14 + 22]
    assert age2 == pytest.approx(22 / 15, abs=1e-6) and line2 == pytest.approx(age2)
    assert s2 == LaneState.TRACK_FRONT and v2 <= 0.3 * 0.8 + 1e-6 and bound in ("path age", "state")
    # past 3 s on the same age the tracker stops and the state machine, the base standing, asks for help
    first = [k for k, got in seen.items() if got[1] == LaneState.HELP][0]
    assert all(seen[k][1] == LaneState.TRACK_FRONT for k in seen if seen[k][2] <= 3.0)
    assert seen[first][2] > 3.0 and seen[first - 1][0] == 0.0 and seen[first - 6][0] > 0.0
    assert "front camera: no path for 3 s" in nav.mem.reason


def test_soak_control_figures_count_missed_ticks_and_gaps():
    """`vinenav soak`'s control figures from arrival times: a tick is missed when no command
    follows within 100 ms; command gaps are counted against 200 ms and the 500 ms watchdog."""
    from vinenav.experiments.soak import control_figures

    period = 1 / 15
    ticks = [k * period for k in range(30)]
    cmds = [t + 0.01 for t in ticks]
    cmds[10] = ticks[10] + 0.05  # a slow answer, still in time
    del cmds[20:27]  # the planner stalls for 7 ticks: a 0.53 s gap, over the watchdog
    c = control_figures(ticks, cmds)
    assert c["ticks"] == 30 and c["commands"] == 23
    # ticks 20-25 wait longer than 100 ms for the command of tick 27; tick 26 only 77 ms
    assert c["missed"] == 6
    assert c["response_p50_ms"] == pytest.approx(10.0, abs=0.1) and c["response_max_ms"] > 400
    assert c["over_watchdog"] == 1 and c["over_bound"] == 1
    assert c["gap_max_ms"] == pytest.approx((27 - 19) * period * 1e3, abs=0.5)
    assert c["tick_gap_max_ms"] == pytest.approx(period * 1e3, abs=0.1)


def test_soak_frame_to_command_latency_from_the_frames_capture_stamp():
    """`vinenav soak`: each command's age since the capture of the frame it steered by, simulation
    time put on the local clock by the least delayed clock tick; p99 and max come out of the
    tail, and no command to measure says so."""
    from vinenav.experiments.soak import frame_to_cmd

    offset = 3600.0  # the machine's clock against simulation time
    ticks = [(offset + k / 15 + (0.0004 if k % 2 else 0.002), round(k / 15 * 1e9)) for k in range(100)]
    lat = [0.030] * 98 + [0.080, 0.250]
    refs = [(offset + k / 15 + lat[k], round(k / 15 * 1e9)) for k in range(100)]
    f = frame_to_cmd(refs, ticks)
    assert f["frame_to_cmd_n"] == 100 and f["frame_to_cmd_p50_ms"] == pytest.approx(29.6, abs=0.05)
    assert 29.6 < f["frame_to_cmd_p99_ms"] <= 249.6 and f["frame_to_cmd_max_ms"] == pytest.approx(249.6, abs=0.05)
    assert frame_to_cmd([], ticks) == {"frame_to_cmd_n": 0}
    # by the state each command came in: the tail where it is
    states = [(offset, "TRACK_FRONT front"), (offset + 97.5 / 15, "TRACK_BACK back,left")]
    by = frame_to_cmd(refs, ticks, states)["frame_to_cmd_by_state"]
    assert list(by) == ["TRACK_FRONT front", "TRACK_BACK back,left"]
    assert by["TRACK_FRONT front"]["n"] == 98 and by["TRACK_FRONT front"]["max_ms"] == pytest.approx(29.6, abs=0.05)
    assert by["TRACK_BACK back,left"]["n"] == 2 and by["TRACK_BACK back,left"]["over_p99"] == 1
