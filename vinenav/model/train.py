"""``vinenav train DATASET -o runs/NAME``: the path network on an annotated dataset.

Binary cross-entropy between the predicted and the annotated heatmaps, averaged per frame; the
frames whose label has no path (negatives: a strip beside one vine line, the headland) can weigh
more (``--negative-weight W``: a false ridge there covers a few dozen of the map's pixels, so
under a plain mean it costs as little as a thin miss, while it is the error that drives a wrong
path). Adam. Two recipes:
- ``paper``: the paper's values (Adam, lr 1e-5, weight decay 0.004, batch 64, constant rate),
  meant for a backbone that starts from pretrained weights (``--init``);
- ``scratch`` (default): what trains this network from random weights on a CPU in minutes:
  lr 1e-3 with a one-epoch warm-up and a cosine decay, weight decay 1e-4, batch 32.
Every value can be set on its own (``--lr``, ``--weight-decay``, ``--batch``, ``--epochs``).

Each epoch: training with augmentations (data.py), then validation: loss, and the path metrics
that matter downstream (mean absolute column error of the row peaks against the label's, and
the share of frames whose path is found). The best validation loss is kept as ``best.pt``;
``last.pt`` holds everything to ``--resume``; ``--init WEIGHTS`` starts from existing weights
(fine-tuning on a new field). ``metrics.jsonl`` logs every epoch, ``loss.png`` plots them.
Deterministic for a seed on one device. Several GPUs: ``torchrun --nproc_per_node N -m vinenav
train ...`` (DDP; CPU processes use gloo).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from vinenav import cliargs
from vinenav.model.net import PathNet

RECIPES = {
    "scratch": dict(lr=1e-3, weight_decay=1e-4, batch=32, schedule="cosine", warmup_epochs=1.0),
    "paper": dict(lr=1e-5, weight_decay=0.004, batch=64, schedule="constant", warmup_epochs=0.0),
}


@dataclass
class TrainConfig:
    dataset: str
    out: str
    recipe: str = "scratch"
    epochs: int = 12
    lr: float = 1e-3
    weight_decay: float = 1e-4
    batch: int = 32
    schedule: str = "cosine"
    warmup_epochs: float = 1.0
    width: int = 160
    height: int = 120
    seed: int = 0
    init: str | None = None
    resume: str | None = None
    threads: int = 0
    max_train_frames: int | None = None
    max_val_frames: int | None = None
    looks: str = "none"  # "train" / "spectra": new looks drawn per training frame (model/style.py LOOK_SETS)
    negative_weight: float = 1.0  # a frame without a path weighs this many frames with one


class PathLoss(nn.Module):
    """Per-pixel binary cross-entropy, each frame's mean weighted: ``negative_weight`` for a frame
    whose label has no path (no pixel above 0.5), 1 for the others; the weighted mean over the
    batch. With weight 1 it is ``nn.BCEWithLogitsLoss()``."""

    def __init__(self, negative_weight: float = 1.0):
        super().__init__()
        if not negative_weight > 0:
            raise ValueError(f"negative_weight must be > 0, got {negative_weight}")
        self.negative_weight = float(negative_weight)

    def forward(self, logit: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        per_frame = nn.functional.binary_cross_entropy_with_logits(logit, target, reduction="none").flatten(1).mean(1)
        negative = target.flatten(1).amax(1) <= 0.5
        w = torch.where(negative, self.negative_weight, 1.0).to(per_frame.dtype)
        return (per_frame * w).sum() / w.sum()


def save_weights(model: nn.Module, path: Path, cfg: TrainConfig, extra: dict | None = None, half: bool = False) -> None:
    sd = {k: (v.half() if half and v.is_floating_point() else v) for k, v in model.state_dict().items()}
    extra = json.loads(json.dumps(extra or {}, default=float))  # plain Python: loads with weights_only
    torch.save({"format": "vinenav-pathnet/1", "state_dict": sd, "input": [cfg.width, cfg.height],
                "config": asdict(cfg), **extra}, path)


def package_weights(src: str | os.PathLike, out: str | os.PathLike) -> dict:
    """``vinenav package-weights BEST.pt -o OUT.pt``: the weights of a training run as the
    project ships them (fp16 state dict, the run's config and metrics kept); returns what a
    model card states about the file."""
    import hashlib

    ck = torch.load(src, map_location="cpu", weights_only=True)
    if not isinstance(ck, dict) or ck.get("format") != "vinenav-pathnet/1":
        raise ValueError(f"{src}: not vinenav path network weights")
    ck = dict(ck)
    ck["state_dict"] = {k: (v.half() if v.is_floating_point() else v) for k, v in ck["state_dict"].items()}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save(ck, out)
    data = out.read_bytes()
    params = sum(v.numel() for v in ck["state_dict"].values() if v.is_floating_point())
    return {"file": str(out), "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest(), "parameters": params,
            "input": ck.get("input"), "epoch": ck.get("epoch")}


def load_weights(path: str | os.PathLike, map_location: str = "cpu") -> tuple[PathNet, dict]:
    ck = torch.load(path, map_location=map_location, weights_only=True)
    if not isinstance(ck, dict) or ck.get("format") != "vinenav-pathnet/1":
        raise ValueError(f"{path}: not vinenav path network weights")
    model = PathNet()
    model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in ck["state_dict"].items()})
    return model, ck


def _lr_at(cfg: TrainConfig, step: int, steps_per_epoch: int) -> float:
    total = cfg.epochs * steps_per_epoch
    warm = cfg.warmup_epochs * steps_per_epoch
    if step < warm:
        return cfg.lr * (step + 1) / warm
    if cfg.schedule == "cosine":
        t = (step - warm) / max(1.0, total - warm)
        return cfg.lr * 0.5 * (1 + math.cos(math.pi * min(t, 1.0)))
    return cfg.lr


def validate(model: nn.Module, batches, loss_fn) -> dict:
    from vinenav.model.path import extract_path

    model.eval()
    tot, n, col_err, found, frames, vis, false_paths = 0.0, 0, [], 0, 0, 0, 0
    with torch.no_grad():
        for x, y in batches:
            logit = model(x)
            tot += float(loss_fn(logit, y)) * len(x)
            n += len(x)
            prob = torch.sigmoid(logit)[:, 0].numpy()
            lab = y[:, 0].numpy()
            for p, t in zip(prob, lab):
                frames += 1
                has = t.max() > 0.5
                vis += has
                path = extract_path(p)
                false_paths += bool(path.found and not has)
                if has and path.found:
                    found += 1
                    rows = (path.v_px + 0.5) / 2 - 0.5
                    r = np.round(rows).astype(int)
                    ok = t[r].max(axis=1) > 0.5
                    if ok.any():
                        col_err.append(np.abs((path.u_px[ok] + 0.5) / 2 - 0.5 - t[r[ok]].argmax(axis=1)).mean())
    model.train()
    return {"val_loss": tot / max(n, 1), "val_col_err_px": float(np.mean(col_err)) if col_err else float("nan"),
            "val_found": float(found / max(vis, 1)),
            # frames whose label has no path (the lane out of view, negatives) on which one is found
            "val_false_path": float(false_paths / (frames - vis)) if frames > vis else float("nan")}


def plot_losses(rows: list[dict], png: Path) -> None:
    import cv2

    w, h, m = 640, 360, 48
    img = np.full((h, w, 3), 255, np.uint8)
    ep = [r["epoch"] for r in rows]
    series = [("train_loss", (200, 80, 30)), ("val_loss", (30, 30, 200))]
    vals = [r[k] for r in rows for k, _ in series if np.isfinite(r.get(k, np.nan))]
    if not vals:
        return
    lo, hi = min(vals), max(vals)
    lo, hi = (lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo)) if hi > lo else (lo - 1e-3, hi + 1e-3)
    x0, x1 = min(ep), max(max(ep), min(ep) + 1)

    def px(e, v):
        return int(m + (e - x0) / (x1 - x0) * (w - 2 * m)), int(h - m - (v - lo) / (hi - lo) * (h - 2 * m))

    cv2.rectangle(img, (m, m), (w - m, h - m), (180, 180, 180), 1)
    for k, col in series:
        pts = [px(r["epoch"], r[k]) for r in rows if np.isfinite(r.get(k, np.nan))]
        for a, b in zip(pts[:-1], pts[1:]):
            cv2.line(img, a, b, col, 2, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, p, 3, col, -1)
    cv2.putText(img, "train loss", (m + 8, m + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, series[0][1], 1, cv2.LINE_AA)
    cv2.putText(img, "val loss", (m + 8, m + 36), cv2.FONT_HERSHEY_SIMPLEX, 0.5, series[1][1], 1, cv2.LINE_AA)
    cv2.putText(img, f"{hi:.4f}", (2, m + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1)
    cv2.putText(img, f"{lo:.4f}", (2, h - m), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1)
    cv2.putText(img, f"epoch {x0}..{x1}", (w // 2 - 40, h - 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    cv2.imwrite(str(png), img)


def _devices() -> tuple[bool, int, int, torch.device]:
    """(data-parallel?, rank, world size, device): torchrun's environment, else one process."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    ddp = world > 1
    device = torch.device("cpu")
    if ddp:
        import torch.distributed as dist

        backend = "nccl" if torch.cuda.is_available() else "gloo"
        dist.init_process_group(backend)
        if torch.cuda.is_available():
            device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
            torch.cuda.set_device(device)
    elif torch.cuda.is_available():
        device = torch.device("cuda")
    return ddp, rank, world, device


def _frames(cfg: TrainConfig, say):
    """The training and validation frames of every dataset of ``cfg`` (several train as one)."""
    from vinenav.model.data import FrameCache
    from vinenav.recording.dataset import Dataset

    size = (cfg.width, cfg.height)
    trs, vas = [], []
    for path in cfg.dataset.split(","):
        ds = Dataset(path)
        say(f"loading {path} at {cfg.width}x{cfg.height}")
        trs.append(FrameCache(ds, "train", size, max_frames=cfg.max_train_frames,
                              progress=lambda j, n: say(f"  train {j}/{n}")))
        vas.append(FrameCache(ds, "val", size, max_frames=cfg.max_val_frames))
    tr, va = FrameCache.concat(trs), FrameCache.concat(vas)
    if not len(tr) or not len(va):
        raise ValueError(f"{cfg.dataset}: needs frames in both splits (train {len(tr)}, val {len(va)})")
    say(f"  {len(tr)} training and {len(va)} validation frames")
    return tr, va


def _start(cfg: TrainConfig, model: nn.Module, opt, say) -> tuple[int, float, list]:
    """(first epoch, best validation loss, history): from ``--init`` weights and/or a ``--resume``."""
    start_epoch, best, history = 0, math.inf, []
    if cfg.init:
        m0, _ = load_weights(cfg.init)
        model.load_state_dict(m0.state_dict())
        say(f"  initialized from {cfg.init}")
    if cfg.resume:
        ck = torch.load(cfg.resume, map_location="cpu", weights_only=False)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        start_epoch, best, history = ck["epoch"] + 1, ck["best"], ck["history"]
        torch.set_rng_state(ck["torch_rng"])
        say(f"  resumed from {cfg.resume} after epoch {ck['epoch']}")
    return start_epoch, best, history


def _one_epoch(cfg: TrainConfig, net, opt, loss_fn, batches, epoch: int, device, show: bool) -> dict:
    """One pass over the training batches at the schedule's learning rates."""
    from tqdm import tqdm

    steps = len(batches)
    batches.epoch = epoch
    net.train()
    run, seen = 0.0, 0
    bar = tqdm(batches, total=steps, desc=f"epoch {epoch + 1}/{cfg.epochs}", disable=not show,
               file=sys.stderr, dynamic_ncols=True, leave=True)
    for k, (x, y) in enumerate(bar):
        for g in opt.param_groups:
            g["lr"] = _lr_at(cfg, epoch * steps + k, steps)
        x, y = x.to(device), y.to(device)
        loss = loss_fn(net(x), y)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        run += float(loss.detach()) * len(x)
        seen += len(x)
        bar.set_postfix(loss=f"{run / seen:.4f}", lr=f"{opt.param_groups[0]['lr']:.1e}")
    return {"epoch": epoch + 1, "train_loss": run / max(seen, 1), "lr": opt.param_groups[0]["lr"]}


def train(cfg: TrainConfig) -> dict:
    from vinenav.model.data import Batches

    ddp, rank, world, device = _devices()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    main_proc = rank == 0
    out = Path(cfg.out)
    if main_proc:
        out.mkdir(parents=True, exist_ok=True)

    def say(msg: str) -> None:
        if main_proc:
            print(msg, file=sys.stderr, flush=True)

    tr, va = _frames(cfg, say)
    model = PathNet()
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    start_epoch, best, history = _start(cfg, model, opt, say)
    model.to(device)
    net = model
    if ddp:
        net = nn.parallel.DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
    loss_fn = PathLoss(cfg.negative_weight)
    batches = Batches(tr, cfg.batch // world if ddp else cfg.batch, True, cfg.seed, rank, world, looks=cfg.looks)
    val_batches = Batches(va, 64, False, cfg.seed)
    log = open(out / "metrics.jsonl", "a") if main_proc else None
    for epoch in range(start_epoch, cfg.epochs):
        row = _one_epoch(cfg, net, opt, loss_fn, batches, epoch, device, main_proc)
        if main_proc:
            model.cpu()
            row.update(validate(model, val_batches, loss_fn))
            model.to(device)
            improved = row["val_loss"] < best
            if improved:
                best = row["val_loss"]
                save_weights(model.cpu(), out / "best.pt", cfg, {"epoch": epoch + 1, "metrics": row})
                model.to(device)
            history.append(row)
            torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "epoch": epoch, "best": best,
                        "history": history, "torch_rng": torch.get_rng_state(), "config": asdict(cfg)}, out / "last.pt")
            log.write(json.dumps(row) + "\n")
            log.flush()
            plot_losses(history, out / "loss.png")
            say(f"epoch {epoch + 1}: train {row['train_loss']:.4f}, val {row['val_loss']:.4f}, column error "
                f"{row['val_col_err_px']:.2f} px, found {100 * row['val_found']:.0f} %"
                + (f", a path on {100 * row['val_false_path']:.0f} % of the frames with none" if math.isfinite(row["val_false_path"]) else "")
                + ("  (best)" if improved else ""))
    if log:
        log.close()
    if ddp:
        import torch.distributed as dist

        dist.destroy_process_group()
    return {"best_val_loss": best, "history": history, "out": str(out)}


