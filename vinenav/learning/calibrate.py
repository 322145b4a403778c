"""``vinenav calibrate [--weights W] [--vineyards K] -o runs/calibrate``: the path confidence made
to mean something (model/quality.py).

On K simulated vineyards drawn from the calibration seeds (800000 on: never trained on, never
benchmarked) the robot turns 360 deg in place at each of ``--places`` (``PLACES``): mid-lane in
the middle lane, 4 m before that lane's end (the headland fills the view), in the outer lane (the
field's edge; these three by default), half a lane outside the first vine line (vines on one
side only: ``outside``) and mid-lane 0.35 m off the centre line (``off``: a path drawn straight
ahead of the robot is right on the centre line and 0.35 m off here).
Every front frame is run twice, with depth as rendered and with depth all zeros (a D435 in the
sun, a colour-only camera), and every found path is compared with the lanes in view: **right**
when a lane's centre line is within 3 deg of heading and 0.15 m of offset, **wrong** when none is
within 5 deg and 0.25 m (or no lane is in view at all); a lane is in view when the middle half of
its corridor is (``lanes_in_view``). The first two thirds of the vineyards fit a logistic model of
the path's features to "right"; the last third, held out, gives the reliability diagram and the
navigator's two levels, over the views the navigator takes a front or back path in: facing along
a lane within 30 deg (the tracking states, and the end of the turn in, square to the lanes; in
the turns and the transit the side cameras steer).

Frames with depth and colour-only frames (depth on under ``COLOUR_ONLY_BELOW`` of the frame: a
colour camera, a D435 in the sun) get a model and two levels each (``--one-floor``: one for
both): without depth the network's confident wrong paths are others (a lane seen 20 deg turned
taken for one nearly straight ahead, as sure of it as of a lane it sees right), and one floor
set over both would be set by them for the robot with depth too.

The model (``--model``): **monotone** (the default) is a logistic regression of the
standardized features with each coefficient held to the direction the feature may move
p_right in (``MONOTONE``: a stronger, more mirror- and turn-consistent, straighter, longer path
nearer the robot's lane is never less likely right); **quadratic** adds every product of two
features (scikit-learn, L2 with C = 0.3). The quadratic one fits the simulated vineyards as well,
but on frames unlike them its products turn round: on the real frames it put right paths of
0.83 confidence at p_right 0.14 and a false one at 0.76.

- the **acceptance floor**: the lowest p_right from which on at most 0.3 % of the accepted paths
  are wrong (``WRONG_SHARE``; the share judged over at least ``MIN_ABOVE`` paths: one wrong
  among the top ten is not 10 %; where the top ``MIN_ABOVE`` are already over it, 1: every path
  refused);
- the **slow-down**: the lowest p_right from which on at most 5 % are not right.

Writes ``<weights>.calibration.json`` beside the weights (or ``--out``), the features of every
frame (``frames-SEED-PLACE.npz``: a stopped run resumes) and ``reliability.png`` under ``-o``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vinenav import cliargs
from vinenav.learning.negatives import mounts_argument
from vinenav.model.quality import (
    COLOUR_ONLY_BELOW,
    FEATURES,
    NOVELTY_CEILING_MIN,
    NOVELTY_CEILING_QUANTILE,
    RIGHT,
    WRONG,
    Calibration,
    calibration_path,
    expand,
    judge,
    mirror_refuses,
    quadratic_terms,
    sha256_of,
    turn_refuses,
    vector,
)

WRONG_SHARE = 0.003  # at most this share of the accepted paths wrong, from the floor on (1 in 333)
NOT_RIGHT_SHARE = 0.05  # at most this share not right, from the slow-down on
LOWEST_FLOOR = 0.2  # never wrong: still no path from below this
REFUSE_ALL = 1.0  # no level keeps to the share: every path of the regime refused (p_right < 1 always)
MIN_ABOVE = 100  # a share is judged over at least this many paths (the top few say nothing yet)

# the direction each feature may move p_right in (the monotone model): a path the network sees
# more strongly, that its mirrored pass agrees with more, that lies straighter, reaches further
# and lies nearer the robot's own lane can only be more likely right; 0: either way
MONOTONE = {"confidence": 1, "rows": 1, "peak": 1, "flip_heading_deg": -1, "flip_offset_m": -1, "flip_corr": 1,
            "spread": 1, "residual": -1, "extent": 1, "depth_valid": 0, "abs_heading_deg": -1, "abs_offset_m": -1,
            "yaw_err_deg": -1, "novelty": -1}
MODELS = ("monotone", "quadratic")
# the views the navigator takes a front or back path in: facing along a lane within this (the
# tracking states, and the end of the turn in, square to the lanes); the floor is set on them
DOMAIN_DEG = 30.0
# where the robot turns in place in each vineyard: mid-lane in the middle lane, 4 m before that
# lane's end (the headland fills the view), in the outer lane (the field's edge), and half a lane
# outside the first vine line (vines on one side only: a strip beside a vine line is no lane)
# and, with "off", mid-lane in the middle lane 0.35 m off its centre line (left in even seeds, right in
# odd ones): a network that draws its path straight ahead of the robot is right on the centre line
# and 0.35 m off here; with "entry", 1.5 m before the middle lane's start in the headland and 0.2 m
# off its centre line (the lane entrance, where a turn in ends)
PLACES = ("mid", "end", "outer", "outside", "off", "entry")
OFF_CENTRE_M = 0.35
# "entry": this far before the middle lane's start, in the headland, where a turn in ends, and this
# far off the centre line (left in even seeds, right in odd ones): where the turn in leaves the
# robot (the demo's lane 5: 0.18 m off), the centre-line places never stand
ENTRY_M, ENTRY_OFF_M = 1.5, 0.2
# the packaged calibration's: the strip outside the first vine line among them, since a strip
# beside one vine line looks to the features like a lane (docs/perception.md: "What it cannot
# tell"); weights trained on such strips keep floors there that they still drive on (0.93 / 0.90)
DEFAULT_PLACES = ("mid", "end", "outer", "outside")
# how the collected frames were judged (lanes_in_view): frames judged otherwise are collected again
LABELS = "corridor-in-view/2"
# a held-out look is run with depth as rendered and colour only (depth zeroed): the colour-only
# regime, the one of real colour cameras, must meet frames unlike the training as well, or its
# novelty ceiling is the rendered frames' and every real frame lies beyond it
LOOK_REGIMES = 2


def lanes_in_view(field, spec, xf: float, yf: float, psi: float, hfov_rad: float,
                  min_visible_m: float = 2.0) -> list[tuple[float, float]]:
    """(heading, offset) in base_link of every lane the front camera sees: at least
    ``min_visible_m`` (1-12 m ahead, inside the field of view) of its centre line or of a line
    a quarter of the lane's width to either side of it (the middle half of the corridor: turned
    by half the field of view, the robot's own centre line runs along the image's edge while the
    lane between its rows is in plain view). A lane's line is taken on past its end by 3 m: into
    the headland, the path along the lane is still the lane's."""
    out = []
    c, s = math.cos(psi), math.sin(psi)
    if abs(c) < math.cos(math.radians(60)):
        return out  # the lanes run across the view: no path along one
    theta = (-psi + math.pi / 2) % math.pi - math.pi / 2
    xs = np.arange(-3.0, spec.line_length_m + 3.01, 0.5)
    for j in range(spec.lanes):
        yc = field.lane_center_y(j)
        for side in (0.0, -0.25, 0.25):
            dx, dy = xs - xf, yc + side * spec.lane_width_m - yf
            xr, yr = c * dx + s * dy, -s * dx + c * dy
            vis = (xr > 1.0) & (xr < 12.0) & (np.abs(np.arctan2(yr, xr)) < hfov_rad / 2)
            if vis.sum() * 0.5 >= min_visible_m:
                out.append((theta, (yc - yf) / c))
                break
    return out


