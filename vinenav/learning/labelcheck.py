"""``vinenav label-quality RUN.mcap --vineyard DIR``: how exact the automatic labels are, in sim.

The auto label of a frame (RTK fixes, recorded heights, robot description; annotate.py) is
compared with the truth: the lane's centre line of the simulated world (its real terrain
height) projected from the simulator's true pose of that frame (``sim/truth``). The distance is
measured from every pixel along the label's path to the true path; figures are the mean and
95th percentile over all of them, at the recording's resolution.

It also moves the camera mount of the robot description by a calibration error (2 cm along
each axis, 0.2 deg in yaw, pitch and roll) and measures how far the labels move.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from vinenav.geometry.camera_model import CameraModel
from vinenav.geometry.frames import rpy_matrix
from vinenav.learning.annotate import (
    LabelParams,
    LaneGeometry,
    PoseTrack,
    build_lanes,
    label_frame,
    project_lane,
)


def sample_polyline(pieces: list[np.ndarray], step_px: float = 1.0) -> np.ndarray:
    out = []
    for p in pieces:
        for a, b in zip(p[:-1], p[1:]):
            n = max(1, int(math.ceil(np.linalg.norm(b - a) / step_px)))
            t = np.arange(n) / n
            out.append(a + t[:, None] * (b - a))
        out.append(p[-1:])
    return np.vstack(out) if out else np.zeros((0, 2))


def distance_to_polyline(pts: np.ndarray, pieces: list[np.ndarray]) -> np.ndarray:
    """Distance of each point to the nearest segment of the pieces."""
    best = np.full(len(pts), np.inf)
    for p in pieces:
        a, b = p[:-1], p[1:]
        d = b - a
        L2 = np.maximum((d * d).sum(1), 1e-12)
        t = np.clip(((pts[:, None, :] - a[None]) * d[None]).sum(-1) / L2[None], 0, 1)
        q = a[None] + t[..., None] * d[None]
        best = np.minimum(best, np.sqrt(((pts[:, None, :] - q) ** 2).sum(-1)).min(1))
    return best


def true_lanes(field, fm, step_m: float) -> list[LaneGeometry]:
    """Centre lines of the simulated world with the true terrain height, in field-map order."""
    out = []
    for ln in fm.lanes:
        k = int(ln.id[1:]) - 1
        s0, s1 = field.lane_ends(k)
        length = float(np.linalg.norm(s1 - s0))
        s = np.linspace(0, length, max(2, int(math.ceil(length / step_m)) + 1))
        xy = s0[None] + s[:, None] * ((s1 - s0) / length)[None]
        fx, fy = field.to_field(xy[:, 0], xy[:, 1])
        z = field.terrain.height(fx, fy)
        out.append(LaneGeometry(ln, ln.width_m or field.spec.lane_width_m, s, np.column_stack([xy, z]), 1.0))
    return out


MOUNT_ERRORS = [("x +2 cm", "x_m", 0.02), ("y +2 cm", "y_m", 0.02), ("z +2 cm", "z_m", 0.02),
                ("yaw +0.2 deg", "yaw_deg", 0.2), ("pitch +0.2 deg", "pitch_deg", 0.2), ("roll +0.2 deg", "roll_deg", 0.2)]


def measure(mcap: str, vineyard: str, stride: int = 5, params: LabelParams | None = None, camera: str = "front") -> dict:
    from schemas import RGBD_TOPIC, RTK, SIM_TRUTH, decode
    from vinenav.hardware.robot import load_robot
    from vinenav.learning.annotate import AnnotateError
    from vinenav.mapping.fieldmap import load_field_map
    from vinenav.recording.mcapio import read_messages
    from vinenav.sim.field import Field
    from vinenav.sim.spec import load_spec

    params = params or LabelParams()
    vdir = Path(vineyard)
    field = Field(load_spec(vdir / "spec.yaml"))
    fm = load_field_map(vdir / "field.geojson")
    robot = load_robot()
    fixes, truth, frames = [], {}, []
    intr = None
    key = RGBD_TOPIC.key(cam=camera)
    n_frames = 0
    for m in read_messages(mcap):
        if m.key == RTK.key():
            fixes.append(decode(m.key, m.payload))
        elif m.key == SIM_TRUTH.key():
            t = decode(m.key, m.payload)
            truth[t.stamp_ns] = t
        elif m.key == key:
            if n_frames % stride == 0:
                f = decode(m.key, m.payload)
                intr = intr or f.intrinsics
                frames.append(f.stamp_ns)
            n_frames += 1
    if not truth:
        raise AnnotateError(f"{mcap}: no sim/truth; the label check needs a simulated collection")
    if not fixes or intr is None:
        raise AnnotateError(f"{mcap}: needs gps/rtk and {key}")
    track = PoseTrack.from_fixes(fixes, fm.enu, robot.ins.position, params.max_gap_s, params.max_std_m, params.smooth_s)
    lanes = build_lanes(fm, track, params.step_m, params.lane_margin_m)
    truths = true_lanes(field, fm, params.step_m)
    cam = CameraModel.of(intr, robot.cameras[camera])
    mounts = []
    for name, attr, delta in MOUNT_ERRORS:
        mnt = robot.cameras[camera].model_copy(update={attr: getattr(robot.cameras[camera], attr) + delta})
        mounts.append((name, CameraModel.of(intr, mnt)))
    err: list[np.ndarray] = []
    shift: dict[str, list[np.ndarray]] = {name: [] for name, _ in mounts}
    used = 0
    for t in frames:
        pose = track.at(t)
        tr = truth.get(t)
        if pose is None or tr is None:
            continue
        lab = label_frame(cam, lanes, pose[0], pose[1], params)
        if lab.lane < 0 or not lab.visible:
            continue
        p_true = np.array([tr.x_m, tr.y_m, tr.z_m])
        R_true = rpy_matrix(tr.roll_rad, tr.pitch_rad, tr.yaw_rad)
        gt = project_lane(cam, truths[lab.lane], p_true, R_true, params.near_m, params.max_range_m)
        if not gt:
            continue
        pts = sample_polyline(lab.pieces)
        err.append(distance_to_polyline(pts, gt))
        used += 1
        for name, mc in mounts:
            moved = label_frame(mc, lanes, pose[0], pose[1], params)
            if moved.visible:
                shift[name].append(distance_to_polyline(sample_polyline(moved.pieces), lab.pieces))
    if not err:
        raise AnnotateError(f"{mcap}: no frame with the lane in view to check")
    e = np.concatenate(err)
    per_frame = np.array([x.mean() for x in err])
    out = {"frames": used, "path_pixels": int(len(e)), "width": intr.width, "height": intr.height,
           "mean_px": float(e.mean()), "p95_px": float(np.percentile(e, 95)), "max_px": float(e.max()),
           "worst_frame_mean_px": float(per_frame.max()), "mount_errors": {}}
    for name, vals in shift.items():
        v = np.concatenate(vals) if vals else np.zeros(1)
        out["mount_errors"][name] = {"mean_px": float(v.mean()), "p95_px": float(np.percentile(v, 95))}
    return out


def render(r: dict) -> str:
    lines = [f"auto label vs the true lane centre line: {r['frames']} frames, {r['path_pixels']} path pixels "
             f"at {r['width']}x{r['height']}",
             f"  mean {r['mean_px']:.2f} px, p95 {r['p95_px']:.2f} px, max {r['max_px']:.2f} px "
             f"(worst frame mean {r['worst_frame_mean_px']:.2f} px)",
             "camera mount calibration error -> label shift:",
             f"  {'error':<16} {'mean px':>8} {'p95 px':>8}"]
    for name, v in r["mount_errors"].items():
        lines.append(f"  {name:<16} {v['mean_px']:>8.2f} {v['p95_px']:>8.2f}")
    return "\n".join(lines)


def main(mcap: str, vineyard: str, stride: int = 5, as_json: bool = False) -> int:
    from vinenav.learning.annotate import AnnotateError
    from vinenav.mapping.fieldmap import FieldMapError
    from vinenav.sim.spec import SpecError

    try:
        r = measure(mcap, vineyard, stride)
    except (AnnotateError, FieldMapError, SpecError, OSError) as e:
        print(f"vinenav label-quality: {e}", file=sys.stderr)
        return 2
    print(json.dumps(r) if as_json else render(r))
    return 0


# ---------------------------------------------------------------------------- the command line


def arguments_label_quality(s: argparse.ArgumentParser) -> None:
    s.add_argument("recording", help="RUN.mcap of a simulated collection (needs sim/truth)")
    s.add_argument("--vineyard", required=True, help="the vineyard's folder (spec.yaml, field.geojson) from the collection")
    s.add_argument("--stride", type=int, default=5, help="check every Nth frame (default 5)")
    s.add_argument("--json", action="store_true")


def run_label_quality(args: argparse.Namespace) -> int:
    return main(args.recording, args.vineyard, args.stride, args.json)
