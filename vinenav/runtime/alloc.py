"""Keep freed frame buffers inside the process.

A 640x480 RGB-D frame is 1.5 MB. glibc serves allocations that large with mmap and gives them
back with munmap when freed, so every frame costs hundreds of fresh page faults on each copy
(measured here: a Zenoh put of a newly built 1.5 MB payload took 1.4 ms instead of 0.5 ms).
Raising the mmap and trim thresholds lets malloc reuse freed heap memory instead. Memory a
process once used for frames stays reserved for the next ones (bounded by the peak).

Frames are received on Zenoh's threads, so they live in those threads' malloc arenas, among
small long-lived objects; over hours such heaps fragment and keep growing in steps. ``trim()``
(``malloc_trim``: free whole pages inside every arena go back to the OS) is called by each
service every 30 s (``runtime.serve``); the page faults that costs are a few per frame buffer
per 30 s, and the resident memory then follows what is really in use (``vinenav soak``).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging

log = logging.getLogger("vinenav.alloc")

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_done = False
_libc = None


def tune_allocator(mmap_threshold: int = 32 << 20, trim_threshold: int = 256 << 20) -> bool:
    """Idempotent; a no-op (False) where the C library is not glibc."""
    global _done
    if _done:
        return True
    libc = _glibc()
    if libc is None:
        return False
    mallopt = libc.mallopt
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    ok = bool(mallopt(_M_MMAP_THRESHOLD, mmap_threshold)) and bool(mallopt(_M_TRIM_THRESHOLD, trim_threshold))
    _done = ok
    if not ok:
        log.debug("mallopt refused; frame buffers go back to the OS after each use")
    return ok


def _glibc():
    global _libc
    if _libc is None:
        try:
            lib = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
            lib.mallopt, lib.malloc_trim  # glibc only
        except (OSError, AttributeError):
            _libc = False
        else:
            lib.malloc_trim.argtypes = [ctypes.c_size_t]
            _libc = lib
    return _libc or None


def trim() -> bool:
    """Give free heap pages of every malloc arena back to the OS (glibc); False elsewhere."""
    libc = _glibc()
    if libc is None:
        return False
    libc.malloc_trim(0)
    return True