def add_judged(rows: dict[str, list], path, truths: list[tuple[float, float]]) -> None:
    """One frame's path into ``rows``: its features (NaN when none was found) and how it is judged
    against the lanes in view (right, wrong, heading and offset errors)."""
    if path.found:
        r, w, dh, do = judge(path.heading_rad, path.offset_m, truths)
        rows["x"].append(vector(path.features))
    else:
        r, w, dh, do = False, False, math.nan, math.nan
        rows["x"].append(np.full(len(FEATURES), np.nan))
    rows["right"].append(r)
    rows["wrong"].append(w)
    rows["herr"].append(dh)
    rows["oerr"].append(do)


def place_of(field, spec, name: str) -> tuple[float, float]:
    """Field point (x along the lanes, y across) of one of the ``PLACES`` of a vineyard."""
    L, mid = spec.line_length_m, spec.lanes // 2
    if name == "mid":
        return L / 2, field.lane_center_y(mid)
    if name == "end":
        return L - 4.0, field.lane_center_y(mid)
    if name == "outer":
        return L * 0.3, field.lane_center_y(0)
    if name == "outside":  # half a lane beyond the first vine line: vines on one side only
        return L * 0.5, 2.0 * float(field.line_y[0]) - field.lane_center_y(0)
    if name == "entry":  # the middle lane's entrance, in the headland, off the centre line as a turn in leaves it
        d = min(ENTRY_OFF_M, spec.lane_width_m / 2 - 0.6)
        return -ENTRY_M, field.lane_center_y(mid) + (d if spec.seed % 2 == 0 else -d)
    if name == "off":  # mid-lane, off the centre line (clear of the vines in a narrow lane)
        d = min(OFF_CENTRE_M, spec.lane_width_m / 2 - 0.6)
        return L * 0.6, field.lane_center_y(mid) + (d if spec.seed % 2 == 0 else -d)
    raise ValueError(f"place {name!r} is not one of {', '.join(PLACES)}")


