"""Looks the renderer does not have, drawn per training image (sim-to-real randomization).

The simulator's surfaces are flat colours with little texture, its skies gradients and its camera
one pipeline; real leaves, grass, soil and bark are high-frequency textures, and every camera
has its own tone curve, sharpening and noise. Four kinds of change, each drawn per image:

- **texture families** (``retexture``): the frame is split into its surfaces by colour (a
  rendered surface is nearly one colour, so a k-means of the colours finds them), and each
  surface's luminance is modulated by a texture of one of ``TEXTURES``: value noise of several
  octaves, ridged noise, cells, stripes, and the photo textures scikit-image ships
  (``skimage.data``: grass, gravel, brick; BSD-3-Clause);
- **style** (``random_convolution``, ``colour_statistics``): a random convolution of the image
  blended with it (Xu et al., ICLR 2021: random convolutions keep shapes and change local
  texture and colour), tone curves per channel, hue and saturation;
- **spectra of photographs** (``amplitude_mix``): the image's Fourier amplitude, per channel,
  mixed with a photograph's while its phase (where the edges are) is kept (Xu et al., CVPR 2021,
  "A Fourier-based framework for domain generalization"): a render's flat surfaces have little
  energy at high frequencies, a photograph's much; the photographs are ``SPECTRUM_PHOTOS``
  (``--looks spectra`` only);
- **camera pipelines** (``PIPELINES``): a webcam, a ZED's, a D435's colour and a phone's
  rendering of the same light: tone curve, sharpening, chroma noise, radial lens distortion and a
  rolling shutter. The two geometric effects move image, depth and label together.

``TRAIN_LOOKS`` are drawn in training; ``HELD_OUT_LOOKS`` are never trained on: the calibration
renders a share of its frames with them (``vinenav calibrate --held-out-looks``), so that it
sees what a frame unlike the training looks like to the network (its novelty, model/novelty.py)
and how often the paths found there are wrong.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

# the texture families; "photo:NAME" is scikit-image's photo texture NAME
TEXTURES = ("value", "ridged", "cells", "stripes", "photo:grass", "photo:gravel", "photo:brick")
PIPELINES = ("webcam", "zed", "d435", "phone")
# what training draws from, and what is kept from it for the calibration to meet unseen
TRAIN_LOOKS = {"textures": ("value", "ridged", "stripes", "photo:grass", "photo:gravel"),
               "pipelines": ("webcam", "zed", "d435")}
HELD_OUT_LOOKS = {"textures": ("cells", "photo:brick"), "pipelines": ("phone",)}

# photographs whose amplitude spectra ``amplitude_mix`` lends (scikit-image's ``data``: outdoor and
# indoor scenes and the two surface photos training draws; none of HELD_OUT_LOOKS' brick)
SPECTRUM_PHOTOS = ("grass", "gravel", "rocket", "coffee", "chelsea", "astronaut")
# ``--looks spectra``: the training looks and the photographs' spectra
SPECTRA_LOOKS = {**TRAIN_LOOKS, "spectra": SPECTRUM_PHOTOS}
LOOK_SETS = {"train": TRAIN_LOOKS, "spectra": SPECTRA_LOOKS}  # by ``vinenav train --looks``

STYLE_P = 0.7  # share of training frames given a new look at all (the rest stay as rendered)


@functools.cache
def _photo(name: str) -> np.ndarray:
    """A scikit-image photo texture as zero-mean, unit-variance float32 luminance."""
    import skimage.data

    img = getattr(skimage.data, name)().astype(np.float32)
    if img.ndim == 3:
        img = img.mean(axis=2)
    return (img - img.mean()) / (img.std() + 1e-6)


def _value_noise(h: int, w: int, rng: np.random.Generator, octaves: int) -> np.ndarray:
    out = np.zeros((h, w), np.float32)
    amp, cell = 1.0, float(rng.uniform(2, 6))
    for _ in range(octaves):
        gh, gw = max(2, int(h / cell) + 2), max(2, int(w / cell) + 2)
        grid = rng.standard_normal((gh, gw)).astype(np.float32)
        out += amp * cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)
        amp, cell = amp * 0.55, cell * 2.0
    return out


def texture(kind: str, shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """A (h, w) zero-mean, unit-variance texture of family ``kind`` at a random scale."""
    h, w = shape
    if kind == "value":
        t = _value_noise(h, w, rng, int(rng.integers(2, 5)))
    elif kind == "ridged":
        t = -np.abs(_value_noise(h, w, rng, int(rng.integers(2, 4))))
    elif kind == "cells":
        n = int(rng.integers(20, 200))
        mask = np.full((h, w), 255, np.uint8)
        mask[rng.integers(0, h, n), rng.integers(0, w, n)] = 0
        t = cv2.distanceTransform(mask, cv2.DIST_L2, 3).astype(np.float32)
    elif kind == "stripes":
        ang, period = rng.uniform(0, np.pi), rng.uniform(2, 12)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        t = np.sin((xx * np.cos(ang) + yy * np.sin(ang)) * (2 * np.pi / period)) + 0.5 * _value_noise(h, w, rng, 2)
    elif kind.startswith("photo:"):
        src = _photo(kind[6:])
        scale = rng.uniform(0.15, 0.6)  # of the photo's 512 px over the frame
        sh, sw = int(min(src.shape[0], max(8, h / scale))), int(min(src.shape[1], max(8, w / scale)))
        y, x = int(rng.integers(0, src.shape[0] - sh + 1)), int(rng.integers(0, src.shape[1] - sw + 1))
        t = cv2.resize(src[y:y + sh, x:x + sw], (w, h), interpolation=cv2.INTER_AREA)
    else:
        raise ValueError(f"texture {kind!r} is not one of {', '.join(TEXTURES)}")
    t = t.astype(np.float32)
    return (t - t.mean()) / (t.std() + 1e-6)


def surfaces(rgb: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """(h, w) surface index 0..k-1 of each pixel: a k-means of the colours (a rendered surface is
    nearly one colour)."""
    x = rgb.reshape(-1, 3).astype(np.float32)
    crit = (cv2.TERM_CRITERIA_MAX_ITER + cv2.TERM_CRITERIA_EPS, 4, 1.0)
    cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
    _, lab, _ = cv2.kmeans(x[:: 4], k, None, crit, 1, cv2.KMEANS_PP_CENTERS)
    centres = np.array([x[:: 4][lab[:, 0] == i].mean(axis=0) if (lab[:, 0] == i).any() else np.zeros(3)
                        for i in range(k)], np.float32)
    d = ((x[:, None, :] - centres[None]) ** 2).sum(axis=2)
    return d.argmin(axis=1).reshape(rgb.shape[:2])


def retexture(rgb: np.ndarray, rng: np.random.Generator, families=TRAIN_LOOKS["textures"]) -> np.ndarray:
    """Each surface's luminance modulated by a texture of one of ``families`` (its own scale and
    strength), and its colour moved a little: flat renders get the high frequencies of real
    surfaces."""
    h, w = rgb.shape[:2]
    k = int(rng.integers(3, 6))
    seg = surfaces(rgb, k, rng)
    x = rgb.astype(np.float32)
    gain = np.ones((h, w), np.float32)
    tint = np.zeros((h, w, 3), np.float32)
    for i in range(k):
        m = seg == i
        if not m.any() or rng.random() < 0.2:
            continue
        t = texture(str(rng.choice(families)), (h, w), rng)
        gain[m] = 1.0 + float(rng.uniform(0.08, 0.35)) * np.clip(t[m], -2.5, 2.5)
        tint[m] = rng.normal(0, 10, 3)
    soft = cv2.GaussianBlur(gain, (0, 0), 0.6)
    return np.clip(x * soft[..., None] + tint, 0, 255).astype(np.uint8)


def random_convolution(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A random convolution (k 1, 3 or 5; Gaussian weights) standardized to the image's own channel
    statistics and blended with it."""
    k = int(rng.choice([1, 3, 5]))
    wts = rng.normal(0, 1.0 / np.sqrt(3 * k * k), (3, 3, k, k)).astype(np.float32)
    x = rgb.astype(np.float32)
    out = np.zeros_like(x)
    for o in range(3):
        for c in range(3):
            out[..., o] += cv2.filter2D(x[..., c], -1, wts[o, c], borderType=cv2.BORDER_REFLECT)
    mu, sd = x.reshape(-1, 3).mean(0), x.reshape(-1, 3).std(0) + 1e-3
    out = (out - out.reshape(-1, 3).mean(0)) / (out.reshape(-1, 3).std(0) + 1e-3) * sd + mu
    a = float(rng.uniform(0.2, 0.7))
    return np.clip((1 - a) * x + a * out, 0, 255).astype(np.uint8)


