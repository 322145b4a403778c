"""``vinenav collect-negatives``: views with no lane to follow, labelled "no path".

An RTK drive teaches the network what a lane looks like: every frame of it is labelled with the
lane the robot drives in. It never shows the network what is *not* a lane, and the network draws
a confident straight path wherever the ground runs ahead between green: on the strip beside the
field's outer vine line (vines on one side only, a hedge or open ground on the other), the
navigator would drive it. This collects such views in random training vineyards and writes them
as a dataset whose every label is empty, to be trained on beside the annotated drives.

Only beside vine lines whose canopy hides what lies beyond (``occludes``: leafy, at least
``MIN_DENSITY`` dense). Through a winter or budbreak line, posts and trunks with gaps between
them, the lane beyond the line is in plain view, and a path found along it is no error: labelled
"no path", those views teach the network to refuse the lanes of sparse vineyards too (a first
version collected beside every kind of line: the path found in the central frames of held-out
vineyards fell from 99 % to 81 %, to none in some winter and budbreak ones).

In each vineyard (``--random N --random-from SEED``: the first N training seeds from SEED whose
lines occlude) the robot is put down
beside the outer vine lines, outside the field (both sides; ``--turns`` places, at a random point
along the line, a random 0.4-1.0 lane widths beyond it) and turns in place through a full
circle, one frame every ``--step-deg`` (5): along the vine line, facing away from the field, facing
its side. Nowhere there is a lane between two vine lines (the lane beyond the outer line lies
behind its canopy, and the robot is not in it), so the label of every frame is "no path". On a
real field the same views come from driving once around the outside of the field; here the
simulator's pose stands in for the RTK fix.

With ``--along`` the robot drives the strip instead of turning: each place's frames lie at random
points along the vine line and 0.4-1.0 lane widths beyond it, facing along the line (either way,
turned from it by a normal draw of ``ALONG_SPREAD_DEG``, cut at 2.5 times that; ``--along-spread-deg``
sets it: the navigator takes paths in views up to 25 deg off a lane's axis, and the strip's views
turned that far toward the vines or away from them look like a lane seen turned). A full turn
holds only a few such views (5 deg steps: 2-4 of 72), yet
they are the ones that look most like a lane: the ground runs ahead beside a wall of vines, and
the network draws a path there with the confidence of a lane (a mown strip beside one vine line
of a real vineyard: p_right 0.85-0.86, docs/perception.md).

Layout: ``OUT/random-S/dataset/``, a vinenav dataset (``dataset.py``) of the front camera, the
last place of each vineyard its validation split; ``vinenav dataset info`` reads it.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from vinenav import cliargs

# how far beyond the outer vine line the robot is put down, in lane widths: from the strip right
# beside the canopy to a lane width out
BEYOND_LANES = (0.4, 1.0)
ALONG = (0.1, 0.9)  # where along the vine line, as a share of its length
MIN_DENSITY = 0.5  # a leafy canopy at least this dense hides the lane beyond its line
# --along: how far the heading strays from the vine line's direction (normal, this sigma, cut at 2.5 sigma)
ALONG_SPREAD_DEG = 8.0
MAX_ALONG_SPREAD_DEG = 36.0  # 2.5 times it stays short of facing the vines


def spread_error(spread_deg: float) -> str:
    """What is wrong with a spread of the strip's headings (``--along-spread-deg``), or ""."""
    if 0.0 <= spread_deg <= MAX_ALONG_SPREAD_DEG:
        return ""
    return f" {spread_deg:g}: within 0..{MAX_ALONG_SPREAD_DEG:g} (2.5 times it stays short of facing the vines)"


def occludes(spec) -> bool:
    """Does this vineyard's canopy hide the lane beyond a vine line (leafy and dense)?"""
    return spec.canopy == "leafy" and spec.canopy_density >= MIN_DENSITY


def seeds_from(first: int, count: int, within: range | None = None) -> list[int]:
    """The first ``count`` seeds from ``first`` on, within ``within`` (default the training
    seeds), whose vine lines occlude."""
    from vinenav.sim.randomize import TRAIN_SEEDS
    from vinenav.sim.spec import load_spec

    within = TRAIN_SEEDS if within is None else within
    out, s = [], first
    while len(out) < count and s in within:
        if occludes(load_spec(f"random:{s}")):
            out.append(s)
        s += 1
    return out


def spec_with_sward(seed: int, share: float):
    """(random vineyard ``seed``, whether it got a sward) when ``share`` of the vineyards do
    (``--sward``, both collectors)."""
    from vinenav.sim.randomize import has_sward, with_sward
    from vinenav.sim.spec import load_spec

    spec = load_spec(f"random:{seed}")
    grassed = has_sward(seed, share)
    return (with_sward(spec) if grassed else spec), grassed


