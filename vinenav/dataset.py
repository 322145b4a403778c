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

import json
import os
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FORMAT = "vinenav-dataset/1"


class DatasetError(ValueError):
    pass


class ShardWriter:
    """Appends frames to fixed-size memory-mapped shards; the last one is cut to its length."""

    def __init__(self, root: Path, size: tuple[int, int], label_size: tuple[int, int], shard_frames: int = 256):
        self.dir = root / "shards"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.w, self.h = size
        self.lw, self.lh = label_size
        self.shard_frames = shard_frames
        self.shards: list[dict] = []
        self._arrays: dict[str, np.memmap] | None = None
        self._row = 0

    def _open(self) -> None:
        name = f"{len(self.shards):05d}"
        n, h, w = self.shard_frames, self.h, self.w
        mk = np.lib.format.open_memmap
        self._arrays = {
            "rgb": mk(self.dir / f"{name}.rgb.npy", "w+", np.uint8, (n, h, w, 3)),
            "depth": mk(self.dir / f"{name}.depth.npy", "w+", np.uint16, (n, h, w)),
            "label": mk(self.dir / f"{name}.label.npy", "w+", np.uint8, (n, self.lh, self.lw)),
        }
        self.shards.append({"name": name, "count": 0})
        self._row = 0

    def append(self, rgb: np.ndarray, depth: np.ndarray, label: np.ndarray) -> tuple[int, int]:
        if self._arrays is None:
            self._open()
        a = self._arrays
        a["rgb"][self._row] = rgb
        a["depth"][self._row] = depth
        a["label"][self._row] = label
        where = (len(self.shards) - 1, self._row)
        self._row += 1
        self.shards[-1]["count"] = self._row
        if self._row == self.shard_frames:
            self._close_shard()
        return where

    def _close_shard(self) -> None:
        if self._arrays is None:
            return
        name, count = self.shards[-1]["name"], self.shards[-1]["count"]
        for kind, arr in self._arrays.items():
            arr.flush()
            if count < self.shard_frames:  # cut the last shard to the frames it holds
                path = self.dir / f"{name}.{kind}.npy"
                tmp = path.with_suffix(".tmp.npy")
                np.save(tmp, np.asarray(arr[:count]))
                del arr
                os.replace(tmp, path)
        self._arrays = None

    def close(self) -> list[dict]:
        self._close_shard()
        if self.shards and self.shards[-1]["count"] == 0:
            for kind in ("rgb", "depth", "label"):
                (self.dir / f"{self.shards[-1]['name']}.{kind}.npy").unlink(missing_ok=True)
            self.shards.pop()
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
                 f"split:     {inf['split']['rule']}",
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
