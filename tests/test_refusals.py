"""A help request says why its camera drove nothing (autonomy/refusals.py), and the advice to adapt
the weights when the field's frames are unlike their training."""

from schemas import DetectedPath, LaneState
from vinenav.autonomy.refusals import ADVICE, Refusals, kind
from vinenav.model.quality import NOVELTY_REFUSAL

NOVEL = "refused: the frame is unlike any the calibration judged (novelty 2.41 over its ceiling 1.50)"
LOW = "refused: p_right 0.62 below the calibrated floor 0.93"
FLAT = "flat heatmap: too few confident rows"


def test_refusals_are_told_by_kind_with_the_newest_quoted():
    assert kind(LOW) == "refused: p_right below the calibrated floor" == kind("refused: p_right 0.10 below the "
                                                                            "calibrated floor 0.95")
    assert kind(NOVEL) == "refused: the frame is unlike any the calibration judged" == NOVELTY_REFUSAL
    r = Refusals(window=10)
    assert r.summary("front") == ""
    for reason in ["", LOW, FLAT, FLAT, "refused: p_right 0.40 below the calibrated floor 0.93", FLAT]:
        r.note("front", reason)
    s = r.summary("front")
    assert s.startswith("of its last 6 paths 5 not driven (3 flat heatmap: too few confident rows, "
                        "2 refused: p_right below the calibrated floor; last: flat heatmap")
    assert ADVICE not in s  # a lane not seen, not a field unlike the training
    assert r.summary("back") == ""
    for _ in range(12):
        r.note("front", "")
    assert r.summary("front") == ""  # the window moved on: all driven


def test_a_field_unlike_the_training_is_told_to_adapt_the_weights():
    r = Refusals(window=30)
    for k in range(30):
        r.note("front", NOVEL if k % 3 else FLAT)
    s = r.summary("front")
    assert "20 refused: the frame is unlike any the calibration judged" in s and "novelty 2.41 over its ceiling" in s
    assert s.endswith(ADVICE) and "vinenav adapt" in s


def test_the_navigator_s_help_request_carries_the_refusals_of_the_camera_it_waited_on():
    from test_navigate import FM

    from vinenav.autonomy.navigator import Navigator
    from vinenav.autonomy.supervisor import plan_sequence

    nav = Navigator(FM, plan_sequence(FM, "L1", 2))
    tick = round(1e9 / 15)
    for k in range(15 * 5):
        t = k * tick
        ok = k < 15
        # a path for 1 s, then the same path refused for its novelty on every new frame
        p = DetectedPath(stamp_ns=t, camera="front", ref_stamp_ns=t, found=True, confidence=0.9, valid=True,
                         p_right=0.97 if ok else 0.0, floor=0.9, reason="" if ok else NOVEL)
        _, _, state = nav.step(t, {"front": p})
        if state.state == LaneState.HELP:
            break
    assert state.state == LaneState.HELP
    assert state.reason.startswith("front camera: no path for 3 s; front camera: of its last 45 paths")
    assert "novelty 2.41 over its ceiling 1.50" in state.reason and state.reason.endswith(ADVICE)
    assert nav.transitions[-1][3] == state.reason == nav.mem.reason
