"""The stack in one process: the real service coroutines on in-memory bus peers, in lockstep.

What ``compose/sim.yaml`` launches as processes (the simulator's lockstep loop, perception, a
controller such as the lane state machine) runs here as coroutines of one event loop: each on its
own ``MemoryBus`` peer of one in-memory network, perception and the controller on clocks that
follow the simulator's ``clock`` (as ``serve`` gives them in a process). Nothing is wired by
hand: the services' own subscriptions, stale checks, camera hand-over and stop rules run as they
do on the robot, only the transport differs. Process replay (``experiments/process_replay.py``),
the tests' in-process trial (``experiments/trials.drive_inprocess``) and ``vinenav track-lane``
(``experiments/tracking.py``, with its own tracking controller) run on it.

``TappedSim`` wraps the simulator (or a recording playing its part) to watch what it publishes:
a recording of it, the true pose every tick.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from typing import Any


class TappedSim:
    """A simulator whose frames, ticks and clock messages are also handed to callbacks:
    ``on_frames(frames)``, ``on_tick(sim, published)`` (after the tick's physics),
    ``on_clock(msg)``. Everything else is the simulator's own."""

    def __init__(self, sim, on_frames: Callable | None = None, on_tick: Callable | None = None,
                 on_clock: Callable | None = None):
        object.__setattr__(self, "_sim", sim)
        object.__setattr__(self, "_hooks", (on_frames, on_tick, on_clock))

    def __getattr__(self, name):
        return getattr(self._sim, name)

    def __setattr__(self, name, value):
        setattr(self._sim, name, value)

    def clock_msg(self, lockstep: bool = False):
        m = self._sim.clock_msg(lockstep)
        if self._hooks[2]:
            self._hooks[2](m)
        return m

    def frames(self, cams):
        fs = self._sim.frames(cams)
        if self._hooks[0]:
            self._hooks[0](fs)
        return fs

    def tick(self, v, omega, lockstep=False):
        out = self._sim.tick(v, omega, lockstep)
        if self._hooks[1]:
            self._hooks[1](self._sim, out)
        return out


async def run_stack(sim, controller: Callable[[Any], Awaitable], model, cameras: tuple[str, ...] = ("front",),
                    seconds: float | None = None, keep_sent: bool = True, timeout_s: float | None = None,
                    perception: Callable[[Any], Awaitable] | None = None):
    """The simulator's lockstep loop (``services/sim``), perception (``services/perception``) with
    ``model`` on ``cameras`` (more as ``nav/state`` asks for them) and ``controller(bus)`` (e.g.
    the planner's ``supervise``) on one in-memory network, until the simulator has run
    ``seconds`` or the controller returns (a finished sequence). Returns the simulator's bus:
    with ``keep_sent`` it holds every message published (``bus.messages(TOPIC)``); a long run
    with camera frames should not keep them. ``perception(bus)``: another perception in its
    place (the process replay's recorded one)."""
    from vinenav.model.perceive import perceive  # the processes' own loops
    from vinenav.runtime import MemoryBus, SteppedClock
    from vinenav.runtime.service import _follow_sim_clock
    from vinenav.sim.loop import run_sim
    sim_bus = MemoryBus(SteppedClock(), keep_sent=keep_sent)
    perc_bus, ctl_bus = sim_bus.peer(SteppedClock()), sim_bus.peer(SteppedClock())
    aux = [asyncio.create_task(_follow_sim_clock(b, b.clock)) for b in (perc_bus, ctl_bus)]
    aux.append(asyncio.create_task(perception(perc_bus) if perception else perceive(perc_bus, model, cameras)))
    ctl = asyncio.create_task(controller(ctl_bus))
    await asyncio.sleep(0.05)  # the subscriptions in place before the first clock
    sim_task = asyncio.create_task(run_sim(sim_bus, sim, "lockstep", seconds))
    try:
        done, _ = await asyncio.wait({sim_task, ctl}, timeout=timeout_s, return_when=asyncio.FIRST_COMPLETED)
        if not done:
            raise TimeoutError(f"the in-process stack ran past {timeout_s:g} s of wall time")
        for t in done:
            t.result()  # a service that failed fails the run
        if sim_task in done:
            await asyncio.sleep(0.05)  # the last tick's outputs delivered
    finally:
        await _stop(sim_task, ctl, *aux)
    return sim_bus


async def _stop(*tasks: asyncio.Task) -> None:
    """Cancel ``tasks`` and wait for them to end, cancelling again a task that swallowed it: on
    Python 3.11 ``asyncio.wait_for`` loses a cancellation that comes as its awaited message
    arrives (the simulator's wait for the last command), and that task would run on alone."""
    pending = {t for t in tasks if not t.done()}
    while pending:
        for t in pending:
            t.cancel()
        _, pending = await asyncio.wait(pending, timeout=0.2)
    await asyncio.gather(*tasks, return_exceptions=True)
