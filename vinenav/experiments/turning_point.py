"""``vinenav evaluate-turning-point``: where the turn-side camera's depth "rises", measured
offline against the true line ends.

For each vineyard, each of its first lanes, both ends and both side cameras (a *view*), the robot
is placed on the lane's centre line every ``step_m`` from ``before_m`` before the line's end post
to ``after_m`` past it, facing out of the lane, and the side camera's frame is rendered as the
simulator publishes it (its D435 depth: noise, edge holes, sunlit dropouts). The rise is
``DepthRise`` with the planner's thresholds (``NavParams``), over ``views`` views in a row and
at least ``rise_open_m`` of the line: once with the near share alone (the turning point before
the structure share) and once with both. A
rise before the end post turns the robot into the vine line; one far past it wastes headland.

Views that look at an outer line of the field (the first or last line) are counted apart: no
turn faces them (the turn side looks at the next lane), and beyond an outer line no line stands.

Prints a table per vineyard and a summary (``--json``: one JSON line), and with ``-o`` writes
``turning_point.json`` and ``turning_point.png`` (where each rule's rise came, per view).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from vinenav import cliargs

EARLY_M = -0.3  # a rise this far before the end post (or more) is early: the turn goes into the line
LATE_M = 2.5  # past this (or no rise at all within after_m) it is late


@dataclass
class View:
    vineyard: str
    lane: int  # 0-based
    end: str  # "end" (driven forward) | "start" (driven back)
    camera: str
    outer: bool  # the camera looks at an outer line of the field
    near_only: float | None = None  # where the rise came, metres past the end post (None: not within after_m)
    with_structure: float | None = None


@dataclass
class Summary:
    views: int = 0
    outer_views: int = 0
    early: dict = field(default_factory=dict)  # rule -> count of inner views rising early
    late: dict = field(default_factory=dict)
    median_m: dict = field(default_factory=dict)
    max_m: dict = field(default_factory=dict)
    outer_early: dict = field(default_factory=dict)


RULES = ("near_only", "with_structure")


def _views_of(spec, lanes: int) -> list[tuple[int, bool, str, bool]]:
    """(lane, forward, camera, outer) for the first ``lanes`` lanes: a lane k lies between lines k
    and k + 1; facing +x the left camera looks at line k + 1."""
    out = []
    for lane in range(min(lanes, spec.lanes)):
        for forward in (True, False):
            for cam in ("left", "right"):
                line = lane + 1 if (cam == "left") == forward else lane
                out.append((lane, forward, cam, line in (0, spec.lanes)))
    return out


def measure(vineyard: str, lanes: int = 3, size: tuple[int, int] = (320, 240), step_m: float = 0.1,
            before_m: float = 14.0, after_m: float = 3.0, views: int = 3) -> list[View]:
    from vinenav.autonomy.navigator import NavParams
    from vinenav.geometry.camera_model import CameraModel
    from vinenav.geometry.depth import (
        DepthRise,
        side_near_fraction,
        side_structure_fraction,
    )
    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.spec import load_spec

    spec = load_spec(vineyard)
    p = NavParams()
    sim = Simulator(spec, SimOptions(width=size[0], height=size[1]))
    f, out = sim.field, []
    try:
        for lane, forward, cam, outer in _views_of(spec, lanes):
            rises = {r: DepthRise(p.rise_open_below, views, p.rise_structure_below, p.rise_open_m) for r in RULES}
            v = View(spec.name, lane, "end" if forward else "start", cam, outer)
            cm = None
            for d in np.arange(-before_m, after_m + 1e-9, step_m):
                x = spec.line_length_m + d if forward else -d
                e, n = f.to_enu(float(x), f.lane_center_y(lane))
                sim.base.place(float(e), float(n), f.yaw + (0.0 if forward else math.pi))
                (fr,) = sim.frames([cam])
                cm = cm or CameraModel.of(fr.intrinsics, sim.robot.cameras[cam])
                depth = fr.depth.array()
                near, st = side_near_fraction(depth), side_structure_fraction(depth, cm)
                for rule, rise in rises.items():
                    if getattr(v, rule) is None and rise(near, st if rule == "with_structure" else None, float(d)):
                        setattr(v, rule, round(float(d), 2))
            out.append(v)
    finally:
        sim.close()
    return out


def _early(x: float | None) -> bool:
    return x is not None and x <= EARLY_M


def summarize(views: list[View]) -> Summary:
    s = Summary(views=len(views), outer_views=sum(v.outer for v in views))
    for rule in RULES:
        inner = [getattr(v, rule) for v in views if not v.outer]
        got = [x for x in inner if x is not None]
        s.early[rule] = sum(_early(x) for x in got)
        s.late[rule] = sum(x is None or x > LATE_M for x in inner)
        s.median_m[rule] = round(float(np.median(got)), 2) if got else None
        s.max_m[rule] = round(float(max(got)), 2) if got else None
        s.outer_early[rule] = sum(1 for v in views if v.outer and _early(getattr(v, rule)))
    return s


def _plot(views: list[View], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    for k, rule in enumerate(RULES):
        xs = [getattr(v, rule) for v in views if not v.outer]
        xs = [x if x is not None else 3.5 for x in xs]
        ax.hist(xs, bins=np.arange(-14.5, 4.0, 0.25), alpha=0.6, label=rule.replace("_", " "))
    ax.axvline(0, color="k", lw=1)
    ax.set_xlabel("where the depth rose, m past the end post (3.5: not within the views)")
    ax.set_ylabel("views facing a next line")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def arguments_evaluate_turning_point(s: argparse.ArgumentParser) -> None:
    s.add_argument("vineyards", nargs="+", help="presets, spec files or random:N (random:A-B for a range)")
    s.add_argument("--lanes", type=int, default=3, help="the first N lanes of each (default 3)")
    s.add_argument("--size", type=cliargs.size, default=(320, 240), help="camera WIDTHxHEIGHT (default 320x240)")
    s.add_argument("--step", type=float, default=0.1, help="metres between views (default 0.1)")
    s.add_argument("--views", type=int, default=3, help="open views in a row for the rise (default 3)")
    s.add_argument("-o", "--output", help="folder for turning_point.json and turning_point.png")
    s.add_argument("--json", action="store_true", help="print the summary as one JSON line last")


def expand(names: list[str]) -> list[str]:
    out = []
    for n in names:
        if n.startswith("random:") and "-" in n[7:]:
            a, b = (int(v) for v in n[7:].split("-"))
            out += [f"random:{k}" for k in range(a, b + 1)]
        else:
            out.append(n)
    return out


def run_evaluate_turning_point(args: argparse.Namespace) -> int:
    from vinenav.sim.spec import SpecError

    views: list[View] = []
    names = expand(args.vineyards)
    for k, name in enumerate(names):
        try:
            got = measure(name, args.lanes, args.size, args.step, views=args.views)
        except (SpecError, ValueError) as e:
            print(f"vinenav evaluate-turning-point: {name}: {e}", file=sys.stderr)
            return 2
        views += got
        inner = [v for v in got if not v.outer]
        row = "  ".join(f"{r.replace('_', ' ')}: early {sum(1 for v in inner if _early(getattr(v, r)))}" for r in RULES)
        print(f"[{k + 1}/{len(names)}] {name}: {len(got)} views ({len(got) - len(inner)} on an outer line); {row}",
              flush=True)
    s = summarize(views)
    print(f"{s.views} views ({s.outer_views} on an outer line, counted apart)")
    for rule in RULES:
        print(f"  {rule.replace('_', ' '):15s} early (<= {EARLY_M:g} m) {s.early[rule]}, late (> {LATE_M:g} m or none) "
              f"{s.late[rule]}, median {s.median_m[rule]} m, max {s.max_m[rule]} m; outer lines early "
              f"{s.outer_early[rule]}")
    if args.output:
        out = Path(args.output)
        out.mkdir(parents=True, exist_ok=True)
        (out / "turning_point.json").write_text(json.dumps({"summary": asdict(s), "views": [asdict(v) for v in views]}))
        _plot(views, out / "turning_point.png")
        print(f"wrote {out / 'turning_point.json'} and {out / 'turning_point.png'}")
    if args.json:
        print(json.dumps(asdict(s)))
    return 0
