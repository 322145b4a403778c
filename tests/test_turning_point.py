"""``vinenav evaluate-turning-point``: which line each side camera looks at, the summary's
counts, and a short measurement on vg3 (its gap of dead young vines before lane 2's end)."""

from __future__ import annotations

import pytest

from vinenav.experiments.turning_point import View, _views_of, expand, summarize
from vinenav.sim.spec import load_spec


def test_the_outer_lines_are_told_apart():
    spec = load_spec("vg3")
    views = _views_of(spec, 3)
    assert len(views) == 12
    outer = {(lane, fwd, cam) for lane, fwd, cam, o in views if o}
    # lane 0 lies between line 0 (the outer one) and line 1: facing +x the right camera sees line 0
    assert outer == {(0, True, "right"), (0, False, "left")}


def test_the_summary_counts_inner_views_early_and_late_and_outer_ones_apart():
    views = [View("v", 0, "end", "left", False, near_only=-5.0, with_structure=1.2),
             View("v", 0, "end", "right", True, near_only=-9.0, with_structure=-9.0),
             View("v", 1, "end", "left", False, near_only=1.0, with_structure=None),
             View("v", 1, "start", "left", False, near_only=0.0, with_structure=2.0)]
    s = summarize(views)
    assert s.views == 4 and s.outer_views == 1
    assert s.early == {"near_only": 1, "with_structure": 0}
    assert s.late == {"near_only": 0, "with_structure": 1}
    assert s.outer_early == {"near_only": 1, "with_structure": 1}
    assert s.median_m["with_structure"] == pytest.approx(1.6)


def test_random_ranges_expand():
    assert expand(["crt", "random:5-7"]) == ["crt", "random:5", "random:6", "random:7"]


@pytest.mark.integration
def test_vg3_rises_past_the_end_posts_with_both_rules():
    from vinenav.experiments.turning_point import measure

    views = measure("vg3", lanes=2, step_m=0.25, before_m=6.0, after_m=3.0)
    inner = [v for v in views if not v.outer]
    assert len(inner) == 6
    for v in inner:
        assert v.with_structure is not None and 0.0 <= v.with_structure <= 2.5, v
        assert v.near_only is not None and v.near_only <= v.with_structure, v
