"""Training data from an annotated dataset: frames resized to the network input once and kept
in memory, augmentations that stay valid for heatmaps.

- The whole split is resized once (RGB with area averaging, depth with nearest neighbour so no
  invalid zero is averaged into a valid range, the label with area averaging) and held as
  compact arrays: at 160x120 a frame is 95 kB, so a few thousand frames fit easily.
- Augmentations (training only): colour (brightness, contrast, saturation, a small hue shift
  of the channels' gains), depth noise growing with the square of the distance and random
  dropouts to 0 as a D435 gives, depth dropped whole or in blocks (``drop_depth``: the network
  must find the lane from colour alone when depth is lost outdoors), another camera pose and
  field of view (pitch, roll and focal length: an exact homography of image, depth and label,
  ``camera_homography``), a cheaper camera's blur, noise and JPEG (``degrade``), and a
  horizontal flip of image, depth and label together (the lane's centre flips with the image, so
  the label stays true).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import torch

from vinenav.recording.dataset import Dataset


class FrameCache:
    """One split of a dataset at the network's input size: rgb (N, h, w, 3) uint8, depth (N, h,
    w) uint16 mm, label (N, h/2, w/2) uint8."""

    def __init__(self, ds: Dataset, split: str | None, size: tuple[int, int], progress=None,
                 max_frames: int | None = None):
        w, h = size
        idx = ds.frames(split)
        if max_frames is not None and len(idx) > max_frames:
            idx = [idx[int(i)] for i in np.linspace(0, len(idx) - 1, max_frames).round()]
        self.index = idx
        n = len(idx)
        self.rgb = np.empty((n, h, w, 3), np.uint8)
        self.depth = np.empty((n, h, w), np.uint16)
        self.label = np.empty((n, h // 2, w // 2), np.uint8)
        self.meta = []
        for j, i in enumerate(idx):
            s = ds.sample(i)
            self.rgb[j] = cv2.resize(np.asarray(s.rgb), (w, h), interpolation=cv2.INTER_AREA)
            self.depth[j] = cv2.resize(np.asarray(s.depth_mm), (w, h), interpolation=cv2.INTER_NEAREST)
            self.label[j] = cv2.resize(np.asarray(s.label), (w // 2, h // 2), interpolation=cv2.INTER_AREA)
            self.meta.append(s.meta)
            if progress and (j + 1) % 500 == 0:
                progress(j + 1, n)

    def __len__(self) -> int:
        return len(self.index)

    @classmethod
    def concat(cls, parts: list[FrameCache]) -> FrameCache:
        """Several datasets' frames as one (e.g. front and back cameras, or two fields)."""
        if len(parts) == 1:
            return parts[0]
        out = cls.__new__(cls)
        out.index = [i for p in parts for i in p.index]
        out.rgb = np.concatenate([p.rgb for p in parts])
        out.depth = np.concatenate([p.depth for p in parts])
        out.label = np.concatenate([p.label for p in parts])
        out.meta = [m for p in parts for m in p.meta]
        return out


DEPTH_ALL_P = 0.2  # share of training frames whose depth is dropped whole (a D435 blinded by the sun)
DEPTH_PART_P = 0.3  # share with blocks of it dropped (sunlit patches, foliage edges, thin structures)


def drop_depth(d: np.ndarray, rng: np.random.Generator) -> str:
    """Drop depth in whole or in part, in place, so that the network does not lean on it alone:
    all of it in ``DEPTH_ALL_P`` of the frames, 1-4 rectangles covering 10-60 % of the image in
    ``DEPTH_PART_P``. Returns what was done (``all``, ``part``, ``none``)."""
    r = rng.random()
    if r < DEPTH_ALL_P:
        d[:] = 0
        return "all"
    if r < DEPTH_ALL_P + DEPTH_PART_P:
        h, w = d.shape
        for _ in range(int(rng.integers(1, 5))):
            bh, bw = int(h * rng.uniform(0.3, 0.8)), int(w * rng.uniform(0.3, 0.8))
            y, x = int(rng.integers(0, h - bh + 1)), int(rng.integers(0, w - bw + 1))
            d[y:y + bh, x:x + bw] = 0
        return "part"
    return "none"


