"""``vinenav bench perception``: the path network per camera frame, as the service runs it.

A drive of the robot's four cameras at 640x480 along the crt preset's second lane, 3 s at 15 Hz
(0.5 m/s, the heading weaving as a tracking controller's does), front and back judged by the
calibration, the side cameras not, as the service does; all in one run and one process, the
plain pass and the assessments timed frame by frame side by side (``_side_by_side``):
- **one plain pass** of the network (resize, normalization, inference: ``PathModel.heatmap``)
  per frame of the drive, in fp32 and in 8 bits (``plain_fp32_ms``, ``plain_ms``);
- **the whole assessment** of the drive's front frames, one stream with their stamps as the
  service gives them (``PathModel.detect``: the pass, the path, its features and p_right, the
  mirrored and turned passes where they are made, ``HoldParams``), in the deployed backend
  (``fps``, ``p50_ms``, ``p99_ms``, ``assessment_ms``) and in fp32; ``assessment_over_plain`` is
  the deployed assessment over the deployed plain pass, ``assessment_over_plain_fp32`` over the
  fp32 pass; ``judged_whole`` the share of the assessed paths whose mirrored and turned passes
  were made for their own frame, ``judged_part`` of those with one of the two made for it (the
  other held); ``assessment_every_frame_ms`` and ``..._over_plain`` the same
  drive with those passes made for every frame (``HoldParams(frames=1)``) beside it;
- **four cameras at 15 Hz**: each 1/15 s a tick of the drive's next four frames through
  ``detect_many`` (one call of the network), paced as the cameras would be, for ``--seconds``;
  the process's CPU time over the wall time and the machine's cores is ``cpu_share_4x15hz``
  (0..1 of the whole machine), with the ticks' p50 and p99 and the rate kept (``rate_4x15hz``:
  15 when the machine keeps up);
- the baseline of the first version, torch eager at 640x480 (the paper's input), and torch eager
  at the deployed input.
The last line printed is one JSON object.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time

import numpy as np

TICK_S = 1.0 / 15.0


DRIVE_S = 3.0


def _ms(fn, n: int) -> np.ndarray:
    """The time of ``n`` calls of ``fn`` (ms), after one as a warm-up."""
    fn()
    t = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return np.array(t) * 1e3


def _drive(cams: tuple[str, ...]) -> list[list[tuple]]:
    """The four cameras along a lane: per tick, ``(rgb, depth, camera model, assessed, camera, stamp)``."""
    from vinenav.geometry.camera_model import CameraModel
    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.spec import load_spec

    sim = Simulator(load_spec("crt"), SimOptions(start_lane=2, start_x_m=30.0))
    ticks, models = [], {}
    try:
        for i in range(round(DRIVE_S / TICK_S)):
            sim.tick(0.5, 0.1 * math.sin(i / 8.0))
            got = sim.frames(list(cams))
            for f, c in zip(got, cams):
                models.setdefault(c, CameraModel.of(f.intrinsics, sim.robot.cameras[c]))
            ticks.append([(f.rgb.array(), f.depth.array(), models[c], c in ("front", "back"), c, f.stamp_ns)
                          for f, c in zip(got, cams)])
    finally:
        sim.close()
    return ticks


def _side_by_side(plain, streams: list, frames: list[tuple], laps: int) -> list[np.ndarray]:
    """Per frame, one after the other: ``plain``'s plain pass, then each model of ``streams``
    assessing it as the next frame of its stream (the frames' stamps, each lap running on from
    the last one's). The machine's speed moves (its clock, its neighbours): timed frame by frame
    together, every figure meets the same machine, and each ratio is of figures measured within a
    few milliseconds of each other."""
    span = frames[-1][5] - frames[0][5] + round(TICK_S * 1e9)
    plain.heatmap(*frames[0][:2])
    for m in streams:
        m.detect(*frames[0][:5])  # warm up, without a stamp: no stream held from it
    times: list[list[float]] = [[] for _ in range(1 + len(streams))]
    for lap in range(laps):
        for f in frames:
            calls = [lambda: plain.heatmap(*f[:2])] + [
                lambda m=m: m.detect(*f[:3], key=f[4], stamp_ns=f[5] + lap * span) for m in streams]
            for k, fn in enumerate(calls):
                t0 = time.perf_counter()
                fn()
                times[k].append(time.perf_counter() - t0)
    return [np.array(t) * 1e3 for t in times]


def _four_cameras(model, ticks: list[list[tuple]], seconds: float) -> dict:
    """Ticks of the four cameras every 1/15 s for ``seconds``: the CPU share and the ticks' time."""
    span = ticks[-1][0][5] - ticks[0][0][5] + round(TICK_S * 1e9)
    model.detect_many(ticks[0])
    times, n = [], max(1, round(seconds / TICK_S))
    c0, w0 = time.process_time(), time.perf_counter()
    due = w0
    for k in range(n):
        lap, i = divmod(k, len(ticks))
        items = [(*f[:5], f[5] + (lap + 1) * span) for f in ticks[i]]
        t0 = time.perf_counter()
        model.detect_many(items)
        times.append(time.perf_counter() - t0)
        due += TICK_S
        rest = due - time.perf_counter()
        if rest > 0:
            time.sleep(rest)
        else:
            due = time.perf_counter()  # behind: the next tick at once, as the cameras' newest frame
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    t = np.array(times) * 1e3
    return {"cpu_share_4x15hz": round(cpu / wall / (os.cpu_count() or 1), 3), "rate_4x15hz": round(n / wall, 1),
            "tick_4x15hz_p50_ms": round(float(np.percentile(t, 50)), 1),
            "tick_4x15hz_p99_ms": round(float(np.percentile(t, 99)), 1)}


def main(weights: str | None = None, frames: int = 200, backend: str = "int8", seconds: float = 10.0) -> int:
    from vinenav.model.infer import HoldParams, PathModel

    cams = ("front", "back", "left", "right")
    ticks = _drive(cams)
    front = [t[0] for t in ticks]
    rgb, depth, cam = front[0][:3]
    laps = max(1, round(frames / len(front)))
    dep, fp32 = PathModel(weights, backend), PathModel(weights, "onnx")
    every = PathModel(weights, backend, hold=HoldParams(frames=1))
    print(f"bench perception: {backend} at {dep.input}: a drive of {len(front)} frames, {laps} times: plain passes "
          f"and assessments, fp32 beside it; then four cameras at 15 Hz for {seconds:.0f} s; then torch eager at "
          f"640x480 and at {dep.input}", file=sys.stderr, flush=True)
    plain, t_dep, t_every = _side_by_side(dep, [dep, every], front, laps)
    judged = dict(dep.judged)
    plain32, t_32 = _side_by_side(fp32, [fp32], front, max(1, laps // 2))
    path, _ = dep.detect(rgb, depth, cam, key="front")
    four = _four_cameras(PathModel(weights, backend), ticks, seconds)
    base = PathModel(weights, "torch", size=(640, 480))
    t_base = _ms(lambda: base.detect(rgb, depth, cam), max(5, frames // 20))
    eager = PathModel(weights, "torch")
    t_eager = _ms(lambda: eager.detect(rgb, depth, cam), max(10, frames // 10))
    mean = lambda t: float(np.mean(t))  # noqa: E731
    res = {"bench": "perception", "backend": backend, "input": dep.input, "frame": "640x480",
           "drive_frames": len(front), "fps": round(1e3 / mean(t_dep), 1),
           "p50_ms": round(float(np.percentile(t_dep, 50)), 2),
           "p99_ms": round(float(np.percentile(t_dep, 99)), 2), "assessed": path.p_right is not None,
           "plain_ms": round(mean(plain), 2), "plain_fp32_ms": round(mean(plain32), 2),
           "assessment_ms": round(mean(t_dep), 2), "assessment_fp32_ms": round(mean(t_32), 2),
           "assessment_over_plain": round(mean(t_dep) / mean(plain), 2),
           "assessment_over_plain_fp32": round(mean(t_dep) / mean(plain32), 2),
           "judged_whole": round(judged["whole"] / max(1, sum(judged.values())), 3),
           "judged_part": round(judged["part"] / max(1, sum(judged.values())), 3),
           "assessment_every_frame_ms": round(mean(t_every), 2),
           "assessment_every_frame_over_plain": round(mean(t_every) / mean(plain), 2),
           **four, "cores": os.cpu_count(),
           "baseline": "torch eager 640x480", "baseline_fps": round(1e3 / mean(t_base), 2),
           "baseline_p50_ms": round(float(np.percentile(t_base, 50)), 1),
           "torch_eager_same_input_fps": round(1e3 / mean(t_eager), 1)}
    print(f"  one plain pass: {res['plain_ms']} ms ({backend}), {res['plain_fp32_ms']} ms (fp32); the whole assessment: "
          f"{res['assessment_ms']} ms ({backend}; p50 {res['p50_ms']}, p99 {res['p99_ms']}), {res['assessment_fp32_ms']} "
          f"ms (fp32): {res['assessment_over_plain']} x the plain pass ({res['assessment_over_plain_fp32']} x the fp32 "
          f"one); {res['judged_whole']:.0%} of the paths with their own mirrored and turned passes, "
          f"{res['judged_part']:.0%} with one of them; with both for "
          f"every frame {res['assessment_every_frame_ms']} ms, {res['assessment_every_frame_over_plain']} x"
          f"\n  four cameras at 15 Hz: {res['cpu_share_4x15hz']:.0%} of the machine's {res['cores']} cores, "
          f"{res['rate_4x15hz']} ticks/s, a tick p50 {res['tick_4x15hz_p50_ms']} ms, p99 {res['tick_4x15hz_p99_ms']} "
          f"ms\n  baseline torch eager 640x480: {res['baseline_fps']} frames/s; torch eager {dep.input}: "
          f"{res['torch_eager_same_input_fps']} frames/s", file=sys.stderr, flush=True)
    print(json.dumps(res), flush=True)
    return 0
