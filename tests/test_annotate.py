"""Collection, automatic annotation, datasets and label quality."""

import json
import math
import subprocess

import numpy as np
import pytest
from conftest import vinenav_cmd

from schemas import RtkFix
from vinenav.autonomy.rtk_follower import Follower, FollowerParams, Leg
from vinenav.geometry.camera_model import CameraModel, clip_near, clip_to_image
from vinenav.geometry.frames import rpy_matrix
from vinenav.hardware.robot import load_robot
from vinenav.learning.annotate import (
    AnnotateError,
    HeatmapRenderer,
    LabelParams,
    PoseTrack,
    SplitRule,
    annotate,
    assign_splits,
    build_lanes,
    label_frame,
)
from vinenav.recording.dataset import Dataset, npy_header
from vinenav.mapping.fieldmap import parse_field_map
from vinenav.sim.field import Field
from vinenav.learning.drives import drive_and_record
from vinenav.sim.spec import load_spec, parse_spec

SMALL = {"preset": "crt", "line_length_m": 40, "vine_lines": 3, "headland_m": 5, "ditches": [{"at_m": 25.0}]}


# ------------------------------------------------------------------ geometry


def test_clip_near_cuts_at_the_plane():
    poly = np.array([[0.0, 1.0, -2.0], [0.0, 1.0, 2.0], [0.0, 1.0, 6.0]])
    (piece,) = clip_near(poly, 0.5)
    assert piece[0][2] == pytest.approx(0.5) and piece[-1][2] == 6.0
    assert clip_near(poly[:1].repeat(2, 0), 0.5) == []


def test_clip_to_image_keeps_the_inside():
    poly = np.array([[-100.0, 50.0], [50.0, 50.0], [700.0, 100.0], [800.0, 800.0], [300.0, 300.0]])
    pieces = clip_to_image(poly, 640, 480)
    for p in pieces:
        assert (p[:, 0] >= -0.5 - 1e-9).all() and (p[:, 0] <= 639.5 + 1e-9).all()
        assert (p[:, 1] >= -0.5 - 1e-9).all() and (p[:, 1] <= 479.5 + 1e-9).all()
    assert len(pieces) == 2 and pieces[0][0].tolist() == [-0.5, 50.0] and pieces[1][-1].tolist() == [300.0, 300.0]


def test_heatmap_is_a_gaussian_around_the_path():
    r = HeatmapRenderer(640, 480, 15.0, 640, 480)
    h = r.render([np.array([[200.0, 479.5], [200.0, 0.0]])])
    row = h[300].astype(float)
    assert row[200] == 255 and row.argmax() == 200
    for d in (5, 15, 30):
        assert row[200 + d] == pytest.approx(255 * math.exp(-0.5 * (d / 15) ** 2), abs=3)
    assert row[200 + 100] == 0
    assert not r.render([]).any()
    half = HeatmapRenderer(320, 240, 7.5, 640, 480).render([np.array([[200.0, 479.5], [200.0, 0.0]])])
    assert half[150].argmax() in (99, 100)  # the same path at half resolution


@pytest.mark.integration
def test_rendered_ground_back_projects_onto_the_terrain():
    """The whole chain the labels use (base pose on a slope, mount, intrinsics) against MuJoCo:
    ground pixels of the front camera, lifted with their depth, lie on the terrain."""
    from vinenav.sim.core import SimOptions, Simulator

    sim = Simulator(load_spec("crt"), SimOptions(width=320, height=240, start_lane=1, start_x_m=68.0, depth_noise=False))
    sim.base.place(*map(float, sim.field.to_enu(68.5, sim.field.lane_center_y(1) + 0.3)), sim.field.yaw + 0.3)
    s = sim.base.state
    assert abs(s.roll) > math.radians(3)  # the 10 deg cross slope, near the ditch
    (f,) = sim.frames(["front"])
    sim.close()
    cam = CameraModel.of(f.intrinsics, sim.robot.cameras["front"])
    z = f.depth.array().astype(float) / 1000.0
    vs, us = np.mgrid[150:240:7, 10:310:11]
    zz = z[vs, us]
    ok = zz > 0
    x = (us[ok] - cam.K[0, 2]) / cam.K[0, 0] * zz[ok]
    y = (vs[ok] - cam.K[1, 2]) / cam.K[1, 1] * zz[ok]
    pc = np.column_stack([x, y, zz[ok]])
    R_wb = rpy_matrix(s.roll, s.pitch, s.yaw)
    R_wc = R_wb @ cam.R_bc
    pw = pc @ R_wc.T + (np.array([s.e, s.n, s.z]) + R_wb @ cam.t_bc)
    fx, fy = sim.field.to_field(pw[:, 0], pw[:, 1])
    ground = sim.field.terrain.height(fx, fy)
    dz = pw[:, 2] - ground
    # grass and weeds stand on the ground; most lifted points sit on it within a couple of cm
    assert np.median(np.abs(dz)) < 0.02 and len(dz) > 100


