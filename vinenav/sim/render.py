"""Headless RGB-D rendering: colour and depth read back from one render pass per camera.

MuJoCo renders through EGL (Mesa llvmpipe on a CPU-only machine, ``MUJOCO_GL=egl``). Depth is
the z distance along the optical axis in metres, as a RealSense reports it, then turned into
the driver's uint16 millimetres with D435-like noise (std ~ 0.0025 z^2) and holes (0) beyond
range and at grazing angles.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402


class RGBDRenderer:
    def __init__(self, model: mujoco.MjModel, width: int, height: int, hide_groups: tuple[int, ...] = (3,),
                 lod_near_m: float = 6.0):
        self.model = model
        self.width, self.height = width, height
        self._gl = mujoco.GLContext(max(width, 640), max(height, 480))
        self._gl.make_current()
        self.scene = mujoco.MjvScene(model, maxgeom=max(1000, model.ngeom + 100))
        self.context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.context)
        self.option = mujoco.MjvOption()
        for g in hide_groups:
            self.option.geomgroup[g] = 0
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0  # nothing in a vineyard is a mirror
        # the skybox costs llvmpipe ~6 ms a frame; the sky is painted into the pixels with no
        # return instead: the world's haze colour at the horizon, a little deeper above
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
        # haze (look.fog_m): the world says so with a numeric "fog"
        self.scene.flags[mujoco.mjtRndFlag.mjRND_FOG] = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, "fog") >= 0)
        haze = np.asarray(model.vis.rgba.haze[:3], dtype=np.float64)
        rows = np.linspace(0.82, 1.0, height)[:, None] * haze[None, :]
        self._sky = np.ascontiguousarray(np.broadcast_to((np.clip(rows, 0, 1) * 255).astype(np.uint8)[:, None, :],
                                                         (height, width, 3)))
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.viewport = mujoco.MjrRect(0, 0, width, height)
        self._rgb = np.empty((height, width, 3), np.uint8)
        self._depth = np.empty((height, width), np.float32)
        self._alpha = model.geom_rgba[:, 3].copy()
        self._cullable = np.array([model.geom_bodyid[i] == 0 for i in range(model.ngeom)])
        # level of detail: geoms named *_fine_* / *_coarse_* come in pairs
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) or "" for i in range(model.ngeom)]
        self._fine = np.array(["_fine_" in n for n in names])
        self._coarse = np.array(["_coarse_" in n for n in names])
        self.lod_near_m = lod_near_m
        ext = model.stat.extent
        self.near = model.vis.map.znear * ext
        self.far = model.vis.map.zfar * ext

    def render(self, data: mujoco.MjData, camera: str | int) -> tuple[np.ndarray, np.ndarray]:
        """(rgb uint8 HxWx3, depth float32 metres HxW; far plane = no return)."""
        self._gl.make_current()
        cid = camera if isinstance(camera, int) else mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cid < 0:
            raise KeyError(f"no camera {camera!r} in the world")
        self.camera.fixedcamid = cid
        self._cull(data, cid)
        mujoco.mjv_updateScene(self.model, data, self.option, None, self.camera, mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        mujoco.mjr_render(self.viewport, self.scene, self.context)
        mujoco.mjr_readPixels(self._rgb, self._depth, self.viewport, self.context)
        rgb = np.flipud(self._rgb).copy()
        d = np.flipud(self._depth)
        cv2.copyTo(self._sky, (d >= 1.0).view(np.uint8), rgb)  # in place; numpy's masked copy is 100x slower
        z = d * np.float32(-(1.0 - self.near / self.far))  # OpenGL depth -> metres along the axis
        z += np.float32(1.0)
        np.divide(np.float32(self.near), z, out=z)
        z[d >= 1.0] = np.inf
        return rgb, z

    def _cull(self, data: mujoco.MjData, cid: int) -> None:
        """Hide static geoms that cannot be in this camera's view (behind it, outside its
        horizontal field of view, or beyond the far plane): MuJoCo skips geoms of alpha 0."""
        m = self.model
        pos = data.cam_xpos[cid]
        fwd = -data.cam_xmat[cid].reshape(3, 3)[:, 2]
        rel = data.geom_xpos - pos
        dist = np.linalg.norm(rel, axis=1) + 1e-9
        r = m.geom_rbound
        fovy = np.radians(m.cam_fovy[cid])
        hfov = np.arctan(np.tan(fovy / 2) * self.width / self.height)
        along = rel @ fwd
        cosang = np.clip(along / dist, -1, 1)
        margin = np.arcsin(np.clip(r / dist, 0, 1))
        visible = (dist - r < self.far) & ((np.arccos(cosang) - margin < hfov * 1.15) | (dist < r))
        visible |= ~self._cullable
        near = dist - r < self.lod_near_m
        visible &= ~(self._fine & ~near) & ~(self._coarse & near)
        m.geom_rgba[:, 3] = np.where(visible, self._alpha, 0.0)

    def close(self) -> None:
        self.context.free()
        self._gl.free()


class DepthNoise:
    """Unit normal noise fields drawn once and reused by random pick: per-pixel noise without
    drawing 300k normals per frame (the expensive part of simulating a depth camera)."""

    def __init__(self, shape: tuple[int, int], rng: np.random.Generator, bank: int = 8):
        self.rng = rng
        self.fields = rng.standard_normal((bank, *shape), dtype=np.float32)

    def sample(self) -> np.ndarray:
        return self.fields[int(self.rng.integers(len(self.fields)))]


def depth_to_mm(z_m: np.ndarray, noise: DepthNoise | np.random.Generator | np.ndarray | None, max_m: float = 10.0,
                noise_k: float = 0.0025, grazing: float = 0.25) -> np.ndarray:
    """Metres -> uint16 millimetres as a D435 driver publishes: noisy (std noise_k * z^2), 0 where
    invalid (no return, nearer than 0.1 m, beyond ``max_m``, or a surface seen edge-on: a depth
    step between neighbouring pixels larger than ``grazing`` times the depth)."""
    z = np.asarray(z_m, dtype=np.float32)
    valid = (z > 0.1) & (z <= max_m)  # inf (no return) fails the second test
    zc = np.where(valid, z, np.float32(0.0))
    if grazing > 0:
        g = np.empty_like(zc)
        np.subtract(zc[:, 1:], zc[:, :-1], out=g[:, :-1])
        g[:, -1] = 0
        np.abs(g, out=g)
        gv = np.empty_like(zc)
        np.subtract(zc[1:], zc[:-1], out=gv[:-1])
        gv[-1] = 0
        np.abs(gv, out=gv)
        np.maximum(g, gv, out=g)
        np.multiply(zc, np.float32(grazing), out=gv)
        np.maximum(gv, np.float32(0.1 * grazing), out=gv)
        valid &= g < gv
    if noise is not None and noise_k > 0:
        if isinstance(noise, np.ndarray):  # a unit-noise field drawn by the caller
            n = noise
        elif isinstance(noise, DepthNoise):
            n = noise.sample()
        else:
            n = noise.standard_normal(z.shape, dtype=np.float32)
        sq = zc * zc
        sq *= n
        sq *= np.float32(noise_k)
        zc += sq
    zc *= np.float32(1000.0)
    zc += np.float32(0.5)
    np.clip(zc, 1, 65535, out=zc)
    zc *= valid  # invalid -> 0
    return zc.astype(np.uint16)
