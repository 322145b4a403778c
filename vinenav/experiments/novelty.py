"""``vinenav novelty fit DATASET... [--weights W]``: the novelty statistics of weights over the
frames they were trained on (model/novelty.py), written beside them; ``vinenav novelty show``:
the novelty of simulated frames of the reserved vineyards (as rendered and in looks no training
drew) and of hand-marked real frames, as a PNG (how unlike the training the network finds each).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from vinenav.model.novelty import QUANTILE, fit_for_datasets, novelty_path


def main_fit(args) -> int:
    import torch

    from vinenav.model.infer import weights_path
    from vinenav.recording.dataset import DatasetError

    if args.threads:
        torch.set_num_threads(args.threads)
    t0 = time.time()
    try:
        w = weights_path(args.weights)
        nov, dest = fit_for_datasets(w, args.dataset, args.looks, args.max_frames, args.out,
                                     say=lambda m: print(m, flush=True))
    except (DatasetError, ValueError, FileNotFoundError) as e:
        print(f"vinenav novelty fit: {e}", file=sys.stderr)
        return 2
    print(f"novelty of {w.name} fitted on {nov.frames} training frames ({len(args.dataset)} datasets, looks "
          f"{args.looks}, {time.time() - t0:.0f} s): distance at the {int(QUANTILE * 100)}th percentile {nov.scale:.2f}; "
          f"wrote {dest}")
    return 0


def sim_novelty(model, seeds: list[int], turns_deg=tuple(range(-20, 21, 5)), size=(320, 240),
                say=print) -> dict[str, np.ndarray]:
    """The novelty of front frames of simulated vineyards ``seeds``: mid-lane in the middle lane,
    the robot turned by each of ``turns_deg`` from the lane's heading, as rendered and in a look no
    training drew (style.py ``held_out_look``), each with depth and colour only (depth zeroed, the
    regime of a colour camera): ``{"rendered": ..., "looks": ..., "rendered_colour": ...,
    "looks_colour": ...}``."""
    import math

    from vinenav.learning.calibrate import place_of
    from vinenav.model.style import held_out_look
    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.spec import load_spec

    out: dict[str, list] = {"rendered": [], "looks": [], "rendered_colour": [], "looks_colour": []}
    rng = np.random.default_rng(0)
    for k, seed in enumerate(seeds, 1):
        spec = load_spec(f"random:{seed}")
        sim = Simulator(spec, SimOptions(width=size[0], height=size[1], start_lane=0, start_x_m=1.0))
        try:
            x0, y0 = place_of(sim.field, spec, "mid")
            e, n = (float(v) for v in sim.field.to_enu(x0, y0))
            for t in turns_deg:
                sim.base.place(e, n, sim.field.yaw + math.radians(t))
                (f,) = sim.frames(["front"])
                rgb, depth = f.rgb.array(), f.depth.array()
                look = held_out_look(rgb, rng)
                for name, img, d in (("rendered", rgb, depth), ("looks", look, depth),
                                     ("rendered_colour", rgb, np.zeros_like(depth)), ("looks_colour", look, np.zeros_like(depth))):
                    model.heatmap(img, d)
                    out[name].append(model.frame_novelty())
        finally:
            sim.close()
        n = len(turns_deg)
        say(f"  [{k}/{len(seeds)}] random:{seed}: novelty median {np.median(out['rendered'][-n:]):.2f}, "
            f"in held-out looks {np.median(out['looks'][-n:]):.2f}; colour only {np.median(out['rendered_colour'][-n:]):.2f}, "
            f"{np.median(out['looks_colour'][-n:]):.2f}")
    return {k: np.asarray(v, float) for k, v in out.items()}


def real_novelty(model, where: str) -> tuple[list[str], list[str], np.ndarray]:
    """Ids, status and novelty of the frames of a hand-marked folder (evaluate-images' format), as
    delivered in the packaged camera's view: scored only, never trained on."""
    from vinenav.experiments.evaluate_images import delivered, load_frames, packaged_camera

    root, frames = load_frames(where)
    _, K, size, pitch = packaged_camera()
    vals = []
    for _, rgb, _, _ in delivered(root, frames, K, pitch, size, False):
        model.heatmap(rgb, np.zeros(size[::-1], np.uint16))
        vals.append(model.frame_novelty())
    return [f["id"] for f in frames], [f["status"] for f in frames], np.asarray(vals, float)


def plot(panels: dict[str, dict[str, np.ndarray]], out: Path, title: str,
         ceilings: dict[str, float] | None = None) -> Path:
    """One histogram panel per regime (``panels``: regime -> group -> novelties), the
    calibration's novelty ceiling of the regime (``ceilings``) drawn where it has one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 4.2), squeeze=False)
    top = max(float(np.nanmax(v)) for g in panels.values() for v in g.values() if len(v))
    bins = np.linspace(0, max(top * 1.05, 2.0), 40)
    k = 0
    for ax, (regime, groups) in zip(axes[0], panels.items()):
        for name, v in groups.items():
            ax.hist(v, bins=bins, alpha=0.55, color=f"C{k}", label=f"{name} (n {len(v)}, median {np.median(v):.2f})")
            k += 1
        ax.axvline(1.0, color="grey", ls="--", lw=1, label="the training frames' 95th percentile")
        c = (ceilings or {}).get(regime, 0.0)
        if c:
            ax.axvline(c, color="red", lw=1.5, label=f"the calibration's ceiling {c:.2f}: beyond, refused")
        ax.set_xlabel("novelty (Mahalanobis distance of the encoder's description / training 95th percentile)", fontsize=8)
        ax.set_ylabel("frames")
        ax.set_title(f"{title}: {regime}", fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main_show(args) -> int:
    from vinenav.model.infer import PathModel

    try:
        model = PathModel(args.weights, "onnx", calibrated=False)
    except (ValueError, FileNotFoundError) as e:
        print(f"vinenav novelty show: {e}", file=sys.stderr)
        return 2
    if model.novelty is None:
        print(f"vinenav novelty show: {novelty_path(model.weights)}: no novelty statistics for these weights "
              "(vinenav novelty fit)", file=sys.stderr)
        return 2
    try:
        a, b = (int(v) for v in str(args.sim).split("-"))
    except ValueError:
        print(f"vinenav novelty show: --sim {args.sim!r} is not a seed range A-B", file=sys.stderr)
        return 2
    print(f"simulated vineyards random:{a}-{b}, mid-lane, turned -20..20 deg:")
    sim = sim_novelty(model, list(range(a, b + 1)))
    depth = {f"simulated random:{a}-{b}": sim["rendered"], f"simulated random:{a}-{b}, held-out looks": sim["looks"]}
    groups = {f"simulated random:{a}-{b}, colour only": sim["rendered_colour"],
              f"simulated random:{a}-{b}, held-out looks, colour only": sim["looks_colour"]}
    res = {"sim_median": float(np.median(sim["rendered"])), "sim_held_out_looks_median": float(np.median(sim["looks"])),
           "sim_colour_median": float(np.median(sim["rendered_colour"])),
           "sim_held_out_looks_colour_median": float(np.median(sim["looks_colour"]))}
    for where in args.real:
        ids, status, v = real_novelty(model, where)
        name = Path(where).name or where
        for st in ("lane", "none"):
            m = np.array([s == st for s in status])
            if m.any():
                groups[f"real {name} ({st})"] = v[m]
        res[f"real_median:{name}"] = float(np.median(v))
        for i, s, x in zip(ids, status, v):
            print(f"  {i} ({s}): novelty {x:.2f}")
    from vinenav.model.quality import load_for

    cal = load_for(model.weights)
    ceilings = {} if cal is None else {"with depth": cal.novelty_max,
                                       "colour only": (cal.colour or cal).novelty_max}
    png = plot({"with depth": depth, "colour only": groups}, Path(args.output),
               f"{model.weights.name}: novelty", ceilings)
    if ceilings:
        res.update({"ceiling_depth": ceilings["with depth"], "ceiling_colour": ceilings["colour only"]})
    for k, v in {**depth, **groups}.items():
        print(f"{k}: {len(v)} frames, novelty median {np.median(v):.2f}, 5-95 % {np.quantile(v, 0.05):.2f}-"
              f"{np.quantile(v, 0.95):.2f}")
    print(f"wrote {png}")
    print(json.dumps({"novelty_show": str(png), **{k: round(v, 3) for k, v in res.items()}}))
    return 0


def arguments_novelty(s: argparse.ArgumentParser) -> None:
    sub = s.add_subparsers(dest="novelty_cmd", metavar="NOVELTYCOMMAND", required=True)
    t = sub.add_parser("fit", help="the encoder's statistics over the training frames, beside the weights")
    t.add_argument("dataset", nargs="+", help="the DATASET folders the weights were trained on")
    t.add_argument("--weights", help="WEIGHTS.pt (default: the packaged weights)")
    t.add_argument("--looks", choices=["none", "train", "spectra"], default="train", help="the looks the weights were trained "
                   "with (vinenav train --looks; default train)")
    t.add_argument("--max-frames", type=int, default=40, help="frames of each dataset (evenly spread; default 40)")
    t.add_argument("--threads", type=int, default=0, help="torch CPU threads (default: torch's)")
    t.add_argument("--out", help="the novelty file (default: WEIGHTS.novelty.npz beside the weights)")
    t = sub.add_parser("show", help="the novelty of simulated and real frames, as a PNG")
    t.add_argument("--weights", help="WEIGHTS.pt (default: the packaged weights)")
    t.add_argument("--sim", default="900000-900009", help="random vineyards A-B (default the reserved 900000-900009)")
    t.add_argument("--real", nargs="*", default=[], help="hand-marked frame folders (evaluate-images' format)")
    t.add_argument("-o", "--output", default="runs/novelty.png", help="the PNG (default runs/novelty.png)")


def run_novelty(args: argparse.Namespace) -> int:
    return main_fit(args) if args.novelty_cmd == "fit" else main_show(args)
