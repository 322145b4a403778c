"""Running the path network: two backends with one interface.

- ``torch``: the network in eager mode (any device torch has);
- ``onnx``: ONNX Runtime on the CPU, from an ``.onnx`` file or exported on first use from the
  weights into a cache (``~/.cache/vinenav/onnx/<hash of the weights>-<W>x<H>.onnx``).
``PathModel.heatmap(rgb, depth_mm)`` resizes a frame to the network input (RGB by area, depth by
nearest neighbour), normalizes it (net.normalize), runs it and returns the heatmap of
probabilities at half the input resolution. ``PathModel.detect`` adds the path (path.py).
"""

from __future__ import annotations

import argparse
import hashlib
import math
import os
import sys
from pathlib import Path as FsPath

import cv2
import numpy as np

from vinenav import cliargs
from vinenav.geometry.camera_model import CameraModel
from vinenav.model.net import normalize
from vinenav.model.novelty import load_for as novelty_for
from vinenav.model.novelty import novelty_path
from vinenav.model.path import Path, PathParams, extract_path
from vinenav.model.quality import (
    YAW_MISSING_DEG,
    YAW_TEST_DEG,
    Calibration,
    features,
    load_for,
    sha256_of,
)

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
    """The network of ``weights`` as ONNX with a fixed (1, 4, H, W) input named ``rgbd``, a
    (1, 1, H/2, W/2) output of logits named ``logits`` and the encoder's description of the frame,
    (1, 256), named ``description`` (the novelty score's input, net.py ``describe``)."""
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
                              output_names=["logits", "description"], opset_version=17, dynamo=False)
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