@dataclass(frozen=True)
class Draws:
    """What a calibration's frames are drawn with beyond the vineyards' own looks."""

    looks_every: int = 0  # every N-th frame also in a held-out look (0: none)
    mounts: float = 0.0  # this share of the vineyards seen from another robot's front camera mount


def collect_vineyard(seed: int, model, size=(320, 240), rate_radps: float = 0.5, say=print,
                     places: tuple[str, ...] = PLACES, draws: Draws = Draws()) -> dict[str, np.ndarray]:
    """Features and judgements of every found path in the in-place turns of one vineyard, at
    each of ``places`` (``place`` holds the index in ``PLACES``). With ``looks_every`` N, every
    N-th frame is also run in a look no training drew (model/style.py ``held_out_look``: other
    texture families and camera pipeline, depth as rendered and zeroed; ``look`` 1): what a frame unlike the
    training gives, so that the fit learns what the novelty score says of it. With ``mounts`` a
    share of the vineyards is seen from another robot's camera (``learning/negatives.py``
    ``robot_with_mount``): paths judged in that camera's geometry."""
    from vinenav.geometry.camera_model import CameraModel
    from vinenav.learning.negatives import robot_with_mount
    from vinenav.mapping.geo import wrap_angle
    from vinenav.model.style import held_out_look
    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.spec import load_spec

    spec = load_spec(f"random:{seed}")
    rows: dict[str, list] = {"x": [], "right": [], "wrong": [], "found": [], "herr": [], "oerr": [], "rel_deg": [],
                             "place": [], "zero_depth": [], "in_view": [], "heading_rad": [], "offset_m": [],
                             "pose": [], "look": []}
    look_rng = np.random.default_rng([seed, 0x4C4F4F4B])
    looks_every = draws.looks_every
    robot, _ = robot_with_mount(seed, draws.mounts)
    k = 0
    for name in places:
        pi = PLACES.index(name)
        sim = Simulator(spec, SimOptions(width=size[0], height=size[1], start_lane=0, start_x_m=1.0), robot=robot)
        try:
            x0, y0 = place_of(sim.field, spec, name)
            sim.base.place(*(float(v) for v in sim.field.to_enu(x0, y0)), sim.field.yaw)
            cam = None
            turned, last = 0.0, sim.base.state.yaw
            while turned < 2 * math.pi:
                (f,) = sim.frames(["front"])
                st = sim.base.state
                if cam is None:
                    cam = CameraModel.of(f.intrinsics, sim.robot.cameras["front"])
                    hfov = 2 * math.atan(f.intrinsics.width / 2 / f.intrinsics.fx)
                xf, yf = (float(v) for v in sim.field.to_field(st.e, st.n))
                psi = float(wrap_angle(st.yaw - sim.field.yaw))
                truths = lanes_in_view(sim.field, spec, xf, yf, psi, hfov)
                rgb, depth = f.rgb.array(), f.depth.array()
                k += 1
                passes = [(rgb, False, 0), (rgb, True, 0)]
                if looks_every and k % looks_every == 0:  # the look in both regimes: with depth and colour only
                    look_rgb = held_out_look(rgb, look_rng)
                    passes += [(look_rgb, False, 1), (look_rgb, True, 1)]
                for img, zero, look in passes:
                    path, _ = model.detect(img, np.zeros_like(depth) if zero else depth, cam)
                    rows["found"].append(path.found)
                    rows["place"].append(pi)
                    rows["zero_depth"].append(zero)
                    rows["look"].append(look)
                    rows["rel_deg"].append(math.degrees(psi))  # robot heading to the lane, -180..180
                    rows["in_view"].append(len(truths))
                    rows["pose"].append((xf, yf, psi))  # field frame: the labels can be made again
                    rows["heading_rad"].append(path.heading_rad if path.found else math.nan)
                    rows["offset_m"].append(path.offset_m if path.found else math.nan)
                    add_judged(rows, path, truths)
                sim.tick(0.0, rate_radps)
                turned += abs(float(wrap_angle(sim.base.state.yaw - last)))
                last = sim.base.state.yaw
        finally:
            sim.close()
    out = {k: np.asarray(v) for k, v in rows.items()}
    fnd = out["found"].astype(bool)
    say(f"  random:{seed} ({', '.join(places)}): {len(fnd)} frames, {fnd.sum()} paths found, "
        f"{out['right'][fnd].sum()} right, {out['wrong'][fnd].sum()} wrong")
    return out


