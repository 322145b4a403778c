"""Running the path network: two backends with one interface.

- ``torch``: the network in eager mode (any device torch has);
- ``onnx``: ONNX Runtime on the CPU, from an ``.onnx`` file or exported on first use from the
  weights into a cache (``~/.cache/vinenav/onnx/<hash of the weights>-<W>x<H>-batched.onnx``);
- ``int8``: the same quantized to 8 bits (quantize.py), cached beside it.
``PathModel.heatmap(rgb, depth_mm)`` resizes a frame to the network input (RGB by area, depth by
nearest neighbour), normalizes it (net.normalize), runs it and returns the heatmap of
probabilities at half the input resolution. ``PathModel.detect`` adds the path (path.py).
"""

from __future__ import annotations

import argparse
import hashlib
import logging
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path as FsPath

import cv2
import numpy as np

from vinenav import cliargs
from vinenav.geometry.camera_model import CameraModel
from vinenav.model.net import fit, normalize
from vinenav.model.novelty import load_for as novelty_for
from vinenav.model.novelty import novelty_path
from vinenav.model.path import Path, PathParams, extract_path
from vinenav.model.quality import (
    NOVELTY_REFUSAL,
    YAW_MISSING_DEG,
    YAW_TEST_DEG,
    Calibration,
    features,
    load_for,
    sha256_of,
    turn_refuses,
)

log = logging.getLogger("vinenav.infer")

DEFAULT_WEIGHTS = FsPath(__file__).resolve().parents[1] / "data" / "weights" / "pathnet_random.pt"


def weights_path(weights: str | os.PathLike | None) -> FsPath:
    """The weights file to run: ``None`` or empty is the packaged default; otherwise an existing
    ``.pt`` (weights of ``vinenav train``) or ``.onnx`` file, absolute, or a ValueError naming it."""
    if not weights:
        return DEFAULT_WEIGHTS
    p = FsPath(weights).expanduser()
    if not p.is_file():
        raise ValueError(f"weights {weights}: no such file")
    if p.suffix not in (".pt", ".onnx"):
        raise ValueError(f"weights {weights}: neither .pt (from vinenav train) nor .onnx")
    return p.resolve()


def cache_dir() -> FsPath:
    return FsPath(os.environ.get("VINENAV_CACHE", FsPath.home() / ".cache" / "vinenav")) / "onnx"


