"""``vinenav collect-negatives``: views outside the outer vine lines, every label empty."""

import numpy as np
import pytest

from vinenav.learning import negatives
from vinenav.recording.dataset import Dataset
from vinenav.sim.field import Field
from vinenav.sim.spec import load_spec


def test_places_lie_outside_the_outer_vine_lines_on_both_sides():
    spec = load_spec("random:217")
    field = Field(spec)
    got = negatives.places(spec, field, 6, np.random.default_rng(0))
    assert [s for s, _, _ in got] == ["first", "last"] * 3
    lo, hi = float(field.line_y[0]), float(field.line_y[-1])
    for side, x, y in got:
        beyond = lo - y if side == "first" else y - hi
        assert 0.4 * spec.lane_width_m - 1e-9 <= beyond <= min(spec.lane_width_m, spec.headland_m - 1.0) + 1e-9
        assert 0.1 * spec.line_length_m <= x <= 0.9 * spec.line_length_m
        assert field.lane_at(x, y) == -1  # in no lane


@pytest.mark.parametrize("seed", [0, 800_000, 900_003])
def test_only_training_seeds(seed, tmp_path, capsys):
    assert negatives.collect_negatives(str(tmp_path), 1, seed) == 2
    assert "training seeds" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_at_least_two_turns(tmp_path, capsys):
    assert negatives.collect_negatives(str(tmp_path), 1, 217, turns=1) == 2
    assert "--turns" in capsys.readouterr().err


@pytest.mark.integration
def test_a_vineyard_becomes_a_dataset_of_empty_labels(tmp_path):
    out = tmp_path / "random-217" / "dataset"
    counts = negatives.collect_vineyard(217, out, (64, 48), turns=2, step_deg=45.0, say=lambda m: None)
    assert counts == {"train": 8, "val": 8}
    ds = Dataset(out)
    assert len(ds) == 16 and len(ds.frames("train")) == 8 and len(ds.frames("val")) == 8
    assert ds.info["width"] == 64 and ds.info["label_width"] == 32 and ds.info["camera"] == "front"
    s = ds.sample(0)
    assert s.rgb.shape == (48, 64, 3) and s.depth_mm.shape == (48, 64) and s.label.shape == (24, 32)
    assert all(ds.sample(i).label.max() == 0 for i in range(len(ds)))  # no path anywhere
    assert all(not m["visible"] for m in ds.meta)
    assert s.rgb.std() > 5  # a rendered view, not a blank image
    yaws = [m["yaw_to_lines_rad"] for m in ds.meta[:8]]
    assert np.ptp(np.unwrap(yaws)) > np.radians(300)  # a full turn


def test_negatives_come_only_from_vineyards_whose_lines_hide_the_lane_beyond():
    """Through a winter or budbreak line the lane beyond is in view: no negative there."""
    seeds = negatives.seeds_from(217, 3)
    assert len(seeds) == 3 and seeds == sorted(seeds) and seeds[0] >= 217
    for s in seeds:
        spec = load_spec(f"random:{s}")
        assert spec.canopy == "leafy" and spec.canopy_density >= negatives.MIN_DENSITY
    skipped = [s for s in range(217, seeds[-1]) if s not in seeds]
    assert skipped and all(not negatives.occludes(load_spec(f"random:{s}")) for s in skipped)
    assert negatives.seeds_from(799_999, 5) == ([799_999] if negatives.occludes(load_spec("random:799999")) else [])


def test_along_the_strip_faces_along_the_vine_line_beyond_it():
    """--along: a drive along the strip beside the place's vine line, either way along it."""
    spec = load_spec("random:217")
    field = Field(spec)
    rng = np.random.default_rng(3)
    lo, hi = float(field.line_y[0]), float(field.line_y[-1])
    for place in negatives.places(spec, field, 2, rng):
        poses = negatives.poses_at(place, 40, True, spec, field, rng, 9.0)
        assert len(poses) == 40
        xs = [x for x, _, _ in poses]
        assert np.ptp(xs) > 0.3 * spec.line_length_m  # spread along the line, not one spot
        for x, y, psi in poses:
            beyond = lo - y if place[0] == "first" else y - hi
            assert 0.4 * spec.lane_width_m - 1e-9 <= beyond <= min(spec.lane_width_m, spec.headland_m - 1.0) + 1e-9
            assert field.lane_at(x, y) == -1
            along = abs(np.degrees((psi + np.pi / 2) % np.pi - np.pi / 2))  # off the line's direction, either way
            assert along <= 2.5 * negatives.ALONG_SPREAD_DEG + 1e-9
        ways = [np.cos(psi) > 0 for _, _, psi in poses]
        assert 0 < sum(ways) < len(ways)  # both ways along the line
    wide = negatives.poses_at(negatives.places(spec, field, 1, rng)[0], 200, True, spec, field, rng, 9.0, 16.0)
    turned = np.array([abs(np.degrees((psi + np.pi / 2) % np.pi - np.pi / 2)) for _, _, psi in wide])
    assert turned.max() <= 40.0 + 1e-9 and (turned > 2.5 * negatives.ALONG_SPREAD_DEG).sum() > 10
    turn = negatives.poses_at(("first", 10.0, lo - 1.0), 8, False, spec, field, rng, 45.0)
    assert {(x, y) for x, y, _ in turn} == {(10.0, lo - 1.0)}  # a turn stays on the spot
    assert np.ptp(np.unwrap([p for _, _, p in turn])) == pytest.approx(np.radians(315))


@pytest.mark.integration
def test_along_the_strip_becomes_a_dataset_that_says_so(tmp_path):
    out = tmp_path / "random-217" / "dataset"
    counts = negatives.collect_vineyard(217, out, (64, 48), turns=2, step_deg=45.0, say=lambda m: None, along=True,
                                        sward=1.0, borders=1.0)
    assert counts == {"train": 8, "val": 8}
    ds = Dataset(out)
    assert ds.info["along"] is True and "along the strips" in ds.info["source"]
    assert ds.info["sward"] is True and ds.info["borders"] is True  # every vineyard grassed and bounded at 1
    assert all(ds.sample(i).label.max() == 0 for i in range(len(ds)))
    assert len({m["x_m"] for m in ds.meta}) > 8  # frames from many points along the line


def test_a_sward_share_outside_0_1_is_refused_by_name(tmp_path, capsys):
    assert negatives.collect_negatives(str(tmp_path), 1, 217, sward=1.5) == 2
    assert "--sward 1.5" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_a_mount_share_outside_0_1_is_refused_by_name(tmp_path, capsys):
    assert negatives.collect_negatives(str(tmp_path), 1, 217, mounts=-0.5) == 2
    assert "--mounts -0.5" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_a_border_share_outside_0_1_is_refused_by_name(tmp_path, capsys):
    assert negatives.collect_negatives(str(tmp_path), 1, 217, borders=1.2) == 2
    assert "--borders 1.2" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_borders_are_drawn_for_a_share_of_the_vineyards_apart_from_the_vineyard_itself():
    from vinenav.sim.randomize import has_borders

    drawn = [has_borders(s, 0.5) for s in range(300, 500)]
    assert 0.35 < np.mean(drawn) < 0.65 and drawn == [has_borders(s, 0.5) for s in range(300, 500)]
    assert not any(has_borders(s, 0.0) for s in range(300, 400)) and all(has_borders(s, 1.0) for s in range(300, 400))
    spec = load_spec("random:217")
    bounded, yes = negatives.spec_with_borders(spec, 1.0)
    assert yes and bounded.look.borders and not spec.look.borders
    assert bounded.model_copy(update={"look": spec.look}) == spec  # nothing else of the vineyard changed
