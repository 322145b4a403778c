"""Headless RGB-D rendering: colour and depth read back from one render pass per camera.

MuJoCo renders through EGL (Mesa llvmpipe on a CPU-only machine, ``MUJOCO_GL=egl``). Depth is
the z distance along the optical axis in metres, as a RealSense reports it, then turned into
the driver's uint16 millimetres with D435-like noise (std ~ 0.0025 z^2) and holes (0) beyond
range and at grazing angles.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402


class RGBDRenderer:
    def __init__(self, model: mujoco.MjModel, width: int, height: int, hide_groups: tuple[int, ...] = (3,)):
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
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.viewport = mujoco.MjrRect(0, 0, width, height)
        self._rgb = np.empty((height, width, 3), np.uint8)
        self._depth = np.empty((height, width), np.float32)
        self._alpha = model.geom_rgba[:, 3].copy()
        self._cullable = np.array([model.geom_bodyid[i] == 0 for i in range(model.ngeom)])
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
        z = self.near / (1.0 - d * (1.0 - self.near / self.far))
        z[d >= 1.0] = np.inf
        return rgb, z.astype(np.float32)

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
        m.geom_rgba[:, 3] = np.where(visible, self._alpha, 0.0)

    def close(self) -> None:
        self.context.free()
        self._gl.free()


def depth_to_mm(z_m: np.ndarray, rng: np.random.Generator | None, max_m: float = 10.0,
                noise_k: float = 0.0025, grazing: float = 0.25) -> np.ndarray:
    """Metres -> uint16 millimetres as a D435 driver publishes: noisy, 0 where invalid."""
    z = z_m.astype(np.float64, copy=True)
    valid = np.isfinite(z) & (z > 0.1) & (z <= max_m)
    if grazing > 0:
        # a surface seen at a grazing angle returns nothing: large relative depth change per pixel
        gy, gx = np.gradient(np.where(valid, z, 0.0))
        valid &= np.hypot(gx, gy) < grazing * np.maximum(z, 0.1)
    z = np.where(valid, z, 0.0)
    if rng is not None and noise_k > 0:
        z += rng.standard_normal(z.shape) * noise_k * z * z
    out = np.zeros(z.shape, np.uint16)
    out[valid] = np.clip(np.round(z[valid] * 1000.0), 1, 65535).astype(np.uint16)
    return out
