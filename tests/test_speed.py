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


def test_the_ladder_ramps_the_limits_and_caps_at_once():
    """``regulate``: the ramped limits go through the acceleration limit, the caps bound what
    leaves it at once; the slowest wins and is named."""
    from vinenav.autonomy.control import RateLimiter

    lim = RateLimiter(P)
    v, w, bound = speed.regulate(0.8, 0.1, [speed.calibration(True, 0.5, P)], [], lim, 0.1)
    assert v < 0.4 and bound == "calibration"  # ramping up from standstill toward 0.4
    for _ in range(40):
        v, w, bound = speed.regulate(0.8, 0.1, [speed.calibration(True, 0.5, P)], [], lim, 0.1)
    assert v == pytest.approx(0.4) and bound == "calibration"
    v, w, bound = speed.regulate(0.8, 0.1, [speed.calibration(True, 0.5, P)], [speed.state(0.25, P)], lim, 0.1)
    assert v == pytest.approx(0.2) and bound == "state"  # a cap is not ramped: at once
    assert speed.regulate(0.8, 0.1, [], [speed.state(1.0, P)], RateLimiter(P), 0.1)[2] == ""


def test_the_navigator_names_its_own_caps():
    """The state's cap binds below the tracker's limits: it is named, by the one ladder."""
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
    assert nav.tracker.limited_by == "state"  # applied in the tracker's one call of speed.regulate


def test_a_path_its_calibration_refuses_is_ignored_by_every_consumer():
    """One judgement (quality.usable): a confident path whose p_right is under its floor is, for
    the lane state machine, the tracker that steers and the planner without a field, exactly no
    path; the same path above the floor is taken by all three (so the check can fail)."""
    from test_failsafe import _path
    from test_navigate import FM

    from vinenav.autonomy.lane_tracker import LaneTracker
    from vinenav.autonomy.navigator import Navigator
    from vinenav.autonomy.supervisor import plan_sequence
    from vinenav.model.quality import usable

    def refused(t):
        return _path(t).model_copy(update={"heading_rad": 0.2, "offset_m": 0.3, "p_right": 0.5, "floor": 0.9,
                                           "slow_below": 0.95})

    def taken(t):
        return refused(t).model_copy(update={"p_right": 0.97})

    assert not usable(refused(0)) and usable(taken(0))

    def drive(make):
        """(navigator's commands and states, tracker's commands) over 3 s of paths from ``make``."""
        nav, tr, out = Navigator(FM, plan_sequence(FM, "L1", 2)), LaneTracker(), []
        for k in range(45):
            t = int(k * 1e9 / 15)
            paths = {} if make is None else {"front": make(t)}
            v, w, st = nav.step(t, paths)
            tv, tw, status = tr.step(paths.get("front"), t)
            out.append((round(v, 9), round(w, 9), st.state, st.reason, round(tv, 9), round(tw, 9), status))
        return out

    none, no, yes = drive(None), drive(refused), drive(taken)
    assert no == none  # refused: the same as no path at all, in every consumer
    assert yes != none and any(s[6] == "tracking" for s in yes)  # taken: the tracker steers on it
