"""Pinhole cameras on the robot: world (ENU) points into a camera's optical frame and pixels.

One model for everything that maps between images and the world (annotation, label checks, the
bird's-eye view): intrinsics from the message (or the robot description), the mount from the
robot description, the base pose from the RTK GNSS-INS or the simulator's truth.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from schemas import Intrinsics
from vinenav.hardware.robot import CameraMount


@dataclass(frozen=True)
class CameraModel:
    K: np.ndarray  # 3x3
    width: int
    height: int
    R_bc: np.ndarray  # optical frame -> base_link
    t_bc: np.ndarray  # optical centre in base_link

    @classmethod
    def of(cls, intr: Intrinsics, mount: CameraMount) -> CameraModel:
        return cls(intr.matrix(), intr.width, intr.height, mount.rotation(), mount.position)

    def scaled(self, width: int, height: int) -> CameraModel:
        """The same camera at another resolution (pixel centres at integers kept aligned)."""
        sx, sy = width / self.width, height / self.height
        K = self.K.copy()
        K[0, 0] *= sx
        K[1, 1] *= sy
        K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
        return CameraModel(K, width, height, self.R_bc, self.t_bc)

    def world_to_camera(self, pts_w: np.ndarray, p_base: np.ndarray, R_wb: np.ndarray) -> np.ndarray:
        """(N, 3) ENU points into the optical frame of this camera on a base at ``p_base``
        (base_link origin, ENU) with attitude ``R_wb``."""
        R_wc = R_wb @ self.R_bc
        t_wc = p_base + R_wb @ self.t_bc
        return (np.asarray(pts_w, float) - t_wc) @ R_wc

    def project(self, pts_c: np.ndarray) -> np.ndarray:
        """(N, 3) optical-frame points with z > 0 -> (N, 2) pixels (u right, v down)."""
        z = pts_c[:, 2]
        return np.column_stack([self.K[0, 0] * pts_c[:, 0] / z + self.K[0, 2],
                                self.K[1, 1] * pts_c[:, 1] / z + self.K[1, 2]])


def clip_near(poly_c: np.ndarray, near: float) -> list[np.ndarray]:
    """Pieces of an optical-frame polyline in front of the plane z = ``near`` (points behind the
    camera never reach the projection, where they would flip through the image)."""
    z = poly_c[:, 2]
    front = z >= near
    pieces: list[np.ndarray] = []
    cur: list[np.ndarray] = []
    for i in range(len(poly_c)):
        if i > 0 and front[i] != front[i - 1]:
            a, b = poly_c[i - 1], poly_c[i]
            t = (near - a[2]) / (b[2] - a[2])
            cut = a + t * (b - a)
            cur.append(cut)
            if not front[i]:
                pieces.append(np.array(cur))
                cur = []
        if front[i]:
            cur.append(poly_c[i])
    if len(cur) >= 2:
        pieces.append(np.array(cur))
    return [p for p in pieces if len(p) >= 2]


def clip_to_image(poly: np.ndarray, width: int, height: int) -> list[np.ndarray]:
    """Pieces of a pixel polyline inside the image rectangle [-0.5, w-0.5] x [-0.5, h-0.5]
    (Liang-Barsky on every segment at once)."""
    if len(poly) < 2:
        return []
    a, b = poly[:-1], poly[1:]
    d = b - a
    lo = np.array([-0.5, -0.5])
    hi = np.array([width - 0.5, height - 0.5])
    t0 = np.zeros(len(a))
    t1 = np.ones(len(a))
    ok = np.ones(len(a), bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for p, q in ((-d, a - lo), (d, hi - a)):  # each (N, 2): the four boundaries
            for k in range(2):
                pk, qk = p[:, k], q[:, k]
                par = pk == 0
                ok &= ~(par & (qk < 0))
                r = qk / pk
                t0 = np.where(~par & (pk < 0), np.maximum(t0, r), t0)
                t1 = np.where(~par & (pk > 0), np.minimum(t1, r), t1)
    ok &= t0 <= t1
    pa = a + t0[:, None] * d
    pb = a + t1[:, None] * d
    pieces: list[np.ndarray] = []
    idx = np.flatnonzero(ok)
    if not len(idx):
        return []
    # consecutive kept segments join when the first runs to its end and the next starts at its start
    joined = (np.diff(idx) == 1) & (t1[idx[:-1]] >= 1.0) & (t0[idx[1:]] <= 0.0)
    starts = np.concatenate([[0], np.flatnonzero(~joined) + 1])
    ends = np.concatenate([starts[1:], [len(idx)]])
    for s0, s1 in zip(starts, ends):
        seg = idx[s0:s1]
        pts = np.vstack([pa[seg[:1]], pb[seg]])
        if len(pts) >= 2 and np.any(np.abs(pts[-1] - pts[0]) > 0):
            pieces.append(pts)
    return pieces


def polyline_length(pieces: list[np.ndarray]) -> float:
    return float(sum(np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in pieces))


def pixels_to_ground(cam: CameraModel, uv: np.ndarray, z_ground: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Flat-ground homography: pixels -> (N, 2) points (x forward, y left) in base_link where the
    rays meet the plane z = ``z_ground``; ``ok`` is False for rays at or above the horizon."""
    uv = np.asarray(uv, float).reshape(-1, 2)
    rays = np.column_stack([(uv[:, 0] - cam.K[0, 2]) / cam.K[0, 0], (uv[:, 1] - cam.K[1, 2]) / cam.K[1, 1],
                            np.ones(len(uv))]) @ cam.R_bc.T
    dz = rays[:, 2]
    ok = dz < -1e-6
    s = np.where(ok, (z_ground - cam.t_bc[2]) / np.where(ok, dz, -1.0), np.nan)
    pts = cam.t_bc[None, :2] + s[:, None] * rays[:, :2]
    return pts, ok


def pixels_to_base_by_depth(cam: CameraModel, uv: np.ndarray, depth_m: np.ndarray, min_m: float = 0.3,
                            max_m: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    """Pixels lifted with the depth image (aligned to this camera's resolution) into base_link:
    (N, 3) points and ``ok`` where a valid depth was found (median of the 3x3 neighbourhood,
    zeros ignored). No flat-ground assumption: slopes, ditches and bumps come out as they are."""
    uv = np.asarray(uv, float).reshape(-1, 2)
    h, w = depth_m.shape
    ui = np.clip(np.round(uv[:, 0]).astype(int), 1, w - 2)
    vi = np.clip(np.round(uv[:, 1]).astype(int), 1, h - 2)
    win = np.stack([depth_m[vi + dv, ui + du] for dv in (-1, 0, 1) for du in (-1, 0, 1)], 1)
    with warnings.catch_warnings():  # a window without any valid depth is NaN, not a warning
        warnings.simplefilter("ignore", RuntimeWarning)
        z = np.nanmedian(np.where(win > 0, win, np.nan), axis=1)
    ok = np.isfinite(z) & (z >= min_m) & (z <= max_m)
    z = np.where(ok, z, 1.0)
    pc = np.column_stack([(uv[:, 0] - cam.K[0, 2]) / cam.K[0, 0] * z, (uv[:, 1] - cam.K[1, 2]) / cam.K[1, 1] * z, z])
    return pc @ cam.R_bc.T + cam.t_bc, ok
