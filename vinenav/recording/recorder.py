"""Recording as the recorder service does it: every message of the key expressions asked for,
into an MCAP file flushed every 0.5 s (a SIGKILL loses at most that), closed with its index on
SIGINT/SIGTERM; ``--every KEYEXPR=SECONDS`` keeps at most one message per key and period (by
header stamp) of the keys it matches. A full disk ends the recording with what it has, said.

``services/recorder`` (``vinenav record``) runs :func:`record` on Zenoh.
"""

from __future__ import annotations

import asyncio
import errno
import logging
import os
from pathlib import Path

from schemas import peek_header
from vinenav.recording.mcapio import RecordingWriter
from vinenav.runtime import Bus

log = logging.getLogger("vinenav.recorder")

FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


class Throttle:
    """At most one message per key every ``period`` seconds, for the keys a pattern matches."""

    def __init__(self, every: dict[str, float] | None = None):
        import zenoh

        self.rules = [(zenoh.KeyExpr(k), int(s * 1e9)) for k, s in (every or {}).items()]
        self._period: dict[str, int | None] = {}
        self._last: dict[str, int] = {}
        self.skipped = 0

    def keep(self, key: str, stamp_ns: int) -> bool:
        if not self.rules:
            return True
        if key not in self._period:
            import zenoh

            ke = zenoh.KeyExpr(key)
            self._period[key] = next((p for r, p in self.rules if r.intersects(ke)), None)
        period = self._period[key]
        if period is None:
            return True
        last = self._last.get(key)
        if last is not None and 0 <= stamp_ns - last < period:
            self.skipped += 1
            return False
        self._last[key] = stamp_ns
        return True


def parse_every(items: list[str] | None) -> dict[str, float]:
    """``["cams/*/rgbd=2", ...]`` -> {keyexpr: seconds}; a bad item: ValueError naming it."""
    out = {}
    for it in items or []:
        key, sep, sec = it.rpartition("=")
        try:
            period = float(sec)
        except ValueError:
            period = -1.0
        if not sep or not key or period <= 0:
            raise ValueError(f"--every {it!r}: expected KEYEXPR=SECONDS with SECONDS > 0")
        out[key] = period
    return out


async def record(bus: Bus, out: Path, keyexprs: list[str], compression: str = "lz4",
                 duration_s: float | None = None, depth: int = 128,
                 every: dict[str, float] | None = None) -> RecordingWriter:
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"keyexprs": ",".join(keyexprs)}
    if every:
        meta["every"] = ",".join(f"{k}={v:g}" for k, v in every.items())
    writer = RecordingWriter(out, metadata=meta, compression=compression)
    throttle = Throttle(every)
    sub = bus.subscribe_raw(keyexprs, depth=depth)
    log.info("recording %s to %s", ", ".join(keyexprs), out)
    start = bus.clock.now_ns()
    deadline = None if duration_s is None else start + int(duration_s * 1e9)
    last_report = start
    try:
        while True:
            timeout = None if deadline is None else max(0.0, (deadline - bus.clock.now_ns()) / 1e9)
            try:
                key, payload, received_ns = await asyncio.wait_for(sub.recv(), 0.5 if timeout is None else min(timeout, 0.5))
            except TimeoutError:
                now = bus.clock.now_ns()
                writer.flush(now)
                if deadline is not None and now >= deadline:
                    break
                continue
            stamp, _ = peek_header(payload)
            if not throttle.keep(key, stamp):
                continue
            writer.write(key, payload, received_ns, stamp)
            if received_ns - last_report >= 5_000_000_000:
                last_report = received_ns
                log.info("%d messages, %.1f MB, %d dropped by a full queue", writer.count, writer.bytes / 1e6, sub.dropped)
            if deadline is not None and received_ns >= deadline:
                break
    except OSError as e:
        if e.errno not in FULL:
            raise
        # a full disk (or quota, or file size limit): stop recording, say so, leave the rest alone
        log.error("disk full (%s): recording stopped after %d messages, %.1f MB; %s keeps everything up to the "
                  "last flush", os.strerror(e.errno), writer.count, writer.bytes / 1e6, out)
        writer.abandon()
    finally:
        sub.close()
        try:
            writer.close()
        except OSError as e:
            log.error("could not finish %s (%s); it is readable up to the last flush", out, e)
        log.info("wrote %s: %d messages, %.1f MB, %d dropped", out, writer.count, writer.bytes / 1e6, sub.dropped)
    return writer
