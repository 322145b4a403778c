"""Frames written straight into Zenoh shared memory.

A frame published as one bytes-like buffer is copied twice on the sender: once when the
encoder joins the msgpack header and the pixel fields into one buffer, and once more inside
Zenoh's ``put``, into the shared-memory buffer that Zenoh's transport uses for large messages to
peers on the same host (``transport/shared_memory``, on by default). ``ShmFrames`` allocates
that buffer itself and writes the encoded pieces into it, so the pixels are copied once, and
``put`` sends the buffer as it is.

Zenoh decides per link what a shared-memory payload becomes: peers on this host map it, remote
peers (or peers with shared memory off) get its bytes over the network as for any payload. So
nothing changes for a subscriber.

The pool is one per process, made on the first large frame. When it is full (slow subscribers
hold their buffers) or cannot be made (``/dev/shm`` too small, no shared memory here), the frame
goes the ordinary way; publishing never blocks on it. ``VINENAV_SHM_MB`` sizes the pool
(default 16, ten 640x480 RGB-D frames; 0 turns it off).
"""

from __future__ import annotations

import logging
import os
import threading

import zenoh

from vinenav.runtime.config import env_int

log = logging.getLogger("vinenav.shm")

DEFAULT_POOL_MB = 16


def pool_bytes_from_env(env: dict[str, str] | None = None) -> int:
    env = os.environ if env is None else env
    return env_int("VINENAV_SHM_MB", env.get("VINENAV_SHM_MB", str(DEFAULT_POOL_MB)), 0, 4096) << 20


class ShmFrames:
    def __init__(self, pool_bytes: int):
        self.pool_bytes = pool_bytes
        self._provider = None
        self._disabled = pool_bytes <= 0
        self._lock = threading.Lock()
        self.sent = 0
        self.fallbacks = 0  # frames that went the ordinary way because the pool was full

    def _open(self) -> bool:
        try:
            import zenoh.shm as zshm

            st = os.statvfs("/dev/shm")
            free = st.f_bavail * st.f_frsize
            if free < 2 * self.pool_bytes:
                log.info("shared memory: /dev/shm has %.0f MB free, under twice the %d MB pool; frames go the ordinary way",
                         free / 1e6, self.pool_bytes >> 20)
                return False
            self._provider = zshm.ShmProvider.default_backend(self.pool_bytes)
            self._policy = zshm.GarbageCollect(zshm.Defragment())
        except Exception as e:  # no shared memory on this platform or build
            log.info("shared memory unavailable (%s); frames go the ordinary way", e)
            return False
        return True

    def payload(self, parts: list, total: int) -> zenoh.ZBytes | None:
        """The pieces written into one shared-memory buffer, or None (send them the ordinary way)."""
        with self._lock:
            if self._disabled:
                return None
            if self._provider is None and not self._open():
                self._disabled = True
                return None
            if total > self.pool_bytes // 2:
                return None
            try:
                buf = self._provider.alloc(total, self._policy)
            except zenoh.ZError:
                self.fallbacks += 1
                return None
        pos = 0
        for p in parts:
            if not isinstance(p, (bytes, bytearray)):
                p = memoryview(p).tobytes()  # the buffer takes bytes or bytearray only: a view is copied once more
            buf[pos:pos + len(p)] = p
            pos += len(p)
        self.sent += 1
        return zenoh.ZBytes(buf)


_frames: ShmFrames | None = None
_frames_lock = threading.Lock()


def frames() -> ShmFrames:
    """The process's pool (sized from ``VINENAV_SHM_MB`` when first asked for)."""
    global _frames
    with _frames_lock:
        if _frames is None:
            _frames = ShmFrames(pool_bytes_from_env())
        return _frames