@functools.cache
def _spectrum(name: str, shape: tuple[int, int]) -> np.ndarray:
    """The (h, w, 3) Fourier amplitude of scikit-image photo ``name`` resized to ``shape``, each
    channel scaled to unit mean amplitude (a grey photo's channels are its luminance)."""
    import skimage.data

    img = getattr(skimage.data, name)().astype(np.float32)
    img = np.repeat(img[..., None], 3, axis=2) if img.ndim == 2 else img[..., :3]
    img = cv2.resize(img, (shape[1], shape[0]), interpolation=cv2.INTER_AREA)
    amp = np.abs(np.fft.fft2(img, axes=(0, 1)))
    return (amp / (amp.reshape(-1, 3).mean(0) + 1e-6)).astype(np.float32)


def amplitude_mix(rgb: np.ndarray, rng: np.random.Generator, photos=SPECTRUM_PHOTOS,
                  strength: tuple[float, float] = (0.1, 0.6)) -> np.ndarray:
    """The frame's Fourier amplitude per channel mixed with a photograph's (one of ``photos``,
    at the frame's own mean amplitude) by a share drawn from ``strength``; its phase and mean
    colour kept: the shapes stay where they were, their texture and contrast become a photo's."""
    x = rgb.astype(np.float32)
    f = np.fft.fft2(x, axes=(0, 1))
    amp, phase = np.abs(f), np.angle(f)
    ref = _spectrum(str(rng.choice(photos)), x.shape[:2]) * amp.reshape(-1, 3).mean(0)
    lam = float(rng.uniform(*strength))
    mixed = (1 - lam) * amp + lam * ref
    mixed[0, 0] = amp[0, 0]  # the mean colour is the frame's
    out = np.real(np.fft.ifft2(mixed * np.exp(1j * phase), axes=(0, 1)))
    return np.clip(out, 0, 255).astype(np.uint8)


