"""``vinenav evaluate-images``: hand-marked frames of other cameras scored as the navigator
would take them (follows / off / no path, false paths, wrong paths accepted)."""

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from vinenav.experiments.evaluate_images import (
    ImagesError,
    covering_zoom,
    delivery,
    frame_camera,
    load_frames,
    score_frame,
    split_parts,
    summarize,
)

K = np.array([[605.6, 0, 319.5], [0, 605.6, 239.5], [0, 0, 1.0]])
CAM = {"fx": 528.5, "fy": 528.5, "cx": 476.1, "cy": 276.8, "pitch_deg": 2.0}


def _path(found=True, conf=0.5, a=0.0, b=319.5):
    v = np.arange(100, 480, 20, dtype=float)
    return SimpleNamespace(found=found, confidence=conf, image_slope=a, u_px=a * v + b, v_px=v, reason="")


def _lane_frame(vp, bottom):
    return {"id": "f", "status": "lane", "lane_centre": {"vanishing_point": vp, "bottom": bottom}}


def test_the_delivered_view_maps_the_principal_point_and_keeps_angles():
    H = delivery(CAM, K, 12.0, level=False)
    p = H @ np.array([476.1, 276.8, 1.0])
    assert np.allclose(p[:2] / p[2], [319.5, 239.5])
    q = H @ np.array([476.1 + 528.5 * math.tan(math.radians(10)), 276.8, 1.0])  # 10 deg to the right
    assert math.degrees(math.atan((q[0] / q[2] - 319.5) / 605.6)) == pytest.approx(10.0, abs=1e-6)
    # levelled: the source's horizon (2 deg above its centre ... ) moves to where ours is, 12 deg up
    L = delivery(CAM, K, 12.0, level=True)
    h = L @ np.array([476.1, 276.8 - 528.5 * math.tan(math.radians(2.0)), 1.0])
    assert (h[1] / h[2] - 239.5) / 605.6 == pytest.approx(-math.tan(math.radians(12.0)), abs=1e-6)


def test_a_camera_that_does_not_fill_the_packaged_view_is_cropped_not_bordered():
    # the ZED2's 960x540 (84 x 54 deg) covers the packaged 56 x 43 deg view: no zoom
    assert covering_zoom(CAM, K, 12.0, False, (640, 480), (960, 540)) == 1.0
    # a 16:9 webcam of 64 deg across is only 38 deg high: the view is lengthened until it is filled
    cam = {"fx": 1024.0, "fy": 1024.0, "cx": 639.5, "cy": 359.5}
    z = covering_zoom(cam, K, 12.0, False, (640, 480), (1280, 720))
    vfov = 2 * math.degrees(math.atan(239.5 / (605.6 * z)))
    assert 1.1 < z < 1.2 and vfov == pytest.approx(2 * math.degrees(math.atan(359.5 / 1024.0)), abs=0.2)
    Kz = K.copy()
    Kz[:2, :2] *= z
    inv = np.linalg.inv(delivery(cam, Kz, 12.0, False))
    for u, v in ((0, 0), (639, 479), (0, 479), (639, 0)):  # every delivered corner comes from the frame
        q = inv @ np.array([u, v, 1.0])
        assert -0.5 <= q[0] / q[2] <= 1279.5 and -0.5 <= q[1] / q[2] <= 719.5
    # levelled from 2 deg to 12 deg down, the frame's bottom runs short: lengthened too
    assert covering_zoom(CAM, K, 12.0, True, (640, 480), (960, 540)) > 1.0


def test_the_path_is_found_in_the_geometry_of_the_frames_own_mount():
    f = {"camera": {**CAM, "height_m": 0.763}}
    cam = frame_camera(f, K, (640, 480), 12.0, level=False)
    assert cam.t_bc[2] == pytest.approx(0.763) and np.allclose(cam.K, K)
    fwd = cam.R_bc @ np.array([0.0, 0.0, 1.0])  # the optical axis, 2 deg down
    assert math.degrees(math.asin(-fwd[2])) == pytest.approx(2.0, abs=1e-6)
    lev = frame_camera(f, K, (640, 480), 12.0, level=True)  # turned to the packaged pitch
    assert math.degrees(math.asin(-(lev.R_bc @ np.array([0.0, 0.0, 1.0]))[2])) == pytest.approx(12.0, abs=1e-6)
    bare = frame_camera({"camera": {k: v for k, v in CAM.items() if k != "pitch_deg"}}, K, (640, 480), 12.0, level=False)
    assert bare.t_bc[2] == pytest.approx(1.0)  # not given: the packaged front camera's


