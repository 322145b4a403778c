"""Depth statistics of a camera frame: the turn-side camera's near share and its share of
standing structure, from which the navigator tells the end of a vine line (its depth "rises"),
and the rise itself."""

from __future__ import annotations

import numpy as np

from vinenav.geometry.camera_model import CameraModel


def side_near_fraction(depth_mm: np.ndarray, near_m: float = 2.5, band: tuple[float, float] = (0.0, 0.6)) -> float:
    """The turn-side camera's depth statistic: the share of pixels in the upper part of the image
    with a valid depth nearer than ``near_m``. Beside a vine line its posts, trunks and canopy
    give 5-65 % (winter canes on rn the fewest); in a stretch of dead young vines between two
    posts only the trellis wire is left, 0.5-1 %; a metre past the end post it is 0: the depth
    "rises" (measured on the three presets, ``tests/test_supervisor.py``)."""
    h = depth_mm.shape[0]
    rows = depth_mm[int(band[0] * h):int(band[1] * h)]
    return float(((rows > 0) & (rows < near_m * 1000)).mean())


_RAYS: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def _rays(cam: CameraModel, half_width: float) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel of the central columns (``|u - cx| <= half_width * fx``): the ray in base_link
    per metre of depth, and the columns' slice."""
    key = (cam.width, cam.height, *np.round(cam.K.ravel(), 6), *np.round(cam.R_bc.ravel(), 9),
           *np.round(cam.t_bc, 6), half_width)
    if key not in _RAYS:
        c0 = max(0, int(np.ceil(cam.K[0, 2] - half_width * cam.K[0, 0])))
        c1 = min(cam.width, int(np.floor(cam.K[0, 2] + half_width * cam.K[0, 0])) + 1)
        u, v = np.meshgrid(np.arange(c0, c1, dtype=np.float64), np.arange(cam.height, dtype=np.float64))
        d = np.stack([(u - cam.K[0, 2]) / cam.K[0, 0], (v - cam.K[1, 2]) / cam.K[1, 1], np.ones_like(u)], -1)
        _RAYS[key] = ((d @ cam.R_bc.T).astype(np.float32), np.array([c0, c1]))
    return _RAYS[key]


def side_structure_fraction(depth_mm: np.ndarray, cam: CameraModel, low_m: float = 0.6, high_m: float = 2.5,
                            range_m: float = 6.0, half_width: float = 0.25) -> float:
    """The turn-side camera's second statistic: the share of the central columns (within
    ``half_width`` of the focal length of the optical axis, +-14 deg) whose depth lifts into
    base_link to a point standing ``low_m``-``high_m`` above the ground (trunks, posts, canopy;
    not the ground, grass or weeds) within ``range_m`` horizontally. In a stretch of dead vines
    the near line is gone, but the next line over (1.5 lane widths away) still stands in view;
    past the line ends nothing does. ``depth_mm`` at the camera's resolution."""
    rays, (c0, c1) = _rays(cam, half_width)
    z = depth_mm[:, c0:c1].astype(np.float32) * np.float32(1e-3)
    if z.shape[:2] != rays.shape[:2]:
        raise ValueError(f"depth image {depth_mm.shape} does not match the camera model ({cam.height}, {cam.width})")
    t = cam.t_bc.astype(np.float32)
    height = rays[..., 2] * z + t[2]
    dx, dy = rays[..., 0] * z, rays[..., 1] * z
    standing = (z > 0) & (height > low_m) & (height < high_m) & (dx * dx + dy * dy < range_m * range_m)
    return float(standing.mean())


class DepthRise:
    """True once the near share has stayed below ``open_below`` for ``frames`` frames in a row
    and over at least ``open_m`` of travel (one open frame, or a short open stretch, is not the
    end of the line: a gap of two or three dead vines reads open for well under a metre). The
    threshold lies below what the trellis wire alone gives; a D435 outdoors loses the wire (and
    thin trunks) to its edge holes, so a gap of dead vines can read open too: then the structure
    share (``side_structure_fraction``: the next line over, still standing) must be below
    ``structure_below`` as well. A frame without the structure share (``None``) is judged by the
    near share alone; a call without ``dist_m`` (odometry distance travelled) by frames alone."""

    def __init__(self, open_below: float = 0.003, frames: int = 8, structure_below: float = 0.004,
                 open_m: float = 0.0):
        self.open_below, self.frames, self.structure_below, self.open_m = open_below, frames, structure_below, open_m
        self.run = 0
        self.run_from_m: float | None = None  # the distance travelled where the open run began

    def __call__(self, near_fraction: float, structure_fraction: float | None = None,
                 dist_m: float | None = None) -> bool:
        open_ = near_fraction < self.open_below and (structure_fraction is None
                                                     or structure_fraction < self.structure_below)
        if not open_:
            self.reset()
            return False
        if self.run == 0:
            self.run_from_m = dist_m
        self.run += 1
        far = dist_m is None or self.run_from_m is None or dist_m - self.run_from_m >= self.open_m
        return self.run >= self.frames and far

    def reset(self) -> None:
        self.run = 0
        self.run_from_m = None
