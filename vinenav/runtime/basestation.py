"""``vinenav job``: the base station runs the robot's job (``job/command``) and hears its help
requests (``nav/help``), from any machine on the robot's network: at the base station with its
certificate, ``vinenav --zenoh-config certs/basestation.json5 job ...``.

    vinenav job start --lanes 3-8 --skip 1 [--weights adapted.pt]   # a new sequence, no restart
    vinenav job pause | resume | abort
    vinenav job watch [-o DIR]     # help requests as they come: reason, lane, the frame (JPEG into DIR)

``start``, ``pause``, ``resume`` and ``abort`` wait up to ``--wait`` seconds for ``nav/state`` to
show the command taken and say what it showed (exit 1 when nothing did). ``resume`` also answers
a help request. What the planner does with each: ``vinenav/autonomy/job.py``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from schemas import HELP, JOB, JobCommand, LaneState


def shown(cmd: JobCommand, st) -> bool:
    """Whether a ``nav/state`` shows ``cmd`` taken."""
    who = cmd.source or "unnamed"
    if cmd.action == "pause":
        return f"paused by {who}" in st.reason
    if cmd.action == "abort":
        return f"aborted by {who}" in st.reason
    if cmd.action == "resume":
        return "paused by" not in st.reason and st.state != LaneState.HELP
    from vinenav import cliargs

    first, _ = cliargs.lane_range(cmd.lanes or "all", cmd.skip)
    free = "paused by" not in st.reason and "aborted by" not in st.reason and st.state != LaneState.DONE
    return free and (first is None or st.lane_id == first)


async def send(bus, cmd: JobCommand, wait_s: float) -> str:
    """Send ``cmd`` (once: a start is not repeated) and wait up to ``wait_s`` for ``nav/state`` to
    show it; returns what it said ("" when nothing did)."""
    from vinenav.runtime.estop import put_until_shown

    return await put_until_shown(bus, JOB, cmd, lambda st: shown(cmd, st), wait_s)


async def watch(bus, out: Path | None, count: int | None = None, say=print) -> int:
    """Help requests as they come, each said and its frame saved as ``help-<stamp>.jpg`` in ``out``."""
    sub = bus.subscribe(HELP, depth=HELP.depth)
    n = 0
    while count is None or n < count:
        req = await sub.recv()
        n += 1
        frame = ""
        if out is not None and req.jpeg:
            out.mkdir(parents=True, exist_ok=True)
            path = out / f"help-{req.stamp_ns}.jpg"
            path.write_bytes(bytes(req.jpeg))
            frame = f"; the {req.camera} frame: {path}"
        elif req.jpeg:
            frame = f"; a {req.camera} frame of {len(req.jpeg)} bytes (-o DIR keeps it)"
        say(f"HELP {req.lane_id}: {req.reason}{frame}  (answer: vinenav job resume, or drive it on teleop/cmd_vel)")
    return n


def main(args: argparse.Namespace) -> int:
    from vinenav.runtime.service import run_tool

    if args.action == "start" and args.skip < 0:
        print(f"vinenav job start: --skip {args.skip}: must be 0 or more", file=sys.stderr)
        return 2

    async def run(bus) -> int:
        if args.action == "watch":
            print("waiting for help requests (Ctrl-C ends it)", flush=True)
            await watch(bus, Path(args.output) if args.output else None, args.count)
            return 0
        cmd = JobCommand(action=args.action, source=args.source, lanes=getattr(args, "lanes", "") or "",
                         skip=getattr(args, "skip", 0) or 0, weights=getattr(args, "weights", "") or "")
        said = await send(bus, cmd, args.wait)
        print(f"job {args.action} from {args.source} sent on {JOB.key()}; "
              + (f"nav/state: {said}" if said else f"no nav/state showed it within {args.wait:g} s "
                 "(no planner with --field running, or not reached)"))
        return 0 if said else 1

    return run_tool("job", run)


def arguments_job(s: argparse.ArgumentParser) -> None:
    sub = s.add_subparsers(dest="action", metavar="ACTION", required=True)
    for name, text in (("start", "a new lane sequence (the robot where it stands, at its first lane)"),
                       ("pause", "hold the robot at zero, the sequence kept"),
                       ("resume", "carry on after a pause, or answer a help request"),
                       ("abort", "hold the robot at zero until a new start")):
        t = sub.add_parser(name, help=text)
        t.add_argument("--source", default="basestation", help="who sends it (default basestation)")
        t.add_argument("--wait", type=float, default=3.0, metavar="S", help="wait this long for nav/state to show it")
        if name == "start":
            t.add_argument("--lanes", default="all", help="A-B in driving order (default all)")
            t.add_argument("--skip", type=int, default=0, help="lanes left out at each switch")
            t.add_argument("--weights", default="", help="other weights for the path network (a file on the robot)")
    t = sub.add_parser("watch", help="help requests as they come: reason, lane, the frame")
    t.add_argument("-o", "--output", help="folder for the frames (help-<stamp>.jpg)")
    t.add_argument("--count", type=int, default=None, help="end after this many")


def run_job(args: argparse.Namespace) -> int:
    return main(args)
