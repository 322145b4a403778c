"""Geometry of a vineyard from its spec: lanes, vine lines, plants, terrain, and the field map.

Pure numpy (no MuJoCo): the world builder, the robot, the sensors and the evaluation share it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from vinenav.mapping.geo import EnuFrame, heading_to_yaw
from vinenav.sim.spec import VineyardSpec

GRID_M = 0.25  # terrain sample spacing
TRACK_M = 0.555  # Husky wheel track: where the ruts are


@dataclass(frozen=True)
class Plant:
    x: float  # field frame, along the line
    y: float  # field frame, the line's lateral position (with a little scatter)
    line: int
    alive: bool
    lean_rad: float
    scale: float


class Field:
    """A vineyard in its field frame (x along the lanes, y across) and in ENU."""

    def __init__(self, spec: VineyardSpec):
        self.spec = spec
        self.yaw = heading_to_yaw(spec.lane_heading_deg)  # ENU yaw of the field's +x axis
        self._c, self._s = math.cos(self.yaw), math.sin(self.yaw)
        self.enu = EnuFrame(spec.datum_lat_deg, spec.datum_lon_deg, spec.datum_height_m)
        self.terrain = Terrain(spec, self.line_y, np.random.default_rng(spec.seed + 1000))

    # ------------------------------------------------------------ frames
    def to_enu(self, x, y):
        x, y = np.asarray(x, float), np.asarray(y, float)
        return self._c * x - self._s * y, self._s * x + self._c * y

    def to_field(self, e, n):
        e, n = np.asarray(e, float), np.asarray(n, float)
        return self._c * e + self._s * n, -self._s * e + self._c * n

    # ------------------------------------------------------------ layout
    @cached_property
    def line_y(self) -> np.ndarray:
        return np.arange(self.spec.vine_lines) * self.spec.lane_width_m

    def lane_center_y(self, lane: int) -> float:
        if not 0 <= lane < self.spec.lanes:
            raise IndexError(f"lane {lane} outside 0..{self.spec.lanes - 1}")
        return float((self.line_y[lane] + self.line_y[lane + 1]) / 2)

    def lane_at(self, x, y, margin_m: float = 0.0):
        """Index of the lane whose strip holds field point (x, y), at least ``margin_m`` inside
        the line ends; -1 elsewhere. Scalars or arrays."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        k = np.floor(y / self.spec.lane_width_m).astype(int)
        ok = (x >= margin_m) & (x <= self.spec.line_length_m - margin_m) & (k >= 0) & (k < self.spec.lanes)
        return np.where(ok, k, -1)

    @cached_property
    def posts(self) -> list[tuple[float, float, int]]:
        """(x, y, line) of every trellis post, end posts included."""
        s = self.spec
        n = max(1, round(s.line_length_m / s.post_spacing_m))
        xs = np.linspace(0.0, s.line_length_m, n + 1)
        return [(float(x), float(y), i) for i, y in enumerate(self.line_y) for x in xs]

    @cached_property
    def plants(self) -> list[Plant]:
        s = self.spec
        rng = np.random.default_rng(s.seed + 2000)
        out = []
        post_x = np.array(sorted({p[0] for p in self.posts}))
        for i, y in enumerate(self.line_y):
            x = s.vine_spacing_m / 2
            while x < s.line_length_m:
                if np.min(np.abs(post_x - x)) > 0.25:
                    out.append(Plant(float(x + rng.normal(0, 0.05)), float(y + rng.normal(0, 0.03)), i,
                                     bool(rng.random() >= s.dead_vine_rate), float(rng.normal(0, 0.06)),
                                     float(np.clip(rng.normal(1.0, 0.15), 0.6, 1.4))))
                x += s.vine_spacing_m
        return out

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """x0, x1, y0, y1 of the ground, headlands included (field frame)."""
        h = self.spec.headland_m
        return -h, self.spec.line_length_m + h, -h, float(self.line_y[-1]) + h

    # ------------------------------------------------------------ field map
    def lane_ends(self, lane: int) -> tuple[np.ndarray, np.ndarray]:
        """(start, end) ENU points of a lane's centre line."""
        y = self.lane_center_y(lane)
        e0, n0 = self.to_enu(0.0, y)
        e1, n1 = self.to_enu(self.spec.line_length_m, y)
        return np.array([float(e0), float(n0)]), np.array([float(e1), float(n1)])

    def field_map(self) -> dict:
        """GeoJSON FeatureCollection: one LineString per lane, start -> end, as surveyed."""
        rng = np.random.default_rng(self.spec.seed + 3000)
        feats = []
        for lane in range(self.spec.lanes):
            pts = []
            for p in self.lane_ends(lane):
                p = p + rng.normal(0, self.spec.survey_noise_m, 2) if self.spec.survey_noise_m > 0 else p
                x, y = self.to_field(p[0], p[1])
                lat, lon, h = self.enu.to_geodetic(float(p[0]), float(p[1]), float(self.terrain.height(x, y)))
                pts.append([round(lon, 9), round(lat, 9), round(h, 3)])
            feats.append({
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": pts},
                "properties": {"id": f"L{lane + 1}", "order": lane + 1, "width_m": self.spec.lane_width_m},
            })
        return {
            "type": "FeatureCollection",
            "properties": {"vineyard": self.spec.name, "seed": self.spec.seed,
                           "datum": [self.spec.datum_lon_deg, self.spec.datum_lat_deg, self.spec.datum_height_m],
                           "survey_noise_m": self.spec.survey_noise_m},
            "features": feats,
        }

    def write_field_map(self, path: str | Path) -> Path:
        path = Path(path)
        path.write_text(json.dumps(self.field_map(), indent=1) + "\n")
        return path


