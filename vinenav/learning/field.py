"""``vinenav field``: field maps made on site. ``survey`` reads the ``gps/rtk`` fixes of an RTK
drive's recordings (the RTK fixed ones, moved from the INS output point to base_link with the
robot's lever) and finds its lanes (``vinenav/mapping/survey.py``); ``from-points`` takes the
vine lines' ends measured by hand; ``show`` draws a map with the drives over it; ``check``
checks a map. The geometry of a survey is the mapping library's; reading the recordings is here.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from vinenav.mapping.fieldmap import FieldMapError, parse_field_map
from vinenav.mapping.geo import EnuFrame, heading_to_yaw
from vinenav.mapping.survey import (
    RTK_FIXED,
    FieldSurveyError,
    Survey,
    SurveyParams,
    accuracy,
    check,
    from_points,
    read_points,
    survey_track,
)


def read_rtk_track(paths: list[str | Path], lever_m: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, EnuFrame,
                                                                                  dict]:
    """(t_s, en (N, 2), ENU frame, counts) of the RTK fixed fixes of recordings, at base_link."""
    from schemas import RTK, decode
    from schemas.codec import DecodeError
    from vinenav.geometry.frames import base_from_ins, rpy_matrix
    from vinenav.recording.mcapio import Recording, read_messages

    rows, types = [], {}
    counts = {"fixes": 0, "rtk_fixed": 0, "not_valid": 0, "not_fixed": 0, "malformed": 0}
    for path in paths:
        path = Path(path)
        if not path.is_file():
            raise FieldSurveyError(f"{path}: no such recording")
        for m in read_messages(path, Recording(path)):
            if m.key != RTK.key():
                continue
            try:
                f = decode(m.key, m.payload)
            except DecodeError:
                counts["malformed"] += 1
                continue
            counts["fixes"] += 1
            types[f.pos_type or "?"] = types.get(f.pos_type or "?", 0) + 1
            if not f.valid:
                counts["not_valid"] += 1
            elif f.pos_type not in RTK_FIXED:
                counts["not_fixed"] += 1
            else:
                counts["rtk_fixed"] += 1
                rows.append((f.stamp_ns / 1e9, f.lat_deg, f.lon_deg, f.height_m, f.roll_deg, f.pitch_deg,
                             f.azimuth_deg))
    counts["types"] = types
    if not rows:
        what = ", ".join(f"{k} {v}" for k, v in types.items()) or "no gps/rtk at all"
        raise FieldSurveyError(f"{', '.join(str(p) for p in paths)}: no RTK fixed solution to survey with "
                               f"(gps/rtk solution types: {what}); a field map needs RTK fixed "
                               f"({', '.join(sorted(RTK_FIXED))})")
    a = np.array(sorted(rows))
    enu = EnuFrame(float(a[0, 1]), float(a[0, 2]), float(a[0, 3]))
    e, n, u = enu.to_enu(a[:, 1], a[:, 2], a[:, 3])
    p = np.stack([np.asarray(e), np.asarray(n), np.asarray(u)], -1)
    if lever_m is not None:
        R = rpy_matrix(np.radians(a[:, 4]), np.radians(a[:, 5]), [heading_to_yaw(z) for z in a[:, 6]])
        p = base_from_ins(p, R, lever_m)
    return a[:, 0], p[:, :2], enu, counts


def survey(paths: list[str | Path], lever_m: np.ndarray | None, prm: SurveyParams | None = None) -> Survey:
    """The survey of the RTK drive recorded in ``paths`` (``lever_m``: the INS in base_link)."""
    return survey_track(*read_rtk_track(paths, lever_m), prm,
                        source="vinenav field survey " + " ".join(str(p) for p in paths))


# ------------------------------------------------------------------------------ the commands


def show(field_path: str | Path, runs: list[str | Path], out: str | Path, lever_m: np.ndarray | None = None,
         title: str = "") -> Path:
    """The map (lanes with their names, vine lines) and recorded ``gps/rtk`` trajectories over it, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    field_path = Path(field_path)
    doc = json.loads(field_path.read_text())
    fm = parse_field_map(doc, str(field_path))
    pts = np.array([p for ln in fm.lanes for p in (ln.start, ln.end)])
    dx, dy = np.ptp(pts[:, 0]) + 10, np.ptp(pts[:, 1]) + 10
    w = 11.0
    fig, ax = plt.subplots(figsize=(w, float(np.clip(w * dy / dx, 3.5, 11.0)) + 1.2), dpi=110)
    for f in doc.get("features", []):
        pr = f.get("properties") or {}
        if pr.get("kind") == "vine_line":
            c = [fm.enu.to_enu(p[1], p[0])[:2] for p in f["geometry"]["coordinates"]]
            ax.plot([p[0] for p in c], [p[1] for p in c], color="#2e7d32", lw=3, alpha=0.6, solid_capstyle="round")
    for ln in fm.lanes:
        ax.plot([ln.start[0], ln.end[0]], [ln.start[1], ln.end[1]], color="#8d6e63", lw=1.2, ls="--")
        ax.annotate("", xy=ln.end, xytext=ln.end - ln.direction * 4, arrowprops=dict(arrowstyle="->", color="#8d6e63"))
        ax.text(*(ln.start - ln.direction * 3), ln.id, ha="center", va="center", fontsize=9, weight="bold")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, run in enumerate(runs):
        t, en, enu, _ = read_rtk_track([run], lever_m)
        lat, lon, _ = enu.to_geodetic(en[:, 0], en[:, 1], np.zeros(len(en)))
        e, n, _ = fm.enu.to_enu(lat, lon)
        ax.plot(e, n, lw=0.8, color=colours[k % len(colours)], label=Path(run).name)
    if runs:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.25), ncol=min(4, len(runs)), fontsize=8,
                  frameon=False)
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(title or f"{field_path.name}: {len(fm.lanes)} lanes")
    ax.grid(alpha=0.3)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight")
    plt.close(fig)
    return out


