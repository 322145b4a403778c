"""The confidence of adapted weights calibrated on their field's own drive (``vinenav adapt``).

A calibration made on random vineyards does not serve weights fine-tuned on one field: fitted to
it they lose the others, and no level keeps the wrong share down there (every path refused). The
field's own RTK drive holds what is needed instead: the frames of the segments held out of the
fine-tune (the dataset's validation blocks), each with its truth from the RTK track (the lane's
heading and offset in base_link, or no lane in view), the excursions giving paths turned off the
lane, the lane ends and turns frames with no lane at all.

Each held-out front frame is run as the navigator runs it (the mirrored and the turned pass, the
novelty where the weights have its statistics), with depth as recorded and with depth zeroed
(the colour-only regime), and every found path judged against the truth as ``vinenav calibrate``
judges it (right within 3 deg and 0.15 m, wrong beyond 5 deg or 0.25 m, or no lane in view).
The held-out blocks are dealt in turn to two halves: the first fits the model, the second sets
the floor and the slow-down and gives the reliability diagram (learning/calibrate.py ``fit``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from vinenav.learning.calibrate import add_judged

BLOCK = 40  # held-out frames dealt to the fit or the levels together (neighbouring frames are alike)


def truth_of(meta: dict) -> list[tuple[float, float]]:
    """(heading, offset) in base_link of the lane the frame's label is of, or none when it is out of
    view. The dataset's ``heading_rad`` is the robot's yaw minus the lane's direction and its
    ``offset_m`` the robot's place left of the centre line: the path the network should find runs
    the other way on both."""
    if not meta.get("visible"):
        return []
    h = -float(meta["heading_rad"])
    return [(h, -float(meta["offset_m"]) / max(math.cos(h), 0.2))]


def collect(model, dataset: str | Path, split: str = "val", say=print) -> dict[str, np.ndarray]:
    """Features and judgements of every found path on ``split`` frames of one front-camera
    dataset, with depth as recorded and zeroed; ``block`` numbers runs of ``BLOCK`` frames."""
    from schemas import Intrinsics
    from vinenav.geometry.camera_model import CameraModel
    from vinenav.hardware.robot import load_robot
    from vinenav.recording.dataset import Dataset

    ds = Dataset(dataset)
    cam = CameraModel.of(Intrinsics(**ds.info["intrinsics"]), load_robot().cameras[ds.info.get("camera", "front")])
    idx = ds.frames(split)
    rows: dict[str, list] = {k: [] for k in ("x", "right", "wrong", "found", "herr", "oerr", "rel_deg", "place",
                                             "zero_depth", "in_view", "block")}
    for j, i in enumerate(idx):
        s = ds.sample(i)
        truths = truth_of(s.meta)
        rgb, depth = np.asarray(s.rgb), np.asarray(s.depth_mm)
        for zero in (False, True):
            path, _ = model.detect(rgb, np.zeros_like(depth) if zero else depth, cam)
            rows["found"].append(path.found)
            rows["zero_depth"].append(zero)
            rows["rel_deg"].append(math.degrees(float(s.meta.get("heading_rad", 0.0))))
            rows["place"].append(0)
            rows["in_view"].append(len(truths))
            rows["block"].append(j // BLOCK)
            add_judged(rows, path, truths)
        if (j + 1) % 200 == 0:
            say(f"  {j + 1}/{len(idx)} held-out frames of {dataset}")
    return {k: np.asarray(v) for k, v in rows.items()}


def halves(d: dict[str, np.ndarray]) -> list[dict[str, np.ndarray]]:
    """The frames of even blocks (to fit on) and of odd ones (to set the levels on)."""
    m = d["block"] % 2 == 0
    return [{k: v[m] for k, v in d.items()}, {k: v[~m] for k, v in d.items()}]


def calibrate_on_drive(weights: str | Path, datasets: list[str | Path], out: str | Path, say=print):
    """Fit, write ``<weights>.calibration.json`` and ``OUT/reliability.png``; returns the calibration."""
    from vinenav.learning.calibrate import fit, reliability_png
    from vinenav.model.infer import PathModel
    from vinenav.model.quality import calibration_path, sha256_of

    model = PathModel(weights, "onnx", calibrated=False)
    model.features = True
    parts = [collect(model, d, say=say) for d in datasets]
    d = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    fit_part, level_part = halves(d)
    cal, res = fit([fit_part, level_part], 1)
    cal.weights_sha256 = sha256_of(weights)
    n = int(d["found"].sum())
    cal.fitted_on = {"drive": ", ".join(str(x) for x in datasets), "frames": len(d["found"]), "paths": n,
                     "model": "monotone", "novelty": model.novelty is not None,
                     "places": f"the drive's held-out blocks, dealt in turn ({BLOCK} frames a block) to the fit "
                               "and to the levels; depth as recorded and zeroed"}
    cal.validation = res["validation"]
    dest = calibration_path(weights)
    cal.save(dest)
    out = Path(out)
    col = cal.colour
    png = reliability_png(res["p"], res["right"], cal.floor, cal.slow_below, out / "reliability.png",
                          f"{Path(weights).name}: p_right on the drive's held-out blocks",
                          res["colour"] if col is not None else None,
                          (col.floor, col.slow_below) if col is not None else None)
    return cal, dest, png
