"""``vinenav bench perception``: the path network per camera frame, as the service runs it.

One 640x480 RGB-D frame of the crt preset (mid-lane) goes through ``PathModel.detect`` (resize
to the network input, normalization, inference, path extraction) again and again:
- the deployed configuration: ONNX Runtime at the weights' input size (``fps``, ``p50_ms``,
  ``p99_ms``);
- side by side, the baseline: torch eager at 640x480, the paper's input (``baseline_fps``);
- for reference, torch eager at the deployed input size.
Latencies per frame on this machine's two cores; the last line printed is one JSON object.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np


def _run(model, rgb, depth, cam, n: int) -> np.ndarray:
    model.detect(rgb, depth, cam)  # warm up
    t = []
    for _ in range(n):
        t0 = time.perf_counter()
        model.detect(rgb, depth, cam)
        t.append(time.perf_counter() - t0)
    return np.array(t) * 1e3


def main(weights: str | None = None, frames: int = 200) -> int:
    from vinenav.geometry.camera_model import CameraModel
    from vinenav.model.infer import PathModel
    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.spec import load_spec

    sim = Simulator(load_spec("crt"), SimOptions(start_lane=2, start_x_m=40.0))
    (f,) = sim.frames(["front"])
    sim.close()
    rgb, depth = f.rgb.array(), f.depth.array()
    cam = CameraModel.of(f.intrinsics, sim.robot.cameras["front"])
    dep = PathModel(weights, "onnx")
    print(f"bench perception: {frames} frames through ONNX Runtime at {dep.input}, then torch eager at 640x480 "
          f"and at {dep.input}", file=sys.stderr, flush=True)
    t_dep = _run(dep, rgb, depth, cam, frames)
    base = PathModel(weights, "torch", size=(640, 480))
    t_base = _run(base, rgb, depth, cam, max(10, frames // 10))
    eager = PathModel(weights, "torch")
    t_eager = _run(eager, rgb, depth, cam, max(20, frames // 4))
    fps = 1e3 / float(np.mean(t_dep))
    res = {"bench": "perception", "backend": "onnx", "input": dep.input, "fps": round(fps, 1),
           "p50_ms": round(float(np.percentile(t_dep, 50)), 2), "p99_ms": round(float(np.percentile(t_dep, 99)), 2),
           "baseline": "torch eager 640x480", "baseline_fps": round(1e3 / float(np.mean(t_base)), 2),
           "baseline_p50_ms": round(float(np.percentile(t_base, 50)), 1),
           "torch_eager_same_input_fps": round(1e3 / float(np.mean(t_eager)), 1), "frame": "640x480"}
    print(f"  onnx {dep.input}: {res['fps']} frames/s (p50 {res['p50_ms']} ms, p99 {res['p99_ms']} ms); torch eager "
          f"640x480: {res['baseline_fps']} frames/s; torch eager {dep.input}: {res['torch_eager_same_input_fps']} frames/s",
          file=sys.stderr, flush=True)
    print(json.dumps(res), flush=True)
    return 0
