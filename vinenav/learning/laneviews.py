"""``vinenav collect-lane-views``: views inside the lanes of many vineyards, labelled from the pose.

An RTK drive (``collect`` + ``annotate``) labels a few lanes of one field well; it takes minutes
a vineyard. Fine-tuning a model on a handful of fields (the views with no lane of
``collect-negatives`` beside them) lets it forget the lanes of the kinds it no longer sees: a
first try, fine-tuned on seven vineyards and their negatives, found the path in the central
frames of held-out winter and budbreak vineyards in a fifth of them, where it had found it in
all. This puts the robot down in the lanes of many random training vineyards at once, cheaply,
so that a fine-tune keeps seeing every kind of lane: at ``--places`` random points a vineyard
(a random lane, 10-90 % along it, up to a fifth of its width off its centre line) it looks along
the lane both ways, turned -25..+25 deg from it, one frame every ``--step-deg``; each frame is
labelled with the centre line of the lane it stands in, projected from the simulator's pose
onto the ground as rendered (terrain heights), the way ``annotate`` labels a frame from the RTK
pose (the same projection, clipping and heatmap). About 10 s a vineyard here.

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
from vinenav.learning.negatives import mounts_argument

ALONG = (0.1, 0.9)  # where along the lane, as a share of its length
OFF_CENTRE = 0.2  # up to this share of the lane's width off its centre line
MAX_OFF_CENTRE = 0.4  # beyond it the camera stands among the vines of the line
TURNED_DEG = 25.0  # looking along the lane turned up to this either way (Table 1's widest bins)
# --across: a place looked at across the lines instead, turned this far from the lane either way
# (facing a vine line or a headland: no lane's line in a 56 deg view, the path label empty)
ACROSS_DEG = (55.0, 90.0)
# a lane entrance: this far before a lane's end into the headland (positive) or inside it (negative),
# where the turn in ends (the first posts beside the robot or just ahead of it)
ENTRANCE_M = (-1.5, 2.5)


def lane_geometries(field, step_m: float = 0.25) -> list:
    """Each lane's centre line (annotate.LaneGeometry) in ENU, on the ground as rendered."""
    from vinenav.learning.annotate import LaneGeometry
    from vinenav.mapping.fieldmap import Lane

    spec = field.spec
    out = []
    for k in range(spec.lanes):
        a, b = field.lane_ends(k)
        lane = Lane(f"L{k + 1}", k + 1, a, b, spec.lane_width_m)
        s = np.linspace(0.0, lane.length_m, max(2, int(math.ceil(lane.length_m / step_m)) + 1))
        xy = a[None, :] + s[:, None] * lane.direction[None, :]
        fx, fy = field.to_field(xy[:, 0], xy[:, 1])
        out.append(LaneGeometry(lane, spec.lane_width_m, s, np.column_stack([xy, field.terrain.height(fx, fy)]), 1.0))
    return out


def places(spec, field, count: int, rng: np.random.Generator, off_centre: float = OFF_CENTRE,
           entrances: float = 0.0, outside: float = 0.0) -> list[tuple[int, float, float]]:
    """(lane, x, y) in the field frame of ``count`` random points inside the lanes, up to
    ``off_centre`` of the lane's width off its centre line; ``entrances`` of them at a lane's
    entrance instead (``ENTRANCE_M`` from either end: in the headland before the first post, or
    just inside), where a robot that has just turned in stands; ``outside`` of them beside an outer
    vine line, outside the field (``negatives.BEYOND_LANES``), with the outer lane beyond that line
    as theirs: only where the lines do not hide it (``negatives.occludes``; in a leafy vineyard
    those places stay in the lanes, and ``collect-negatives`` covers its strips)."""
    from vinenav.learning.negatives import beyond_line, occludes

    beside = outside > 0 and not occludes(spec)
    out = []
    for _ in range(count):
        k = int(rng.integers(spec.lanes))
        x = rng.uniform(*ALONG) * spec.line_length_m
        if beside and rng.random() < outside:
            first = rng.random() < 0.5
            d = beyond_line(spec, rng)
            k, y = (0, field.line_y[0] - d) if first else (spec.lanes - 1, field.line_y[-1] + d)
            out.append((k, float(x), float(y)))
            continue
        if entrances > 0 and rng.random() < entrances:
            d = rng.uniform(*ENTRANCE_M)
            x = -d if rng.random() < 0.5 else spec.line_length_m + d
        y = field.lane_center_y(k) + rng.uniform(-off_centre, off_centre) * spec.lane_width_m
        out.append((k, float(x), float(y)))
    return out


