"""Field maps made on site (``vinenav field``): from an RTK drive or walk down every lane, or from
surveyed vine-line end points; shown over recorded trajectories; checked.

**Survey from a drive** (``survey``). The ``gps/rtk`` fixes of a recording with an RTK fixed
solution (``RTK_FIXED``), moved from the INS output point to base_link's origin with the robot's
lever arm and attitude (a receiver on a pole: no lever), in the ENU frame of the first fix:

1. The lanes' axis is the dominant direction of travel (a histogram of the heading, taken over
   ``window_m`` of path so that a person's steering wobble averages out, modulo 180 deg).
2. A *pass* is a stretch that runs along that axis, within ``max_dev_deg``, for at least
   ``min_pass_m``; the headland turns and transits fall outside. Shorter stretches are refused
   with a reason (``Survey.refused``).
3. Passes whose mean positions across the axis lie within ``merge_m`` are one lane (driven or
   walked more than once). Each lane's centre line is the total-least-squares line through all
   its points; it must be parallel to the axis within ``max_lane_deg`` and keep its place among
   the other lanes at both ends, else the survey is refused ("lanes crossing").
4. A lane spans its passes' extent along the axis, less ``overrun_m`` at each end: whoever drives
   leaves a lane before turning, and walks a little into it after turning.
5. Lanes are named ``L1``.. from the lane the drive began in (at one edge) across the field; every
   lane's start -> end is the direction of the first pass. The lane width is the spacing of
   neighbouring centre lines; vine lines lie half-way between lanes (and half a width outside the
   outer ones).

**From points** (``from_points``). Surveyed points of each vine line (at least its two end
points; a CSV ``line,lat,lon[,height]`` or GeoJSON Points with a ``line`` property or one
LineString per vine line): each line is fitted, the lines are ordered across the field, and a
lane lies between each pair of neighbours: their mid-line over the stretch both cover, as wide as
they are apart.

The map written is what ``fieldmap.load_field_map`` reads and QGIS opens and edits: a GeoJSON
FeatureCollection in WGS84, one LineString per lane (``kind: lane``, ``id``, ``order``,
``width_m``) and one per vine line (``kind: vine_line``), and the datum in its properties.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vinenav.mapping.fieldmap import FieldMap, FieldMapError, parse_field_map
from vinenav.mapping.geo import EnuFrame

#: solution types of gps/rtk that are an RTK fixed (integer ambiguity) solution
RTK_FIXED = frozenset({"NARROW_INT", "WIDE_INT", "L1_INT", "INS_RTKFIXED", "RTK_DIRECT_INS"})


class FieldSurveyError(ValueError):
    """What the survey cannot use, said so that the user knows what to drive or survey again."""


@dataclass(frozen=True)
class SurveyParams:
    min_pass_m: float = 20.0
    window_m: float = 4.0  # the heading of the path is taken over this much of it
    max_dev_deg: float = 15.0  # a pass runs along the lane axis within this
    merge_m: float = 0.6  # passes this close across the axis are one lane
    max_lane_deg: float = 3.0  # a lane's fitted line within this of the axis
    overrun_m: float = 1.5  # taken off each end of a lane's passes
    max_rms_m: float = 0.5  # a pass weaving more than this about its line is not a lane
    min_spacing_m: float = 1.0  # lanes closer than this overlap


@dataclass
class Pass:
    index: int
    t0_s: float
    t1_s: float
    points: np.ndarray  # (N, 2) ENU
    u0: float  # extent along the axis
    u1: float
    v: float  # mean position across the axis
    forward: bool  # driven along +axis
    rms_m: float

    @property
    def length_m(self) -> float:
        return self.u1 - self.u0


@dataclass
class SurveyedLane:
    id: str
    order: int
    start: np.ndarray  # ENU (2,)
    end: np.ndarray
    width_m: float | None
    passes: list[int] = field(default_factory=list)
    rms_m: float = 0.0


@dataclass
class Survey:
    enu: EnuFrame
    lanes: list[SurveyedLane]
    vine_lines: list[tuple[np.ndarray, np.ndarray]]  # (start, end) ENU
    passes: list[Pass]
    refused: list[str]  # what was not used, and why
    source: str = ""
    axis_deg: float = 0.0  # ENU yaw of the lane axis

    def geojson(self) -> dict:
        return to_geojson(self.enu, self.lanes, self.vine_lines, {"source": self.source,
                                                                   "passes": len(self.passes)})


# ------------------------------------------------------------------------------ the track


def _resample(t: np.ndarray, en: np.ndarray, step_m: float = 0.1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points every ``step_m`` of path (standing still adds nothing): (s, t, en)."""
    d = np.r_[0.0, np.hypot(*np.diff(en, axis=0).T)]
    s = np.cumsum(d)
    keep = np.r_[True, d[1:] > 1e-4]
    s, t, en = s[keep], t[keep], en[keep]
    if len(s) < 2:
        return s, t, en
    grid = np.arange(0.0, s[-1], step_m)
    return grid, np.interp(grid, s, t), np.stack([np.interp(grid, s, en[:, 0]), np.interp(grid, s, en[:, 1])], -1)


