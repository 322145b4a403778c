"""The path network, its training, the path from a heatmap, both backends, the perception service."""

import asyncio
import json
import math
import os
import subprocess
import sys
from pathlib import Path as FsPath

import numpy as np
import pytest
import torch

from schemas import PATH, RGBD, RGBD_TOPIC, Image, NavState
from vinenav.autonomy.rtk_follower import FollowerParams
from vinenav.geometry.camera_model import CameraModel
from vinenav.hardware.robot import load_robot
from vinenav.learning.annotate import HeatmapRenderer, SplitRule, annotate
from vinenav.model.net import PathNet, count_parameters, normalize
from vinenav.model.path import extract_path
from vinenav.model.train import PathLoss, TrainConfig, load_weights, save_weights, train
from vinenav.runtime import MemoryBus, SteppedClock
from vinenav.learning.drives import drive_and_record
from vinenav.sim.spec import load_spec
from vinenav.sim.world import sim_intrinsics

ROBOT = load_robot()


def test_network_shape_and_size():
    m = PathNet().eval()
    with torch.no_grad():
        assert m(torch.zeros(1, 4, 480, 640)).shape == (1, 1, 240, 320)  # half the input, as the paper
        assert m(torch.zeros(2, 4, 120, 160)).shape == (2, 1, 60, 80)
    assert m.conv1.in_channels == 4
    assert count_parameters(m) * 2 < 30e6  # fp16 weights fit the 30 MB a committed file may take


def test_normalization_of_rgb_and_depth():
    rgb = np.full((2, 3, 3), 255, np.uint8)
    depth = np.array([[0, 5000, 20000], [10000, 2500, 0]], np.uint16)
    x = normalize(rgb, depth)
    assert x.shape == (4, 2, 3) and x.dtype == np.float32
    assert np.allclose(x[3], [[-1.0, 0.0, 1.0], [1.0, -0.5, -1.0]])
    assert x[0, 0, 0] == pytest.approx((1 - 0.485) / 0.229)


def _cam(w=160, h=120):
    return CameraModel.of(sim_intrinsics(ROBOT, 640, 480), ROBOT.cameras["front"]).scaled(w, h)


