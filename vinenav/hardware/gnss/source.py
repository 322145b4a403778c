"""Where a receiver's lines come from, and reading them as the gnss service does: a serial port
(``/dev/ttyUSB0`` or ``serial:/dev/ttyUSB0@115200``, pyserial 8N1), a TCP stream
(``tcp:HOST:PORT``: a receiver's or an NTRIP caster's port), or ``file:LOG[@LINES_PER_S]`` (a log
played in a loop, for a stack with no receiver attached).

A source that fails or goes away, or stalls (no byte for ``STALL_S``), is reported down and
opened again with a backoff; every line is counted by what it became (``counts.OUTCOMES``), the
first of each refused kind logged, and a summary per source logged every 10 s. A dead or
misbehaving source never takes another down.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from dataclasses import dataclass

from vinenav.hardware.gnss.counts import BAD
from vinenav.hardware.gnss.lines import LineSplitter
from vinenav.runtime import Bus

log = logging.getLogger("vinenav.gnss")

STALL_S = 5.0  # no byte from an open source for this long: it has stalled (receivers talk at 10-20 Hz)
FILE_LINES_PER_S = 20


class SourceError(ValueError):
    pass


@dataclass(frozen=True)
class Source:
    kind: str  # serial | tcp | file
    target: str  # device path, host or log file
    rate: int = 115200  # baud (serial), port (tcp) or lines a second (file)

    def __str__(self) -> str:
        if self.kind == "file":
            return f"file:{self.target}@{self.rate}"
        return f"{self.target}@{self.rate}" if self.kind == "serial" else f"tcp:{self.target}:{self.rate}"


def parse_source(text: str) -> Source:
    """``/dev/ttyUSB0``, ``serial:/dev/ttyUSB0@115200``, ``tcp:HOST:PORT`` or ``file:LOG[@LINES_PER_S]``;
    SourceError otherwise."""
    t = text.strip()
    if t.startswith("file:"):
        path, _, rate = t[5:].rpartition("@") if "@" in t[5:] else (t[5:], "", "")
        if not path or (rate and not (rate.isdigit() and int(rate) > 0)):
            raise SourceError(f"{text!r}: expected file:LOG[@LINES_PER_S]")
        return Source("file", path, int(rate or FILE_LINES_PER_S))
    if t.startswith("tcp:"):
        host, _, port = t[4:].rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise SourceError(f"{text!r}: expected tcp:HOST:PORT")
        return Source("tcp", host, int(port))
    if t.startswith("serial:"):
        t = t[7:]
    dev, _, baud = t.partition("@")
    if not dev.startswith("/"):
        raise SourceError(f"{text!r}: expected a device path (/dev/ttyUSB0[@BAUD]), serial:DEV[@BAUD] or tcp:HOST:PORT")
    if baud and not baud.isdigit():
        raise SourceError(f"{text!r}: the baud rate must be a number")
    return Source("serial", dev, int(baud or 115200))




async def _played(src: Source, stop: asyncio.Event, clock):
    """A log file's lines, ``src.rate`` a second (on ``clock``), from its start again at its end."""
    from pathlib import Path

    try:
        lines = Path(src.target).read_bytes().splitlines(keepends=True)
    except OSError as e:
        raise OSError(f"{src}: {e.strerror or e}") from None
    if not lines:
        raise OSError(f"{src}: the log is empty")
    k = 0
    while not stop.is_set():
        yield lines[k % len(lines)]
        k += 1
        await clock.sleep(1.0 / src.rate)