def main(args) -> int:
    rec = RECIPES[args.recipe]
    cfg = TrainConfig(dataset=",".join(args.dataset), out=args.output, recipe=args.recipe, epochs=args.epochs,
                      lr=args.lr if args.lr is not None else rec["lr"],
                      weight_decay=args.weight_decay if args.weight_decay is not None else rec["weight_decay"],
                      batch=args.batch if args.batch is not None else rec["batch"], schedule=rec["schedule"],
                      warmup_epochs=rec["warmup_epochs"], width=args.input[0], height=args.input[1], seed=args.seed,
                      init=args.init, resume=args.resume, threads=args.threads,
                      max_train_frames=args.max_train_frames, looks=args.looks,
                      negative_weight=args.negative_weight)
    from vinenav.recording.dataset import DatasetError

    if not args.negative_weight > 0:
        print(f"vinenav train: --negative-weight {args.negative_weight:g} must be > 0", file=sys.stderr)
        return 2
    try:
        r = train(cfg)
    except (DatasetError, ValueError, FileNotFoundError) as e:
        print(f"vinenav train: {e}", file=sys.stderr)
        return 2
    if int(os.environ.get("RANK", "0")) == 0:
        h = r["history"][-1] if r["history"] else {}
        print(f"trained {cfg.epochs} epochs: best validation loss {r['best_val_loss']:.4f}; last epoch column error "
              f"{h.get('val_col_err_px', float('nan')):.2f} px, path found in {100 * h.get('val_found', 0):.0f} % "
              f"of the validation frames with the lane in view")
        print(f"  {r['out']}/best.pt (weights), last.pt (resume), metrics.jsonl, loss.png")
    return 0