def test_pose_track_interpolates_and_refuses_gaps():
    field = Field(load_spec("crt"))
    robot = load_robot()
    fixes = []
    for k in range(20):
        if 8 <= k < 12:
            continue  # a 0.5 s gap
        lat, lon, h = field.enu.to_geodetic(0.1 * k, 0.0, 200.0)
        fixes.append(RtkFix(stamp_ns=k * 100_000_000, lat_deg=lat, lon_deg=lon, height_m=h, azimuth_deg=90.0,
                            lat_std_m=0.01, lon_std_m=0.01))
    fixes.append(fixes[0].model_copy(update={"stamp_ns": 2_000_000_000, "lat_std_m": 0.8}))  # not RTK-grade
    t = PoseTrack.from_fixes(fixes, field.enu, robot.ins.position, max_gap_s=0.25)
    assert t.rejected == 1
    p, rpy = t.at(250_000_000)
    lever = robot.ins.position
    assert p[0] == pytest.approx(0.25 - lever[0], abs=1e-6) and rpy[2] == pytest.approx(0.0, abs=1e-9)
    assert t.at(950_000_000) is None  # inside the gap
    assert t.at(-1) is None and t.at(5_000_000_000) is None


def test_segment_split_has_guard_bands_and_lane_split_takes_lanes():
    t = np.arange(0, 200 * 15) * (1e9 / 15)  # 200 s at 15 Hz
    sp = assign_splits(t.astype(np.int64), ["L1"] * len(t), SplitRule(val_fraction=0.2, segment_s=20, guard_s=1.0))
    sp = np.array(sp)
    assert 0.15 < (sp == "val").mean() < 0.22 and (sp == "guard").any()
    tv, tt = t[sp == "val"] / 1e9, t[sp == "train"] / 1e9
    assert np.min(np.abs(tv[:, None] - tt[None, :])) >= 2.0 - 1e-6  # nothing of one split beside the other
    sp2 = assign_splits(t[:4].astype(np.int64), ["L1", "L2", "L3", "L3"], SplitRule(rule="lane", val_lanes=("L3",)))
    assert sp2 == ["train", "train", "val", "val"]


def test_lane_out_of_view_gives_an_empty_label():
    spec = load_spec("crt")
    field = Field(spec)
    fm = parse_field_map(field.field_map())
    robot = load_robot()
    from vinenav.sim.world import sim_intrinsics

    cam = CameraModel.of(sim_intrinsics(robot, 640, 480), robot.cameras["front"])
    e, n = field.to_enu(50.0, field.lane_center_y(1))
    track = PoseTrack(np.array([0, 1], np.int64), np.array([[e, n, 0.0], [e, n, 0.0]]), np.zeros((2, 3)), 10**9)
    lanes = build_lanes(fm, track)
    p = LabelParams()
    along = label_frame(cam, lanes, np.array([e, n, 0.0]), np.array([0.0, 0.0, field.yaw]), p)
    assert along.visible and along.lane == 1 and abs(along.heading_rad) < 1e-5  # field map rounded to 1e-9 deg
    side = label_frame(cam, lanes, np.array([e, n, 0.0]), np.array([0.0, 0.0, field.yaw + math.pi / 2]), p)
    assert side.lane == 1 and not side.visible
    left = label_frame(cam, lanes, np.array([e, n, 0.0]), np.array([0.0, 0.0, field.yaw + math.radians(20)]), p)
    # turned left, the lane runs off to the right of the image
    assert left.visible and np.mean(left.pieces[0][:, 0]) > 320


