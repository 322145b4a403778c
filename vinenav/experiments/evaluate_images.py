"""``vinenav evaluate-images DIR``: the path network on hand-marked frames from other cameras
(real vineyard photographs; ``DIR/frames.json``, the format of the project's real-vineyard test
data), scored as the navigator would take them.

Each frame is brought to the packaged camera's view the way a camera driver for that camera
would deliver it: the frame's intrinsics (``camera`` in frames.json) are mapped onto the robot
description's front camera (its focal length and 4:3 image, principal point at the centre), a
crop and resize with no rotation; ``--level`` also turns the view by the difference in pitch (an
exact homography for a rotation; the mount's height cannot be changed after the fact). Where the
frame does not fill that view (a camera with a narrower field, a 16:9 image with a shorter
one), the delivered focal length is lengthened until it does (``covering_zoom``): a driver
crops, it does not invent a black border no training frame had. The marks go through the same
map. Paths are found in the geometry of the frame's own mount (``height_m``, ``pitch_deg``
where frames.json gives them, as a robot description of that robot would): the flat-ground
projection, the path's heading and offset and so its judgement are that camera's. There is no
depth: the network sees zeros, as when a D435 loses it.

Confidence is the calibrated ``p_right`` where the weights have a calibration (model/quality.py)
and the floor the calibration's, as the navigator takes them; for uncalibrated weights the raw
confidence and the navigator's constant floor.

Per frame with a lane (``status: lane``):

- **follows**: a path at or above the navigator's acceptance floor whose image line points to the
  marked vanishing point within 5 deg of heading (the angle between the two horizon points seen
  from the camera) and crosses the bottom row within 10 % of the image width of the marked centre
  line (extended to the bottom row of the delivered image);
- **off**: a path at or above the floor that does not;
- **no path**: none found, or one below the floor (the navigator refuses it).

Frames without a lane (``status: none``) count a **false path** when a path at or above the floor
is reported; ``edge`` frames (a row end, an entry: ambiguous) are reported but not scored.
``wrong_accepted`` = off + false paths: the paths the robot would have driven wrongly.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from vinenav import cliargs
from vinenav.model.quality import acceptance_floor, taken_confidence

HEADING_TOL_DEG = 5.0
BOTTOM_TOL = 0.10  # of the image width


class ImagesError(ValueError):
    pass


@dataclass
class FrameScore:
    id: str
    status: str  # lane / edge / none
    outcome: str  # follows / off / no_path (lane); false_path / no_path (none); found / no_path (edge)
    found: bool
    confidence: float
    heading_err_deg: float | None = None
    bottom_err_frac: float | None = None
    reason: str = ""
    line: list[float] = field(default_factory=list)  # detected u = a v + b in the delivered image
    novelty: float | None = None  # how unlike the training the frame is (model/novelty.py), where known


def load_frames(where: str | Path) -> tuple[Path, list[dict]]:
    p = Path(where)
    index = p / "frames.json" if p.is_dir() else p
    if not index.is_file():
        raise ImagesError(f"{where}: no frames.json")
    try:
        data = json.loads(index.read_text())
        frames = data["frames"]
    except (ValueError, KeyError, TypeError) as e:
        raise ImagesError(f"{index}: not a frames index ({e})") from None
    for i, f in enumerate(frames):
        for key in ("id", "image", "status", "camera"):
            if key not in f:
                raise ImagesError(f"{index}: frame {i}: field '{key}' missing")
        if f["status"] not in ("lane", "edge", "none"):
            raise ImagesError(f"{index}: frame {f['id']}: field 'status': {f['status']!r} is not lane, edge or none")
        for key in ("fx", "fy", "cx", "cy"):
            if key not in f["camera"]:
                raise ImagesError(f"{index}: frame {f['id']}: field 'camera.{key}' missing")
        if f["status"] == "lane" and "lane_centre" not in f:
            raise ImagesError(f"{index}: frame {f['id']}: a lane frame needs 'lane_centre'")
    return index.parent, frames


def _rot_x(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def delivery(cam: dict, target_K: np.ndarray, target_pitch_deg: float, level: bool) -> np.ndarray:
    """The homography from the frame's pixels to the delivered image's (``target_K``): the
    intrinsics only, or with ``level`` also the rotation from the frame's pitch (``pitch_deg``,
    down positive) to the target's."""
    Ks = np.array([[cam["fx"], 0, cam["cx"]], [0, cam["fy"], cam["cy"]], [0, 0, 1.0]])
    # a ray of the source camera, turned into the target camera's frame: a camera pitched further
    # down sees the scene higher in its image
    R = _rot_x(target_pitch_deg - float(cam.get("pitch_deg", 0.0))) if level else np.eye(3)
    return target_K @ R @ np.linalg.inv(Ks)


