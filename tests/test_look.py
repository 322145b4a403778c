"""The simulator's look beyond the vineyard's shapes (spec ``look``, ``camera_effects``,
``depth_effects``): each option changes the world or the frames as it says, off in the presets,
drawn in random vineyards; and the training augmentations that stand for another camera."""

import math

import cv2
import numpy as np
import pytest

from vinenav.hardware.robot import load_robot
from vinenav.model.data import augment, camera_homography, degrade, warp_sample
from vinenav.sim.effects import CameraLook, depth_artefacts
from vinenav.sim.field import Field
from vinenav.sim.scenery import BORDER_KINDS, background, borders, objects
from vinenav.sim.spec import (
    PRESETS,
    CameraEffects,
    DepthEffects,
    SpecError,
    VineyardSpec,
    parse_spec,
    random_spec,
)
from vinenav.sim.world import build_mjcf


def _spec(**extra) -> VineyardSpec:
    return VineyardSpec.model_validate({**PRESETS["rn"], **extra})


def test_the_presets_keep_the_plain_look():
    for name in PRESETS:
        s = VineyardSpec.model_validate(PRESETS[name])
        assert not any(s.look.model_dump().values()) and not s.camera_effects.active and not s.depth_effects.active


def test_each_option_of_the_look_changes_the_world():
    robot = load_robot()
    plain = build_mjcf(Field(_spec()), robot, 64, 48)
    assert "texcoord" not in plain and 'castshadow="false"' in plain and "obj_" not in plain and "bg_" not in plain
    tex = build_mjcf(Field(_spec(look={"textures": True})), robot, 64, 48)
    assert 'texture name="wood"' in tex and 'texture name="leaf"' not in plain and "texcoord=" in tex
    shadow = build_mjcf(Field(_spec(look={"shadows": True})), robot, 64, 48)
    assert 'castshadow="true"' in shadow and 'mode="track"' in shadow and 'shadowsize="2048"' in shadow
    assert "bg_ground" in build_mjcf(Field(_spec(look={"background": True})), robot, 64, 48)
    assert "obj_" in build_mjcf(Field(_spec(look={"objects": 6})), robot, 64, 48)
    assert "sb_" not in plain and "sb_" in build_mjcf(Field(_spec(look={"borders": True})), robot, 64, 48)
    assert 'numeric name="fog"' in build_mjcf(Field(_spec(look={"fog_m": 100.0})), robot, 64, 48)


def test_a_bad_look_field_fails_with_its_name():
    with pytest.raises(SpecError, match="look.objects"):
        parse_spec({"preset": "rn", "look": {"objects": -1}})
    with pytest.raises(SpecError, match="camera_effects.jpeg_quality"):
        parse_spec({"preset": "rn", "camera_effects": {"jpeg_quality": 101}})


def test_objects_stand_beside_the_lines_and_away_from_the_turns():
    spec = _spec(look={"objects": 40}, lane_width_m=2.4)
    field = Field(spec)
    parts = objects(field, 40, np.random.default_rng(1))
    assert parts
    centres = [field.lane_center_y(k) for k in range(spec.lanes)]
    for name, (_, mb) in parts.items():
        if mb.empty:
            continue
        v, _ = mb.arrays()
        x, y = field.to_field(v[:, 0], v[:, 1])
        in_lanes = (x > 0) & (x < spec.line_length_m)
        for c in centres:  # nothing within 0.3 m of a lane's centre line
            assert not np.any(in_lanes & (np.abs(y - c) < 0.3)), name
        beyond = ~in_lanes & ((x < 0) | (x > spec.line_length_m))
        depth = np.where(x < 0, -x, x - spec.line_length_m)
        assert not np.any(beyond & (depth < 0.3 * spec.headland_m) & (y > -0.5) & (y < field.line_y[-1] + 0.5)), name


def test_the_background_lies_outside_the_field():
    field = Field(_spec())
    x0, x1, y0, y1 = field.extent
    for seed in range(6):
        for name, (_, mb) in background(field, (0.3, 0.4, 0.2), np.random.default_rng(seed)).items():
            if name == "bg_ground" or mb.empty:
                continue
            v, _ = mb.arrays()
            x, y = field.to_field(v[:, 0], v[:, 1])
            inside = (x > x0 + 0.5) & (x < x1 - 0.5) & (y > y0 + 0.5) & (y < y1 - 0.5)
            assert inside.mean() < 0.02, name  # a tree's crown may lean over the edge, no more