def test_excursions_swing_the_heading_and_stay_in_the_lane():
    a, b = np.array([0.0, 0.0]), np.array([100.0, 0.0])
    fol = Follower([Leg("follow", "L1", a, b, in_lane=True)], FollowerParams(excursion_every_m=30, excursion_deg=30, seed=3))
    x, y, yaw, t, dt = 0.0, 0.0, 0.0, 0.0, 0.05
    yaws, ys = [], []
    while not fol.done and t < 400:
        v, w = fol.command(x, y, yaw, t)
        x, y, yaw = x + v * math.cos(yaw) * dt, y + v * math.sin(yaw) * dt, yaw + w * dt
        yaws.append(yaw)
        ys.append(y)
        t += dt
    assert fol.done and fol.excursions_done == 2  # at 30 and 60 m; none within 10 m of the end (90 m)
    assert math.radians(14) < np.max(np.abs(yaws)) <= math.radians(31)
    assert np.max(np.abs(ys)) < 0.5
    with pytest.raises(ValueError, match="excursion_deg"):
        FollowerParams(excursion_deg=45)


def test_npy_header_is_read_by_numpy(tmp_path):
    a = np.arange(24, dtype=np.uint16).reshape(2, 3, 4)
    p = tmp_path / "x.npy"
    p.write_bytes(npy_header(a.dtype, a.shape) + a.tobytes())
    assert np.array_equal(np.load(p), a) and np.array_equal(np.load(p, mmap_mode="r"), a)


# ------------------------------------------------------------------ end to end


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """25 s down the first lane of the crt preset at 640x480, with an excursion."""
    d = tmp_path_factory.mktemp("drive")
    got = drive_and_record(load_spec("crt"), d / "run.mcap", 25.0, ["L1"],
                           params=FollowerParams(excursion_every_m=10, excursion_s=6, excursion_margin_m=5))
    assert got["frames"] == 375 and got["interventions"] == 0 and got["excursions"] >= 1
    return d