def covering_zoom(cam: dict, K: np.ndarray, target_pitch_deg: float, level: bool, size: tuple[int, int],
                  src_size: tuple[int, int], most: float = 4.0) -> float:
    """The least scale (1 or more) of the delivered camera's focal length at which every pixel of
    the delivered image (``size``) falls inside the frame (``src_size``, W x H): 1 where the frame
    covers the packaged camera's view already."""
    w, h = size
    ws, hs = src_size
    t = np.linspace(0.0, 1.0, 33)
    border = np.concatenate([np.column_stack([t * (w - 1), np.zeros_like(t)]),
                             np.column_stack([t * (w - 1), np.full_like(t, h - 1)]),
                             np.column_stack([np.zeros_like(t), t * (h - 1)]),
                             np.column_stack([np.full_like(t, w - 1), t * (h - 1)])])

    def covers(z: float) -> bool:
        Kz = K.copy()
        Kz[0, 0] *= z
        Kz[1, 1] *= z
        src = _apply(np.linalg.inv(delivery(cam, Kz, target_pitch_deg, level)), border)
        return bool(np.all((src[:, 0] >= -0.5) & (src[:, 0] <= ws - 0.5) & (src[:, 1] >= -0.5) & (src[:, 1] <= hs - 0.5)))

    if covers(1.0):
        return 1.0
    lo, hi = 1.0, most
    if not covers(hi):
        return hi
    for _ in range(30):
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if covers(mid) else (mid, hi)
    return hi


def frame_camera(f: dict, K: np.ndarray, size: tuple[int, int], target_pitch_deg: float, level: bool):
    """The camera model a frame's path is found in: the delivered intrinsics ``K`` on the frame's
    own mount (its ``height_m`` and, unless ``level`` turned it to the packaged pitch, its
    ``pitch_deg``; the packaged front camera's where frames.json does not say)."""
    from vinenav.geometry.camera_model import CameraModel
    from vinenav.hardware.robot import load_robot
    from vinenav.sim.world import sim_intrinsics

    robot = load_robot()
    mount = robot.cameras["front"]
    c = f["camera"]
    upd = {}
    if "height_m" in c:
        upd["z_m"] = float(c["height_m"])
    if "pitch_deg" in c and not level:
        upd["pitch_deg"] = float(c["pitch_deg"])
    intr = sim_intrinsics(robot, *size).model_copy(update={"fx": float(K[0, 0]), "fy": float(K[1, 1]),
                                                           "cx": float(K[0, 2]), "cy": float(K[1, 2])})
    return CameraModel.of(intr, mount.model_copy(update=upd) if upd else mount)


def _apply(H: np.ndarray, pts) -> np.ndarray:
    p = np.column_stack([np.asarray(pts, float), np.ones(len(pts))]) @ H.T
    return p[:, :2] / p[:, 2:3]


