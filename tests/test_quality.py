"""The calibrated path confidence (model/quality.py, calibrate.py): features, the mirrored pass,
the calibration file, the truth it is fitted to, the floor and slow-down derived from it, and
the planner refusing and slowing by them."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from schemas import DetectedPath
from vinenav.learning.calibrate import (
    MONOTONE,
    _levels,
    fit_monotone,
    lanes_in_view,
)
from vinenav.model.path import extract_path
from vinenav.model.quality import FEATURES, Calibration, accepted, features, judge, sha256_of, unsure


def _ridge(h=60, w=80, col=lambda r: 40.0, sigma=1.5) -> np.ndarray:
    jj = np.arange(w)[None, :]
    c = np.array([col(r) for r in range(h)])[:, None]
    return np.exp(-0.5 * ((jj - c) / sigma) ** 2) * 0.9


def _cal(**kw) -> Calibration:
    n = len(FEATURES)
    d = dict(features=list(FEATURES), mean=[0.0] * n, scale=[1.0] * n, coef=[0.0] * n, intercept=0.0,
             floor=0.6, slow_below=0.8)
    d.update(kw)
    return Calibration(**d)


def test_a_mirror_symmetric_heatmap_agrees_with_its_flip_and_a_lopsided_one_does_not():
    heat = _ridge(col=lambda r: 39.5)  # symmetric about the image centre
    p = extract_path(heat)
    flip = np.ascontiguousarray(heat[:, ::-1])
    f = features(p, heat, extract_path(flip), flip, None)
    assert f["flip_heading_deg"] < 0.5 and f["flip_corr"] > 0.95
    assert 0.0 < f["spread"] <= 1.0 and f["residual"] < 0.01 and f["depth_valid"] == 0.0
    # a slanted line, mirrored, slants the other way: the mirrored pass disagrees
    slant = _ridge(col=lambda r: 10.0 + r)
    p = extract_path(slant)
    sflip = np.ascontiguousarray(slant[:, ::-1])
    g = features(p, slant, extract_path(sflip), sflip, np.ones((120, 160)))
    assert g["flip_corr"] < 0.5 and g["depth_valid"] == 1.0
    assert set(g) == set(FEATURES) - {"yaw_err_deg"}  # the turned pass is the model's (infer.py)
    assert features(p, slant, extract_path(sflip), sflip, None, yaw_err_deg=2.5)["yaw_err_deg"] == 2.5


def test_the_mirrored_pass_missing_counts_as_full_disagreement():
    heat = _ridge()
    p = extract_path(heat)
    f = features(p, heat, None, heat, None)
    assert f["flip_heading_deg"] == 30.0 and f["flip_offset_m"] == 1.0


def test_calibration_probability_round_trips_and_bad_files_name_the_field(tmp_path):
    cal = _cal(coef=[1.0] + [0.0] * (len(FEATURES) - 1), intercept=-0.5)
    f = dict.fromkeys(FEATURES, 0.0) | {"confidence": 0.5}
    assert cal.probability(f) == pytest.approx(0.5)
    p = cal.save(tmp_path / "w.calibration.json")
    assert Calibration.load(p).probability(f | {"confidence": 2.0}) == pytest.approx(1 / (1 + math.exp(-1.5)))
    # the mirrored pass disagreeing like a wrong path: refused outright, whatever the model says
    assert cal.probability(f | {"confidence": 9.0, "flip_heading_deg": 6.0}) == 0.0
    assert cal.probability(f | {"confidence": 9.0, "flip_offset_m": 0.3}) == 0.0
    # beyond the fitted range a feature is clipped to it: no extrapolation
    n = len(FEATURES)
    clipped = _cal(coef=[1.0] + [0.0] * (n - 1), intercept=0.0, lo=[0.0] * n, hi=[1.0] * n)
    assert clipped.probability(f | {"confidence": 50.0}) == clipped.probability(f | {"confidence": 1.0})
    # second-order terms: products of standardized features
    from vinenav.model.quality import expand, quadratic_terms

    terms = quadratic_terms(3)
    assert len(terms) == 3 + 6 and [0, 1] in terms and [2, 2] in terms
    assert expand(np.array([2.0, 3.0, 5.0]), terms)[0].tolist() == [2, 3, 5, 4, 6, 10, 9, 15, 25]
    d = json.loads(p.read_text())
    for key, value, word in (("floor", 1.5, "floor"), ("features", ["confidence", "moon"], "features"),
                             ("format", "x", "format")):
        bad = dict(d, **{key: value})
        (tmp_path / "bad.json").write_text(json.dumps(bad))
        with pytest.raises(ValueError, match=word):
            Calibration.load(tmp_path / "bad.json")
    del d["coef"]
    (tmp_path / "bad.json").write_text(json.dumps(d))
    with pytest.raises(ValueError, match="coef"):
        Calibration.load(tmp_path / "bad.json")


def test_lanes_in_view_and_the_judgement_of_a_path():
    from vinenav.sim.field import Field
    from vinenav.sim.spec import load_spec

    spec = load_spec("crt")
    fld = Field(spec)
    y1 = fld.lane_center_y(1)
    hfov = math.radians(70)
    views = lanes_in_view(fld, spec, 50.0, y1, 0.0, hfov)
    assert (0.0, 0.0) in [(round(h, 6), round(o, 6)) for h, o in views]  # its own lane, straight ahead
    assert all(abs(h) < 1e-9 for h, _ in views)
    # across the rows: no lane to follow
    assert lanes_in_view(fld, spec, 50.0, y1, math.radians(90), hfov) == []
    # turned 10 deg left: the lane appears 10 deg to the right
    (h, o), *_ = sorted(lanes_in_view(fld, spec, 50.0, y1, math.radians(10), hfov), key=lambda t: abs(t[1]))
    assert math.degrees(h) == pytest.approx(-10.0) and o == pytest.approx(0.0, abs=1e-9)
    right, wrong, dh, do = judge(math.radians(-9.0), 0.05, [(h, o)])
    assert right and not wrong and dh == pytest.approx(1.0)
    right, wrong, *_ = judge(math.radians(-14.5), 0.05, [(h, o)])
    assert not right and not wrong  # between right (3 deg) and wrong (5 deg)
    right, wrong, *_ = judge(math.radians(-10.0), 0.6, [(h, o)])
    assert wrong
    assert judge(0.0, 0.0, [])[1]  # a path where no lane is in view is wrong


def test_own_lane_turned_by_half_the_field_of_view_is_still_in_view():
    from vinenav.sim.field import Field
    from vinenav.sim.spec import load_spec

    spec = load_spec("crt")
    fld = Field(spec)
    y1 = fld.lane_center_y(1)
    hfov = math.radians(55.7)
    # turned 28.5 deg: the own centre line runs just outside the image edge, the lane between
    # its rows is in view; the path the network reports there (-28.5 deg, 0 m) is right
    views = lanes_in_view(fld, spec, 50.0, y1, math.radians(28.5), hfov)
    assert any(abs(o) < 1e-9 and math.degrees(h) == pytest.approx(-28.5) for h, o in views)
    assert judge(math.radians(-27.0), 0.03, views)[0]
    # a narrow view straight ahead: the neighbours' corridors lie outside it
    far = lanes_in_view(fld, spec, 50.0, y1, 0.0, math.radians(10))
    assert [round(o, 6) for _, o in far] == [0.0]


def test_floor_is_the_lowest_level_with_few_wrong_paths_above_it():
    rng = np.random.default_rng(0)
    p = rng.uniform(0, 1, 5000)
    wrong = rng.uniform(0, 1, 5000) > p  # P(wrong | p) = 1 - p
    t = _levels(p, wrong, 0.05)
    above = p >= t
    assert wrong[above].mean() <= 0.05
    assert 0.85 < t < 0.95
    assert _levels(p, np.zeros(5000, bool), 0.01) == 0.2  # never wrong: the lowest floor allowed
    assert _levels(p, np.ones(5000, bool), 0.01) == 1.0  # always wrong: every path refused
    # one wrong path among the very top says nothing yet: the share is judged over 100 paths on
    top_wrong = np.zeros(5000, bool)
    top_wrong[np.argmax(p)] = True
    assert _levels(p, top_wrong, 0.01) == 0.2
    assert _levels(p, top_wrong, 0.01, min_above=1) == 1.0
    # over the share where it is first judged: no prefix is safe, not the top ones unjudged
    half = np.zeros(5000, bool)
    half[np.argsort(-p)[:100:2]] = True
    assert _levels(p, half, 0.01) == 1.0


def test_the_monotone_model_keeps_each_feature_to_its_direction():
    # a feature that says "right" in truth, one that is noise, and one whose fitted sign would come
    # out wrong on this sample (it follows the label backwards): held to 0, never the other way
    rng = np.random.default_rng(1)
    n = 4000
    z = rng.normal(size=(n, 3))
    y = rng.uniform(size=n) < 1 / (1 + np.exp(-(2.0 * z[:, 0] - 1.0 * z[:, 2])))
    w, _ = fit_monotone(z, y, [1, 0, 1])
    assert w[0] > 1.5 and abs(w[1]) < 0.2
    assert w[2] == 0.0  # it would be negative: held at the bound
    w, _ = fit_monotone(z, y, [1, 0, 0])
    assert w[2] < -0.7  # free, it takes the sign the data give
    assert set(MONOTONE) == set(FEATURES) and set(MONOTONE.values()) <= {-1, 0, 1}


def test_paths_below_the_floor_are_refused_and_below_the_slow_down_slow_the_base():
    from test_navigate import FM

    from vinenav.autonomy.lane_tracker import LaneTracker
    from vinenav.autonomy.navigator import Navigator
    from vinenav.autonomy.supervisor import plan_sequence

    def msg(t, p_right):
        return DetectedPath(stamp_ns=t, camera="front", ref_stamp_ns=t, found=True, confidence=0.9, heading_rad=0.0,
                            offset_m=0.0, u_px=[1.0], v_px=[1.0], score=[0.9], bev_x_m=[1.0, 5.0],
                            bev_y_m=[0.0, 0.0], p_right=p_right, floor=0.6, slow_below=0.8)

    assert accepted(msg(0, 0.7)) and not accepted(msg(0, 0.5)) and accepted(_uncal())
    assert unsure(msg(0, 0.7)) and not unsure(msg(0, 0.9))
    nav = Navigator(FM, plan_sequence(FM, "L1", 2))
    nav.ages.start(0)
    assert nav._obs("front", {"front": msg(0, 0.9)}, 0).found
    assert not nav._obs("front", {"front": msg(1, 0.5)}, 1).found  # refused: no path

    def speed(p_right):
        tr = LaneTracker()
        v = 0.0
        for k in range(60):
            t = int(k / 15 * 1e9)
            v, _, _ = tr.step(msg(t, p_right), t)
        return v

    sure, slow, refused = speed(0.95), speed(0.7), speed(0.3)
    assert sure > 0.7 and slow == pytest.approx(0.5 * 0.8, abs=0.02)
    assert refused == 0.0  # no accepted path at all: waiting, not driving


def _uncal() -> DetectedPath:
    return DetectedPath(camera="front", found=True, confidence=0.5)


def test_a_calibration_for_other_weights_is_refused(tmp_path):
    from vinenav.model.infer import DEFAULT_WEIGHTS, PathModel

    p = _cal(weights_sha256="0" * 64).save(tmp_path / "c.json")
    with pytest.raises(ValueError, match="other weights"):
        PathModel(DEFAULT_WEIGHTS, "torch", calibration=p)


@pytest.mark.integration
def test_the_model_scores_a_simulated_lane_and_leaves_unassessed_paths_alone(tmp_path, monkeypatch):
    """On a crt frame mid-lane: the features of the mirrored pass without a calibration (what
    ``vinenav calibrate`` collects), p_right with one, nothing when not assessed (side cameras)."""
    from vinenav.geometry.camera_model import CameraModel
    from vinenav.model.infer import PathModel
    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.spec import load_spec

    monkeypatch.setenv("VINENAV_CACHE", str(tmp_path / "cache"))
    spec = load_spec("crt")
    sim = Simulator(spec, SimOptions(width=320, height=240, start_lane=1, start_x_m=spec.line_length_m / 2))
    try:
        (f,) = sim.frames(["front"])
        cam = CameraModel.of(f.intrinsics, sim.robot.cameras["front"])
    finally:
        sim.close()
    rgb, depth = f.rgb.array(), f.depth.array()
    m = PathModel(None, "torch", calibrated=False)
    plain, _ = m.detect(rgb, depth, cam)
    assert plain.found and plain.features == {} and plain.p_right is None
    m.features = True
    p, _ = m.detect(rgb, depth, cam)
    assert p.found and set(p.features) == set(FEATURES) and p.p_right is None
    assert p.features["flip_heading_deg"] < 3.0 and p.features["flip_corr"] > 0.5  # a lane seen mirrors
    assert p.features["yaw_err_deg"] < 3.0  # and turns with the view: 8 deg turned, about 8 deg
    m.calibration = _cal(coef=[4.0] + [0.0] * (len(FEATURES) - 1), intercept=0.0)
    q, _ = m.detect(rgb, depth, cam)
    assert q.p_right > 0.9 and (q.floor, q.slow_below) == (0.6, 0.8)
    # a calibration without the turned pass's feature (made before it) runs without that pass
    m.features = False
    old = [n for n in FEATURES if n != "yaw_err_deg"]
    m.calibration = _cal(features=old, mean=[0.0] * len(old), scale=[1.0] * len(old),
                         coef=[4.0] + [0.0] * (len(old) - 1), intercept=0.0)
    r, _ = m.detect(rgb, depth, cam)
    assert "yaw_err_deg" not in r.features and r.p_right == pytest.approx(q.p_right)
    side, _ = m.detect(rgb, depth, cam, assess=False)
    assert side.p_right is None and side.features == {}
    assert (side.heading_rad, side.offset_m) == (q.heading_rad, q.offset_m)  # the path itself is the same


def test_colour_only_frames_are_judged_by_their_own_model_and_floor(tmp_path):
    n = len(FEATURES)
    one = [1.0] + [0.0] * (n - 1)
    cal = _cal(coef=one, intercept=0.0, floor=0.6, slow_below=0.8,
               colour=_cal(coef=one, intercept=-2.0, floor=0.9, slow_below=0.95))
    f = dict.fromkeys(FEATURES, 0.0) | {"confidence": 1.0}
    with_depth, without = f | {"depth_valid": 0.4}, f | {"depth_valid": 0.0}
    assert cal.regime(with_depth) is cal and cal.regime(without) is cal.colour
    assert cal.probability(with_depth) == pytest.approx(1 / (1 + math.exp(-1.0)))
    assert cal.probability(without) == pytest.approx(1 / (1 + math.exp(1.0)))
    back = Calibration.load(cal.save(tmp_path / "c.json"))
    assert back.colour.floor == 0.9 and back.probability(without) == pytest.approx(cal.probability(without))
    assert _cal().regime(without).floor == 0.6  # without a colour-only model: one for all
    d = json.loads((tmp_path / "c.json").read_text())
    d["colour"]["floor"] = 2.0
    (tmp_path / "bad.json").write_text(json.dumps(d))
    with pytest.raises(ValueError, match="colour.*floor"):
        Calibration.load(tmp_path / "bad.json")
    d["colour"] = [1, 2]
    (tmp_path / "bad.json").write_text(json.dumps(d))
    with pytest.raises(ValueError, match="'colour' is not a calibration"):
        Calibration.load(tmp_path / "bad.json")


def test_the_fit_sets_a_floor_for_each_regime_from_its_own_wrong_paths():
    """Two regimes of paths: with depth a strong path is right; colour-only, some strong paths
    are wrong too (the network taking a turned lane for straight ahead). One floor over both
    would be set by the colour-only wrongs; each regime gets its own."""
    from vinenav.learning.calibrate import fit

    rng = np.random.default_rng(3)

    def vineyard(n=3000):
        x = np.zeros((n, len(FEATURES)))
        conf = rng.uniform(0, 1, n)
        x[:, FEATURES.index("confidence")] = conf
        x[:, FEATURES.index("peak")] = conf
        colour = rng.uniform(size=n) < 0.5
        x[:, FEATURES.index("depth_valid")] = np.where(colour, 0.0, 0.6)
        # with depth a path over 0.3 is right; colour-only, a fifth of the strong ones are wrong too
        right = (conf > 0.3) & ~(colour & (rng.uniform(size=n) < 0.2))
        wrong = ~right
        return {"x": x, "right": right, "wrong": wrong, "found": np.ones(n, bool), "rel_deg": np.zeros(n),
                "place": np.zeros(n, int), "zero_depth": colour}

    data = [vineyard() for _ in range(4)]
    cal, res = fit(data, 2)
    assert cal.colour is not None
    reg = res["validation"]["regimes"]
    assert set(reg) == {"depth", "colour"} and cal.floor < cal.colour.floor
    for r in reg.values():
        assert r["wrong_accepted"] <= 0.01 * max(r["accepted"], 100)
    one, res1 = fit(data, 2, split=False)
    assert one.colour is None and set(res1["validation"]["regimes"]) == {"depth"}
    assert reg["depth"]["floor"] < 0.5 and reg["depth"]["accepted"] > 0.6 * reg["depth"]["paths"]
    assert reg["colour"]["floor"] == 1.0 and reg["colour"]["accepted"] == 0  # a fifth wrong at any level


def test_the_places_of_the_calibration_turns():
    from vinenav.learning.calibrate import PLACES, place_of
    from vinenav.sim.field import Field
    from vinenav.sim.spec import load_spec

    spec = load_spec("crt")
    fld = Field(spec)
    first, lane0 = float(fld.line_y[0]), fld.lane_center_y(0)
    x, y = place_of(fld, spec, "outside")
    # half a lane beyond the first vine line, on the side away from the lanes: in no lane
    assert abs(y - first) == pytest.approx(abs(lane0 - first)) and (y - first) * (lane0 - first) < 0
    assert int(fld.lane_at(x, y)) == -1
    assert place_of(fld, spec, "mid") == (spec.line_length_m / 2, fld.lane_center_y(spec.lanes // 2))
    assert PLACES[:4] == ("mid", "end", "outer", "outside")  # the indices older frames were stored with
    mid = spec.lanes // 2
    for seed in (800000, 800001):  # off the centre line of the middle lane, left or right by the seed
        sp = spec.model_copy(update={"seed": seed})
        x, y = place_of(fld, sp, "off")
        d = y - fld.lane_center_y(mid)
        assert abs(d) == pytest.approx(min(0.35, spec.lane_width_m / 2 - 0.6)) and (d > 0) == (seed % 2 == 0)
        assert int(fld.lane_at(x, y)) == mid
    # at the middle lane's entrance: in the headland before its start, on its centre line, and the
    # lane ahead is in view of the front camera facing in
    from vinenav.learning.calibrate import lanes_in_view

    for seed in (800000, 800001):  # 0.2 m off the centre line, as a turn in leaves the robot
        sp = spec.model_copy(update={"seed": seed})
        x, y = place_of(fld, sp, "entry")
        d = y - fld.lane_center_y(mid)
        assert x < 0 and abs(d) == pytest.approx(0.2) and (d > 0) == (seed % 2 == 0) and PLACES.index("off") == 4
        seen = lanes_in_view(fld, sp, x, y, 0.0, math.radians(56))
        assert any(abs(h) < 1e-9 and abs(o + d) < 1e-9 for h, o in seen)  # its lane ahead, d beside the robot
    with pytest.raises(ValueError, match="place 'roof'"):
        place_of(fld, spec, "roof")


def test_the_packaged_weights_come_with_their_calibration():
    """``vinenav/data/weights/pathnet_random.calibration.json`` (``vinenav calibrate --vineyards 30
    --places mid,end,outer,outside``): made for these weights (the sha), a floor for frames with
    depth and one for colour-only frames, fitted with the strip outside the first vine line among
    its places, and held-out figures that keep to the share of wrong paths it was set by with the
    central frames still accepted; the model card names the same file."""
    from vinenav.learning.calibrate import WRONG_SHARE
    from vinenav.model.infer import DEFAULT_WEIGHTS
    from vinenav.model.quality import load_for

    cal = load_for(DEFAULT_WEIGHTS)
    assert cal is not None and cal.colour is not None and cal.weights_sha256 == sha256_of(DEFAULT_WEIGHTS)
    assert 0.2 <= cal.floor < 1.0 and 0.2 <= cal.colour.floor < 1.0
    assert cal.fitted_on["places"].startswith("mid,end,outer,outside:")
    v = cal.validation
    assert v["accepted"] > 0.5 * v["paths"] and v["wrong_accepted"] <= WRONG_SHARE * v["accepted"] + 1e-9
    assert v["central_accepted"] >= 0.9 * v["central_frames"]
    assert (DEFAULT_WEIGHTS.parent / "pathnet_random.md").read_text().count(sha256_of(DEFAULT_WEIGHTS)) == 1
    # the novelty statistics travel with them, and each regime refuses beyond what it was fitted on,
    # a ceiling above the simulated frames' (about 1) that the held-out looks reached in both regimes
    from vinenav.model.novelty import load_for as novelty_for

    assert novelty_for(DEFAULT_WEIGHTS) is not None
    assert 1.5 < cal.novelty_max < 20 and 1.5 < cal.colour.novelty_max < 20
    assert v["regimes"]["colour"]["beyond_novelty"] > 0 and v["held_out_looks"]["paths"] > 0


@pytest.mark.integration
def test_calibrate_jobs_take_each_vineyard_in_order_and_keep_what_was_collected(tmp_path):
    """``--jobs 2``: vineyards in worker processes, the frames returned in the seeds' order; a
    vineyard collected before (by these weights, judged as now) is read back, not collected."""
    from types import SimpleNamespace

    from vinenav.learning import calibrate as cal
    from vinenav.model.infer import DEFAULT_WEIGHTS

    digest = sha256_of(DEFAULT_WEIGHTS)
    seeds = [800000, 800001, 800002]
    for s in seeds:
        np.savez_compressed(tmp_path / f"frames-{s}-mid.npz", weights_sha256=digest, features=np.array(FEATURES),
                            labels=cal.LABELS, found=np.array([True] * (s - 799999)), pose=np.full((s - 799999, 3), s))
    model = SimpleNamespace(weights=DEFAULT_WEIGHTS, backend="onnx")
    data = cal._collect_all(seeds, ("mid",), tmp_path, model, digest, jobs=2)
    assert [len(d["found"]) for d in data] == [1, 2, 3]
    assert [int(d["pose"][0, 0]) for d in data] == seeds
    assert not list(tmp_path.glob("*.tmp.npz"))
    # frames collected with held-out looks are kept only for a run that asks for the same looks
    f = tmp_path / "frames-800003-mid.npz"
    np.savez_compressed(f, weights_sha256=digest, features=np.array(FEATURES), labels=cal.LABELS, looks_every=3,
                        look_regimes=cal.LOOK_REGIMES, found=np.array([True]))
    assert cal._kept(f, digest) is None and set(cal._kept(f, digest, cal.Draws(looks_every=3))) == {"found"}
    # frames whose looks were run with depth only (before the colour-only looks) are collected again
    np.savez_compressed(f, weights_sha256=digest, features=np.array(FEATURES), labels=cal.LABELS, looks_every=3,
                        found=np.array([True]))
    assert cal._kept(f, digest, cal.Draws(looks_every=3)) is None
    # and frames from other camera mounts only for a run that asks for the same share
    np.savez_compressed(f, weights_sha256=digest, features=np.array(FEATURES), labels=cal.LABELS, looks_every=3,
                        look_regimes=cal.LOOK_REGIMES, mounts=0.5, found=np.array([True]))
    assert cal._kept(f, digest, cal.Draws(looks_every=3)) is None
    assert set(cal._kept(f, digest, cal.Draws(looks_every=3, mounts=0.5))) == {"found"}


def _sim_frames(cams=("front", "back", "left")):
    from vinenav.geometry.camera_model import CameraModel
    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.spec import load_spec

    out = []
    for spec, lane, x in (("crt", 2, 40.0), ("vg3", 1, 3.0)):
        sim = Simulator(load_spec(spec), SimOptions(width=320, height=240, start_lane=lane, start_x_m=x))
        try:
            for c, f in zip(cams, sim.frames(list(cams))):
                out.append((f.rgb.array(), f.depth.array(), CameraModel.of(f.intrinsics, sim.robot.cameras[c]), c))
        finally:
            sim.close()
    return out


@pytest.mark.integration
def test_one_call_for_a_ticks_cameras_gives_the_paths_of_one_frame_at_a_time(tmp_path, monkeypatch):
    """``detect_many`` runs every camera's frame and the passes that judge its path in one call,
    guessing from each stream's last frame which passes are needed; a wrong guess (here: a key
    whose last frame had its path on the other side, or none) costs a second call, never another
    result."""
    from vinenav.model.infer import PathModel

    monkeypatch.setenv("VINENAV_CACHE", str(tmp_path / "cache"))
    frames = _sim_frames()
    one = PathModel(None, "onnx", calibrated=False)
    one.features = True
    alone = [one.detect(rgb, dep, cam, c != "left", key=f"fresh{i}")[0] for i, (rgb, dep, cam, c) in enumerate(frames)]
    assert sum(p.found for p in alone) >= 4 and any(p.features for p in alone)
    many = PathModel(None, "onnx", calibrated=False)
    many.features = True
    calls = []
    run = many._sess.run
    many._sess.run = lambda *a, **k: calls.append(a[1]["rgbd"].shape[0]) or run(*a, **k)
    for guess in ({}, {c: (True, -1.0) for c in ("front", "back", "left")}, {c: (False, 1.0) for c in ("front", "back")}):
        many._expect = dict(guess)
        calls.clear()
        got = many.detect_many([(rgb, dep, cam, c != "left", c) for rgb, dep, cam, c in frames])
        assert len(calls) in (1, 2)
        for (p, _), q in zip(got, alone):
            assert p.found == q.found and set(p.features) == set(q.features)
            assert p.heading_rad == pytest.approx(q.heading_rad, abs=1e-6)
            for k, v in q.features.items():
                assert p.features[k] == pytest.approx(v, abs=1e-4), k
    # the streams' last frames now guess right: the next tick is one call, its passes all in it
    calls.clear()
    many.detect_many([(rgb, dep, cam, c != "left", c) for rgb, dep, cam, c in frames[3:]])
    assert len(calls) == 1 and calls[0] == 3 + 2 * sum(p.found for p, (*_, c) in zip(alone[3:], frames[3:]) if c != "left")


def test_the_8_bit_network_stays_near_the_32_bit_one(tmp_path, monkeypatch):
    """``--backend int8``: the network quantized (weights per channel, activations per tensor);
    on frames like its calibration frames its heatmap stays near the fp32 one, and it is made
    once into the cache."""
    from tests.test_perception import _save_random
    from vinenav.model import quantize
    from vinenav.model.infer import PathModel
    from vinenav.model.net import normalize

    monkeypatch.setenv("VINENAV_CACHE", str(tmp_path / "cache"))
    rng = np.random.default_rng(3)
    frames = [(rng.integers(0, 255, (120, 160, 3), dtype=np.uint8), rng.integers(0, 9000, (120, 160), dtype=np.uint16))
              for _ in range(6)]
    made = []
    monkeypatch.setattr(quantize, "calibration_frames", lambda size: made.append(size) or [
        normalize(r, d)[None] for r, d in frames[:4]])
    w = _save_random(tmp_path)
    fp32, int8 = PathModel(w, "onnx"), PathModel(w, "int8")
    assert made == [(160, 120)] and int8.onnx_path.name.endswith(f"-int8v{quantize.LAYOUT}.onnx")
    for rgb, dep in frames[4:]:
        a, b = fp32.heatmap(rgb, dep), int8.heatmap(rgb, dep)
        assert a.shape == b.shape and 0 < np.abs(a - b).max() < 0.1
        # the description the novelty score reads is computed in fp32: it is the fp32 one,
        # also on a frame far darker than any calibration frame
        for r in (rgb, (rgb * 0.2).astype(np.uint8)):
            fp32.heatmap(r, dep)
            d32 = fp32._description[0].copy()
            int8.heatmap(r, dep)
            d8 = int8._description[0]
            assert np.abs(d8 - d32).max() < 1e-3 * (np.abs(d32).max() + 1e-6)
    import onnx

    q = onnx.load(str(int8.onnx_path))
    assert not any(n.op_type == "QuantizeLinear" and n.name in quantize.description_only(q) for n in q.graph.node)
    PathModel(w, "int8")
    assert made == [(160, 120)]  # from the cache the second time


def test_a_frame_more_novel_than_the_calibration_was_fitted_on_is_refused_however_confident():
    """Refusal where nothing was calibrated: beyond the novelty ceiling the model is not asked."""
    coef = [0.0] * len(FEATURES)
    coef[FEATURES.index("peak")] = 3.0  # a strong peak: very likely right, by the model
    cal = _cal(coef=coef, novelty_max=1.8, colour=_cal(coef=coef, novelty_max=1.2))
    f = {k: 0.0 for k in FEATURES} | {"peak": 2.0, "depth_valid": 1.0, "novelty": 1.5}
    assert cal.probability(f) > 0.99 and not cal.beyond(f)
    assert cal.probability(f | {"novelty": 1.81}) == 0.0 and cal.beyond(f | {"novelty": 1.81})
    # the colour-only regime has its own ceiling
    assert cal.probability(f | {"depth_valid": 0.0}) == 0.0 and cal.beyond(f | {"depth_valid": 0.0})
    assert cal.probability(f | {"depth_valid": 0.0, "novelty": 1.1}) > 0.99
    # no ceiling (weights without novelty statistics): never refused for it
    assert _cal(coef=coef).probability(f | {"novelty": 19.0}) > 0.99


def test_the_fit_sets_the_novelty_ceiling_from_its_own_paths_and_reports_what_lies_beyond(tmp_path):
    from vinenav.learning.calibrate import fit

    def part(seed, novelty_shift=0.0):
        rng = np.random.default_rng(seed)
        n = 400
        x = rng.uniform(0, 1, (n, len(FEATURES)))
        x[:, FEATURES.index("flip_heading_deg")] = 0.5
        x[:, FEATURES.index("flip_offset_m")] = 0.05
        x[:, FEATURES.index("depth_valid")] = np.where(np.arange(n) % 2, 1.0, 0.0)
        x[:, FEATURES.index("novelty")] = rng.uniform(0.5, 1.5, n) + novelty_shift
        right = x[:, FEATURES.index("peak")] > 0.3
        return {"x": x, "found": np.ones(n, bool), "right": right, "wrong": ~right, "rel_deg": np.zeros(n),
                "place": np.zeros(n, int)}

    cal, res = fit([part(1, 0.6), part(2, 0.6), part(3, novelty_shift=1.6)], 2)
    assert 2.0 < cal.novelty_max <= 2.1 and 2.0 < cal.colour.novelty_max <= 2.1
    reg = res["validation"]["regimes"]
    assert reg["depth"]["beyond_novelty"] > 0.4 * reg["depth"]["paths"]  # the shifted vineyard: half beyond
    # a calibration whose frames all lay near the training's centre still takes frames as new as
    # the training's own (NOVELTY_CEILING_MIN)
    near, _ = fit([part(1), part(2), part(3)], 2)
    assert near.novelty_max == 1.5 and near.colour.novelty_max == 1.5
    assert Calibration.load(cal.save(tmp_path / "c.json")).novelty_max == cal.novelty_max


def _front_frames_turned(yaws_deg=(0.0, 6.0)):
    """The crt preset's front camera mid-lane, the robot turned by each of ``yaws_deg``."""
    from vinenav.geometry.camera_model import CameraModel
    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.spec import load_spec

    sim = Simulator(load_spec("crt"), SimOptions(width=320, height=240, start_lane=2, start_x_m=40.0))
    try:
        s, out = sim.base.state, []
        e, n, yaw = s.e, s.n, s.yaw
        for d in yaws_deg:
            sim.base.place(e, n, yaw + math.radians(d))
            f = sim.frames(["front"])[0]
            out.append((f.rgb.array(), f.depth.array(), CameraModel.of(f.intrinsics, sim.robot.cameras["front"])))
    finally:
        sim.close()
    return out