def test_borders_bound_the_strips_beyond_where_the_robot_is_put_down():
    """Beside each outer line, past a lane width out (the collectors' reach), never in the field's lanes."""
    kinds = set()
    for seed in range(12):
        spec = _spec(lane_width_m=2.4 + 0.1 * seed, headland_m=5.0 + seed)
        field = Field(spec)
        reach = min(spec.lane_width_m, spec.headland_m - 1.0)
        parts = borders(field, (0.2, 0.4, 0.1), np.random.default_rng(seed), share=1.0)
        assert parts
        for name, (_, mb) in parts.items():
            kinds.add(name.split("_")[1])
            v, _ = mb.arrays()
            _, y = field.to_field(v[:, 0], v[:, 1])
            beyond = np.maximum(field.line_y[0] - y, y - field.line_y[-1])  # how far out of the outer lines
            assert beyond.min() > reach, (seed, name, beyond.min(), reach)
    assert len(kinds) >= 4, kinds  # walls and beds (masonry, shrubs), barns (roofs), trees, tracks
    assert set(BORDER_KINDS) == {"wall", "bed", "barn", "trees", "track"}


def test_camera_effects_do_what_they_say():
    rng = np.random.default_rng(0)
    grey = np.full((48, 64, 3), 200, np.uint8)
    look = CameraLook(CameraEffects(vignetting=0.5), (48, 64), 50.0, rng)
    out = look.apply("front", grey, 1 / 15, 0.0, 0.0)
    assert out[24, 32, 0] > out[0, 0, 0] + 50  # corners darker
    wb = CameraLook(CameraEffects(white_balance=(1.2, 1.0, 0.8)), (48, 64), 50.0, rng).apply("front", np.full((48, 64, 3), 100, np.uint8), 0.07, 0, 0)
    assert wb[..., 0].mean() == pytest.approx(120, abs=1) and wb[..., 2].mean() == pytest.approx(80, abs=1)
    # a slow auto-exposure: a bright scene first too bright, then brought down over seconds
    ae = CameraLook(CameraEffects(auto_exposure_s=1.0), (48, 64), 50.0, rng)
    dark = np.full((48, 64, 3), 40, np.uint8)
    for _ in range(60):
        ae.apply("front", dark, 1 / 15, 0, 0)
    first = ae.apply("front", grey, 1 / 15, 0, 0).mean()
    for _ in range(90):
        last = ae.apply("front", grey, 1 / 15, 0, 0).mean()
    assert first > 250 and last < first - 60
    # motion blur only when the camera turns
    img = np.zeros((48, 64, 3), np.uint8)
    img[:, 32] = 255
    blur = CameraLook(CameraEffects(motion_blur_ms=20), (48, 64), 300.0, rng)
    assert np.count_nonzero(blur.apply("front", img, 0.07, 0.0, 0.0)[10, :, 0]) == 1
    assert np.count_nonzero(blur.apply("front", img, 0.07, 1.0, 0.0)[10, :, 0]) >= 5
    # JPEG and noise change the pixels; the same seed gives the same frames
    a = CameraLook(CameraEffects(noise_std=4, jpeg_quality=50), (48, 64), 50.0, np.random.default_rng(3))
    b = CameraLook(CameraEffects(noise_std=4, jpeg_quality=50), (48, 64), 50.0, np.random.default_rng(3))
    assert np.array_equal(a.apply("front", grey, 0.07, 0, 0), b.apply("front", grey, 0.07, 0, 0))
    assert not np.array_equal(a.apply("front", grey, 0.07, 0, 0), grey)


def _post_scene():
    d = np.full((60, 80), 8000, np.uint16)  # a wall 8 m away
    d[:, 40:42] = 2000  # a thin post 2 m away
    rgb = np.full((60, 80, 3), 90, np.uint8)
    rgb[:30] = 250  # the top half in sunlight
    return d, rgb


