"""The stop below the planner (``runtime/estop.py``): latched per source, released only by the
same source; the dead-man; every base holds the wheels at zero while a stop holds, whatever
``cmd_vel`` says; the planner shows it in ``nav/state`` and starts again from zero."""

from __future__ import annotations

import asyncio
import time

import pytest

from schemas import CLOCK, CMD_VEL, ESTOP, HEARTBEAT, NAV_STATE, SIM_EVENT, SIM_TRUTH, CmdVel, EStop, Heartbeat
from vinenav.runtime import MemoryBus, MonotonicClock, SteppedClock
from vinenav.runtime.estop import DEADMAN, StopGuard, StopLatch


def test_a_stop_holds_until_the_same_source_releases_it():
    latch = StopLatch()
    assert latch.apply(EStop(engaged=True, source="basestation", reason="person in lane"))
    assert not latch.apply(EStop(engaged=True, source="basestation"))  # the same stop again: no change
    assert latch.apply(EStop(engaged=True, source="operator"))
    assert not latch.apply(EStop(engaged=False, source="joystick"))  # holds nothing: changes nothing
    assert latch.apply(EStop(engaged=False, source="basestation"))
    assert latch.stopped and latch.sources() == ["operator"]  # the other source's stop still holds
    assert not latch.apply(EStop(engaged=False, source="operator", valid=False))  # a release must be meant
    assert latch.stopped
    assert latch.apply(EStop(engaged=False, source="operator"))
    assert not latch.stopped and latch.why() == ""
    latch.apply(EStop(engaged=True))
    assert latch.sources() == ["unnamed"] and latch.why() == "unnamed"


def test_the_dead_man_stops_without_heartbeats_and_only_a_person_releases_it():
    async def main():
        clock = SteppedClock()
        bus = MemoryBus(clock)
        station = bus.peer(clock)
        beats, stops = station.publisher(HEARTBEAT), station.publisher(ESTOP)
        heard = station.subscribe(ESTOP, depth=32)
        guard = StopGuard(bus, deadman_s=2.0, name="test")
        log = []
        for k in range(80):  # 0.1 s steps: heartbeats 0-1 s and 5-8 s; the release at 6 s
            clock.set_ns(k * 100_000_000)
            if k <= 10 or k >= 50:
                beats.publish(Heartbeat(source="basestation"))
            if k == 60:
                stops.publish(EStop(engaged=False, source=DEADMAN))
            await asyncio.sleep(0)
            log.append(bool(guard.check()))
        return log, heard.drain()

    log, published = asyncio.run(main())
    first = log.index(True)
    assert 30 <= first <= 32  # 2 s after the last heartbeat (1 s)
    assert all(log[first:60])  # heartbeats again from 5 s: still stopped
    assert not any(log[60:])  # released by a person
    assert [(m.engaged, m.source) for m in published][:1] == [(True, DEADMAN)]  # the stop is said on estop
    assert "heartbeat lost" in published[0].reason
    with pytest.raises(ValueError, match="--deadman 0"):
        StopGuard(MemoryBus(), deadman_s=0.0)


def test_the_planner_shows_the_stop_and_starts_again_from_zero():
    """The control loop: zero commands while a stop holds, ``nav/state`` names the source and the
    reason, the controller's limiter is reset; after the release its commands are taken again."""
    from schemas import NavState, SimClock
    from vinenav.autonomy.control import ControlParams, RateLimiter
    from vinenav.runtime.control import Output, run_controller

    class Ctl:
        def __init__(self):
            self.lim = RateLimiter(ControlParams())
            self.holds = 0
            self.n = 0

        async def pace(self):
            pass

        def hold(self):
            self.holds += 1
            self.lim.reset()

        async def step(self, tick):
            self.n += 1
            v, w = self.lim(0.8, 0.0, 0.1)
            return Output(v, w, tick.now_ns, NavState(reason="tracking"), key=("tracking",), now_ns=tick.now_ns,
                          done="end" if self.n == 60 else None)

    async def main():
        clock = SteppedClock()
        bus = MemoryBus(clock)
        cmds, states = bus.subscribe(CMD_VEL, depth=64), bus.subscribe(NAV_STATE, depth=64)
        clk, stop = bus.publisher(CLOCK), bus.publisher(ESTOP)
        ctl = Ctl()
        task = asyncio.create_task(run_controller(bus, ctl, NAV_STATE))
        await asyncio.sleep(0)
        v, shown = [], []
        for k in range(60):
            clock.set_ns(k * 100_000_000)
            if k == 20:
                stop.publish(EStop(engaged=True, source="basestation", reason="person in lane"))
            if k == 40:
                stop.publish(EStop(engaged=False, source="basestation"))
            clk.publish(SimClock(stamp_ns=clock.now_ns(), tick=k, lockstep=True))
            v.append((await cmds.recv()).linear_mps)
            shown += states.drain()
        await task
        return v, shown, ctl.holds

    v, shown, holds = asyncio.run(main())
    assert v[19] > 0.5  # up to speed before the stop
    assert v[20:40] == [0.0] * 20 and holds == 20
    stopped = [s for s in shown if s.estop]
    assert stopped and stopped[0].estop == ["basestation"] and "person in lane" in stopped[0].reason
    assert shown[-1].estop == [] and shown[-1].reason == "tracking"
    assert 0.0 < v[40] < 0.1 and all(b >= a for a, b in zip(v[40:50], v[41:51]))  # from zero, within its limits


