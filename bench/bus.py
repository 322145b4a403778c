"""``vinenav bench bus``: 640x480 RGB-D frames between two processes.

Two paths run side by side in the same pair of processes, interleaved frame by frame so both
see the same machine load:
- **runtime**: ``RGBD`` message -> typed publisher (msgpack, written into a shared-memory buffer of
  its pool, ``runtime/shm.py``) -> Zenoh -> bridge into asyncio -> decode -> numpy view; latency = receive time - header ``stamp_ns`` (set at publish, so encoding
  is included);
- **raw**: the same number of bytes -> ``zenoh.Publisher.put`` -> subscriber callback ->
  ``payload.to_bytes()``; latency from an 8-byte send time at the start of the payload.

Both processes read CLOCK_MONOTONIC, which Linux shares across processes. Phase 1 measures
latency at a fixed rate; phase 2 sends back to back and counts what the receiver got per second.
The last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import struct
import subprocess
import sys
import time

import numpy as np
import zenoh

from schemas import RGBD, RGBD_TOPIC, Image, Intrinsics
from vinenav.runtime import (
    ZenohBus,
    ZenohOptions,
    free_local_endpoint,
    open_session,
    run_loop,
    shm,
)

RAW_KEY = "bench/raw"  # not a vinenav topic: the bare-Zenoh baseline
CTL_KEY = "bench/ctl"
W, H = 640, 480
PHASE_LAT, PHASE_TPUT = 1, 2
# the baseline uses the QoS the registry gives camera frames, so only the runtime differs
_RAW_QOS = dict(congestion_control=zenoh.CongestionControl.DROP, priority=zenoh.Priority.DATA,
                reliability=zenoh.Reliability.BEST_EFFORT)


def _frame(i: int) -> RGBD:
    rng = np.random.default_rng(i)
    rgb = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    depth = rng.integers(0, 10000, (H, W), dtype=np.uint16)
    return RGBD(camera="front", frame_id="front_optical", rgb=Image.from_array(rgb, "rgb8"),
                depth=Image.from_array(depth, "16UC1"), intrinsics=Intrinsics())


# ---------------------------------------------------------------- sender (child process)

async def _send(endpoint: str, frames: int, rate_hz: float, seconds: float) -> None:
    bus = ZenohBus(open_session(ZenohOptions(connect=[endpoint])))
    typed = bus.publisher(RGBD_TOPIC, cam="front")
    raw = bus.session.declare_publisher(RAW_KEY, **_RAW_QOS)
    ctl = bus.session.declare_publisher(CTL_KEY, congestion_control=zenoh.CongestionControl.BLOCK)
    template = _frame(0)
    size = len(template.rgb.data) + len(template.depth.data)
    buf = bytearray(os.urandom(size))
    t_wait = time.monotonic() + 10
    while not (typed.matching and raw.matching_status.matching) and time.monotonic() < t_wait:
        await asyncio.sleep(0.05)
    await asyncio.sleep(0.3)

    def put_raw(phase: int) -> None:
        struct.pack_into("<qB", buf, 0, time.monotonic_ns(), phase)
        raw.put(buf)

    def put_typed() -> None:
        typed.publish(template.model_copy())  # unstamped: the publisher stamps it now

    half = 0.5 / rate_hz
    for _ in range(frames):
        put_raw(PHASE_LAT)
        await asyncio.sleep(half)
        put_typed()
        await asyncio.sleep(half)
    await asyncio.sleep(0.3)
    ctl.put(b"tput")
    await asyncio.sleep(0.2)
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        put_typed()
        await asyncio.sleep(0)
    await asyncio.sleep(0.3)
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        put_raw(PHASE_TPUT)
        await asyncio.sleep(0)
    await asyncio.sleep(0.3)
    pool = shm.frames()
    ctl.put(f"done {pool.sent} {pool.fallbacks}".encode())
    await asyncio.sleep(0.3)
    raw.undeclare()
    ctl.undeclare()
    bus.close()


# ---------------------------------------------------------------- receiver (parent process)

async def _receive(endpoint: str, frames: int, rate_hz: float, seconds: float) -> dict:
    bus = ZenohBus(open_session(ZenohOptions(listen=[endpoint])))
    raw_lat: list[int] = []
    raw_tput: list[int] = []
    lat: list[int] = []
    tput: list[int] = []
    phase = {"typed": PHASE_LAT}
    sender_pool: dict[str, int] = {}
    loop = asyncio.get_running_loop()

    async def consume() -> None:
        while True:
            sample = await sub.recv_sample()
            now = time.monotonic_ns()
            msg = sample.msg
            split.append((sample.received_ns - msg.stamp_ns, now - sample.received_ns))
            msg.rgb.array()  # what a consumer does: numpy views of the frame
            msg.depth.array()
            if phase["typed"] == PHASE_LAT:
                lat.append(now - msg.stamp_ns)
            else:
                tput.append(now)

    consumer: asyncio.Task | None = None
    split: list[tuple[int, int]] = []

    def on_raw(sample: zenoh.Sample) -> None:
        data = sample.payload.to_bytes()
        now = time.monotonic_ns()
        t_sent, ph = struct.unpack_from("<qB", data, 0)
        if ph == PHASE_LAT:
            raw_lat.append(now - t_sent)
        else:
            raw_tput.append(now)

    def on_ctl(sample: zenoh.Sample) -> None:
        word = sample.payload.to_bytes()
        if word == b"tput":
            phase["typed"] = PHASE_TPUT
        elif word.startswith(b"done") and consumer is not None:
            sent, fallbacks = (int(x) for x in word.split()[1:3])
            sender_pool.update(shm_frames=sent, shm_fallbacks=fallbacks)
            loop.call_soon_threadsafe(consumer.cancel)

    raw_sub = bus.session.declare_subscriber(RAW_KEY, on_raw)
    ctl_sub = bus.session.declare_subscriber(CTL_KEY, on_ctl)
    sub = bus.subscribe(RGBD_TOPIC, cam="front")
    child = subprocess.Popen([sys.executable, "-m", "bench.bus", "--role", "send", "--endpoint", endpoint,
                              "--frames", str(frames), "--rate", str(rate_hz), "--seconds", str(seconds)])
    consumer = asyncio.create_task(consume())

    async def watch_sender() -> None:
        while child.poll() is None:
            await asyncio.sleep(0.2)
        if child.returncode != 0:
            consumer.cancel()
            raise RuntimeError(f"the sending process failed (exit code {child.returncode})")

    watcher = asyncio.create_task(watch_sender())
    try:
        await asyncio.wait_for(consumer, timeout=60 + frames / rate_hz + 2 * seconds)
    except asyncio.CancelledError:
        if watcher.done() and watcher.exception():
            raise watcher.exception() from None
        # otherwise the sender said done
    finally:
        watcher.cancel()
        child.wait(timeout=60)
        raw_sub.undeclare()
        ctl_sub.undeclare()
        bus.close()

    return _figures(lat, tput, raw_lat, raw_tput, split, frames, rate_hz, sender_pool)


def _figures(lat: list[int], tput: list[int], raw_lat: list[int], raw_tput: list[int], split: list[tuple[int, int]],
             frames: int, rate_hz: float, sender_pool: dict[str, int]) -> dict:
    """The benchmark's JSON: latency percentiles and throughput, typed beside raw."""

    def pct(xs: list[int], q: float) -> float:
        return float(np.percentile(np.asarray(xs) / 1e6, q)) if xs else float("nan")

    def fps(ts: list[int]) -> float:
        return (len(ts) - 1) / ((ts[-1] - ts[0]) / 1e9) if len(ts) > 1 and ts[-1] > ts[0] else 0.0

    split_ms = np.array(split[: len(lat)], dtype=np.float64).reshape(-1, 2) / 1e6
    size = W * H * 3 + W * H * 2
    p50, raw_p50 = pct(lat, 50), pct(raw_lat, 50)
    return {
        "bench": "bus",
        "frame_bytes": size,
        "frames_sent": frames,
        "frames_received": len(lat),
        "raw_frames_received": len(raw_lat),
        "p50_ms": round(p50, 3),
        "p99_ms": round(pct(lat, 99), 3),
        "fps": round(fps(tput), 1),
        "raw_p50_ms": round(raw_p50, 3),
        "raw_p99_ms": round(pct(raw_lat, 99), 3),
        "raw_fps": round(fps(raw_tput), 1),
        "ratio_p50": round(p50 / raw_p50, 3) if raw_p50 > 0 else None,
        # where the runtime's time goes: send -> Zenoh callback, and callback -> decoded in asyncio
        "send_to_callback_p50_ms": round(float(np.percentile(split_ms[:, 0], 50)), 3) if len(split_ms) else None,
        "callback_to_app_p50_ms": round(float(np.percentile(split_ms[:, 1], 50)), 3) if len(split_ms) else None,
        "rate_hz": rate_hz,
        # frames the runtime's publisher wrote into shared memory, and those it sent the ordinary
        # way because its pool was full (VINENAV_SHM_MB)
        **sender_pool,
    }


def main(frames: int = 300, rate_hz: float = 30.0, seconds: float = 3.0) -> int:
    endpoint = free_local_endpoint()
    print(f"bench bus: {frames} frames per path at {rate_hz:g} Hz, then {seconds:g} s back to back per path "
          f"({W}x{H} RGB-D, {(W * H * 5) / 1e6:.2f} MB)", file=sys.stderr, flush=True)
    result = run_loop(_receive(endpoint, frames, rate_hz, seconds))
    print(f"runtime p50 {result['p50_ms']} ms p99 {result['p99_ms']} ms {result['fps']} fps | "
          f"raw p50 {result['raw_p50_ms']} ms p99 {result['raw_p99_ms']} ms {result['raw_fps']} fps",
          file=sys.stderr, flush=True)
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--role", choices=["send"], required=True)
    ap.add_argument("--endpoint", required=True)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--rate", type=float, default=30.0)
    ap.add_argument("--seconds", type=float, default=3.0)
    a = ap.parse_args()
    run_loop(_send(a.endpoint, a.frames, a.rate, a.seconds))