class Terrain:
    """Height of the ground (field frame): slopes, ditches, ruts and small bumps, sampled on a grid."""

    def __init__(self, spec: VineyardSpec, line_y: np.ndarray, rng: np.random.Generator):
        h = spec.headland_m
        self.x0, self.y0 = -h, -h
        x1, y1 = spec.line_length_m + h, float(line_y[-1]) + h
        self.nx = int(math.ceil((x1 - self.x0) / GRID_M)) + 1
        self.ny = int(math.ceil((y1 - self.y0) / GRID_M)) + 1
        xs = self.x0 + np.arange(self.nx) * GRID_M
        ys = self.y0 + np.arange(self.ny) * GRID_M
        X, Y = np.meshgrid(xs, ys)  # (ny, nx)
        Z = X * math.tan(math.radians(spec.slope_along_deg)) + Y * math.tan(math.radians(spec.slope_across_deg))
        for d in spec.ditches:
            Z -= d.depth_m * np.exp(-0.5 * ((X - d.at_m) / (d.width_m / 4)) ** 2)
        if spec.ruts_depth_m > 0:
            centres = (line_y[:-1] + line_y[1:]) / 2
            in_lane = (X > 0) & (X < spec.line_length_m)
            for c in centres:
                for side in (-TRACK_M / 2, TRACK_M / 2):
                    Z -= in_lane * spec.ruts_depth_m * np.exp(-0.5 * ((Y - c - side) / 0.08) ** 2)
        if spec.roughness_m > 0:
            for _ in range(6):
                kx, ky = rng.uniform(0.2, 1.5, 2) * rng.choice([-1, 1], 2)
                Z += spec.roughness_m / 3 * np.sin(kx * X + ky * Y + rng.uniform(0, 2 * np.pi))
        self.z = Z.astype(np.float64)

    def height(self, x, y):
        """Bilinear height at field-frame (x, y); scalars or arrays. Outside the grid: clamped."""
        fx = np.clip((np.asarray(x, float) - self.x0) / GRID_M, 0, self.nx - 1.000001)
        fy = np.clip((np.asarray(y, float) - self.y0) / GRID_M, 0, self.ny - 1.000001)
        ix, iy = np.floor(fx).astype(int), np.floor(fy).astype(int)
        tx, ty = fx - ix, fy - iy
        z = self.z
        return ((1 - tx) * (1 - ty) * z[iy, ix] + tx * (1 - ty) * z[iy, ix + 1]
                + (1 - tx) * ty * z[iy + 1, ix] + tx * ty * z[iy + 1, ix + 1])
