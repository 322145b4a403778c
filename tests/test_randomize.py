"""Vineyards drawn at random (vinenav/sim/randomize.py): one seed one vineyard, every draw a
valid spec that builds, wider than the presets, the evaluation seeds kept apart."""

import pytest

from vinenav.hardware.robot import load_robot
from vinenav.sim.field import Field
from vinenav.sim.randomize import (
    DISTRIBUTIONS,
    EVAL_SEEDS,
    TRAIN_SEEDS,
    random_fields,
)
from vinenav.sim.spec import (
    PRESETS,
    SpecError,
    VineyardSpec,
    load_spec,
    parse_spec,
    random_spec,
)
from vinenav.sim.world import build_mjcf


def test_one_seed_one_vineyard_and_every_draw_is_a_valid_spec():
    assert random_fields(7) == random_fields(7) and random_fields(7) != random_fields(8)
    specs = [random_spec(s) for s in range(400)]  # each validated by the spec's own limits
    assert len({s.model_dump_json() for s in specs}) == 400


def test_the_draws_span_more_than_the_presets_on_every_varied_axis():
    specs = [random_spec(s) for s in range(400)]
    presets = [VineyardSpec.model_validate(p) for p in PRESETS.values()]
    for name in ("lane_width_m", "line_length_m", "post_spacing_m", "vine_spacing_m", "slope_across_deg",
                 "ruts_depth_m", "canopy_density", "dead_vine_rate", "weed_density_per_m2", "grass_height_m",
                 "lane_heading_deg"):
        drawn = [getattr(s, name) for s in specs]
        known = [getattr(p, name) for p in presets]
        assert min(drawn) <= min(known) and max(drawn) >= max(known), name
        assert name in DISTRIBUTIONS
    for name in ("canopy", "vine_age", "soil", "ground_texture"):
        assert {getattr(s, name) for s in specs} >= {getattr(p, name) for p in presets}, name
    suns = [s.sun.elevation_deg for s in specs]
    assert min(suns) < 12 and max(suns) > 70  # low sun ahead included
    assert sum(s.ruts_depth_m == 0 for s in specs) > 100 and sum(bool(s.ditches) for s in specs) > 100


def test_a_random_vineyard_builds_a_world():
    for seed in (0, 1, 900_000):
        field = Field(random_spec(seed))
        xml = build_mjcf(field, load_robot(), 64, 48)
        assert "<mujoco" in xml and field.plants and len(field.field_map()["features"]) == field.spec.lanes


def test_random_in_a_spec_and_as_a_name(tmp_path):
    assert load_spec("random:12") == random_spec(12)
    got = parse_spec({"random": 12, "lane_width_m": 3.0, "name": "mine"})
    assert got.lane_width_m == 3.0 and got.name == "mine" and got.line_length_m == random_spec(12).line_length_m
    with pytest.raises(SpecError, match="field 'random'"):
        parse_spec({"random": "x"})
    with pytest.raises(SpecError, match="random:N needs a seed"):
        load_spec("random:abc")
    p = tmp_path / "v.yaml"
    p.write_text("random: 5\nvine_lines: 4\n")
    assert load_spec(p).vine_lines == 4 and load_spec(p).seed == 5


def test_evaluation_seeds_are_apart_from_training_seeds():
    from vinenav.sim.randomize import CALIBRATION_SEEDS

    assert not set(EVAL_SEEDS) & set(TRAIN_SEEDS) and len(EVAL_SEEDS) == 1000
    assert not set(CALIBRATION_SEEDS) & (set(TRAIN_SEEDS) | set(EVAL_SEEDS))


def _row(seed, devs, found, interventions=0, completed=True):
    from vinenav.model.evaluate import BIN_NAMES

    row = {"seed": seed, "vineyard": f"random:{seed}",
           "table1": {"bins": BIN_NAMES, "mean_abs_dev_deg": devs, "found": found, "frames": [40, 40, 40, 40, 40]}}
    if interventions is not None:
        row["navigate"] = {"completed": completed, "interventions": interventions, "help_requests": 0,
                           "not_measured": []}
    else:
        row["navigate"] = {"completed": False, "interventions": None, "help_requests": None,
                           "not_measured": ["the trial wrote no results (launcher exit 1)"]}
    return row


