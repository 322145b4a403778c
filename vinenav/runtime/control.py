"""The one control-tick loop every controller runs (the lane tracker, the lane state machine, the
RTK follower): tick -> inputs -> step -> publish the controller's state (on change and at 1 Hz,
on the topic its process names: the planner's ``nav/state``) and ``cmd_vel`` (every tick), until
the controller says it is done. The loop knows commands, not what a controller's state says: it
only marks a state held by an e-stop (its ``estop`` and ``reason`` fields).

Where the time comes from:
- **lockstep** (the simulator's ``clock`` ticks with ``lockstep``): every tick is answered, and
  a tick's inputs are awaited until they cover it (``Tick.covering``: the samples its
  ``inputs_ns`` announces, or a frame's path stamped with the tick), so a run depends only on
  its seed;
- **on the robot** (no ``clock``), and **the simulator in real time** (its ``clock`` without
  ``lockstep``) as on the robot: the controller's ``pace()`` waits for the input that paces it
  (a path, a fix; the lane state machine at most one control period), and its inputs are taken
  as they are: a frame's path is answered when it comes, not at the next clock tick.

A controller is an object with ``async pace() -> None`` (the robot) and ``async step(tick) ->
Output`` (its command, the state to publish and when it is done); the loop does the rest.

A command is only as valid as what it rests on: a controller may name its ``required`` inputs
(``{name: (subscription, max_age_s)}``); the loop marks the command invalid (the base stops)
while one of them is stale or its newest sample says it is not valid (``InputHealth``) and logs
why once. Each subscription counts its sequence gaps (``Subscription.gaps``: samples lost on the
way); a gap alone does not invalidate (odometry carries cumulative travel: a lost sample loses no
distance).

The loop also holds the robot's e-stops (``runtime/estop.py`` ``StopGuard``, as the bases do): while
one holds, every command is zero and ``nav/state`` names the sources (``estop``) and why; the
controller's ``hold()`` (where it has one) is called each such tick, so that after the release it
starts again from zero speed within its rate limits. The bases hold the wheels at zero on their
own as well: this is what the planner shows and how it starts again.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from pydantic import BaseModel

from schemas import CLOCK, CMD_VEL, CmdVel, SimClock, Topic
from vinenav.runtime.bus import Bus, Subscription
from vinenav.runtime.clock import SteppedClock
from vinenav.runtime.estop import StopGuard, StopLatch

log = logging.getLogger("vinenav.control")

STATE_PERIOD_NS = 1_000_000_000  # nav/state at least this often (and on every change)
#: lockstep: how long (wall time) a sample the tick announces is waited for. The simulator has
#: published it, so it comes unless the transport dropped it; on a loaded machine it may take
#: more than a second, and a controller that went on without it would leave the run's path
#: (runs are reproducible only if every announced sample is waited for)
ANNOUNCED_WAIT_S = 10.0


@dataclass
class Tick:
    """One control period: the simulator's clock tick (None on the robot) and the loop's time."""

    sim: SimClock | None
    now_ns: int

    @property
    def lockstep(self) -> bool:
        return self.sim is not None and self.sim.lockstep

    async def covering(self, sub: Subscription, key: str, latest: Any = None) -> Any:
        """Lockstep: the newest sample of ``sub`` that is at least as new as the one this tick
        announces for ``key`` (it may still be on its way), else the newest pending (or
        ``latest``). Returns what the controller should hold; None if it never had one."""
        got = sub.poll() or latest
        need = self.sim.inputs_ns.get(key, 0) if self.sim is not None else 0
        if need and (got is None or got.stamp_ns < need):
            got = await sub.recv_covering(need, timeout_s=ANNOUNCED_WAIT_S) or got
        return got

    async def feed(self, sub: Subscription, key: str, handler: Callable[[Any], None]) -> None:
        """Lockstep: the samples of ``sub`` this tick needs, each given to ``handler``: the newest
        pending, then, where the tick announces a newer one for ``key`` still on its way, that one
        (a controller that integrates every sample, the navigator's odometry, sees both)."""
        m = sub.poll()
        if m is not None:
            handler(m)
        need = self.sim.inputs_ns.get(key, 0) if self.sim is not None else 0
        if need and (sub.latest is None or sub.latest.stamp_ns < need):
            m = await sub.recv_covering(need, timeout_s=ANNOUNCED_WAIT_S)
            if m is not None:
                handler(m)

    async def answer(self, sub: Subscription, timeout_s: float) -> Any:
        """Lockstep: the message answering this tick's frame (``ref_stamp_ns`` the tick's stamp:
        its path), waited for up to ``timeout_s`` of wall time; None if it does not come."""
        m = await sub.recv_covering(self.now_ns, timeout_s=timeout_s)
        return m if m is not None and m.ref_stamp_ns == self.now_ns else None


@dataclass
class Output:
    """What one step gives: the command (answering the frame or tick stamped ``ref_ns``), the
    state to publish with the key that says it changed, the controller's time of the step (the
    state's 1 Hz cadence runs on it), and ``done`` (not None: the loop ends and returns it;
    ``state_at_end``: the state is published once more after the last command)."""

    v: float
    w: float
    ref_ns: int
    state: BaseModel  # the controller's state message (with ``estop`` and ``reason`` fields)
    key: tuple
    now_ns: int
    valid: bool = True
    done: Any = None
    state_at_end: bool = False


class InputHealth:
    """Whether the inputs a command rests on hold: each required subscription has a sample no
    older than its ``max_age_s`` (before the first one, the same grace from the first check)
    whose ``valid`` field (where it has one) is true. ``check`` returns "" or why not."""

    def __init__(self, required: dict[str, tuple[Subscription, float]]):
        self.required = required
        self.since_ns: int | None = None
        self.failing: tuple[tuple[str, str], ...] = ()  # (input, what is wrong) of the last check, ages left out

    def check(self, now_ns: int) -> str:
        if self.since_ns is None:
            self.since_ns = now_ns
        why, failing = [], []
        for name, (sub, max_age_s) in self.required.items():
            if sub.latest is None:
                if (now_ns - self.since_ns) / 1e9 > max_age_s:
                    why.append(f"no {name} yet")
                    failing.append((name, "none yet"))
            elif sub.age_s() > max_age_s:
                why.append(f"{name} stale ({sub.age_s():.1f} s)")
                failing.append((name, "stale"))
            elif getattr(sub.latest, "valid", True) is False:
                why.append(f"{name} not valid")
                failing.append((name, "not valid"))
        self.failing = tuple(failing)
        return ", ".join(why)


class Controller(Protocol):
    async def pace(self) -> None: ...

    async def step(self, tick: Tick) -> Output: ...

    # optional: ``hold()``, the base is held at zero by an e-stop (the next command starts from zero)


def held_by_stop(out: Output, latch: StopLatch, ctl) -> Output:
    """``out`` as an e-stop leaves it: zero, the state saying who stopped the robot and why."""
    hold = getattr(ctl, "hold", None)
    if hold is not None:
        hold()
    why = latch.why()
    state = out.state.model_copy(update={"estop": latch.sources(), "reason": f"e-stop ({why}): stopped until released"})
    return Output(0.0, 0.0, out.ref_ns, state, key=(*out.key, "estop", why), now_ns=out.now_ns, valid=out.valid,
                  done=out.done, state_at_end=out.state_at_end)


async def run_controller(bus: Bus, ctl: Controller, state_topic: Topic) -> Any:
    """Run ``ctl`` until its step says it is done, its state published on ``state_topic``;
    returns what it said."""
    ticks = bus.subscribe(CLOCK, depth=4) if isinstance(bus.clock, SteppedClock) else None
    cmd_pub, nav_pub = bus.publisher(CMD_VEL), bus.publisher(state_topic)
    health = InputHealth(getattr(ctl, "required", None) or {})
    stops = StopGuard(bus, name="planner")
    last_key, last_ns, last_failing = None, -(10**18), ()
    while True:
        sim = await ticks.recv() if ticks is not None else None
        if sim is not None and sim.lockstep:
            tick = Tick(sim, sim.stamp_ns)
        else:
            if sim is not None:  # the simulator in real time: paced as on the robot (the service keeps the clock)
                ticks.close()
                ticks = None
            await ctl.pace()
            tick = Tick(None, bus.clock.now_ns())
        out = await ctl.step(tick)
        if stops.check():
            out = held_by_stop(out, stops.latch, ctl)
        if out.key != last_key or out.now_ns - last_ns >= STATE_PERIOD_NS:
            nav_pub.publish(out.state)  # before the command: the simulator serves the cameras it names
            last_key, last_ns = out.key, out.now_ns
        why = health.check(out.now_ns)
        if health.failing != last_failing:  # once a change, not each tick of a growing age
            (log.warning if why else log.info)("command %s", f"not valid: {why} (the base stops)" if why else
                                               "valid again: its inputs hold")
            last_failing = health.failing
        cmd_pub.publish(CmdVel(linear_mps=out.v, angular_radps=out.w, ref_stamp_ns=out.ref_ns,
                               valid=out.valid and not why))
        if out.done is not None:
            if out.state_at_end:
                nav_pub.publish(out.state)
            return out.done
