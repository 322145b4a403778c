"""Field maps made on site (vinenav/learning/field.py, vinenav/mapping/survey.py): a survey of a teleoperated RTK drive of every
lane of the simulator's vineyards against the vineyard's own lanes, a walk with a receiver on a
pole, vine-line points with surveying noise, what a survey refuses, the checks, the picture."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from schemas import RTK, RtkFix, encode
from vinenav.hardware.robot import robot_lever
from vinenav.learning import field as fc
from vinenav.learning.drives import survey_drive
from vinenav.mapping import survey as fs
from vinenav.mapping.fieldmap import load_field_map, parse_field_map
from vinenav.mapping.geo import EnuFrame
from vinenav.recording.mcapio import RecordingWriter
from vinenav.sim.field import Field
from vinenav.sim.spec import load_spec

_DRIVES: dict = {}


def drive_of(name: str, tmp_path_factory):
    """A teleoperated RTK drive of every lane of a preset (made once per test session)."""
    if name not in _DRIVES:
        d = tmp_path_factory.mktemp(f"survey-{name}")
        r = survey_drive(load_spec(name), d / "run.mcap", seed=3)
        assert r["done"]
        _DRIVES[name] = (d / "run.mcap", load_field_map(r["truth"]))
    return _DRIVES[name]


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.parametrize("name", ["crt", "vg3", "rn"])
def test_a_teleop_drive_of_every_lane_gives_every_lane_within_5cm(name, tmp_path_factory):
    run, truth = drive_of(name, tmp_path_factory)
    s = fc.survey([run], robot_lever())
    fm = parse_field_map(s.geojson())
    rows = fs.accuracy(fm, truth)
    assert all(r["found"] for r in rows) and len(fm.lanes) == len(truth.lanes), name
    mean = np.mean([r["mean_m"] for r in rows])
    assert mean < 0.05, fc.format_accuracy(rows)
    assert max(r["heading_deg"] for r in rows) < 0.3
    assert max(max(r["start_m"], r["end_m"]) for r in rows) < 1.5  # lane ends within the overrun's spread
    spec = load_spec(name)
    assert all(abs(ln.width_m - spec.lane_width_m) < 0.15 for ln in s.lanes)
    assert len(s.vine_lines) == spec.vine_lines
    assert fs.check(s.geojson()) == ([], [])


@pytest.mark.integration
@pytest.mark.slow
def test_without_the_lever_arm_a_slope_moves_the_lanes(tmp_path_factory):
    """crt's 10 deg cross slope with the INS 0.75 m up: 0.13 m downhill if the lever is ignored."""
    run, truth = drive_of("crt", tmp_path_factory)
    rows = fs.accuracy(parse_field_map(fc.survey([run], None).geojson()), truth)
    assert np.mean([r["mean_m"] for r in rows]) > 0.08


def write_track(path, en, enu, pos_type="NARROW_INT", valid=True, t0=0.0, hz=10.0):
    w = RecordingWriter(path)
    try:
        for k, (e, n) in enumerate(en):
            lat, lon, h = enu.to_geodetic(float(e), float(n), 0.0)
            t = int((t0 + k / hz) * 1e9)
            w.write(RTK.key(), encode(RtkFix(stamp_ns=t, lat_deg=lat, lon_deg=lon, height_m=h, pos_type=pos_type,
                                             valid=valid)), t, t)
    finally:
        w.close()


def walk(lanes_y, length=60.0, step=0.12, rng=None, wobble=0.1, turn_r=1.5):
    """Someone walking a receiver on a pole down lanes at y (serpentine), with a sway."""
    rng = rng or np.random.default_rng(0)
    pts = []
    for i, y in enumerate(lanes_y):
        xs = np.arange(-1.5, length + 1.5, step)
        if i % 2:
            xs = xs[::-1]
        sway = wobble * np.sin(xs / 4.0 + i) + rng.normal(0, 0.02, len(xs))
        pts += [(x, y + s) for x, s in zip(xs, sway)]
        if i + 1 < len(lanes_y):  # a half-circle in the headland to the next lane
            x_end = xs[-1]
            y2 = lanes_y[i + 1]
            c = (x_end, (y + y2) / 2)
            r = abs(y2 - y) / 2
            for a in np.linspace(-math.pi / 2, math.pi / 2, 25):
                sgn = 1 if i % 2 == 0 else -1
                pts.append((c[0] + sgn * r * math.cos(a), c[1] + r * math.sin(a) * np.sign(y2 - y)))
    return np.array(pts)


