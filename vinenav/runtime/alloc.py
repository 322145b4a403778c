"""Keep freed frame buffers inside the process.

A 640x480 RGB-D frame is 1.5 MB. glibc serves allocations that large with mmap and gives them
back with munmap when freed, so every frame costs hundreds of fresh page faults on each copy
(measured here: a Zenoh put of a newly built 1.5 MB payload took 1.4 ms instead of 0.5 ms).
Raising the mmap and trim thresholds lets malloc reuse freed heap memory instead. Memory a
process once used for frames stays reserved for the next ones (bounded by the peak, not growing).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging

log = logging.getLogger("vinenav.alloc")

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_done = False


def tune_allocator(mmap_threshold: int = 32 << 20, trim_threshold: int = 256 << 20) -> bool:
    """Idempotent; a no-op (False) where the C library is not glibc."""
    global _done
    if _done:
        return True
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    ok = bool(mallopt(_M_MMAP_THRESHOLD, mmap_threshold)) and bool(mallopt(_M_TRIM_THRESHOLD, trim_threshold))
    _done = ok
    if not ok:
        log.debug("mallopt refused; frame buffers go back to the OS after each use")
    return ok