def test_score_follows_off_and_no_path():
    H = np.eye(3)
    f = _lane_frame([319.5, 150.0], [319.5, 479.0])
    assert score_frame(f, _path(), H, K, (640, 480), 0.1).outcome == "follows"
    off = score_frame(f, _path(a=0.5, b=319.5 - 75), H, K, (640, 480), 0.1)  # points 0 deg far, 30 % off at the bottom
    assert off.outcome == "off" and off.bottom_err_frac > 0.1
    turned = score_frame(f, _path(b=319.5 + 605.6 * math.tan(math.radians(8))), H, K, (640, 480), 0.1)
    assert turned.outcome == "off" and turned.heading_err_deg == pytest.approx(8.0, abs=0.01)
    assert score_frame(f, _path(conf=0.05), H, K, (640, 480), 0.1).outcome == "no_path"  # below the floor
    assert score_frame(f, _path(found=False, conf=0.0), H, K, (640, 480), 0.1).outcome == "no_path"
    none = {"id": "n", "status": "none"}
    assert score_frame(none, _path(), H, K, (640, 480), 0.1).outcome == "false_path"
    assert score_frame(none, _path(conf=0.05), H, K, (640, 480), 0.1).outcome == "no_path"
    s = summarize([score_frame(f, _path(), H, K, (640, 480), 0.1), off, score_frame(none, _path(conf=0.3), H, K, (640, 480), 0.1)], 0.1)
    assert (s["lane_frames"], s["follows"], s["off"], s["false_paths"], s["wrong_accepted"]) == (2, 1, 1, 1, 2)
    assert s["wrong_confidences"] == [0.3, 0.5]


def test_without_a_given_floor_each_path_is_judged_by_the_floor_it_carries():
    """As the navigator takes it: a calibrated path by its own floor (the colour-only regime's
    for these frames), an uncalibrated one by the navigator's constant floor."""
    H = np.eye(3)
    f = _lane_frame([319.5, 150.0], [319.5, 479.0])
    sure = _path(conf=0.5)
    sure.p_right, sure.floor = 0.9, 0.85
    assert score_frame(f, sure, H, K, (640, 480), None).outcome == "follows"
    sure.floor = 0.93
    assert score_frame(f, sure, H, K, (640, 480), None).outcome == "no_path"
    assert score_frame({"id": "n", "status": "none"}, sure, H, K, (640, 480), None).outcome == "no_path"
    assert score_frame(f, _path(conf=0.12), H, K, (640, 480), None).outcome == "follows"  # over 0.1
    assert score_frame(f, _path(conf=0.08), H, K, (640, 480), None).outcome == "no_path"


def test_a_bad_index_is_named(tmp_path):
    with pytest.raises(ImagesError, match="no frames.json"):
        load_frames(tmp_path)
    (tmp_path / "frames.json").write_text(json.dumps({"frames": [{"id": "a", "image": "a.jpg", "status": "lane",
                                                                   "camera": CAM}]}))
    with pytest.raises(ImagesError, match="needs 'lane_centre'"):
        load_frames(tmp_path)
    (tmp_path / "frames.json").write_text(json.dumps({"frames": [{"id": "a", "image": "a.jpg", "status": "road",
                                                                   "camera": CAM}]}))
    with pytest.raises(ImagesError, match="field 'status'"):
        load_frames(tmp_path)


