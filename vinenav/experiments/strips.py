"""``vinenav evaluate-strips``: how often weights take the strip beside a leafy outer vine line
for a lane, on vineyards no training or calibration saw.

A strip beside the field's outer line (vines on one side, open ground, a hedge or a neighbour's
block on the other) is the most lane-like place there is without a lane, and a path accepted
there is a wrong path the navigator would drive. The calibration's ``outside`` place measures it
on its own 30 vineyards, most of them with sparse lines (winter, budbreak) through which the
first lane is in plain view; this measures the strip where it is a strip: beside lines whose
canopy hides the lane beyond (``negatives.occludes``), as ``collect-negatives --along`` collects
them for training, but on calibration seeds (from 800100 by default: never trained on, past the
30 that ``vinenav calibrate`` fits and checks on).

Each view (``--places`` places a vineyard, ``--views`` along each strip, turned from the line by
a normal draw of ``--spread-deg``) is judged three ways by every ``--weights`` with its own
calibration: depth as rendered, colour only (depth zeroed, as on the real frames) and colour
only in a look no training drew (``style.held_out_look``). Every path accepted is wrong.
Prints a table and (``--json``) one JSON line; ``-o DIR`` writes ``strips.json`` and ``strips.png``
(the first views on which each model accepted a path, the path drawn, a row a model).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REGIMES = ("depth", "colour", "look")
EXAMPLES = 4  # views a model of strips.png
FIRST_SEED = 800_100  # calibration seeds past those vinenav calibrate uses by default


def strip_seeds(first: int, count: int) -> list[int]:
    """The first ``count`` calibration seeds from ``first`` whose vine lines hide the lane beyond."""
    from vinenav.learning.negatives import seeds_from
    from vinenav.sim.randomize import CALIBRATION_SEEDS

    if first not in CALIBRATION_SEEDS:
        raise ValueError(f"--from {first}: the strips are measured on calibration seeds "
                         f"{CALIBRATION_SEEDS.start}-{CALIBRATION_SEEDS.stop - 1} (never trained on)")
    return seeds_from(first, count, CALIBRATION_SEEDS)


def _judge(models: dict, rgb: np.ndarray, depth: np.ndarray, look: np.ndarray, cam, counts: dict,
           examples: dict) -> None:
    """Each model's path of the view in each regime, counted found and accepted as the navigator
    takes a path (``quality.usable``); the first ``EXAMPLES`` accepted kept in ``examples``."""
    from vinenav.model.quality import usable

    zero = np.zeros_like(depth)
    for name, model in models.items():
        for regime, (r, d) in zip(REGIMES, ((rgb, depth), (rgb, zero), (look, zero))):
            path, _ = model.detect(r, d, cam)
            c = counts[name][regime]
            c["found"] += bool(path.found)
            c["accepted"] += usable(path)
            if usable(path) and len(examples[name]) < EXAMPLES:
                examples[name].append((r, path, f"{regime} p {path.p_right:.2f}"))


def examples_png(examples: dict, out: Path, size: tuple[int, int]) -> Path:
    """``strips.png``: a row a model, its first accepted views with their paths (blank: none)."""
    import cv2

    from vinenav.experiments.report import draw_path

    w, h = size
    rows = []
    for name, views in examples.items():
        tiles = [draw_path(r, p, f"{name[-24:]}: {cap}") for r, p, cap in views]
        tiles += [np.zeros((h, w, 3), np.uint8)] * (EXAMPLES - len(tiles))
        rows.append(np.hstack(tiles))
    cv2.imwrite(str(out), np.vstack(rows))
    return out


def evaluate_strips(weights: list[str | None], count: int = 12, first: int = FIRST_SEED, places: int = 4,
                    views: int = 36, spread_deg: float = 14.0, size: tuple[int, int] = (320, 240),
                    say=print, borders: float = 0.0, sward: float = 0.0) -> dict:
    from vinenav.geometry.camera_model import CameraModel
    from vinenav.learning import negatives
    from vinenav.model.infer import PathModel
    from vinenav.model.style import held_out_look
    from vinenav.sim.core import SimOptions, Simulator

    models = {(w or "packaged"): PathModel(w) for w in weights}
    seeds = strip_seeds(first, count)
    if len(seeds) < count:
        raise ValueError(f"only {len(seeds)} calibration seeds from {first} have leafy lines")
    counts = {m: {r: {"found": 0, "accepted": 0} for r in REGIMES} for m in models}
    examples: dict = {m: [] for m in models}
    n = 0
    for k, seed in enumerate(seeds, 1):
        spec, _ = negatives.spec_with_sward(seed, sward)  # a share of 0: the vineyard as drawn
        spec, _ = negatives.spec_with_borders(spec, borders)
        rng = np.random.default_rng(seed)
        sim = Simulator(spec, SimOptions(width=size[0], height=size[1], start_lane=0, start_x_m=1.0))
        try:
            cam = None  # the front camera's model, from its first frame's intrinsics
            for place in negatives.places(spec, sim.field, places, rng):
                for x, y, psi in negatives.poses_at(place, views, True, spec, sim.field, rng, 5.0, spread_deg):
                    e, nn_ = (float(v) for v in sim.field.to_enu(x, y))
                    sim.base.place(e, nn_, float(sim.field.yaw + psi))
                    (f,) = sim.frames(["front"])
                    if cam is None:
                        cam = CameraModel.of(f.intrinsics, sim.robot.cameras["front"])
                    rgb = f.rgb.array()
                    _judge(models, rgb, f.depth.array(), held_out_look(rgb, np.random.default_rng([seed, n])), cam,
                           counts, examples)
                    n += 1
        finally:
            sim.close()
        say(f"[{k}/{len(seeds)}] random:{seed}: {n} views; accepted so far " + "; ".join(
            f"{m} " + "/".join(str(counts[m][r]["accepted"]) for r in REGIMES) for m in models))
    return {"evaluate": "strips", "seeds": seeds, "views": n, "spread_deg": spread_deg, "borders": borders,
            "sward": sward, "counts": counts, "examples": examples}


# ---------------------------------------------------------------------------- the command line


def arguments_evaluate_strips(s: argparse.ArgumentParser) -> None:
    s.add_argument("--weights", action="append", metavar="WEIGHTS",
                   help="WEIGHTS.pt (with its calibration beside it); repeat to compare; the packaged weights always "
                        "run first, as the baseline")
    s.add_argument("--vineyards", type=int, default=12, metavar="N", help="leafy calibration vineyards (default 12)")
    s.add_argument("--from", dest="first", type=int, default=FIRST_SEED, metavar="SEED",
                   help=f"the first calibration seed to look from (default {FIRST_SEED})")
    s.add_argument("--places", type=int, default=4, help="strips a vineyard (default 4, both outer lines in turn)")
    s.add_argument("--views", type=int, default=36, help="views along each strip (default 36)")
    s.add_argument("--spread-deg", type=float, default=14.0, help="the heading's spread about the line (default 14)")
    s.add_argument("--borders", type=float, default=0.0, metavar="SHARE",
                   help="this share of the vineyards with their strips bounded by a wall, a raised bed, a barn, trees "
                        "or a track, as collect-negatives --borders draws them (default 0)")
    s.add_argument("--sward", type=float, default=0.0, metavar="SHARE",
                   help="this share of the vineyards grassed over, strips included (default 0)")
    s.add_argument("-o", "--output", help="folder for strips.json")
    s.add_argument("--json", action="store_true", help="the summary as one JSON line last")


def run_evaluate_strips(args: argparse.Namespace) -> int:
    from vinenav.learning.negatives import spread_error

    if args.vineyards < 1 or args.places < 1 or args.views < 1:
        print("vinenav evaluate-strips: --vineyards, --places and --views at least 1", file=sys.stderr)
        return 2
    for flag, share in (("--borders", args.borders), ("--sward", args.sward)):
        if not 0.0 <= share <= 1.0:
            print(f"vinenav evaluate-strips: {flag} {share:g} is not a share of the vineyards within 0..1",
                  file=sys.stderr)
            return 2
    if spread_error(args.spread_deg):
        print(f"vinenav evaluate-strips: --spread-deg{spread_error(args.spread_deg)}", file=sys.stderr)
        return 2
    try:
        res = evaluate_strips([None] + list(args.weights or []), args.vineyards, args.first, args.places, args.views,
                              args.spread_deg, say=lambda m: print(m, flush=True), borders=args.borders,
                              sward=args.sward)
    except (ValueError, FileNotFoundError) as e:
        print(f"vinenav evaluate-strips: {e}", file=sys.stderr)
        return 2
    print(f"\n{res['views']} views along leafy strips of {len(res['seeds'])} vineyards; paths accepted (all wrong):")
    print(f"{'weights':40s} " + " ".join(f"{r:>16s}" for r in REGIMES))
    for m, c in res["counts"].items():
        print(f"{m[-40:]:40s} " + " ".join(f"{c[r]['accepted']:>5d} of {c[r]['found']:>3d} found" for r in REGIMES))
    examples = res.pop("examples")
    if args.output:
        out = Path(args.output)
        out.mkdir(parents=True, exist_ok=True)
        (out / "strips.json").write_text(json.dumps(res, indent=1) + "\n")
        print(f"wrote {out / 'strips.json'} and {examples_png(examples, out / 'strips.png', (320, 240))}")
    if args.json:
        print(json.dumps(res))
    return 0
