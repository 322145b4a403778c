"""The simulated vineyard's geometry, world, cameras and CLI."""

import json
import math
import subprocess

import numpy as np
import pytest
import yaml
from conftest import vinenav_cmd

from vinenav.hardware.robot import load_robot
from vinenav.mapping.geo import EnuFrame, heading_to_yaw, yaw_to_heading
from vinenav.sim.field import Field
from vinenav.sim.pose import terrain_pose
from vinenav.sim.spec import PRESETS, SpecError, VineyardSpec, load_spec, parse_spec

mujoco = pytest.importorskip("mujoco")
from vinenav.sim.render import RGBDRenderer, depth_to_mm  # noqa: E402
from vinenav.sim.world import build_mjcf, camera_xyaxes, sim_intrinsics  # noqa: E402


@pytest.mark.parametrize("name", PRESETS)
def test_presets_are_valid(name):
    spec = load_spec(name)
    assert spec.name == name and spec.lanes >= 4


def test_paper_like_presets():
    crt, vg3, rn = (load_spec(n) for n in ("crt", "vg3", "rn"))
    assert crt.line_length_m == 120 and crt.slope_across_deg == 10 and crt.ditches and crt.vine_age == "mature"
    assert vg3.line_length_m == 90 and vg3.vine_age == "young" and abs(vg3.slope_across_deg) > 0
    assert rn.line_length_m == 70 and rn.slope_across_deg == rn.slope_along_deg == 0 and rn.soil == "sand"
    assert rn.lane_heading_deg in (0.0, 180.0)


@pytest.mark.parametrize("data, message", [
    ({"lane_width_m": 4.0}, "field 'lane_width_m': Input should be less than or equal to 3.5"),
    ({"line_length_m": 20}, "field 'line_length_m'"),
    ({"slope_across_deg": 12}, "field 'slope_across_deg'"),
    ({"lanewidth": 3}, "field 'lanewidth': unknown field"),
    ({"preset": "xyz"}, "field 'preset': 'xyz' is not one of crt, vg3, rn"),
    ({"ditches": [{"at_m": 500}]}, "ditch at 500.0 m lies beyond"),
    ({"sun": {"elevation_deg": 0}}, "field 'sun.elevation_deg'"),
    ({"canopy": "summer"}, "field 'canopy'"),
])
def test_bad_spec_names_the_field(data, message):
    with pytest.raises(SpecError) as err:
        parse_spec(data, "my.yaml")
    assert str(err.value).startswith("my.yaml: ") and message in str(err.value)


def test_spec_file_overrides_a_preset(tmp_path):
    p = tmp_path / "v.yaml"
    p.write_text(yaml.safe_dump({"preset": "crt", "seed": 9, "line_length_m": 100}))
    spec = load_spec(p)
    assert spec.seed == 9 and spec.line_length_m == 100 and spec.slope_across_deg == 10
    with pytest.raises(SpecError, match="neither a preset"):
        load_spec(tmp_path / "missing.yaml")


def test_enu_round_trip_and_headings():
    f = EnuFrame(42.87, -77.03, 200.0)
    e, n, u = f.to_enu(42.871, -77.029, 205.0)
    assert e == pytest.approx(81.7, abs=0.2) and n == pytest.approx(111.1, abs=0.2) and u == pytest.approx(5.0, abs=0.01)
    lat, lon, h = f.to_geodetic(e, n, u)
    assert (lat, lon, h) == pytest.approx((42.871, -77.029, 205.0), abs=1e-9)
    assert heading_to_yaw(90.0) == pytest.approx(0.0) and heading_to_yaw(0.0) == pytest.approx(math.pi / 2)
    assert yaw_to_heading(heading_to_yaw(237.0)) == pytest.approx(237.0)


@pytest.mark.parametrize("name", PRESETS)
def test_field_map_is_the_surveyed_lanes(name):
    field = Field(load_spec(name))
    fm = json.loads(json.dumps(field.field_map()))
    lanes = fm["features"]
    assert [f["properties"]["order"] for f in lanes] == list(range(1, field.spec.lanes + 1))
    assert len({f["properties"]["id"] for f in lanes}) == len(lanes)
    for i, feat in enumerate(lanes):
        (lon0, lat0, _), (lon1, lat1, _) = feat["geometry"]["coordinates"]
        start, end = field.lane_ends(i)
        e0, n0, _ = field.enu.to_enu(lat0, lon0)
        e1, n1, _ = field.enu.to_enu(lat1, lon1)
        assert np.allclose([e0, n0], start, atol=2e-3) and np.allclose([e1, n1], end, atol=2e-3)
        assert math.hypot(e1 - e0, n1 - n0) == pytest.approx(field.spec.line_length_m, abs=0.01)
        heading = yaw_to_heading(math.atan2(n1 - n0, e1 - e0))
        assert min(abs(heading - field.spec.lane_heading_deg), 360 - abs(heading - field.spec.lane_heading_deg)) < 0.01


