"""Automatic annotation: every front frame of an RTK drive labelled with the lane it shows.

For each frame (docs/annotation.md; the paper's x_c = P [R|t] x_w):
1. the base pose at the frame time is interpolated between the ``gps/rtk`` fixes around it
   (position linearly, attitude on unwrapped angles), after the camera/GNSS time offset; the
   INS lever arm of the robot description is taken off; the fixes are first smoothed offline
   (a local quadratic fit over ``smooth_s``), which halves the label error from receiver noise;
2. the lane the robot is in is the field-map lane whose strip holds the base position; its
   centre line, from the surveyed start to the surveyed end point, is sampled every
   ``step_m`` with the ground height *recorded* along that lane: every fix gives the plane of the
   ground under the robot (height and roll/pitch), which is carried sideways to the centre line,
   and the median per metre of lane is the profile (ditches and slopes included, no flat world);
3. the 3D centre line goes into the camera with the mount of the robot description, is cut at
   ``near_m`` in front of the camera (points behind it never reach the projection) and at
   ``max_range_m``, projected with the frame's intrinsics and clipped to the image;
4. the label is a Gaussian of ``sigma_px`` (15 px at 640x480, scaled with the width) around the
   projected polyline: exp(-d^2 / 2 sigma^2), stored as uint8 (255 on the path).

What happens to awkward frames (counted, and printed at the end):
- no fix within ``max_gap_s`` on both sides of the frame time (a gap, the start or the end of the
  recording): skipped, never extrapolated;
- fixes that are not RTK-grade (position std > ``max_std_m``, or flagged invalid) are not used;
- the robot in a headland, between lanes or turning at a lane end (not in a lane strip): skipped;
- the lane out of view (less than ``min_visible_px`` of it inside the image, e.g. a 90 deg
  heading excursion): kept as a frame with an empty label and ``visible: false``, so a model
  learns to say 'no path' rather than invent one.
A recording without ``gps/rtk``, without front frames, or whose drive does not lie in the field
map's lanes (the wrong field map) is an error that says so.
"""

from __future__ import annotations

import argparse
import json
import math
from collections import Counter
from dataclasses import dataclass, field

import cv2
import numpy as np

from vinenav.geometry.camera_model import (
    CameraModel,
    clip_near,
    clip_to_image,
    polyline_length,
)
from vinenav.geometry.frames import base_from_ins, rpy_matrix
from vinenav.mapping.fieldmap import FieldMap, Lane
from vinenav.mapping.geo import heading_to_yaw, wrap_angle


class AnnotateError(ValueError):
    """The recording or the field map cannot give correct labels; the message says why."""


@dataclass
class LabelParams:
    sigma_px: float = 15.0  # at 640 px width; scaled with the label width
    step_m: float = 0.25
    near_m: float = 0.3
    max_range_m: float = 40.0
    max_gap_s: float = 0.25
    smooth_s: float = 1.2  # Savitzky-Golay (quadratic) window over the fixes; 0: raw fixes
    time_offset_s: float = 0.0  # camera clock - GNSS clock: a frame stamped t was taken at GNSS time t - offset
    max_std_m: float = 0.10
    lane_margin_m: float = 1.0  # how far beyond a lane's ends the robot still counts as in it
    min_visible_px: float = 40.0  # at 640 px width

    def sigma_for(self, width: int) -> float:
        return self.sigma_px * width / 640.0


# ---------------------------------------------------------------------------- poses


