"""``vinenav evaluate``: trajectory analysis as the field papers do it, from recordings alone.

It reads only what a real robot's recording has too: ``gps/rtk`` (the RTK GNSS-INS solution),
the field map, and intervention events. So the same command measures a simulated trial and a
field trial.

- ``gps/rtk`` is downsampled to 1 Hz (the first fix of every second).
- **Positional deviation**: the signed distance from the lane's centre line (the field map's
  lane path), positive to the left of the driving direction.
- **Heading deviation**: the GPS-derived heading minus the lane direction, positive
  counter-clockwise. The heading of a 1 Hz sample is the direction from the previous to the
  next sample (a central difference). Where the robot moved less than ``min_move_m`` in those
  two seconds (standing, turning in place) the sample has no heading and counts for position
  only. Which way the robot drives a lane comes from the INS azimuth.
- **Split**: a sample belongs to the lane whose strip holds it (``trajectory.split``). Within
  12 m of the end the robot came in by it is *entering*, within 12 m of the end it leaves by it
  is *exiting*, else *tracking*. Headland samples belong to no part.
- **Interventions**: ``sim/event`` of kind ``intervention`` (the simulator's safety driver), and
  on the robot an ``estop`` engaged by a person (``source`` ``operator``, ``joystick`` or
  ``intervention``): one per engagement.

Per trial: mean +- std of the absolute deviation and the signed maximum, per part. Printed in
the layout of the paper's Tables 2 and 3, and written as JSON
(``{"trials": [{"name", "interventions", "position_m": {part: {mean, std, max}}, "heading_deg": ...}]}``).
``--plot`` draws the lanes, every trajectory and the point of maximum tracking deviation of each
(the paper's Fig. 4).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vinenav.geometry.trajectory import PARTS, deviation_table, downsample_1hz, split
from vinenav.hardware.robot import robot_lever
from vinenav.mapping.fieldmap import FieldMap, FieldMapError, load_field_map

HUMAN_SOURCES = ("operator", "joystick", "intervention")


class EvaluateError(ValueError):
    pass


@dataclass
class Run:
    """What a recording says about a trial: the RTK track and the interventions."""

    name: str
    recording: str
    t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lat: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lon: np.ndarray = field(default_factory=lambda: np.zeros(0))
    azimuth_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    height_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    roll_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pitch_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    interventions: list = field(default_factory=list)  # (t_s, lat, lon or None, detail, e, n or None)
    reference: bool = False


def read_run(path: str | Path, name: str | None = None) -> Run:
    """The ``gps/rtk`` track, ``sim/event`` interventions and operator ``estop``s of a recording."""
    from schemas import ESTOP, RTK, SIM_EVENT, decode
    from schemas.codec import DecodeError
    from vinenav.recording.mcapio import Recording, read_messages

    path = Path(path)
    if not path.is_file():
        raise EvaluateError(f"{path}: no such recording")
    rec = Recording(path)
    t, lat, lon, az, h, roll, pitch, ivs = [], [], [], [], [], [], [], []
    engaged: dict[str, bool] = {}
    keys = (RTK.key(), SIM_EVENT.key(), ESTOP.key())
    try:
        for m in read_messages(path, rec):
            if m.key not in keys:
                continue
            try:
                msg = decode(m.key, m.payload)
            except DecodeError:
                continue  # a malformed message: the rest of the trial still counts
            if m.key == keys[0]:
                if msg.valid:
                    t.append(msg.stamp_ns / 1e9)
                    lat.append(msg.lat_deg)
                    lon.append(msg.lon_deg)
                    az.append(msg.azimuth_deg)
                    h.append(msg.height_m)
                    roll.append(msg.roll_deg)
                    pitch.append(msg.pitch_deg)
            elif m.key == keys[1]:
                if msg.kind == "intervention":
                    ivs.append((msg.stamp_ns / 1e9, None, None, msg.detail, msg.x_m, msg.y_m))
            else:
                src = msg.source.lower()
                if any(s in src for s in HUMAN_SOURCES):
                    if msg.engaged and not engaged.get(src):
                        at = (lat[-1], lon[-1]) if lat else (None, None)
                        ivs.append((msg.stamp_ns / 1e9, *at, f"e-stop by {msg.source}: {msg.reason}", None, None))
                    engaged[src] = msg.engaged
    except Exception as e:  # not an MCAP file at all
        raise EvaluateError(f"{path}: cannot be read as a recording: {e}") from None
    if not t:
        raise EvaluateError(f"{path}: no valid gps/rtk fixes: the evaluation needs the RTK track")
    if name is None:
        name = path.parent.name if path.name == "run.mcap" else path.stem
    return Run(name, str(path), *(np.asarray(x, dtype=np.float64) for x in (t, lat, lon, az, h, roll, pitch)),
               interventions=ivs)


@dataclass
class Track:
    """A run's 1 Hz samples in the field map's ENU frame, split by part."""

    t_s: np.ndarray
    e: np.ndarray
    n: np.ndarray
    heading_rad: np.ndarray  # GPS-derived (ENU yaw, counter-clockwise from east); NaN where it stood
    parts: object  # trajectory.Split


def gps_heading(e: np.ndarray, n: np.ndarray, min_move_m: float = 0.2) -> np.ndarray:
    """Heading of each sample from its neighbours (central difference, one-sided at the ends);
    NaN where the robot moved less than ``min_move_m`` between them."""
    m = len(e)
    out = np.full(m, np.nan)
    if m < 2:
        return out
    i0 = np.clip(np.arange(m) - 1, 0, m - 1)
    i1 = np.clip(np.arange(m) + 1, 0, m - 1)
    de, dn = e[i1] - e[i0], n[i1] - n[i0]
    moved = np.hypot(de, dn) >= min_move_m
    out[moved] = np.arctan2(dn[moved], de[moved])
    return out


def track_of(run: Run, fm: FieldMap, radius_m: float = 12.0, min_move_m: float = 0.2,
             lever_m: np.ndarray | None = None) -> Track:
    """``lever_m``: the INS output point in base_link (the robot description's ``ins``): each fix
    is moved to base_link's origin with its attitude. On a 10 deg cross slope an INS 0.75 m up
    reports a point 0.13 m downhill of the wheels' track. None: the fixes as reported."""
    from vinenav.geometry.frames import base_from_ins, rpy_matrix

    i = downsample_1hz(run.t_s)
    e, n, u = fm.enu.to_enu(run.lat[i], run.lon[i], run.height_m[i])
    ins_yaw = np.radians(90.0 - run.azimuth_deg[i])  # azimuth: clockwise from north
    p = np.stack([np.asarray(e, dtype=np.float64), np.asarray(n, dtype=np.float64), np.asarray(u, dtype=np.float64)], -1)
    if lever_m is not None and len(p):
        p = base_from_ins(p, rpy_matrix(np.radians(run.roll_deg[i]), np.radians(run.pitch_deg[i]), ins_yaw), lever_m)
    e, n = p[:, 0], p[:, 1]
    head = gps_heading(e, n, min_move_m)
    s = split(fm, e, n, head, radius_m, direction_yaw=ins_yaw)
    return Track(run.t_s[i], e, n, head, s)


def evaluate_run(run: Run, fm: FieldMap, radius_m: float = 12.0, lever_m: np.ndarray | None = None) -> dict:
    tr = track_of(run, fm, radius_m, lever_m=lever_m)
    table = deviation_table(tr.parts)
    where = []
    for t, la, lo, what, x, y in run.interventions:
        if x is None and la is not None:
            x, y, _ = fm.enu.to_enu(la, lo)
        where.append({"t_s": round(t, 1), "e_m": None if x is None else round(float(x), 2),
                      "n_m": None if y is None else round(float(y), 2), "what": what})
    sel = tr.parts.part == "tracking"
    worst = None
    if sel.any():
        k = int(np.flatnonzero(sel)[np.argmax(np.abs(tr.parts.position_m[sel]))])
        worst = {"t_s": round(float(tr.t_s[k] - run.t_s[0]), 1), "e_m": round(float(tr.e[k]), 2),
                 "n_m": round(float(tr.n[k]), 2), "lane": tr.parts.lane[k],
                 "position_m": round(float(tr.parts.position_m[k]), 3)}
    return {"name": run.name, "reference": run.reference, "recording": run.recording,
            "interventions": len(run.interventions), "where": where, **table,
            "max_tracking_deviation_at": worst, "samples_1hz": int(len(tr.t_s)),
            "duration_s": round(float(run.t_s[-1] - run.t_s[0]), 1)}


# ------------------------------------------------------------------------------ the table


def _cell(s: dict) -> str:
    if s["mean"] is None:
        return "-"
    return f"{s['mean']:.2f} ± {s['std']:.2f}, {s['max']:.2f}"


def format_table(trials: list[dict], title: str = "") -> str:
    """The paper's Table 2/3 layout: per trial the interventions, then position and heading
    deviation (mean ± std, signed max) while row tracking, exiting and entering."""
    names = ["", *[t["name"] for t in trials]]
    w0 = max(len(x) for x in names) + 2
    cols = ["Row tracking", "Exiting", "Entering"]
    cells = [[_cell(t["position_m"][p]) for p in PARTS] + [_cell(t["heading_deg"][p]) for p in PARTS] for t in trials]
    widths = [max([len(c)] + [len(r[j]) for r in cells]) + 2 for j, c in enumerate(cols * 2)]
    pos_w, head_w = sum(widths[:3]), sum(widths[3:])
    lines = [title] if title else []
    lines.append(f"{'':<{w0}}{'':>6}  {'Positional deviation (mean ± std, max) (m)':<{pos_w}}"
                 f"{'Heading deviation (mean ± std, max) (deg)':<{head_w}}")
    lines.append(f"{'':<{w0}}{'#Int.':>6}  " + "".join(f"{c:<{w}}" for c, w in zip(cols * 2, widths)))
    for t, row in zip(trials, cells):
        lines.append(f"{t['name']:<{w0}}{t['interventions']:>6}  " + "".join(f"{c:<{w}}" for c, w in zip(row, widths)))
    lines += [f"  - {t['name']}: {why}" for t in trials for why in not_measured(t)]
    return "\n".join(lines)


WHY_NO_SAMPLES = {
    "tracking": "no 1 Hz sample in a lane farther than 12 m from both its ends",
    "exiting": "no sample within 12 m of the end of a lane being left",
    "entering": "no sample within 12 m of the start of a lane being entered",
}


def not_measured(t: dict) -> list[str]:
    """What a trial's table row could not measure, and why ("-" cells)."""
    out = []
    if t.get("error"):
        out.append(f"not evaluated: {t['error']}")
    for part, col in zip(PARTS, ("Row tracking", "Exiting", "Entering")):
        p, h = t["position_m"][part], t["heading_deg"][part]
        if p["mean"] is None:
            out.append(f"{col} not measured: {WHY_NO_SAMPLES.get(part, 'no samples')}")
        elif h["mean"] is None:
            out.append(f"{col} heading not measured: the robot stood still there (no heading from the track)")
    return out


# ------------------------------------------------------------------------------ the plot


def plot(fm: FieldMap, tracks: list[tuple[str, Track, dict]], png: str | Path, radius_m: float = 12.0) -> None:
    """Lanes, trajectories, each trial's maximum tracking deviation and its interventions."""
    plot_fields([(fm, tracks)], png, radius_m)


def plot_fields(groups: list[tuple[FieldMap, list[tuple[str, Track, dict]]]], png: str | Path,
                radius_m: float = 12.0) -> None:
    """One panel per field map (trials of several vineyards side by side)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spans = []
    for fm, _ in groups:
        pts = np.array([p for ln in fm.lanes for p in (ln.start, ln.end)])
        spans.append(np.ptp(pts, axis=0) + 2 * radius_m)
    if len(groups) == 1:
        w_in = 11.0
        h_in = float(np.clip(w_in * spans[0][1] / max(spans[0][0], 1e-6), 3.5, 11.0)) + 1.2
    else:
        w_in, h_in = 5.5 * len(groups), 7.0
    fig, axes = plt.subplots(1, len(groups), figsize=(w_in, h_in), dpi=110, squeeze=False)
    colours = plt.cm.tab10.colors
    k = 0
    for ax, (fm, tracks) in zip(axes[0], groups):
        for ln in fm.lanes:
            ax.plot([ln.start[0], ln.end[0]], [ln.start[1], ln.end[1]], color="0.6", lw=1, ls="--", zorder=1)
            ax.annotate(ln.id, ln.start, fontsize=7, color="0.4", ha="right", va="center")
            for p in (ln.start, ln.end):
                ax.add_patch(plt.Circle(p, radius_m, color="0.85", fill=False, lw=0.6, zorder=0))
        for name, tr, res in tracks:
            c = "k" if res.get("reference") else colours[k % len(colours)]
            k += 1
            ax.plot(tr.e, tr.n, color=c, lw=1.2, label=f"{name} ({res['interventions']} int.)", zorder=2)
            w = res.get("max_tracking_deviation_at")
            if w:
                ax.plot(w["e_m"], w["n_m"], "o", ms=12, mfc="none", mec=c, mew=2, zorder=3)
                ax.annotate(f"{w['position_m']:+.2f} m", (w["e_m"], w["n_m"]), xytext=(8, 8),
                            textcoords="offset points", fontsize=7, color=c)
            for iv in res["where"]:
                if iv["e_m"] is not None:
                    ax.plot(iv["e_m"], iv["n_m"], "x", ms=10, mew=2.5, color="red", zorder=4)
        ax.set_aspect("equal")
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
    fig.suptitle("trajectories (1 Hz RTK); circles: maximum deviation while row tracking; x: interventions",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(png)
    plt.close(fig)


# ------------------------------------------------------------------------------ the command


def field_for(recording: Path, given: str | None) -> FieldMap:
    if given:
        return load_field_map(given)
    for cand in (recording.parent / "vineyard" / "field.geojson", recording.parent / "field.geojson"):
        if cand.is_file():
            return load_field_map(cand)
    raise EvaluateError(f"{recording}: no field map beside it (vineyard/field.geojson): give --field FIELD.geojson")


def evaluate(recordings: list[str], field_map: str | None = None, reference: str | None = None,
             json_out: str | None = None, plot_out: str | None = None, radius_m: float = 12.0,
             title: str = "", robot: str | None = None, at_ins: bool = False, quiet: bool = False) -> tuple[int, dict]:
    """Evaluate every recording (``[LABEL=]FILE.mcap``), the reference (RTK) trial last.
    Positions are of base_link (from the robot description's INS lever arm) unless ``at_ins``."""
    lever = None if at_ins else robot_lever(robot)
    items = [(r, False) for r in recordings] + ([(reference, True)] if reference else [])
    results, groups = [], {}
    for k, (arg, ref) in enumerate(items):
        label, _, path = arg.rpartition("=") if "=" in arg and not Path(arg).exists() else (None, "", arg)
        run = read_run(path, label or ("RTK-GPS" if ref else None))
        run.reference = ref
        fm = field_for(Path(path), field_map)
        res = evaluate_run(run, fm, radius_m, lever)
        results.append(res)
        key = json.dumps([[list(map(float, ln.start)), list(map(float, ln.end))] for ln in fm.lanes]
                         + [fm.enu.lat_deg, fm.enu.lon_deg])
        groups.setdefault(key, (fm, []))[1].append((run.name, track_of(run, fm, radius_m, lever_m=lever), res))
    report = {"radius_m": radius_m, "position_of": "gps/rtk as reported" if at_ins else "base_link", "trials": results}
    say = (lambda *a: None) if quiet else print
    say(format_table(results, title))
    for r in results:
        for w in r["where"]:
            at = "" if w["e_m"] is None else f" at e={w['e_m']:.1f} n={w['n_m']:.1f}"
            say(f"  {r['name']}: intervention t={w['t_s']:.1f} s{at}: {w['what']}")
    if json_out:
        Path(json_out).parent.mkdir(parents=True, exist_ok=True)
        Path(json_out).write_text(json.dumps(report, indent=1))
        say(f"evaluation JSON: {json_out}")
    if plot_out:
        Path(plot_out).parent.mkdir(parents=True, exist_ok=True)
        plot_fields(list(groups.values()), plot_out, radius_m)
        say(f"trajectory plot: {plot_out}")
    return 0, report


def main(args) -> int:
    try:
        code, _ = evaluate(args.recordings, args.field, args.reference, args.json, args.plot, args.radius, args.title,
                           args.robot, args.at_ins)
        return code
    except (EvaluateError, FieldMapError) as e:
        print(f"vinenav evaluate: {e}", file=sys.stderr)
        return 2


# ---------------------------------------------------------------------------- the command line


def arguments_evaluate(s: argparse.ArgumentParser) -> None:
    s.add_argument("recordings", nargs="+", metavar="RUN.mcap", help="trial recordings; LABEL=RUN.mcap names a row")
    s.add_argument("--field", help="FIELD.geojson (default: vineyard/field.geojson beside each recording)")
    s.add_argument("--reference", metavar="RTK.mcap", help="the RTK reference trial, a row of its own (RTK-GPS)")
    s.add_argument("--json", metavar="OUT.json", help="write the evaluation as JSON")
    s.add_argument("--plot", metavar="OUT.png", help="trajectories, maximum deviations and interventions")
    s.add_argument("--radius", type=float, default=12.0, help="lane-end circles (m) that split exiting/entering (default 12)")
    s.add_argument("--title", default="", help="a line printed above the table")
    s.add_argument("--robot", help="robot description YAML, for the INS lever arm (default: the packaged Husky)")
    s.add_argument("--at-ins", action="store_true", help="measure the gps/rtk point as reported, not base_link")


def run_evaluate(args: argparse.Namespace) -> int:
    return main(args)
