"""The stop below the planner: ``estop`` latched per source, and the base station's dead-man.

Every base (the Husky driver, the simulator's base, the ROS 2 gateway) holds a ``StopGuard`` and
asks it each control tick whether to hold the wheels at zero, whatever ``cmd_vel`` says:

- an ``estop`` message with ``engaged`` true stops the robot for its ``source`` (no source: the
  source ``unnamed``); only a release (``engaged`` false) from the same source lifts it, and a
  release is taken only from a message that says it is valid. Two sources that stop need two
  releases; a release from a source that holds nothing changes nothing.
- with ``deadman_s`` (``--deadman S`` on the base; off by default) the base station's heartbeat
  (``basestation/heartbeat``, sent by ``vinenav estop --heartbeat``) missing for S seconds, or
  never heard within S seconds of the start, stops the robot for the source ``deadman``. The
  guard publishes that stop on ``estop``, so that the planner shows it and recordings keep it.
  Heartbeats that come back do not move the robot again: a person releases it once the link
  is back (``vinenav estop --release --source deadman``).

The planner holds a ``StopLatch`` of its own in the control loop (``runtime/control.py``): it
publishes zero commands while a stop holds, says so in ``nav/state`` (``estop``: the sources),
and after the release starts again from zero speed within its rate limits.

``vinenav estop [--release] [--source NAME] [--reason TEXT]`` sends a stop (or its release) from
any machine on the robot's Zenoh network: at the base station with its certificate,
``vinenav --zenoh-config certs/basestation.json5 estop``. It waits up to ``--wait`` seconds for
``nav/state`` to show the stop (or its release) and says what it saw. ``vinenav estop
--heartbeat`` stays running at the base station and sends the heartbeat a robot run with
``--deadman`` needs (docs/safety.md says when to turn the dead-man on).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
import time
from dataclasses import dataclass, field

from schemas import ESTOP, HEARTBEAT, NAV_STATE, EStop, Heartbeat

log = logging.getLogger("vinenav.estop")

UNNAMED = "unnamed"
DEADMAN = "deadman"
BASE_STATION = "basestation"


@dataclass
class StopLatch:
    """The stops that hold, one per source (``held``: source -> the message that engaged it)."""

    held: dict[str, EStop] = field(default_factory=dict)

    def apply(self, msg: EStop) -> bool:
        """Take one ``estop`` message; True when it changed what holds."""
        source = msg.source or UNNAMED
        if msg.engaged:
            new = source not in self.held
            self.held[source] = msg
            return new
        if not msg.valid:  # a release must say it is meant
            return False
        return self.held.pop(source, None) is not None

    @property
    def stopped(self) -> bool:
        return bool(self.held)

    def sources(self) -> list[str]:
        return sorted(self.held)

    def why(self) -> str:
        """"" when nothing holds, else each source with its reason."""
        return "; ".join(f"{s}: {m.reason}" if m.reason else s for s, m in sorted(self.held.items()))


class StopGuard:
    """A base's stop: the ``estop`` latch and, with ``deadman_s``, the base station's heartbeat.
    ``check()`` each control tick gives why the wheels are held at zero ("" when they are not)."""

    def __init__(self, bus, deadman_s: float | None = None, name: str = "base"):
        if deadman_s is not None and not deadman_s > 0:
            raise ValueError(f"--deadman {deadman_s:g}: the seconds without a heartbeat must be > 0")
        self.name, self.clock, self.deadman_s = name, bus.clock, deadman_s
        self.latch = StopLatch()
        self.stops = bus.subscribe(ESTOP, depth=ESTOP.depth)
        self.beats = bus.subscribe(HEARTBEAT) if deadman_s else None
        self.pub = bus.publisher(ESTOP) if deadman_s else None
        self.since_ns = bus.clock.now_ns()
        self.last_why = ""

    @property
    def stopped(self) -> bool:
        """Whether a stop held at the last ``check``."""
        return self.latch.stopped

    def check(self) -> str:
        for m in self.stops.drain():
            if self.latch.apply(m):
                verb = "engaged" if m.engaged else "released"
                log.warning("%s: e-stop %s by %s%s", self.name, verb, m.source or UNNAMED,
                            f" ({m.reason})" if m.reason else "")
        if self.beats is not None:
            self._deadman()
        why = self.latch.why()
        if why != self.last_why:
            if why:
                log.warning("%s: wheels held at zero: %s", self.name, why)
            else:
                log.info("%s: every stop released: commands taken again", self.name)
            self.last_why = why
        return why

    def _deadman(self) -> None:
        self.beats.poll()
        now = self.clock.now_ns()
        heard = self.beats.latest_received_ns
        silent_s = (now - (self.since_ns if heard is None else heard)) / 1e9
        if silent_s > self.deadman_s and DEADMAN not in self.latch.held:
            what = "no heartbeat yet" if heard is None else "heartbeat lost"
            msg = EStop(stamp_ns=now, engaged=True, source=DEADMAN,
                        reason=f"base station {what} ({silent_s:.1f} s, dead-man {self.deadman_s:g} s)")
            self.latch.apply(msg)
            self.pub.publish(msg)


def deadman_argument(s: argparse.ArgumentParser) -> None:
    s.add_argument("--deadman", type=float, default=None, metavar="S",
                   help="stop when the base station's heartbeat (vinenav estop --heartbeat) is missing for S "
                        "seconds; released by 'vinenav estop --release --source deadman' (default: off)")


# ---------------------------------------------------------------------------- the command


async def put_until_shown(bus, topic, msg, shown, wait_s: float, repeat_s: float | None = None) -> str:
    """Publish ``msg`` on ``topic`` (again every ``repeat_s`` while waiting, where the receiver takes
    a repeat once) and wait up to ``wait_s`` for a ``nav/state`` for which ``shown(state)``; returns
    what that state said ("" when none came). ``vinenav estop`` and ``vinenav job`` both wait so."""
    states = bus.subscribe(NAV_STATE, depth=16)
    pub = bus.publisher(topic)
    await asyncio.sleep(0.3)  # let the session join the mesh before the first put
    pub.publish(msg)
    deadline = next_put = time.monotonic() + wait_s
    if repeat_s:
        next_put = time.monotonic() + repeat_s
    while (left := deadline - time.monotonic()) > 0:
        try:
            st = await asyncio.wait_for(states.recv(), min(left, max(next_put - time.monotonic(), 0.01)))
            if shown(st):
                return f"{st.state.name} {st.lane_id}: {st.reason}"
        except TimeoutError:
            pass
        if repeat_s and time.monotonic() >= next_put:
            pub.publish(msg)
            next_put = time.monotonic() + repeat_s
    return ""


async def send(bus, engaged: bool, source: str, reason: str, wait_s: float) -> str:
    """Send the stop (or its release; again every 0.2 s while waiting: a latch takes the same
    message once) and wait up to ``wait_s`` for ``nav/state`` to show it."""
    return await put_until_shown(bus, ESTOP, EStop(engaged=engaged, source=source, reason=reason),
                                 lambda st: (source in st.estop) == engaged, wait_s, repeat_s=0.2)


async def heartbeat(bus, source: str, rate_hz: float, count: int | None = None) -> int:
    pub = bus.publisher(HEARTBEAT)
    n = 0
    while count is None or n < count:
        pub.publish(Heartbeat(source=source))
        n += 1
        await asyncio.sleep(1.0 / rate_hz)
    return n


def main(args: argparse.Namespace) -> int:
    from vinenav.runtime.service import run_tool

    source = args.source.strip()
    if not source or "/" in source:
        print(f"vinenav estop: --source {args.source!r}: a name without '/'", file=sys.stderr)
        return 2

    async def run(bus) -> int:
        if args.heartbeat:
            print(f"heartbeat of {source} at {HEARTBEAT.rate_hz:g} Hz on {HEARTBEAT.key()} (Ctrl-C ends it; "
                  "a robot with --deadman then stops)", flush=True)
            await heartbeat(bus, source, HEARTBEAT.rate_hz, args.count)
            return 0
        shown = await send(bus, not args.release, source, args.reason, args.wait)
        what = "release" if args.release else "stop"
        print(f"{what} from {source} sent on {ESTOP.key()}; " + (f"nav/state: {shown}" if shown else
              f"no nav/state showed it within {args.wait:g} s (no planner running, or not reached)"))
        return 0 if shown or args.wait == 0 else 1

    return run_tool("estop", run)


def arguments_estop(s: argparse.ArgumentParser) -> None:
    s.add_argument("--release", action="store_true", help="release the stop this source engaged")
    s.add_argument("--source", default=BASE_STATION, help=f"who stops (default {BASE_STATION}); a release lifts "
                   "only the same source's stop")
    s.add_argument("--reason", default="", help="said in nav/state and the logs")
    s.add_argument("--wait", type=float, default=3.0, metavar="S",
                   help="wait this long for nav/state to show it (default 3; exit 1 if it does not)")
    s.add_argument("--heartbeat", action="store_true", help="stay running, sending the base station's heartbeat "
                   "(for a robot run with --deadman)")
    s.add_argument("--count", type=int, default=None, help=argparse.SUPPRESS)  # tests: heartbeats, then end


def run_estop(args: argparse.Namespace) -> int:
    return main(args)