def _levels(p: np.ndarray, bad: np.ndarray, share: float, min_above: int = MIN_ABOVE) -> float:
    """The lowest threshold t (one of the p values) such that for every t' >= t with at least
    ``min_above`` paths at or above it the share of ``bad`` among those is at most ``share`` (a
    share of the first few paths is noise: one wrong path among the top ten is not 10 %); never
    below ``LOWEST_FLOOR``; ``REFUSE_ALL`` where the share is already over where it is first
    judged (no level is safe, not even the top few, unjudged)."""
    order = np.argsort(-p)
    ps, b = p[order], bad[order].astype(float)
    if not len(ps):
        return REFUSE_ALL
    cum = np.cumsum(b) / np.arange(1, len(b) + 1)
    ok = cum <= share
    ok[: min(min_above, len(ok)) - 1] = True
    # the longest prefix (highest p first) that stays within the share at every step
    k = len(ok) if ok.all() else int(np.argmin(ok))
    if k < min(min_above, len(ok)):
        return REFUSE_ALL
    return float(max(ps[k - 1], LOWEST_FLOOR))


def reliability_png(p: np.ndarray, right: np.ndarray, floor: float, slow: float, out: Path, title: str,
                    colour: np.ndarray | None = None, colour_levels: tuple[float, float] | None = None) -> Path:
    """The reliability diagram of the held-out paths: p_right against the share right, per
    regime where ``colour`` marks the colour-only ones (with their own levels)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    edges = np.linspace(0, 1, 11)
    fig, (ax, axh) = plt.subplots(2, 1, figsize=(6, 7), gridspec_kw={"height_ratios": [3, 1]}, sharex=True)
    ax.plot([0, 1], [0, 1], "--", color="grey", lw=1, label="perfectly calibrated")
    groups = [("with depth", np.ones(len(p), bool) if colour is None else ~colour, "C0", floor, slow)]
    if colour is not None and colour_levels is not None:
        groups.append(("colour only", colour, "C2", *colour_levels))
    for k, (name, m, c, fl, sl) in enumerate(groups):
        pm, rm = p[m], right[m]
        idx = np.clip(np.digitize(pm, edges) - 1, 0, 9)
        mp = [pm[idx == b].mean() if (idx == b).any() else np.nan for b in range(10)]
        fr = [rm[idx == b].mean() if (idx == b).any() else np.nan for b in range(10)]
        n = [int((idx == b).sum()) for b in range(10)]
        ece = float(np.nansum([abs(a - b) * c_ for a, b, c_ in zip(mp, fr, n)]) / max(sum(n), 1))
        label = "held-out vineyards" + ("" if len(groups) == 1 else f", {name}")
        ax.plot(mp, fr, "o-", color=c, label=f"{label} (ECE {ece:.3f})")
        ax.axvline(fl, color=c, lw=1.5, label=f"acceptance floor {fl:.2f}" + ("" if len(groups) == 1 else f" ({name})"))
        ax.axvline(sl, color=c, lw=1.5, ls=":", label=f"slow-down below {sl:.2f}")
        w = 0.09 / len(groups)
        axh.bar((edges[:-1] + edges[1:]) / 2 + (k - (len(groups) - 1) / 2) * w, n, width=w, color=c)
    ax.set_ylabel("share of paths right (3 deg, 0.15 m)")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper left", fontsize=7)
    ax.set_ylim(0, 1)
    axh.set_yscale("log")
    axh.set_xlabel("calibrated p_right")
    axh.set_ylabel("paths")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def fit_monotone(z: np.ndarray, y: np.ndarray, signs: list[int], c: float = 0.3) -> tuple[np.ndarray, float]:
    """Logistic regression of ``y`` on the standardized features ``z`` (L2, scikit-learn's C
    convention) with each coefficient held to its sign (``signs``: +1, -1, 0 free): p can only
    rise with a feature that says "right". L-BFGS-B with bounds (scipy)."""
    from scipy.optimize import minimize

    n, m = z.shape
    yf = y.astype(float)

    def loss(w):
        t = z @ w[:m] + w[m]
        g = 1.0 / (1.0 + np.exp(-t)) - yf
        val = float(np.mean(np.logaddexp(0.0, t) - yf * t) + 0.5 / (c * n) * w[:m] @ w[:m])
        return val, np.r_[z.T @ g / n + w[:m] / (c * n), g.mean()]

    bounds = [(0.0, None) if s > 0 else (None, 0.0) if s < 0 else (None, None) for s in signs] + [(None, None)]
    r = minimize(loss, np.zeros(m + 1), jac=True, method="L-BFGS-B", bounds=bounds, options={"maxiter": 5000})
    return r.x[:m], float(r.x[m])


def along_lane(rel_deg: np.ndarray, limit_deg: float) -> np.ndarray:
    """Views facing along a lane (either way) within ``limit_deg``."""
    return np.abs((np.asarray(rel_deg, float) + 90.0) % 180.0 - 90.0) <= limit_deg


def _fit_model(X: np.ndarray, y: np.ndarray, model: str) -> Calibration:
    """One logistic model of the found paths' features ``X`` to "right" ``y`` (levels unset)."""
    from sklearn.linear_model import LogisticRegression

    mean, scale = X.mean(axis=0), X.std(axis=0) + 1e-6
    if model == "quadratic":
        terms = quadratic_terms(len(FEATURES))
        lr = LogisticRegression(C=0.3, max_iter=5000).fit(expand((X - mean) / scale, terms), y)
        coef, icpt = lr.coef_[0].tolist(), float(lr.intercept_[0])
    elif model == "monotone":
        terms = []
        w, icpt = fit_monotone((X - mean) / scale, y, [MONOTONE[f] for f in FEATURES])
        coef = w.tolist()
    else:
        raise ValueError(f"model {model!r} is not one of {', '.join(MODELS)}")
    nov = X[:, FEATURES.index("novelty")]
    # the novelty the fit's paths lay under (NOVELTY_CEILING_QUANTILE of them): beyond it nothing was
    # calibrated and every path is refused; none where the weights had no novelty statistics (all 0)
    ceiling = max(float(np.quantile(nov, NOVELTY_CEILING_QUANTILE)), NOVELTY_CEILING_MIN) if np.any(nov > 0) else 0.0
    return Calibration(list(FEATURES), mean.tolist(), scale.tolist(), coef, icpt, floor=0.5, slow_below=0.5,
                       terms=terms, lo=X.min(axis=0).tolist(), hi=X.max(axis=0).tolist(),
                       novelty_max=round(ceiling, 4))