def spec_with_borders(spec, share: float):
    """(``spec``, whether its outer strips got borders) when ``share`` of the vineyards do
    (``--borders``: a wall, raised bed, barn, trees or track beyond the strip, ``scenery.borders``)."""
    from vinenav.sim.randomize import has_borders, with_borders

    bounded = has_borders(spec.seed, share)
    return (with_borders(spec) if bounded else spec), bounded


def robot_with_mount(seed: int, share: float):
    """(the robot whose front camera takes vineyard ``seed``'s views, whether its mount was drawn)
    when ``share`` of the vineyards are seen from another mount (``--mounts``, both collectors)."""
    from vinenav.hardware.robot import load_robot
    from vinenav.sim.randomize import has_other_mount, with_other_mount

    robot, other = load_robot(), has_other_mount(seed, share)
    return (with_other_mount(robot, seed) if other else robot), other


def beyond_line(spec, rng: np.random.Generator) -> float:
    """How far beyond an outer vine line a view is taken (one draw of ``BEYOND_LANES`` lane widths),
    never farther out than the headland's ground reaches."""
    return min(float(rng.uniform(*BEYOND_LANES)) * spec.lane_width_m, max(0.5, spec.headland_m - 1.0))


def places(spec, field, turns: int, rng: np.random.Generator) -> list[tuple[str, float, float]]:
    """(side, x, y) in the field frame of ``turns`` places outside the outer vine lines, the
    sides taken in turn; never farther out than the headland's ground reaches."""
    out = []
    for k in range(turns):
        side = ("first", "last")[k % 2]
        d = beyond_line(spec, rng)
        x = rng.uniform(*ALONG) * spec.line_length_m
        y = float(field.line_y[0]) - d if side == "first" else float(field.line_y[-1]) + d
        out.append((side, float(x), y))
    return out


def poses_at(place: tuple[str, float, float], n: int, along: bool, spec, field, rng: np.random.Generator,
             step_deg: float, spread_deg: float = ALONG_SPREAD_DEG) -> list[tuple[float, float, float]]:
    """(x, y, heading to the vine lines) in the field frame of the frames taken at one place: a
    full turn on the spot (``n`` steps of ``step_deg``), or with ``along`` ``n`` points of a drive
    along the strip beside that place's vine line, facing along it either way, turned from it by a
    normal draw of ``spread_deg`` (cut at 2.5 times that)."""
    side, x, y = place
    if not along:  # a turn from a random heading (drawn in ENU, as the first version of this did)
        start = rng.uniform(0, 2 * math.pi) - field.yaw
        return [(x, y, float(start + a)) for a in np.radians(np.arange(n) * step_deg)]
    line = float(field.line_y[0]) if side == "first" else float(field.line_y[-1])
    out = []
    for k in range(n):
        d = beyond_line(spec, rng)
        spread = np.clip(rng.normal(0.0, spread_deg), -2.5 * spread_deg, 2.5 * spread_deg)
        out.append((float(rng.uniform(*ALONG) * spec.line_length_m), line - d if side == "first" else line + d,
                    float(math.pi * (k % 2) + math.radians(spread))))
    return out


