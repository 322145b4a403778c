"""New looks for training frames (model/style.py) and the novelty score (model/novelty.py)."""

import numpy as np
import torch
import pytest

from vinenav.model import style
from vinenav.model.novelty import Novelty, fit, novelty_path


def _scene(w=160, h=120):
    """A flat render: sky, two vine walls, soil, and the lane's centre line as a bright stripe
    with its label at half the resolution."""
    rgb = np.zeros((h, w, 3), np.uint8)
    rgb[: h // 3] = (150, 180, 220)
    rgb[h // 3:] = (120, 90, 60)
    rgb[h // 3:, : w // 5] = (40, 100, 30)
    rgb[h // 3:, -w // 5:] = (40, 100, 30)
    depth = np.full((h, w), 5000, np.uint16)
    depth[: h // 3] = 0
    label = np.zeros((h // 2, w // 2), np.uint8)
    label[:, w // 4 - 1: w // 4 + 1] = 255
    rgb[:, w // 2 - 2: w // 2 + 2] = 255
    return rgb, depth, label


def test_the_held_out_looks_are_never_drawn_in_training():
    assert not set(style.TRAIN_LOOKS["textures"]) & set(style.HELD_OUT_LOOKS["textures"])
    assert not set(style.TRAIN_LOOKS["pipelines"]) & set(style.HELD_OUT_LOOKS["pipelines"])
    assert set(style.TRAIN_LOOKS["textures"]) | set(style.HELD_OUT_LOOKS["textures"]) == set(style.TEXTURES)
    assert set(style.TRAIN_LOOKS["pipelines"]) | set(style.HELD_OUT_LOOKS["pipelines"]) == set(style.PIPELINES)


@pytest.mark.parametrize("kind", style.TEXTURES)
def test_every_texture_family_is_zero_mean_unit_variance_and_not_flat(kind):
    t = style.texture(kind, (120, 160), np.random.default_rng(1))
    assert t.shape == (120, 160) and t.dtype == np.float32
    assert abs(float(t.mean())) < 1e-3 and float(t.std()) == pytest.approx(1.0, abs=1e-2)
    # high frequencies: neighbouring pixels differ (a texture, not a gradient)
    assert float(np.abs(np.diff(t, axis=1)).mean()) > 0.02
    with pytest.raises(ValueError, match="not one of"):
        style.texture("marble", (8, 8), np.random.default_rng(0))


def test_surfaces_of_a_flat_render_are_its_colours():
    rgb, _, _ = _scene()
    seg = style.surfaces(rgb, 4, np.random.default_rng(0))
    # sky, soil and vines each one surface
    assert len(np.unique(seg[:30, 40:70])) == 1 and len(np.unique(seg[60:, 40:70])) == 1
    assert seg[10, 50] != seg[80, 50] != seg[80, 10]


def test_retexture_adds_texture_where_the_render_was_flat():
    rgb, _, _ = _scene()
    out = style.retexture(rgb, np.random.default_rng(3))
    assert out.shape == rgb.shape and out.dtype == np.uint8
    def spread(a):  # the largest spatial standard deviation of a channel
        return float(a.reshape(-1, 3).astype(float).std(axis=0).max())

    assert spread(rgb[60:, 40:70]) == 0 and spread(rgb[:30, 40:70]) == 0
    # a surface is left as it was in a fifth of the draws: the soil or the sky textured
    assert max(spread(out[60:, 40:70]), spread(out[:30, 40:70])) > 2


def test_a_camera_pipeline_moves_image_depth_and_label_together():
    rgb, depth, label = _scene()
    rng = np.random.default_rng(5)
    for _ in range(20):
        img, d, lab = style.camera_pipeline(rgb, depth, label, rng, ("webcam",))  # the most distorted of them
        assert img.shape == rgb.shape and d.shape == depth.shape and lab.shape == label.shape
        assert d.dtype == np.uint16 and lab.dtype == np.uint8
        # the stripe's column in the image and the label's peak column agree on every row
        for v in (10, 30, 50):
            u_img = float(np.argmax(img[2 * v + 1].astype(int).sum(axis=1) * (img[2 * v + 1].min(axis=1) > 200)))
            u_lab = float(np.argmax(lab[v]))
            assert abs(u_img / 2 - u_lab) <= 1.5


def test_new_looks_keep_types_and_the_rate_they_are_drawn_at():
    rgb, depth, label = _scene()
    rng = np.random.default_rng(0)
    changed = 0
    for _ in range(60):
        r, d, lab = style.new_look(rgb, depth, label, rng)
        assert r.dtype == np.uint8 and d.dtype == np.uint16 and lab.dtype == np.uint8
        changed += not np.array_equal(r, rgb)
    assert 0.5 * 60 < changed < 0.9 * 60  # STYLE_P of the frames, about
    held = style.held_out_look(rgb, np.random.default_rng(1))
    assert held.shape == rgb.shape and not np.array_equal(held, rgb)


def test_a_photograph_s_spectrum_gives_a_flat_render_its_texture_and_keeps_its_shapes():
    rgb, _, _ = _scene()
    rgb = (rgb.astype(np.float32) * 0.6 + 50).astype(np.uint8)  # away from 0 and 255: little is clipped
    out = style.amplitude_mix(rgb, np.random.default_rng(0), photos=("grass",), strength=(0.5, 0.5))
    assert out.shape == rgb.shape and out.dtype == np.uint8
    # the mean colour is the frame's
    assert np.allclose(out.reshape(-1, 3).mean(0), rgb.reshape(-1, 3).mean(0), atol=2.0)
    # the render's flat surfaces get the photograph's texture: neighbouring pixels of the soil and
    # the sky differ where they were all one colour
    for patch in (np.s_[60:, 40:70], np.s_[:30, 40:70]):
        assert float(np.abs(np.diff(rgb[patch].astype(int), axis=1)).mean()) == 0
        assert float(np.abs(np.diff(out[patch].astype(int), axis=1)).mean()) > 1.0
    # the phase is kept: the shapes stand where they were (the phase correlation peaks at no shift,
    # the bright centre line is still the brightest column of the soil)
    fa, fb = np.fft.fft2(rgb.mean(axis=2)), np.fft.fft2(out.astype(np.float32).mean(axis=2))
    corr = np.abs(np.fft.ifft2(fa * np.conj(fb) / (np.abs(fa * np.conj(fb)) + 1e-9)))
    assert np.unravel_index(np.argmax(corr), corr.shape) == (0, 0)
    assert abs(int(np.argmax(out[60:].astype(int).sum(axis=(0, 2)))) - 80) <= 2


def test_the_spectra_look_lends_no_held_out_photograph_and_train_never_draws_it(monkeypatch):
    held = {t.split(":", 1)[1] for t in style.HELD_OUT_LOOKS["textures"] if t.startswith("photo:")}
    assert held and not held & set(style.SPECTRUM_PHOTOS)
    assert style.LOOK_SETS["spectra"]["spectra"] == style.SPECTRUM_PHOTOS
    assert "spectra" not in style.LOOK_SETS["train"]
    rgb, depth, label = _scene()
    lent = []
    monkeypatch.setattr(style, "amplitude_mix", lambda x, rng, photos: lent.append(photos) or x)
    for k in range(80):
        style.new_look(rgb, depth, label, np.random.default_rng(k), style.LOOK_SETS["train"])
    assert not lent  # --looks train draws as it did before the spectra existed
    for k in range(80):
        style.new_look(rgb, depth, label, np.random.default_rng(k), style.LOOK_SETS["spectra"])
    assert 0.1 * 80 < len(lent) < 0.45 * 80  # STYLE_P x 0.35 of the frames, about


def test_training_s_augmentation_names_the_looks_it_knows():
    from vinenav.model.data import augment

    rgb, depth, label = _scene()
    r, d, lab = augment(rgb, depth, label, np.random.default_rng(0), "spectra")
    assert r.shape == rgb.shape and d.dtype == np.uint16 and lab.dtype == np.uint8
    with pytest.raises(ValueError, match="looks 'paint' is not none, train, spectra"):
        augment(rgb, depth, label, np.random.default_rng(0), "paint")


def test_the_novelty_score_is_about_one_on_the_training_frames_and_high_off_them(tmp_path):
    rng = np.random.default_rng(0)
    base = rng.standard_normal((1, 256))  # a frame's description: 256 numbers (net.py describe)
    train = base + 0.3 * rng.standard_normal((2000, 256))
    nov = fit(train)
    s = nov.score(train)
    assert np.quantile(s, 0.95) == pytest.approx(1.0, abs=1e-6)
    assert nov.score(base[0] + 0.3 * rng.standard_normal(256)) < 2.0
    assert nov.score(base[0] + 3.0 * rng.standard_normal(256)) > 5.0  # a frame unlike the training
    nov.weights_sha256 = "ab" * 32
    p = nov.save(novelty_path(tmp_path / "w.pt"))
    assert p.name == "w.novelty.npz"
    back = Novelty.load(p)
    assert back.weights_sha256 == "ab" * 32 and back.frames == 2000
    assert np.allclose(back.score(train[:10]), s[:10], rtol=1e-4)
    np.savez(tmp_path / "bad.npz", format="vinenav-novelty/2", mean=np.zeros(256), precision=np.eye(2), scale=1.0)
    with pytest.raises(ValueError, match="'precision'"):
        Novelty.load(tmp_path / "bad.npz")
    np.savez(tmp_path / "short.npz", format="vinenav-novelty/2", mean=np.zeros(512), precision=np.eye(512), scale=1.0)
    with pytest.raises(ValueError, match="'mean' has 512 numbers"):
        Novelty.load(tmp_path / "short.npz")
    np.savez(tmp_path / "old.npz", format="vinenav-novelty/1", mean=np.zeros(512), precision=np.eye(512), scale=1.0)
    with pytest.raises(ValueError, match="fit again"):  # the first version described frames otherwise
        Novelty.load(tmp_path / "old.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a file")
    with pytest.raises(ValueError, match="not a novelty file"):
        Novelty.load(tmp_path / "junk.npz")


def test_the_novelty_of_a_frame_comes_from_the_statistics_beside_the_weights(tmp_path, monkeypatch):
    from test_perception import _save_random
    from test_quality import _cal

    from vinenav.model.infer import PathModel
    from vinenav.model.quality import FEATURES, sha256_of
    from vinenav.model.train import load_weights

    monkeypatch.setenv("VINENAV_CACHE", str(tmp_path / "cache"))
    w = _save_random(tmp_path)
    net, _ = load_weights(w)
    net.eval()
    rng = np.random.default_rng(0)
    x = torch.from_numpy(rng.standard_normal((64, 4, 48, 64)).astype(np.float32) * 0.5)  # any frames' descriptions
    with torch.no_grad():
        desc = net.description(x).numpy()
    assert desc.shape == (64, 256)
    nov = fit(desc)
    nov.weights_sha256 = sha256_of(w)
    rgb = rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)
    depth = rng.integers(0, 12000, (480, 640), dtype=np.uint16)
    a = PathModel(w, "torch")
    assert a.novelty is None and a.frame_novelty() is None  # no statistics beside the weights yet
    nov.save(novelty_path(w))
    a = PathModel(w, "torch")
    assert a.novelty is not None
    a.heatmap(rgb, depth)
    assert a.frame_novelty() == pytest.approx(nov.score(a._description[0]))  # the ONNX export's: test_perception
    # statistics of other weights are not used
    nov.weights_sha256 = "0" * 64
    nov.save(novelty_path(w))
    assert PathModel(w, "torch").novelty is None
    # a calibration that judges by novelty (a ceiling, or a weight on it) does not start without
    # the statistics; one that does not judge by it does
    assert "novelty" in FEATURES
    assert PathModel(w, "torch", calibration=_cal(weights_sha256=sha256_of(w)).save(tmp_path / "c0.json")).novelty is None
    coef = [0.0] * len(FEATURES)
    coef[FEATURES.index("novelty")] = -0.2
    for i, cal in enumerate((_cal(weights_sha256=sha256_of(w), novelty_max=2.0),
                             _cal(weights_sha256=sha256_of(w), coef=coef))):
        with pytest.raises(ValueError, match="novelty"):
            PathModel(w, "torch", calibration=cal.save(tmp_path / f"c{i + 1}.json"))


def test_the_novelty_plot_has_a_panel_per_regime_with_its_ceiling(tmp_path):
    from vinenav.experiments.novelty import plot

    rng = np.random.default_rng(0)
    panels = {"with depth": {"sim": rng.uniform(0.4, 1.2, 50)},
              "colour only": {"sim": rng.uniform(0.6, 1.5, 50), "real": rng.uniform(0.8, 2.0, 9)}}
    png = plot(panels, tmp_path / "n.png", "w.pt: novelty", {"with depth": 2.9, "colour only": 3.4})
    import cv2

    img = cv2.imread(str(png))
    assert img is not None and img.shape[1] > 1.8 * img.shape[0]  # two panels side by side