@pytest.mark.integration
def test_frames_are_scored_end_to_end(tmp_path, capsys):
    """A simulated frame with its lane centre marked from the truth, delivered through the
    frames.json format as another camera's frame would be: found and followed."""
    import cv2

    from vinenav.cli import main
    from vinenav.geometry.camera_model import CameraModel
    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.spec import load_spec

    sim = Simulator(load_spec("crt"), SimOptions(width=640, height=480, start_lane=2, start_x_m=30.0))
    rgb = sim.frames(["front"])[0].rgb.array()
    cam = CameraModel.of(sim.intrinsics, sim.robot.cameras["front"])
    sim.close()
    # the lane centre straight ahead on flat ground: base_link (x, 0, 0); the vanishing point far out
    far = cam.project((np.array([[400.0, 0.0, 0.0]]) - cam.t_bc) @ cam.R_bc)[0]
    near = cam.project((np.array([[3.0, 0.0, 0.0]]) - cam.t_bc) @ cam.R_bc)[0]
    t = (479 - far[1]) / (near[1] - far[1])
    bottom = far + t * (near - far)
    cv2.imwrite(str(tmp_path / "sim.jpg"), rgb[:, :, ::-1])
    K = sim.intrinsics
    (tmp_path / "frames.json").write_text(json.dumps({"frames": [
        {"id": "sim", "image": "sim.jpg", "status": "lane", "camera": {"fx": K.fx, "fy": K.fy, "cx": K.cx, "cy": K.cy},
         "lane_centre": {"vanishing_point": far.tolist(), "bottom": bottom.tolist()}}]}))
    assert main(["evaluate-images", str(tmp_path), "-o", str(tmp_path / "out"), "--json"]) == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (last["lane_frames"], last["follows"], last["wrong_accepted"]) == (1, 1, 0)
    assert (tmp_path / "out" / "overlays.png").is_file()
    assert json.loads((tmp_path / "out" / "scores.json").read_text())["frames"][0]["heading_err_deg"] < 3.0


def test_a_folder_of_hand_marked_frames_is_refused_by_every_reader_of_training_frames(tmp_path):
    """The real frames are for evaluation only: a folder laid out as they are (``frames.json``
    and ``frames/``), whatever it holds, is not a vinenav dataset, and the readers that training,
    the novelty statistics and adapt's calibration take frames through refuse it by name."""
    from vinenav.model.data import FrameCache
    from vinenav.recording.dataset import Dataset, DatasetError

    real = tmp_path / "real-vineyard"
    (real / "frames").mkdir(parents=True)
    (real / "frames.json").write_text(json.dumps({"frames": [{"id": "f0", "image": "frames/f0.jpg", "status": "lane"}]}))
    (real / "frames" / "f0.jpg").write_bytes(b"\xff\xd8\xff")
    with pytest.raises(DatasetError, match="not a vinenav dataset"):
        FrameCache(Dataset(real), "train", (160, 120))


def test_the_committed_split_of_the_shared_frames_deals_every_frame_to_one_part(tmp_path):
    """``docs/perception/real-vineyard-split.json`` (made once, before the candidate it chose was
    measured): every shared frame in exactly one part, each status in both; a split naming a
    frame the folder lacks, or a part that is no list of ids, is refused by its field."""
    from pathlib import Path

    split = Path(__file__).parents[1] / "docs" / "perception" / "real-vineyard-split.json"
    shared = Path(__file__).parents[2] / "shared" / "testdata" / "real-vineyard"
    d = json.loads(split.read_text())
    choose, report = set(d["choose"]), set(d["report"])
    assert choose and report and not choose & report
    if (shared / "frames.json").is_file():  # beside the checkout that has the shared data
        _, frames = load_frames(shared)
        ids = [f["id"] for f in frames]
        assert choose | report == set(ids)
        parts = split_parts(split, ids)
        for st in ("lane", "none"):
            assert all(any(f["status"] == st and f["id"] in parts[k] for f in frames) for k in parts)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"choose": ["a", "zz"]}))
    with pytest.raises(ImagesError, match="field 'choose': frames not in the folder"):
        split_parts(bad, ["a", "b"])
    bad.write_text(json.dumps({"choose": "a"}))
    with pytest.raises(ImagesError, match="field 'choose' is not a list"):
        split_parts(bad, ["a"])
    ok = tmp_path / "ok.json"
    ok.write_text(json.dumps({"doc": "x", "p": ["a"]}))  # the "doc" string is no part
    parts = split_parts(ok, ["a"])
    assert parts == {"p": {"a"}}
    # each part is summarized as the whole is
    scores = [SimpleNamespace(id="a", status="none", outcome="false_path", confidence=0.97)]
    assert summarize([s for s in scores if s.id in parts["p"]], 0.9)["wrong_accepted"] == 1