def export_onnx(weights: str | os.PathLike, out: str | os.PathLike, size: tuple[int, int] | None = None) -> FsPath:
    """The network of ``weights`` as ONNX with an (N, 4, H, W) input named ``rgbd`` (any batch N,
    a fixed frame size), an (N, 1, H/2, W/2) output of logits named ``logits`` and the encoder's
    description of each frame, (N, 256), named ``description`` (the novelty score's input, net.py
    ``describe``)."""
    import torch

    from vinenav.model.train import load_weights

    model, ck = load_weights(weights)
    w, h = size or tuple(ck.get("input", (160, 120)))
    model.eval()
    out = FsPath(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    # A file of this export's own: two processes exporting the same weights into the cache at
    # once (a calibration beside an evaluation) each write their own, and the last rename wins.
    import tempfile
    import warnings

    fd, name = tempfile.mkstemp(dir=out.parent, prefix=f"{out.stem}.", suffix=".tmp.onnx")
    os.close(fd)
    tmp = FsPath(name)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the TorchScript-based exporter announces its deprecation
            torch.onnx.export(_WithDescription(model), (torch.zeros(1, 4, h, w),), str(tmp), input_names=["rgbd"],
                              output_names=["logits", "description"], opset_version=17, dynamo=False,
                              dynamic_axes={n: {0: "batch"} for n in ("rgbd", "logits", "description")})
        tmp.chmod(0o644)  # mkstemp's file is the owner's alone; a model file is for all to read
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


def _WithDescription(model):
    """The network as a module whose forward gives the logits and the frame's description."""
    import torch

    class WithDescription(torch.nn.Module):
        def __init__(self, net):
            super().__init__()
            self.net = net

        def forward(self, x):
            return self.net.forward_with_description(x)

    return WithDescription(model).eval()


@dataclass(frozen=True)
class HoldParams:
    """How long a stream's mirrored and turned passes judge its paths (``PathModel.detect_many``
    with frame stamps: the perception service). Those two passes cost twice the frame's own; a
    path that stays where the path a pass was made for was gets that pass's agreement features
    for a few frames, while everything else about it (its heatmap, its novelty, its place) is
    judged anew. Only an accepted path is held: a refused path, no path, another place or a gap
    in the stream, and both passes are made again, so a path refused never turns accepted without
    them. Each pass is made again ``frames`` frames after it was made, the turned one half way
    between the mirrored one's (``stagger``): a frame makes at most one of them along a steady
    stream, never both at once (the frame that makes both costs three passes: the latency's
    tail). ``frames`` 1: every frame judged whole."""

    frames: int = 6  # each pass made at least every this many frames of a stream (5 held: 0.33 s at 15 Hz)
    stagger: bool = True  # the turned pass made half way between the mirrored pass's frames
    max_age_s: float = 0.35  # and held no longer than this, by the frames' stamps
    heading_deg: float = 2.0  # held while the path stays this near the one they judged
    offset_m: float = 0.08


@dataclass
class _Held:
    """A pass made for an accepted path of a stream: the path's stamp and place, the pass's
    agreement features."""

    stamp_ns: int
    heading_rad: float
    offset_m: float
    agreement: dict
    carried: int = 0  # frames judged on it since (or counted as such: the stagger)


# the features of the mirrored and the turned pass, by pass
PASSES = {"flip": ("flip_heading_deg", "flip_offset_m", "flip_corr"), "turn": ("yaw_err_deg",)}
AGREEMENT = PASSES["flip"] + PASSES["turn"]


def _needs_novelty(cal) -> bool:
    """Does this calibration judge paths by the frame's novelty (its ceiling, or a weight on the
    feature, in either regime, or a fit made with the statistics)?"""
    regs = [r for r in (cal, cal.colour) if r is not None]
    return (bool(cal.fitted_on.get("novelty")) or any(r.novelty_max > 0 for r in regs)
            or any("novelty" in r.features and abs(r.coef[r.features.index("novelty")]) > 0 for r in regs if not r.terms))


class PathModel:
    def __init__(self, weights: str | os.PathLike | None = None, backend: str = "onnx", threads: int = 0,
                 size: tuple[int, int] | None = None, params: PathParams | None = None, calibrated: bool = True,
                 calibration: str | os.PathLike | None = None, hold: HoldParams | None = None):
        if backend not in cliargs.BACKENDS:
            raise ValueError(f"backend must be one of {', '.join(cliargs.BACKENDS)}, got {backend!r}")
        self.backend = backend
        self.params = params or PathParams()
        path = FsPath(weights) if weights else DEFAULT_WEIGHTS
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such weights file")
        self.weights = path
        self.calibration = load_for(path) if calibrated else None
        self.novelty = novelty_for(path)  # the encoder's statistics over the training frames (novelty.py)
        self._description = None  # the last pass's description of its frame (net.py)
        self.last_novelty: float | None = None  # the novelty of the frame detect() was given last
        self.features = False  # the features of each found path even without a calibration (vinenav calibrate)
        self._expect: dict[str, tuple[bool, float]] = {}  # per stream: (a path found, its side) in its last frame
        self._batch_of_one = False  # an .onnx of another export, with a fixed batch of one
        self.hold = hold or HoldParams()
        self._held: dict[str, dict[str, _Held]] = {}  # per stream and pass: the last made for an accepted path
        # assessed paths: both passes made for their frame, one made and one held, both held
        self.judged = {"whole": 0, "part": 0, "held": 0}
        if calibration:  # a calibration file named outright (made for these weights)
            self.calibration = Calibration.load(calibration)
            if self.calibration.weights_sha256 and self.calibration.weights_sha256 != sha256_of(path):
                raise ValueError(f"calibration {calibration} was made for other weights than {path.name}")
        if self.calibration is not None and self.novelty is None and _needs_novelty(self.calibration):
            raise ValueError(f"the calibration of {path.name} judges paths by their novelty, and "
                             f"{novelty_path(path).name} (vinenav novelty fit) is not beside the weights")
        if path.suffix == ".onnx":
            if backend == "torch":
                raise ValueError(f"{path}: an ONNX file runs on the onnx or int8 backend")
            self._open_onnx(self._int8_of(path) if backend == "int8" else path, threads)
            return
        if backend == "torch":
            import torch

            from vinenav.model.train import load_weights

            self._model, ck = load_weights(path)
            self._model.eval()
            self.size = tuple(size or ck.get("input", (160, 120)))
            if threads:
                torch.set_num_threads(threads)
            self._torch = torch
        else:
            from vinenav.model.train import load_weights

            _, ck = load_weights(path)
            self.size = tuple(size or ck.get("input", (160, 120)))
            digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
            onnx = cache_dir() / f"{digest}-{self.size[0]}x{self.size[1]}-batched.onnx"
            if not onnx.is_file():
                export_onnx(path, onnx, self.size)
            self._open_onnx(self._int8_of(onnx, f"{digest}-{self.input}") if backend == "int8" else onnx, threads)

    @staticmethod
    def _int8_of(onnx: FsPath, name: str | None = None) -> FsPath:
        """The 8-bit model of an fp32 ``.onnx`` (quantize.py), made once into the cache: named by
        ``name`` (the weights' digest and input size of a cached export), else by the file's digest."""
        from vinenav.model.quantize import LAYOUT

        out = cache_dir() / f"{name or hashlib.sha256(onnx.read_bytes()).hexdigest()[:16]}-int8v{LAYOUT}.onnx"
        if not out.is_file():
            from vinenav.model.quantize import quantize

            # said at warning level: the demo and the trials show warnings only, and this start waits for it
            log.warning("first start of these weights in 8 bits: quantizing %s (once, about 25 s; then cached)",
                        onnx.name)
            try:
                quantize(onnx, out)
            except Exception as e:  # noqa: BLE001 - no renderer for the calibration frames: fp32 still sees the lane
                log.error("8 bits: %s not quantized (%s: %s; the calibration frames are rendered, MUJOCO_GL=egl): "
                          "running it in fp32", onnx.name, type(e).__name__, e)
                return onnx
        return out

    def _open_onnx(self, path: FsPath, threads: int) -> None:
        import onnxruntime as ort

        # for a robot's computer: the threads asked for, one call at a time (no inter-op pool),
        # every graph optimization, and threads that sleep between calls instead of spinning
        # (a spinning pool burns a core's share between camera frames for nothing); the memory
        # arena stays, so the buffers of a frame size are allocated once
        so = ort.SessionOptions()
        if threads:
            so.intra_op_num_threads = threads
        so.inter_op_num_threads = 1
        so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        so.add_session_config_entry("session.intra_op.allow_spinning", "0")
        self._sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        shape = self._sess.get_inputs()[0].shape
        self.size = (int(shape[3]), int(shape[2]))
        self._batch_of_one = shape[0] == 1
        self.onnx_path = path

    @property
    def input(self) -> str:
        return f"{self.size[0]}x{self.size[1]}"

    def resize(self, rgb: np.ndarray, depth_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return fit(rgb, depth_mm, self.size)

    def logits(self, x: np.ndarray) -> np.ndarray:
        """Logits of a batch (N, 4, H, W) of normalized frames in one call of the network (views
        one by one where an ``.onnx`` of another export takes a batch of one); the batch's
        descriptions (N, 256) are kept for ``frame_novelty``."""
        if self.backend != "torch":
            if self._batch_of_one and len(x) > 1:
                outs = [self._sess.run(None, {"rgbd": x[i: i + 1]}) for i in range(len(x))]
                outs = [np.concatenate([o[k] for o in outs]) for k in range(len(outs[0]))]
            else:
                outs = self._sess.run(None, {"rgbd": x})
            self._description = outs[1] if len(outs) > 1 else None  # an .onnx of another export may lack it
            return outs[0]
        with self._torch.inference_mode():
            z, desc = self._model.forward_with_description(self._torch.from_numpy(x))
            self._description = desc.numpy()
            return z.numpy()

    def frame_novelty(self, index: int = 0) -> float | None:
        """The novelty (novelty.py) of frame ``index`` of the last call, where the weights have statistics."""
        if self.novelty is None or self._description is None:
            return None
        return self.novelty.score(self._description[index])

    def _probabilities_of(self, views: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        """Heatmaps of probabilities (N, h, w) of several (small RGB, small depth) views, one call."""
        z = self.logits(np.stack([normalize(rgb, dep) for rgb, dep in views]))[:, 0]
        return 1.0 / (1.0 + np.exp(-z))

    def _probabilities(self, small_rgb: np.ndarray, small_depth: np.ndarray) -> np.ndarray:
        return self._probabilities_of([(small_rgb, small_depth)])[0]

    def heatmap(self, rgb: np.ndarray, depth_mm: np.ndarray) -> np.ndarray:
        return self._probabilities(*self.resize(rgb, depth_mm))

    def _turned(self, small_rgb: np.ndarray, small_depth: np.ndarray, small: CameraModel,
                sign: float) -> tuple[np.ndarray, np.ndarray]:
        """The frame as the camera would see it turned ``YAW_TEST_DEG`` about the vertical through
        its centre, toward ``sign`` (an exact homography for a rotation)."""
        d = math.radians(YAW_TEST_DEG) * sign
        c, s = math.cos(-d), math.sin(-d)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        H = small.K @ small.R_bc.T @ rz @ small.R_bc @ np.linalg.inv(small.K)
        rgb2 = cv2.warpPerspective(small_rgb, H, self.size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        dep2 = cv2.warpPerspective(small_depth, H, self.size, flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                                   borderValue=0)
        return np.ascontiguousarray(rgb2), np.ascontiguousarray(dep2)

    def detect(self, rgb: np.ndarray, depth_mm: np.ndarray, cam: CameraModel | None,
               assess: bool = True, key: str = "", stamp_ns: int | None = None) -> tuple[Path, np.ndarray]:
        """(path in the pixels of the *given* image and in base_link, heatmap). With a calibration
        and ``assess`` the path gets its ``p_right`` (the mirrored and turned passes, quality.py).
        ``key``: the stream the frame is of (a camera), for guessing which passes it will need;
        with the frame's ``stamp_ns`` too, the stream's last fully judged path may judge this
        one's agreement (``HoldParams``: a camera's stream, as the perception service runs it)."""
        return self.detect_many([(rgb, depth_mm, cam, assess, key, stamp_ns)])[0]

    def detect_many(self, frames) -> list[tuple[Path, np.ndarray]]:
        """``detect`` of several frames ``(rgb, depth_mm, cam, assess, key[, stamp_ns])`` (each
        tick's active cameras): every pass their assessment needs goes through the network in one
        call.

        Which passes a frame needs shows only after its own: the mirrored and the turned pass
        where a path is found, turned toward the path's side. Each stream's last frame says
        which to expect (``_Assessment``); the call carries the frames and those expected
        passes together. A guess that was wrong costs one more call with the passes missing,
        never another result: the paths are those of one frame at a time."""
        jobs = [_Assessment(self, *f) for f in frames]
        self._run_views([(j, name, v) for j in jobs for name, v in j.views()])
        for j in jobs:
            j.take()
        self._run_views([(j, name, v) for j in jobs for name, v in j.missing()])
        return [j.result() for j in jobs]

    def _run_views(self, views: list) -> None:
        """``(assessment, name, view)`` in one call, each heatmap set on its assessment as
        ``name``: ``heat`` (the frame itself, with its novelty), ``heat_f`` (mirrored), ``heat_t``
        (turned)."""
        if not views:
            return
        for i, ((j, name, _), h) in enumerate(zip(views, self._probabilities_of([v for _, _, v in views]))):
            setattr(j, name, h)
            if name == "heat":  # the novelty of the frame itself, not of its mirrored or turned views
                j.novelty = self.frame_novelty(i)


class _Assessment:
    """One frame through ``PathModel.detect_many``: its views, its path and its features."""

    def __init__(self, model: PathModel, rgb: np.ndarray, depth_mm: np.ndarray, cam: CameraModel | None,
                 assess: bool, key: str, stamp_ns: int | None = None):
        self.m, self.key, self.shape, self.stamp_ns = model, key, rgb.shape[:2], stamp_ns
        self.rgb, self.depth = model.resize(rgb, depth_mm)
        self.small = cam.scaled(*model.size) if cam is not None else None
        self.cal = model.calibration if assess else None
        self.assessed = self.cal is not None or (assess and model.features)
        self.yaw = model.features or (self.cal is not None and "yaw_err_deg" in self.cal.features)
        self.turn = self.yaw and self.small is not None
        # the stream's passes that may still judge this frame's path (HoldParams); never for the
        # features of a calibration (every path judged whole)
        self.held = self._holding() if self.cal is not None and not model.features else {}
        guess = model._expect.get(key) if self.assessed else None  # (found, side) in the stream's last frame
        self.want_flip = guess is not None and guess[0] and "flip" not in self.held
        self.want_side = guess[1] if guess is not None and guess[0] and self.turn and "turn" not in self.held else None
        self.heat = self.heat_f = self.heat_t = self.novelty = None
        self.kept: dict[str, _Held] = {}  # the held passes this frame's path is judged with

    def _holding(self) -> dict[str, _Held]:
        """The stream's held passes still fresh for this frame (by count and stamp); the others dropped."""
        hs, hp = self.m._held.get(self.key), self.m.hold
        if not hs or self.stamp_ns is None:
            self.m._held.pop(self.key, None)
            return {}
        fresh = {g: h for g, h in hs.items()
                 if h.carried + 1 < hp.frames and 0 < self.stamp_ns - h.stamp_ns <= hp.max_age_s * 1e9}
        self.m._held[self.key] = fresh
        return dict(fresh)

    def _mirrored(self) -> tuple[np.ndarray, np.ndarray]:
        return np.ascontiguousarray(self.rgb[:, ::-1]), np.ascontiguousarray(self.depth[:, ::-1])

    def views(self) -> list:
        """``(name, view)``: the frame itself, then the passes its stream's last frame says it will need."""
        v = [("heat", (self.rgb, self.depth))]
        if self.want_flip:
            v.append(("heat_f", self._mirrored()))
        if self.want_side is not None:
            v.append(("heat_t", self.m._turned(self.rgb, self.depth, self.small, self.want_side)))
        return v

    def take(self) -> None:
        """From the frame's own heatmap: its path, the passes it needs (those no held pass made
        for a path in the same place judges), and the side its turned pass must face."""
        m, p, hp = self.m, self.m.params, self.m.hold
        m.last_novelty = self.novelty
        self.depth_m = self.depth.astype(np.float32) / 1000.0 if p.bev == "depth" else None
        self.path = extract_path(self.heat, self.small, p, self.depth_m)
        self.judge = self.assessed and self.path.found
        if self.judge:
            self.kept = {g: h for g, h in self.held.items()
                         if abs(math.degrees(self.path.heading_rad - h.heading_rad)) <= hp.heading_deg
                         and abs(self.path.offset_m - h.offset_m) <= hp.offset_m}
        self.need_flip = self.judge and "flip" not in self.kept
        self.need_turn = self.judge and self.turn and "turn" not in self.kept
        self.side = None
        if self.need_turn:
            # the turned pass: both paths on the flat ground (depth does not turn with the view)
            self.flat = self.path if self.depth_m is None else extract_path(self.heat, self.small, p, None)
            self.side = (1.0 if self.flat.heading_rad >= 0 else -1.0) if self.flat.found else None
        if self.assessed:
            side = self.side if self.side is not None else (1.0 if self.path.heading_rad >= 0 else -1.0)
            m._expect[self.key] = (self.path.found, side)

    def missing(self) -> list:
        """``(name, view)`` of the passes the guess left out (or turned the wrong way)."""
        v = []
        if self.need_flip and not self.want_flip:
            v.append(("heat_f", self._mirrored()))
        if self.need_turn and self.side is not None and self.want_side != self.side:
            v.append(("heat_t", self.m._turned(self.rgb, self.depth, self.small, self.side)))
        return v

    def _features(self) -> dict:
        """The path's features: its agreement with the mirrored and turned passes made for it, or
        held from those made for the stream's path in the same place."""
        path, p = self.path, self.m.params
        path_f = heat_f = None
        if self.need_flip:  # the mirrored frame: a lane seen is mirrored with the image, a guess is not
            heat_f = np.ascontiguousarray(self.heat_f[:, ::-1])
            path_f = extract_path(heat_f, self.small, p, self.depth_m)
        yaw_err = self._yaw_error() if self.yaw and "turn" not in self.kept else None
        f = features(path, self.heat, path_f, heat_f, self.depth, p.split_gap_px, yaw_err, self.novelty)
        for h in self.kept.values():
            f.update(h.agreement)
        return f

    def _keep(self, accepted: bool) -> None:
        """After the judgement: each pass made for an accepted path is held for the stream's next
        frames (with their stamps), a held one counts a frame; a refusal holds nothing."""
        m, hp = self.m, self.m.hold
        made = [g for g, need in (("flip", self.need_flip), ("turn", self.need_turn)) if need]
        m.judged["whole" if not self.kept else "part" if made else "held"] += 1
        if not accepted or self.stamp_ns is None or hp.frames <= 1:
            m._held.pop(self.key, None)
            return
        for h in self.kept.values():
            h.carried += 1
        holds = m._held.setdefault(self.key, {})
        for g in made:
            # made both at once: the turned pass counted half its frames already, so that the two
            # are made again on different frames
            start = hp.frames // 2 if g == "turn" and len(made) == 2 and hp.stagger else 0
            holds[g] = _Held(self.stamp_ns, self.path.heading_rad, self.path.offset_m,
                             {k: self.path.features[k] for k in PASSES[g] if k in self.path.features}, start)

    def _yaw_error(self) -> float:
        """How far the turned pass's path is from turning with the view by ``YAW_TEST_DEG`` (deg)."""
        if self.small is None or self.side is None:
            return YAW_MISSING_DEG
        d = math.radians(YAW_TEST_DEG) * self.side
        p2 = extract_path(self.heat_t, self.small, self.m.params, None)
        if not p2.found:
            return YAW_MISSING_DEG
        err = abs(math.degrees(p2.heading_rad - self.flat.heading_rad + d))
        # the same path drawn in the turned view is exactly the turn off: kept apart from the value
        # of a turned view without a path, which the turn refusal leaves to the model
        return err if err != YAW_MISSING_DEG else math.nextafter(err, math.inf)

    def result(self) -> tuple[Path, np.ndarray]:
        path, cal = self.path, self.cal
        if cal is not None:
            path.floor, path.slow_below = cal.floor, cal.slow_below
            path.p_right = 0.0
        if self.judge:
            path.features = self._features()
            if cal is not None:
                reg = cal.regime(path.features)  # colour-only frames by their own model and levels
                path.p_right = reg.probability(path.features)
                path.floor, path.slow_below = reg.floor, reg.slow_below
                if turn_refuses(path.features.get("yaw_err_deg", 0.0)):
                    path.reason = (f"refused: the turned view's path did not turn with it (off by "
                                   f"{path.features['yaw_err_deg']:.1f} deg of {YAW_TEST_DEG:g})")
                elif cal.beyond(path.features):
                    path.reason = (f"{NOVELTY_REFUSAL} (novelty "
                                   f"{path.features['novelty']:.2f} over its ceiling {reg.novelty_max:.2f})")
                elif path.p_right < reg.floor:
                    kind = "colour-only floor" if reg is not cal else "calibrated floor"
                    path.reason = f"refused: p_right {path.p_right:.2f} below the {kind} {reg.floor:.2f}"
                self._keep(not path.reason)
        h, w = self.shape
        sx, sy = w / self.m.size[0], h / self.m.size[1]
        path.u_px = (path.u_px + 0.5) * sx - 0.5
        path.v_px = (path.v_px + 0.5) * sy - 0.5
        return path, self.heat


# ---------------------------------------------------------------------------- the command line


def arguments_export_onnx(s: argparse.ArgumentParser) -> None:
    s.add_argument("weights", help="WEIGHTS.pt from vinenav train")
    s.add_argument("-o", "--output", required=True, help="MODEL.onnx")
    s.add_argument("--input", type=cliargs.size, help="network input WIDTHxHEIGHT (default: the one it was trained at)")


def run_export_onnx(args: argparse.Namespace) -> int:
    try:
        out = export_onnx(args.weights, args.output, args.input)
    except (ValueError, FileNotFoundError) as e:
        print(f"vinenav export-onnx: {e}", file=sys.stderr)
        return 2
    print(f"wrote {out} ({os.path.getsize(out) / 1e6:.1f} MB)")
    return 0
