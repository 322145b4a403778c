"""``vinenav evaluate``, ``report`` and ``export`` on a synthetic recording with known deviations.

The drive (base_link, ENU, 1 m of east/west per second so every 1 Hz sample lies on a whole metre):
- lane L1 (0,0) -> (40,0), driven east on the line n = -0.01 e: position -0.01 e (right of the
  lane), heading atan(-0.01) = -0.573 deg;
- a headland leg north at e = 44 (no lane);
- lane L2 (0,3) -> (40,3), driven west (against its surveyed direction) on n = 3.1: 0.1 m north
  of the centre, which is to the right of a robot going west: position -0.10, heading 0.

The RTK fixes are those of an INS 0.75 m up and 0.2 m behind base_link on a 10 deg cross slope
(roll 10 deg): the evaluation must take the lever arm off to get the numbers above.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from schemas import (
    ESTOP,
    PATH,
    RGBD_TOPIC,
    RTK,
    SIM_EVENT,
    DetectedPath,
    EStop,
    Image,
    Intrinsics,
    RtkFix,
    SimEvent,
    encode,
)
from schemas import RGBD as RgbdMsg
from vinenav.geometry.frames import ins_from_base, rpy_matrix
from vinenav.mapping.geo import EnuFrame
from vinenav.recording.mcapio import RecordingWriter

LAT0, LON0 = 42.8735, -77.0286
LEVER = np.array([-0.20, 0.0, 0.75])
ROLL = math.radians(10.0)


def field_map() -> dict:
    enu = EnuFrame(LAT0, LON0, 0.0)

    def ll(e, n):
        lat, lon, _ = enu.to_geodetic(e, n, 0.0)
        return [lon, lat, 0.0]

    return {"type": "FeatureCollection", "properties": {"datum": [LON0, LAT0, 0.0]},
            "features": [{"type": "Feature", "properties": {"id": f"L{k + 1}", "order": k},
                          "geometry": {"type": "LineString", "coordinates": [ll(0, 3.0 * k), ll(40, 3.0 * k)]}}
                         for k in range(2)]}


def base_at(t: float) -> tuple[float, float, float]:
    """(e, n, yaw) of base_link at time t (s)."""
    if t <= 44:
        return t, -0.01 * t, math.atan2(-0.01, 1.0)
    if t <= 48:
        return 44.0, -0.44 + (3.1 + 0.44) * (t - 44) / 4, math.pi / 2
    return 44.0 - (t - 48), 3.1, math.pi


def write_recording(path, frames: bool = False) -> None:
    enu = EnuFrame(LAT0, LON0, 0.0)
    w = RecordingWriter(path)
    for k in range(0, 921):  # 10 Hz, 0..92 s
        t_ns = k * 100_000_000
        e, n, yaw = base_at(t_ns / 1e9)
        R = rpy_matrix(ROLL, 0.0, yaw)
        p = ins_from_base(np.array([e, n, 0.0]), R, LEVER)
        lat, lon, h = enu.to_geodetic(*p)
        fix = RtkFix(stamp_ns=t_ns, lat_deg=lat, lon_deg=lon, height_m=h, roll_deg=math.degrees(ROLL),
                     azimuth_deg=(90.0 - math.degrees(yaw)) % 360.0, pos_type="INS_RTKFIXED", valid=True)
        w.write(RTK.key(), encode(fix), t_ns, t_ns)
        if frames and k % 50 == 0:
            rgb = np.full((48, 64, 3), 90, np.uint8)
            depth = np.full((48, 64), 3000, np.uint16)
            msg = RgbdMsg(stamp_ns=t_ns, camera="front",
                          rgb=Image(width=64, height=48, encoding="rgb8", data=rgb.tobytes()),
                          depth=Image(width=64, height=48, encoding="16UC1", data=depth.tobytes()),
                          intrinsics=Intrinsics(width=64, height=48, fx=60.0, fy=60.0, cx=32.0, cy=24.0))
            path_msg = DetectedPath(stamp_ns=t_ns, camera="front", ref_stamp_ns=t_ns, found=True, confidence=0.8,
                                    u_px=[30.0, 31.0, 32.0], v_px=[40.0, 30.0, 20.0], score=[0.9, 0.8, 0.2],
                                    bev_x_m=[1.0, 2.0, 3.0], bev_y_m=[0.0, 0.01, 0.02])
            w.write(PATH.key(cam="front"), encode(path_msg), t_ns, t_ns)
            w.write(RGBD_TOPIC.key(cam="front"), encode(msg), t_ns, t_ns)
    # one intervention by the simulator's safety driver, an operator's e-stop engaged twice, and
    # a stop from the stack's own safety that is not an intervention
    w.write(SIM_EVENT.key(), encode(SimEvent(stamp_ns=20_000_000_000, kind="intervention", detail="lane_departure",
                                             x_m=20.0, y_m=-0.2)), 20_000_000_000, 20_000_000_000)
    for t_s, engaged, src in ((30, True, "operator"), (31, False, "operator"), (60, True, "operator"),
                              (70, True, "watchdog")):
        w.write(ESTOP.key(), encode(EStop(stamp_ns=t_s * 10**9, engaged=engaged, source=src, reason="test")),
                t_s * 10**9, t_s * 10**9)
    w.close()


@pytest.fixture()
def run_dir(tmp_path):
    (tmp_path / "vineyard").mkdir()
    (tmp_path / "vineyard" / "field.geojson").write_text(json.dumps(field_map()))
    write_recording(tmp_path / "run.mcap", frames=True)
    return tmp_path


def expected(values) -> dict:
    v = np.asarray(values, float)
    return {"mean": float(np.abs(v).mean()), "std": float(np.abs(v).std()), "max": float(v[np.argmax(np.abs(v))])}


def test_deviations_of_a_known_drive_are_exact(run_dir):
    from vinenav.experiments.metrics import evaluate

    code, rep = evaluate([f"synthetic={run_dir / 'run.mcap'}"], json_out=str(run_dir / "ev.json"),
                         plot_out=str(run_dir / "ev.png"), quiet=True)
    assert code == 0
    (t,) = rep["trials"]
    assert t["name"] == "synthetic" and t["interventions"] == 3
    assert [w["what"].split(":")[0] for w in t["where"]] == ["lane_departure", "e-stop by operator", "e-stop by operator"]
    # L1 east (e = 0..40, n = -0.01 e) then L2 west (n = 3.1, e = 40..0); the 12 m circles split
    # each lane into 13 entering, 15 tracking and 13 exiting samples
    l1 = {"entering": [-0.01 * e for e in range(0, 13)], "tracking": [-0.01 * e for e in range(13, 28)],
          "exiting": [-0.01 * e for e in range(28, 41)]}
    for part in ("tracking", "exiting", "entering"):
        want = expected(l1[part] + [-0.10] * len(l1[part]))
        got = t["position_m"][part]
        assert got["samples"] == 2 * len(l1[part])
        for k in ("mean", "std", "max"):
            assert got[k] == pytest.approx(want[k], abs=2e-4), (part, k)
        h = expected([math.degrees(math.atan(-0.01))] * len(l1[part]) + [0.0] * len(l1[part]))
        for k in ("mean", "std", "max"):
            assert t["heading_deg"][part][k] == pytest.approx(h[k], abs=2e-3), (part, k)
    assert t["max_tracking_deviation_at"]["lane"] == "L1" and t["max_tracking_deviation_at"]["e_m"] == pytest.approx(27, abs=0.01)
    saved = json.loads((run_dir / "ev.json").read_text())
    assert saved["trials"][0]["position_m"]["tracking"]["mean"] == pytest.approx(t["position_m"]["tracking"]["mean"])
    assert (run_dir / "ev.png").stat().st_size > 10_000


def test_the_lever_arm_matters_on_a_slope(run_dir):
    """Measured at the INS point as reported, the 10 deg roll moves every sample 0.13 m sideways."""
    from vinenav.experiments.metrics import evaluate

    _, at_base = evaluate([str(run_dir / "run.mcap")], quiet=True)
    _, at_ins = evaluate([str(run_dir / "run.mcap")], at_ins=True, quiet=True)
    shift = 0.75 * math.sin(ROLL)  # the INS is this far right of base_link, on both lanes
    base = at_base["trials"][0]["position_m"]["tracking"]["mean"]
    assert base == pytest.approx(0.15, abs=2e-4)
    assert at_ins["trials"][0]["position_m"]["tracking"]["mean"] == pytest.approx(base + shift, abs=0.01)


def test_table_layout_and_reference_row(run_dir):
    from vinenav.experiments.metrics import evaluate, format_table

    _, rep = evaluate([f"Trial1={run_dir / 'run.mcap'}"], reference=str(run_dir / "run.mcap"), quiet=True)
    names = [t["name"] for t in rep["trials"]]
    assert names == ["Trial1", "RTK-GPS"] and rep["trials"][1]["reference"] is True
    text = format_table(rep["trials"])
    head, cols, row1, row2 = text.splitlines()
    assert "Positional deviation" in head and "Heading deviation" in head
    assert cols.split()[:4] == ["#Int.", "Row", "tracking", "Exiting"]
    assert row1.startswith("Trial1") and row2.startswith("RTK-GPS")
    p = rep["trials"][0]["position_m"]["tracking"]
    assert f"{p['mean']:.2f} ± {p['std']:.2f}, {p['max']:.2f}" in row1


def test_evaluate_command_and_clear_errors(run_dir, tmp_path_factory):
    from vinenav.cli import main

    out = run_dir / "cli.json"
    assert main(["evaluate", str(run_dir / "run.mcap"), "--json", str(out)]) == 0
    assert json.loads(out.read_text())["trials"][0]["interventions"] == 3
    empty = tmp_path_factory.mktemp("empty")
    w = RecordingWriter(empty / "run.mcap")
    w.close()
    assert main(["evaluate", str(empty / "run.mcap"), "--field", str(run_dir / "vineyard" / "field.geojson")]) == 2
    assert main(["evaluate", str(empty / "missing.mcap")]) == 2
    write_recording(empty / "lone.mcap")
    assert main(["evaluate", str(empty / "lone.mcap")]) == 2  # no field map beside it, none given


def test_report_page_has_the_table_plot_and_frames(run_dir):
    from vinenav.experiments.report import report

    page = report([str(run_dir / "run.mcap")], str(run_dir / "report.html"), frames=3)
    text = page.read_text()
    assert "Positional deviation" in text and text.count("data:image/jpeg;base64,") == 3
    assert "data:image/png;base64," in text and "lane_departure" in text
    assert (run_dir / "report.png").is_file() and (run_dir / "report.json").is_file()


def test_foxglove_export_uses_foxglove_schemas(run_dir):
    from mcap.reader import make_reader

    from vinenav.recording.export import export_foxglove

    res = export_foxglove(run_dir / "run.mcap", run_dir / "view.mcap", progress=False)
    assert res["undecodable"] == 0
    with open(run_dir / "view.mcap", "rb") as f:
        r = make_reader(f)
        summ = r.get_summary()
        kinds = {c.topic: summ.schemas[c.schema_id].name for c in summ.channels.values()}
        counts = summ.statistics.channel_message_counts
        n = {c.topic: counts[cid] for cid, c in summ.channels.items()}
    assert kinds["/cams/front/rgb"] == "foxglove.RawImage" and kinds["/cams/front/depth"] == "foxglove.RawImage"
    assert kinds["/cams/front/calibration"] == "foxglove.CameraCalibration"
    assert kinds["/cams/front/path"] == "foxglove.ImageAnnotations"
    assert kinds["/gps/rtk"] == "foxglove.LocationFix" and kinds["/tf"] == "foxglove.FrameTransform"
    assert kinds["/path/front/bev"] == "foxglove.SceneUpdate" and kinds["/field"] == "foxglove.GeoJSON"
    assert n["/gps/rtk"] == 921 and n["/cams/front/rgb"] == 19 and n["/cams/front/path"] == 19
    with pytest.raises(ValueError, match="must not overwrite"):
        export_foxglove(run_dir / "run.mcap", run_dir / "run.mcap", progress=False)
