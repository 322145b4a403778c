"""``vinenav gnss [--rtk SOURCE] [--dgps SOURCE]``: the receivers as a service.

Inputs: a NovAtel SPAN receiver (OEM7 ASCII ``#INSPVAA``, ``#BESTPOSA``, ``#INSSTDEVA``) and a
Swift Duro (NMEA GGA, RMC, VTG, HDT), each from a serial port or a TCP stream.
Outputs: ``gps/rtk`` (one per INSPVA), ``gps/dgps`` (one per GGA), stamped on arrival with the
injected clock.

SOURCE is ``/dev/ttyUSB0`` or ``serial:/dev/ttyUSB0@115200`` (pyserial, 8N1), ``tcp:HOST:PORT``
(a receiver's or an NTRIP caster's port). A source that fails or goes away is opened again with
a backoff; lines with a bad checksum or CRC, wrong fields or garbage are counted, the first of
each kind logged, and a summary logged every 10 s: nothing is lost silently and nothing crashes
the service.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from dataclasses import dataclass

from ...runtime import Bus, run_service
from ...schemas import DGPS, RTK
from .nmea import DuroDecoder
from .novatel import NovatelDecoder

log = logging.getLogger("vinenav.gnss")

MAX_LINE = 1024  # bytes; a longer "line" is garbage (or a binary log): dropped and counted


class SourceError(ValueError):
    pass


@dataclass(frozen=True)
class Source:
    kind: str  # serial | tcp
    target: str  # device path or host
    rate: int = 115200  # baud (serial) or port (tcp)

    def __str__(self) -> str:
        return f"{self.target}@{self.rate}" if self.kind == "serial" else f"tcp:{self.target}:{self.rate}"


def parse_source(text: str) -> Source:
    """``/dev/ttyUSB0``, ``serial:/dev/ttyUSB0@115200`` or ``tcp:HOST:PORT``; SourceError otherwise."""
    t = text.strip()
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


class LineSplitter:
    """Bytes in any chunks -> complete text lines; over-long lines and undecodable bytes are counted."""

    def __init__(self, max_line: int = MAX_LINE):
        self.buf = bytearray()
        self.max_line = max_line
        self.dropped = 0

    def feed(self, data: bytes) -> list[str]:
        self.buf += data
        out = []
        while True:
            i = self.buf.find(b"\n")
            if i < 0:
                if len(self.buf) > self.max_line:  # no end in sight: drop it
                    self.buf.clear()
                    self.dropped += 1
                return out
            raw = bytes(self.buf[:i]).rstrip(b"\r")
            del self.buf[: i + 1]
            if len(raw) > self.max_line:
                self.dropped += 1
                continue
            if raw:
                out.append(raw.decode("ascii", "replace"))


async def _chunks(src: Source, stop: asyncio.Event):
    """Raw bytes of one source until it fails (raises OSError) or ``stop`` is set."""
    if src.kind == "tcp":
        reader, writer = await asyncio.open_connection(src.target, src.rate)
        try:
            while not stop.is_set():
                data = await reader.read(4096)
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
            item = await q.get()
            if isinstance(item, Exception):
                raise OSError(f"{src}: {item}")
            yield item
    finally:
        done.set()
        th.join(1.0)
        port.close()


async def read_source(bus: Bus, src: Source, decoder, topic, stop: asyncio.Event, backoff_max_s: float = 5.0) -> None:
    """Decode one source into ``topic`` until ``stop``; reopen it with a backoff when it fails."""
    pub = bus.publisher(topic)
    split = LineSplitter()
    backoff = 0.5
    last_report = bus.clock.now_ns()
    reported_bad = 0
    while not stop.is_set():
        try:
            async for data in _chunks(src, stop):
                backoff = 0.5
                now = bus.clock.now_ns()
                for line in split.feed(data):
                    before = decoder.bad
                    msg = decoder.feed(line, now)
                    if decoder.bad > before and reported_bad < 3:
                        reported_bad += 1
                        log.warning("%s: dropped a line: %s", src, decoder.last_error)
                    if msg is not None:
                        pub.publish(msg)
                if now - last_report >= 10_000_000_000:
                    last_report = now
                    log.info("%s: %s good, %d bad lines, %d over-long", src,
                             getattr(decoder, "sentences", getattr(decoder, "logs", 0)), decoder.bad, split.dropped)
        except (OSError, ImportError) as e:
            if stop.is_set():
                break
            log.warning("%s: %s; opening it again in %.1f s", src, e, backoff)
            await bus.clock.sleep(backoff)
            backoff = min(backoff_max_s, backoff * 2)


def main(rtk: str | None, dgps: str | None) -> int:
    try:
        sources = [(parse_source(s), dec, topic) for s, dec, topic in
                   ((rtk, NovatelDecoder, RTK), (dgps, DuroDecoder, DGPS)) if s]
    except SourceError as e:
        print(f"vinenav gnss: {e}")
        return 2
    if not sources:
        print("vinenav gnss: give --rtk SOURCE and/or --dgps SOURCE")
        return 2

    async def run(bus: Bus) -> None:
        stop = asyncio.Event()
        for src, _, topic in sources:
            log.info("%s -> %s", src, topic.key())
        try:
            await asyncio.gather(*(read_source(bus, src, dec(), topic, stop) for src, dec, topic in sources))
        finally:
            stop.set()

    return run_service("gnss", run)