def colour_only(x: np.ndarray) -> np.ndarray:
    """Rows of features (found paths) from frames (nearly) without depth."""
    return np.nan_to_num(x[:, FEATURES.index("depth_valid")], nan=1.0) < COLOUR_ONLY_BELOW


def _set_levels(cal: Calibration, xv, pv, rv, wv, dom, cv) -> tuple[np.ndarray, dict]:
    """Each regime's floor and slow-down set over the held-out paths of the navigator's views
    (``dom``; ``cv``: colour-only), and its figures: (each path's floor, the figures per regime)."""
    floor_of = np.zeros(len(xv))
    regimes = {}
    for name, reg, m in (("depth", cal, ~cv), ("colour", cal.colour, cv)):
        if reg is None:
            continue
        mm = dom & m
        reg.floor = _levels(pv[mm], wv[mm], WRONG_SHARE)
        reg.slow_below = max(reg.floor, _levels(pv[mm], ~rv[mm], NOT_RIGHT_SHARE))
        floor_of[m] = reg.floor
        past = mm & (xv[:, FEATURES.index("novelty")] > reg.novelty_max) if reg.novelty_max > 0 else np.zeros_like(mm)
        regimes[name] = {"paths": int(mm.sum()), "wrong": int((wv & mm).sum()), "floor": round(reg.floor, 4),
                         "slow_below": round(reg.slow_below, 4), "accepted": int((mm & (pv >= reg.floor)).sum()),
                         "wrong_accepted": int((mm & wv & (pv >= reg.floor)).sum()),
                         "novelty_max": reg.novelty_max, "beyond_novelty": int(past.sum()),
                         "beyond_novelty_wrong": int((past & wv).sum())}
    return floor_of, regimes