def _headings(s: np.ndarray, en: np.ndarray, window_m: float) -> np.ndarray:
    lo = np.interp(s - window_m / 2, s, np.arange(len(s)))
    hi = np.interp(s + window_m / 2, s, np.arange(len(s)))
    i0, i1 = np.floor(lo).astype(int), np.ceil(hi).astype(int).clip(max=len(s) - 1)
    d = en[i1] - en[i0]
    return np.arctan2(d[:, 1], d[:, 0])


def dominant_axis(headings: np.ndarray) -> float:
    """The lane axis (ENU yaw, -pi/2..pi/2) from path headings: the mode of the doubled angle."""
    bins = np.zeros(360)
    np.add.at(bins, (np.degrees(np.mod(headings, math.pi)).astype(int)) % 180 * 2, 1.0)
    bins = bins[::2][:180]
    smooth = np.convolve(np.r_[bins[-5:], bins, bins[:5]], np.ones(5) / 5, "same")[5:-5]
    mode = math.radians(float(np.argmax(smooth)) + 0.5)
    near = np.abs(np.angle(np.exp(2j * (headings - mode)))) < math.radians(10)
    axis = 0.5 * float(np.angle(np.mean(np.exp(2j * headings[near])))) if near.any() else mode
    return (axis + math.pi / 2) % math.pi - math.pi / 2