@pytest.mark.integration
def test_a_stream_s_mirrored_and_turned_passes_hold_only_for_an_accepted_path_that_stays_in_place(tmp_path,
                                                                                                    monkeypatch):
    """``HoldParams``: in a camera's stream (frames with stamps) the mirrored and turned passes
    of an accepted path judge the next frames' agreement while their path stays where it was:
    each made again every ``frames``-th frame after it was made, the turned one half way between
    the mirrored one's (never both on one frame along a steady stream), both after a gap in the
    stream, for a path elsewhere, and after a refusal; never held without stamps (the
    calibration's and Table 1's frames)."""
    from vinenav.model.infer import HoldParams, PathModel

    monkeypatch.setenv("VINENAV_CACHE", str(tmp_path / "cache"))
    (rgb, dep, cam), (rgb6, dep6, _) = _front_frames_turned()
    m = PathModel(None, "onnx", hold=HoldParams(frames=5))
    calls = []
    run = m._sess.run
    m._sess.run = lambda *a, **k: calls.append(a[1]["rgbd"].shape[0]) or run(*a, **k)
    tick = round(1e9 / 15)
    got = [m.detect(rgb, dep, cam, key="front", stamp_ns=(i + 1) * tick)[0] for i in range(10)]
    assert all(p.found and not p.reason and p.p_right >= p.floor for p in got)
    # judged whole on the first frame (its passes in a second call: no guess yet); then the turned
    # pass made again on frames 4 and 9, the mirrored one on frame 6, each with the frame's own
    # pass in one call; held on the others: one pass of the network each
    assert m.judged == {"whole": 1, "part": 3, "held": 6} and calls == [1, 2, 1, 1, 2, 1, 2, 1, 1, 2, 1]
    # the same frame, the same agreement: a held path's p_right is the whole one's
    assert all(p.p_right == pytest.approx(got[0].p_right, abs=1e-9) for p in got)
    assert all(p.features == got[0].features for p in got)
    # a gap in the stream: judged whole again
    m.detect(rgb, dep, cam, key="front", stamp_ns=30 * tick)
    assert m.judged["whole"] == 2
    # the path 6 deg elsewhere: judged whole, however fresh the held passes
    turned, _ = m.detect(rgb6, dep6, cam, key="front", stamp_ns=31 * tick)
    assert m.judged["whole"] == 3 and abs(math.degrees(turned.heading_rad - got[0].heading_rad)) > 3
    # another stream holds nothing of this one's
    m.detect(rgb, dep, cam, key="back", stamp_ns=32 * tick)
    assert m.judged["whole"] == 4
    # without stamps every frame is judged whole
    for _ in range(3):
        m.detect(rgb, dep, cam, key="front")
    assert m.judged["whole"] == 7
    # a refused path holds nothing: every frame after it judged whole until one is accepted
    monkeypatch.setattr(m.calibration, "floor", 1.0)
    for regime in [r for r in (m.calibration.colour,) if r is not None]:
        monkeypatch.setattr(regime, "floor", 1.0)
    before = dict(m.judged)
    refused = [m.detect(rgb, dep, cam, key="front", stamp_ns=(40 + i) * tick)[0] for i in range(3)]
    assert all(p.reason.startswith("refused") for p in refused)
    assert m.judged["whole"] - before["whole"] == 3 and m.judged["held"] == before["held"]