def test_depth_edge_holes_take_thin_structures_away():
    d, rgb = _post_scene()
    out = depth_artefacts(d.copy(), rgb, DepthEffects(edge_holes_px=2), np.random.default_rng(0))
    assert np.all(out[:, 40:42] == 0) and np.all(out[:, :30] == 8000) and np.all(out[:, 50:] == 8000)


def test_depth_flying_pixels_lie_between_the_two_sides():
    d, rgb = _post_scene()
    out = depth_artefacts(d.copy(), rgb, DepthEffects(flying_pixels=1.0), np.random.default_rng(0))
    changed = out != d
    assert changed.any() and np.all((out[changed] >= 2000) & (out[changed] <= 8000))
    assert not changed[:, :35].any()  # only at the edges


def test_depth_sun_dropouts_only_on_bright_surfaces():
    d, rgb = _post_scene()
    out = depth_artefacts(d.copy(), rgb, DepthEffects(sun_dropout=0.6), np.random.default_rng(0))
    assert (out[:30] == 0).mean() > 0.2 and not (out[30:] == 0).any()
    same = depth_artefacts(d.copy(), rgb, DepthEffects(), np.random.default_rng(0))
    assert np.array_equal(same, d)


def test_random_vineyards_draw_every_option_of_the_look():
    specs = [random_spec(s) for s in range(200)]
    for name in ("textures", "shadows", "background"):
        assert {getattr(s.look, name) for s in specs} == {True, False}, name
    assert {s.look.objects > 0 for s in specs} == {True, False}
    assert {s.look.fog_m > 0 for s in specs} == {True, False}
    assert {s.camera_effects.jpeg_quality > 0 for s in specs} == {True, False}
    assert {s.camera_effects.auto_exposure_s > 0 for s in specs} == {True, False}
    assert {s.depth_effects.sun_dropout > 0 for s in specs} == {True, False}
    # the look has a stream of its own: the shapes of a random vineyard stay what they were
    assert random_spec(900_000).line_length_m == 61.9 and random_spec(900_000).lane_width_m == 3.437


def test_camera_homography_moves_image_and_label_together():
    w, h = 160, 120
    assert np.allclose(camera_homography(w, h, 0, 0, 1.0), np.eye(3))
    rgb = np.zeros((h, w, 3), np.uint8)
    label = np.zeros((h // 2, w // 2), np.uint8)
    for v in range(h):  # a slanted line, drawn in the image and in the label at half scale
        u = int(40 + 0.5 * v)
        rgb[v, u] = 255
        label[v // 2, u // 2] = 255
    depth = np.full((h, w), 3000, np.uint16)
    H = camera_homography(w, h, 4.0, 3.0, 1.15)
    r2, d2, l2 = warp_sample(rgb, depth, label, H)
    for lv in range(10, 50, 5):
        if l2[lv].max() < 40:
            continue
        lu = int(np.argmax(l2[lv]))
        row = r2[2 * lv, :, 0].astype(int) + r2[2 * lv + 1, :, 0]
        assert abs(2 * lu + 0.5 - int(np.argmax(row))) <= 3
    assert set(np.unique(d2)) <= {0, 3000}  # depth never interpolated
    # pitching down moves the horizon up
    H = camera_homography(w, h, 5.0, 0.0, 1.0)
    p = H @ np.array([80, 60, 1.0])
    assert p[1] / p[2] < 60 - 0.8 * (605.6 / 640 * w) * math.tan(math.radians(5))


def test_augment_and_degrade_keep_shapes_and_types():
    rng = np.random.default_rng(0)
    rgb = (rng.random((120, 160, 3)) * 255).astype(np.uint8)
    depth = (rng.random((120, 160)) * 5000).astype(np.uint16)
    label = (rng.random((60, 80)) * 255).astype(np.uint8)
    for _ in range(40):
        r, d, lab = augment(rgb, depth, label, rng)
        assert r.shape == rgb.shape and r.dtype == np.uint8 and d.dtype == np.uint16 and lab.shape == label.shape
        g = degrade(rgb, rng)
        assert g.shape == rgb.shape and g.dtype == np.uint8
    assert cv2.PSNR(degrade(rgb, np.random.default_rng(5)), rgb) > 10