class PathModel:
    def __init__(self, weights: str | os.PathLike | None = None, backend: str = "onnx", threads: int = 0,
                 size: tuple[int, int] | None = None, params: PathParams | None = None, calibrated: bool = True,
                 calibration: str | os.PathLike | None = None):
        if backend not in ("onnx", "torch"):
            raise ValueError(f"backend must be onnx or torch, got {backend!r}")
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
        if calibration:  # a calibration file named outright (made for these weights)
            self.calibration = Calibration.load(calibration)
            if self.calibration.weights_sha256 and self.calibration.weights_sha256 != sha256_of(path):
                raise ValueError(f"calibration {calibration} was made for other weights than {path.name}")
        if self.calibration is not None and "novelty" in self.calibration.features and self.novelty is None:
            raise ValueError(f"the calibration of {path.name} judges paths by their novelty, and "
                             f"{novelty_path(path).name} (vinenav novelty fit) is not beside the weights")
        if path.suffix == ".onnx":
            if backend != "onnx":
                raise ValueError(f"{path}: an ONNX file runs on the onnx backend")
            self._open_onnx(path, threads)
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
            onnx = cache_dir() / f"{digest}-{self.size[0]}x{self.size[1]}-described.onnx"
            if not onnx.is_file():
                export_onnx(path, onnx, self.size)
            self._open_onnx(onnx, threads)

    def _open_onnx(self, path: FsPath, threads: int) -> None:
        import onnxruntime as ort

        so = ort.SessionOptions()
        if threads:
            so.intra_op_num_threads = threads
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        self._sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        shape = self._sess.get_inputs()[0].shape
        self.size = (int(shape[3]), int(shape[2]))
        self.onnx_path = path

    @property
    def input(self) -> str:
        return f"{self.size[0]}x{self.size[1]}"

    def resize(self, rgb: np.ndarray, depth_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w, h = self.size
        if rgb.shape[1] != w or rgb.shape[0] != h:
            rgb = cv2.resize(np.asarray(rgb), (w, h), interpolation=cv2.INTER_AREA)
            depth_mm = cv2.resize(np.asarray(depth_mm), (w, h), interpolation=cv2.INTER_NEAREST)
        return rgb, depth_mm

    def logits(self, x: np.ndarray) -> np.ndarray:
        if self.backend == "onnx":
            outs = self._sess.run(None, {"rgbd": x})
            self._description = outs[1] if len(outs) > 1 else None  # an .onnx of another export may lack it
            return outs[0]
        with self._torch.inference_mode():
            z, desc = self._model.forward_with_description(self._torch.from_numpy(x))
            self._description = desc.numpy()
            return z.numpy()

    def frame_novelty(self) -> float | None:
        """The novelty (novelty.py) of the frame of the last pass, where the weights have statistics."""
        if self.novelty is None or self._description is None:
            return None
        return self.novelty.score(self._description[0])

    def _probabilities(self, small_rgb: np.ndarray, small_depth: np.ndarray) -> np.ndarray:
        z = self.logits(normalize(small_rgb, small_depth)[None])[0, 0]
        return 1.0 / (1.0 + np.exp(-z))

    def heatmap(self, rgb: np.ndarray, depth_mm: np.ndarray) -> np.ndarray:
        return self._probabilities(*self.resize(rgb, depth_mm))

    def _yaw_error(self, small_rgb: np.ndarray, small_depth: np.ndarray, small: CameraModel | None,
                   heat: np.ndarray, flat: Path | None = None) -> float:
        """The turned pass (quality.py): the frame as the camera would see it turned
        ``YAW_TEST_DEG`` about the vertical through its centre (toward the path, so it stays in
        view), run again; how far the path found there is from turning by as much (deg). Both
        paths on the flat ground, so that depth (which the turn does not carry over) is left out;
        ``flat``: the path of ``heat`` on the flat ground where it was extracted so already."""
        if small is None:
            return YAW_MISSING_DEG
        p0 = flat if flat is not None else extract_path(heat, small, self.params, None)
        if not p0.found:
            return YAW_MISSING_DEG
        d = math.radians(YAW_TEST_DEG) * (1.0 if p0.heading_rad >= 0 else -1.0)
        c, s = math.cos(-d), math.sin(-d)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        H = small.K @ small.R_bc.T @ rz @ small.R_bc @ np.linalg.inv(small.K)
        rgb2 = cv2.warpPerspective(small_rgb, H, self.size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        dep2 = cv2.warpPerspective(small_depth, H, self.size, flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                                   borderValue=0)
        p2 = extract_path(self._probabilities(np.ascontiguousarray(rgb2), np.ascontiguousarray(dep2)), small,
                          self.params, None)
        if not p2.found:
            return YAW_MISSING_DEG
        return abs(math.degrees(p2.heading_rad - p0.heading_rad + d))

    def detect(self, rgb: np.ndarray, depth_mm: np.ndarray, cam: CameraModel | None,
               assess: bool = True) -> tuple[Path, np.ndarray]:
        """(path in the pixels of the *given* image and in base_link, heatmap). With a calibration
        and ``assess`` the path gets its ``p_right`` (a second, mirrored pass of the network)."""
        small_rgb, small_depth = self.resize(rgb, depth_mm)
        heat = self._probabilities(small_rgb, small_depth)
        novelty = self.last_novelty = self.frame_novelty()  # of this pass, before the mirrored and turned ones
        h, w = rgb.shape[:2]
        small = cam.scaled(*self.size) if cam is not None else None
        depth_m = small_depth.astype(np.float32) / 1000.0 if self.params.bev == "depth" else None
        path = extract_path(heat, small, self.params, depth_m)
        cal = self.calibration if assess else None
        if cal is not None:
            path.floor, path.slow_below = cal.floor, cal.slow_below
            path.p_right = 0.0
        if (cal is not None or (assess and self.features)) and path.found:
            # the mirrored frame: a lane seen is mirrored with the image, a guess is not
            heat_f = np.ascontiguousarray(self._probabilities(np.ascontiguousarray(small_rgb[:, ::-1]),
                                                              np.ascontiguousarray(small_depth[:, ::-1]))[:, ::-1])
            path_f = extract_path(heat_f, small, self.params, depth_m)
            yaw_err = None
            if self.features or (cal is not None and "yaw_err_deg" in cal.features):
                yaw_err = self._yaw_error(small_rgb, small_depth, small, heat, path if depth_m is None else None)
            path.features = features(path, heat, path_f, heat_f, small_depth, self.params.split_gap_px, yaw_err,
                                     novelty)
            if cal is not None:
                reg = cal.regime(path.features)  # colour-only frames by their own model and levels
                path.p_right = reg.probability(path.features)
                path.floor, path.slow_below = reg.floor, reg.slow_below
                if path.p_right < reg.floor:
                    kind = "colour-only floor" if reg is not cal else "calibrated floor"
                    path.reason = f"refused: p_right {path.p_right:.2f} below the {kind} {reg.floor:.2f}"
        sx, sy = w / self.size[0], h / self.size[1]
        path.u_px = (path.u_px + 0.5) * sx - 0.5
        path.v_px = (path.v_px + 0.5) * sy - 0.5
        return path, heat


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
