"""Injected clocks. Services never read the wall clock: they call ``clock.now_ns()`` and
``await clock.sleep(s)``. On a robot that is the monotonic clock; in simulation it follows
the ``clock`` topic; in unit tests a ``SteppedClock`` is advanced by the test."""

from __future__ import annotations

import asyncio
import heapq
import itertools
import time
from typing import Protocol


class Clock(Protocol):
    def now_ns(self) -> int: ...

    async def sleep(self, seconds: float) -> None: ...


class MonotonicClock:
    """CLOCK_MONOTONIC: system-wide on Linux, so stamps compare across processes."""

    def now_ns(self) -> int:
        return time.monotonic_ns()

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(max(0.0, seconds))


class SteppedClock:
    """Time that only moves when told: by a test (``advance``) or by the ``clock`` topic (``set_ns``).

    Sleepers wake, in deadline order, once time reaches their deadline.
    """

    def __init__(self, start_ns: int = 0):
        self._now = start_ns
        self._sleepers: list[tuple[int, int, asyncio.Future]] = []
        self._ids = itertools.count()

    def now_ns(self) -> int:
        return self._now

    def set_ns(self, t_ns: int) -> None:
        if t_ns < self._now:
            return  # time never runs backwards; a late or repeated tick is ignored
        self._now = t_ns
        while self._sleepers and self._sleepers[0][0] <= t_ns:
            _, _, fut = heapq.heappop(self._sleepers)
            if not fut.done():
                fut.set_result(None)

    def advance(self, seconds: float) -> None:
        self.set_ns(self._now + round(seconds * 1e9))

    async def sleep(self, seconds: float) -> None:
        deadline = self._now + max(0, round(seconds * 1e9))
        if deadline <= self._now:
            await asyncio.sleep(0)
            return
        fut = asyncio.get_running_loop().create_future()
        heapq.heappush(self._sleepers, (deadline, next(self._ids), fut))
        await fut

    @property
    def sleepers(self) -> int:
        return sum(1 for *_, f in self._sleepers if not f.done())
