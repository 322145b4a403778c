"""Annotated datasets on disk: sharded numpy arrays plus an index.

Layout of ``DATASET/``::

    dataset.json          what it is: source recording, field map, camera, sizes, sigma,
                          split rule, counts (frames, per split, per lane, skipped and why)
    frames.jsonl          one line per frame: shard, row, stamp, lane, split, visible, pose,
                          lateral offset and heading to the lane, the projected path (pixels)
    shards/NNNNN.rgb.npy    (n, H, W, 3) uint8
    shards/NNNNN.depth.npy  (n, H, W) uint16, millimetres, 0 = invalid
    shards/NNNNN.label.npy  (n, h, w) uint8 heatmap, 255 on the path
    preview/*.png         overlays for a person to check (with ``--preview N``)

Shards are plain ``.npy`` files, read memory-mapped: a training loader reads one frame without
loading a shard. ``Dataset(path).frames("train")`` lists a split; ``Dataset.sample(i)`` reads one.
"""

from __future__ import annotations

import argparse
import json
import os
import struct
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FORMAT = "vinenav-dataset/1"


class DatasetError(ValueError):
    pass


HEADER_BYTES = 128  # fixed-size .npy header, rewritten in place with the final frame count


def npy_header(dtype, shape: tuple[int, ...]) -> bytes:
    """A version 1.0 ``.npy`` header padded to HEADER_BYTES (numpy reads any space padding)."""
    d = "{'descr': %r, 'fortran_order': False, 'shape': %r, }" % (np.dtype(dtype).str, tuple(shape))
    hlen = HEADER_BYTES - 10
    if len(d) + 1 > hlen:
        raise ValueError(f"shape {shape} does not fit a {HEADER_BYTES}-byte header")
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", hlen) + (d.ljust(hlen - 1) + "\n").encode("latin1")


class _NpyAppender:
    """An ``.npy`` file written one row at a time with plain writes (no memory map: page faults
    on a fresh mapping cost more than the copy)."""

    def __init__(self, path: Path, dtype, row_shape: tuple[int, ...]):
        self.path, self.dtype, self.row_shape = path, np.dtype(dtype), tuple(row_shape)
        self.f = open(path, "wb")
        self.f.write(npy_header(self.dtype, (0, *self.row_shape)))
        self.rows = 0
        self.row_bytes = int(np.prod(self.row_shape)) * self.dtype.itemsize

    def append(self, a: np.ndarray) -> None:
        if a.shape != self.row_shape or a.dtype != self.dtype:
            raise ValueError(f"{self.path.name}: row {a.shape} {a.dtype}, expected {self.row_shape} {self.dtype}")
        self.f.write(memoryview(np.ascontiguousarray(a)).cast("B"))
        self.rows += 1

    def close(self) -> None:
        self.f.seek(0)
        self.f.write(npy_header(self.dtype, (self.rows, *self.row_shape)))
        self.f.close()


class ShardWriter:
    """Appends frames to shards of ``shard_frames`` frames each."""

    def __init__(self, root: Path, size: tuple[int, int], label_size: tuple[int, int], shard_frames: int = 256):
        self.dir = root / "shards"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.w, self.h = size
        self.lw, self.lh = label_size
        self.shard_frames = shard_frames
        self.shards: list[dict] = []
        self._files: dict[str, _NpyAppender] | None = None

    def _open(self) -> None:
        name = f"{len(self.shards):05d}"
        self._files = {
            "rgb": _NpyAppender(self.dir / f"{name}.rgb.npy", np.uint8, (self.h, self.w, 3)),
            "depth": _NpyAppender(self.dir / f"{name}.depth.npy", np.uint16, (self.h, self.w)),
            "label": _NpyAppender(self.dir / f"{name}.label.npy", np.uint8, (self.lh, self.lw)),
        }
        self.shards.append({"name": name, "count": 0})

    def append(self, rgb: np.ndarray, depth: np.ndarray, label: np.ndarray) -> tuple[int, int]:
        if self._files is None:
            self._open()
        f = self._files
        f["rgb"].append(rgb)
        f["depth"].append(depth)
        f["label"].append(label)
        row = self.shards[-1]["count"]
        self.shards[-1]["count"] = row + 1
        if row + 1 == self.shard_frames:
            self._close_shard()
        return len(self.shards) - 1, row

    def _close_shard(self) -> None:
        if self._files is not None:
            for f in self._files.values():
                f.close()
            self._files = None

    def close(self) -> list[dict]:
        self._close_shard()
        return self.shards


