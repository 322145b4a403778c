"""The one bridge from Zenoh's threads into asyncio.

Zenoh runs subscriber callbacks on its own threads. Each subscription owns an ``Inbox``: a
bounded deque filled from any thread and drained by one asyncio task. A full inbox drops its
oldest item (depth 1 = always the newest sample). The loop is woken with
``call_soon_threadsafe`` only when a consumer is actually waiting, so a 15 Hz camera costs at
most one wake-up per frame and a burst costs one.
"""

from __future__ import annotations

import asyncio
import threading
from collections import deque
from typing import Generic, TypeVar

T = TypeVar("T")


class Inbox(Generic[T]):
    def __init__(self, loop: asyncio.AbstractEventLoop, depth: int = 1):
        if depth < 1:
            raise ValueError("inbox depth must be >= 1")
        self._loop = loop
        self._q: deque[T] = deque(maxlen=depth)
        self._lock = threading.Lock()
        self._waiter: asyncio.Future | None = None
        self._wake_sent = False
        self._loop_thread = threading.get_ident()  # built inside the loop it feeds
        self.received = 0
        self.dropped = 0

    def push(self, item: T) -> None:
        """Thread-safe; never blocks the producer."""
        with self._lock:
            if len(self._q) == self._q.maxlen:
                self.dropped += 1
            self._q.append(item)
            self.received += 1
            wake = self._waiter is not None and not self._wake_sent
            if wake:
                self._wake_sent = True
        if wake:
            try:
                if threading.get_ident() == self._loop_thread:
                    self._loop.call_soon(self._wake)  # same thread (in-memory bus): no self-pipe write
                else:
                    self._loop.call_soon_threadsafe(self._wake)
            except RuntimeError:  # loop already closed: the process is shutting down
                pass

    def _wake(self) -> None:
        w = self._waiter
        if w is not None and not w.done():
            w.set_result(None)

    def get_nowait(self) -> T | None:
        with self._lock:
            return self._q.popleft() if self._q else None

    async def get(self) -> T:
        while True:
            with self._lock:
                if self._q:
                    return self._q.popleft()
                waiter = self._loop.create_future()
                self._waiter = waiter
                self._wake_sent = False
            try:
                await waiter
            finally:
                with self._lock:
                    self._waiter = None

    def __len__(self) -> int:
        return len(self._q)
