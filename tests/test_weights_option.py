"""Which weights a run drives on: ``--weights`` of navigate, demo and the benchmark reach
perception through ``PERCEPTION_WEIGHTS`` in every compose file that runs it; none means the
packaged default; a missing or foreign file fails at start, naming it."""

from pathlib import Path

import pytest

from vinenav.launcher.compose import load_compose
from vinenav.model.infer import DEFAULT_WEIGHTS, weights_path

COMPOSE = Path(__file__).resolve().parents[1] / "compose"


def test_weights_path(tmp_path):
    assert weights_path(None) == DEFAULT_WEIGHTS and weights_path("") == DEFAULT_WEIGHTS
    w = tmp_path / "mine.pt"
    w.write_bytes(b"x")
    assert weights_path(str(w)) == w.resolve()
    with pytest.raises(ValueError, match="nope.pt: no such file"):
        weights_path(str(tmp_path / "nope.pt"))
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(ValueError, match="neither .pt"):
        weights_path(str(tmp_path / "notes.txt"))


@pytest.mark.parametrize("name", ["sim.yaml", "faults.yaml", "robot.yaml", "track.yaml", "soak.yaml"])
def test_every_compose_file_that_runs_perception_takes_the_weights(name):
    need = {"CAM_SERIALS": "front=1", "FIELD": "f.geojson"}  # what robot.yaml requires
    plain = load_compose(COMPOSE / name, need)
    assert plain.services["perception"].environment["VINENAV_WEIGHTS"] == ""  # the packaged default
    mine = load_compose(COMPOSE / name, {**need, "PERCEPTION_WEIGHTS": "/data/adapted.pt"})
    assert mine.services["perception"].environment["VINENAV_WEIGHTS"] == "/data/adapted.pt"


def test_navigate_and_demo_refuse_missing_weights(capsys):
    from vinenav.experiments.demo import demo
    from vinenav.experiments.trials import navigate

    assert navigate("vg3", 1, 1, "L1", 1, 0, "/tmp/unused", weights="/nope/w.pt") == 2
    assert "/nope/w.pt: no such file" in capsys.readouterr().err
    assert demo("/tmp/unused", weights="/nope/w.pt") == 2
    assert "/nope/w.pt: no such file" in capsys.readouterr().err


def test_perception_reads_the_weights_from_the_environment(monkeypatch):
    import services.perception.main as pm

    seen = {}

    class Stop(Exception):
        pass

    def fake_model(weights, backend, threads):
        seen["weights"] = weights
        raise Stop

    monkeypatch.setattr(pm, "PathModel", fake_model)
    monkeypatch.setattr(pm, "run_service", lambda name, fn: __import__("asyncio").run(fn(None)))
    monkeypatch.setenv("VINENAV_WEIGHTS", "/data/adapted.pt")
    with pytest.raises(Stop):
        pm.main(None, "onnx", ("front",))
    assert seen["weights"] == "/data/adapted.pt"
    with pytest.raises(Stop):
        pm.main("/cli.pt", "onnx", ("front",))
    assert seen["weights"] == "/cli.pt"
    monkeypatch.setenv("VINENAV_WEIGHTS", "")
    with pytest.raises(Stop):
        pm.main(None, "onnx", ("front",))
    assert seen["weights"] is None


def test_package_weights_halves_and_keeps_what_the_card_needs(tmp_path):
    import hashlib

    import torch

    from vinenav.model.net import PathNet
    from vinenav.model.train import (
        TrainConfig,
        load_weights,
        package_weights,
        save_weights,
    )

    src = tmp_path / "best.pt"
    save_weights(PathNet(), src, TrainConfig(dataset="x", out=str(tmp_path)), {"epoch": 3})
    info = package_weights(src, tmp_path / "shipped.pt")
    data = (tmp_path / "shipped.pt").read_bytes()
    assert info["sha256"] == hashlib.sha256(data).hexdigest() and info["bytes"] == len(data) < src.stat().st_size * 0.6
    assert info["epoch"] == 3 and info["input"] == [160, 120] and info["parameters"] > 1e6
    ck = torch.load(tmp_path / "shipped.pt", weights_only=True)
    assert all(v.dtype == torch.float16 for v in ck["state_dict"].values() if v.is_floating_point())
    load_weights(tmp_path / "shipped.pt")  # loads as the network
    with pytest.raises(ValueError, match="not vinenav path network weights"):
        (tmp_path / "junk.pt").write_bytes(b"")
        torch.save({"x": 1}, tmp_path / "junk.pt")
        package_weights(tmp_path / "junk.pt", tmp_path / "o.pt")