async def _chunks(src: Source, stop: asyncio.Event, stall_s: float = STALL_S, clock=None):
    """Raw bytes of one source until it fails or stalls (raises OSError) or ``stop`` is set."""
    if src.kind == "file":
        async for data in _played(src, stop, clock):
            yield data
        return
    if src.kind == "tcp":
        reader, writer = await asyncio.open_connection(src.target, src.rate)
        try:
            while not stop.is_set():
                try:
                    data = await asyncio.wait_for(reader.read(4096), stall_s)
                except TimeoutError:
                    raise OSError(f"{src}: stalled, no data for {stall_s:g} s (the connection stays open)") from None
                if not data:
                    raise OSError(f"{src}: connection closed")
                yield data
        finally:
            writer.close()
        return
    import serial  # pyserial

    port = serial.Serial(src.target, src.rate, bytesize=8, parity="N", stopbits=1, timeout=0.2)
    loop = asyncio.get_running_loop()
    q: asyncio.Queue = asyncio.Queue(maxsize=256)
    done = threading.Event()

    def reader_thread() -> None:
        try:
            while not done.is_set():
                data = port.read(port.in_waiting or 1)
                if data:
                    loop.call_soon_threadsafe(q.put_nowait, data)
        except (OSError, serial.SerialException) as e:
            loop.call_soon_threadsafe(q.put_nowait, e)

    th = threading.Thread(target=reader_thread, name=f"serial {src.target}", daemon=True)
    th.start()
    try:
        while not stop.is_set():
            try:
                item = await asyncio.wait_for(q.get(), stall_s)
            except TimeoutError:
                raise OSError(f"{src}: stalled, no data for {stall_s:g} s (the port is open)") from None
            if isinstance(item, Exception):
                raise OSError(f"{src}: {item}")
            yield item
    finally:
        done.set()
        th.join(1.0)
        port.close()


class SourceHealth:
    """What one source is doing, for the summary: up or down (and why), lines, fixes, counts."""

    def __init__(self, src: Source, topic, decoder):
        self.src, self.topic, self.decoder = src, topic, decoder
        self.split = LineSplitter()
        self.up = False
        self.why_down = "not opened yet"
        self.down_since_ns: int | None = None
        self.lines = 0
        self.fixes = 0

    def line(self) -> str:
        state = "up" if self.up else f"DOWN ({self.why_down})"
        return (f"{self.src} -> {self.topic.key()}: {state}; {self.lines} lines, {self.fixes} published; "
                f"{self.decoder.summary()}; {self.split.dropped} over-long")


async def read_source(bus: Bus, src: Source, decoder, topic, stop: asyncio.Event, backoff_max_s: float = 5.0,
                      health: SourceHealth | None = None, report_s: float = 10.0, stall_s: float = STALL_S) -> None:
    """Decode one source into ``topic`` until ``stop``; reopen it with a backoff when it fails.

    Never raises (but for cancellation): a source that fails in any way is logged, marked down
    and opened again, so the other source of the service keeps running.
    """
    pub = bus.publisher(topic)
    h = health or SourceHealth(src, topic, decoder)
    split = h.split
    backoff = 0.5
    last_report = bus.clock.now_ns()
    warned: set[str] = set()
    fixes_at_report = 0
    while not stop.is_set():
        try:
            async for data in _chunks(src, stop, stall_s, bus.clock):
                if not h.up:
                    log.info("%s: up", src)
                h.up, h.down_since_ns, backoff = True, None, 0.5
                now = bus.clock.now_ns()
                for line in split.feed(data):
                    h.lines += 1
                    for fix in decoder.feed(line, now):
                        pub.publish(fix)
                        h.fixes += 1
                    for outcome in decoder.line_outcomes:
                        if outcome in BAD or outcome == "unknown":
                            key = outcome if outcome != "unknown" else decoder.last_error
                            if key not in warned and len(warned) < 20:
                                warned.add(key)
                                log.warning("%s: %s (first of its kind; counted from now on)", src,
                                            decoder.last_error)
                if now - last_report >= report_s * 1e9:
                    last_report = now
                    log.info("%s", h.line())
                    if h.lines and h.fixes == fixes_at_report:
                        log.warning("%s: no position published in the last %.0f s although lines arrive; "
                                    "types seen: %s", src, report_s, dict(decoder.types.most_common(8)))
                    fixes_at_report = h.fixes
        except asyncio.CancelledError:
            raise
        except Exception as e:  # noqa: BLE001 - a source must never take the service down
            if stop.is_set():
                break
            now = bus.clock.now_ns()
            if h.up or h.down_since_ns is None:
                h.down_since_ns = now
            h.up, h.why_down = False, f"{type(e).__name__}: {e}"[:200]
            down_s = (now - h.down_since_ns) * 1e-9
            log.warning("%s -> %s is DOWN for %.0f s: %s; opening it again in %.1f s", src, topic.key(), down_s,
                        h.why_down, backoff)
            await bus.clock.sleep(backoff)
            backoff = min(backoff_max_s, backoff * 2)