def score_frame(f: dict, path, H: np.ndarray, K: np.ndarray, size: tuple[int, int], floor: float | None) -> FrameScore:
    """``floor``: the one to judge by; None: the one the path carries (its calibration's, of
    its regime), as the navigator takes it."""
    w, h = size
    conf = taken_confidence(path)  # calibrated where the weights are
    if floor is None:
        floor = acceptance_floor(None, path)
    accepted = bool(path.found and conf >= floor)
    line = []
    if path.found and len(path.u_px):
        a = float(path.image_slope)
        b = float(np.median(path.u_px - a * path.v_px))
        line = [a, b]
    s = FrameScore(f["id"], f["status"], "no_path", bool(path.found), round(float(conf), 3),
                   reason=getattr(path, "reason", "") or "", line=line)
    if f["status"] == "none":
        s.outcome = "false_path" if accepted else "no_path"
        return s
    if f["status"] == "edge":
        s.outcome = "found" if accepted else "no_path"
        return s
    vp, bot = _apply(H, [f["lane_centre"]["vanishing_point"], f["lane_centre"]["bottom"]])
    if not line:
        return s
    a, b = line
    fx, cx = K[0, 0], K[0, 2]
    u_det_vp = a * vp[1] + b
    s.heading_err_deg = round(abs(math.degrees(math.atan((u_det_vp - cx) / fx) - math.atan((vp[0] - cx) / fx))), 2)
    # the marked centre line, extended to the delivered image's bottom row
    t = (h - 1 - vp[1]) / (bot[1] - vp[1]) if abs(bot[1] - vp[1]) > 1e-6 else 0.0
    u_true_bottom = vp[0] + t * (bot[0] - vp[0])
    s.bottom_err_frac = round(abs(a * (h - 1) + b - u_true_bottom) / w, 3)
    if accepted:
        ok = s.heading_err_deg < HEADING_TOL_DEG and s.bottom_err_frac < BOTTOM_TOL
        s.outcome = "follows" if ok else "off"
    return s


def summarize(scores: list[FrameScore], floor: float) -> dict:
    lane = [s for s in scores if s.status == "lane"]
    none = [s for s in scores if s.status == "none"]
    edge = [s for s in scores if s.status == "edge"]
    off = [s for s in lane if s.outcome == "off"]
    false = [s for s in none if s.outcome == "false_path"]
    return {"frames": len(scores), "floor": floor, "lane_frames": len(lane),
            "follows": sum(s.outcome == "follows" for s in lane), "off": len(off),
            "no_path": sum(s.outcome == "no_path" for s in lane), "none_frames": len(none),
            "false_paths": len(false), "edge_frames": len(edge),
            "edge_found": sum(s.outcome == "found" for s in edge), "wrong_accepted": len(off) + len(false),
            "wrong_confidences": sorted(s.confidence for s in off + false)}


def split_parts(split: str | Path, ids: list[str]) -> dict[str, set[str]]:
    """The parts of a committed split of the frames (``{"PART": [frame ids], ...}``; a "doc"
    string is allowed): each part's ids, every one of them among ``ids``."""
    p = Path(split)
    try:
        d = json.loads(p.read_text())
    except (OSError, ValueError) as e:
        raise ImagesError(f"{p}: not a split file ({e})") from None
    if not isinstance(d, dict):
        raise ImagesError(f"{p}: not a split file (a mapping of part names to frame ids)")
    parts = {k: v for k, v in d.items() if k != "doc"}
    known = set(ids)
    for name, members in parts.items():
        if not isinstance(members, list) or not all(isinstance(i, str) for i in members):
            raise ImagesError(f"{p}: field '{name}' is not a list of frame ids")
        if set(members) - known:
            raise ImagesError(f"{p}: field '{name}': frames not in the folder: {sorted(set(members) - known)[:3]}")
    return {name: set(members) for name, members in parts.items()}