def fit(data: list[dict[str, np.ndarray]], n_fit: int, model: str = "monotone",
        domain_deg: float = DOMAIN_DEG, split: bool = True) -> tuple[Calibration, dict]:
    """The model fitted on the first ``n_fit`` vineyards (all views: the ones across the lanes
    teach it what no lane looks like), the floor and slow-down set on the rest over the views the
    navigator takes a front or back path in (facing along a lane within ``domain_deg``). With
    ``split`` the frames with depth and the colour-only ones (``COLOUR_ONLY_BELOW``) get a model
    and levels each: without depth the network's confident wrong paths are others (a lane seen
    20 deg turned taken for straight ahead), and one floor over both would be set by them."""

    def stack(parts):
        d = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        f = d["found"].astype(bool)
        return d, f

    dfit, ffit = stack(data[:n_fit])
    dval, fval = stack(data[n_fit:])
    # the model is fitted where it applies: past the mirrored and turned passes' gates (quality.Calibration)
    fh, fo = FEATURES.index("flip_heading_deg"), FEATURES.index("flip_offset_m")
    ffit = ffit & ~mirror_refuses(np.nan_to_num(dfit["x"][:, fh], nan=99), np.nan_to_num(dfit["x"][:, fo], nan=99))
    ffit = ffit & ~turn_refuses(dfit["x"][:, FEATURES.index("yaw_err_deg")])
    X, y = dfit["x"][ffit], dfit["right"][ffit].astype(int)
    if split:
        cx = colour_only(X)
        if cx.sum() < 50 or (~cx).sum() < 50:
            raise ValueError(f"too few found paths to fit both regimes ({int((~cx).sum())} with depth, "
                             f"{int(cx.sum())} colour-only): more vineyards")
        cal = _fit_model(X[~cx], y[~cx], model)
        cal.colour = _fit_model(X[cx], y[cx], model)
    else:
        cal = _fit_model(X, y, model)
    xv = dval["x"][fval]
    pv = np.array([cal.probability(dict(zip(FEATURES, x))) for x in xv])
    rv, wv = dval["right"][fval].astype(bool), dval["wrong"][fval].astype(bool)
    dom = along_lane(dval["rel_deg"][fval], domain_deg)
    cv = colour_only(xv) if split else np.zeros(len(xv), bool)
    floor_of, regimes = _set_levels(cal, xv, pv, rv, wv, dom, cv)
    acc = pv >= floor_of

    def central_of(rel, place):  # Table 1's central bin: mid-lane, facing along the lane either way
        return along_lane(rel, 5.0) & (place == 0)

    central = central_of(dval["rel_deg"][fval], dval["place"][fval])
    central_all = central_of(dval["rel_deg"], dval["place"])
    if "look" in dval:  # Table 1's frames are as rendered: the held-out looks' are counted apart
        central_looks = central & (dval["look"][fval] == 1)
        central = central & (dval["look"][fval] == 0)
        central_all = central_all & (dval["look"] == 0)
    val = {"paths": int(dom.sum()), "right": int((rv & dom).sum()), "wrong": int((wv & dom).sum()),
           "accepted": int((acc & dom).sum()), "wrong_accepted": int((acc & dom & wv).sum()),
           "wrong_accepted_share": round(float((acc & dom & wv).sum() / max((acc & dom).sum(), 1)), 4),
           "right_refused": int((~acc & dom & rv).sum()),
           "central_frames": int(central_all.sum()), "central_accepted": int((acc & central).sum()),
           "wrong_accepted_raw_0.1": int(((xv[:, 0] >= 0.1) & wv & dom).sum()),
           "regimes": regimes,
           "other_views": {"paths": int((~dom).sum()), "wrong": int((wv & ~dom).sum()),
                           "accepted": int((acc & ~dom).sum()), "wrong_accepted": int((acc & ~dom & wv).sum())}}
    pl = dval["place"][fval]
    val["places"] = {}
    for i in sorted(set(pl.tolist())):  # each place's own figures, over the navigator's views
        m = dom & (pl == i)
        if "look" in dval:
            m = m & (dval["look"][fval] == 0)
        val["places"][PLACES[int(i)]] = {"paths": int(m.sum()), "right": int((m & rv).sum()), "wrong": int((m & wv).sum()),
                                         "accepted": int((m & acc).sum()), "right_accepted": int((m & acc & rv).sum()),
                                         "wrong_accepted": int((m & acc & wv).sum())}
    if "look" in dval:  # the frames run in a look no training drew (--held-out-looks)
        lk = dval["look"][fval].astype(bool) & dom
        val["held_out_looks"] = {"paths": int(lk.sum()), "wrong": int((lk & wv).sum()),
                                 "accepted": int((lk & acc).sum()), "wrong_accepted": int((lk & acc & wv).sum()),
                                 "central_paths": int(central_looks.sum()),
                                 "central_accepted": int((central_looks & acc).sum())}
    return cal, {"validation": val, "p": pv[dom], "right": rv[dom], "wrong": wv[dom], "colour": cv[dom]}


def _kept(cache: Path, digest: str, draws: Draws = Draws()) -> dict[str, np.ndarray] | None:
    """The frames of one vineyard's place collected before, when by these weights, with these
    features, held-out looks and mounts, and judged as now; None otherwise."""
    if not cache.is_file():
        return None
    z = np.load(cache)
    meta = ("weights_sha256", "features", "labels")
    if not all(m in z.files for m in meta):
        return None
    if str(z["weights_sha256"]) != digest or list(z["features"]) != list(FEATURES) or str(z["labels"]) != LABELS:
        return None
    # files from before the held-out looks have none: collected without them
    if (int(z["looks_every"]) if "looks_every" in z.files else 0) != draws.looks_every:
        return None
    # files from before the looks were run colour-only too have them with depth only
    if draws.looks_every and (int(z["look_regimes"]) if "look_regimes" in z.files else 1) != LOOK_REGIMES:
        return None
    if (float(z["mounts"]) if "mounts" in z.files else 0.0) != draws.mounts:
        return None
    return {kk: z[kk] for kk in z.files if kk not in (*meta, "looks_every", "mounts", "look_regimes")}