def headings(rng: np.random.Generator, step_deg: float, across: bool = False) -> np.ndarray:
    """Yaw to the lines (rad) of one place: along the lane both ways, -25..+25 deg turned from it;
    ``across``: as many views turned 55..90 deg from the lane to either side, facing either way."""
    off = np.arange(-TURNED_DEG, TURNED_DEG + 1e-9, step_deg) + rng.uniform(-step_deg / 2, step_deg / 2)
    if across:
        lo, hi = ACROSS_DEG
        off = np.sign(off + 1e-9) * (lo + (np.abs(off) / TURNED_DEG) * (hi - lo))
    return np.radians(np.concatenate([off, 180.0 + off]))


def collect_vineyard(seed: int, out: Path, size: tuple[int, int], count: int, step_deg: float, say=print,
                     off_centre: float = OFF_CENTRE, sward: float = 0.0, entrances: float = 0.0,
                     mounts: float = 0.0, across: float = 0.0, outside: float = 0.0) -> dict:
    """The lane views of one random vineyard as a dataset in ``out``; returns its counts. ``across``:
    this share of the places looked at across the lines instead (``headings``), labelled alike."""
    from vinenav.geometry.camera_model import CameraModel
    from vinenav.learning.annotate import HeatmapRenderer, LabelParams, label_frame
    from vinenav.learning.negatives import robot_with_mount, spec_with_sward
    from vinenav.mapping.geo import wrap_angle
    from vinenav.recording.dataset import ShardWriter
    from vinenav.sim.core import SimOptions, Simulator

    spec, grassed = spec_with_sward(seed, sward)
    robot, other_mount = robot_with_mount(seed, mounts)
    rng = np.random.default_rng((seed, 7))
    w, h = size
    out.mkdir(parents=True, exist_ok=True)
    writer = ShardWriter(out, (w, h), (w // 2, h // 2))
    params = LabelParams()
    heat = HeatmapRenderer(w // 2, h // 2, params.sigma_for(w // 2), w, h)
    counts: Counter = Counter()
    sim = Simulator(spec, SimOptions(width=w, height=h, start_lane=0, start_x_m=1.0), robot=robot)
    n, intr, cam = 0, None, None
    try:
        lanes = lane_geometries(sim.field)
        where = places(spec, sim.field, count, rng, off_centre, entrances, outside)
        with open(out / "frames.jsonl", "w") as meta:
            for k, (lane, x, y) in enumerate(where):
                split = "val" if k == len(where) - 1 else "train"
                e, nn_ = (float(v) for v in sim.field.to_enu(x, y))
                crossing = across > 0 and bool(rng.random() < across)  # no draw without it: the same views as before
                for psi in headings(rng, step_deg, crossing):
                    sim.base.place(e, nn_, float(sim.field.yaw + psi))
                    (f,) = sim.frames(["front"])
                    if cam is None:
                        intr = f.intrinsics
                        cam = CameraModel.of(intr, sim.robot.cameras["front"])
                    st = sim.base.state
                    lab = label_frame(cam, lanes, np.array([st.e, st.n, st.z]), np.array([st.roll, st.pitch, st.yaw]),
                                      params, lane=lane)  # the place's lane: at an entrance the robot may stand outside it
                    shard, row = writer.append(f.rgb.array(), f.depth.array(), heat.render(lab.pieces))
                    meta.write(json.dumps({"i": n, "shard": shard, "row": row, "lane": f"L{lane + 1}", "split": split,
                                           "visible": lab.visible, "visible_px": round(lab.visible_px, 1),
                                           "x_m": round(x, 2), "y_m": round(y, 2),
                                           "yaw_to_lines_rad": round(float(wrap_angle(psi)), 4),
                                           "offset_m": round(lab.offset_m, 3), "heading_rad": round(lab.heading_rad, 5),
                                           "path_px": [np.round(p, 1).tolist() for p in lab.pieces]}) + "\n")
                    counts[(split, lab.visible)] += 1
                    n += 1
        say(f"  random:{seed} ({spec.canopy}, density {spec.canopy_density:.2f}): {n} views at {len(where)} places, "
            f"{sum(c for (_, v), c in counts.items() if v)} with the lane in view")
    finally:
        sim.close()
    _write_index(out, seed, sim, intr, (w, h), params, where, step_deg, n, counts, writer.close(),
                 {"off_centre": off_centre, "sward": grassed, "entrances": entrances, "other_mount": other_mount,
                  **({"across": across} if across else {}), **({"outside": outside} if outside else {})})
    return {s: sum(c for (sp, _), c in counts.items() if sp == s) for s in ("train", "val")}


def _write_index(out: Path, seed: int, sim, intr, size, params, where, step_deg, n, counts, shards,
                 drawn: dict) -> None:
    from vinenav.learning.negatives import sim_index

    index = sim_index(seed, sim, intr, size, params.sigma_for(size[0] // 2), "views along the lanes, labelled from the pose",
                      "lane views: the lane the robot stands in, labelled from the simulator's pose",
                      [{"lane": f"L{k + 1}", "x_m": round(x, 2), "y_m": round(y, 2)} for k, x, y in where], step_deg, n,
                      {f"{s}_{'visible' if v else 'out_of_view'}": c for (s, v), c in sorted(counts.items())}, shards)
    # how the views were drawn: the places' spread off the centre line (a share of the lane's
    # width), whether the floor was a sward, whether another robot's camera mount took the views
    index.update(drawn)
    (out / "dataset.json").write_text(json.dumps(index, indent=1) + "\n")


def collect_lane_views(out: str, count: int, first_seed: int, size: tuple[int, int] = (320, 240),
                       per_vineyard: int = 6, step_deg: float = 5.0, off_centre: float = OFF_CENTRE,
                       sward: float = 0.0, entrances: float = 0.0, mounts: float = 0.0, ray: str | None = None,
                       across: float = 0.0, outside: float = 0.0) -> int:
    from vinenav.learning.negatives import request_error

    err = request_error(count, first_seed, first_seed + count - 1, "--places", per_vineyard, step_deg, TURNED_DEG,
                        sward, mounts)
    if not err and not 0.0 <= off_centre <= MAX_OFF_CENTRE:
        err = f": --off-centre {off_centre:g} is not a share of the lane's width within 0..{MAX_OFF_CENTRE:g}"
    if not err and not 0.0 <= entrances <= 1.0:
        err = f": --entrances {entrances:g} is not a share of the places within 0..1"
    if not err and not 0.0 <= across <= 1.0:
        err = f": --across {across:g} is not a share of the places within 0..1"
    if not err and not 0.0 <= outside <= 1.0:
        err = f": --outside {outside:g} is not a share of the places within 0..1"
    if err:
        print(f"vinenav collect-lane-views{err}", file=sys.stderr)
        return 2
    from vinenav.learning.negatives import collect_each

    def one(seed: int, folder: Path, say) -> dict:
        return collect_vineyard(seed, folder, size, per_vineyard, step_deg, say=say, off_centre=off_centre, sward=sward,
                                entrances=entrances, mounts=mounts, across=across, outside=outside)

    return collect_each(Path(out), list(range(first_seed, first_seed + count)), one, "views along the lanes", ray)


# ---------------------------------------------------------------------------- the command line


def arguments_collect_lane_views(s: argparse.ArgumentParser) -> None:
    s.add_argument("-o", "--output", required=True, help="folder: each vineyard's dataset in OUT/random-<seed>/dataset")
    s.add_argument("--random", type=int, default=20, metavar="N", help="random training vineyards (default 20)")
    s.add_argument("--random-from", type=int, default=1, metavar="SEED", help="the first vineyard's seed")
    s.add_argument("--size", type=cliargs.size, default=(320, 240), help="camera WIDTHxHEIGHT (default 320x240)")
    s.add_argument("--places", type=int, default=6, help="places a vineyard (default 6; the last is validation)")
    s.add_argument("--step-deg", type=float, default=5.0, help="one frame every this many degrees, -25..+25 deg "
                   "from the lane both ways (default 5)")
    s.add_argument("--off-centre", type=float, default=OFF_CENTRE, metavar="SHARE",
                   help=f"up to this share of the lane's width off its centre line (default {OFF_CENTRE}; 0: on it)")
    s.add_argument("--sward", type=float, default=0.0, metavar="SHARE",
                   help="this share of the vineyards grassed over, lanes and strips alike (default 0)")
    s.add_argument("--entrances", type=float, default=0.0, metavar="SHARE",
                   help="this share of the places at a lane's entrance, 1.5 m inside to 2.5 m before its end, "
                        "where a turn in ends (default 0)")
    s.add_argument("--across", type=float, default=0.0, metavar="SHARE",
                   help="this share of the places looked at across the lines instead, turned 55-90 deg from the "
                        "lane (a vine line or the headland ahead: no lane in view; default 0)")
    s.add_argument("--outside", type=float, default=0.0, metavar="SHARE",
                   help="this share of the places outside an outer vine line, 0.4-1.0 lane widths beyond it, labelled "
                        "with the outer lane seen through it; only in vineyards whose lines do not hide that lane "
                        "(winter, budbreak, thin canopies; default 0)")
    mounts_argument(s)
    from vinenav.runtime.cluster import ray_argument

    ray_argument(s)


def run_collect_lane_views(args: argparse.Namespace) -> int:
    return collect_lane_views(args.output, args.random, args.random_from, args.size, args.places, args.step_deg,
                              args.off_centre, args.sward, args.entrances, args.mounts, args.ray, args.across,
                              args.outside)
