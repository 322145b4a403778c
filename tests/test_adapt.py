"""``vinenav adapt``: collect, annotate, fine-tune and package in one command, resumable, with
the adapted model's card beside it (the steps are the tested commands; here their wiring)."""

import json

import numpy as np
import pytest

import vinenav.learning.adapt as ad


@pytest.fixture
def fake_steps(monkeypatch, tmp_path):
    calls = []

    def collect(mcap, vineyard, lanes, size, robot=False, field=None, cameras=("front",)):
        calls.append(("collect", vineyard, tuple(lanes), tuple(cameras)))
        from pathlib import Path

        Path(mcap).write_bytes(b"mcap")
        return 0

    def annotate(mcap, field, out, camera="front", stride=1, split=None):
        calls.append(("annotate", camera, stride, mcap, field))
        from pathlib import Path

        Path(out).mkdir(parents=True)
        (Path(out) / "dataset.json").write_text(json.dumps({"frames": 321}))

    def train(cfg):
        calls.append(("train", cfg.dataset, cfg.init, cfg.epochs, cfg.resume))
        from pathlib import Path

        from vinenav.model.net import PathNet
        from vinenav.model.train import save_weights

        Path(cfg.out).mkdir(parents=True, exist_ok=True)
        save_weights(PathNet(), Path(cfg.out) / "best.pt", cfg, {"epoch": cfg.epochs})
        (Path(cfg.out) / "last.pt").write_bytes(b"x")
        hist = [{"epoch": e + 1, "train_loss": 0.1, "val_loss": 0.09, "val_col_err_px": 1.0, "val_found": 0.95}
                for e in range(cfg.epochs)]
        return {"history": hist, "best_val_loss": 0.09, "out": cfg.out}

    def fit_for_datasets(weights, datasets, looks="train", max_frames=40, out=None, say=print):
        calls.append(("novelty", tuple(datasets), looks))
        from vinenav.model.novelty import fit, novelty_path
        from vinenav.model.quality import sha256_of

        nov = fit(np.random.default_rng(0).standard_normal((200, 8)))
        nov.weights_sha256 = sha256_of(weights)
        return nov, nov.save(novelty_path(weights))

    def calibrate_on_drive(weights, datasets, out, say=print):
        calls.append(("calibrate-drive", tuple(datasets)))
        from vinenav.model.quality import FEATURES, Calibration, calibration_path, sha256_of

        n = len(FEATURES)
        cal = Calibration(list(FEATURES), [0.0] * n, [1.0] * n, [0.0] * n, 0.0, floor=0.7, slow_below=0.8,
                          weights_sha256=sha256_of(weights), fitted_on={"frames": 400, "paths": 380},
                          validation={"paths": 190, "wrong": 12, "accepted": 150, "wrong_accepted": 0})
        return cal, cal.save(calibration_path(weights)), out / "reliability.png"

    monkeypatch.setattr("vinenav.model.novelty.fit_for_datasets", fit_for_datasets)
    monkeypatch.setattr("vinenav.learning.fieldcal.calibrate_on_drive", calibrate_on_drive)
    monkeypatch.setattr("vinenav.learning.collect.collect", collect)
    monkeypatch.setattr("vinenav.learning.annotate.annotate", annotate)
    monkeypatch.setattr("vinenav.model.train.train", train)
    return calls


def test_adapt_runs_the_four_steps_and_writes_the_card(tmp_path, fake_steps, capsys):
    out = tmp_path / "adapt"
    assert ad.adapt("random:17", str(out), epochs=2) == 0
    kinds = [c[0] for c in fake_steps]
    assert kinds == ["collect", "annotate", "annotate", "train", "novelty", "calibrate-drive"]
    # calibrated on the drive's own front frames, novelty over its frames as trained (no new looks)
    assert fake_steps[4][2] == "none" and fake_steps[5][1] == (f"{out}/dataset-front",)
    assert (out / "adapted.calibration.json").is_file() and (out / "adapted.novelty.npz").is_file()
    assert fake_steps[0] == ("collect", "random:17", ("L1", "L2", "L3"), ("front", "back"))
    assert fake_steps[3][1] == f"{out}/dataset-front,{out}/dataset-back" and fake_steps[3][2].endswith("pathnet_random.pt")
    card = (out / "adapted.md").read_text()
    assert "random:17" in card and "sha256" in card and "front 321, back 321" in card and "| 2 |" in card
    assert "held-out segments" in card and "floor 0.70" in card
    assert (out / "adapted.pt").is_file() and json.loads((out / "adapted.json").read_text())["lanes"] == ["L1", "L2", "L3"]
    assert "--weights" in capsys.readouterr().out
    # again: the drive and the labels are kept, the training resumes
    fake_steps.clear()
    assert ad.adapt("random:17", str(out), epochs=3) == 0
    assert [c[0] for c in fake_steps] == ["train", "novelty", "calibrate-drive"] and fake_steps[0][4].endswith("last.pt")


def test_adapt_refuses_missing_base_weights(tmp_path, fake_steps, capsys):
    assert ad.adapt("crt", str(tmp_path), init=str(tmp_path / "none.pt")) == 2
    assert "none.pt: no such file" in capsys.readouterr().err and not fake_steps