@dataclass
class PoseTrack:
    """Base poses from RTK fixes, interpolated at frame times."""

    t_ns: np.ndarray  # (N,) int64, sorted
    p: np.ndarray  # (N, 3) base_link origin, ENU
    rpy: np.ndarray  # (N, 3) roll, pitch, yaw (yaw unwrapped)
    max_gap_ns: int
    rejected: int = 0  # fixes not used (not RTK-grade or invalid)

    @classmethod
    def from_fixes(cls, fixes: list, enu, lever_b: np.ndarray, max_gap_s: float = 0.25,
                   max_std_m: float = 0.10, smooth_s: float = 0.0) -> PoseTrack:
        good = [f for f in fixes if f.valid and max(f.lat_std_m, f.lon_std_m) <= max_std_m]
        good.sort(key=lambda f: f.stamp_ns)
        rejected = len(fixes) - len(good)
        if not good:
            return cls(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), int(max_gap_s * 1e9), rejected)
        t = np.array([f.stamp_ns for f in good], np.int64)
        lat = np.array([f.lat_deg for f in good])
        lon = np.array([f.lon_deg for f in good])
        h = np.array([f.height_m for f in good])
        e, n, u = enu.to_enu(lat, lon, h)
        roll = np.radians([f.roll_deg for f in good])
        pitch = np.radians([f.pitch_deg for f in good])
        yaw = np.unwrap([heading_to_yaw(f.azimuth_deg) for f in good])
        ins = np.column_stack([e, n, u])
        p = base_from_ins(ins, rpy_matrix(roll, pitch, yaw), lever_b)
        keep = np.concatenate([[True], np.diff(t) > 0])  # duplicate stamps
        t, p, rpy = t[keep], p[keep], np.column_stack([roll, pitch, yaw])[keep]
        if smooth_s > 0 and len(t) > 2:
            p, rpy = smooth_track(t, p, rpy, smooth_s, int(max_gap_s * 1e9))
        return cls(t, p, rpy, int(max_gap_s * 1e9), rejected)

    def __len__(self) -> int:
        return len(self.t_ns)

    def at(self, t_ns: int) -> tuple[np.ndarray, np.ndarray] | None:
        """(p_base, rpy) at ``t_ns``, or None when no fixes within max_gap bracket it."""
        i = int(np.searchsorted(self.t_ns, t_ns, side="right"))
        if i == 0 or i > len(self.t_ns):
            return None
        if i == len(self.t_ns):
            if self.t_ns[-1] == t_ns:
                return self.p[-1], self.rpy[-1]
            return None
        t0, t1 = self.t_ns[i - 1], self.t_ns[i]
        if t1 - t0 > self.max_gap_ns:
            return None
        a = (t_ns - t0) / (t1 - t0)
        return self.p[i - 1] + a * (self.p[i] - self.p[i - 1]), self.rpy[i - 1] + a * (self.rpy[i] - self.rpy[i - 1])


def savgol_centre(half: int) -> np.ndarray:
    """Savitzky-Golay weights (quadratic fit) for the centre of a window of 2*half+1 samples."""
    k = np.arange(-half, half + 1, dtype=float)
    A = np.column_stack([np.ones_like(k), k, k * k])
    return np.linalg.pinv(A)[0]


def smooth_track(t: np.ndarray, p: np.ndarray, rpy: np.ndarray, window_s: float, max_gap_ns: int):
    """Offline, non-causal smoothing of the fixes: a local quadratic fit over ``window_s`` (it
    keeps turns and the excursions' curvature, and averages the receiver's white noise down by
    about 2.4x at 1.2 s and 10 Hz). Runs between gaps separately; runs too short stay raw."""
    p, rpy = p.copy(), rpy.copy()
    dt = float(np.median(np.diff(t))) / 1e9
    half = int(round(window_s / dt / 2))
    if half < 2:
        return p, rpy
    w = savgol_centre(half)
    cuts = np.concatenate([[0], np.flatnonzero(np.diff(t) > max_gap_ns) + 1, [len(t)]])
    for a, b in zip(cuts[:-1], cuts[1:]):
        if b - a < 2 * half + 1:
            continue
        for arr in (p, rpy):
            seg = arr[a:b]
            sm = np.stack([np.convolve(seg[:, c], w[::-1], mode="valid") for c in range(seg.shape[1])], 1)
            arr[a + half:b - half] = sm
    return p, rpy


# ---------------------------------------------------------------------------- lanes


@dataclass
class LaneGeometry:
    lane: Lane
    width_m: float
    s: np.ndarray  # samples along the centre line, from the start
    pts: np.ndarray  # (M, 3) ENU centre line with recorded heights
    covered: float = 0.0  # fraction of the lane's metres with recorded heights

    def locate(self, p2: np.ndarray) -> tuple[float, float]:
        """(along from the start, lateral, left of start->end positive) of an ENU point."""
        d = self.lane.direction
        r = p2 - self.lane.start
        return float(r @ d), float(d[0] * r[1] - d[1] * r[0])


def lane_widths(fm: FieldMap) -> list[float]:
    """Each lane's width: from the field map, else the spacing to the nearest neighbouring lane."""
    out = []
    for ln in fm.lanes:
        if ln.width_m:
            out.append(float(ln.width_m))
            continue
        gaps = [abs(float(ln.direction[0] * (o.start - ln.start)[1] - ln.direction[1] * (o.start - ln.start)[0]))
                for o in fm.lanes if o is not ln]
        gaps = [g for g in gaps if g > 0.5]
        out.append(min(gaps) if gaps else 3.0)
    return out


