"""``vinenav gnss [--rtk SOURCE] [--dgps SOURCE]``: the receivers as a service.

Inputs: a NovAtel SPAN receiver (OEM7 ASCII ``#INSPVAA``, ``#INSPVAXA``, ``#BESTPOSA``,
``#BESTGNSSPOSA``, ``#INSSTDEVA``) and a Swift Duro (NMEA GGA, RMC, VTG, HDT, THS), each from a
serial port or a TCP stream. Outputs: ``gps/rtk`` (one per INSPVA / INSPVAX, or per BESTPOS
without an INS), ``gps/dgps`` (one per GGA), stamped on arrival with the injected clock.

SOURCE is ``/dev/ttyUSB0`` or ``serial:/dev/ttyUSB0@115200`` (pyserial, 8N1), ``tcp:HOST:PORT``
(a receiver's or an NTRIP caster's port), or ``file:LOG[@LINES_PER_S]``: a receiver's log played
in a loop at that many lines a second (default 20), for a robot stack with no receiver attached
(``compose/robot.yaml``'s emulated profile). A source that fails or goes away, or that stalls (no
byte for ``STALL_S``: a TCP stream or a port that stays open but says nothing), is reported down
and opened again with a backoff; every line is counted by what it became (fix, no fix, kept, ignored, unknown, bad
checksum, bad field, out of range, garbage; ``counts.OUTCOMES``), the first of each refused kind
logged, and a summary per source logged every 10 s (up or down and why, lines, fixes, counts; a
warning when lines arrive but no position comes of them). Nothing is lost silently, and a dead
or misbehaving source never takes the other down.
"""

from __future__ import annotations

import argparse
import asyncio
import logging

from schemas import DGPS, RTK
from services.gnss.node import INPUTS, OUTPUTS
from vinenav.hardware.gnss.nmea import DuroDecoder
from vinenav.hardware.gnss.novatel import NovatelDecoder
from vinenav.hardware.gnss.source import SourceError, parse_source, read_source
from vinenav.runtime import Bus, run_service

log = logging.getLogger("vinenav.gnss")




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

    return run_service("gnss", run, node=(INPUTS, OUTPUTS))


# ---------------------------------------------------------------------------- the command line


def run_gnss(args: argparse.Namespace) -> int:
    if args.check:
        from vinenav.hardware.gnss.check import main as check

        return check(args.check, args.json, args.format)
    return main(args.rtk, args.dgps)