GEOMETRY_P = 0.5  # share of training frames seen through another camera pose and field of view
# another camera: pitch (down positive; cameras mounted more level than ours, 12 deg down, are
# common), roll (uniform +-) and focal length scale
PITCH_DEG, ROLL_DEG, ZOOM = (-10.0, 8.0), 5.0, (0.88, 1.25)
FOCAL_PER_WIDTH = 605.6 / 640  # the simulated and packaged camera's focal length over image width


def camera_homography(w: int, h: int, pitch_deg: float, roll_deg: float, zoom: float) -> np.ndarray:
    """The image of a camera turned by ``pitch`` (about its x axis, positive down) and ``roll``
    (about its optical axis) with its focal length scaled by ``zoom``, from the image of ours: a
    rotation about the centre of projection maps images exactly by H = K' R K^-1 (a taller or
    shorter mount is not a homography, and is not simulated here). The principal point is the
    image centre and the focal length the robot description's camera's (605.6 px at 640 px
    width: a 56 deg horizontal field of view)."""
    f = FOCAL_PER_WIDTH * w
    K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]])
    K2 = K.copy()
    K2[0, 0] = K2[1, 1] = f * zoom
    p, r = math.radians(pitch_deg), math.radians(roll_deg)
    Rx = np.array([[1, 0, 0], [0, math.cos(p), -math.sin(p)], [0, math.sin(p), math.cos(p)]])
    Rz = np.array([[math.cos(r), -math.sin(r), 0], [math.sin(r), math.cos(r), 0], [0, 0, 1]])
    return K2 @ Rz @ Rx @ np.linalg.inv(K)