@pytest.mark.integration
def test_annotate_writes_a_dataset_whose_labels_sit_on_the_path(drive, tmp_path):
    out = tmp_path / "ds"
    rep = annotate(str(drive / "run.mcap"), str(drive / "field.geojson"), str(out), preview=3, stride=1,
                   split=SplitRule(segment_s=5.0))
    ds = Dataset(out)
    assert rep.written == len(ds) > 300 and len(rep.preview) == 3
    assert {m["split"] for m in ds.meta} == {"train", "val"}
    assert ds.info["label_width"] == 320 and ds.info["sigma_px"] == pytest.approx(7.5)
    heads = [abs(m["heading_rad"]) for m in ds.meta]
    assert max(heads) > math.radians(10)  # the excursion is in the data
    for i in (0, len(ds) // 2, len(ds) - 1):
        s = ds.sample(i)
        assert s.rgb.shape == (480, 640, 3) and s.depth_mm.dtype == np.uint16 and s.label.shape == (240, 320)
        if s.meta["visible"]:
            (piece, *_) = [np.array(p) for p in s.meta["path_px"]]
            u, v = piece[len(piece) // 2]
            assert s.label[int(round((v + 0.5) / 2 - 0.5)), int(round((u + 0.5) / 2 - 0.5))] > 200
            assert s.label.max() == 255
    # every shard holds what the index says
    assert sum(sh["count"] for sh in ds.info["shards"]) == len(ds)


@pytest.mark.integration
def test_label_quality_meets_the_bar(drive):
    from vinenav.learning.labelcheck import measure

    r = measure(str(drive / "run.mcap"), str(drive), stride=3)
    assert r["frames"] > 80 and r["width"] == 640
    assert r["mean_px"] <= 2.0
    # a 2 cm sideways mount error moves the labels much more than 2 cm up or forward
    me = r["mount_errors"]
    assert me["y +2 cm"]["mean_px"] > 3 * me["z +2 cm"]["mean_px"] and me["yaw +0.2 deg"]["mean_px"] > 1.0


@pytest.mark.integration
def test_bad_recordings_are_refused_or_counted(drive, tmp_path):
    from schemas import RTK
    from vinenav.recording.mcapio import RecordingWriter, read_messages

    src = drive / "run.mcap"
    no_rtk, gappy = tmp_path / "no_rtk.mcap", tmp_path / "gappy.mcap"
    w1, w2 = RecordingWriter(no_rtk), RecordingWriter(gappy)
    for m in read_messages(src):
        if m.key != RTK.key():
            w1.write(m.key, m.payload, m.log_time_ns, m.publish_time_ns)
        if not (m.key == RTK.key() and 10e9 <= m.publish_time_ns < 12e9):
            w2.write(m.key, m.payload, m.log_time_ns, m.publish_time_ns)
    w1.close()
    w2.close()
    with pytest.raises(AnnotateError, match="no gps/rtk"):
        annotate(str(no_rtk), str(drive / "field.geojson"), str(tmp_path / "a"))
    rep = annotate(str(gappy), str(drive / "field.geojson"), str(tmp_path / "b"), stride=1)
    gap = rep.skipped["no RTK fix around the frame time"]
    assert 28 <= gap <= 34 and any("no RTK fix" in w for w in rep.warnings)  # 2 s at 15 Hz
    ds = Dataset(tmp_path / "b")
    assert not any(10.1e9 < m["stamp_ns"] < 11.9e9 for m in ds.meta)
    other = tmp_path / "rn.geojson"
    Field(load_spec("rn")).write_field_map(other)
    with pytest.raises(AnnotateError, match="field map"):
        annotate(str(src), str(other), str(tmp_path / "c"))
    with pytest.raises(AnnotateError, match="not empty"):
        annotate(str(src), str(drive / "field.geojson"), str(tmp_path / "b"))


@pytest.mark.integration
@pytest.mark.slow
def test_collect_annotate_and_info_commands(tmp_path, zenoh_env):
    """The user's path: vinenav collect (compose, lockstep, recorder), annotate, dataset info."""
    spec = tmp_path / "small.yaml"
    import yaml

    spec.write_text(yaml.safe_dump(SMALL))
    parse_spec(SMALL)
    run = tmp_path / "c" / "run.mcap"
    p = subprocess.run(vinenav_cmd("collect", "--vineyard", str(spec), "--lanes", "1", "-o", str(run), "--size", "320x240",
                                   "--excursion-every-m", "15", "--excursion-s", "5"),
                       env=zenoh_env, capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    # 15 and 30 m along the 42 m leg (lane, half a metre before it, the headland); none within 10 m of its end
    assert "interventions: 0" in p.stdout and "heading excursions: 2" in p.stdout, p.stdout[-2000:]
    field = tmp_path / "c" / "vineyard" / "field.geojson"
    assert f"vinenav annotate {run} --field {field}" in p.stdout
    ds = tmp_path / "ds"
    p = subprocess.run(vinenav_cmd("annotate", str(run), "--field", str(field), "-o", str(ds), "--preview", "2"),
                       env=zenoh_env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "annotated" in p.stdout and len(list((ds / "preview").glob("*.png"))) == 2
    p = subprocess.run(vinenav_cmd("dataset", "info", str(ds), "--json"), capture_output=True, text=True, timeout=60)
    info = json.loads(p.stdout)
    assert info["width"] == 320 and info["frames"] > 100 and info["stride"] == 2
    p = subprocess.run(vinenav_cmd("annotate", str(run), "--field", str(tmp_path / "nope.geojson"), "-o", str(tmp_path / "x")),
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "nope.geojson" in p.stderr