def lane_of(lanes: list[LaneGeometry], p2: np.ndarray, margin_m: float) -> tuple[int, float, float]:
    """(index, along, lateral) of the lane whose strip holds the ENU point; index -1 if none."""
    best = (-1, 0.0, math.inf)
    for k, g in enumerate(lanes):
        s, d = g.locate(p2)
        if abs(d) < g.width_m / 2 and -margin_m <= s <= g.lane.length_m + margin_m and abs(d) < abs(best[2]):
            best = (k, s, d)
    return best


def build_lanes(fm: FieldMap, track: PoseTrack, step_m: float = 0.25, margin_m: float = 1.0) -> list[LaneGeometry]:
    """Centre lines with the ground height recorded along each lane (see the module docstring)."""
    widths = lane_widths(fm)
    geoms = []
    R = rpy_matrix(track.rpy[:, 0], track.rpy[:, 1], track.rpy[:, 2]) if len(track) else np.zeros((0, 3, 3))
    normals = R[:, :, 2] if len(track) else np.zeros((0, 3))
    for ln, w in zip(fm.lanes, widths):
        n_s = max(2, int(math.ceil(ln.length_m / step_m)) + 1)
        s = np.linspace(0.0, ln.length_m, n_s)
        xy = ln.start[None, :] + s[:, None] * ln.direction[None, :]
        g = LaneGeometry(ln, w, s, np.column_stack([xy, np.zeros(n_s)]))
        if len(track):
            rel = track.p[:, :2] - ln.start
            along = rel @ ln.direction
            lat = ln.direction[0] * rel[:, 1] - ln.direction[1] * rel[:, 0]
            inside = (np.abs(lat) < w / 2) & (along >= -margin_m) & (along <= ln.length_m + margin_m)
            if inside.any():
                c = ln.start[None, :] + np.clip(along[inside], 0, ln.length_m)[:, None] * ln.direction[None, :]
                nrm = normals[inside]
                p = track.p[inside]
                # the plane of the ground under the robot, carried to the centre line
                z = p[:, 2] - (nrm[:, 0] * (c[:, 0] - p[:, 0]) + nrm[:, 1] * (c[:, 1] - p[:, 1])) / nrm[:, 2]
                bins = np.clip(np.floor(np.clip(along[inside], 0, ln.length_m)).astype(int), 0, int(ln.length_m))
                centres, heights = [], []
                for b in np.unique(bins):
                    centres.append(b + 0.5)
                    heights.append(float(np.median(z[bins == b])))
                g.pts[:, 2] = np.interp(s, centres, heights)
                g.covered = len(centres) / max(1.0, math.ceil(ln.length_m))
        geoms.append(g)
    return geoms


# ---------------------------------------------------------------------------- labels


@dataclass
class FrameLabel:
    lane: int  # index into the lanes, -1: not in a lane
    pieces: list[np.ndarray] = field(default_factory=list)  # pixel polylines inside the image
    visible_px: float = 0.0
    along_m: float = 0.0
    offset_m: float = 0.0  # base_link left of the lane centre line
    heading_rad: float = 0.0  # robot yaw minus the lane direction it faces

    @property
    def visible(self) -> bool:
        return bool(self.pieces)


def project_lane(cam: CameraModel, g: LaneGeometry, p_base: np.ndarray, R_wb: np.ndarray,
                 near_m: float, max_range_m: float) -> list[np.ndarray]:
    """The lane's centre line in pixels of ``cam`` (pieces inside the image)."""
    pc = cam.world_to_camera(g.pts, p_base, R_wb)
    rng = np.hypot(pc[:, 0], pc[:, 2])
    pc = pc[rng <= max_range_m + 1e-9] if (rng > max_range_m).any() else pc
    if len(pc) < 2:
        return []
    out = []
    for piece in clip_near(pc, near_m):
        out += clip_to_image(cam.project(piece), cam.width, cam.height)
    return out


def label_frame(cam: CameraModel, lanes: list[LaneGeometry], p_base: np.ndarray, rpy: np.ndarray,
                params: LabelParams, lane: int | None = None) -> FrameLabel:
    """The label of one frame: the lane whose strip holds the robot (``params.lane_margin_m``
    beyond its ends at most), or ``lane`` where the caller knows which lane the view is of (a
    view from the headland into a lane, further out than the margin: the lane is ahead all the
    same)."""
    if lane is None:
        k, along, lat = lane_of(lanes, p_base[:2], params.lane_margin_m)
    else:
        k, (along, lat) = lane, lanes[lane].locate(p_base[:2])
    if k < 0:
        return FrameLabel(-1)
    R = rpy_matrix(*rpy)
    g = lanes[k]
    lane_yaw = math.atan2(g.lane.direction[1], g.lane.direction[0])
    head = float(wrap_angle(rpy[2] - lane_yaw))
    if abs(head) > math.pi / 2:  # driving the lane end -> start
        head = float(wrap_angle(head + math.pi))
        lat = -lat
    pieces = project_lane(cam, g, p_base, R, params.near_m, params.max_range_m)
    vis = polyline_length(pieces)
    if vis < params.min_visible_px * cam.width / 640.0:
        pieces = []
    return FrameLabel(k, pieces, vis, along, lat, head)