def warp_sample(rgb: np.ndarray, depth: np.ndarray, label: np.ndarray, H: np.ndarray):
    """Image, depth and label through the same homography (the label at its own scale): colour
    and label interpolated, depth nearest (no invented ranges), the border repeated outward."""
    h, w = rgb.shape[:2]
    lh, lw = label.shape
    S = np.diag([lw / w, lh / h, 1.0])
    rgb = cv2.warpPerspective(rgb, H, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    depth = cv2.warpPerspective(depth, H, (w, h), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    label = cv2.warpPerspective(label, S @ H @ np.linalg.inv(S), (lw, lh), flags=cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return rgb, depth, label


def degrade(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A cheaper camera: blur (focus or motion) in 25 % of frames, sensor noise in 30 %, JPEG
    (quality 30-90) in 25 %."""
    if rng.random() < 0.25:
        if rng.random() < 0.5:
            rgb = cv2.GaussianBlur(rgb, (0, 0), float(rng.uniform(0.4, 1.2)))
        else:
            n = int(rng.integers(2, 6))
            k = np.full((1, n), 1.0 / n, np.float32)
            rgb = cv2.filter2D(rgb, -1, k if rng.random() < 0.7 else k.T)
    if rng.random() < 0.3:
        noisy = rgb.astype(np.float32) + rng.standard_normal(rgb.shape, dtype=np.float32) * float(rng.uniform(1, 7))
        rgb = np.clip(noisy, 0, 255).astype(np.uint8)
    if rng.random() < 0.25:
        ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb), [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(30, 91))])
        if ok:
            rgb = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    return rgb


def augment(rgb: np.ndarray, depth_mm: np.ndarray, label: np.ndarray, rng: np.random.Generator,
            looks: str = "none"):
    """One training sample's augmentation (numpy, uint8/uint16 in and out); ``looks="train"``
    first draws a new look for it (model/style.py: texture, style, another camera's pipeline),
    ``looks="spectra"`` those and photographs' spectra."""
    if looks != "none":
        from vinenav.model.style import LOOK_SETS, new_look

        if looks not in LOOK_SETS:
            raise ValueError(f"looks {looks!r} is not none, {', '.join(LOOK_SETS)}")
        rgb, depth_mm, label = new_look(rgb, depth_mm, label, rng, LOOK_SETS[looks])
    if rng.random() < GEOMETRY_P:
        h, w = rgb.shape[:2]
        H = camera_homography(w, h, rng.uniform(*PITCH_DEG), rng.uniform(-ROLL_DEG, ROLL_DEG),
                              rng.uniform(*ZOOM))
        rgb, depth_mm, label = warp_sample(rgb, depth_mm, label, H)
    x = rgb.astype(np.float32)
    # colour: brightness, contrast, saturation, per-channel gain (a white-balance / hue shift)
    x = x * rng.uniform(0.7, 1.3)
    mean = x.mean()
    x = (x - mean) * rng.uniform(0.7, 1.3) + mean
    grey = x.mean(axis=2, keepdims=True)
    x = grey + (x - grey) * rng.uniform(0.6, 1.4)
    x = x * rng.uniform(0.92, 1.08, 3)
    rgb = degrade(np.clip(x, 0, 255).astype(np.uint8), rng)
    # depth: noise ~ d^2 and dropouts
    d = depth_mm.astype(np.float32)
    sigma = rng.uniform(0.0, 0.004) * (d / 1000.0) ** 2 * 1000.0  # mm
    d = d + rng.standard_normal(d.shape).astype(np.float32) * sigma
    d[rng.random(d.shape) < rng.uniform(0.0, 0.05)] = 0
    d[depth_mm == 0] = 0
    drop_depth(d, rng)
    depth = np.clip(d, 0, 65535).astype(np.uint16)
    if rng.random() < 0.5:
        rgb, depth, label = rgb[:, ::-1], depth[:, ::-1], label[:, ::-1]
    return np.ascontiguousarray(rgb), np.ascontiguousarray(depth), np.ascontiguousarray(label)


def to_batch(rgb: np.ndarray, depth: np.ndarray, label: np.ndarray | None = None):
    """uint8 (N, h, w, 3), uint16 (N, h, w), uint8 labels -> normalized input and targets."""
    from vinenav.model.net import normalize_batch

    r = torch.from_numpy(rgb).permute(0, 3, 1, 2).float().div_(255.0)
    d = torch.from_numpy(depth.astype(np.float32)).unsqueeze(1).div_(1000.0)
    x = normalize_batch(r, d)
    y = None if label is None else torch.from_numpy(label).unsqueeze(1).float().div_(255.0)
    return x, y


class Batches:
    """Shuffled (training) or ordered batches of a FrameCache; a subset for one DDP rank."""

    def __init__(self, cache: FrameCache, batch: int, train: bool, seed: int, rank: int = 0, world: int = 1,
                 looks: str = "none"):
        self.cache, self.batch, self.train, self.looks = cache, batch, train, looks
        self.seed, self.rank, self.world = seed, rank, world
        self.epoch = 0

    def __len__(self) -> int:
        n = int(math.ceil(len(self.cache) / self.world))
        return int(math.ceil(n / self.batch))

    def __iter__(self):
        rng = np.random.default_rng((self.seed, self.epoch))
        order = rng.permutation(len(self.cache)) if self.train else np.arange(len(self.cache))
        if self.world > 1:  # the same permutation on every rank, each its own share (padded to equal length)
            per = int(math.ceil(len(order) / self.world))
            order = np.resize(order, per * self.world)[self.rank::self.world]
        aug = np.random.default_rng((self.seed, self.epoch, self.rank, 1))
        for k in range(0, len(order), self.batch):
            sel = order[k:k + self.batch]
            if self.train:
                parts = [augment(self.cache.rgb[i], self.cache.depth[i], self.cache.label[i], aug, self.looks)
                         for i in sel]
                rgb = np.stack([p[0] for p in parts])
                depth = np.stack([p[1] for p in parts])
                label = np.stack([p[2] for p in parts])
            else:
                rgb, depth, label = self.cache.rgb[sel], self.cache.depth[sel], self.cache.label[sel]
            yield to_batch(rgb, depth, label)