def tls_line(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(centroid, unit direction, rms of the perpendicular residuals)."""
    c = points.mean(0)
    _, sv, vt = np.linalg.svd(points - c, full_matrices=False)
    rms = float(sv[1] / math.sqrt(len(points))) if len(sv) > 1 else 0.0
    return c, vt[0], rms


def find_passes(t: np.ndarray, en: np.ndarray, prm: SurveyParams) -> tuple[list[Pass], list[str], float]:
    s, ts, pts = _resample(t, en)
    if len(s) < 10:
        raise FieldSurveyError(f"the RTK track is {s[-1] if len(s) else 0:.1f} m long: nothing to survey")
    head = _headings(s, pts, prm.window_m)
    axis = dominant_axis(head)
    dev = np.angle(np.exp(1j * (head - axis)))  # -pi..pi from +axis
    fwd = np.abs(dev) <= math.radians(prm.max_dev_deg)
    back = np.abs(dev) >= math.pi - math.radians(prm.max_dev_deg)
    label = np.where(fwd, 1, np.where(back, -1, 0))
    gap = np.r_[False, np.diff(ts) > 2.0]  # a gap in the fixes ends a pass
    ua = np.array([math.cos(axis), math.sin(axis)])
    va = np.array([-ua[1], ua[0]])
    passes, refused = [], []
    k = 0
    while k < len(label):
        j = k + 1
        while j < len(label) and label[j] == label[k] and not gap[j]:
            j += 1
        if label[k] != 0:
            k, j = _extend(pts, k, j, label[k] * ua, prm.max_dev_deg)  # the window's heading cuts a pass short at each end
            seg = pts[k:j]
            u, v = seg @ ua, seg @ va
            length = float(u.max() - u.min()) if len(u) else 0.0
            where = f"from ({seg[0, 0]:.1f}, {seg[0, 1]:.1f}) m at t={ts[k] - ts[0]:.0f} s"
            if length < prm.min_pass_m:
                if length >= 3.0:
                    refused.append(f"a pass of {length:.1f} m {where}: shorter than {prm.min_pass_m:g} m, not used")
            else:
                _, _, rms = tls_line(seg)
                if rms > prm.max_rms_m:
                    refused.append(f"a pass of {length:.1f} m {where}: weaves {rms:.2f} m about its line "
                                   f"(more than {prm.max_rms_m:g} m), not used")
                else:
                    passes.append(Pass(len(passes), float(ts[k]), float(ts[j - 1]), seg, float(u.min()),
                                       float(u.max()), float(v.mean()), bool(label[k] > 0), rms))
        k = j
    return passes, refused, axis


def _extend(pts: np.ndarray, k: int, j: int, along: np.ndarray, max_dev_deg: float,
            tol_m: float = 0.3) -> tuple[int, int]:
    """Grow the pass pts[k:j] at both ends, step by step, while the path stays within ``tol_m`` of
    its line and each step goes the pass's way within ``max_dev_deg``."""
    if j - k < 3:
        return k, j
    c, d, _ = tls_line(pts[k:j])
    nrm = np.array([-d[1], d[0]])
    cos_max = math.cos(math.radians(max_dev_deg))

    def ok(i: int, step: np.ndarray) -> bool:
        n = float(np.linalg.norm(step))
        return abs(float((pts[i] - c) @ nrm)) <= tol_m and n > 0 and float(step @ along) >= cos_max * n

    while k > 0 and ok(k - 1, pts[k] - pts[k - 1]):
        k -= 1
    while j < len(pts) and ok(j, pts[j] - pts[j - 1]):
        j += 1
    return k, j


def lanes_from_passes(passes: list[Pass], axis: float, prm: SurveyParams) -> list[SurveyedLane]:
    if not passes:
        raise FieldSurveyError(f"no pass along a lane of at least {prm.min_pass_m:g} m: drive or walk each lane "
                               "from end to end")
    ua = np.array([math.cos(axis), math.sin(axis)])
    va = np.array([-ua[1], ua[0]])
    groups: list[list[Pass]] = []
    for p in sorted(passes, key=lambda p: p.v):
        if groups and abs(p.v - np.mean([q.v for q in groups[-1]])) <= prm.merge_m:
            groups[-1].append(p)
        else:
            groups.append([p])
    first = passes[0]
    if groups.index(next(g for g in groups if first in g)) > (len(groups) - 1) / 2:
        groups.reverse()  # L1 is the lane the drive began in, numbered across from that side
    direction = ua if first.forward else -ua
    fitted = []
    for g in groups:
        pts = np.concatenate([p.points for p in g])
        c, d, rms = tls_line(pts)
        if d @ direction < 0:
            d = -d
        for p in g:  # passes taken for one lane must lie along one line
            _, dp, _ = tls_line(p.points)
            off = float(np.abs((p.points - c) @ np.array([-d[1], d[0]])).mean())
            apart = math.degrees(math.acos(min(1.0, abs(float(dp @ d)))))
            if len(g) > 1 and (apart > prm.max_lane_deg or off > prm.merge_m):
                raise FieldSurveyError(f"lanes crossing: pass {p.index + 1} runs {apart:.1f} deg across the other "
                                       f"passes of the lane at {c[0]:.1f}, {c[1]:.1f} m ({off:.2f} m off their line)")
        angle = math.degrees(math.acos(min(1.0, abs(float(d @ ua)))))
        if angle > prm.max_lane_deg:
            raise FieldSurveyError(f"lanes crossing: the lane at {c[0]:.1f}, {c[1]:.1f} m (passes "
                                   f"{', '.join(str(p.index + 1) for p in g)}) runs {angle:.1f} deg across the "
                                   f"others (more than {prm.max_lane_deg:g} deg)")
        s = (pts - c) @ d
        s0, s1 = float(s.min()) + prm.overrun_m, float(s.max()) - prm.overrun_m
        if s1 - s0 < prm.min_pass_m / 2:
            raise FieldSurveyError(f"the lane at {c[0]:.1f}, {c[1]:.1f} m is {s1 - s0:.1f} m long after "
                                   f"{prm.overrun_m:g} m off each end: too short")
        fitted.append((c + d * s0, c + d * s1, g, rms))
    # the lanes keep their order across the field at both ends: else two of them cross
    for end in (0, 1):
        vs = [float(f[end] @ va) for f in fitted]
        steps = np.diff(vs) * (1 if vs[-1] >= vs[0] else -1)
        if len(vs) > 1 and (steps < prm.min_spacing_m).any():
            i = int(np.argmin(steps))
            raise FieldSurveyError(f"lanes crossing or overlapping: lanes {i + 1} and {i + 2} are {abs(steps[i]):.2f} m "
                                   f"apart at their {'start' if end == 0 else 'end'} (at least "
                                   f"{prm.min_spacing_m:g} m)")
    mids = [0.5 * (a + b) for a, b, _, _ in fitted]
    gaps = [float(abs((mids[i + 1] - mids[i]) @ va)) for i in range(len(mids) - 1)]
    lanes = []
    for i, (a, b, g, rms) in enumerate(fitted):
        near = [gaps[j] for j in (i - 1, i) if 0 <= j < len(gaps)]
        lanes.append(SurveyedLane(f"L{i + 1}", i + 1, a, b, float(np.mean(near)) if near else None,
                                  [p.index for p in g], rms))
    return lanes


def vine_lines_between(lanes: list[SurveyedLane]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Half-way between neighbouring lanes, and half a width outside the outer ones."""
    if not lanes or lanes[0].width_m is None:
        return []
    out = []
    d = lanes[0].end - lanes[0].start
    d = d / np.linalg.norm(d)
    nrm = np.array([-d[1], d[0]])
    side = 1.0 if len(lanes) < 2 or (lanes[1].start - lanes[0].start) @ nrm > 0 else -1.0
    first, last = lanes[0], lanes[-1]
    out.append((first.start - side * nrm * first.width_m / 2, first.end - side * nrm * first.width_m / 2))
    for a, b in zip(lanes, lanes[1:]):
        out.append(((a.start + b.start) / 2, (a.end + b.end) / 2))
    out.append((last.start + side * nrm * last.width_m / 2, last.end + side * nrm * last.width_m / 2))
    return out


def survey_track(t: np.ndarray, en: np.ndarray, enu: EnuFrame, counts: dict, prm: SurveyParams | None = None,
                 source: str = "") -> Survey:
    """The lanes of an RTK drive's track (times ``t``, base_link positions ``en`` in the ENU frame
    ``enu``; ``counts`` of its fixes by what they were): passes, lanes, the vine lines between."""
    prm = prm or SurveyParams()
    passes, refused, axis = find_passes(t, en, prm)
    if counts["not_fixed"] or counts["not_valid"]:
        refused.insert(0, f"{counts['not_fixed']} fixes without an RTK fixed solution and {counts['not_valid']} "
                          "not valid: not used")
    lanes = lanes_from_passes(passes, axis, prm)
    return Survey(enu, lanes, vine_lines_between(lanes), passes, refused, source=source, axis_deg=math.degrees(axis))


# ------------------------------------------------------------------------------ from points


def read_points(path: str | Path) -> list[tuple[str, float, float, float]]:
    """(line, lat, lon, height) from a CSV (``line,lat,lon[,height]``) or a GeoJSON (Points with a
    ``line`` property, or one LineString per vine line with an ``id``)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise FieldSurveyError(f"{path}: cannot be read: {e.strerror or e}") from None
    out = []
    if path.suffix.lower() in (".json", ".geojson"):
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as e:
            raise FieldSurveyError(f"{path}: not JSON: {e}") from None
        for i, f in enumerate(doc.get("features") or []):
            g, props = (f or {}).get("geometry") or {}, (f or {}).get("properties") or {}
            try:
                if g.get("type") == "Point":
                    c = g["coordinates"]
                    out.append((str(props["line"]), float(c[1]), float(c[0]), float(c[2]) if len(c) > 2 else 0.0))
                elif g.get("type") == "LineString":
                    name = str(props.get("line", props.get("id", i + 1)))
                    out += [(name, float(c[1]), float(c[0]), float(c[2]) if len(c) > 2 else 0.0)
                            for c in g["coordinates"]]
            except (KeyError, TypeError, ValueError, IndexError):
                raise FieldSurveyError(f"{path}: feature {i}: a Point needs a 'line' property and "
                                       "[lon, lat(, height)] coordinates") from None
    else:
        reader = csv.DictReader(text.splitlines())
        need = {"line", "lat", "lon"}
        if not reader.fieldnames or not need <= {h.strip().lower() for h in reader.fieldnames}:
            raise FieldSurveyError(f"{path}: a CSV with the columns line,lat,lon[,height] (got "
                                   f"{','.join(reader.fieldnames or [])})")
        for k, row in enumerate(reader, 2):
            row = {a.strip().lower(): (b or "").strip() for a, b in row.items() if a}
            try:
                out.append((row["line"], float(row["lat"]), float(row["lon"]), float(row.get("height") or 0.0)))
            except ValueError:
                raise FieldSurveyError(f"{path}: line {k}: lat, lon and height must be numbers") from None
    for name, lat, lon, _ in out:
        if not (-90 <= lat <= 90 and -180 <= lon <= 180) or not (math.isfinite(lat) and math.isfinite(lon)):
            raise FieldSurveyError(f"{path}: vine line {name}: ({lat}, {lon}) is not a latitude/longitude")
    if not out:
        raise FieldSurveyError(f"{path}: no points")
    return out


def from_points(points: list[tuple[str, float, float, float]], prm: SurveyParams | None = None,
                source: str = "") -> Survey:
    prm = prm or SurveyParams()
    enu = EnuFrame(points[0][1], points[0][2], points[0][3])
    by_line: dict[str, list[np.ndarray]] = {}
    for name, lat, lon, h in points:
        e, n, _ = enu.to_enu(lat, lon, h)
        by_line.setdefault(name, []).append(np.array([float(e), float(n)]))
    short = [k for k, v in by_line.items() if len(v) < 2]
    if short:
        raise FieldSurveyError(f"vine line(s) {', '.join(short)}: one point; each line needs at least its two ends")
    if len(by_line) < 2:
        raise FieldSurveyError("one vine line: a lane lies between two")
    lines = []
    first_dir = None
    for name, pts in by_line.items():
        p = np.array(pts)
        c, d, rms = tls_line(p)
        if first_dir is None:
            first_dir = d if (p[-1] - p[0]) @ d >= 0 else -d
        if d @ first_dir < 0:
            d = -d
        s = (p - c) @ d
        lines.append((name, c, d, float(s.min()), float(s.max()), rms))
    axis = first_dir
    nrm = np.array([-axis[1], axis[0]])
    for name, c, d, *_ in lines:
        angle = math.degrees(math.acos(min(1.0, abs(float(d @ axis)))))
        if angle > prm.max_lane_deg:
            raise FieldSurveyError(f"vine line {name} runs {angle:.1f} deg across the first one (more than "
                                   f"{prm.max_lane_deg:g} deg): lines crossing")
    first = lines[0]
    lines.sort(key=lambda ln: float(ln[1] @ nrm))
    if lines.index(first) > (len(lines) - 1) / 2:
        lines.reverse()
    lanes, vines = [], []
    for name, c, d, s0, s1, _ in lines:
        vines.append((c + d * s0, c + d * s1))
    for i, (a, b) in enumerate(zip(lines, lines[1:])):
        (na, ca, da, a0, a1, _), (nb, cb, db, b0, b1, _) = a, b
        u0 = max(float((ca + da * a0) @ axis), float((cb + db * b0) @ axis))
        u1 = min(float((ca + da * a1) @ axis), float((cb + db * b1) @ axis))
        if u1 - u0 < prm.min_pass_m / 2:
            raise FieldSurveyError(f"vine lines {na} and {nb} overlap over {max(0.0, u1 - u0):.1f} m only")

        def at(c, d, u):
            return c + d * ((u - c @ axis) / (d @ axis))

        start = 0.5 * (at(ca, da, u0) + at(cb, db, u0))
        end = 0.5 * (at(ca, da, u1) + at(cb, db, u1))
        width = float(abs((cb - ca) @ nrm))
        if width < prm.min_spacing_m:
            raise FieldSurveyError(f"vine lines {na} and {nb} are {width:.2f} m apart: overlapping")
        lanes.append(SurveyedLane(f"L{i + 1}", i + 1, start, end, width))
    return Survey(enu, lanes, vines, [], [], source=source or "vinenav field from-points",
                  axis_deg=math.degrees(math.atan2(axis[1], axis[0])))


# ------------------------------------------------------------------------------ GeoJSON


def to_geojson(enu: EnuFrame, lanes: list[SurveyedLane], vine_lines: list, props: dict | None = None) -> dict:
    def coords(a, b):
        out = []
        for p in (a, b):
            lat, lon, h = enu.to_geodetic(float(p[0]), float(p[1]), 0.0)
            out.append([round(lon, 9), round(lat, 9), round(h, 3)])
        return out

    feats = []
    for ln in lanes:
        pr = {"kind": "lane", "id": ln.id, "order": ln.order}
        if ln.width_m is not None:
            pr["width_m"] = round(ln.width_m, 3)
        if ln.passes:
            pr["passes"] = [p + 1 for p in ln.passes]
            pr["rms_m"] = round(ln.rms_m, 3)
        feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": coords(ln.start, ln.end)},
                      "properties": pr})
    for k, (a, b) in enumerate(vine_lines):
        feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": coords(a, b)},
                      "properties": {"kind": "vine_line", "id": f"V{k + 1}", "order": k + 1}})
    return {"type": "FeatureCollection",
            "properties": {"datum": [enu.lon_deg, enu.lat_deg, enu.height_m], **(props or {})},
            "features": feats}