class HeatmapRenderer:
    """Gaussian of sigma around pixel polylines, at a label resolution; uint8, 255 on the path."""

    def __init__(self, width: int, height: int, sigma_px: float, image_width: int, image_height: int):
        self.w, self.h, self.sigma = width, height, sigma_px
        self.sx, self.sy = width / image_width, height / image_height
        self._mask = np.empty((height, width), np.uint8)
        # the distance is quantized to 256 steps over [0, 6 sigma] (0.35 px at sigma 15) and looked up
        self._alpha = 255.0 / (6.0 * sigma_px)
        d = np.arange(256) / self._alpha
        lut = np.round(255 * np.exp(-0.5 * (d / sigma_px) ** 2))
        lut[-1] = 0
        self._lut = lut.astype(np.uint8)

    def render(self, pieces: list[np.ndarray]) -> np.ndarray:
        if not pieces:
            return np.zeros((self.h, self.w), np.uint8)
        self._mask.fill(255)
        shift = 4
        pts = [np.round(np.column_stack([(p[:, 0] + 0.5) * self.sx - 0.5, (p[:, 1] + 0.5) * self.sy - 0.5])
                        * (1 << shift)).astype(np.int32).reshape(-1, 1, 2) for p in pieces]
        cv2.polylines(self._mask, pts, False, 0, 1, cv2.LINE_8, shift)
        dist = cv2.distanceTransform(self._mask, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        return cv2.LUT(cv2.convertScaleAbs(dist, alpha=self._alpha), self._lut)


# ---------------------------------------------------------------------------- the pipeline


@dataclass
class SplitRule:
    rule: str = "segment"  # "segment": time blocks; "lane": whole lanes
    val_fraction: float = 0.2
    segment_s: float = 20.0
    guard_s: float = 1.0
    val_lanes: tuple[str, ...] = ()

    def describe(self) -> str:
        if self.rule == "lane":
            return f"by lane: validation = {', '.join(self.val_lanes)}"
        return (f"by time segment: blocks of {self.segment_s:g} s, every {round(1 / self.val_fraction)}th for validation, "
                f"{self.guard_s:g} s dropped on each side of a train/val boundary")


def assign_splits(t_ns: np.ndarray, lane_ids: list[str], rule: SplitRule) -> list[str]:
    """'train', 'val' or 'guard' (dropped) per frame; frames in time order."""
    if rule.rule == "lane":
        return ["val" if ln in rule.val_lanes else "train" for ln in lane_ids]
    if rule.rule != "segment":
        raise AnnotateError(f"split rule must be 'segment' or 'lane', got {rule.rule!r}")
    if not 0 < rule.val_fraction < 1:
        raise AnnotateError(f"val_fraction must be within (0, 1), got {rule.val_fraction}")
    if len(t_ns) == 0:
        return []
    period = max(2, round(1 / rule.val_fraction))
    t = (t_ns - t_ns[0]) / 1e9
    block = np.floor(t / rule.segment_s).astype(int)
    is_val = block % period == period - 1
    out = np.where(is_val, "val", "train").astype(object)
    # boundaries between blocks of different splits: drop the frames near them (they would leak)
    edges = [b * rule.segment_s for b in range(1, int(block.max()) + 1) if (b % period == period - 1) != ((b - 1) % period == period - 1)]
    for e in edges:
        out[np.abs(t - e) < rule.guard_s] = "guard"
    return list(out)


def _check_field(track: PoseTrack, lanes: list[LaneGeometry], margin_m: float, where: str) -> None:
    if not len(track):
        return
    inside = 0
    dists = []
    for p in track.p[:: max(1, len(track) // 2000)]:
        k, _, _ = lane_of(lanes, p[:2], margin_m)
        inside += k >= 0
        dists.append(min(abs(g.locate(p[:2])[1]) for g in lanes))
    frac = inside / len(dists)
    if frac < 0.2:
        raise AnnotateError(
            f"{where}: only {100 * frac:.0f} % of the RTK drive lies in the field map's lanes (median distance to the "
            f"nearest lane centre line {np.median(dists):.1f} m): is it the field map of this vineyard?")


@dataclass
class AnnotateReport:
    frames_in_recording: int = 0
    written: int = 0
    skipped: dict = field(default_factory=dict)
    out: str = ""
    seconds: float = 0.0
    preview: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def read_drive(mcap, camera: str = "front"):
    """Pass 1 over a recording: the RTK fixes (decoded) and the stamps of the camera's frames."""
    from schemas import RGBD_TOPIC, RTK, DecodeError, decode, peek_header
    from vinenav.recording.mcapio import Recording, read_messages

    key = RGBD_TOPIC.key(cam=camera)
    fixes, stamps, bad = [], [], 0
    rec = Recording(mcap)
    for m in read_messages(mcap, rec):
        if m.key == RTK.key():
            try:
                fixes.append(decode(m.key, m.payload))
            except DecodeError:
                bad += 1
        elif m.key == key:
            try:
                stamps.append(peek_header(m.payload)[0])
            except DecodeError:
                bad += 1
    return fixes, np.array(stamps, np.int64), bad, rec


def _pass_one(mcap: str, fm, robot, camera: str, params: LabelParams, rep: AnnotateReport, field_path: str):
    """The drive's RTK pose track, its lanes and its frames' times (pass 1), checked."""
    from schemas import RGBD_TOPIC

    fixes, stamps, bad, rec = read_drive(mcap, camera)
    rep.frames_in_recording = len(stamps)
    if rec.problem:
        rep.warnings.append(f"{mcap}: {rec.problem}")
    if bad:
        rep.warnings.append(f"{bad} malformed messages were dropped")
    if not fixes:
        raise AnnotateError(f"{mcap}: no gps/rtk in the recording; annotation projects the RTK GNSS-INS path, "
                            "record it with the frames (vinenav collect)")
    if not len(stamps):
        raise AnnotateError(f"{mcap}: no {RGBD_TOPIC.key(cam=camera)} frames in the recording")
    track = PoseTrack.from_fixes(fixes, fm.enu, robot.ins.position, params.max_gap_s, params.max_std_m, params.smooth_s)
    if track.rejected:
        rep.warnings.append(f"{track.rejected} of {len(fixes)} RTK fixes were not RTK-grade (std > {params.max_std_m} m) "
                            "or invalid, and were not used")
    if len(track) < 2:
        raise AnnotateError(f"{mcap}: fewer than two usable RTK fixes")
    lanes = build_lanes(fm, track, params.step_m, params.lane_margin_m)
    _check_field(track, lanes, params.lane_margin_m, field_path)
    return track, lanes, stamps


def _choose(mcap: str, stamps, track, lanes, params: LabelParams, split: SplitRule, stride: int,
            rep: AnnotateReport) -> tuple[dict, Counter]:
    """Which frames are labelled (stride, a pose, a lane) and their split: {stamp: split}, skipped."""
    offset_ns = int(params.time_offset_s * 1e9)
    cand_t, cand_lane = [], []
    skipped = Counter()
    order = np.argsort(stamps, kind="stable")
    for j, i in enumerate(order):
        if j % stride:
            skipped["stride"] += 1
            continue
        pose = track.at(int(stamps[i]) - offset_ns)
        if pose is None:
            skipped["no RTK fix around the frame time"] += 1
            continue
        k, _, _ = lane_of(lanes, pose[0][:2], params.lane_margin_m)
        if k < 0:
            skipped["not in a lane (headland, turn)"] += 1
            continue
        cand_t.append(int(stamps[i]))
        cand_lane.append(lanes[k].lane.id)
    if split.rule == "lane":
        missing = [ln for ln in split.val_lanes if ln not in {g.lane.id for g in lanes}]
        if missing:
            raise AnnotateError(f"--val-lanes {','.join(missing)}: not in the field map")
    splits = assign_splits(np.array(cand_t, np.int64), cand_lane, split)
    chosen = {t: s for t, s in zip(cand_t, splits) if s != "guard"}
    skipped["train/val guard band"] = sum(s == "guard" for s in splits)
    gaps = skipped["no RTK fix around the frame time"]
    if gaps:
        rep.warnings.append(f"{gaps} frames have no RTK fix within {params.max_gap_s} s on both sides (gaps, or the "
                            "recording's ends) and were skipped")
    if not chosen:
        raise AnnotateError(f"{mcap}: no frame could be labelled ({dict(skipped)})")
    return chosen, skipped


class _Labeller:
    """Pass 2: each chosen frame labelled and written (shards, frames.jsonl, previews); the heatmap,
    shard write and preview on a worker thread (cv2 and file writes release the GIL), overlapping
    the next frame's read and decode, in a bounded window that keeps memory flat."""

    def __init__(self, out, robot, camera: str, lanes, track, params: LabelParams, label_scale: float,
                 shard_frames: int, rep: AnnotateReport):
        from collections import deque
        from concurrent.futures import ThreadPoolExecutor

        self.out, self.robot, self.camera, self.lanes, self.track = out, robot, camera, lanes, track
        self.params, self.label_scale, self.shard_frames, self.rep = params, label_scale, shard_frames, rep
        self.offset_ns = int(params.time_offset_s * 1e9)
        self.writer = self.heat = self.cam = None
        self.meta_f = open(out / "frames.jsonl", "w")
        self.n = 0
        self.counts = Counter()
        self.info: dict = {}
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="annotate")
        self.pending: deque = deque()

    def _store(self, rgb, depth, lab, rec_meta, with_preview) -> None:
        label = self.heat.render(lab.pieces)
        self.writer.append(rgb, depth, label)
        self.meta_f.write(json.dumps(rec_meta) + "\n")
        if with_preview:
            self.rep.preview.append(str(write_preview(self.out / "preview", rec_meta["i"], rgb, depth, label, lab,
                                                      rec_meta)))

    def _start(self, msg) -> None:
        from vinenav.recording.dataset import ShardWriter

        w, h = msg.rgb.width, msg.rgb.height
        lw, lh = max(1, round(w * self.label_scale)), max(1, round(h * self.label_scale))
        self.writer = ShardWriter(self.out, (w, h), (lw, lh), self.shard_frames)
        self.heat = HeatmapRenderer(lw, lh, self.params.sigma_for(lw), w, h)
        self.cam = CameraModel.of(msg.intrinsics, self.robot.cameras[self.camera])
        self.info = {"width": w, "height": h, "label_width": lw, "label_height": lh,
                     "sigma_px": self.params.sigma_for(lw), "intrinsics": msg.intrinsics.model_dump()}

    def frame(self, msg, spl: str, with_preview: bool, skipped: Counter) -> None:
        pose = self.track.at(msg.stamp_ns - self.offset_ns)
        if self.writer is None:
            self._start(msg)
        elif (msg.rgb.width, msg.rgb.height) != (self.writer.w, self.writer.h):
            skipped["size differs from the first frame"] += 1
            return
        lab = label_frame(self.cam, self.lanes, pose[0], pose[1], self.params)
        rgb = msg.rgb.array()
        if msg.rgb.encoding == "bgr8":
            rgb = rgb[:, :, ::-1]
        self.counts[(spl, lab.visible)] += 1
        n, sf = self.n, self.shard_frames
        rec_meta = {"i": n, "shard": n // sf, "row": n % sf, "stamp_ns": msg.stamp_ns,
                    "lane": self.lanes[lab.lane].lane.id,
                    "split": spl, "visible": lab.visible, "visible_px": round(lab.visible_px, 1),
                    "e_m": round(float(pose[0][0]), 3), "n_m": round(float(pose[0][1]), 3),
                    "u_m": round(float(pose[0][2]), 3), "roll_rad": round(float(pose[1][0]), 5),
                    "pitch_rad": round(float(pose[1][1]), 5), "yaw_rad": round(float(wrap_angle(pose[1][2])), 5),
                    "along_m": round(lab.along_m, 2), "offset_m": round(lab.offset_m, 3),
                    "heading_rad": round(lab.heading_rad, 5),
                    "path_px": [np.round(p, 1).tolist() for p in lab.pieces]}
        self.pending.append(self.pool.submit(self._store, rgb, msg.depth.array(), lab, rec_meta, with_preview))
        while len(self.pending) > 6:
            self.pending.popleft().result()
        self.n += 1

    def finish(self) -> None:
        while self.pending:
            self.pending.popleft().result()

    def close(self) -> list:
        self.pool.shutdown(wait=True)
        self.meta_f.close()
        return self.writer.close() if self.writer is not None else []


def annotate(mcap: str, field_path: str, out_dir: str, params: LabelParams | None = None,
             split: SplitRule | None = None, camera: str = "front", stride: int = 1, preview: int = 0,
             label_scale: float = 0.5, robot_path: str | None = None, shard_frames: int = 256,
             progress=None, clock=None) -> AnnotateReport:
    from pathlib import Path

    from schemas import RGBD_TOPIC, DecodeError, decode, peek_header
    from vinenav.hardware.robot import load_robot
    from vinenav.mapping.fieldmap import load_field_map
    from vinenav.recording.mcapio import read_messages
    from vinenav.runtime import MonotonicClock
    from vinenav.runtime.alloc import tune_allocator

    tune_allocator()  # frame-sized buffers reused instead of fresh pages for every chunk and frame
    params = params or LabelParams()
    split = split or SplitRule()
    clock = clock or MonotonicClock()
    t_start = clock.now_ns()
    say = progress or (lambda _msg: None)
    out = Path(out_dir)
    if out.exists() and any(out.iterdir()):
        raise AnnotateError(f"{out}: exists and is not empty; annotate into a new folder")
    if stride < 1:
        raise AnnotateError(f"--stride must be >= 1, got {stride}")
    robot = load_robot(robot_path)
    if camera not in robot.cameras:
        raise AnnotateError(f"camera {camera!r} is not in the robot description")
    fm = load_field_map(field_path)
    say(f"reading {mcap} (pass 1: gps/rtk and frame times)")
    rep = AnnotateReport(frames_in_recording=0, out=str(out))
    track, lanes, stamps = _pass_one(mcap, fm, robot, camera, params, rep, field_path)
    chosen, skipped = _choose(mcap, stamps, track, lanes, params, split, stride, rep)
    n_total = len(chosen)
    preview_at = set(np.linspace(0, n_total - 1, min(preview, n_total)).round().astype(int).tolist()) if preview else set()

    out.mkdir(parents=True, exist_ok=True)
    key = RGBD_TOPIC.key(cam=camera)
    seen: set[int] = set()
    say(f"labelling {n_total} frames (pass 2)")
    t_pass = clock.now_ns()
    lab = _Labeller(out, robot, camera, lanes, track, params, label_scale, shard_frames, rep)
    try:
        for m in read_messages(mcap):
            if m.key != key:
                continue
            try:
                stamp = peek_header(m.payload)[0]  # frames not chosen (stride, headland) are never decoded
                spl = chosen.get(stamp)
                if spl is None or stamp in seen:
                    continue
                msg = decode(m.key, m.payload)
            except DecodeError:
                continue
            seen.add(msg.stamp_ns)
            before = lab.n
            lab.frame(msg, spl, lab.n in preview_at, skipped)
            if lab.n != before and lab.n % 500 == 0:
                dt = (clock.now_ns() - t_pass) / 1e9
                say(f"  {lab.n}/{n_total} frames, {lab.n / dt:.0f} frames/s")
        lab.finish()
    finally:
        shards = lab.close()
    n = lab.n
    skipped["duplicate or undecodable"] = n_total - n - skipped["size differs from the first frame"]
    rep.written = n
    rep.skipped = {k: v for k, v in skipped.items() if v}
    _write_index(out, mcap, field_path, camera, robot, lab.info, params, stride, split, n, lab.counts, len(stamps),
                 rep.skipped, shards, lanes)
    rep.seconds = (clock.now_ns() - t_start) / 1e9
    return rep


def _write_index(out, mcap, field_path, camera, robot, info, params, stride, split, n, counts, in_recording,
                 skipped, shards, lanes) -> None:
    """``dataset.json``: what the dataset is, where it came from, how it was made, what it holds."""
    from vinenav.recording.dataset import FORMAT

    index = {
        "format": FORMAT, "source": str(mcap), "field": str(field_path), "camera": camera,
        "robot": robot.name, "mount": robot.cameras[camera].model_dump(), **info,
        "params": {k: getattr(params, k) for k in params.__dataclass_fields__},
        "stride": stride, "split": {**{k: getattr(split, k) for k in split.__dataclass_fields__}, "describe": split.describe()},
        "frames": n, "counts": {f"{s}{'' if v else '_out_of_view'}": c for (s, v), c in sorted(counts.items())},
        "frames_in_recording": in_recording, "skipped": skipped, "shards": shards,
        "lanes": {g.lane.id: {"height_coverage": round(g.covered, 3)} for g in lanes},
    }
    (out / "dataset.json").write_text(json.dumps(index, indent=1, default=list) + "\n")


def write_preview(folder, i: int, rgb: np.ndarray, depth_mm: np.ndarray, label: np.ndarray, lab: FrameLabel,
                  meta: dict):
    """image | heatmap over the image with the projected path | depth."""
    from pathlib import Path

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    h, w = rgb.shape[:2]
    bgr = np.ascontiguousarray(rgb[:, :, ::-1])
    lab_full = cv2.resize(label, (w, h), interpolation=cv2.INTER_LINEAR)
    col = cv2.applyColorMap(lab_full, cv2.COLORMAP_JET)
    a = (lab_full.astype(np.float32) / 255.0 * 0.6)[:, :, None]
    over = (bgr * (1 - a) + col * a).astype(np.uint8)
    for p in lab.pieces:
        cv2.polylines(over, [np.round(p * 4).astype(np.int32).reshape(-1, 1, 2)], False, (0, 0, 255), 1, cv2.LINE_AA, 2)
    d = cv2.applyColorMap((np.clip(depth_mm / 10000.0, 0, 1) * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    d[depth_mm == 0] = 0
    img = np.hstack([bgr, over, d])
    text = (f"#{i} {meta['lane']} {meta['split']}  offset {meta['offset_m']:+.2f} m  heading "
            f"{math.degrees(meta['heading_rad']):+.1f} deg" + ("" if lab.visible else "  LANE OUT OF VIEW"))
    cv2.putText(img, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
    path = folder / f"frame_{i:05d}.png"
    cv2.imwrite(str(path), img)
    return path


def run_annotate(args) -> int:
    """``vinenav annotate``: the command line around ``annotate``."""
    import os
    import sys

    from vinenav.mapping.fieldmap import FieldMapError
    from vinenav.runtime import MonotonicClock

    clock = MonotonicClock()

    def say(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    params = LabelParams(sigma_px=args.sigma_px, time_offset_s=args.time_offset_ms / 1000.0)
    split = SplitRule(rule=args.split, val_fraction=args.val_fraction, segment_s=args.segment_s,
                      val_lanes=tuple(x.strip() for x in args.val_lanes.split(",") if x.strip()))
    if split.rule == "lane" and not split.val_lanes:
        say("vinenav annotate: --split lane needs --val-lanes, e.g. --val-lanes L3")
        return 2
    if not os.path.isfile(args.recording):
        say(f"vinenav annotate: no such recording: {args.recording}")
        return 2
    try:
        rep = annotate(args.recording, args.field, args.output, params, split, args.camera, args.stride,
                       args.preview, args.label_scale, args.robot, progress=say, clock=clock)
    except (AnnotateError, FieldMapError, ValueError) as e:
        say(f"vinenav annotate: {e}")
        return 2
    for w in rep.warnings:
        say(f"warning: {w}")
    print(f"annotated {rep.written} of {rep.frames_in_recording} frames in {rep.seconds:.1f} s "
          f"({rep.written / max(rep.seconds, 1e-9):.0f} frames/s) -> {rep.out}")
    if rep.skipped:
        print("skipped: " + ", ".join(f"{v} {k}" for k, v in rep.skipped.items()))
    if rep.preview:
        print(f"preview: {len(rep.preview)} overlays in {os.path.dirname(rep.preview[0])}")
    from vinenav.recording.dataset import Dataset

    print(Dataset(rep.out).summary())
    return 0


# ---------------------------------------------------------------------------- the command line


def arguments_annotate(s: argparse.ArgumentParser) -> None:
    s.add_argument("recording", help="RUN.mcap from vinenav collect")
    s.add_argument("--field", required=True, help="FIELD.geojson of the vineyard")
    s.add_argument("-o", "--output", required=True, help="DATASET folder (new or empty)")
    s.add_argument("--preview", type=int, default=0, metavar="N", help="write N overlay PNGs to DATASET/preview/")
    s.add_argument("--stride", type=int, default=2,
                   help="keep every Nth frame (default 2: 7.5 frames/s, consecutive frames at 15 Hz are near copies)")
    s.add_argument("--split", choices=["segment", "lane"], default="segment",
                   help="train/val split by time segment (default) or by lane")
    s.add_argument("--val-fraction", type=float, default=0.2, help="segment split: share of validation blocks")
    s.add_argument("--segment-s", type=float, default=20.0, help="segment split: block length in seconds")
    s.add_argument("--val-lanes", default="", help="lane split: validation lane ids, e.g. L3")
    s.add_argument("--time-offset-ms", type=float, default=0.0, help="camera clock minus GNSS clock")
    s.add_argument("--sigma-px", type=float, default=15.0, help="label Gaussian sigma at 640 px width (default 15)")
    s.add_argument("--label-scale", type=float, default=0.5,
                   help="label resolution relative to the image (default 0.5: the network's heatmap)")
    s.add_argument("--camera", default="front", choices=["front", "back", "left", "right"])
    s.add_argument("--robot", help="robot description YAML (default: the packaged Husky)")
