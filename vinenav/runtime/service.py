"""Running one service as an OS process.

``run_service("recorder", main)`` opens the Zenoh session, picks the clock, declares the
liveliness token ``health/<name>``, runs ``await main(bus)`` and, on SIGINT/SIGTERM, cancels it
and closes everything (subscribers, publishers, token, session) so that the process exits
promptly instead of hanging on a Zenoh callback thread.
"""

from __future__ import annotations

import asyncio
import logging
import os
import signal
import sys
from collections.abc import Awaitable, Callable, Coroutine
from typing import Any, TypeVar

from schemas import CLOCK
from vinenav.runtime import shm
from vinenav.runtime.alloc import trim
from vinenav.runtime.bus import Bus, Contract, ZenohBus
from vinenav.runtime.clock import Clock, MonotonicClock, SteppedClock
from vinenav.runtime.config import ZenohConfigError, ZenohOptions, env_int, open_session

log = logging.getLogger("vinenav")

T = TypeVar("T")

CLOCKS = ("monotonic", "sim")


def setup_logging(level: str | None = None) -> None:
    level = (level or os.environ.get("VINENAV_LOG", "INFO")).upper()
    logging.basicConfig(
        level=getattr(logging, level, logging.INFO),
        format="%(asctime)s.%(msecs)03d %(levelname).1s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
        stream=sys.stderr,
    )


def run_loop(coro: Coroutine[Any, Any, T]) -> T:
    """Run ``coro`` to completion on the event loop services use: uvloop where it is installed
    (a wake-up from Zenoh's threads into the loop takes about half as long as with the standard
    loop: ``vinenav bench bus``), else asyncio's own. ``VINENAV_LOOP=asyncio`` forces the latter."""
    if os.environ.get("VINENAV_LOOP", "uvloop") != "asyncio":
        try:
            import uvloop
        except ImportError:
            pass
        else:
            return uvloop.run(coro)
    return asyncio.run(coro)


def make_clock(kind: str) -> Clock:
    if kind == "monotonic":
        return MonotonicClock()
    if kind == "sim":
        return SteppedClock()
    raise ValueError(f"clock must be one of {CLOCKS}, got {kind!r}")


async def _follow_sim_clock(bus: Bus, clock: SteppedClock) -> None:
    sub = bus.subscribe(CLOCK, depth=64)
    while True:
        clock.set_ns((await sub.recv()).stamp_ns)


TRIM_PERIOD_S = 30.0


async def _trim_memory(period_s: float = TRIM_PERIOD_S) -> None:
    """Wall-time housekeeping, never part of a service's logic: see ``alloc.trim``."""
    while trim():
        await asyncio.sleep(period_s)


async def serve(name: str, main: Callable[[Bus], Awaitable[None]], bus: Bus) -> None:
    """Run ``main(bus)`` as service ``name`` until it returns or the process is signalled."""
    loop = asyncio.get_running_loop()
    task = asyncio.current_task()
    assert task is not None
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, task.cancel)
    follower = None
    if isinstance(bus.clock, SteppedClock):
        follower = asyncio.create_task(_follow_sim_clock(bus, bus.clock))
    bus.declare_token(name)
    trimmer = asyncio.create_task(_trim_memory()) if isinstance(bus, ZenohBus) else None
    try:
        await main(bus)
    finally:
        if follower is not None:
            follower.cancel()
        if trimmer is not None:
            trimmer.cancel()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)


def set_niceness(value: str | None) -> int | None:
    """``VINENAV_NICE=N``: run this service N steps below normal CPU priority (a recorder or
    perception yields to the control path on a busy computer). Raises ValueError for a value
    that is not an integer from 0 to 19; a raise above normal priority needs privileges."""
    if value is None or value == "":
        return None
    return os.nice(env_int("VINENAV_NICE", value, 0, 19))


def run_service(name: str, main: Callable[[Bus], Awaitable[None]], clock: str | None = None,
                zenoh: ZenohOptions | None = None, node: tuple | None = None) -> int:
    """Process entry point. Returns the exit code: 0 when stopped by a signal or done, 1 on error.
    ``node``: the process's (INPUTS, OUTPUTS) from its ``services/<name>/node.py``; its bus then
    hands out only those (``bus.Contract``), and anything else fails the process at start."""
    setup_logging()
    contract = Contract.of(name, *node) if node is not None else None
    name = os.environ.get("VINENAV_SERVICE_NAME", name)
    try:
        set_niceness(os.environ.get("VINENAV_NICE"))
        shm.frames()  # VINENAV_SHM_MB
        clk = make_clock(clock or os.environ.get("VINENAV_CLOCK", "monotonic"))
        session = open_session(zenoh)
    except (ValueError, ZenohConfigError) as e:
        log.error("%s: %s", name, e)
        return 2
    bus = ZenohBus(session, clk)
    bus.contract = contract
    code = 0

    async def amain() -> None:
        await serve(name, main, bus)

    try:
        run_loop(amain())
    except (asyncio.CancelledError, KeyboardInterrupt):
        log.info("%s: stopping", name)
    except Exception:
        log.exception("%s failed", name)
        code = 1
    finally:
        bus.close()
    return code


def run_tool(command: str, main: Callable[[Bus], Awaitable[int]]) -> int:
    """A command that is not a service (``vinenav estop``, ``job``, ``live``): ``main(bus)`` on a
    session of its own (no liveliness token), its exit code; a config that cannot connect is
    said in one line (exit 2), Ctrl-C ends it (exit 0)."""

    async def amain() -> int:
        bus = ZenohBus(open_session())
        try:
            return await main(bus)
        finally:
            bus.close()

    try:
        return asyncio.run(amain())
    except ZenohConfigError as e:
        print(f"vinenav {command}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0
