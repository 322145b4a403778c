"""Speed regulation: each named constraint alone, and the order they are applied in."""

import math

import pytest

from vinenav.autonomy import speed
from vinenav.autonomy.control import ControlParams

P = ControlParams()  # top speed 0.8 m/s, creep 0.15 m/s


def test_curvature_and_confidence():
    straight = speed.curvature_and_confidence(0.0, 1.0, P).mps
    assert straight == pytest.approx(P.v_max_mps)
    assert speed.curvature_and_confidence(0.2, 1.0, P).mps == pytest.approx(0.8 / 1.8)  # a bend: slower
    assert speed.curvature_and_confidence(0.0, 0.1, P).mps == pytest.approx(P.v_min_mps)  # unsure: creep
    half = speed.curvature_and_confidence(0.0, 0.4, P).mps
    assert P.v_min_mps < half < straight


def test_path_age_and_calibration_only_when_they_apply():
    assert speed.path_age(0.5, 1.0, 0.3, P).mps == math.inf
    assert speed.path_age(1.5, 1.0, 0.3, P).mps == pytest.approx(0.24)
    assert speed.calibration(False, 0.5, P).mps == math.inf
    assert speed.calibration(True, 0.5, P).mps == pytest.approx(0.4)


def test_state_and_perception_rate():
    assert speed.state(0.5, P).mps == pytest.approx(0.4)
    assert speed.perception_rate(None, 0.135, 0.4, P).mps == pytest.approx(0.8)
    assert speed.perception_rate(1 / 15, 0.135, 0.4, P).mps == pytest.approx(0.8)
    assert speed.perception_rate(0.4, 0.135, 0.4, P).mps == pytest.approx(0.24)
    assert speed.perception_rate(2.0, 0.135, 0.4, P).mps == pytest.approx(0.24)  # at most down to 30 %


def test_the_slowest_binds_and_is_named():
    limits = [speed.state(0.5, P), speed.perception_rate(0.4, 0.135, 0.4, P), speed.calibration(False, 0.5, P)]
    assert speed.slowest(0.7, limits) == (pytest.approx(0.24), "perception rate")
    assert speed.slowest(0.1, limits) == (0.1, "")  # none binds


def test_the_tracker_says_which_constraint_bound():
    from schemas import DetectedPath
    from vinenav.autonomy.lane_tracker import LaneTracker

    tr = LaneTracker()
    path = DetectedPath(camera="front", heading_rad=0.0, offset_m=0.0, confidence=0.9, found=True,
                        p_right=0.6, floor=0.5, slow_below=0.7)  # accepted, but below the slow-down
    for k in range(40):
        v, _, _ = tr.step(path, int(k * 1e9 / 15))
    assert tr.limited_by == "calibration" and v == pytest.approx(0.4)


def test_the_navigator_names_its_own_caps():
    """The state's cap binds below the tracker's limits: the navigator names it, the tracker is left alone."""
    from test_failsafe import _path
    from test_navigate import FM

    from vinenav.autonomy.navigator import Navigator
    from vinenav.autonomy.supervisor import Action, plan_sequence

    nav = Navigator(FM, plan_sequence(FM, "L1", 2))
    for k in range(40):
        t = int(k * 1e9 / 15)
        nav._obs("front", {"front": _path(t)}, t)  # the camera's paths flow: it is ready, at full rate
        v, _ = nav._command(Action("track", "front", speed_scale=0.25), {"front": _path(t)}, t)
    assert nav.limited_by == "state" and v == pytest.approx(0.2)
    assert nav.tracker.limited_by == ""
