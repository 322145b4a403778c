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
    def __init__(self) -> None:
        self._v: list[np.ndarray] = []
        self._f: list[np.ndarray] = []
        self._n = 0

    def _add(self, v: np.ndarray, f: np.ndarray) -> None:
        self._v.append(v)
        self._f.append(f + self._n)
        self._n += len(v)

    def box(self, center, half, yaw: float = 0.0) -> None:
        sx, sy, sz = half
        v = np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)], float)
        c, s = math.cos(yaw), math.sin(yaw)
        v = v @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]]) + np.asarray(center, float)
        f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],
                      [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], int)
        self._add(v, f)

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
        self._add(v, np.array(f, int))

    def blob(self, center, radii, rng: np.random.Generator | None = None) -> None:
        v, f = _icosahedron()
        v = v * np.asarray(radii, float)
        if rng is not None:
            v = v * rng.uniform(0.8, 1.2, (len(v), 1))
        self._add(v + np.asarray(center, float), f)

    @property
    def empty(self) -> bool:
        return self._n == 0

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.vstack(self._v), np.vstack(self._f)

    def mjcf(self, name: str) -> str:
        v, f = self.arrays()
        vs = " ".join(f"{x:.3f}" for x in v.ravel())
        fs = " ".join(str(i) for i in f.ravel())
        return f'<mesh name="{name}" vertex="{vs}" face="{fs}"/>'
