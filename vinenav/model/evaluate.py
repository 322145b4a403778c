"""``vinenav evaluate-detection --vineyard SPEC``: the paper's Table 1 in the simulator.

The robot stands mid-lane and turns 360 deg in place; for every front frame the detected path's
heading (path.py, in base_link) is compared with the true heading of the robot to the lane
(``sim/truth`` against the lane direction, either way along the lane). The table gives the mean
absolute deviation per bin of the true heading, [-25,-15), [-15,-5), [-5,5), [5,15), [15,25]
degrees, and how often a path was found at all. Robot heading h to the lane means the lane
appears at -h in base_link; the deviation is (-detected) - h.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from vinenav import cliargs

BINS = [(-25, -15), (-15, -5), (-5, 5), (5, 15), (15, 25)]
BIN_NAMES = ["[-25,-15)", "[-15,-5)", "[-5,5)", "[5,15)", "[15,25]"]
WRONG_DEG, WRONG_M = 5.0, 0.25  # a path accepted this far off is a wrong path the robot would drive


def _bin(h_deg: float) -> int:
    for k, (a, b) in enumerate(BINS):
        if a <= h_deg < b or (k == len(BINS) - 1 and h_deg == b):
            return k
    return -1


def evaluate(spec_arg: str, model, rate_radps: float = 0.25, lane: int | None = None, size=(640, 480),
             worst: int = 0, out_dir: str | None = None, zero_depth: bool = False, off_centre_m: float = 0.0) -> dict:
    """Table 1 on one vineyard; ``zero_depth``: the network is given depth all zeros (a D435 that
    lost depth in the sun); ``off_centre_m``: the robot turns that far left of the lane's centre
    line (negative: right) instead of on it, where a path drawn straight ahead of the robot is off
    by as much."""
    from vinenav.geometry.camera_model import CameraModel
    from vinenav.mapping.geo import wrap_angle
    from vinenav.model.quality import acceptance_floor, usable
    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.spec import load_spec

    spec = load_spec(spec_arg)
    k = lane if lane is not None else spec.lanes // 2
    sim = Simulator(spec, SimOptions(width=size[0], height=size[1], start_lane=k, start_x_m=spec.line_length_m / 2))
    lane_yaw = sim.field.yaw
    if off_centre_m:
        if abs(off_centre_m) > spec.lane_width_m / 2 - 0.5:
            sim.close()
            raise ValueError(f"--off-centre {off_centre_m:g} m: the lane is {spec.lane_width_m:.2f} m wide (at most "
                             f"{spec.lane_width_m / 2 - 0.5:.2f} m off its centre line, clear of the vines)")
        e, n = sim.field.to_enu(spec.line_length_m / 2, sim.field.lane_center_y(k) + off_centre_m)
        sim.base.place(float(e), float(n), lane_yaw)
    yaw0 = sim.base.state.yaw
    cam = None
    rows: list[tuple[float, float, bool, float, float]] = []
    judged: list[tuple[bool, bool]] = []
    cal = getattr(model, "calibration", None)
    # the floor of these frames' regime (colour-only where depth is zeroed and the calibration has one)
    floor = acceptance_floor(cal) if cal is None else cal.regime({"depth_valid": 0.0 if zero_depth else 1.0}).floor
    keep: list[tuple[float, int, np.ndarray, np.ndarray, object, float]] = []
    turned = 0.0
    last = yaw0
    try:
        while turned < 2 * math.pi:
            (f,) = sim.frames(["front"])
            s = sim.base.state
            if cam is None:
                cam = CameraModel.of(f.intrinsics, sim.robot.cameras["front"])
            rel = float(wrap_angle(s.yaw - lane_yaw))
            if abs(rel) > math.pi / 2:  # facing the lane the other way
                rel = float(wrap_angle(rel + math.pi))
            h = math.degrees(rel)
            if _bin(h) >= 0:
                depth = f.depth.array()
                path, heat = model.detect(f.rgb.array(), np.zeros_like(depth) if zero_depth else depth, cam)
                det = -math.degrees(path.heading_rad) if path.found else float("nan")
                # as the navigator takes it: at or above the floor; wrong: 5 deg or 0.25 m off
                xf, yf = (float(v) for v in sim.field.to_field(s.e, s.n))
                psi = float(wrap_angle(s.yaw - lane_yaw))
                true_off = (sim.field.lane_center_y(k) - yf) / math.cos(psi)
                rows.append((h, det, path.found, path.confidence, path.offset_m - true_off if path.found else math.nan))
                acc = usable(path)  # the navigator's one judgement (quality.usable)
                bad = acc and (abs(det - h) > WRONG_DEG or abs(path.offset_m - true_off) > WRONG_M)
                judged.append((acc, bad))
                if worst and path.found:
                    dev = abs(det - h)
                    keep.append((dev, len(rows) - 1, f.rgb.array().copy(), heat, path, h))
                    keep.sort(key=lambda t: -t[0])
                    del keep[worst:]
            sim.tick(0.0, rate_radps)
            turned += abs(float(wrap_angle(sim.base.state.yaw - last)))
            last = sim.base.state.yaw
    finally:
        sim.close()
    out = {"vineyard": spec.name, "lane": f"L{k + 1}", "off_centre_m": off_centre_m,
           "input": getattr(model, "input", ""), "backend": getattr(model, "backend", ""),
           "depth": "zeroed" if zero_depth else "as rendered", "floor": round(float(floor), 3),
           "calibrated": cal is not None, **_per_bin(rows, judged)}
    if worst and out_dir:
        out["worst"] = _write_worst(keep, Path(out_dir), spec.name)
    return out


def _per_bin(rows: list[tuple[float, float, bool, float, float]], judged: list[tuple[bool, bool]]) -> dict:
    """Per bin of the true heading: the mean absolute heading deviation of the paths found (deg),
    their mean absolute offset error (m), the frames, and the shares found and accepted, and the
    wrong paths accepted."""
    arr = np.array(rows, dtype=float) if rows else np.zeros((0, 5))
    jj = np.array(judged, dtype=bool).reshape(-1, 2)
    out: dict = {"bins": BIN_NAMES, "mean_abs_dev_deg": [], "mean_abs_offset_err_m": [], "frames": [], "found": [],
                 "accepted": [], "wrong_accepted": []}
    for b in range(len(BINS)):
        sel = np.array([_bin(h) == b for h in arr[:, 0]], bool) if len(arr) else np.zeros(0, bool)
        found = sel & (arr[:, 2] > 0) if len(arr) else sel
        dev = np.abs(arr[found, 1] - arr[found, 0]) if found.any() else np.array([np.nan])
        out["mean_abs_dev_deg"].append(round(float(np.nanmean(dev)), 2) if found.any() else None)
        out["mean_abs_offset_err_m"].append(round(float(np.nanmean(np.abs(arr[found, 4]))), 3) if found.any() else None)
        out["frames"].append(int(sel.sum()))
        out["found"].append(round(float(found.sum() / max(sel.sum(), 1)), 3))
        out["accepted"].append(round(float(jj[sel, 0].sum() / max(sel.sum(), 1)), 3) if len(jj) else 0.0)
        out["wrong_accepted"].append(int(jj[sel, 1].sum()) if len(jj) else 0)
    return out


def _write_worst(keep, folder: Path, name: str) -> list[str]:
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    files = []
    for j, (dev, i, rgb, heat, path, h) in enumerate(keep):
        hh, ww = rgb.shape[:2]
        bgr = np.ascontiguousarray(rgb[:, :, ::-1])
        hm = cv2.resize((heat * 255).astype(np.uint8), (ww, hh), interpolation=cv2.INTER_LINEAR)
        a = (hm.astype(np.float32) / 255 * 0.6)[:, :, None]
        over = (bgr * (1 - a) + cv2.applyColorMap(hm, cv2.COLORMAP_JET) * a).astype(np.uint8)
        for u, v in zip(path.u_px, path.v_px):
            cv2.circle(over, (int(round(u)), int(round(v))), 2, (255, 255, 255), -1)
        txt = f"{name}: true heading {h:+.1f} deg, detected {-math.degrees(path.heading_rad):+.1f} deg (|dev| {dev:.1f})"
        cv2.putText(over, txt, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 4, cv2.LINE_AA)
        cv2.putText(over, txt, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2, cv2.LINE_AA)
        p = folder / f"worst_{name}_{j}.png"
        cv2.imwrite(str(p), cv2.resize(np.hstack([bgr, over]), (ww * 4 // 3, hh * 2 // 3), interpolation=cv2.INTER_AREA))
        files.append(str(p))
    return files


def render(results: list[dict]) -> str:
    lines = ["Path detection in a 360 deg in-place turn mid-lane: mean absolute heading deviation (deg)",
             "by robot heading to the lane (deg); in brackets the share of frames with a path found",
             f"{'vineyard':<9}" + "".join(f"{b:>16}" for b in BIN_NAMES)]
    for r in results:
        cells = [f"{'-' if v is None else f'{v:.2f}'} ({100 * fnd:.0f}%)" for v, fnd in zip(r["mean_abs_dev_deg"], r["found"])]
        lines.append(f"{r['vineyard']:<9}" + "".join(f"{c:>16}" for c in cells))
    for r in results:
        if r.get("off_centre_m"):
            lines.append(f"{r['vineyard']}: {r['off_centre_m']:+g} m off the centre line; mean absolute offset error (m) "
                         + ", ".join("-" if v is None else f"{v:.2f}" for v in r["mean_abs_offset_err_m"]))
    for r in results:
        if "accepted" in r:
            lines.append(f"{r['vineyard']}: accepted at the {'calibrated' if r['calibrated'] else 'constant'} floor "
                         f"{r['floor']:g} in " + ", ".join(f"{100 * a:.0f}%" for a in r["accepted"])
                         + f" of each bin's frames; wrong paths accepted (over {WRONG_DEG:g} deg or {WRONG_M:g} m): "
                         + str(sum(r["wrong_accepted"])))
    return "\n".join(lines)


def _evaluate_task(v: str, weights: str | None, backend: str, rate: float, worst: int, out_dir: str | None,
                   zero_depth: bool, off_centre_m: float) -> dict:
    """Table 1 of one vineyard as a Ray task (its own network)."""
    from vinenav.model.infer import PathModel

    print(f"evaluate-detection: {v} ...", file=sys.stderr, flush=True)
    return evaluate(v, PathModel(weights, backend), rate, worst=worst, out_dir=out_dir, zero_depth=zero_depth,
                    off_centre_m=off_centre_m)


def main(vineyards: list[str], weights: str | None, backend: str, as_json: bool, worst: int = 0,
         out_dir: str | None = None, rate: float = 0.25, zero_depth: bool = False, off_centre_m: float = 0.0,
         ray: str | None = None) -> int:
    from vinenav.model.infer import PathModel
    from vinenav.runtime.cluster import ClusterError, run_tasks
    from vinenav.sim.spec import SpecError, load_spec

    try:
        model = PathModel(weights, backend)
        if ray:  # every vineyard a task: the specs checked here first
            for v in vineyards:
                load_spec(v)
            results = run_tasks(_evaluate_task, [(v, weights, backend, rate, worst, out_dir, zero_depth, off_centre_m)
                                                 for v in vineyards], ray)
        else:
            results = []
            for v in vineyards:
                print(f"evaluate-detection: {v} ...", file=sys.stderr, flush=True)
                results.append(evaluate(v, model, rate, worst=worst, out_dir=out_dir, zero_depth=zero_depth,
                                        off_centre_m=off_centre_m))
    except (SpecError, FileNotFoundError, ValueError, ClusterError) as e:
        print(f"vinenav evaluate-detection: {e}", file=sys.stderr)
        return 2
    print(render(results) + ("\n(depth zeroed)" if zero_depth else ""))
    for r in results:
        for f in r.get("worst", []):
            print(f"  worst case: {f}")
    if as_json:
        print(json.dumps(results if len(results) > 1 else results[0]))
    return 0


# ---------------------------------------------------------------------------- the command line


def arguments_evaluate_detection(s: argparse.ArgumentParser) -> None:
    s.add_argument("--vineyard", default="crt", help="preset(s) or spec file(s), comma-separated (default crt)")
    s.add_argument("--weights", help="WEIGHTS.pt or MODEL.onnx (default: the packaged weights)")
    s.add_argument("--backend", choices=cliargs.BACKENDS, default="onnx")
    s.add_argument("--rate", type=float, default=0.15, help="turn rate, rad/s (default 0.15)")
    s.add_argument("--worst", type=int, default=0, metavar="N", help="write overlays of the N worst frames to -o")
    s.add_argument("-o", "--output", help="folder for the worst-case overlays")
    s.add_argument("--json", action="store_true", help="also print the results as JSON (last line)")
    s.add_argument("--zero-depth", action="store_true", help="give the network depth all zeros (depth lost outdoors)")
    s.add_argument("--off-centre", type=float, default=0.0, metavar="M", help="turn M metres left of the lane's centre "
                   "line (negative: right) instead of on it: a path drawn straight ahead is off by as much")
    from vinenav.runtime.cluster import ray_argument

    ray_argument(s)


def run_evaluate_detection(args: argparse.Namespace) -> int:
    evaluate = main

    if args.worst and not args.output:
        args.parser.error("--worst needs -o FOLDER")
    return evaluate([v.strip() for v in args.vineyard.split(",") if v.strip()], args.weights, args.backend,
                    args.json, args.worst, args.output, args.rate, args.zero_depth, args.off_centre, args.ray)
