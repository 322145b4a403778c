"""The calibration of adapted weights on their field's own drive (learning/fieldcal.py)."""

import math

import numpy as np
import pytest

from vinenav.learning import fieldcal


def test_the_truth_of_a_frame_is_the_path_the_network_should_find():
    # the robot turned 10 deg left of the lane (yaw minus the lane's direction) and 0.2 m left of
    # its centre line: the lane runs 10 deg to the right and its centre lies to the right
    (h, o), = fieldcal.truth_of({"visible": True, "heading_rad": math.radians(10), "offset_m": 0.2})
    assert h == pytest.approx(math.radians(-10)) and o == pytest.approx(-0.2 / math.cos(h))
    assert fieldcal.truth_of({"visible": False, "heading_rad": 0.3, "offset_m": 0.1}) == []


def test_held_out_blocks_are_dealt_in_turn_to_the_fit_and_the_levels():
    d = {"block": np.repeat(np.arange(6), 3), "x": np.arange(18)}
    a, b = fieldcal.halves(d)
    assert set(a["block"]) == {0, 2, 4} and set(b["block"]) == {1, 3, 5}
    assert len(a["x"]) + len(b["x"]) == 18


@pytest.mark.integration
def test_the_packaged_weights_are_judged_right_on_lane_views_by_their_labels(tmp_path, monkeypatch):
    """Lane views labelled from the simulator's pose stand for a drive's held-out frames: the
    packaged weights' paths on them come out right by the truth the labels give, not wrong."""
    from vinenav.learning import laneviews
    from vinenav.model.infer import PathModel

    monkeypatch.setenv("VINENAV_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "random-300" / "dataset"
    # on the centre line, where the packaged weights were trained (off it they draw the path under
    # the robot, and the labels' truth says so: their offset is wrong there)
    laneviews.collect_vineyard(300, out, (320, 240), count=2, step_deg=10.0, say=lambda m: None, off_centre=0.0)
    m = PathModel(None, "onnx", calibrated=False)
    m.features = True
    d = fieldcal.collect(m, out, split="val")
    f = d["found"].astype(bool)
    assert f.sum() >= 10
    assert d["right"][f].mean() > 0.6 and d["wrong"][f].mean() < 0.1
    assert set(d["zero_depth"]) == {False, True} and len(d["x"]) == len(d["found"])