@dataclass
class Sample:
    rgb: np.ndarray
    depth_mm: np.ndarray
    label: np.ndarray
    meta: dict


class Dataset:
    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        index = self.root / "dataset.json"
        if not index.is_file():
            raise DatasetError(f"{self.root}: not a vinenav dataset (no dataset.json)")
        try:
            self.info = json.loads(index.read_text())
        except json.JSONDecodeError as e:
            raise DatasetError(f"{index}: not JSON: {e}") from None
        if self.info.get("format") != FORMAT:
            raise DatasetError(f"{index}: format {self.info.get('format')!r}, expected {FORMAT!r}")
        try:
            with open(self.root / "frames.jsonl") as f:
                self.meta = [json.loads(line) for line in f if line.strip()]
        except (OSError, json.JSONDecodeError) as e:
            raise DatasetError(f"{self.root / 'frames.jsonl'}: cannot be read: {e}") from None
        self._shards: dict[int, dict[str, np.ndarray]] = {}

    def __len__(self) -> int:
        return len(self.meta)

    def frames(self, split: str | None = None) -> list[int]:
        return [i for i, m in enumerate(self.meta) if split is None or m["split"] == split]

    def _shard(self, k: int) -> dict[str, np.ndarray]:
        s = self._shards.get(k)
        if s is None:
            name = self.info["shards"][k]["name"]
            s = self._shards[k] = {kind: np.load(self.root / "shards" / f"{name}.{kind}.npy", mmap_mode="r")
                                   for kind in ("rgb", "depth", "label")}
        return s

    def sample(self, i: int) -> Sample:
        m = self.meta[i]
        s = self._shard(m["shard"])
        r = m["row"]
        return Sample(s["rgb"][r], s["depth"][r], s["label"][r], m)

    def summary(self) -> str:
        inf = self.info
        splits = Counter(m["split"] for m in self.meta)
        vis = Counter((m["split"], m["visible"]) for m in self.meta)
        lanes = Counter((m["lane"], m["split"]) for m in self.meta)
        size = sum(p.stat().st_size for p in (self.root / "shards").glob("*.npy"))
        lines = [f"dataset:   {self.root} ({size / 1e9:.2f} GB in {len(inf['shards'])} shards)",
                 f"source:    {inf['source']}",
                 f"field map: {inf['field']}",
                 f"camera:    {inf['camera']} {inf['width']}x{inf['height']}, label {inf['label_width']}x"
                 f"{inf['label_height']}, sigma {inf['sigma_px']:.1f} px (label pixels)",
                 f"split:     {inf['split'].get('describe', inf['split']['rule'])}",
                 f"frames:    {len(self.meta)}"
                 + "".join(f", {k} {splits[k]} ({vis[(k, False)]} with the lane out of view)" for k in ("train", "val"))]
        lines.append("per lane:  " + ", ".join(f"{ln} {lanes[(ln, 'train')]}/{lanes[(ln, 'val')]}"
                                                for ln in sorted({m['lane'] for m in self.meta})) + "  (train/val)")
        sk = inf.get("skipped", {})
        if sk:
            lines.append("skipped:   " + ", ".join(f"{v} {k}" for k, v in sk.items() if v))
        off = np.array([abs(m["offset_m"]) for m in self.meta]) if self.meta else np.zeros(1)
        head = np.degrees(np.array([abs(m["heading_rad"]) for m in self.meta])) if self.meta else np.zeros(1)
        lines.append(f"pose:      |offset| mean {off.mean():.2f} m, max {off.max():.2f} m; |heading to the lane| "
                     f"mean {head.mean():.1f} deg, p95 {np.percentile(head, 95):.1f}, max {head.max():.1f}")
        return "\n".join(lines)


def info(path: str, as_json: bool = False) -> int:
    import sys

    try:
        ds = Dataset(path)
    except DatasetError as e:
        print(f"vinenav dataset info: {e}", file=sys.stderr)
        return 2
    if as_json:
        print(json.dumps({**ds.info, "frames_listed": len(ds)}))
    else:
        print(ds.summary())
    return 0


# ---------------------------------------------------------------------------- the command line


def arguments_dataset(s: argparse.ArgumentParser) -> None:
    dsub = s.add_subparsers(dest="dataset_cmd", metavar="DATASETCOMMAND", required=True)
    t = dsub.add_parser("info", help="frames, splits, lanes, sizes and what was skipped")
    t.add_argument("dataset", help="DATASET folder")
    t.add_argument("--json", action="store_true")


def run_dataset(args: argparse.Namespace) -> int:
    return info(args.dataset, args.json)
