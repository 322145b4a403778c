"""Merged low-poly meshes: many small static parts (trunks, posts, leaf clusters) become one
MuJoCo mesh per material and chunk of a vine line, so a frame costs a few hundred draw calls
instead of thousands."""

from __future__ import annotations

import math

import numpy as np

_ICO = None


def _icosahedron() -> tuple[np.ndarray, np.ndarray]:
    global _ICO
    if _ICO is None:
        t = (1 + 5 ** 0.5) / 2
        v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                      [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
                      [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
                      [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], int)
        _ICO = (v, f)
    return _ICO


class MeshBuilder:
    """Parts added one by one, written as one mesh. Every vertex also gets texture coordinates
    in metres over the part's surface (around and along a rod, across and up a box, around and up
    a blob), written only when ``mjcf(..., texcoord=True)``: a material's texture then repeats
    over the part at its ``texrepeat`` per metre."""

    def __init__(self) -> None:
        self._v: list[np.ndarray] = []
        self._f: list[np.ndarray] = []
        self._uv: list[np.ndarray] = []
        self._n = 0

    def _add(self, v: np.ndarray, f: np.ndarray, uv: np.ndarray) -> None:
        self._v.append(v)
        self._f.append(f + self._n)
        self._uv.append(uv)
        self._n += len(v)

    def box(self, center, half, yaw: float = 0.0) -> None:
        sx, sy, sz = half
        v = np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)], float)
        c, s = math.cos(yaw), math.sin(yaw)
        uv = np.stack([v[:, 0] + v[:, 1], v[:, 2]], axis=1)  # in the box's own axes: across and up
        v = v @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]]) + np.asarray(center, float)
        f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],
                      [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], int)
        self._add(v, f, uv)

    def rod(self, p0, p1, radius: float, sides: int = 5) -> None:
        p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
        axis = p1 - p0
        length = np.linalg.norm(axis)
        if length < 1e-6:
            return
        a = axis / length
        ref = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        u = np.cross(a, ref)
        u /= np.linalg.norm(u)
        w = np.cross(a, u)
        ang = np.arange(sides) * 2 * np.pi / sides
        ring = radius * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * w)
        v = np.vstack([p0 + ring, p1 + ring])
        f = []
        for i in range(sides):
            j = (i + 1) % sides
            f += [[i, j, sides + j], [i, sides + j, sides + i]]
        around = ang * radius
        uv = np.stack([np.tile(around, 2), np.repeat([0.0, length], sides)], axis=1)
        self._add(v, np.array(f, int), uv)

    def quad(self, p0, p1, p2, p3) -> None:
        """A flat four-cornered patch (corners in order round it), seen from both sides."""
        v = np.array([p0, p1, p2, p3], float)
        uv = v[:, :2].copy()
        self._add(v, np.array([[0, 1, 2], [0, 2, 3], [0, 2, 1], [0, 3, 2]], int), uv)

    def blob(self, center, radii, rng: np.random.Generator | None = None) -> None:
        v, f = _icosahedron()
        r = np.asarray(radii, float)
        uv = np.stack([np.arctan2(v[:, 1], v[:, 0]) * r[:2].mean(), v[:, 2] * r[2]], axis=1)
        v = v * r
        if rng is not None:
            v = v * rng.uniform(0.8, 1.2, (len(v), 1))
        self._add(v + np.asarray(center, float), f, uv)

    @property
    def empty(self) -> bool:
        return self._n == 0

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.vstack(self._v), np.vstack(self._f)

    def mjcf(self, name: str, texcoord: bool = False) -> str:
        v, f = self.arrays()
        vs = " ".join(f"{x:.3f}" for x in v.ravel())
        fs = " ".join(str(i) for i in f.ravel())
        if not texcoord:
            return f'<mesh name="{name}" vertex="{vs}" face="{fs}"/>'
        ts = " ".join(f"{x:.3f}" for x in np.vstack(self._uv).ravel())
        return f'<mesh name="{name}" vertex="{vs}" face="{fs}" texcoord="{ts}"/>'