def _ground_line_heatmap(heading_deg: float, offset_m: float, w=160, h=120):
    """The heatmap a perfect network would give for a lane centre line on flat ground."""
    cam = _cam(w, h)
    xs = np.linspace(0.5, 30, 200)
    pts = np.column_stack([xs, offset_m + xs * math.tan(math.radians(heading_deg)), np.zeros_like(xs)])
    pc = cam.world_to_camera(pts, np.zeros(3), np.eye(3))
    from vinenav.geometry.camera_model import clip_near, clip_to_image

    pieces = [q for p in clip_near(pc, 0.3) for q in clip_to_image(cam.project(p), w, h)]
    heat = HeatmapRenderer(w // 2, h // 2, 15 * (w // 2) / 640, w, h).render(pieces).astype(np.float32) / 255
    return heat, cam


@pytest.mark.parametrize("heading,offset", [(0.0, 0.0), (10.0, 0.2), (-15.0, -0.3)])
def test_path_from_a_heatmap_in_the_birds_eye_view(heading, offset):
    heat, cam = _ground_line_heatmap(heading, offset)
    p = extract_path(heat, cam)
    assert p.found and p.confidence > 0.5
    assert math.degrees(p.heading_rad) == pytest.approx(heading, abs=1.5)
    assert p.offset_m == pytest.approx(offset, abs=0.08)


def test_no_path_rather_than_a_wrong_one():
    flat = np.full((60, 80), 0.1, np.float32)
    assert not extract_path(flat, _cam()).found
    a, _ = _ground_line_heatmap(-20.0, -1.0)
    b, _ = _ground_line_heatmap(20.0, 1.0)
    two = np.maximum(a, b)  # two lanes at once
    p = extract_path(two, _cam())
    assert not p.found and "split" in p.reason


def _save_random(tmp_path, size=(160, 120)):
    torch.manual_seed(1)
    m = PathNet()
    with torch.no_grad():  # non-trivial BN statistics, so the backends are compared on real arithmetic
        for mod in m.modules():
            if isinstance(mod, torch.nn.BatchNorm2d):
                mod.running_mean.uniform_(-0.1, 0.1)
                mod.running_var.uniform_(0.5, 1.5)
                mod.weight.uniform_(0.5, 1.5)
    p = tmp_path / "w.pt"
    save_weights(m, p, TrainConfig(dataset="", out="", width=size[0], height=size[1]))
    return p


@pytest.mark.integration
def test_onnx_and_torch_backends_agree(tmp_path, monkeypatch):
    from vinenav.model.infer import PathModel

    monkeypatch.setenv("VINENAV_CACHE", str(tmp_path / "cache"))
    w = _save_random(tmp_path)
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)
    depth = rng.integers(0, 12000, (480, 640), dtype=np.uint16)
    ma, mb = PathModel(w, "torch"), PathModel(w, "onnx")
    a, b = ma.heatmap(rgb, depth), mb.heatmap(rgb, depth)
    assert a.shape == b.shape == (60, 80)
    assert np.abs(a - b).max() < 1e-4
    # the export carries the encoder's description of the frame too (the novelty score's input)
    assert mb._description.shape == (1, 256) and np.abs(ma._description - mb._description).max() < 1e-3
    assert list((tmp_path / "cache" / "onnx").glob("*-160x120-batched.onnx"))  # exported once (with it), then reused
    out = tmp_path / "m.onnx"
    r = subprocess.run([sys.executable, "-m", "vinenav", "export-onnx", str(w), "-o", str(out), "--input", "320x240"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    c = PathModel(out, "onnx")
    assert c.input == "320x240" and c.heatmap(rgb, depth).shape == (120, 160)


def test_two_exports_of_the_same_weights_at_once_both_get_the_model(tmp_path, monkeypatch):
    # A calibration and an evaluation of new weights started together both export them into
    # the cache: neither may lose its file to the other's rename. Both exports write, then both
    # rename (a barrier between), the order that once lost one of them its file.
    import threading

    from vinenav.model import infer

    w = _save_random(tmp_path)
    out = tmp_path / "cache" / "m.onnx"
    both_written = threading.Barrier(2, timeout=60)

    def export(model, args, f, **kw):
        FsPath(f).write_bytes(b"onnx of " + FsPath(f).name.encode())
        both_written.wait()

    monkeypatch.setattr(torch.onnx, "export", export)
    errors = []

    def run():
        try:
            infer.export_onnx(w, out)
        except Exception as e:  # noqa: BLE001 - the test reports what either export raised
            errors.append(e)

    threads = [threading.Thread(target=run) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not errors, errors
    assert out.is_file() and not list(out.parent.glob("*.tmp.onnx"))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    d = tmp_path_factory.mktemp("pds")
    drive_and_record(load_spec("crt"), d / "run.mcap", 16.0, ["L1"], size=(320, 240),
                     params=FollowerParams(excursion_every_m=4, excursion_s=5, excursion_margin_m=2))
    annotate(str(d / "run.mcap"), str(d / "field.geojson"), str(d / "ds"), split=SplitRule(segment_s=4.0, val_fraction=0.5), stride=2)
    return d / "ds"


def _cfg(dataset, out, **kw):
    base = dict(dataset=str(dataset), out=str(out), epochs=1, batch=8, width=64, height=48, seed=3, threads=1,
                max_train_frames=24)
    base.update(kw)
    return TrainConfig(**base)


@pytest.mark.integration
@pytest.mark.slow
def test_training_logs_checkpoints_resumes_and_is_deterministic(dataset, tmp_path):
    r1 = train(_cfg(dataset, tmp_path / "a", epochs=2))
    r2 = train(_cfg(dataset, tmp_path / "b", epochs=2))
    losses = [[(h["train_loss"], h["val_loss"]) for h in r["history"]] for r in (r1, r2)]
    assert len(losses[0]) == 2 and losses[0] == losses[1]  # same seed, same run
    lines = (tmp_path / "a" / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(x)["epoch"] for x in lines] == [1, 2]
    assert (tmp_path / "a" / "loss.png").stat().st_size > 1000
    m, ck = load_weights(tmp_path / "a" / "best.pt")
    assert ck["input"] == [64, 48] and ck["metrics"]["val_loss"] == pytest.approx(r1["best_val_loss"])
    # resume: a third epoch from last.pt continues the history
    r3 = train(_cfg(dataset, tmp_path / "a", epochs=3, resume=str(tmp_path / "a" / "last.pt")))
    assert [h["epoch"] for h in r3["history"]] == [1, 2, 3]
    # fine-tuning from existing weights starts where they are: its first loss is lower than from scratch
    r4 = train(_cfg(dataset, tmp_path / "c", init=str(tmp_path / "a" / "best.pt")))
    assert r4["history"][0]["train_loss"] < r1["history"][0]["train_loss"]


@pytest.mark.integration
@pytest.mark.slow
def test_training_with_ddp_on_two_cpu_processes(dataset, tmp_path):
    out = tmp_path / "ddp"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port",
                        str(29500 + os.getpid() % 1000), "-m", "vinenav", "train", str(dataset), "-o", str(out),
                        "--epochs", "1", "--batch", "8", "--input", "64x48", "--threads", "1", "--max-train-frames", "16"],
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (out / "best.pt").is_file() and len((out / "metrics.jsonl").read_text().splitlines()) == 1


def test_the_loss_weighs_frames_without_a_path_as_asked():
    g = torch.Generator().manual_seed(0)
    logit = torch.randn(4, 1, 6, 8, generator=g)
    target = torch.zeros(4, 1, 6, 8)
    target[:2, 0, :, 3] = 1.0  # two frames with a path, two without
    plain = torch.nn.BCEWithLogitsLoss()(logit, target)
    assert torch.allclose(PathLoss(1.0)(logit, target), plain)
    per = torch.nn.functional.binary_cross_entropy_with_logits(logit, target, reduction="none").flatten(1).mean(1)
    expect = (per[:2].sum() + 3 * per[2:].sum()) / (2 + 3 * 2)
    assert torch.allclose(PathLoss(3.0)(logit, target), expect)
    # a false ridge on a frame without a path costs more against a thin miss on one with it
    ridge = torch.full((2, 1, 6, 8), -6.0)
    tgt = torch.zeros(2, 1, 6, 8)
    tgt[0, 0, :, 3] = 1.0
    ridge[0, 0, :, 3] = -1.0  # the path weakly found
    ridge[1, 0, :, 5] = 3.0  # a confident path where there is none
    x = ridge.clone().requires_grad_(True)
    PathLoss(4.0)(x, tgt).backward()
    g4 = x.grad[1].abs().sum() / x.grad[0].abs().sum()
    x.grad = None
    PathLoss(1.0)(x, tgt).backward()
    assert g4 > 3 * x.grad[1].abs().sum() / x.grad[0].abs().sum()
    with pytest.raises(ValueError, match="negative_weight"):
        PathLoss(0.0)


@pytest.mark.integration
def test_train_refuses_a_missing_dataset(tmp_path):
    r = subprocess.run([sys.executable, "-m", "vinenav", "train", str(tmp_path / "nope"), "-o", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "not a vinenav dataset" in r.stderr


# ------------------------------------------------------------------ the service


def _frame(stamp_ns, cam="front", valid=True, w=320, h=240):
    rgb = np.full((h, w, 3), 90, np.uint8)
    depth = np.full((h, w), 3000, np.uint16)
    return RGBD(stamp_ns=stamp_ns, camera=cam, valid=valid, rgb=Image.from_array(rgb, "rgb8"),
                depth=Image.from_array(depth, "16UC1"), intrinsics=sim_intrinsics(ROBOT, w, h))


def test_perception_service_follows_the_active_cameras_and_marks_stale_input(tmp_path, monkeypatch):
    from schemas import NAV_STATE
    from vinenav.model.perceive import perceive
    from vinenav.model.infer import PathModel

    monkeypatch.setenv("VINENAV_CACHE", str(tmp_path / "cache"))
    model = PathModel(_save_random(tmp_path), "onnx")
    clock = SteppedClock()
    bus = MemoryBus(clock)
    feed = bus.peer(SteppedClock())

    async def scenario():
        task = asyncio.ensure_future(perceive(bus, model, ("front",), stale_s=0.3, max_frames=4))
        await asyncio.sleep(0.05)
        front, back = feed.publisher(RGBD_TOPIC, cam="front"), feed.publisher(RGBD_TOPIC, cam="back")
        assert front.matching and not back.matching  # the inactive camera is not even subscribed
        clock.set_ns(1_000_000_000)
        front.publish(_frame(1_000_000_000))
        await asyncio.sleep(0.3)
        front.publish(_frame(100_000_000))  # 0.9 s old: stale
        await asyncio.sleep(0.3)
        feed.publisher(NAV_STATE).publish(NavState(active_cameras=["back", "left"]))
        await asyncio.sleep(0.1)
        assert back.matching and not front.matching
        back.publish(_frame(1_000_000_000, "back"))
        await asyncio.sleep(0.3)
        back.publish(_frame(1_000_000_000, "back", valid=False))
        return await asyncio.wait_for(task, 5)

    processed = asyncio.run(scenario())
    assert processed == 4
    paths = {c: list(bus.messages(PATH, cam=c)) for c in ("front", "back")}
    assert [p.valid for p in paths["front"]] == [True, False]  # the stale frame gives an invalid path
    assert paths["front"][0].ref_stamp_ns == 1_000_000_000 and paths["front"][0].camera == "front"
    assert [p.valid for p in paths["back"]] == [True, False]  # an invalid frame gives an invalid path


# ------------------------------------------------------------------ the packaged weights


def test_packaged_weights_meet_table_1_on_the_training_vineyard(tmp_path, monkeypatch):
    """The committed weights, through the deployed backend, in a (quick) 360 deg turn on crt:
    the paper's bar of <= 2.5 deg in the three central heading bins, and a path nearly always."""
    from vinenav.model.evaluate import evaluate
    from vinenav.model.infer import DEFAULT_WEIGHTS, PathModel

    monkeypatch.setenv("VINENAV_CACHE", str(tmp_path / "cache"))
    assert DEFAULT_WEIGHTS.stat().st_size < 30e6
    r = evaluate("crt", PathModel(None, "onnx"), rate_radps=0.5)
    assert r["input"] == "160x120" and min(r["frames"]) >= 5
    assert all(d is not None and d <= 2.5 for d in r["mean_abs_dev_deg"][1:4]), r
    assert min(r["found"][1:4]) >= 0.8, r


def test_packaged_weights_find_the_lane_without_depth(tmp_path, monkeypatch):
    """Depth all zeros (a D435 in direct sun): the default weights, trained with depth dropped,
    still find the lane within 3 deg in the central bins on crt."""
    from vinenav.model.evaluate import evaluate
    from vinenav.model.infer import PathModel

    monkeypatch.setenv("VINENAV_CACHE", str(tmp_path / "cache"))
    r = evaluate("crt", PathModel(None, "onnx"), rate_radps=0.5, zero_depth=True)
    assert r["depth"] == "zeroed"
    assert all(d is not None and d <= 3.0 for d in r["mean_abs_dev_deg"][1:4]), r
    assert min(r["found"][1:4]) >= 0.8, r


@pytest.mark.integration
@pytest.mark.slow
def test_perception_benchmark_reports(tmp_path):
    env = dict(os.environ, VINENAV_CACHE=str(tmp_path / "cache"))
    r = subprocess.run([sys.executable, "-m", "vinenav", "bench", "perception", "--frames", "20", "--seconds", "2"],
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert {"bench", "fps", "p50_ms", "p99_ms", "input", "backend", "baseline_fps", "plain_ms", "plain_fp32_ms"} <= set(res)
    assert res["bench"] == "perception" and res["backend"] == "int8" and res["fps"] > 0 and res["assessed"]
    # the report's figures, not their speed (a benchmark's, never a test's): every time there, the
    # ratios those times', the shares of the paths judged whole and with one pass made within 0..1
    assert all(res[k] > 0 for k in ("plain_ms", "plain_fp32_ms", "assessment_ms", "assessment_every_frame_ms"))
    assert res["assessment_over_plain"] == pytest.approx(res["assessment_ms"] / res["plain_ms"], abs=0.01)
    assert 0 <= res["judged_whole"] and 0 <= res["judged_part"] and res["judged_whole"] + res["judged_part"] <= 1
    assert 0 < res["cpu_share_4x15hz"] <= 1.0 and 0 < res["rate_4x15hz"] <= 16


@pytest.mark.parametrize("camera,heading,offset", [("back", 8.0, 0.3), ("back", -5.0, -0.2), ("left", 4.0, 0.2),
                                                   ("right", -6.0, -0.25)])
def test_path_of_back_and_side_cameras(camera, heading, offset):
    """The back camera's line comes out in base_link; a side camera's in its own ground frame."""
    from vinenav.geometry.camera_model import clip_near, clip_to_image

    w, h = 160, 120
    cam = CameraModel.of(sim_intrinsics(ROBOT, 640, 480), ROBOT.cameras[camera]).scaled(w, h)
    yaw = math.atan2(cam.R_bc[1, 2], cam.R_bc[0, 2])
    s = np.linspace(0.5, 30, 200)  # along the camera's axis, then into base_link
    if camera == "back":  # heading/offset given in base_link: the line y = offset + x tan(heading), behind
        xs = -s
        ys = offset + xs * math.tan(math.radians(heading))
    else:  # in the camera's ground frame
        xr, yr = s, offset + s * math.tan(math.radians(heading))
        xs = math.cos(yaw) * xr - math.sin(yaw) * yr
        ys = math.sin(yaw) * xr + math.cos(yaw) * yr
    pc = cam.world_to_camera(np.column_stack([xs, ys, np.zeros_like(xs)]), np.zeros(3), np.eye(3))
    pieces = [q for p in clip_near(pc, 0.3) for q in clip_to_image(cam.project(p), w, h)]
    heat = HeatmapRenderer(w // 2, h // 2, 15 * (w // 2) / 640, w, h).render(pieces).astype(np.float32) / 255
    p = extract_path(heat, cam)
    assert p.found, p.reason
    assert p.frame == ("base_link" if camera == "back" else f"{camera}_ground")
    assert math.degrees(p.heading_rad) == pytest.approx(heading, abs=1.5)
    assert p.offset_m == pytest.approx(offset, abs=0.1)


def test_training_drops_depth_in_whole_or_in_part():
    """A fifth of the training frames lose depth entirely, about a third lose blocks of it: the
    network must find the lane from colour alone when a D435 loses depth outdoors."""
    from vinenav.model.data import DEPTH_ALL_P, DEPTH_PART_P, augment, drop_depth

    rng = np.random.default_rng(0)
    kinds = {"all": 0, "part": 0, "none": 0}
    for _ in range(2000):
        d = np.full((60, 80), 3000.0, np.float32)
        k = drop_depth(d, rng)
        kinds[k] += 1
        zero = float((d == 0).mean())
        assert (k == "all") == (zero == 1.0) and (k == "none") == (zero == 0.0)
        if k == "part":
            assert 0.05 < zero < 1.0
    assert abs(kinds["all"] / 2000 - DEPTH_ALL_P) < 0.03 and abs(kinds["part"] / 2000 - DEPTH_PART_P) < 0.03
    rgb = np.full((120, 160, 3), 128, np.uint8)
    depth = np.full((120, 160), 2500, np.uint16)
    label = np.zeros((60, 80), np.uint8)
    outs = [augment(rgb, depth, label, np.random.default_rng(s))[1] for s in range(200)]
    assert sum((o == 0).all() for o in outs) > 20 and sum((o > 0).all() for o in outs) < 200


class _StraightAhead:
    """A path network that always draws its path straight ahead of the robot, sure of it: what a
    network that has only seen the robot on the lane's centre line learns."""

    calibration = None
    input, backend = "stub", "stub"

    def detect(self, rgb, depth_mm, cam):
        from vinenav.model.path import Path

        return Path(True, heading_rad=0.0, offset_m=0.0, confidence=0.9), np.zeros((2, 2))


def test_off_the_centre_line_a_path_straight_ahead_is_as_far_off_and_counted_wrong():
    """``evaluate-detection --off-centre``: the robot turns 0.4 m left of the centre line, where a
    path straight ahead of it is 0.4 m off the lane's; every one of them accepted is wrong."""
    from vinenav.model.evaluate import evaluate

    r = evaluate("crt", _StraightAhead(), rate_radps=1.0, size=(64, 48), off_centre_m=0.4)
    assert r["off_centre_m"] == 0.4 and r["frames"][2] >= 3
    assert r["mean_abs_offset_err_m"][2] == pytest.approx(0.4, abs=0.02)  # within 5 deg of the lane: 0.4 / cos
    assert r["accepted"] == [1.0] * 5 and r["wrong_accepted"] == r["frames"]
    on = evaluate("crt", _StraightAhead(), rate_radps=1.0, size=(64, 48))
    assert on["mean_abs_offset_err_m"][2] < 0.01  # on the centre line straight ahead is right
    assert on["wrong_accepted"][2] == 0


def test_off_centre_beyond_the_lane_is_refused_by_name():
    from vinenav.model.evaluate import evaluate

    with pytest.raises(ValueError, match="--off-centre 2"):
        evaluate("crt", _StraightAhead(), size=(64, 48), off_centre_m=2.0)