def _collect_seed(seed: int, places: tuple[str, ...], out: Path, model, digest: str, tag: str,
                  draws: Draws = Draws()) -> dict[str, np.ndarray]:
    """The frames of one vineyard at ``places``, each place from its kept file where it holds
    these weights' frames, else collected and kept."""
    parts, kept = [], []
    for name in places:
        cache = out / f"frames-{seed}-{name}.npz"
        d = _kept(cache, digest, draws)
        if d is None:
            print(f"{tag} random:{seed} {name} ...", flush=True)
            d = collect_vineyard(seed, model, places=(name,), draws=draws)
            tmp = cache.with_suffix(".tmp.npz")
            np.savez_compressed(tmp, weights_sha256=digest, features=np.array(FEATURES), labels=LABELS,
                                looks_every=draws.looks_every, mounts=draws.mounts, look_regimes=LOOK_REGIMES, **d)
            tmp.replace(cache)  # a killed run leaves no half-written file
        else:
            kept.append(name)
        parts.append(d)
    if kept:
        print(f"{tag} random:{seed}: {', '.join(kept)} kept from {out}", flush=True)
    return {kk: np.concatenate([d[kk] for d in parts]) for kk in parts[0]}


def _worker_seed(weights: str, backend: str, seed: int, places, out: Path, digest: str, tag: str,
                 draws: Draws = Draws()):
    """One vineyard in a worker process (its own network session and renderer)."""
    from vinenav.model.infer import PathModel

    model = PathModel(weights, backend, calibrated=False, threads=1)
    model.features = True
    return _collect_seed(seed, places, out, model, digest, tag, draws)


def _collect_all(seeds: list[int], places, out: Path, model, digest: str, jobs: int,
                 draws: Draws = Draws(), ray: str | None = None) -> list[dict[str, np.ndarray]]:
    """Every vineyard's frames, in order; with ``jobs`` > 1 that many vineyards at once, each in a
    process of its own; with ``ray`` each a Ray task (runtime/cluster.py)."""
    k = len(seeds)
    if ray:
        from vinenav.runtime.cluster import run_tasks

        return run_tasks(_worker_seed, [(str(model.weights), model.backend, s, places, out.resolve(), digest,
                                         f"[{i}/{k}]", draws) for i, s in enumerate(seeds, 1)], ray)
    if jobs <= 1:
        return [_collect_seed(s, places, out, model, digest, f"[{i}/{k}]", draws) for i, s in enumerate(seeds, 1)]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
        futs = [pool.submit(_worker_seed, str(model.weights), model.backend, s, places, out, digest, f"[{i}/{k}]",
                            draws)
                for i, s in enumerate(seeds, 1)]
        return [f.result() for f in futs]


def _say_held_out(v: dict) -> None:
    """The held-out figures in the held-out looks, per place and per regime, a line each."""
    if v.get("held_out_looks", {}).get("paths"):
        hl = v["held_out_looks"]
        print(f"  in held-out looks: {hl['paths']} paths, {hl['wrong']} wrong; accepted {hl['accepted']}, "
              f"of them wrong {hl['wrong_accepted']}; central frames' paths accepted {hl.get('central_accepted', '-')}/"
              f"{hl.get('central_paths', '-')}")
    for name, r in v.get("places", {}).items():
        print(f"  at {name}: {r['paths']} paths, {r['right']} right, {r['wrong']} wrong; accepted {r['accepted']} "
              f"({r['right_accepted']} right, {r['wrong_accepted']} wrong)")
    for name, r in v["regimes"].items():
        print(f"  {name}: {r['paths']} paths, {r['wrong']} wrong; floor {r['floor']:.2f}: accepted {r['accepted']}, "
              f"of them wrong {r['wrong_accepted']}"
              + (f"; novelty ceiling {r['novelty_max']:.2f}: {r['beyond_novelty']} paths beyond it refused "
                 f"({r['beyond_novelty_wrong']} of them wrong)" if r.get("novelty_max") else "; no novelty ceiling"))