def colour_statistics(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Tone curve per channel (gamma), a hue turn and a saturation change (real frames in sun are
    far more saturated than the renders)."""
    x = rgb.astype(np.float32) / 255.0
    x = np.power(np.clip(x, 0, 1), rng.uniform(0.75, 1.35, 3).astype(np.float32))
    hsv = cv2.cvtColor((x * 255).astype(np.uint8), cv2.COLOR_RGB2HSV).astype(np.float32)
    hsv[..., 0] = (hsv[..., 0] + rng.uniform(-10, 10)) % 180
    hsv[..., 1] = np.clip(hsv[..., 1] * rng.uniform(0.7, 1.8), 0, 255)
    return cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2RGB)


def _tone(x: np.ndarray, kind: str, rng: np.random.Generator) -> np.ndarray:
    """x in 0..1 through a camera's tone curve."""
    if kind == "s":  # a contrasty consumer curve
        a = rng.uniform(4, 9)
        y = 1 / (1 + np.exp(-a * (x - 0.5)))
        return (y - y.min()) / (np.ptp(y) + 1e-6) if np.ptp(y) > 0 else y
    if kind == "filmic":  # highlights rolled off
        return x * (1 + rng.uniform(0.5, 2.0)) / (1 + rng.uniform(0.5, 2.0) * x)
    if kind == "hdr":  # local tone mapping: shadows lifted, local contrast up
        base = cv2.GaussianBlur(x, (0, 0), 6)
        return np.clip(x + rng.uniform(0.3, 0.8) * (x - base) + 0.25 * (1 - base) * base, 0, 1)
    return np.power(x, rng.uniform(0.8, 1.25))


PIPELINE_PARAMS = {
    # tone curve, sharpening amount, chroma noise (levels), lens k1 range, rolling-shutter shear range
    "webcam": ("s", (0.0, 0.6), (3, 10), (-0.18, -0.05), (0.0, 0.06)),
    "zed": ("gamma", (0.3, 1.0), (1, 5), (-0.10, 0.02), (0.0, 0.03)),
    "d435": ("filmic", (0.0, 0.4), (2, 7), (-0.04, 0.04), (0.0, 0.04)),
    "phone": ("hdr", (1.0, 2.2), (0, 3), (-0.02, 0.08), (0.0, 0.02)),
}


def lens_and_shutter_maps(w: int, h: int, k1: float, shear: float) -> tuple[np.ndarray, np.ndarray]:
    """Remap grids (map_x, map_y) of an image of size (w, h) through radial distortion ``k1``
    (barrel < 0) and a rolling shutter (each row shifted by ``shear`` x its distance from the
    middle row, a camera turning while it reads out): the source pixel of each output pixel."""
    f = 0.9 * w
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    xn, yn = (xx - (w - 1) / 2) / f, (yy - (h - 1) / 2) / f
    r2 = xn * xn + yn * yn
    s = 1 + k1 * r2
    mx = xn * s * f + (w - 1) / 2 + shear * (yy - (h - 1) / 2)
    my = yn * s * f + (h - 1) / 2
    return mx.astype(np.float32), my.astype(np.float32)


def pipeline_colour(rgb: np.ndarray, kind: str, rng: np.random.Generator) -> np.ndarray:
    """The colour part of camera pipeline ``kind``: tone curve, sharpening and chroma noise."""
    tone, sharp, chroma, _, _ = PIPELINE_PARAMS[kind]
    x = _tone(rgb.astype(np.float32) / 255.0, tone, rng)
    amt = rng.uniform(*sharp)
    if amt > 0:
        x = np.clip(x + amt * (x - cv2.GaussianBlur(x, (0, 0), rng.uniform(0.7, 1.5))), 0, 1)
    img = (x * 255).astype(np.uint8)
    ycc = cv2.cvtColor(img, cv2.COLOR_RGB2YCrCb).astype(np.float32)
    h, w = img.shape[:2]
    n = rng.uniform(*chroma)
    if n > 0:
        small = rng.standard_normal((max(2, h // 4), max(2, w // 4), 2)).astype(np.float32) * n
        ycc[..., 1:] += cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)
    return cv2.cvtColor(np.clip(ycc, 0, 255).astype(np.uint8), cv2.COLOR_YCrCb2RGB)


def camera_pipeline(rgb: np.ndarray, depth: np.ndarray, label: np.ndarray, rng: np.random.Generator,
                    pipelines=TRAIN_LOOKS["pipelines"]):
    """The frame as one of ``pipelines`` would give it: tone curve, sharpening, chroma noise, lens
    distortion and rolling shutter (the last two on depth and label as well)."""
    kind = str(rng.choice(pipelines))
    _, _, _, k1r, shr = PIPELINE_PARAMS[kind]
    img = pipeline_colour(rgb, kind, rng)
    h, w = img.shape[:2]
    k1 = rng.uniform(*k1r)
    shear = rng.uniform(*shr) * (1 if rng.random() < 0.5 else -1)
    if abs(k1) > 1e-3 or abs(shear) > 1e-3:
        mx, my = lens_and_shutter_maps(w, h, k1, shear)
        img = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        depth = cv2.remap(depth, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        lh, lw = label.shape
        lx, ly = lens_and_shutter_maps(lw, lh, k1, shear * lw / w * h / lh)
        label = cv2.remap(label, lx, ly, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return img, depth, label


def new_look(rgb: np.ndarray, depth: np.ndarray, label: np.ndarray, rng: np.random.Generator,
             looks: dict = TRAIN_LOOKS, p: float = STYLE_P):
    """One frame's look, drawn: with probability ``p`` some of retexture, random convolution,
    a photograph's spectrum (where ``looks`` has ``spectra``), colour statistics and a camera
    pipeline of ``looks`` (uint8 RGB, uint16 depth and uint8 label in and out)."""
    if rng.random() >= p:
        return rgb, depth, label
    if rng.random() < 0.6:
        rgb = retexture(rgb, rng, looks["textures"])
    if rng.random() < 0.35:
        rgb = random_convolution(rgb, rng)
    if looks.get("spectra") and rng.random() < 0.35:
        rgb = amplitude_mix(rgb, rng, looks["spectra"])
    if rng.random() < 0.6:
        rgb = colour_statistics(rgb, rng)
    if rng.random() < 0.6:
        rgb, depth, label = camera_pipeline(rgb, depth, label, rng, looks["pipelines"])
    return rgb, depth, label


def held_out_look(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A look training never drew (``HELD_OUT_LOOKS``: other texture families and a phone's
    pipeline, always both), for the calibration; colour only, the geometry left as rendered so
    that the frame's truth stays the simulator's."""
    rgb = retexture(rgb, rng, HELD_OUT_LOOKS["textures"])
    kind = str(rng.choice(HELD_OUT_LOOKS["pipelines"]))
    return colour_statistics(pipeline_colour(rgb, kind, rng), rng)
