"""Pinhole cameras on the robot: world (ENU) points into a camera's optical frame and pixels.

One model for everything that maps between images and the world (annotation, label checks, the
bird's-eye view): intrinsics from the message (or the robot description), the mount from the
robot description, the base pose from the RTK GNSS-INS or the simulator's truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .robot import CameraMount
from .schemas import Intrinsics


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
    (Liang-Barsky per segment)."""
    lo = np.array([-0.5, -0.5])
    hi = np.array([width - 0.5, height - 0.5])
    pieces: list[list[np.ndarray]] = []
    cur: list[np.ndarray] = []
    for a, b in zip(poly[:-1], poly[1:]):
        d = b - a
        t0, t1 = 0.0, 1.0
        ok = True
        for k in range(2):
            for p, q in ((-d[k], a[k] - lo[k]), (d[k], hi[k] - a[k])):
                if p == 0:
                    if q < 0:
                        ok = False
                elif p < 0:
                    t0 = max(t0, q / p)
                else:
                    t1 = min(t1, q / p)
        if not ok or t0 > t1:
            if len(cur) >= 2:
                pieces.append(cur)
            cur = []
            continue
        pa, pb = a + t0 * d, a + t1 * d
        if cur and (t0 > 0 or np.any(np.abs(cur[-1] - pa) > 1e-9)):
            if len(cur) >= 2:
                pieces.append(cur)
            cur = []
        if not cur:
            cur = [pa]
        cur.append(pb)
        if t1 < 1.0:
            pieces.append(cur)
            cur = []
    if len(cur) >= 2:
        pieces.append(cur)
    return [np.array(p) for p in pieces if len(p) >= 2]


def polyline_length(pieces: list[np.ndarray]) -> float:
    return float(sum(np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in pieces))
