"""``vinenav replay FILE.mcap [--speed X] [--loop] [--only KEYEXPR] [--skip KEYEXPR]``

Publishes every message of the recording, raw bytes as recorded, on its original key with the
registry's QoS, spaced by the recorded receive times divided by ``speed``. ``--speed 0`` sends as
fast as the transport accepts (blocking congestion control, nothing dropped on the way out).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import zenoh

from vinenav.recording.mcapio import Recording, read_messages, recording_keys
from vinenav.runtime import Bus, run_service

log = logging.getLogger("vinenav.replay")


def key_filter(only: Iterable[str] = (), skip: Iterable[str] = ()) -> Callable[[str], bool]:
    only_k = [zenoh.KeyExpr(k) for k in only]
    skip_k = [zenoh.KeyExpr(k) for k in skip]

    def keep(key: str) -> bool:
        ke = zenoh.KeyExpr(key)
        if only_k and not any(o.intersects(ke) for o in only_k):
            return False
        return not any(s.intersects(ke) for s in skip_k)

    return keep


@dataclass
class ReplayStats:
    published: int = 0
    passes: int = 0
    late_max_s: float = 0.0


async def replay(bus: Bus, path: Path, speed: float = 1.0, loop: bool = False, only: Iterable[str] = (),
                 skip: Iterable[str] = (), wait_s: float = 1.0, max_passes: int | None = None) -> ReplayStats:
    if speed < 0:
        raise ValueError("--speed must be >= 0")
    recorded, complete = recording_keys(path)
    if not complete:
        log.warning("%s was not closed cleanly; replaying what it holds", path)
    keep = key_filter(only, skip)
    keys = [k for k in recorded if keep(k)]
    if not keys:
        raise ValueError(f"{path}: no recorded key passes --only/--skip (recorded: {', '.join(recorded)})")
    pubs = {k: bus.raw_publisher(k, block=speed == 0) for k in keys}
    # give discovery a moment: replaying into a network nobody has joined yet loses the start
    waited = 0.0
    while wait_s > 0 and waited < wait_s and not any(m() for _, m in pubs.values()):
        await asyncio.sleep(0.05)
        waited += 0.05
    stats = ReplayStats()
    clock = bus.clock
    while True:
        t0_rec = t0 = None
        rec = Recording(path)
        for m in read_messages(path, rec):
            entry = pubs.get(m.key)
            if entry is None:
                continue
            if t0_rec is None:
                t0_rec, t0 = m.log_time_ns, clock.now_ns()
            if speed > 0:
                due = t0 + (m.log_time_ns - t0_rec) / speed
                delay = (due - clock.now_ns()) / 1e9
                if delay > 0:
                    await clock.sleep(delay)
                else:
                    stats.late_max_s = max(stats.late_max_s, -delay)
            else:
                await asyncio.sleep(0)  # stay responsive to signals
            entry[0](m.payload)
            stats.published += 1
        stats.passes += 1
        log.info("pass %d: published %d messages from %s", stats.passes, stats.published, path)
        if not loop or (max_passes is not None and stats.passes >= max_passes):
            return stats


def main(path: str, speed: float = 1.0, loop: bool = False, only: list[str] | None = None,
         skip: list[str] | None = None) -> int:
    p = Path(path)
    if not p.is_file():
        log.error("no such recording: %s", p)
        return 2

    async def run(bus: Bus) -> None:
        await replay(bus, p, speed, loop, only or [], skip or [])

    return run_service("replay", run)


# ---------------------------------------------------------------------------- the command line


def arguments_replay(s: argparse.ArgumentParser) -> None:
    s.add_argument("file", help="FILE.mcap")
    s.add_argument("--speed", type=float, default=1.0, help="time scale; 0 = as fast as the transport allows")
    s.add_argument("--loop", action="store_true")
    s.add_argument("--only", action="append", default=[], metavar="KEYEXPR")
    s.add_argument("--skip", action="append", default=[], metavar="KEYEXPR")


def run_replay(args: argparse.Namespace) -> int:
    return main(args.file, args.speed, args.loop, args.only, args.skip)