def test_adapt_calibrates_the_adapted_weights_when_asked(tmp_path, fake_steps, monkeypatch, capsys):
    seen = []

    def calibrate(args):
        seen.append((args.weights, args.vineyards, args.output, args.out, args.jobs, args.places))
        return 0

    monkeypatch.setattr("vinenav.learning.calibrate.main", calibrate)
    out = tmp_path / "adapt"
    assert ad.adapt("random:17", str(out), epochs=1, calibrate=4, jobs=2) == 0
    # beside the weights, at the places the packaged calibration was made at (the strip included)
    assert seen == [(str(out / "adapted.pt"), 4, str(out / "calibrate"), None, 2, "mid,end,outer,outside")]
    assert "adapted.calibration.json" in (out / "adapted.md").read_text()
    assert "[5/5] calibrate" in capsys.readouterr().out
    # a calibration that fails says so, and the adapted weights stay
    monkeypatch.setattr("vinenav.learning.calibrate.main", lambda args: 2)
    assert ad.adapt("random:17", str(out), epochs=1, calibrate=4) == 2
    assert "runs uncalibrated" in capsys.readouterr().err and (out / "adapted.pt").is_file()
    assert ad.adapt("random:17", str(out), calibrate=2) == 2  # too few vineyards to fit and hold out
    assert "--calibrate must be" in capsys.readouterr().err


@pytest.mark.parametrize("floor, warned", [(1.0, True), (0.8, False)])
def test_adapt_says_so_when_the_calibration_refuses_every_path(tmp_path, fake_steps, monkeypatch, capsys,
                                                              floor, warned):
    """Adapted weights fitted to one field can lose the lane on the calibration vineyards: a
    calibration with every floor at 1 would have the navigator refuse every path, on the field too."""
    from vinenav.model.quality import Calibration, calibration_path, sha256_of

    def calibrate(args):
        c = Calibration(features=["confidence"], mean=[0.0], scale=[1.0], coef=[1.0], intercept=0.0, floor=floor,
                        slow_below=floor, weights_sha256=sha256_of(args.weights))
        c.colour = Calibration(features=["confidence"], mean=[0.0], scale=[1.0], coef=[1.0], intercept=0.0,
                               floor=1.0, slow_below=1.0, weights_sha256=c.weights_sha256)
        c.save(calibration_path(args.weights))
        return 0

    monkeypatch.setattr("vinenav.learning.calibrate.main", calibrate)
    out = tmp_path / "adapt"
    assert ad.adapt("random:17", str(out), epochs=1, calibrate=4) == 0
    err = capsys.readouterr().err
    assert ("refuses every path" in err) == warned
    assert ("refuses every path" in (out / "adapted.md").read_text()) == warned


def _drive(path, cams=("front", "back"), rtk=True):
    """A recording holding an RTK fix and a frame of each of ``cams``."""
    from schemas import RGBD, RGBD_TOPIC, RTK, Image, Intrinsics, RtkFix, encode
    from vinenav.recording.mcapio import RecordingWriter

    w = RecordingWriter(path)
    intr = Intrinsics(width=8, height=6, fx=6.0, fy=6.0, cx=3.5, cy=2.5)
    for cam in cams:
        m = RGBD(stamp_ns=1, camera=cam, rgb=Image.from_array(np.zeros((6, 8, 3), np.uint8), "rgb8"),
                 depth=Image.from_array(np.zeros((6, 8), np.uint16), "16UC1"), intrinsics=intr)
        w.write(RGBD_TOPIC.key(cam=cam), encode(m), 1, 1)
    if rtk:
        w.write(RTK.key(), encode(RtkFix(stamp_ns=2, lat_deg=44.0, lon_deg=7.5)), 2, 2)
    w.close()
    return path


def test_adapt_on_a_drive_recorded_before_annotates_it_and_drives_nothing(tmp_path, fake_steps, capsys):
    rec, field = _drive(tmp_path / "robot.mcap"), tmp_path / "field.geojson"
    field.write_text("{}")
    out = tmp_path / "adapt"
    assert ad.adapt("crt", str(out), epochs=1, recording=str(rec), field=str(field)) == 0
    kinds = [c[0] for c in fake_steps]
    assert kinds == ["annotate", "annotate", "train", "novelty", "calibrate-drive"]  # nothing driven
    assert fake_steps[:2] == [("annotate", "front", 2, str(rec), str(field)), ("annotate", "back", 2, str(rec), str(field))]
    card = (out / "adapted.md").read_text()
    assert f"the drive recorded in {rec} (field map {field})" in card and "front 321, back 321" in card
    assert "collect: the drive recorded in" in capsys.readouterr().out


def test_adapt_names_what_a_recording_lacks_before_it_starts(tmp_path, fake_steps, capsys):
    field = tmp_path / "field.geojson"
    field.write_text("{}")
    no_rtk = _drive(tmp_path / "cams.mcap", rtk=False)
    front_only = _drive(tmp_path / "front.mcap", cams=("front",))
    cases = [(str(no_rtk), None, "give the field map it was driven in (--field"),
             (str(no_rtk), str(tmp_path / "nope.geojson"), "the field map"),
             (str(tmp_path / "none.mcap"), str(field), "no such recording"),
             (str(no_rtk), str(field), "has no gps/rtk (it holds cams/back/rgbd, cams/front/rgbd)"),
             (str(front_only), str(field), "has no cams/back/rgbd")]
    for rec, fld, problem in cases:
        assert ad.adapt("crt", str(tmp_path / "a"), recording=rec, field=fld) == 2
        err = capsys.readouterr().err
        assert problem in err and err.startswith("vinenav adapt: --recording "), err
    assert not fake_steps  # nothing collected, annotated or trained
