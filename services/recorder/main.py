"""``vinenav record -o FILE.mcap [KEYEXPR ...]``

Inputs: every key expression given (default: every topic the registry marks as recorded).
Output: FILE.mcap. A SIGINT/SIGTERM closes the file with its index; a SIGKILL loses at most the
last flush period (0.5 s).

``--every KEYEXPR=SECONDS`` keeps at most one message per key and period (by header stamp) of
the keys it matches: camera frames for a report, say, next to every path and command of a trial.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from schemas import recorded_keyexprs
from vinenav.recording.recorder import parse_every, record
from vinenav.runtime import Bus, run_service

log = logging.getLogger("vinenav.recorder")

def main(out: str, keyexprs: list[str] | None = None, compression: str = "lz4", duration_s: float | None = None,
         every: list[str] | None = None) -> int:
    keys = keyexprs or recorded_keyexprs()
    try:
        periods = parse_every(every)
    except ValueError as e:
        print(f"vinenav record: {e}", file=sys.stderr)
        return 2

    async def run(bus: Bus) -> None:
        await record(bus, Path(out), keys, compression, duration_s, every=periods)

    return run_service("recorder", run)


# ---------------------------------------------------------------------------- the command line


def arguments_record(s: argparse.ArgumentParser) -> None:
    s.add_argument("-o", "--output", required=True, help="FILE.mcap")
    s.add_argument("keyexprs", nargs="*", help="key expressions (default: every recorded topic)")
    s.add_argument("--compression", choices=["lz4", "zstd", "none"], default="lz4")
    s.add_argument("--duration", type=float, help="stop after this many seconds")
    s.add_argument("--every", action="append", metavar="KEYEXPR=SECONDS",
                   help="keep one message per key and period of the keys matched (e.g. cams/*/rgbd=2); repeatable")


def run_record(args: argparse.Namespace) -> int:
    return main(args.output, args.keyexprs, args.compression, args.duration, args.every)