def test_survey_noise_moves_the_end_points():
    exact = Field(load_spec("rn")).field_map()
    noisy = Field(VineyardSpec(**{**PRESETS["rn"], "survey_noise_m": 0.3})).field_map()
    a = np.array(exact["features"][0]["geometry"]["coordinates"])[:, :2]
    b = np.array(noisy["features"][0]["geometry"]["coordinates"])[:, :2]
    assert np.abs(a - b).max() > 1e-7  # ~1 cm in degrees


def test_layout_is_deterministic_per_seed():
    a, b = Field(load_spec("crt")), Field(load_spec("crt"))
    assert a.plants == b.plants and np.array_equal(a.terrain.z, b.terrain.z)
    c = Field(VineyardSpec(**{**PRESETS["crt"], "seed": 77}))
    assert c.plants != a.plants
    dead = sum(not p.alive for p in a.plants) / len(a.plants)
    assert 0.0 < dead < 0.15


@pytest.mark.parametrize("name", PRESETS)
def test_rendered_ground_is_the_terrain_model(name):
    field = Field(load_spec(name))
    model = mujoco.MjModel.from_xml_string(build_mjcf(field, load_robot(), 160, 120))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(0)
    x0, x1, y0, y1 = field.extent
    geomid = np.zeros(1, np.int32)
    for _ in range(40):
        x, y = rng.uniform(x0 + 1, x1 - 1), rng.uniform(y0 + 1, y1 - 1)
        e, n = field.to_enu(x, y)
        dist = mujoco.mj_ray(model, data, np.array([float(e), float(n), 100.0]), np.array([0.0, 0.0, -1.0]),
                             np.array([1, 0, 0, 0, 0, 0], np.uint8), 1, -1, geomid)
        assert 100.0 - dist == pytest.approx(float(field.terrain.height(x, y)), abs=0.005)


def test_terrain_pose_follows_the_slope():
    field = Field(load_spec("crt"))
    robot = load_robot()
    e, n = field.to_enu(20.0, field.lane_center_y(2))
    _, roll, pitch = terrain_pose(field, float(e), float(n), field.yaw, robot)
    assert math.degrees(roll) == pytest.approx(10.0, abs=2.5)  # uphill on the left: positive roll
    _, roll_back, _ = terrain_pose(field, float(e), float(n), field.yaw + math.pi, robot)
    assert math.degrees(roll_back) == pytest.approx(-10.0, abs=2.5)
    # crossing the tractor ditch pitches the robot
    d = field.spec.ditches[0]
    pitches = []
    for x in np.arange(d.at_m - 1.5, d.at_m + 1.5, 0.1):
        e, n = field.to_enu(x, field.lane_center_y(2))
        pitches.append(terrain_pose(field, float(e), float(n), field.yaw, robot)[2])
    assert max(pitches) - min(pitches) > math.radians(8)


def test_cameras_render_the_pinhole_they_publish():
    """A marker at a known place in base_link lands where the published intrinsics project it."""
    robot = load_robot()
    w, h = 320, 240
    intr = sim_intrinsics(robot, w, h)
    for cam in ("front", "left"):
        m = robot.cameras[cam]
        p_cam = np.array([0.4, -0.25, 3.0])  # optical frame: right, down, forward
        p_base = m.rotation() @ p_cam + m.position
        fovy = math.degrees(2 * math.atan((h / 2) / intr.fy))
        xml = f"""<mujoco><visual><global offwidth="{w}" offheight="{h}"/><quality shadowsize="0" offsamples="0"/>
          <map znear="0.01"/></visual><worldbody><light dir="0 0 -1" directional="true"/>
          <geom type="sphere" size="0.05" pos="{p_base[0]} {p_base[1]} {p_base[2]}"/>
          <body name="robot"><camera name="{cam}" pos="{m.x_m} {m.y_m} {m.z_m}" xyaxes="{camera_xyaxes(m)}" fovy="{fovy}"/></body>
          </worldbody></mujoco>"""
        model = mujoco.MjModel.from_xml_string(xml)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        r = RGBDRenderer(model, w, h, hide_groups=())
        _, z = r.render(data, cam)
        r.close()
        vs, us = np.nonzero(np.isfinite(z) & (z < 10))
        u = intr.fx * p_cam[0] / p_cam[2] + intr.cx
        v = intr.fy * p_cam[1] / p_cam[2] + intr.cy
        assert us.mean() == pytest.approx(u, abs=0.3) and vs.mean() == pytest.approx(v, abs=0.3)
        assert z[int(round(v)), int(round(u))] == pytest.approx(3.0 - 0.05, abs=0.02)


