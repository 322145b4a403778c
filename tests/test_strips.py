"""``vinenav evaluate-strips``: views along leafy strips of vineyards never trained on."""

import json
import subprocess
import sys

import pytest

from vinenav.experiments.strips import FIRST_SEED, strip_seeds
from vinenav.learning.negatives import occludes
from vinenav.sim.randomize import CALIBRATION_SEEDS
from vinenav.sim.spec import load_spec


def test_the_strips_come_from_leafy_calibration_vineyards_only():
    seeds = strip_seeds(FIRST_SEED, 3)
    assert len(seeds) == 3 and seeds == sorted(seeds) and seeds[0] >= FIRST_SEED
    assert all(s in CALIBRATION_SEEDS and occludes(load_spec(f"random:{s}")) for s in seeds)
    skipped = [s for s in range(FIRST_SEED, seeds[-1]) if s not in seeds]
    assert all(not occludes(load_spec(f"random:{s}")) for s in skipped)
    with pytest.raises(ValueError, match="calibration seeds"):
        strip_seeds(300, 2)  # a training seed


def test_a_bad_request_is_refused_by_name(tmp_path):
    r = subprocess.run([sys.executable, "-m", "vinenav", "evaluate-strips", "--views", "0"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "--views" in r.stderr
    r = subprocess.run([sys.executable, "-m", "vinenav", "evaluate-strips", "--spread-deg", "50"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "--spread-deg 50: within 0..36" in r.stderr
    r = subprocess.run([sys.executable, "-m", "vinenav", "evaluate-strips", "--borders", "2"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "--borders 2 is not a share" in r.stderr


@pytest.mark.integration
def test_strips_are_judged_three_ways_and_counted(tmp_path):
    r = subprocess.run([sys.executable, "-m", "vinenav", "evaluate-strips", "--vineyards", "1", "--places", "2",
                        "--views", "3", "--borders", "1", "-o", str(tmp_path), "--json"], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["views"] == 6 and len(res["seeds"]) == 1
    c = res["counts"]["packaged"]
    assert set(c) == {"depth", "colour", "look"}
    assert all(0 <= c[k]["accepted"] <= c[k]["found"] <= 6 for k in c)
    assert json.loads((tmp_path / "strips.json").read_text())["views"] == 6
    assert res["borders"] == 1.0
    import cv2

    png = cv2.imread(str(tmp_path / "strips.png"))
    assert png is not None and png.shape == (240, 4 * 320, 3)  # a row of the packaged weights' accepted views
