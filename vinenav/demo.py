"""``vinenav demo``: the main job, one command on a fresh install.

Builds the default vineyard (crt), launches ``compose/demo.yaml`` (simulator in lockstep, the
RTK waypoint navigator, a recorder) as local processes, drives every lane, then prints a summary
of the run from its recording (interventions, distance to the lane centre per lane) and writes
a trajectory plot. Perception and the camera-based planner take the RTK navigator's place as
they land.
"""

from __future__ import annotations

import asyncio
import math
import os
import sys
from pathlib import Path

import numpy as np

from .launcher.compose import ComposeError, load_compose
from .launcher.up import Launcher

SOURCE_ROOT = Path(__file__).resolve().parents[1]


def find_compose(name: str) -> Path:
    for base in (Path.cwd(), SOURCE_ROOT):
        p = base / "compose" / name
        if p.is_file():
            return p
    raise ComposeError(f"compose/{name} not found in {Path.cwd()} or {SOURCE_ROOT}")


def run_compose(name: str, env: dict[str, str], prog: str, what: str) -> int:
    """Launch ``compose/NAME`` with ``env`` as local processes until one exits (the way
    ``demo``, ``collect`` and ``navigate`` run their jobs); a broken compose file: 2, said."""
    os.environ.update(env)
    try:
        path = find_compose(name)
        compose = load_compose(path)
    except ComposeError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 2
    print(f"{prog}: {what}: {', '.join(compose.services)} from {path}", flush=True)
    return asyncio.run(Launcher(compose, path.parent, abort_on_exit=True).run())


def summarize(run: Path, spec_path: Path, png: Path | None = None) -> str:
    """Per-lane distance to the lane centre (while inside a lane) and interventions, from the
    recording's ``sim/truth`` and ``sim/event``."""
    from .schemas import SIM_EVENT, SIM_TRUTH, decode
    from .services.recorder.mcapio import read_messages
    from .services.sim.field import Field
    from .services.sim.spec import load_spec

    field = Field(load_spec(spec_path))
    spec = field.spec
    pts, events = [], []
    for m in read_messages(run):
        if m.key == SIM_TRUTH.key():
            t = decode(m.key, m.payload)
            pts.append((t.stamp_ns, t.x_m, t.y_m))
        elif m.key == SIM_EVENT.key():
            events.append(decode(m.key, m.payload))
    if not pts:
        return "no sim/truth in the recording"
    arr = np.array(pts, dtype=np.float64)
    fx, fy = field.to_field(arr[:, 1], arr[:, 2])
    lane = field.lane_at(fx, fy, margin_m=2.0)  # tracking: inside a lane, away from its ends
    inside = lane >= 0
    lines = [f"{'lane':<6} {'samples':>7} {'mean |offset| m':>16} {'max |offset| m':>15}"]
    for k in range(spec.lanes):
        sel = inside & (lane == k)
        if sel.any():
            off = np.abs(fy[sel] - field.lane_center_y(k))
            lines.append(f"L{k + 1:<5} {int(sel.sum()):>7} {off.mean():>16.3f} {off.max():>15.3f}")
    all_off = np.abs(fy[inside] - np.array([field.lane_center_y(int(k)) for k in lane[inside]])) if inside.any() else np.array([0.0])
    lines.append(f"{'all':<6} {int(inside.sum()):>7} {all_off.mean():>16.3f} {all_off.max():>15.3f}")
    lines.append(f"sim time {(arr[-1, 0] - arr[0, 0]) / 1e9:.0f} s, interventions: {len(events)}")
    for e in events:
        lines.append(f"  t={e.stamp_ns / 1e9:.1f} s  {e.detail}")
    if png is not None:
        _plot(field, arr[:, 1], arr[:, 2], [(e.x_m, e.y_m) for e in events], png)
        lines.append(f"trajectory plot: {png}")
    return "\n".join(lines)


def _plot(field, e, n, marks, png: Path, px_per_m: float = 6.0) -> None:
    import cv2

    x0, x1, y0, y1 = field.extent
    corners = np.array([field.to_enu(x, y) for x in (x0, x1) for y in (y0, y1)], dtype=float).reshape(-1, 2)
    lo, hi = corners.min(axis=0) - 2, corners.max(axis=0) + 2
    w, h = (int(math.ceil(v)) for v in (hi - lo) * px_per_m)
    img = np.full((h, w, 3), 245, np.uint8)

    def px(ee, nn):
        return np.stack([(np.asarray(ee) - lo[0]) * px_per_m, (hi[1] - np.asarray(nn)) * px_per_m], -1).astype(np.int32)

    for y in field.line_y:
        a, b = field.to_enu(0.0, y), field.to_enu(field.spec.line_length_m, y)
        cv2.line(img, tuple(px(*a)), tuple(px(*b)), (60, 120, 60), 2)
    for k in range(field.spec.lanes):
        s, t = field.lane_ends(k)
        cv2.line(img, tuple(px(*s)), tuple(px(*t)), (200, 200, 200), 1)
    cv2.polylines(img, [px(e, n).reshape(-1, 1, 2)], False, (200, 60, 20), 1, cv2.LINE_AA)
    for me, mn in marks:
        cv2.circle(img, tuple(px(me, mn)), 6, (0, 0, 255), 2)
    cv2.imwrite(str(png), img)


def demo(out_dir: str = "runs/demo", vineyard: str = "crt", lanes: str = "all") -> int:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    run = out / "run.mcap"
    if run.exists():
        run.unlink()
    code = run_compose("demo.yaml", {"DEMO_OUT": str(out), "VINEYARD": vineyard, "DEMO_LANES": lanes},
                       "vinenav demo", f"vineyard {vineyard}, lanes {lanes}")
    if not run.is_file():
        print(f"vinenav demo: no recording was written ({run})", file=sys.stderr)
        return code or 1
    print()
    print(summarize(run, out / "vineyard" / "spec.yaml", out / "trajectory.png"))
    print(f"\nrecording: {run.resolve()}   (vinenav info {run}; vinenav replay {run})")
    print(f"vineyard:  {(out / 'vineyard').resolve()}", flush=True)
    return code