def _lever(robot: str | None, no_lever: bool) -> np.ndarray | None:
    if no_lever:
        return None
    from vinenav.hardware.robot import robot_lever

    return robot_lever(robot)


def _write(s: Survey, out: str | Path) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(s.geojson(), indent=1) + "\n")
    return out


def _say_lanes(s: Survey) -> None:
    for ln in s.lanes:
        w = "-" if ln.width_m is None else f"{ln.width_m:.2f} m"
        extra = f", passes {', '.join(str(p + 1) for p in ln.passes)}, weave rms {ln.rms_m:.2f} m" if ln.passes else ""
        print(f"  {ln.id}: {np.linalg.norm(ln.end - ln.start):6.1f} m, width {w}{extra}")
    for r in s.refused:
        print(f"  not used: {r}")


def _report(s: Survey, out: str | Path, head: str) -> list[str]:
    """Write the map, say its lanes, what was not used and what the check finds; the errors."""
    path = _write(s, out)
    print(head)
    _say_lanes(s)
    errors, warnings = check(s.geojson())
    for w in warnings:
        print(f"  warning: {w}")
    for e in errors:
        print(f"  check: {e}")
    print(f"wrote {path} ({len(s.lanes)} lanes, {len(s.vine_lines)} vine lines); `vinenav field show {path} "
          "[RUN.mcap ...] -o map.png` draws it")
    return errors


def main_survey(runs: list[str], out: str, robot: str | None = None, no_lever: bool = False,
                overrun_m: float = 1.5, min_pass_m: float = 20.0, truth: str | None = None) -> int:
    try:
        s = survey(runs, _lever(robot, no_lever), SurveyParams(overrun_m=overrun_m, min_pass_m=min_pass_m))
    except (FieldSurveyError, ValueError) as e:
        print(f"vinenav field survey: {e}")
        return 2
    errors = _report(s, out, f"{len(s.passes)} passes along {s.axis_deg:.1f} deg (ENU), {len(s.lanes)} lanes:")
    if truth:
        from vinenav.mapping.fieldmap import load_field_map

        print(format_accuracy(accuracy(parse_field_map(s.geojson()), load_field_map(truth))))
    return 0 if not errors else 1