# ---------------------------------------------------------------------------- the command line


def arguments_train(s: argparse.ArgumentParser) -> None:
    s.add_argument("dataset", nargs="+", help="DATASET folder(s) from vinenav annotate (several train as one)")
    s.add_argument("-o", "--output", required=True, help="runs/NAME: weights, metrics, loss curve")
    s.add_argument("--recipe", choices=["scratch", "paper"], default="scratch",
                   help="scratch (default): lr 1e-3 cosine, wd 1e-4, batch 32; paper: Adam lr 1e-5, wd 0.004, batch 64")
    s.add_argument("--epochs", type=int, default=12)
    s.add_argument("--lr", type=float, help="learning rate (default: the recipe's)")
    s.add_argument("--weight-decay", type=float, help="Adam weight decay (default: the recipe's)")
    s.add_argument("--batch", type=int, help="batch size (default: the recipe's)")
    s.add_argument("--input", type=cliargs.size, default=(160, 120), help="network input WIDTHxHEIGHT (default 160x120; the paper 640x480)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--init", metavar="WEIGHTS", help="start from these weights (fine-tuning on a new collection)")
    s.add_argument("--resume", metavar="LAST.pt", help="continue a run from its last.pt")
    s.add_argument("--threads", type=int, default=0, help="torch CPU threads (default: torch's)")
    s.add_argument("--max-train-frames", type=int, help="use at most this many training frames of each dataset (evenly spread)")
    s.add_argument("--looks", choices=["none", "train", "spectra"], default="none", help="train: each training frame "
                   "given a new look in 70 %% of the draws (texture families, random convolution, colour statistics, "
                   "other cameras' pipelines; model/style.py); spectra: those and photographs' Fourier amplitudes; "
                   "none: as rendered (default)")
    s.add_argument("--negative-weight", type=float, default=1.0, metavar="W",
                   help="a frame whose label has no path weighs W frames with one in the loss (default 1)")


def run_train(args: argparse.Namespace) -> int:
    return main(args)


def arguments_package_weights(s: argparse.ArgumentParser) -> None:
    s.add_argument("weights", help="BEST.pt from vinenav train")
    s.add_argument("-o", "--output", required=True, help="OUT.pt")


def run_package_weights(args: argparse.Namespace) -> int:
    try:
        info = package_weights(args.weights, args.output)
    except (ValueError, FileNotFoundError, OSError) as e:
        print(f"vinenav package-weights: {e}", file=sys.stderr)
        return 2
    print(f"{info['file']}: {info['bytes'] / 1e6:.1f} MB, sha256 {info['sha256']}, {info['parameters'] / 1e6:.1f} M "
          f"parameters, input {info['input']}, epoch {info['epoch']}")
    return 0
