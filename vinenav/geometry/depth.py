"""Depth statistics of a camera frame: the turn-side camera's near share, from which the
navigator tells the end of a vine line (its depth "rises"), and the rise itself."""

from __future__ import annotations

import numpy as np


def side_near_fraction(depth_mm: np.ndarray, near_m: float = 2.5, band: tuple[float, float] = (0.0, 0.6)) -> float:
    """The turn-side camera's depth statistic: the share of pixels in the upper part of the image
    with a valid depth nearer than ``near_m``. Beside a vine line its posts, trunks and canopy
    give 5-65 % (winter canes on rn the fewest); in a stretch of dead young vines between two
    posts only the trellis wire is left, 0.5-1 %; a metre past the end post it is 0: the depth
    "rises" (measured on the three presets, ``tests/test_supervisor.py``)."""
    h = depth_mm.shape[0]
    rows = depth_mm[int(band[0] * h):int(band[1] * h)]
    return float(((rows > 0) & (rows < near_m * 1000)).mean())


class DepthRise:
    """True once the near share has stayed below ``open_below`` for ``frames`` frames in a row
    (one open frame is not the end of the line). The threshold lies below what the trellis wire
    alone gives: a gap in the vines is not the end of the line."""

    def __init__(self, open_below: float = 0.003, frames: int = 8):
        self.open_below, self.frames = open_below, frames
        self.run = 0

    def __call__(self, near_fraction: float) -> bool:
        self.run = self.run + 1 if near_fraction < self.open_below else 0
        return self.run >= self.frames

    def reset(self) -> None:
        self.run = 0
