"""What a real camera does to the rendered image outdoors: exposure (fixed or a slow
auto-exposure), white balance, vignetting, motion blur, sensor noise and JPEG for colour; holes
at depth edges (thin posts, wires and foliage edges vanish), sunlit dropouts and flying pixels
for a D435's depth. Specified per vineyard (``camera_effects``, ``depth_effects`` in the spec),
drawn at random in random vineyards, off in the presets.

Deterministic for a seed and a frame sequence (one generator per simulator). numpy and OpenCV
only; OpenCV releases the GIL, so the simulator runs this beside the next render.
"""

from __future__ import annotations

import cv2
import numpy as np

from vinenav.sim.spec import CameraEffects, DepthEffects

AE_TARGET = 0.36  # mean brightness the auto-exposure steers to (an 8-bit mean of ~92)


class CameraLook:
    """Colour effects of one simulator's cameras; each camera keeps its own auto-exposure."""

    def __init__(self, fx: CameraEffects, shape: tuple[int, int], fy_px: float, rng: np.random.Generator):
        self.fx = fx
        h, w = shape
        self.fy = fy_px
        self.rng = rng
        self._gain: dict[str, float] = {}
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = ((xx - (w - 1) / 2) ** 2 + (yy - (h - 1) / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
        wb = np.asarray(fx.white_balance, np.float32)
        # vignetting (cos^4-like falloff to 1 - vignetting in the corners) and white balance, one map
        self._map = ((1.0 - fx.vignetting * r2)[..., None] * wb[None, None, :]).astype(np.float32)
        self._noise = (rng.standard_normal((4, h, w, 3), dtype=np.float32) * fx.noise_std if fx.noise_std > 0 else None)

    def exposure(self, cam: str, rgb: np.ndarray, dt_s: float) -> float:
        """The gain this frame is exposed with: fixed, or following the scene's brightness with
        the auto-exposure's time constant (so a camera turning into the sun is too bright for a
        while, as a real one is)."""
        base = 2.0 ** self.fx.exposure_ev
        if self.fx.auto_exposure_s <= 0:
            return base
        mean = float(rgb[::8, ::8].mean()) / 255.0 + 1e-3
        want = float(np.clip(AE_TARGET / mean, 0.5, 2.0))
        g = self._gain.get(cam)
        g = want if g is None else g + (want - g) * min(dt_s / self.fx.auto_exposure_s, 1.0)
        self._gain[cam] = g
        return base * g

    def apply(self, cam: str, rgb: np.ndarray, dt_s: float, yaw_rate: float, speed: float) -> np.ndarray:
        fx = self.fx
        gain = self.exposure(cam, rgb, dt_s)
        x = rgb.astype(np.float32)
        if fx.motion_blur_ms > 0:
            # the image moves by about yaw rate x exposure x focal length (sideways), plus a little
            # for the forward motion; a line kernel of that length
            px = abs(yaw_rate) * fx.motion_blur_ms / 1000.0 * self.fy + speed * fx.motion_blur_ms / 1000.0 * 8.0
            n = int(round(px))
            if n >= 2:
                n = min(n, 31)
                k = np.zeros((1, n), np.float32) + 1.0 / n
                x = cv2.filter2D(x, -1, k if abs(yaw_rate) * self.fy >= speed * 8.0 else k.T)
        x *= self._map
        x *= np.float32(gain)
        if self._noise is not None:
            x += self._noise[int(self.rng.integers(len(self._noise)))]
        out = np.clip(x, 0, 255).astype(np.uint8)
        if fx.jpeg_quality > 0:
            ok, buf = cv2.imencode(".jpg", out[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(fx.jpeg_quality)])
            if ok:
                out = np.ascontiguousarray(cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1])
        return out


def depth_artefacts(depth_mm: np.ndarray, rgb: np.ndarray, fx: DepthEffects, rng: np.random.Generator) -> np.ndarray:
    """D435 outdoor artefacts on the driver's uint16 millimetres (0 = no depth), in place:

    - holes ``edge_holes_px`` wide around depth steps (> 8 % of the depth): thin structures and
      foliage edges lose their depth, as stereo matching fails there;
    - flying pixels: a share of the pixels at those steps get a depth between the two sides;
    - sunlit dropouts: in patches (a coarse random field) of the brightest surfaces the depth is
      lost, as the projector's pattern drowns in sunlight and bright texture saturates.
    """
    d = depth_mm
    if not fx.active:
        return d
    if fx.edge_holes_px > 0 or fx.flying_pixels > 0:
        k = np.ones((3, 3), np.uint8)
        zmax = cv2.dilate(d, k)
        zmin = cv2.erode(d | ((d == 0).view(np.uint8) * np.uint16(65535)), k)  # holes do not make edges
        # a step of more than 8 % of the depth within a pixel's neighbourhood
        edge = (zmax.astype(np.float32) * np.float32(0.92) > zmin) & (d > 0)
        idx = np.flatnonzero(edge)
        if fx.flying_pixels > 0 and len(idx):
            fly = idx[rng.random(len(idx), dtype=np.float32) < fx.flying_pixels]
            t = rng.random(len(fly), dtype=np.float32)
            lo, hi = zmin.ravel()[fly].astype(np.float32), zmax.ravel()[fly].astype(np.float32)
            d.ravel()[fly] = (lo + (hi - lo) * t).astype(np.uint16)
        if fx.edge_holes_px > 0 and len(idx):
            n = 2 * fx.edge_holes_px - 1
            holes = cv2.dilate(edge.view(np.uint8), np.ones((n, n), np.uint8))
            d[holes.view(bool)] = 0
    if fx.sun_dropout > 0:
        grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY) if rgb.ndim == 3 else rgb
        h, w = d.shape
        coarse = rng.random((max(h // 24, 2), max(w // 24, 2)), dtype=np.float32)
        patches = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_LINEAR) < fx.sun_dropout
        bright = grey >= max(float(np.percentile(grey[::4, ::4], 70)), 120.0)  # the brightest lit surfaces
        d[patches & bright] = 0
    return d
