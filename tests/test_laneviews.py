"""``vinenav collect-lane-views``: views along the lanes, labelled from the simulator's pose."""

import math

import numpy as np
import pytest

from vinenav.learning import laneviews
from vinenav.recording.dataset import Dataset
from vinenav.sim.field import Field
from vinenav.sim.spec import load_spec


def test_places_lie_inside_the_lanes_near_their_centre_lines():
    spec = load_spec("random:300")
    field = Field(spec)
    got = laneviews.places(spec, field, 40, np.random.default_rng(0))
    assert len({k for k, _, _ in got}) > 1  # more than one lane
    for k, x, y in got:
        assert field.lane_at(x, y) == k
        assert abs(y - field.lane_center_y(k)) <= laneviews.OFF_CENTRE * spec.lane_width_m + 1e-9
        assert 0.1 * spec.line_length_m <= x <= 0.9 * spec.line_length_m


def test_off_centre_bounds_how_far_from_the_centre_line():
    spec = load_spec("random:302")
    field = Field(spec)
    near = laneviews.places(spec, field, 40, np.random.default_rng(3), off_centre=0.05)
    far = laneviews.places(spec, field, 40, np.random.default_rng(3), off_centre=0.3)
    d_near = [abs(y - field.lane_center_y(k)) for k, _, y in near]
    d_far = [abs(y - field.lane_center_y(k)) for k, _, y in far]
    assert max(d_near) <= 0.05 * spec.lane_width_m + 1e-9
    assert max(d_far) > 0.05 * spec.lane_width_m  # it is not always near the line


def test_entrance_places_stand_at_a_lane_end_in_the_headland_or_just_inside():
    spec = load_spec("random:301")
    field = Field(spec)
    got = laneviews.places(spec, field, 200, np.random.default_rng(2), off_centre=0.05, entrances=0.5)
    L = spec.line_length_m
    ends = [(k, x, y) for k, x, y in got if x < laneviews.ALONG[0] * L or x > laneviews.ALONG[1] * L]
    assert 60 < len(ends) < 140  # about half
    lo, hi = laneviews.ENTRANCE_M
    for k, x, y in ends:
        d = -x if x < L / 2 else x - L  # metres before the lane's end, into the headland
        assert lo - 1e-9 <= d <= hi + 1e-9
        assert abs(y - field.lane_center_y(k)) <= 0.05 * spec.lane_width_m + 1e-9
    assert {x < L / 2 for _, x, _ in ends} == {True, False}  # both ends
    assert laneviews.places(spec, field, 50, np.random.default_rng(2)) == laneviews.places(
        spec, field, 50, np.random.default_rng(2), entrances=0.0)