def test_depth_like_a_d435():
    z = np.full((200, 200), 2.0, np.float32)
    z[:, 100:] = 8.0
    z[:10] = 12.0  # beyond range
    z[10:20] = np.inf  # sky
    mm = depth_to_mm(z, np.random.default_rng(0), max_m=10.0, grazing=0)
    assert (mm[:20] == 0).all()
    near, far = mm[30:, :90].astype(float), mm[30:, 110:].astype(float)
    assert near.mean() == pytest.approx(2000, abs=5) and far.mean() == pytest.approx(8000, abs=20)
    assert far.std() / near.std() == pytest.approx(16.0, rel=0.2)  # noise grows with z^2
    ramp = np.tile(np.linspace(1, 9, 200, dtype=np.float32), (200, 1))
    ramp[:, 150:] = np.linspace(1, 400, 50, dtype=np.float32)  # a surface seen edge-on
    assert (depth_to_mm(ramp, None)[:, 152:] == 0).all()


@pytest.mark.integration
def test_make_vineyard_and_snapshot_commands(tmp_path):
    out = tmp_path / "vy"
    r = subprocess.run(vinenav_cmd("sim", "make-vineyard", "rn", "-o", str(out)), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "field.geojson").read_text())["features"]
    assert mujoco.MjModel.from_xml_path(str(out / "world.xml")).ncam == 4
    assert load_spec(out / "spec.yaml") == load_spec("rn")
    png = tmp_path / "snap.png"
    r = subprocess.run(vinenav_cmd("sim", "snapshot", "rn", "-o", str(png), "--size", "160x120"), capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    import cv2

    img = cv2.imread(str(png))
    assert img.shape == (4 * 120, 2 * 160, 3) and img.std() > 10
    bad = tmp_path / "bad.yaml"
    bad.write_text("lane_width_m: 9\n")
    r = subprocess.run(vinenav_cmd("sim", "make-vineyard", str(bad), "-o", str(out)), capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "field 'lane_width_m'" in r.stderr


def test_ground_texture_is_an_option():
    plain = build_mjcf(Field(load_spec("rn")), load_robot(), 160, 120)
    textured = build_mjcf(Field(VineyardSpec(**{**PRESETS["rn"], "ground_texture": True})), load_robot(), 160, 120)
    assert 'texture name="soil"' not in plain and 'texture name="soil"' in textured
    assert mujoco.MjModel.from_xml_string(textured).ntex >= 2


def test_bad_robot_description_names_every_field(tmp_path):
    from vinenav.hardware.robot import DEFAULT

    d = yaml.safe_load(DEFAULT.read_text())
    d["max_speed_mps"] = -1
    d["bogus"] = 1
    p = tmp_path / "robot.yaml"
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(ValueError) as err:
        load_robot(p)
    assert f"{p}: field 'max_speed_mps': Input should be greater than 0" in str(err.value)
    assert f"{p}: field 'bogus': unknown field" in str(err.value)


@pytest.mark.integration
def test_the_sim_benchmark_measures_mujocos_own_renderer_beside_its_own():
    """``vinenav bench sim`` draws the same scene with ``mujoco.Renderer`` alone, batch for batch
    beside the simulator's RGB-D renders, so its ratio does not wander with the machine."""
    from bench.sim import _renders_per_s

    base: list[float] = []
    four, single = _renders_per_s(160, 120, 24, baseline=base)
    assert len(base) == 3 and min(base) > 0 and four > 0 and single > 0
    assert 0.05 < four / sorted(base)[1] < 20
