"""``vinenav bench bev``: what the flat-ground homography costs on slopes and ditches, against
lifting the path pixels with the depth image.

On the crt preset (10 deg across the lanes, 1.5 deg along, a tractor ditch at 70 m) the robot
stands at poses along a lane, a little off the centre line and turned a few degrees. The true
centre line (its real terrain height) is projected into the front camera from the true pose;
those pixels go back to the ground in base_link twice: by the flat-ground homography of the
mount, and by the rendered depth (D435-like noise). A robust line through each gives heading
and offset; the errors against the true line (base_link) are reported per pose group: "slope"
(the plain lane) and "ditch" (the ditch within 8 m ahead). Pixels up to 10 m (the depth range).
Last line: one JSON object.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np


def main() -> int:
    from vinenav.experiments.tracking import truth_path
    from vinenav.geometry.camera_model import (
        CameraModel,
        clip_near,
        clip_to_image,
        pixels_to_base_by_depth,
        pixels_to_ground,
    )
    from vinenav.geometry.frames import rpy_matrix
    from vinenav.learning.labelcheck import sample_polyline
    from vinenav.model.path import robust_line
    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.spec import load_spec

    spec = load_spec("crt")
    sim = Simulator(spec, SimOptions(start_lane=2, start_x_m=40.0))
    f = sim.field
    k = 2
    rng = np.random.default_rng(0)
    ditch = spec.ditches[0].at_m
    rows = {"slope": {"homography": [], "depth": []}, "ditch": {"homography": [], "depth": []}}
    cam = None
    try:
        for x in np.concatenate([np.arange(20.0, 100.0, 2.0), np.arange(60.25, 70.0, 0.5)]):
            dy, dyaw = rng.uniform(-0.25, 0.25), math.radians(rng.uniform(-8, 8))
            e, n = f.to_enu(x, f.lane_center_y(k) + dy)
            sim.base.place(float(e), float(n), f.yaw + dyaw)
            (fr,) = sim.frames(["front"])
            s = sim.base.state
            if cam is None:
                cam = CameraModel.of(fr.intrinsics, sim.robot.cameras["front"])
            # the true centre line, 1..12 m ahead, on the real terrain
            xs = np.linspace(x - 2, x + 14, 160)
            cx, cy = f.to_enu(xs, np.full_like(xs, f.lane_center_y(k)))
            z = f.terrain.height(xs, np.full_like(xs, f.lane_center_y(k)))
            pc = cam.world_to_camera(np.column_stack([cx, cy, z]), np.array([s.e, s.n, s.z]), rpy_matrix(s.roll, s.pitch, s.yaw))
            pieces = [q for p in clip_near(pc, 0.5) for q in clip_to_image(cam.project(p), cam.width, cam.height)]
            uv = sample_polyline(pieces, 4.0)
            psi_t, c_t = truth_path(f, k, s.e, s.n, s.yaw)
            depth = fr.depth.array().astype(np.float32) / 1000.0
            group = "ditch" if 0 < ditch - x < 8 else "slope"
            flat, ok_f = pixels_to_ground(cam, uv)
            lifted, ok_d = pixels_to_base_by_depth(cam, uv, depth)
            for name, pts, ok in (("homography", flat, ok_f), ("depth", lifted[:, :2], ok_d)):
                ok = ok & (np.hypot(pts[:, 0], pts[:, 1]) <= 10.0)
                if ok.sum() < 6:
                    continue
                m, c, _ = robust_line(pts[ok, 0], pts[ok, 1], k=0.1)
                rows[group][name].append((abs(math.degrees(math.atan(m) - psi_t)), abs(c - c_t)))
    finally:
        sim.close()
    out = {"bench": "bev", "preset": "crt"}
    for g, by in rows.items():
        for name, vals in by.items():
            a = np.array(vals) if vals else np.full((1, 2), np.nan)
            out[f"{g}_{name}_heading_err_deg"] = round(float(np.mean(a[:, 0])), 3)
            out[f"{g}_{name}_offset_err_m"] = round(float(np.mean(a[:, 1])), 4)
            out[f"{g}_poses"] = len(vals)
    print("flat-ground homography vs depth, path pixels up to 10 m (mean |error| of the fitted line):",
          file=sys.stderr)
    for g in rows:
        print(f"  {g:<6} ({out[f'{g}_poses']} poses): homography {out[f'{g}_homography_heading_err_deg']:.2f} deg, "
              f"{out[f'{g}_homography_offset_err_m']:.3f} m; depth {out[f'{g}_depth_heading_err_deg']:.2f} deg, "
              f"{out[f'{g}_depth_offset_err_m']:.3f} m", file=sys.stderr)
    print(json.dumps(out), flush=True)
    return 0