def collect_vineyard(seed: int, out: Path, size: tuple[int, int], turns: int, step_deg: float,
                     say=print, along: bool = False, sward: float = 0.0, mounts: float = 0.0,
                     spread_deg: float = ALONG_SPREAD_DEG, borders: float = 0.0) -> dict:
    """The negative views of one random vineyard as a dataset in ``out``; returns its counts."""
    from vinenav.learning.annotate import LabelParams
    from vinenav.mapping.geo import wrap_angle
    from vinenav.recording.dataset import ShardWriter
    from vinenav.sim.core import SimOptions, Simulator

    spec, grassed = spec_with_sward(seed, sward)
    spec, bounded = spec_with_borders(spec, borders)
    robot, other_mount = robot_with_mount(seed, mounts)
    rng = np.random.default_rng(seed)
    w, h = size
    out.mkdir(parents=True, exist_ok=True)
    writer = ShardWriter(out, (w, h), (w // 2, h // 2))
    empty = np.zeros((h // 2, w // 2), np.uint8)
    counts: Counter = Counter()
    sim = Simulator(spec, SimOptions(width=w, height=h, start_lane=0, start_x_m=1.0), robot=robot)
    n, intr = 0, None
    steps = len(np.arange(0.0, 360.0, step_deg))  # frames a place: a full turn's, or as many along the strip
    try:
        where = places(spec, sim.field, turns, rng)
        with open(out / "frames.jsonl", "w") as meta:
            for k, (side, x, y) in enumerate(where):
                split = "val" if k == len(where) - 1 else "train"
                for xp, yp, psi in poses_at((side, x, y), steps, along, spec, sim.field, rng, step_deg, spread_deg):
                    e, nn_ = (float(v) for v in sim.field.to_enu(xp, yp))
                    sim.base.place(e, nn_, float(sim.field.yaw + psi))
                    (f,) = sim.frames(["front"])
                    intr = f.intrinsics
                    shard, row = writer.append(f.rgb.array(), f.depth.array(), empty)
                    meta.write(json.dumps({"i": n, "shard": shard, "row": row, "lane": f"outside-{side}",
                                           "split": split, "visible": False, "visible_px": 0.0,
                                           "x_m": round(xp, 2), "y_m": round(yp, 2),
                                           "yaw_to_lines_rad": round(float(wrap_angle(psi)), 4),
                                           "offset_m": 0.0, "heading_rad": 0.0, "path_px": []}) + "\n")
                    counts[split] += 1
                    n += 1
                line_y = sim.field.line_y[0] if side == "first" else sim.field.line_y[-1]
                where_k = f"{steps} views along it" if along else f"x {x:.1f} m, {abs(y - line_y):.2f} m beyond it"
                say(f"  random:{seed} place {k + 1}/{len(where)}: {side} line, {where_k}")
    finally:
        sim.close()
    shards = writer.close()
    index = sim_index(seed, sim, intr, (w, h), LabelParams().sigma_for(w // 2),
                      "drives along the strips outside the outer vine lines" if along else
                      "in-place turns outside the outer vine lines", "negatives: no lane in view, every label empty",
                      [{"side": s, "x_m": round(x, 2), "y_m": round(y, 2)} for s, x, y in where], step_deg, n,
                      {f"{s}_out_of_view": c for s, c in sorted(counts.items())}, shards)
    # drives along the strips or turns on the spot; a grassed floor; another robot's camera mount;
    # the strips bounded by a wall, a bed, a barn, trees or a track (only when asked for)
    index.update(along=along, sward=grassed, other_mount=other_mount)
    if borders:
        index.update(borders=bounded)
    if along:
        index.update(along_spread_deg=spread_deg)
    (out / "dataset.json").write_text(json.dumps(index, indent=1) + "\n")
    return dict(counts)


def collect_negatives(out: str, count: int, first_seed: int, size: tuple[int, int] = (320, 240),
                      turns: int = 4, step_deg: float = 5.0, along: bool = False, sward: float = 0.0,
                      mounts: float = 0.0, ray: str | None = None, spread_deg: float = ALONG_SPREAD_DEG,
                      borders: float = 0.0) -> int:
    err = request_error(count, first_seed, first_seed, "--turns", turns, step_deg, 90.0, sward, mounts)
    if not err and spread_error(spread_deg):
        err = f": --along-spread-deg{spread_error(spread_deg)}"
    if not err and not 0.0 <= borders <= 1.0:
        err = f": --borders {borders:g} is not a share of the vineyards within 0..1"
    if err:
        print(f"vinenav collect-negatives{err}", file=sys.stderr)
        return 2
    seeds = seeds_from(first_seed, count)
    if len(seeds) < count:
        print(f"vinenav collect-negatives: only {len(seeds)} training seeds from {first_seed} have leafy lines",
              file=sys.stderr)
        return 2
    print(f"vineyards with leafy lines from {first_seed}: {', '.join(map(str, seeds))}", flush=True)

    def collect(s, d, say):
        return collect_vineyard(s, d, size, turns, step_deg, say=say, along=along, sward=sward, mounts=mounts,
                                spread_deg=spread_deg, borders=borders)

    return collect_each(Path(out), seeds, collect, "frames with no lane", ray)


def request_error(count: int, first_seed: int, last_seed: int, places_flag: str, places: int, step_deg: float,
                  step_max: float, sward: float = 0.0, mounts: float = 0.0) -> str:
    """What is wrong with a request for simulated views (the text after the command's name), or
    "": training seeds only (``first_seed`` .. ``last_seed``), at least two places a vineyard (the
    last is validation), a step within 0.5 deg .. ``step_max``, sward and mount shares within 0..1."""
    from vinenav.sim.randomize import TRAIN_SEEDS

    if count < 1 or first_seed not in TRAIN_SEEDS or last_seed not in TRAIN_SEEDS:
        return (f" --random {count} --random-from {first_seed}: training seeds are {TRAIN_SEEDS.start}-"
                f"{TRAIN_SEEDS.stop - 1} (the others are held for calibration and evaluation)")
    if places < 2:
        return f": {places_flag} {places}: at least 2 (one of them validation)"
    if not 0.5 <= step_deg <= step_max:
        return f": --step-deg {step_deg:g}: within 0.5..{step_max:g}"
    if not 0.0 <= sward <= 1.0:
        return f": --sward {sward:g} is not a share of the vineyards within 0..1"
    if not 0.0 <= mounts <= 1.0:
        return f": --mounts {mounts:g} is not a share of the vineyards within 0..1"
    return ""


def _say(m: str) -> None:
    print(m, flush=True)


def collect_each(root: Path, seeds: list[int], collect, what: str, ray: str | None = None) -> int:
    """Each vineyard of ``seeds`` into ``root/random-<seed>/dataset`` by ``collect(seed, folder,
    say)`` (its frames per split), with progress and a summary of ``what`` was collected; with
    ``ray`` each vineyard a Ray task (runtime/cluster.py), its dataset written where it runs."""
    from vinenav.runtime.cluster import ClusterError, as_completed

    total: Counter = Counter()
    calls = [(s, (root.resolve() if ray else root) / f"random-{s}" / "dataset", _say) for s in seeds]
    try:
        for _, counts in as_completed(collect, calls, ray, names=[f"random:{s}" for s in seeds]):
            total.update(counts)
    except ClusterError as e:
        print(f"vinenav: {e}", file=sys.stderr)
        return 2
    print(f"\n{len(seeds)} vineyards: {total['train']} training and {total['val']} validation {what}, "
          f"under {root}/random-*/dataset")
    print(f"next: vinenav train <annotated datasets> {root}/random-*/dataset -o runs/NAME --init <weights>")
    return 0


def sim_index(seed: int, sim, intr, size: tuple[int, int], sigma_px: float, source: str, kind: str, places: list,
              step_deg: float, n: int, counts: dict, shards: list) -> dict:
    """``dataset.json`` of a dataset of simulated views of the front camera (one random vineyard,
    the last place its validation split)."""
    from vinenav.recording.dataset import FORMAT

    w, h = size
    return {"format": FORMAT, "source": f"random:{seed} (simulated: {source})", "field": f"random:{seed}",
            "camera": "front", "robot": sim.robot.name, "mount": sim.robot.cameras["front"].model_dump(),
            "width": w, "height": h, "label_width": w // 2, "label_height": h // 2, "sigma_px": sigma_px,
            "intrinsics": intr.model_dump() if intr else None, "kind": kind, "places": places, "step_deg": step_deg,
            "split": {"rule": "last place", "describe": "the last place of the vineyard is validation"},
            "frames": n, "counts": counts, "skipped": {}, "shards": shards, "lanes": {}}


# ---------------------------------------------------------------------------- the command line


def mounts_argument(s: argparse.ArgumentParser) -> None:
    from vinenav.sim.randomize import MOUNT_HEIGHT_M, MOUNT_PITCH_DEG

    (lo, hi), (plo, phi) = MOUNT_HEIGHT_M, MOUNT_PITCH_DEG
    s.add_argument("--mounts", type=float, default=0.0, metavar="SHARE",
                   help=f"this share of the vineyards seen from another robot's front camera: {lo:g}-{hi:g} m high, "
                        f"{plo:g}..{phi:g} deg down, drawn per vineyard (default 0: the robot description's)")


def arguments_collect_negatives(s: argparse.ArgumentParser) -> None:
    s.add_argument("-o", "--output", required=True, help="folder: each vineyard's dataset in OUT/random-<seed>/dataset")
    s.add_argument("--random", type=int, default=4, metavar="N", help="random training vineyards (default 4)")
    s.add_argument("--random-from", type=int, default=1, metavar="SEED", help="the first vineyard's seed")
    s.add_argument("--size", type=cliargs.size, default=(320, 240), help="camera WIDTHxHEIGHT (default 320x240)")
    s.add_argument("--turns", type=int, default=4, help="places a vineyard, each a full turn (default 4; the last "
                   "is validation)")
    s.add_argument("--step-deg", type=float, default=5.0, help="one frame every this many degrees of the turn (default 5)")
    s.add_argument("--along", action="store_true", help="drive along the strip beside each place's vine line, facing "
                   "along it, instead of turning (as many frames a place as a turn's)")
    s.add_argument("--along-spread-deg", type=float, default=ALONG_SPREAD_DEG, metavar="DEG",
                   help=f"--along: the heading's spread about the line's direction, a normal draw's sigma cut at 2.5 "
                        f"times it (default {ALONG_SPREAD_DEG:g})")
    s.add_argument("--sward", type=float, default=0.0, metavar="SHARE",
                   help="this share of the vineyards grassed over, the strips outside included (default 0)")
    s.add_argument("--borders", type=float, default=0.0, metavar="SHARE",
                   help="this share of the vineyards with the strips beside their outer lines bounded: a wall, a "
                        "raised bed, a barn, trees or a farm track a few metres out (default 0)")
    mounts_argument(s)
    from vinenav.runtime.cluster import ray_argument

    ray_argument(s)


def run_collect_negatives(args: argparse.Namespace) -> int:
    return collect_negatives(args.output, args.random, args.random_from, args.size, args.turns, args.step_deg,
                             args.along, args.sward, args.mounts, args.ray, args.along_spread_deg, args.borders)