def test_headings_look_along_the_lane_both_ways_within_the_turn():
    yaw = np.degrees(laneviews.headings(np.random.default_rng(1), 5.0))
    fwd, back = yaw[: len(yaw) // 2], yaw[len(yaw) // 2:] - 180.0
    for half in (fwd, back):
        assert np.all(np.abs(half) <= laneviews.TURNED_DEG + 2.5 + 1e-9)
        assert np.ptp(half) >= 2 * laneviews.TURNED_DEG - 1e-9
    np.testing.assert_allclose(np.diff(fwd), 5.0)


def test_views_across_the_lines_turn_55_to_90_deg_from_the_lane_and_show_no_lane(tmp_path):
    """``--across``: a place looked at across the lines (a vine line or the headland ahead), each
    view 55-90 deg from the lane either way; labelled from the pose like the rest, no lane in view."""
    yaw = np.degrees(laneviews.headings(np.random.default_rng(1), 5.0, across=True))
    rel = np.abs((yaw + 90.0) % 180.0 - 90.0)  # from the lane's axis, either way along it
    assert rel.min() >= laneviews.ACROSS_DEG[0] - 1e-9 and rel.max() > 85.0
    assert (yaw[: len(yaw) // 2] > 0).any() and (yaw[: len(yaw) // 2] < 0).any()  # to both sides
    out = tmp_path / "random-300" / "dataset"
    laneviews.collect_vineyard(300, out, (64, 48), count=2, step_deg=25.0, say=lambda m: None, across=1.0)
    ds = Dataset(out)
    assert ds.info["across"] == 1.0 and len(ds) == 12
    assert not any(m["visible"] for m in ds.meta) and all(ds.sample(i).label.max() == 0 for i in range(len(ds)))
    # the share is of the places: without it, the same views as before (no draw for it)
    plain = laneviews.collect_vineyard(300, tmp_path / "a", (64, 48), count=2, step_deg=25.0, say=lambda m: None)
    assert plain == {"train": 6, "val": 6} and "across" not in Dataset(tmp_path / "a").info


def test_the_lane_geometry_follows_the_rendered_ground():
    spec = load_spec("random:301")
    field = Field(spec)
    g = laneviews.lane_geometries(field)[1]
    a, b = field.lane_ends(1)
    np.testing.assert_allclose(g.pts[0, :2], a)
    np.testing.assert_allclose(g.pts[-1, :2], b)
    fx, fy = field.to_field(g.pts[:, 0], g.pts[:, 1])
    np.testing.assert_allclose(g.pts[:, 2], field.terrain.height(fx, fy))
    np.testing.assert_allclose(fy, field.lane_center_y(1), atol=1e-9)


@pytest.mark.parametrize("seed", [0, 800_000, 900_003])
def test_only_training_seeds(seed, tmp_path, capsys):
    assert laneviews.collect_lane_views(str(tmp_path), 1, seed) == 2
    assert "training seeds" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_at_least_two_places_and_a_step_within_the_turn(tmp_path, capsys):
    assert laneviews.collect_lane_views(str(tmp_path), 1, 300, per_vineyard=1) == 2
    assert "--places" in capsys.readouterr().err
    assert laneviews.collect_lane_views(str(tmp_path), 1, 300, step_deg=40.0) == 2
    assert "--step-deg" in capsys.readouterr().err
    assert laneviews.collect_lane_views(str(tmp_path), 1, 300, off_centre=0.5) == 2
    assert "--off-centre" in capsys.readouterr().err
    assert laneviews.collect_lane_views(str(tmp_path), 1, 300, sward=-0.1) == 2
    assert "--sward -0.1" in capsys.readouterr().err
    assert laneviews.collect_lane_views(str(tmp_path), 1, 300, entrances=1.5) == 2
    assert "--entrances 1.5" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


@pytest.mark.integration
def test_a_vineyard_becomes_a_dataset_of_its_lanes_labelled_where_they_run(tmp_path):
    out = tmp_path / "random-300" / "dataset"
    counts = laneviews.collect_vineyard(300, out, (64, 48), count=2, step_deg=25.0, say=lambda m: None)
    assert counts == {"train": 6, "val": 6}
    ds = Dataset(out)
    assert len(ds) == 12 and ds.info["label_width"] == 32 and ds.info["camera"] == "front"
    assert ds.info["off_centre"] == laneviews.OFF_CENTRE  # how far off the line the views were drawn
    assert ds.info["sward"] is False  # the floor as drawn (no --sward)
    seen = [m for m in ds.meta if m["visible"]]
    assert len(seen) >= 8  # looking along its lane, the robot sees it
    for i, m in enumerate(ds.meta):
        s = ds.sample(i)
        assert (s.label.max() > 0) == m["visible"]
        assert abs(m["offset_m"]) <= laneviews.OFF_CENTRE * load_spec("random:300").lane_width_m + 1e-3
        # the label's heading to the lane is the turn the robot was put down at (either way along it)
        turned = math.degrees(m["yaw_to_lines_rad"])
        assert abs(abs(math.degrees(m["heading_rad"])) - min(abs(turned), abs(180 - abs(turned)))) < 0.5
    # straight along the lane from near its centre, the label runs up the middle of the image
    m0 = min(seen, key=lambda m: abs(m["heading_rad"]) + abs(m["offset_m"]))
    lab = ds.sample(m0["i"]).label
    cols = np.argmax(lab[lab.shape[0] // 2:], axis=1)
    assert abs(float(np.median(cols)) - lab.shape[1] / 2) < lab.shape[1] * 0.25


def test_a_view_from_the_headland_into_a_lane_is_labelled_with_that_lane():
    """Two metres before a lane's first post, facing into it: the lane runs ahead, and the label
    says so although the robot stands outside the lane's strip (further out than the
    annotator's margin, which once labelled these entrance views "no lane")."""
    from vinenav.geometry.camera_model import CameraModel
    from vinenav.learning.annotate import LabelParams, label_frame, lane_of
    from vinenav.sim.core import SimOptions, Simulator

    spec = load_spec("random:301")
    sim = Simulator(spec, SimOptions(width=160, height=120, start_lane=0, start_x_m=1.0))
    try:
        lanes = laneviews.lane_geometries(sim.field)
        y = sim.field.lane_center_y(1) + 0.2
        params = LabelParams()
        for x, yaw in ((-2.0, 0.0), (spec.line_length_m + 2.0, math.pi)):  # both ends, facing in
            e, n = (float(v) for v in sim.field.to_enu(x, y))
            sim.base.place(e, n, float(sim.field.yaw + yaw))
            (f,) = sim.frames(["front"])
            cam = CameraModel.of(f.intrinsics, sim.robot.cameras["front"])
            st = sim.base.state
            p, rpy = np.array([st.e, st.n, st.z]), np.array([st.roll, st.pitch, st.yaw])
            assert lane_of(lanes, p[:2], params.lane_margin_m)[0] == -1  # outside every lane's strip
            lab = label_frame(cam, lanes, p, rpy, params, lane=1)
            assert lab.visible and lab.lane == 1
            assert abs(abs(lab.offset_m) - 0.2) < 0.02 and abs(lab.heading_rad) < 0.02
            # facing out into the headland from there: no lane
            sim.base.place(e, n, float(sim.field.yaw + yaw + math.pi))
            st = sim.base.state
            out = label_frame(cam, lanes, np.array([st.e, st.n, st.z]), np.array([st.roll, st.pitch, st.yaw]),
                              params, lane=1)
            assert not out.visible
    finally:
        sim.close()


def test_other_mounts_are_drawn_per_vineyard_within_their_ranges():
    from vinenav.hardware.robot import load_robot
    from vinenav.learning.negatives import robot_with_mount
    from vinenav.sim.randomize import MOUNT_HEIGHT_M, MOUNT_PITCH_DEG, has_other_mount

    ours = load_robot()
    assert robot_with_mount(1300, 0.0) == (ours, False)
    drawn = [robot_with_mount(s, 1.0) for s in range(1300, 1340)]
    assert all(other for _, other in drawn)
    fronts = [r.cameras["front"] for r, _ in drawn]
    assert all(MOUNT_HEIGHT_M[0] <= m.z_m <= MOUNT_HEIGHT_M[1] for m in fronts)
    assert all(MOUNT_PITCH_DEG[0] <= m.pitch_deg <= MOUNT_PITCH_DEG[1] for m in fronts)
    assert np.ptp([m.z_m for m in fronts]) > 0.6 and np.ptp([m.pitch_deg for m in fronts]) > 12  # spread
    assert all(r.cameras["back"] == ours.cameras["back"] for r, _ in drawn)  # only the front camera moves
    assert robot_with_mount(1305, 1.0) == drawn[5]  # the same draw every time
    share = np.mean([has_other_mount(s, 0.3) for s in range(1, 2001)])
    assert 0.25 < share < 0.35


def test_a_view_from_another_mount_is_labelled_in_that_camera():
    """From another robot's camera (higher or lower, pitched otherwise) the label is the lane's
    centre line as that camera sees it: straight along the lane from its centre it runs up the
    middle to the horizon, which lies where that camera's pitch puts it."""
    from vinenav.geometry.camera_model import CameraModel
    from vinenav.learning.annotate import LabelParams, label_frame
    from vinenav.learning.negatives import robot_with_mount
    from vinenav.sim.core import SimOptions, Simulator

    spec = load_spec("random:1300")
    robot, _ = robot_with_mount(1300, 1.0)
    front = robot.cameras["front"]
    sim = Simulator(spec, SimOptions(width=160, height=120, start_lane=0, start_x_m=1.0), robot=robot)
    try:
        lanes = laneviews.lane_geometries(sim.field)
        e, n = (float(v) for v in sim.field.to_enu(spec.line_length_m / 2, sim.field.lane_center_y(1)))
        sim.base.place(e, n, float(sim.field.yaw))
        (f,) = sim.frames(["front"])
        cam = CameraModel.of(f.intrinsics, front)
        st = sim.base.state
        lab = label_frame(cam, lanes, np.array([st.e, st.n, st.z]), np.array([st.roll, st.pitch, st.yaw]),
                          LabelParams(), lane=1)
    finally:
        sim.close()
    assert lab.visible and abs(lab.offset_m) < 0.05 and abs(lab.heading_rad) < 0.02
    pts = np.concatenate([np.asarray(p) for p in lab.pieces])
    top = pts[np.argmin(pts[:, 1])]
    horizon = f.intrinsics.cy - f.intrinsics.fy * math.tan(math.radians(front.pitch_deg))
    assert abs(top[0] - f.intrinsics.cx) < 3 and abs(top[1] - horizon) < 6  # up the middle, to the horizon
    assert pts[:, 1].max() > 0.95 * f.intrinsics.height  # from the bottom row


def _sparse_and_leafy():
    from vinenav.learning.negatives import occludes

    specs = [load_spec(f"random:{s}") for s in range(300, 340)]
    return next(s for s in specs if not occludes(s)), next(s for s in specs if occludes(s))


def test_outside_places_stand_beyond_an_outer_line_with_the_lane_beyond_it_theirs():
    sparse, leafy = _sparse_and_leafy()
    field = Field(sparse)
    got = laneviews.places(sparse, field, 200, np.random.default_rng(4), off_centre=0.05, outside=0.5)
    out = [(k, x, y) for k, x, y in got if y < field.line_y[0] or y > field.line_y[-1]]
    assert 60 < len(out) < 140  # about half
    for k, x, y in out:
        first = y < field.line_y[0]
        assert k == (0 if first else sparse.lanes - 1)  # the outer lane beyond that line
        beyond = field.line_y[0] - y if first else y - field.line_y[-1]
        assert 0.4 * sparse.lane_width_m - 1e-9 <= beyond <= sparse.lane_width_m + 1e-9
    assert {y < field.line_y[0] for _, _, y in out} == {True, False}  # both sides
    # lines that hide the lane beyond: no place outside, the same places as without the share
    lf = Field(leafy)
    assert laneviews.places(leafy, lf, 50, np.random.default_rng(2), outside=0.5) == laneviews.places(
        leafy, lf, 50, np.random.default_rng(2))


@pytest.mark.integration
def test_views_from_outside_are_labelled_with_the_lane_beside_the_robot(tmp_path):
    sparse, _ = _sparse_and_leafy()
    out = tmp_path / "ds"
    laneviews.collect_vineyard(sparse.seed, out, (64, 48), 3, 10.0, say=lambda m: None, off_centre=0.0, outside=1.0)
    ds = Dataset(out)
    assert ds.info["outside"] == 1.0
    seen = [m for m in ds.meta if m["visible"]]
    assert seen  # facing into the field, the lane beyond the sparse line is in view
    # every place is outside: the lane lies beside the robot, never under it
    assert all(abs(m["offset_m"]) > 0.35 * sparse.lane_width_m for m in seen)
