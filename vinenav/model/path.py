"""The path from a heatmap (the paper: in each heatmap row, the pixel of highest value).

1. Per row: the column of the peak, its value (after the sigmoid) as the row's confidence; rows
   below ``min_score`` are dropped. A row is *split* when a second peak, at least ``split_gap``
   heatmap pixels away, reaches ``split_ratio`` of the first: two lanes, or a lane and a gap
   between dead vines; split rows are dropped too.
2. In the image: a robust line fit u = a v + b (iteratively reweighted least squares with Huber
   weights) through the rows kept.
3. In the bird's-eye view: the kept points through the flat-ground homography of the camera
   (``camera.pixels_to_ground``) into base_link, then the same robust fit y = m x + c: heading
   = atan(m) and offset = c, the path's lateral position where it crosses x = 0 (signs below).
4. 'No path' (``found=False``) rather than a wrong path: fewer than ``min_rows`` rows kept,
   more than ``max_split`` of the confident rows split, or fewer than half of the kept points
   within ``inlier_m`` of the BEV line.

Signs (base_link, REP-103): ``heading_rad`` is the direction of the path relative to the
robot's x axis, counter-clockwise positive (a path turning left is positive); ``offset_m`` is the
path's y at x = 0: positive when the path lies to the robot's left. For a back camera both are
expressed in base_link too, so the planner reads every camera the same way. A side camera's
lane runs across base_link (where its y-intercept does not exist): its heading and offset are in
the camera's ground frame (x along the camera's axis on the ground, y to its left), and
``Path.frame`` says so (``left_ground``, ``right_ground``). The fit is always done in the
camera's ground frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vinenav.geometry.camera_model import (
    CameraModel,
    pixels_to_base_by_depth,
    pixels_to_ground,
)


@dataclass
class PathParams:
    min_score: float = 0.3
    min_rows: int = 8
    split_ratio: float = 0.6
    split_gap_px: int = 6  # heatmap pixels at 80 px width; scaled with the width
    max_split: float = 0.3
    inlier_m: float = 0.25
    max_range_m: float = 12.0
    bev: str = "homography"  # "homography": flat ground; "depth": lift with the depth image where valid


@dataclass
class Path:
    found: bool
    u_px: np.ndarray = field(default_factory=lambda: np.zeros(0))  # input-image pixels
    v_px: np.ndarray = field(default_factory=lambda: np.zeros(0))
    score: np.ndarray = field(default_factory=lambda: np.zeros(0))
    bev: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # base_link x, y of the kept rows
    heading_rad: float = 0.0
    offset_m: float = 0.0
    image_slope: float = 0.0  # du/dv of the image line
    curvature: float = 0.0  # 1/m of a quadratic through the BEV inliers (0 when they span < 3 m)
    frame: str = "base_link"  # of heading/offset: base_link (front, back) or <cam>_ground (left, right)
    confidence: float = 0.0
    reason: str = ""
    # calibrated (quality.py): the probability that the path is right, the floor below which the
    # navigator refuses it and the level below which it slows down; None when uncalibrated
    p_right: float | None = None
    floor: float = 0.0
    slow_below: float = 0.0
    features: dict = field(default_factory=dict)


def median(a: np.ndarray) -> float:
    """``np.median`` of a 1-d array, the same number, without its general machinery (a few dozen
    points, several times a frame)."""
    n = a.size
    k = n // 2
    if n % 2:
        return float(np.partition(a, k)[k])
    s = np.partition(a, (k - 1, k))
    return float((s[k - 1] + s[k]) / 2)


def robust_line(x: np.ndarray, y: np.ndarray, iters: int = 6, k: float | None = None) -> tuple[float, float, np.ndarray]:
    """y = m x + c by IRLS with Huber weights; returns (m, c, residuals)."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    w = np.ones_like(x)
    # the weighted least squares of two unknowns in closed form: its normal equations' five sums
    # of the weights times 1, x, y, x x and x y, one product a round
    terms = np.stack([np.ones_like(x), x, y, x * x, x * y])
    m = c = 0.0
    for _ in range(iters):
        sw, sx, sy, sxx, sxy = (terms @ w).tolist()
        det = sw * sxx - sx * sx
        if det > 1e-9 * max(sw * sxx, 1e-300):
            m, c = (sw * sxy - sx * sy) / det, (sxx * sy - sx * sxy) / det
        else:  # the points stand on one x: the least-norm solution, as a solver gives it
            sol, *_ = np.linalg.lstsq(np.column_stack([x * np.sqrt(w), np.sqrt(w)]), y * np.sqrt(w), rcond=None)
            m, c = float(sol[0]), float(sol[1])
        a = np.abs(y - (m * x + c))
        scale = k if k is not None else max(1.4826 * median(a), 1e-6)
        w2 = np.minimum(1.0, (1.345 * scale) / np.maximum(a, 1e-12))
        if np.array_equal(w2, w):  # a fixed point (most often every weight 1): the rounds left repeat this one
            break
        w = w2
    return m, c, y - (m * x + c)