ENU = EnuFrame(46.5, 7.2, 500.0)


def test_a_walk_with_a_pole_receiver_gives_the_lanes_named_from_the_first(tmp_path):
    ys = [0.0, 2.5, 5.0, 7.5]
    run = tmp_path / "walk.mcap"
    write_track(run, walk(ys[::-1]), ENU)  # walked from the far side: L1 is the lane at y = 7.5
    s = fc.survey([run], None)
    assert [ln.id for ln in s.lanes] == ["L1", "L2", "L3", "L4"]
    fm = parse_field_map(s.geojson())
    got = [fm.enu.to_enu(*ENU.to_geodetic(0, 0, 0)[:2])]  # the datums differ: compare in one frame
    for ln, y in zip(fm.lanes, ys[::-1]):
        mid = 0.5 * (ln.start + ln.end) - np.array(got[0][:2])
        assert abs(mid[1] - y) < 0.05 and abs(ln.length_m - 60.0) < 1.0  # walked 0..60 m, 1.5 m beyond
    assert all(abs(ln.width_m - 2.5) < 0.05 for ln in s.lanes)
    d = fm.lanes[0].direction  # start -> end: the way the first lane was walked (+x, east)
    assert d[0] > 0.99


@pytest.mark.integration
def test_what_a_survey_cannot_use_is_said(tmp_path):
    en = walk([0.0, 3.0])
    run = tmp_path / "single.mcap"
    write_track(run, en, ENU, pos_type="SINGLE")
    with pytest.raises(fs.FieldSurveyError, match="no RTK fixed solution.*SINGLE"):
        fc.survey([run], None)
    # a short pass is refused (said), the long ones are lanes
    w2 = walk([0.0, 3.0])
    up = np.array([(w2[-1, 0], y) for y in np.arange(3.1, 9.0, 0.1)])  # across the headland
    short = np.array([(x, 9.0) for x in np.arange(w2[-1, 0], w2[-1, 0] - 12, -0.1)])  # 12 m into the next lane
    run2 = tmp_path / "short.mcap"
    write_track(run2, np.concatenate([w2, up, short]), ENU)
    s = fc.survey([run2], None)
    assert len(s.lanes) == 2 and any("shorter than 20 m" in r for r in s.refused)
    # two lanes that cross
    x = np.arange(0, 60, 0.1)
    a = np.stack([x, np.zeros_like(x)], -1)
    b = np.stack([x[::-1], 0.12 * x[::-1] - 3.0], -1)  # 6.8 deg across
    run3 = tmp_path / "cross.mcap"
    write_track(run3, np.concatenate([a, b]), ENU)
    with pytest.raises(fs.FieldSurveyError, match="lanes crossing"):
        fc.survey([run3], None)
    assert subprocess.run([sys.executable, "-m", "vinenav", "field", "survey", str(run), "-o",
                           str(tmp_path / "x.geojson")], capture_output=True, text=True).returncode == 2


