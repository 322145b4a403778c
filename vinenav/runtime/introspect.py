"""Small inspection commands: ``status``, ``listen``, ``topics``."""

from __future__ import annotations

import argparse
import asyncio
import json
import sys

from schemas import TOPICS, DecodeError, Image, decode
from vinenav.runtime import Bus, ZenohBus, ZenohConfigError, open_session, run_service
from vinenav.runtime.bus import SequenceGaps


def status(timeout_s: float = 1.0, as_json: bool = False) -> int:
    async def query() -> list[str]:
        bus = ZenohBus(open_session())
        try:
            await asyncio.sleep(0.3)  # let the session join the mesh before asking
            return await bus.live_services(timeout_s)
        finally:
            bus.close()

    try:
        names = asyncio.run(query())
    except ZenohConfigError as e:  # a config that cannot connect (no router there, a bad certificate)
        print(f"vinenav status: {e}", file=sys.stderr)
        return 2
    if as_json:
        print(json.dumps({"services": names}))
    elif names:
        print("live services:")
        for n in names:
            print(f"  {n}")
    else:
        print("no live services")
    return 0


def summarize(msg) -> dict:
    out = {}
    for k, v in msg:
        if isinstance(v, Image):
            out[k] = f"<{v.width}x{v.height} {v.encoding}>"
        elif hasattr(v, "model_dump"):
            out[k] = v.model_dump()
        elif isinstance(v, list) and len(v) > 8:
            out[k] = f"<{len(v)} values>"
        else:
            out[k] = v
    return out


def listen(keyexpr: str, echo: bool = False, count: int | None = None, duration_s: float | None = None) -> int:
    async def run(bus: Bus) -> None:
        sub = bus.subscribe_raw([keyexpr], depth=256)
        stats = {"n": 0, "bad": 0}
        per_key: dict[str, int] = {}
        gaps = SequenceGaps()
        clock = bus.clock
        t_report = clock.now_ns()
        t_end = None if duration_s is None else t_report + int(duration_s * 1e9)
        try:
            while (count is None or stats["n"] < count) and (t_end is None or clock.now_ns() < t_end):
                try:
                    key, payload, _ = await asyncio.wait_for(sub.recv(), 0.25)
                except TimeoutError:
                    key = None
                if key is not None:
                    try:
                        msg = decode(key, payload)
                    except DecodeError as e:
                        stats["bad"] += 1
                        print(f"malformed: {e}", file=sys.stderr, flush=True)
                    else:
                        stats["n"] += 1
                        per_key[key] = per_key.get(key, 0) + 1
                        gaps.see(key, msg.seq)
                        if echo:
                            print(json.dumps({"key": key, **summarize(msg)}, default=str), flush=True)
                now = clock.now_ns()
                if now - t_report >= 1_000_000_000 and not echo:
                    span = (now - t_report) / 1e9
                    rates = ", ".join(f"{k} {c / span:.1f} Hz" for k, c in sorted(per_key.items())) or "nothing"
                    suffix = f" ({stats['bad']} malformed)" if stats["bad"] else ""
                    print(rates + suffix, flush=True)
                    per_key.clear()
                    t_report = now
        finally:
            bad = f", {stats['bad']} malformed" if stats["bad"] else ""
            print(f"received {stats['n']} messages on {keyexpr}{bad}, {gaps.lost} lost on the way "
                  "(sequence gaps)", flush=True)

    return run_service("listen", run)


def topics(as_json: bool = False) -> int:
    rows = [{
        "key": t.pattern, "message": t.model.__name__, "rate_hz": t.rate_hz, "reliability": t.reliability.value,
        "congestion": t.congestion.value, "priority": t.priority.value, "queue": t.queue.value, "depth": t.depth,
        "recorded": t.record, "doc": t.doc,
    } for t in TOPICS]
    if as_json:
        print(json.dumps(rows))
        return 0
    w = max(len(r["key"]) for r in rows)
    print(f"{'key':<{w}}  {'message':<13} {'Hz':>5}  {'reliability':<11} {'congestion':<10} {'priority':<16} {'queue':<16} rec")
    for r in rows:
        hz = f"{r['rate_hz']:g}" if r["rate_hz"] else "-"
        q = f"{r['queue']}({r['depth']})"
        print(f"{r['key']:<{w}}  {r['message']:<13} {hz:>5}  {r['reliability']:<11} {r['congestion']:<10} "
              f"{r['priority']:<16} {q:<16} {'yes' if r['recorded'] else 'no'}")
    return 0


__all__ = ["status", "listen", "topics"]


# ---------------------------------------------------------------------------- the command line


def arguments_status(s: argparse.ArgumentParser) -> None:
    s.add_argument("--timeout", type=float, default=1.0, help="seconds to wait for answers")
    s.add_argument("--json", action="store_true")


def run_status(args: argparse.Namespace) -> int:
    return status(args.timeout, args.json)


def arguments_listen(s: argparse.ArgumentParser) -> None:
    s.add_argument("keyexpr", help="a registry key or key expression, e.g. cams/*/rgbd")
    s.add_argument("--echo", action="store_true", help="print each message (images summarized)")
    s.add_argument("--count", type=int, help="exit after this many messages")
    s.add_argument("--duration", type=float, help="exit after this many seconds")


def run_listen(args: argparse.Namespace) -> int:
    return listen(args.keyexpr, args.echo, args.count, args.duration)
