"""Deviation of a driven trajectory from the lanes of a field map, split as the field papers do.

A sample (1 Hz) belongs to the lane whose strip holds it (between the lane's surveyed ends, less
than half a lane spacing from its centre line); headland samples belong to none. Within a lane
it is **entering** when within ``radius_m`` (12 m) of the end the robot came in by, **exiting**
when within ``radius_m`` of the end it leaves by, **tracking** otherwise. The way the robot
drives a lane comes from its heading. Positional deviation: signed distance from the lane's
centre line, positive to the left of the driving direction; heading deviation: robot heading
minus the lane's direction (driven way), positive counter-clockwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vinenav.mapping.fieldmap import FieldMap
from vinenav.mapping.geo import wrap_angle

PARTS = ("tracking", "exiting", "entering")


@dataclass
class Split:
    part: np.ndarray  # per sample: "tracking" | "exiting" | "entering" | "" (headland)
    lane: np.ndarray  # lane id per sample, "" in the headland
    position_m: np.ndarray
    heading_rad: np.ndarray


def downsample_1hz(t_s: np.ndarray) -> np.ndarray:
    """Indices of the first sample of every second."""
    sec = np.floor(np.asarray(t_s, dtype=np.float64) + 1e-9).astype(np.int64)
    return np.flatnonzero(np.concatenate([[True], np.diff(sec) > 0])) if len(sec) else np.zeros(0, int)


def lane_spacing(fm: FieldMap) -> float:
    if len(fm.lanes) < 2:
        return float(fm.lanes[0].width_m or 3.0)
    a, b = fm.lanes[0], fm.lanes[1]
    d = a.direction
    rel = b.start - a.start
    return float(abs(d[0] * rel[1] - d[1] * rel[0]))


def split(fm: FieldMap, e: np.ndarray, n: np.ndarray, yaw: np.ndarray, radius_m: float = 12.0,
          direction_yaw: np.ndarray | None = None) -> Split:
    """Split samples (ENU e, n, heading yaw) by lane and part. ``direction_yaw``: the heading
    that tells which way a lane is driven, where ``yaw`` may be NaN (default: ``yaw``)."""
    e, n, yaw = (np.asarray(x, dtype=np.float64) for x in (e, n, yaw))
    way = yaw if direction_yaw is None else np.asarray(direction_yaw, dtype=np.float64)
    half = lane_spacing(fm) / 2
    m = len(e)
    part = np.full(m, "", dtype=object)
    lane_of = np.full(m, "", dtype=object)
    pos = np.full(m, np.nan)
    head = np.full(m, np.nan)
    for ln in fm.lanes:
        d = ln.direction
        rx, ry = e - ln.start[0], n - ln.start[1]
        along = rx * d[0] + ry * d[1]
        left = d[0] * ry - d[1] * rx
        eps = 1e-3  # a sample on a surveyed end point (to the mm) is in the lane
        inside = (along >= -eps) & (along <= ln.length_m + eps) & (np.abs(left) < half) & (lane_of == "")
        if not inside.any():
            continue
        lane_yaw = math.atan2(d[1], d[0])
        fwd = np.cos(way - lane_yaw) >= 0
        sgn = np.where(fwd, 1.0, -1.0)
        dist_in = np.where(fwd, along, ln.length_m - along)  # from the end the robot came in by
        dist_out = ln.length_m - dist_in
        p = np.where(dist_in <= radius_m, "entering", np.where(dist_out <= radius_m, "exiting", "tracking"))
        # a short lane: the nearer end decides
        both = (dist_in <= radius_m) & (dist_out <= radius_m)
        p = np.where(both & (dist_out < dist_in), "exiting", p)
        part[inside] = p[inside]
        lane_of[inside] = ln.id
        pos[inside] = (left * sgn)[inside]
        head[inside] = wrap_angle(yaw - np.where(fwd, lane_yaw, lane_yaw + math.pi))[inside]
    return Split(part, lane_of, pos, head)


def stats(values: np.ndarray) -> dict:
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if not len(v):
        return {"mean": None, "std": None, "max": None, "samples": 0}
    a = np.abs(v)
    i = int(np.argmax(a))
    return {"mean": round(float(a.mean()), 4), "std": round(float(a.std()), 4), "max": round(float(v[i]), 4),
            "samples": int(len(v))}


def deviation_table(s: Split) -> dict:
    """Mean |deviation|, its std and the signed maximum per part: positions in m, headings in deg."""
    out = {"position_m": {}, "heading_deg": {}}
    for part in PARTS:
        sel = s.part == part
        out["position_m"][part] = stats(s.position_m[sel])
        out["heading_deg"][part] = stats(np.degrees(s.heading_rad[sel]))
    return out