def overlay_grid(images: list[np.ndarray], scores: list[FrameScore], marks: list, out: Path, cols: int = 5) -> Path:
    import cv2

    colour = {"follows": (0, 200, 0), "off": (0, 0, 255), "false_path": (0, 0, 255), "found": (255, 160, 0),
              "no_path": (160, 160, 160)}
    tiles = []
    for img, s, mk in zip(images, scores, marks):
        t = np.ascontiguousarray(img[:, :, ::-1]).copy()
        h, w = t.shape[:2]
        if mk is not None:  # the marked centre line, yellow
            vp, bot = mk
            cv2.line(t, (int(vp[0]), int(vp[1])), (int(bot[0]), int(bot[1])), (0, 230, 255), 2)
        if s.line:
            a, b = s.line
            v0 = int(mk[0][1]) if mk is not None else h // 3
            cv2.line(t, (int(a * v0 + b), v0), (int(a * (h - 1) + b), h - 1), colour[s.outcome], 3)
        label = f"{s.status}: {s.outcome.replace('_', ' ')} {s.confidence:.2f}"
        cv2.rectangle(t, (0, 0), (w, 26), (0, 0, 0), -1)
        cv2.putText(t, label, (6, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.55, colour[s.outcome], 2)
        tiles.append(cv2.resize(t, (320, 240), interpolation=cv2.INTER_AREA))
    while len(tiles) % cols:
        tiles.append(np.zeros_like(tiles[0]))
    grid = np.vstack([np.hstack(tiles[r:r + cols]) for r in range(0, len(tiles), cols)])
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), grid)
    return out


def packaged_camera():
    """(camera model, K, (w, h), pitch deg) of the robot description's front camera at 640x480, as
    the simulator and the network know it: what every frame is delivered as."""
    from vinenav.geometry.camera_model import CameraModel
    from vinenav.hardware.robot import load_robot
    from vinenav.sim.world import sim_intrinsics

    robot = load_robot()
    intr = sim_intrinsics(robot, 640, 480)
    cam = CameraModel.of(intr, robot.cameras["front"])
    pitch = math.degrees(math.asin(float(np.clip(-robot.cameras["front"].rotation()[2, 2], -1, 1))))
    return cam, cam.K, (intr.width, intr.height), pitch