def test_vine_line_points_with_survey_noise_give_the_lanes(tmp_path):
    spec = load_spec("vg3").model_copy(update={"survey_noise_m": 0.0})
    f = Field(spec)
    truth = parse_field_map(f.field_map())
    rng = np.random.default_rng(5)
    rows = ["line,lat,lon,height"]
    feats = []
    for i, y in enumerate(f.line_y):
        pts = []
        for x in (0.0, spec.line_length_m / 2, spec.line_length_m):  # both ends and a mid-post
            e, n = f.to_enu(x + rng.normal(0, 0.03), y + rng.normal(0, 0.03))
            lat, lon, h = f.enu.to_geodetic(float(e), float(n), 0.0)
            rows.append(f"V{i + 1},{lat:.9f},{lon:.9f},{h:.3f}")
            pts.append([lon, lat, h])
        feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": pts},
                      "properties": {"line": f"V{i + 1}"}})
    (tmp_path / "points.csv").write_text("\n".join(rows) + "\n")
    (tmp_path / "lines.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    for src in ("points.csv", "lines.geojson"):
        s = fs.from_points(fs.read_points(tmp_path / src))
        got = fs.accuracy(parse_field_map(s.geojson()), truth)
        assert all(r["found"] for r in got) and len(s.lanes) == spec.lanes
        assert np.mean([r["mean_m"] for r in got]) < 0.05, fc.format_accuracy(got)
        assert max(max(r["start_m"], r["end_m"]) for r in got) < 0.15
        assert all(abs(r["width_m"] - spec.lane_width_m) < 0.1 for r in got)
    (tmp_path / "bad.csv").write_text("line,lat,lon\nV1,46.5,7.2\nV2,46.5,7.3\nV2,46.6,7.3\n")
    with pytest.raises(fs.FieldSurveyError, match="V1: one point"):
        fs.from_points(fs.read_points(tmp_path / "bad.csv"))
    (tmp_path / "cols.csv").write_text("name,x,y\n")
    with pytest.raises(fs.FieldSurveyError, match="line,lat,lon"):
        fs.read_points(tmp_path / "cols.csv")


def _map(lanes, enu=ENU):
    return fs.to_geojson(enu, [fs.SurveyedLane(f"L{i + 1}", i + 1, np.array(a, float), np.array(b, float), w)
                               for i, (a, b, w) in enumerate(lanes)], [])


def test_check_names_what_is_wrong():
    good = [((0, 0), (60, 0), 2.5), ((0, 2.5), (60, 2.5), 2.5), ((0, 5), (60, 5), 2.5)]
    assert fs.check(_map(good)) == ([], [])
    errs, _ = fs.check(_map([good[0], ((0, 2.5), (60, 10.0), 2.5), good[2]]))
    assert any(e.startswith("L2: not parallel") for e in errs) and any("L2 and L3: cross or overlap" in e for e in errs)
    errs, _ = fs.check(_map([good[0], ((0, 2.5), (60, 2.5), 0.4), good[2]]))
    assert any("L2: width_m 0.4 m outside" in e for e in errs)
    errs, _ = fs.check(_map([good[0], good[1], ((0, 10.0), (60, 10.0), 2.5)]))
    assert any("L2 and L3: 7.50 m apart but 2.50 m wide" in e for e in errs)
    errs, _ = fs.check(_map([good[0], ((60, 2.5), (0, 2.5), 2.5)]))
    assert any("L2: runs the other way" in e for e in errs)
    errs, _ = fs.check({"type": "FeatureCollection", "features": []})
    assert errs and "no lanes" in errs[0]


@pytest.mark.integration
@pytest.mark.slow
def test_a_survey_map_is_a_field_map_qgis_and_the_stack_read(tmp_path, tmp_path_factory):
    run, _ = drive_of("vg3", tmp_path_factory)
    out = tmp_path / "field.geojson"
    assert fc.main_survey([str(run)], str(out), truth=None) == 0
    doc = json.loads(out.read_text())
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds.count("lane") == 4 and kinds.count("vine_line") == 5
    assert all(f["geometry"]["type"] == "LineString" and len(f["geometry"]["coordinates"][0]) == 3
               for f in doc["features"])
    assert len(load_field_map(out).lanes) == 4  # vine lines are not lanes
    png = tmp_path / "map.png"
    assert fc.main_show(str(out), [str(run)], str(png)) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    assert fc.main_check(str(out)) == 0