def test_a_turned_pass_that_does_not_turn_with_the_view_is_refused_outright():
    """``turn_refuses``: the turned pass's path further from the view's turn than a wrong path is
    off (5 deg) refuses the path, however confident the model; a turned view that found no path,
    or a turned pass not made (nan in a calibration's frames), does not."""
    from vinenav.model.quality import YAW_MISSING_DEG, turn_refuses

    coef = [0.0] * len(FEATURES)
    coef[FEATURES.index("peak")] = 3.0
    cal = _cal(coef=coef)
    f = {k: 0.0 for k in FEATURES} | {"peak": 2.0, "depth_valid": 1.0}
    assert cal.probability(f | {"yaw_err_deg": 4.9}) > 0.99
    assert cal.probability(f | {"yaw_err_deg": 5.1}) == 0.0 and cal.probability(f | {"yaw_err_deg": 8.3}) == 0.0
    # the turned view found no path (the turn may have taken the lane out of view): the model's
    assert cal.probability(f | {"yaw_err_deg": YAW_MISSING_DEG}) > 0.99
    assert turn_refuses(np.array([1.0, 6.0, np.nan, YAW_MISSING_DEG])).tolist() == [False, True, False, False]


@pytest.mark.integration
def test_a_network_that_draws_the_same_path_whatever_the_view_is_refused_by_its_turned_pass(tmp_path, monkeypatch):
    """A straight path up the image's middle drawn for every view (the guess of a network on a
    frame it does not see: a real frame's wrong path at p_right 0.98 was one) is refused with its
    reason; the network on a lane, where the turned view turns the path, is not."""
    from vinenav.model.infer import PathModel

    monkeypatch.setenv("VINENAV_CACHE", str(tmp_path / "cache"))
    ((rgb, dep, cam),) = _front_frames_turned((0.0,))
    coef = [0.0] * len(FEATURES)
    coef[FEATURES.index("peak")] = 3.0
    m = PathModel(None, "onnx", calibrated=False)
    m.calibration = _cal(coef=coef, mean=[0.0] * len(FEATURES), intercept=2.0)
    seen, _ = m.detect(rgb, dep, cam)
    assert seen.found and seen.features["yaw_err_deg"] < 3.0 and not seen.reason and seen.p_right > 0.99
    run = m._sess.run

    def guess(names, feeds):  # the network's outputs with the heatmap replaced by a ridge up the middle
        logits, *rest = run(names, feeds)
        w = logits.shape[-1]
        ridge = np.where(np.arange(w) == w // 2, 6.0, -8.0).astype(logits.dtype)
        return [np.broadcast_to(ridge, logits.shape).copy(), *rest]

    m._sess.run = guess
    blind, _ = m.detect(rgb, dep, cam)
    assert blind.found and abs(math.degrees(blind.heading_rad)) < 1.0
    assert blind.features["yaw_err_deg"] > 5.0 and blind.p_right == 0.0
    assert blind.reason.startswith("refused: the turned view's path did not turn with it")