def main(args) -> int:
    from vinenav.model.infer import PathModel
    from vinenav.sim.randomize import CALIBRATION_SEEDS

    k = int(args.vineyards)
    places = tuple(p.strip() for p in str(args.places).split(",") if p.strip())
    if not places or any(p not in PLACES for p in places) or len(set(places)) != len(places):
        print(f"vinenav calibrate: --places {args.places!r}: a comma-separated list of {', '.join(PLACES)}",
              file=sys.stderr)
        return 2
    if not 3 <= k <= 300:
        print("vinenav calibrate: --vineyards must be 3..300", file=sys.stderr)
        return 2
    try:
        model = PathModel(args.weights, args.backend, calibrated=False)
    except (FileNotFoundError, ValueError) as e:
        print(f"vinenav calibrate: {e}", file=sys.stderr)
        return 2
    model.features = True  # the mirrored pass and the features of every found path, uncalibrated
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    seeds = [CALIBRATION_SEEDS.start + i for i in range(k)]
    t0 = time.time()
    digest = sha256_of(model.weights)
    looks_every = int(getattr(args, "held_out_looks", 0) or 0)
    if looks_every < 0:
        print("vinenav calibrate: --held-out-looks must be 0 (none) or N >= 1 (every N-th frame)", file=sys.stderr)
        return 2
    mounts = float(getattr(args, "mounts", 0.0) or 0.0)
    if not 0.0 <= mounts <= 1.0:
        print(f"vinenav calibrate: --mounts {mounts:g} is not a share of the vineyards within 0..1", file=sys.stderr)
        return 2
    draws = Draws(looks_every, mounts)
    data = _collect_all(seeds, places, out, model, digest, max(1, int(getattr(args, "jobs", 1) or 1)), draws,
                        getattr(args, "ray", None))
    n_fit = max(1, round(k * 2 / 3))
    try:
        cal, res = fit(data, n_fit, args.model, split=not args.one_floor)
    except ValueError as e:
        print(f"vinenav calibrate: {e}", file=sys.stderr)
        return 2
    cal.weights_sha256 = digest
    cal.fitted_on = {"seeds": f"{seeds[0]}-{seeds[n_fit - 1]}", "validated_on": f"{seeds[n_fit]}-{seeds[-1]}",
                     "frames": int(sum(len(d["found"]) for d in data)), "size": "320x240", "model": args.model,
                     "places": ",".join(places) + ": 360 deg in place; depth as rendered and zeroed"
                     + (f"; every {looks_every}th frame also in a held-out look" if looks_every else "")
                     + (f"; {mounts:g} of the vineyards from another camera mount" if mounts else ""),
                     "novelty": model.novelty is not None}
    cal.validation = res["validation"]
    dest = Path(args.out) if args.out else calibration_path(model.weights)
    cal.save(dest)
    col = cal.colour
    png = reliability_png(res["p"], res["right"], cal.floor, cal.slow_below, out / "reliability.png",
                          f"{model.weights.name}: p_right on held-out vineyards {cal.fitted_on['validated_on']}",
                          res["colour"] if col is not None else None,
                          (col.floor, col.slow_below) if col is not None else None)
    v = cal.validation
    print(f"\ncalibrated {model.weights.name} on {k} vineyards ({cal.fitted_on['frames']} frames, {time.time() - t0:.0f} s):"
          f" floor {cal.floor:.2f}, slow-down below {cal.slow_below:.2f}"
          + ("" if col is None else f"; colour-only frames: floor {col.floor:.2f}, slow-down below {col.slow_below:.2f}"))
    print(f"held out ({cal.fitted_on['validated_on']}): {v['paths']} paths, {v['right']} right, {v['wrong']} wrong; "
          f"accepted {v['accepted']}, of them wrong {v['wrong_accepted']} ({100 * v['wrong_accepted_share']:.1f} %); "
          f"central frames accepted {v['central_accepted']}/{v['central_frames']}; wrong at the old constant floor 0.1: "
          f"{v['wrong_accepted_raw_0.1']}")
    _say_held_out(v)
    print(f"calibration: {dest}; reliability diagram: {png}")
    if args.json:
        print(json.dumps({"calibrate": str(dest), "floor": cal.floor, "slow_below": cal.slow_below, **v}))
    return 0


# ---------------------------------------------------------------------------- the command line


def arguments_calibrate(s: argparse.ArgumentParser) -> None:
    s.add_argument("--weights", help="WEIGHTS.pt or MODEL.onnx (default: the packaged weights)")
    s.add_argument("--backend", choices=cliargs.BACKENDS, default="onnx")
    s.add_argument("--vineyards", type=int, default=12, metavar="K", help="how many (seeds 800000, 800001, ...; "
                   "two thirds fit, one third held out)")
    s.add_argument("--model", choices=MODELS, default="monotone", help="monotone: logistic, each feature held to the "
                   "direction it may move p_right in (default); quadratic: logistic of the features and their products")
    s.add_argument("--places", default=",".join(DEFAULT_PLACES), help="where the robot turns in each vineyard, of "
                   f"{', '.join(PLACES)} (default {','.join(DEFAULT_PLACES)})")
    s.add_argument("--one-floor", action="store_true", help="one model and floor for frames with depth and "
                   "colour-only ones alike (default: one each)")
    s.add_argument("--jobs", type=int, default=1, metavar="N", help="vineyards collected at once, each in a process "
                   "of its own (default 1; one a core)")
    from vinenav.runtime.cluster import ray_argument

    ray_argument(s, "each vineyard's collection")
    s.add_argument("--held-out-looks", type=int, default=0, metavar="N", help="every N-th frame also run in a look "
                   "no training drew (model/style.py HELD_OUT_LOOKS; default 0: none): the fit meets frames unlike "
                   "the training, and what their novelty says")
    mounts_argument(s)
    s.add_argument("--out", help="the calibration file (default: WEIGHTS.calibration.json beside the weights)")
    s.add_argument("-o", "--output", default="runs/calibrate", help="folder for the per-vineyard features and reliability.png")
    s.add_argument("--json", action="store_true", help="the summary as one JSON line last")


def run_calibrate(args: argparse.Namespace) -> int:
    return main(args)