# ------------------------------------------------------------------------------ checking


@dataclass(frozen=True)
class CheckParams:
    min_width_m: float = 1.0
    max_width_m: float = 6.0
    max_angle_deg: float = 3.0
    spacing_tolerance: float = 0.25  # neighbouring lanes' spacing within this share of their width
    min_length_m: float = 5.0


def check(doc: dict, prm: CheckParams | None = None, where: str = "<field map>") -> tuple[list[str], list[str]]:
    """(errors, warnings) of a field map; every error names the lane and what is wrong."""
    prm = prm or CheckParams()
    try:
        fm = parse_field_map(doc, where)
    except FieldMapError as e:
        return [str(e)], []
    errors, warnings = [], []
    lanes = fm.lanes
    dirs = np.array([ln.direction for ln in lanes])
    ref = dirs[0]
    for ln, d in zip(lanes, dirs):
        if ln.length_m < prm.min_length_m:
            errors.append(f"{ln.id}: {ln.length_m:.1f} m long (at least {prm.min_length_m:g} m)")
        ang = math.degrees(math.acos(max(-1.0, min(1.0, float(d @ ref)))))
        if ang > 90:
            errors.append(f"{ln.id}: runs the other way ({ang:.0f} deg from {lanes[0].id}): every lane goes from "
                          "the same end of the field (its start) to the other")
        elif ang > prm.max_angle_deg:
            errors.append(f"{ln.id}: not parallel to {lanes[0].id} ({ang:.1f} deg, at most {prm.max_angle_deg:g})")
        if ln.width_m is None:
            warnings.append(f"{ln.id}: no width_m")
        elif not prm.min_width_m <= ln.width_m <= prm.max_width_m:
            errors.append(f"{ln.id}: width_m {ln.width_m:g} m outside {prm.min_width_m:g}..{prm.max_width_m:g} m")
    nrm = np.array([-ref[1], ref[0]])
    mids = [0.5 * (ln.start + ln.end) for ln in lanes]
    across = [float(m @ nrm) for m in mids]
    if len(lanes) > 2 and not (np.all(np.diff(across) > 0) or np.all(np.diff(across) < 0)):
        warnings.append("the lanes' order does not follow their place across the field (the lane switches "
                        "count lanes by order)")
    for i, a in enumerate(lanes):
        for b in lanes[i + 1:]:
            gap = _segment_gap(a.start, a.end, b.start, b.end)
            w = min(x for x in (a.width_m, b.width_m, 2.0) if x is not None)
            if gap < 0.5 * w:
                errors.append(f"{a.id} and {b.id}: cross or overlap ({gap:.2f} m apart, lanes {w:g} m wide)")
    order = sorted(range(len(lanes)), key=lambda k: across[k])
    for a, b in zip(order, order[1:]):
        la, lb = lanes[a], lanes[b]
        w = np.mean([x for x in (la.width_m, lb.width_m) if x is not None] or [np.nan])
        gap = abs(across[b] - across[a])
        if np.isfinite(w) and abs(gap - w) > prm.spacing_tolerance * w and gap >= 0.5 * w:
            errors.append(f"{la.id} and {lb.id}: {gap:.2f} m apart but {w:.2f} m wide (a lane missing, or a "
                          "wrong width)")
    return errors, warnings


