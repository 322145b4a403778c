"""Is the path right? A calibrated probability, and the gates that turn strange frames into "no path".

The network's own confidence (path.py: the mean row peak, the rows kept, the share of points on
the line) says how strongly it sees *a* path, not whether the path is the lane's: on real frames
of a headland or a road it draws a confident straight line ahead. Here each found path gets
features that tell a lane the network knows from a frame unlike anything it was trained on:

- ``confidence``, ``rows`` (share of heatmap rows kept), ``peak`` (their mean peak value);
- **flip agreement**: the network run again on the left-right mirrored frame, its heatmap
  mirrored back and its path extracted the same way. A lane seen is mirrored with the image; a
  guess is not (``flip_heading_deg``, ``flip_offset_m``, ``flip_corr`` of the two heatmaps).
  Disagreeing by more than a wrong path is off (5 deg, 0.25 m) is a refusal outright: one of
  the two is wrong;
- **turn agreement** (``yaw_err_deg``): the frame turned by 8 deg about the vertical through the
  camera's centre (an exact homography for a rotation), toward the path, and run again: a lane
  seen turns with the view by just as much, a guess of the network's does not. The mirrored
  pass cannot tell a guess straight ahead (its own mirror image) from a lane; this can. One more
  pass of the network, made only when the calibration uses the feature. A turned path further
  from the view's turn than a wrong path is off (5 deg) is a refusal outright (``turn_refuses``:
  the same path drawn whatever the view);
- ``spread``: how much of each row's heatmap mass lies near its peak (one sharp ridge or a haze);
- ``residual``: how far the row peaks lie from the image line, per image width;
- ``extent``: how far along the ground the path reaches (of 12 m);
- ``depth_valid``: the share of the frame with depth (none on a D435 in the sun, none on a
  colour-only camera): the calibration learns how far colour alone is to be trusted;
- ``abs_heading_deg``, ``abs_offset_m``: where the path lies (a lane seen steeply from a
  headland is harder than the one the robot stands in);
- ``novelty``: how unlike the training frames the frame is to the network's encoder
  (model/novelty.py; not from the heatmap): a confident path on a frame unlike anything trained
  on is not to be believed.

A logistic model of these features (each held to the direction it may move p_right in; with
``vinenav calibrate --model quadratic`` their pairwise products too), fitted by ``vinenav
calibrate`` on simulated vineyards held out from training (calibration seeds 800000-899999),
gives ``p_right``: the probability that the path is right, heading within 3 deg and offset
within 0.15 m of a lane in view. The same run derives, over the views the navigator takes a
front or back path in, the acceptance floor (the lowest ``p_right`` above which at most 0.3 % of
the accepted paths on the held-out vineyards are wrong: heading off by more than 5 deg or offset
by more than 0.25 m, or no lane there at all) and the slow-down (the lowest ``p_right`` above which at most
5 % are not right). Colour-only frames (depth on under ``COLOUR_ONLY_BELOW`` of the frame) have
a model and levels of their own (``Calibration.colour``). Both levels travel with every path
message, so the planner refuses and slows by the calibration (and regime) of the weights and the
frame that made the path. The calibration lives beside the weights as
``<weights>.calibration.json`` and names the weights' sha256: weights retrained without a new
calibration run uncalibrated (the navigator's constant floor, a warning at start).
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path as FsPath

import numpy as np

from vinenav.model.path import median

log = logging.getLogger("vinenav.quality")

FEATURES = ("confidence", "rows", "peak", "flip_heading_deg", "flip_offset_m", "flip_corr", "spread", "residual",
            "extent", "depth_valid", "abs_heading_deg", "abs_offset_m", "yaw_err_deg", "novelty")
RIGHT = {"heading_deg": 3.0, "offset_m": 0.15}  # what p_right is the probability of
WRONG = {"heading_deg": 5.0, "offset_m": 0.25}  # a path this far off (or with no lane there) is wrong
FLIP_MISSING_DEG, FLIP_MISSING_M = 30.0, 1.0  # the mirrored frame found no path
YAW_TEST_DEG = 8.0  # the turned pass turns the view by this
YAW_MISSING_DEG = 8.0  # the turned frame found no path: as far off as not turning at all
# depth on less of the frame than this: the colour-only regime (a colour camera, a D435 in the
# sun), with a model and levels of its own where the calibration has them (``Calibration.colour``)
COLOUR_ONLY_BELOW = 0.05
NOVELTY_MAX = 20.0  # a frame this unlike the training (novelty.py) or more: all the same
# the calibration's novelty ceiling: the novelty under which this share of its fitted paths lay.
# Beyond it the calibration has (nearly) never seen a frame, so it cannot say a path is right there
# and every path is refused, however confident (``Calibration.novelty_max``)
NOVELTY_CEILING_QUANTILE = 0.995
# ... but never under this: a frame within 1.5 times the training frames' own 95th-percentile
# distance (novelty 1) is like the frames the network learnt from, whatever the calibration met (a
# calibration on one field's held-out drive meets frames nearer the training's centre than the
# augmented training frames themselves, and would refuse frames as new as a training frame)
NOVELTY_CEILING_MIN = 1.5
# the reason a path beyond the ceiling is refused with (model/infer.py), its figures after it in
# brackets; the planner tells a field unlike the training by it (autonomy/refusals.py)
NOVELTY_REFUSAL = "refused: the frame is unlike any the calibration judged"


def features(path, heat: np.ndarray, path_flip, heat_flip: np.ndarray | None, depth_mm: np.ndarray | None,
             split_gap_px: int = 6, yaw_err_deg: float | None = None,
             novelty: float | None = None) -> dict[str, float]:
    """The features of one found ``path`` (in the heatmap's input pixels) and its mirrored twin;
    ``yaw_err_deg`` from the turned pass where it was made (left out otherwise); ``novelty`` of the
    frame where the weights have its statistics (0 otherwise: a calibration fitted without them
    holds the feature to 0, and weights whose calibration uses it refuse to start without them)."""
    h, w = heat.shape
    if path_flip is not None and path_flip.found:
        dh = abs(math.degrees(path.heading_rad - path_flip.heading_rad))
        dh = min(dh, 180.0 - dh)
        do = abs(path.offset_m - path_flip.offset_m)
    else:
        dh, do = FLIP_MISSING_DEG, FLIP_MISSING_M
    if heat_flip is not None:
        a, b = float(np.std(heat)), float(np.std(heat_flip))
        corr = float(np.corrcoef(heat.ravel(), heat_flip.ravel())[0, 1]) if a > 1e-9 and b > 1e-9 else 0.0
    else:  # no mirrored pass made (its features held from an earlier frame's: infer.py)
        corr = 0.0
    rows = np.clip(np.round((np.asarray(path.v_px) + 0.5) / 2 - 0.5).astype(int), 0, h - 1)
    cols = np.clip(np.round((np.asarray(path.u_px) + 0.5) / 2 - 0.5).astype(int), 0, w - 1)
    g = max(2, round(split_gap_px * w / 80))
    if len(rows):
        jj = np.arange(w)[None, :]
        r = heat[rows]
        near = np.where(np.abs(jj - cols[:, None]) <= g, r, 0.0).sum(axis=1)
        spread = float(np.mean(near / np.maximum(r.sum(axis=1), 1e-9)))
        u, v = np.asarray(path.u_px, float), np.asarray(path.v_px, float)
        resid = median(np.abs(u - (path.image_slope * v + median(u - path.image_slope * v)))) / (2 * w)
    else:
        spread, resid = 0.0, 1.0
    bev = np.asarray(path.bev)
    extent = float(np.ptp(bev[:, 0])) / 12.0 if len(bev) >= 2 else 0.0
    dv = float(np.mean(np.asarray(depth_mm) > 0)) if depth_mm is not None and np.size(depth_mm) else 0.0
    return {"confidence": float(path.confidence), "rows": float(len(rows) / h), "peak": float(np.mean(path.score)) if len(path.score) else 0.0,
            "flip_heading_deg": float(min(dh, FLIP_MISSING_DEG)), "flip_offset_m": float(min(do, FLIP_MISSING_M)),
            "flip_corr": corr, "spread": spread, "residual": min(resid, 1.0), "extent": min(extent, 1.0), "depth_valid": dv,
            "abs_heading_deg": abs(math.degrees(path.heading_rad)), "abs_offset_m": min(abs(path.offset_m), 5.0),
            **({} if yaw_err_deg is None else {"yaw_err_deg": float(min(yaw_err_deg, 30.0))}),
            "novelty": float(min(novelty, NOVELTY_MAX)) if novelty is not None else 0.0}


def judge(heading: float, offset: float, truths: list[tuple[float, float]]) -> tuple[bool, bool, float, float]:
    """(right, wrong, heading error deg, offset error m) of a found path against the lanes in view."""
    best = (math.inf, math.inf)
    for th, off in truths:
        dh = abs(math.degrees((heading - th + math.pi / 2) % math.pi - math.pi / 2))
        do = abs(offset - off)
        if dh / WRONG["heading_deg"] + do / WRONG["offset_m"] < best[0] / WRONG["heading_deg"] + best[1] / WRONG["offset_m"]:
            best = (dh, do)
    dh, do = best
    right = dh <= RIGHT["heading_deg"] and do <= RIGHT["offset_m"]
    wrong = not (dh <= WRONG["heading_deg"] and do <= WRONG["offset_m"])
    return right, wrong, dh, do


def vector(f: dict[str, float], names=FEATURES) -> np.ndarray:
    return np.array([f[n] for n in names], dtype=np.float64)


def sha256_of(path: str | FsPath) -> str:
    return hashlib.sha256(FsPath(path).read_bytes()).hexdigest()


def calibration_path(weights: str | FsPath) -> FsPath:
    w = FsPath(weights)
    return w.with_name(w.stem + ".calibration.json")


def quadratic_terms(n: int) -> list[list[int]]:
    """The terms of a second-order model of n standardized features: each one, then every
    product of two (squares included)."""
    from itertools import combinations_with_replacement

    return [[i] for i in range(n)] + [list(t) for t in combinations_with_replacement(range(n), 2)]


def expand(z: np.ndarray, terms: list[list[int]]) -> np.ndarray:
    """The design matrix of ``terms`` for standardized features ``z`` (rows: samples)."""
    z = np.atleast_2d(z)
    return np.column_stack([np.prod(z[:, t], axis=1) for t in terms])


@dataclass
class Calibration:
    """A fitted logistic model of the features (standardized, then the ``terms``: single features
    and products of two), and the floor and slow-down derived from it."""

    features: list[str]
    mean: list[float]
    scale: list[float]
    coef: list[float]
    intercept: float
    floor: float
    slow_below: float
    terms: list[list[int]] = field(default_factory=list)  # empty: one linear term per feature
    lo: list[float] = field(default_factory=list)  # the range each feature had in the fit: a frame
    hi: list[float] = field(default_factory=list)  # beyond it is clipped to it (no extrapolation)
    weights_sha256: str = ""
    right: dict = field(default_factory=lambda: dict(RIGHT))
    wrong: dict = field(default_factory=lambda: dict(WRONG))
    fitted_on: dict = field(default_factory=dict)
    validation: dict = field(default_factory=dict)
    format: str = "vinenav-calibration/1"
    # the colour-only regime's own model, floor and slow-down (frames with depth on less than
    # COLOUR_ONLY_BELOW of them): its wrong paths are not those of a frame with depth
    colour: Calibration | None = None
    # frames more novel than this (model/novelty.py) lie beyond what the calibration was fitted on:
    # their paths are refused outright (p_right 0). 0: no ceiling (weights without novelty statistics)
    novelty_max: float = 0.0

    def regime(self, f: dict[str, float]) -> Calibration:
        """The calibration that judges a path of these features: the colour-only one for a frame
        (nearly) without depth where there is one, this one otherwise."""
        if self.colour is not None and f.get("depth_valid", 1.0) < COLOUR_ONLY_BELOW:
            return self.colour
        return self

    def beyond(self, f: dict[str, float]) -> bool:
        """Is the frame of these features more novel than any the calibration (of its regime) can
        judge (``novelty_max``)?"""
        reg = self.regime(f)
        return reg.novelty_max > 0 and float(f.get("novelty", 0.0)) > reg.novelty_max

    def probability(self, f: dict[str, float]) -> float:
        """p_right of a found path's features: 0 when the mirrored pass disagrees by more than
        what counts as a wrong path (one of the two is wrong), the turned pass's path did not turn
        with the view (``turn_refuses``) or the frame is more novel than the
        calibration was fitted on (``beyond``); the model (of the frame's regime) otherwise, each
        feature clipped to the range it had in the fit (a quadratic model must not extrapolate)."""
        reg = self.regime(f)
        if reg is not self:
            return reg.probability(f)
        if (mirror_refuses(f.get("flip_heading_deg", 0.0), f.get("flip_offset_m", 0.0))
                or turn_refuses(f.get("yaw_err_deg", 0.0)) or self.beyond(f)):
            return 0.0
        v = vector(f, self.features)
        if self.lo and self.hi:
            v = np.clip(v, self.lo, self.hi)
        x = (v - np.asarray(self.mean)) / np.asarray(self.scale)
        if self.terms:
            x = expand(x, self.terms)[0]
        z = float(np.dot(self.coef, x) + self.intercept)
        return float(1.0 / (1.0 + math.exp(-max(-30.0, min(30.0, z)))))  # under 1: a floor of 1 refuses all

    def save(self, path: str | FsPath) -> FsPath:
        p = FsPath(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(asdict(self), indent=1) + "\n")
        return p

    @classmethod
    def load(cls, path: str | FsPath) -> Calibration:
        try:
            d = json.loads(FsPath(path).read_text())
        except (OSError, ValueError) as e:
            raise ValueError(f"{path}: not a calibration file ({e})") from None
        if not isinstance(d, dict) or d.get("format") != "vinenav-calibration/1":
            raise ValueError(f"{path}: field 'format' is not vinenav-calibration/1")
        colour = d.get("colour")
        if colour is not None:
            if not isinstance(colour, dict):
                raise ValueError(f"{path}: field 'colour' is not a calibration")
            d = {**d, "colour": cls._of(colour, f"{path}: field 'colour'")}
        return cls._of(d, str(path))

    @classmethod
    def _of(cls, d: dict, path: str) -> Calibration:
        for k in ("features", "mean", "scale", "coef", "intercept", "floor", "slow_below"):
            if k not in d:
                raise ValueError(f"{path}: field '{k}' missing")
        unknown = set(d["features"]) - set(FEATURES)
        if unknown:
            raise ValueError(f"{path}: field 'features': unknown {sorted(unknown)}")
        n = len(d["features"])
        terms = d.get("terms") or []
        if not (n == len(d["mean"]) == len(d["scale"])) or len(d["coef"]) != (len(terms) if terms else n):
            raise ValueError(f"{path}: features, mean, scale, terms and coef differ in length")
        if any(len(d.get(k) or [0] * n) != n for k in ("lo", "hi")):
            raise ValueError(f"{path}: fields 'lo' and 'hi' need one value per feature")
        if any(not t or any(not isinstance(i, int) or not 0 <= i < n for i in t) for t in terms):
            raise ValueError(f"{path}: field 'terms': each term lists feature indices 0..{n - 1}")
        if not 0.0 <= float(d.get("novelty_max", 0.0)) <= NOVELTY_MAX:
            raise ValueError(f"{path}: field 'novelty_max' = {d['novelty_max']} is not within 0..{NOVELTY_MAX:g}")
        for k in ("floor", "slow_below"):
            if not 0.0 <= float(d[k]) <= 1.0:
                raise ValueError(f"{path}: field '{k}' = {d[k]} is not within 0..1")
        if d.get("colour") is not None and not isinstance(d["colour"], Calibration):
            raise ValueError(f"{path}: field 'colour' is not a calibration")
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})


def load_for(weights: str | FsPath) -> Calibration | None:
    """The calibration beside ``weights`` when it was made for them (sha256), else None (with a
    warning when one exists for other weights)."""
    p = calibration_path(weights)
    if not p.is_file():
        return None
    cal = Calibration.load(p)
    if cal.weights_sha256 and cal.weights_sha256 != sha256_of(weights):
        log.warning("%s was made for other weights (sha256 %s...): %s runs uncalibrated", p.name,
                    cal.weights_sha256[:12], FsPath(weights).name)
        return None
    return cal


def turn_refuses(yaw_err_deg):
    """The turned pass found a path that did not turn with the view: its heading further from the
    view's turn (``YAW_TEST_DEG``) than a wrong path is off. A lane seen turns with the view; a
    guess drawn straight ahead, the network's habit rather than the lane, stays where it was.
    A turned view that found no path (``YAW_MISSING_DEG``: it may have turned the lane out of
    sight) is left to the model, and so is a pass not made (nan). Scalars or arrays."""
    y = np.nan_to_num(np.asarray(yaw_err_deg, dtype=float), nan=0.0)
    return (y > WRONG["heading_deg"]) & (y != YAW_MISSING_DEG)


def mirror_refuses(flip_heading_deg, flip_offset_m):
    """The mirrored pass disagrees by more than a wrong path is off: one of the two is wrong.
    Scalars or arrays."""
    return (np.asarray(flip_heading_deg) > WRONG["heading_deg"]) | (np.asarray(flip_offset_m) > WRONG["offset_m"])


# weights without a calibration: the navigator drives on a found path from this confidence
UNCALIBRATED_FLOOR = 0.1


def taken_confidence(path) -> float:
    """The confidence the navigator judges a path by: ``p_right`` where its weights are
    calibrated, the network's own otherwise."""
    p = getattr(path, "p_right", None)
    return float(path.confidence if p is None else p)


def acceptance_floor(cal: Calibration | None, path=None) -> float:
    """The floor the navigator accepts paths from: the one a calibrated ``path`` carries (of the
    regime it was judged in), else the calibration's, or for uncalibrated weights the constant
    ``UNCALIBRATED_FLOOR`` (``NavParams.min_confidence``)."""
    if path is not None and getattr(path, "p_right", None) is not None:
        return float(path.floor)
    return UNCALIBRATED_FLOOR if cal is None else float(cal.floor)


def accepted(msg) -> bool:
    """A found path the calibration of its weights does not refuse (``DetectedPath`` or ``Path``);
    uncalibrated paths (``p_right`` None) are left to the navigator's constant floor."""
    p = getattr(msg, "p_right", None)
    return p is None or p >= getattr(msg, "floor", 0.0)


def usable(msg, min_confidence: float = UNCALIBRATED_FLOOR) -> bool:
    """The one judgement of a path that every consumer makes (the lane state machine, the lane
    tracker's steering, the planner without a field): a valid path, found, at or above the
    constant floor ``min_confidence`` (``NavParams.min_confidence``, for uncalibrated weights),
    and not refused by its calibration (``accepted``)."""
    return (msg is not None and bool(getattr(msg, "valid", True)) and bool(msg.found)
            and msg.confidence >= min_confidence and accepted(msg))


def unsure(msg) -> bool:
    """Accepted, but below the calibration's slow-down: the robot goes slower on it."""
    p = getattr(msg, "p_right", None)
    return p is not None and p < getattr(msg, "slow_below", 0.0)