def format_accuracy(rows: list[dict]) -> str:
    lines = ["lane  found  centre mean  centre max  heading  start    end      width"]
    for r in rows:
        if not r["found"]:
            lines.append(f"{r['lane']:<6}NO")
            continue
        w = "-" if r["width_m"] is None else f"{r['width_m']:.2f} m"
        lines.append(f"{r['lane']:<6}yes    {r['mean_m']:.3f} m      {r['max_m']:.3f} m    {r['heading_deg']:.2f} deg "
                     f"{r['start_m']:.2f} m   {r['end_m']:.2f} m   {w}")
    found = [r for r in rows if r["found"]]
    if found:
        lines.append(f"all   {len(found)}/{len(rows)}    {np.mean([r['mean_m'] for r in found]):.3f} m      "
                     f"{max(r['max_m'] for r in found):.3f} m")
    return "\n".join(lines)


def main_from_points(points: str, out: str) -> int:
    try:
        s = from_points(read_points(points), source=f"vinenav field from-points {points}")
    except FieldSurveyError as e:
        print(f"vinenav field from-points: {e}")
        return 2
    errors = _report(s, out, f"{len(s.vine_lines)} vine lines, {len(s.lanes)} lanes between them:")
    return 0 if not errors else 1


def main_show(field_path: str, runs: list[str], out: str, robot: str | None = None, no_lever: bool = False) -> int:
    try:
        path = show(field_path, runs, out, _lever(robot, no_lever))
    except (FieldSurveyError, FieldMapError, OSError, json.JSONDecodeError) as e:
        print(f"vinenav field show: {e}")
        return 2
    print(f"wrote {path}")
    return 0


def main_check(field_path: str) -> int:
    p = Path(field_path)
    try:
        doc = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as e:
        print(f"vinenav field check: {p}: {e}")
        return 2
    errors, warnings = check(doc, where=str(p))
    for w in warnings:
        print(f"warning: {w}")
    for e in errors:
        print(f"error: {e}")
    if not errors:
        fm = parse_field_map(doc, str(p))
        print(f"{p}: {len(fm.lanes)} lanes, ok")
    return 1 if errors else 0


# ---------------------------------------------------------------------------- the command line


def arguments_field(s: argparse.ArgumentParser) -> None:
    fsub = s.add_subparsers(dest="field_cmd", metavar="FIELDCOMMAND", required=True)
    t = fsub.add_parser("survey", help="a field map from an RTK recording of a drive or walk down every lane")
    t.add_argument("runs", nargs="+", metavar="RUN.mcap")
    t.add_argument("-o", "--output", required=True, help="field.geojson")
    t.add_argument("--robot", help="robot description YAML, for the INS lever arm (default: the packaged Husky)")
    t.add_argument("--no-lever", action="store_true", help="the fixes are of the point surveyed (a receiver on a pole)")
    t.add_argument("--overrun", type=float, default=1.5, metavar="M", help="taken off each end of a lane's passes")
    t.add_argument("--min-pass", type=float, default=20.0, metavar="M", help="shortest pass that counts as a lane")
    t.add_argument("--truth", metavar="FIELD.geojson", help="a known map to measure the survey against")
    t = fsub.add_parser("from-points", help="a field map from surveyed vine-line points (CSV line,lat,lon or GeoJSON)")
    t.add_argument("points", metavar="POINTS.csv|geojson")
    t.add_argument("-o", "--output", required=True, help="field.geojson")
    t = fsub.add_parser("show", help="the map with lane names and recorded trajectories over it, as a PNG")
    t.add_argument("field", metavar="FIELD.geojson")
    t.add_argument("runs", nargs="*", metavar="RUN.mcap")
    t.add_argument("-o", "--output", required=True, help="map.png")
    t.add_argument("--robot", help="robot description YAML, for the INS lever arm")
    t.add_argument("--no-lever", action="store_true", help="draw the fixes as reported")
    t = fsub.add_parser("check", help="validate a field map: widths, parallelism, overlaps")
    t.add_argument("field", metavar="FIELD.geojson")


def run_field(args: argparse.Namespace) -> int:
    if args.field_cmd == "survey":
        return main_survey(args.runs, args.output, args.robot, args.no_lever, args.overrun, args.min_pass,
                              args.truth)
    if args.field_cmd == "from-points":
        return main_from_points(args.points, args.output)
    if args.field_cmd == "show":
        return main_show(args.field, args.runs, args.output, args.robot, args.no_lever)
    return main_check(args.field)