@pytest.mark.integration
def test_the_simulated_base_holds_at_zero_while_commands_go_on():
    from vinenav.sim.loop import run_sim
    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.spec import load_spec

    async def main():
        sim = Simulator(load_spec("rn"), SimOptions(width=64, height=48), render=False)
        bus = MemoryBus()
        cmd, stop = bus.publisher(CMD_VEL), bus.publisher(ESTOP)
        t = {}

        async def drive():
            t0 = time.monotonic()
            while (el := time.monotonic() - t0) < 4.0:
                if el > 1.5 and "stop" not in t:
                    stop.publish(EStop(engaged=True, source="basestation"))
                    t["stop"] = sim.now_ns / 1e9
                if el > 2.8 and "release" not in t:
                    stop.publish(EStop(engaged=False, source="basestation"))
                    t["release"] = sim.now_ns / 1e9
                cmd.publish(CmdVel(linear_mps=0.8))
                await asyncio.sleep(0.05)

        try:
            await asyncio.gather(run_sim(bus, sim, "realtime", duration_s=4.0), drive())
        finally:
            sim.close()
        return bus, t

    bus, t = asyncio.run(main())
    truth = [(m.stamp_ns / 1e9, m.linear_mps) for m in bus.messages(SIM_TRUTH)]
    before = [v for s, v in truth if t["stop"] - 0.3 < s < t["stop"]]
    held = [v for s, v in truth if t["stop"] + 0.4 < s < t["release"]]
    after = [v for s, v in truth if s > t["release"] + 0.6]
    assert min(before) > 0.5 and max(held) < 0.01 and max(after) > 0.3
    notes = [m.detail for m in bus.messages(SIM_EVENT)]
    assert any(n.startswith("e-stop: base stopped (basestation") for n in notes) and "e-stop released" in notes


@pytest.mark.integration
def test_the_husky_driver_commands_zero_within_100_ms_of_a_stop(tmp_path):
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
            cmd, stop = planner.publisher(CMD_VEL), planner.publisher(ESTOP)
            task = asyncio.ensure_future(drive(bus, str(link), BaseParams(watchdog_s=0.5)))

            async def commands(seconds):
                t0 = time.monotonic()
                while time.monotonic() - t0 < seconds:
                    cmd.publish(CmdVel(linear_mps=0.4, angular_radps=0.0, valid=True))
                    await asyncio.sleep(0.03)

            await commands(0.9)
            moving = list(emu.target)
            t_stop = time.monotonic()
            stop.publish(EStop(engaged=True, source="basestation"))
            went = asyncio.ensure_future(commands(1.0))  # the planner goes on commanding
            while emu.target != [0.0, 0.0] and time.monotonic() - t_stop < 2:
                await asyncio.sleep(0.002)
            dt = time.monotonic() - t_stop
            await went
            held = list(emu.target)
            stop.publish(EStop(engaged=False, source="basestation"))
            await commands(0.5)
            again = list(emu.target)
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
            return moving, dt, held, again

        moving, dt, held, again = asyncio.run(scenario())
    assert moving == [0.4, 0.4]
    assert dt < 0.1, dt
    assert held == [0.0, 0.0]  # a second of commands did not move it
    assert again == [0.4, 0.4]  # released: commands taken again


def test_the_ros2_gateway_sends_zero_twists_while_a_stop_holds():
    from test_ros2_gateway import NS, _codec, _gateway_map, _run

    decode, _ = _codec("geometry_msgs/msg/Twist")
    got = []

    async def feed(bus):
        sub = bus.subscribe_raw([f"{NS}/cmd_vel"])
        cmd, stop = bus.publisher(CMD_VEL), bus.publisher(ESTOP)
        for k in range(30):
            if k == 10:
                stop.publish(EStop(engaged=True, source="basestation"))
            if k == 20:
                stop.publish(EStop(engaged=False, source="basestation"))
            cmd.publish(CmdVel(stamp_ns=1, linear_mps=0.6, angular_radps=0.0))
            await asyncio.sleep(0.02)
            while (item := sub.poll()) is not None:
                got.append((k, decode(bytes(item[1])).linear.x))

    asyncio.run(_run(_gateway_map(cmd_vel=f"{NS}/cmd_vel", stale_s=5.0), feed, 0))
    assert {v for k, v in got if k < 10} == {0.6}
    assert {v for k, v in got if 11 <= k < 20} == {0.0}
    assert {v for k, v in got if k >= 21} == {0.6}


def test_vinenav_estop_sends_and_reports_what_nav_state_showed():
    from schemas import NavState
    from vinenav.runtime.estop import send

    async def main():
        bus = MemoryBus()
        planner = bus.peer()
        stops, states = planner.subscribe(ESTOP, depth=8), planner.publisher(NAV_STATE)

        async def fake_planner():
            latch = StopLatch()
            for _ in range(40):
                for m in stops.drain():
                    latch.apply(m)
                states.publish(NavState(estop=latch.sources(), reason="e-stop" if latch.stopped else "tracking"))
                await asyncio.sleep(0.05)

        task = asyncio.ensure_future(fake_planner())
        shown = await send(bus, True, "basestation", "test", wait_s=1.5)
        released = await send(bus, False, "basestation", "", wait_s=1.5)
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        return shown, released

    shown, released = asyncio.run(main())
    assert "e-stop" in shown and "tracking" in released