def test_the_generalization_summary_and_table():
    from vinenav.experiments.benchmark import render, summarize

    rows = [_row(900_000, [1.0, 0.5, 0.2, 0.5, 1.0], [1, 1, 1, 1, 1]),
            _row(900_001, [3.0, None, 0.4, 1.5, 2.0], [0.5, 0.0, 1.0, 0.9, 0.8], interventions=2, completed=False),
            _row(900_002, [2.0, 1.5, 0.6, 0.5, 1.0], [1, 1, 1, 1, 1], interventions=None)]
    s = summarize(rows)
    assert s["table1_mean_deg"] == [2.0, 1.0, 0.4, 0.83, 1.33]  # a bin with no path found is left out
    assert s["central_found"] == pytest.approx((1.0 + 1.9 / 3 + 1.0) / 3, abs=1e-3)
    assert (s["nav_zero_interventions"], s["nav_interventions"], s["nav_failed_to_report"]) == (1, 2, 1)
    assert "wrong_accepted" not in s  # Table 1 without the navigator's judgement (older results)
    for r, acc, bad in zip(rows, ([1, 1, 1, 1, 1], [0.5, 0.0, 0.9, 0.8, 0.8], [1, 1, 1, 1, 1]), ([0] * 5, [0, 0, 1, 2, 0], [0] * 5)):
        r["table1"].update(accepted=acc, wrong_accepted=bad, floor=0.95, calibrated=True)
    s = summarize(rows)
    assert s["wrong_accepted"] == 3 and s["floor"] == 0.95 and s["calibrated"]
    assert s["central_accepted"] == pytest.approx((1.0 + 1.7 / 3 + 1.0) / 3, abs=1e-3)
    text = render(rows, s)
    assert "3 wrong paths accepted" in text and "calibrated acceptance floor 0.95" in text
    assert "random:900001" in text and "NOT completed, 2 interventions" in text
    assert "no result: the trial wrote no results" in text and "1/3 completed with 0 interventions" in text


def test_collect_random_refuses_the_evaluation_seeds(tmp_path, capsys):
    from vinenav.learning.collect import collect_random

    assert collect_random(str(tmp_path), 3, first_seed=899_999) == 2
    assert "reserved for evaluation (900000-900999)" in capsys.readouterr().err
    assert collect_random(str(tmp_path), 1, first_seed=0) == 2  # seed 0 is not a training seed either
    assert collect_random(str(tmp_path), 1, first_seed=800_123) == 2  # held out for calibrating the confidence
    assert "reserved for calibration (800000-899999)" in capsys.readouterr().err
    assert collect_random(str(tmp_path / "x.mcap"), 1) == 2


def test_the_benchmark_resumes_where_it_stopped(tmp_path, monkeypatch):
    import json

    import vinenav.experiments.benchmark as bm

    ran = []

    def fake_run_one(seed, model, out, size, lanes, nav, say=print, weights=None):
        ran.append(seed)
        if len(ran) == 2 and not resumed:
            raise KeyboardInterrupt  # stopped part way
        return _row(seed, [1.0, 0.5, 0.2, 0.5, 1.0], [1, 1, 1, 1, 1])

    monkeypatch.setattr(bm, "run_one", fake_run_one)
    monkeypatch.setattr("vinenav.model.infer.PathModel", lambda *a: object())
    resumed = False
    with pytest.raises(KeyboardInterrupt):
        bm.main(3, out=str(tmp_path))
    assert len(json.loads((tmp_path / "generalization.json").read_text())["rows"]) == 1
    resumed = True
    ran.clear()
    assert bm.main(3, out=str(tmp_path), resume=True) == 0
    assert ran == [900_001, 900_002]  # the first was kept
    rows = json.loads((tmp_path / "generalization.json").read_text())["rows"]
    assert [r["seed"] for r in rows] == [900_000, 900_001, 900_002]


def test_a_sward_goes_to_its_share_of_the_vineyards_and_greens_only_the_floor():
    """``--sward SHARE``: the same vineyards each time, about SHARE of them, the soil's colour a
    green (what else was drawn stays); the vineyards drawn before are not changed by it."""
    import colorsys

    from vinenav.sim.randomize import SWARD_GREEN, has_sward, with_sward
    from vinenav.sim.spec import load_spec

    seeds = range(600, 1000)
    half = [s for s in seeds if has_sward(s, 0.5)]
    assert 0.4 * len(seeds) < len(half) < 0.6 * len(seeds)
    assert half == [s for s in seeds if has_sward(s, 0.5)]  # drawn the same each time
    assert not any(has_sward(s, 0.0) for s in seeds) and all(has_sward(s, 1.0) for s in seeds)
    assert set(half) <= {s for s in seeds if has_sward(s, 0.8)}  # a larger share keeps the smaller one's
    spec = load_spec("random:600")
    green = with_sward(spec)
    assert green.colors.soil != spec.colors.soil
    hue = colorsys.rgb_to_hsv(*green.colors.soil)[0]
    assert abs(hue - colorsys.rgb_to_hsv(*SWARD_GREEN)[0]) <= 0.06 + 1e-9
    assert green.model_dump(exclude={"colors"}) == spec.model_dump(exclude={"colors"})
    assert green.colors.model_dump(exclude={"soil"}) == spec.colors.model_dump(exclude={"soil"})
    assert load_spec("random:600") == spec  # drawing a sward leaves the vineyard as drawn