def _segment_gap(a0, a1, b0, b1) -> float:
    """Least distance between two segments (2-D)."""
    def point_seg(p, s0, s1):
        d = s1 - s0
        t = float(np.clip((p - s0) @ d / max(float(d @ d), 1e-12), 0.0, 1.0))
        return float(np.linalg.norm(p - (s0 + t * d)))

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    if (cross(a0, a1, b0) * cross(a0, a1, b1) < 0) and (cross(b0, b1, a0) * cross(b0, b1, a1) < 0):
        return 0.0
    return min(point_seg(a0, b0, b1), point_seg(a1, b0, b1), point_seg(b0, a0, a1), point_seg(b1, a0, a1))


# ------------------------------------------------------------------------------ accuracy against a truth


def accuracy(surveyed: FieldMap, truth: FieldMap) -> list[dict]:
    """Per true lane: the surveyed lane of the same id, its centre line's mean and max distance from
    the true one (sampled along the true lane), the heading error, and how far off its ends are."""
    out = []
    for t in truth.lanes:
        try:
            s = surveyed.lane(t.id)
        except KeyError:
            out.append({"lane": t.id, "found": False})
            continue
        # the surveyed map has its own datum: its points into the truth's ENU
        sa = np.array(truth.enu.to_enu(*surveyed.enu.to_geodetic(*s.start, 0.0)[:2]))[:2]
        sb = np.array(truth.enu.to_enu(*surveyed.enu.to_geodetic(*s.end, 0.0)[:2]))[:2]
        d = (sb - sa) / np.linalg.norm(sb - sa)
        nrm = np.array([-d[1], d[0]])
        pts = t.start + np.outer(np.linspace(0, 1, 50), t.end - t.start)
        off = np.abs((pts - sa) @ nrm)
        ang = math.degrees(math.acos(min(1.0, abs(float(d @ t.direction)))))
        out.append({"lane": t.id, "found": True, "mean_m": float(off.mean()), "max_m": float(off.max()),
                    "heading_deg": ang, "start_m": float(np.linalg.norm(sa - t.start)),
                    "end_m": float(np.linalg.norm(sb - t.end)), "width_m": s.width_m})
    return out
