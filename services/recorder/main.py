"""``vinenav record -o FILE.mcap [KEYEXPR ...]``

Inputs: every key expression given (default: every topic the registry marks as recorded).
Output: FILE.mcap. A SIGINT/SIGTERM closes the file with its index; a SIGKILL loses at most the
last flush period (0.5 s).
"""

from __future__ import annotations

import asyncio
import errno
import logging
from pathlib import Path

from ...runtime import Bus, run_service
from ...schemas import peek_header, recorded_keyexprs
from .mcapio import RecordingWriter

log = logging.getLogger("vinenav.recorder")


async def record(bus: Bus, out: Path, keyexprs: list[str], compression: str = "lz4",
                 duration_s: float | None = None, depth: int = 128) -> RecordingWriter:
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = RecordingWriter(out, metadata={"keyexprs": ",".join(keyexprs)}, compression=compression)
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
            writer.write(key, payload, received_ns, stamp)
            if received_ns - last_report >= 5_000_000_000:
                last_report = received_ns
                log.info("%d messages, %.1f MB, %d dropped by a full queue", writer.count, writer.bytes / 1e6, sub.dropped)
            if deadline is not None and received_ns >= deadline:
                break
    except OSError as e:
        if e.errno == errno.ENOSPC:
            log.error("disk full: recording stopped after %d messages; %s keeps everything up to the last flush",
                      writer.count, out)
        raise
    finally:
        sub.close()
        try:
            writer.close()
        except OSError as e:
            log.error("could not finish %s (%s); it is readable up to the last flush", out, e)
        log.info("wrote %s: %d messages, %.1f MB, %d dropped", out, writer.count, writer.bytes / 1e6, sub.dropped)
    return writer


def main(out: str, keyexprs: list[str] | None = None, compression: str = "lz4", duration_s: float | None = None) -> int:
    keys = keyexprs or recorded_keyexprs()

    async def run(bus: Bus) -> None:
        await record(bus, Path(out), keys, compression, duration_s)

    return run_service("recorder", run)
