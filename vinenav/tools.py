"""Small inspection commands: ``status``, ``listen``, ``topics``."""

from __future__ import annotations

import asyncio
import json
import sys
import time

from .runtime import Bus, ZenohBus, open_session, run_service
from .schemas import TOPICS, DecodeError, Image, decode, lookup


def status(timeout_s: float = 1.0, as_json: bool = False) -> int:
    async def query() -> list[str]:
        bus = ZenohBus(open_session())
        try:
            await asyncio.sleep(0.3)  # let the session join the mesh before asking
            return await bus.live_services(timeout_s)
        finally:
            bus.close()

    names = asyncio.run(query())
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
        n = 0
        per_key: dict[str, int] = {}
        bad = 0
        t_report = time.monotonic()
        t_end = None if duration_s is None else t_report + duration_s
        while count is None or n < count:
            now = time.monotonic()
            if t_end is not None and now >= t_end:
                break
            try:
                key, payload, _ = await asyncio.wait_for(sub.recv(), 0.25)
            except TimeoutError:
                key = None
            if key is not None:
                try:
                    msg = decode(key, payload)
                except DecodeError as e:
                    bad += 1
                    print(f"malformed: {e}", file=sys.stderr)
                else:
                    n += 1
                    per_key[key] = per_key.get(key, 0) + 1
                    if echo:
                        print(json.dumps({"key": key, **summarize(msg)}, default=str))
            now = time.monotonic()
            if now - t_report >= 1.0 and not echo:
                span = now - t_report
                rates = ", ".join(f"{k} {c / span:.1f} Hz" for k, c in sorted(per_key.items())) or "nothing"
                print(f"{rates}{f' ({bad} malformed)' if bad else ''}", flush=True)
                per_key.clear()
                t_report = now
        print(f"received {n} messages on {keyexpr}{f', {bad} malformed' if bad else ''}", flush=True)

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


__all__ = ["status", "listen", "topics", "lookup"]