def row_peaks(heat: np.ndarray, p: PathParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(rows, peak columns, peak values, split flags) of a (h, w) heatmap of probabilities."""
    h, w = heat.shape
    cols = heat.argmax(axis=1)
    vals = heat[np.arange(h), cols]
    gap = max(2, round(p.split_gap_px * w / 80))
    jj = np.arange(w)[None, :]
    far = np.abs(jj - cols[:, None]) >= gap
    second = np.where(far, heat, 0.0).max(axis=1)
    split = second >= p.split_ratio * np.maximum(vals, 1e-6)
    return np.arange(h), cols, vals, split


def extract_path(heat: np.ndarray, cam: CameraModel | None = None, p: PathParams | None = None,
                 depth_m: np.ndarray | None = None) -> Path:
    """The path from one heatmap of probabilities (h, w) at half the input resolution of ``cam``
    (the model's input camera: its width is twice the heatmap's). With ``p.bev == "depth"`` and
    a depth image (metres, at the input resolution) the points are lifted by their depth where
    it is valid, by the flat-ground homography elsewhere."""
    p = p or PathParams()
    rows, cols, vals, split = row_peaks(heat, p)
    confident = vals >= p.min_score
    n_conf = int(confident.sum())
    if n_conf and (split & confident).sum() > p.max_split * n_conf:
        return Path(False, confidence=0.0, reason="split: two candidate paths")
    keep = confident & ~split
    if keep.sum() < p.min_rows:
        return Path(False, confidence=float(vals.mean()), reason="flat heatmap: too few confident rows")
    # heatmap pixel -> input pixel centre (a 2x2 block of input pixels)
    u = (cols[keep] + 0.5) * 2 - 0.5
    v = (rows[keep] + 0.5) * 2 - 0.5
    s = vals[keep]
    a, b, _ = robust_line(v, u)
    out = Path(True, u, v, s, image_slope=a)
    conf = float(s.mean()) * min(1.0, keep.sum() / max(p.min_rows * 3, 1))
    if cam is None:
        out.confidence = conf
        return out
    uv = np.column_stack([u, v])
    pts, ok = pixels_to_ground(cam, uv)
    if p.bev == "depth" and depth_m is not None:
        lifted, dok = pixels_to_base_by_depth(cam, uv, depth_m)
        pts = np.where(dok[:, None], lifted[:, :2], pts)
        ok = ok | dok
    elif p.bev not in ("homography", "depth"):
        raise ValueError(f"bev must be homography or depth, got {p.bev!r}")
    ok &= np.hypot(pts[:, 0], pts[:, 1]) <= p.max_range_m
    if ok.sum() < max(3, p.min_rows // 2):
        out.found, out.reason, out.confidence = False, "path not on the ground in view", 0.0
        return out
    out.u_px, out.v_px, out.score, pts = u[ok], v[ok], s[ok], pts[ok]
    # fit in the camera's own ground frame (x along its axis): a side camera's lane runs along
    # base_link's y, where y = m x + c has no finite slope
    cam_yaw = math.atan2(cam.R_bc[1, 2], cam.R_bc[0, 2])
    cy_, sy_ = math.cos(cam_yaw), math.sin(cam_yaw)
    xr = cy_ * pts[:, 0] + sy_ * pts[:, 1]
    yr = -sy_ * pts[:, 0] + cy_ * pts[:, 1]
    m, c, r = robust_line(xr, yr, k=0.1)
    inl = np.abs(r) <= p.inlier_m
    if inl.mean() < 0.5:
        out.found, out.reason, out.confidence = False, "points do not line up on the ground", 0.0
        return out
    out.bev = pts
    curv = 0.0
    xi = xr[inl]
    if len(xi) >= 6 and np.ptp(xi) >= 3.0:
        q = np.polyfit(xi, yr[inl], 2)
        curv = float(2 * q[0] / (1 + (q[1] + 2 * q[0] * median(xi)) ** 2) ** 1.5)
    if abs(cy_) >= 0.5:  # front or back: the line in base_link
        theta = math.atan(m) + cam_yaw
        theta = (theta + math.pi / 2) % math.pi - math.pi / 2  # a line has no direction
        x0, y0 = -c * sy_, c * cy_  # the fitted line's point at x' = 0, in base_link
        out.heading_rad = theta
        out.offset_m = y0 - x0 * math.tan(theta)
        out.curvature = curv if cy_ > 0 else -curv
        out.frame = "base_link"
    else:  # a side camera: in its ground frame (x along the camera's axis, y to its left)
        out.heading_rad, out.offset_m, out.curvature = math.atan(m), c, curv
        out.frame = f"{'left' if sy_ > 0 else 'right'}_ground"
    out.confidence = float(np.clip(conf * inl.mean(), 0, 1))
    return out