def delivered(root: Path, frames: list[dict], K: np.ndarray, pitch: float, size: tuple[int, int], level: bool):
    """Each frame as a driver for its camera delivers it in the packaged camera's view, its focal
    length lengthened where the frame does not fill that view (``covering_zoom``): (frame, RGB,
    the homography from its pixels, the camera model its path is found in)."""
    import cv2

    for f in frames:
        img_path = root / f["image"]
        bgr = cv2.imread(str(img_path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ImagesError(f"{img_path}: cannot be read as an image")
        z = covering_zoom(f["camera"], K, pitch, level, size, (bgr.shape[1], bgr.shape[0]))
        Kf = K.copy()
        Kf[0, 0] *= z
        Kf[1, 1] *= z
        H = delivery(f["camera"], Kf, pitch, level)
        rgb = cv2.warpPerspective(bgr[:, :, ::-1], H, size, flags=cv2.INTER_AREA if not level else cv2.INTER_LINEAR,
                                  borderMode=cv2.BORDER_REPLICATE)
        yield f, np.ascontiguousarray(rgb), H, frame_camera(f, Kf, size, pitch, level)


def evaluate_images(where: str, weights: str | None = None, backend: str = "onnx", floor: float | None = None,
                    level: bool = False, out: str = "runs/evaluate-images", say=print,
                    calibration: str | None = None, split: str | None = None) -> dict:
    from vinenav.model.infer import PathModel

    root, frames = load_frames(where)
    parts = None if split is None else split_parts(split, [f["id"] for f in frames])
    _, K, size, pitch = packaged_camera()
    model = PathModel(weights, backend, calibration=calibration)
    given = None if floor is None else float(floor)
    cal = model.calibration
    # the navigator's by default: these frames have no depth, so the colour-only one where there is one
    floor = (acceptance_floor(cal) if cal is None else cal.regime({"depth_valid": 0.0}).floor) if given is None else given
    scores, images, marks = [], [], []
    for k, (f, rgb, H, cam) in enumerate(delivered(root, frames, K, pitch, size, level), 1):
        path, _ = model.detect(rgb, np.zeros(size[::-1], np.uint16), cam)
        s = score_frame(f, path, H, cam.K, size, given)
        s.novelty = None if model.last_novelty is None else round(float(model.last_novelty), 3)
        scores.append(s)
        images.append(rgb)
        marks.append(tuple(_apply(H, [f["lane_centre"]["vanishing_point"], f["lane_centre"]["bottom"]]))
                     if "lane_centre" in f else None)
        extra = "" if s.heading_err_deg is None else f", heading {s.heading_err_deg:.1f} deg, bottom {100 * s.bottom_err_frac:.0f} %"
        if s.novelty is not None:
            extra += f", novelty {s.novelty:.1f}"
        say(f"  [{k}/{len(frames)}] {f['id']} ({f['status']}): {s.outcome.replace('_', ' ')}, confidence {s.confidence:.2f}{extra}")
    summ = summarize(scores, floor)
    if parts is not None:  # each part of the split apart: the one that chose weights, the one only reported
        summ["parts"] = {name: summarize([s for s in scores if s.id in ids], floor) for name, ids in parts.items()}
    o = Path(out)
    o.mkdir(parents=True, exist_ok=True)
    png = overlay_grid(images, scores, marks, o / "overlays.png")
    summ["calibrated"] = model.calibration is not None
    (o / "scores.json").write_text(json.dumps({"summary": summ, "frames": [asdict(s) for s in scores],
                                               "weights": str(model.weights), "level": level}, indent=1))
    summ["overlays"] = str(png)
    summ["scores"] = str(o / "scores.json")
    return summ


def main(args) -> int:
    try:
        summ = evaluate_images(args.frames, args.weights, args.backend, args.floor, args.level, args.output,
                               calibration=args.calibration, split=args.split)
    except (ImagesError, FileNotFoundError, ValueError) as e:
        print(f"vinenav evaluate-images: {e}", file=sys.stderr)
        return 2
    print(f"\nlane frames {summ['lane_frames']}: follows {summ['follows']}, off {summ['off']}, no path {summ['no_path']}; "
          f"frames without a lane {summ['none_frames']}: false paths {summ['false_paths']}; edge frames "
          f"{summ['edge_frames']}: a path on {summ['edge_found']}")
    print(f"wrong paths at or above the acceptance floor {summ['floor']:g}: {summ['wrong_accepted']}"
          + (f" (confidences {', '.join(f'{c:.2f}' for c in summ['wrong_confidences'])})" if summ['wrong_confidences'] else ""))
    for name, part in summ.get("parts", {}).items():
        print(f"  part {name}: lane frames {part['lane_frames']}: follows {part['follows']}, off {part['off']}, "
              f"no path {part['no_path']}; without a lane {part['none_frames']}: false paths {part['false_paths']}; "
              f"wrong paths accepted {part['wrong_accepted']}")
    print(f"overlays: {summ['overlays']}; per frame: {summ['scores']}")
    if args.json:
        print(json.dumps({"evaluate": "images", **{k: v for k, v in summ.items() if k not in ("overlays", "scores")}}))
    return 0


# ---------------------------------------------------------------------------- the command line


def arguments_evaluate_images(s: argparse.ArgumentParser) -> None:
    s.add_argument("frames", help="DIR with frames.json (or the frames.json itself)")
    s.add_argument("--weights", help="WEIGHTS.pt or MODEL.onnx (default: the packaged weights)")
    s.add_argument("--backend", choices=cliargs.BACKENDS, default="onnx")
    s.add_argument("--floor", type=float, help="acceptance floor (default: the navigator's: the calibration's)")
    s.add_argument("--calibration", help="a calibration file for the weights (default: the one beside them)")
    s.add_argument("--level", action="store_true", help="also turn each frame to the packaged camera's pitch")
    s.add_argument("--split", help="SPLIT.json ({PART: [frame ids]}): each part's figures apart as well, e.g. "
                   "docs/perception/real-vineyard-split.json (choose: may decide between weights; report: only reported)")
    s.add_argument("-o", "--output", default="runs/evaluate-images", help="folder for overlays.png and scores.json")
    s.add_argument("--json", action="store_true", help="the summary as one JSON line last")


def run_evaluate_images(args: argparse.Namespace) -> int:
    return main(args)
