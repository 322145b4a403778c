"""Deterministic synthetic RGB-D frames for exercising the bus without a camera.

The picture is a ground plane seen from a camera 1 m high looking ahead: depth follows the
flat-ground geometry of the intrinsics (0 = invalid above the horizon), and colour bands
scroll with the frame index so that a viewer sees motion.
"""

from __future__ import annotations

import numpy as np

from schemas import RGBD, Image, Intrinsics


class TestPattern:
    def __init__(self, camera: str, width: int = 640, height: int = 480, height_m: float = 1.0, seed: int = 0):
        scale = width / 640.0
        self.intr = Intrinsics(width=width, height=height, fx=605.4 * scale, fy=605.6 * scale,
                               cx=324.6 * scale, cy=241.3 * height / 480.0)
        self.camera = camera
        v = np.arange(height, dtype=np.float64)[:, None] - self.intr.cy
        with np.errstate(divide="ignore"):
            z = np.where(v > 0, height_m * self.intr.fy / np.maximum(v, 1e-9), 0.0)
        z = np.where(z > 10.0, 0.0, z)  # beyond a D435's useful range: invalid
        self._depth = np.repeat(np.round(z * 1000.0), width, axis=1).astype(np.uint16)
        rng = np.random.default_rng(seed)
        noise = rng.integers(0, 24, size=(height, width, 1), dtype=np.uint8)
        u = np.arange(width, dtype=np.float64)[None, :] - self.intr.cx
        lateral = u * np.where(z > 0, z, np.inf) / self.intr.fx  # metres left/right on the ground
        ground = np.broadcast_to(z > 0, (height, width))
        lane = (np.abs(lateral) < 0.6) & ground
        plain = np.empty((height, width, 3), dtype=np.uint8)
        plain[...] = (135, 170, 220)  # sky
        plain[ground] = (110, 90, 60)
        striped = plain.copy()
        striped[ground] = (95, 120, 55)
        plain[lane] = striped[lane] = (150, 130, 95)
        self._plain, self._striped = plain + noise, striped + noise
        self._z = z[:, 0]

    def frame(self, index: int, stamp_ns: int) -> RGBD:
        # depth depends on the row only, so the scrolling stripes are a per-row choice
        stripe_rows = ((self._z + index * 0.05) % 1.0 < 0.5) & (self._z > 0)
        rgb = np.where(stripe_rows[:, None, None], self._striped, self._plain)
        return RGBD(stamp_ns=stamp_ns, frame_id=f"{self.camera}_optical", camera=self.camera,
                    rgb=Image.from_array(rgb, "rgb8"), depth=Image.from_array(self._depth, "16UC1"),
                    intrinsics=self.intr)
