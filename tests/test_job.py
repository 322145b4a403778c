"""The base station's job (``autonomy/job.py``, the planner's ``Supervise``): paused and resumed,
a new sequence started, a help request sent with its frame and answered by a person's resume or
by teleop, with no service restarted."""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest
from test_failsafe import _path
from test_navigate import FM

from schemas import CMD_VEL, HELP, JOB, NAV_STATE, PATH, RGBD, RGBD_TOPIC, TELEOP, CmdVel, Image, Intrinsics, JobCommand
from vinenav.autonomy import job
from vinenav.autonomy.navigator import Navigator
from vinenav.autonomy.supervisor import plan_sequence
from vinenav.runtime import MemoryBus, MonotonicClock


def _nav(lanes="1-2", skip=0):
    from vinenav import cliargs

    first, count = cliargs.lane_range(lanes, skip)
    return Navigator(FM, plan_sequence(FM, first, count, skip))


def test_pause_abort_resume_and_start_as_the_job_takes_them():
    j, nav = job.Job(), _nav()
    nav2, what = job.apply(j, JobCommand(action="pause", source="bs"), nav, _nav, 0)
    assert nav2 is nav and j.holding() == "paused by bs (vinenav job resume)" and what == "paused by bs"
    job.apply(j, JobCommand(action="resume", source="bs"), nav, _nav, 0)
    assert j.holding() == ""
    job.apply(j, JobCommand(action="abort", source="bs"), nav, _nav, 0)
    assert "aborted by bs" in j.holding()
    started, what = job.apply(j, JobCommand(action="start", lanes="3-5", skip=1, source="bs"), nav, _nav, 0)
    assert started is not nav and started.plan.lanes == ("L3", "L5") and j.holding() == "" and j.started == 1
    same, what = job.apply(j, JobCommand(action="start", lanes="40-41", source="bs"), started, _nav, 0)
    assert same is started and "refused" in what  # no such lanes: the job goes on as it was
    assert "refused" in job.apply(j, JobCommand(action="start"), nav, None, 0)[1]  # a planner without --field


def test_teleop_is_capped_and_taken_only_while_it_comes():
    assert job.teleop(CmdVel(linear_mps=2.0, angular_radps=-3.0), 0.1) == (0.5, -0.6)
    assert job.teleop(CmdVel(linear_mps=0.2), 0.5) is None  # stale
    assert job.teleop(CmdVel(linear_mps=0.2, valid=False), 0.0) is None
    assert job.teleop(None, 0.0) is None


def _frame(t: int) -> RGBD:
    rgb = np.full((48, 64, 3), 90, np.uint8)
    return RGBD(stamp_ns=t, camera="front", rgb=Image.from_array(rgb, "rgb8"),
                depth=Image.from_array(np.zeros((48, 64), np.uint16), "16UC1"),
                intrinsics=Intrinsics(width=64, height=48, fx=60.0, fy=60.0, cx=32.0, cy=24.0))


@pytest.mark.integration
def test_the_planner_pauses_asks_for_help_with_its_frame_and_carries_on_when_a_person_answers():
    from vinenav.autonomy.planner import supervise

    clock = MonotonicClock()
    bus = MemoryBus(clock)
    nav = _nav()
    nav.auto_resume = False  # planner --help-resume person

    async def scenario():
        base = bus.peer(clock)
        paths, frames = base.publisher(PATH, cam="front"), base.publisher(RGBD_TOPIC, cam="front")
        jobs, tele = base.publisher(JOB), base.publisher(TELEOP)
        helps = base.subscribe(HELP, depth=8)
        task = asyncio.ensure_future(supervise(bus, nav, new_nav=_nav))
        marks = {}

        async def feed(seconds, found=True, teleop=None):
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                if found:
                    paths.publish(_path(clock.now_ns()))
                frames.publish(_frame(clock.now_ns()))
                if teleop:
                    tele.publish(CmdVel(linear_mps=teleop))
                await asyncio.sleep(1 / 15)

        await feed(1.0)
        jobs.publish(JobCommand(action="pause", source="basestation"))
        marks["paused"] = len(bus.messages(CMD_VEL))
        await feed(0.7)
        jobs.publish(JobCommand(action="resume", source="basestation"))
        marks["resumed"] = len(bus.messages(CMD_VEL))
        await feed(0.7)
        await feed(4.3, found=False)  # no path for 3 s: it stops and asks
        marks["help"] = len(bus.messages(CMD_VEL))
        await feed(1.0)  # the lane is back, but only a person ends this request
        marks["still"] = len(bus.messages(CMD_VEL))
        await feed(0.6, found=False, teleop=2.0)  # the base station drives it
        marks["teleop"] = len(bus.messages(CMD_VEL))
        jobs.publish(JobCommand(action="resume", source="basestation"))
        await feed(1.0)
        jobs.publish(JobCommand(action="start", lanes="3-4", source="basestation"))
        await feed(0.5)
        task.cancel()
        return marks, helps.drain()

    marks, helps = asyncio.run(scenario())
    v = [c.linear_mps for c in bus.messages(CMD_VEL)]
    reasons = [(s.state.name, s.lane_id, s.reason) for s in bus.messages(NAV_STATE)]
    assert v[marks["paused"] - 1] > 0.1 and all(x == 0.0 for x in v[marks["paused"] + 2:marks["resumed"]])
    assert any("paused by basestation" in r for _, _, r in reasons)
    assert v[marks["help"] - 1] == 0.0 and all(x == 0.0 for x in v[marks["help"]:marks["still"]])  # it waits
    assert len(helps) == 1 and helps[0].reason and bytes(helps[0].jpeg)[:2] == b"\xff\xd8"  # the frame, as JPEG
    assert 0.0 < max(v[marks["still"]:marks["teleop"]]) <= 0.5  # teleop, capped
    states = [s for s, _, _ in reasons]
    last_help = max(i for i, s in enumerate(states) if s == "HELP")
    assert "TRACK_FRONT" in states[last_help:] and max(v[marks["teleop"] + 3:]) > 0.1  # resumed: it drives on
    assert reasons[-1][1] == "L3"  # the new job's first lane
