"""Mutual TLS and access control between a robot and a base station (vinenav certs, vinenav
gateway), on one machine: the gateway router with the robot profile, a robot-side service on the
loopback hub (the vinenav runtime), and remote clients with the generated profiles."""

from __future__ import annotations

import json
import time

import pytest
import zenoh
from conftest import free_port

from schemas import CMD_VEL, DGPS, ESTOP, HEARTBEAT, ODOM, PATH, RGBD_TOPIC
from vinenav.runtime.security import (
    CertError,
    certs,
    client_profile,
    make_ca,
    make_identity,
    robot_profile,
)

CAM = RGBD_TOPIC.key(cam="front")


def _open(conf: dict) -> zenoh.Session:
    return zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))


@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    d = tmp_path_factory.mktemp("certs")
    certs(str(d), ["127.0.0.1"])
    hub, tls_port = free_port(), free_port()
    prof = robot_profile(d, f"tcp/127.0.0.1:{hub}", f"tls/127.0.0.1:{tls_port}")
    gw = _open(prof)
    # a robot-side service: the runtime's own session, joining the gateway's hub
    from vinenav.runtime import ZenohOptions, open_session

    local = open_session(ZenohOptions(hub=f"tcp/127.0.0.1:{hub}"))
    got = {CMD_VEL.key(): 0, ESTOP.key(): 0, HEARTBEAT.key(): 0, PATH.key(cam="front"): 0, ODOM.key(): 0,
           DGPS.key(): 0}
    subs = [local.declare_subscriber(k, lambda s, k=k: got.__setitem__(k, got[k] + 1)) for k in list(got)]
    cam = local.declare_publisher(CAM)
    tokens = []
    subs.append(local.liveliness().declare_subscriber("health/*", lambda s: tokens.append(
        (str(s.key_expr), s.kind == zenoh.SampleKind.PUT))))
    yield d, tls_port, local, got, cam, tokens
    for s in subs:
        s.undeclare()
    local.close()
    gw.close()


def probe(robot, conf: dict) -> dict:
    """Connect with ``conf``, try to move the robot and stop it, watch a camera."""
    d, tls_port, local, got, cam, tokens = robot
    before, seen = dict(got), len(tokens)
    try:
        peer = _open(conf)
    except zenoh.ZError:
        return {"connected": False, "cmd_vel": 0, "estop": 0, "frames": 0}
    frames = [0]
    token = peer.liveliness().declare_token("health/planner")
    sub = peer.declare_subscriber(CAM, lambda s: frames.__setitem__(0, frames[0] + 1))
    time.sleep(1.0)
    for _ in range(10):
        peer.put(CMD_VEL.key(), b"go")
        peer.put(ESTOP.key(), b"stop")
        for forged in (HEARTBEAT.key(), PATH.key(cam="front"), ODOM.key(), DGPS.key()):
            peer.put(forged, b"forged")
        cam.put(b"frame")
        time.sleep(0.03)
    time.sleep(0.5)
    connected = bool(list(peer.info.routers_zid()))
    token.undeclare()
    sub.undeclare()
    peer.close()
    time.sleep(0.2)
    PROBED.update({k: got[k] - before[k] for k in got}, token=[t for t in tokens[seen:] if t[0] == "health/planner"])
    return {"connected": connected, "cmd_vel": got[CMD_VEL.key()] - before[CMD_VEL.key()],
            "estop": got[ESTOP.key()] - before[ESTOP.key()], "frames": frames[0]}


PROBED: dict = {}  # what the last probe's puts and token did on the robot's side, key by key


def ep(robot) -> str:
    return f"tls/127.0.0.1:{robot[1]}"


@pytest.mark.integration
def test_the_planner_identity_may_move_the_robot(robot):
    r = probe(robot, client_profile(robot[0], "planner", ep(robot)))
    assert r == {"connected": True, "cmd_vel": 10, "estop": 10, "frames": 10}
    assert PROBED[PATH.key(cam="front")] == 10 and ("health/planner", True) in PROBED["token"]


@pytest.mark.integration
def test_the_base_station_watches_and_may_stop_but_cannot_move_the_robot(robot):
    r = probe(robot, client_profile(robot[0], "basestation", ep(robot)))
    assert r == {"connected": True, "cmd_vel": 0, "estop": 10, "frames": 10}
    # it owns its heartbeat; it cannot forge a path, odometry, a fix or a service's liveliness
    assert PROBED[HEARTBEAT.key()] == 10
    assert PROBED[PATH.key(cam="front")] == PROBED[ODOM.key()] == PROBED[DGPS.key()] == 0
    assert PROBED["token"] == []


@pytest.mark.integration
def test_a_certificate_with_another_identity_gets_nothing(robot):
    d = robot[0]
    from cryptography import x509
    from cryptography.hazmat.primitives import serialization

    ca_key = serialization.load_pem_private_key((d / "ca.key").read_bytes(), None)
    ca_cert = x509.load_pem_x509_certificate((d / "ca.pem").read_bytes())
    make_identity(d, ca_key, ca_cert, "visitor", [])
    r = probe(robot, client_profile(d, "visitor", ep(robot)))
    assert r["cmd_vel"] == 0 and r["estop"] == 0 and r["frames"] == 0


@pytest.mark.integration
def test_no_certificate_or_a_foreign_ca_cannot_connect(robot, tmp_path):
    d = robot[0]
    bare = {"mode": "client", "scouting": {"multicast": {"enabled": False}},
            "connect": {"endpoints": [ep(robot)], "timeout_ms": 2000},
            "transport": {"link": {"tls": {"root_ca_certificate": str(d / "ca.pem")}}}}
    assert probe(robot, bare) == {"connected": False, "cmd_vel": 0, "estop": 0, "frames": 0}
    key, cert = make_ca(tmp_path, "someone else's CA")
    make_identity(tmp_path, key, cert, "planner", [])  # the right name, the wrong CA
    foreign = client_profile(tmp_path, "planner", ep(robot))
    foreign["transport"]["link"]["tls"]["root_ca_certificate"] = str(d / "ca.pem")
    foreign["connect"]["timeout_ms"] = 2000
    foreign["connect"]["exit_on_failure"] = True
    r = probe(robot, foreign)
    assert not r["connected"] and r["cmd_vel"] == 0


@pytest.mark.integration
def test_certs_refuse_to_replace_a_ca_and_the_hub_stays_on_loopback(robot, tmp_path):
    with pytest.raises(CertError, match="exists"):
        certs(str(robot[0]), ["127.0.0.1"])
    with pytest.raises(CertError, match="loopback"):
        robot_profile(tmp_path, "tcp/0.0.0.0:7447")
    prof = json.loads((robot[0] / "basestation.json5").read_text())
    assert prof["mode"] == "client" and prof["transport"]["link"]["tls"]["enable_mtls"] is True


def test_certs_take_the_gateway_endpoint_from_the_option_or_the_environment(tmp_path, monkeypatch, capsys):
    from vinenav.runtime.security import main_certs

    def local_of(folder):
        return json.loads((folder / "robot.json5").read_text())["listen"]["endpoints"][0]

    for var in ("VINENAV_ZENOH_HUB", "VINENAV_ZENOH_GATEWAY"):
        monkeypatch.delenv(var, raising=False)
    assert main_certs(str(tmp_path / "a"), ["127.0.0.1"], 7448, False) == 0
    assert local_of(tmp_path / "a") == "tcp/127.0.0.1:7449"
    monkeypatch.setenv("VINENAV_ZENOH_GATEWAY", "tcp/127.0.0.1:17449")
    assert main_certs(str(tmp_path / "b"), ["127.0.0.1"], 7448, False) == 0
    assert local_of(tmp_path / "b") == "tcp/127.0.0.1:17449"
    assert main_certs(str(tmp_path / "c"), ["127.0.0.1"], 7448, False, local="tcp/127.0.0.1:27449") == 0
    assert local_of(tmp_path / "c") == "tcp/127.0.0.1:27449"
    assert main_certs(str(tmp_path / "d"), ["127.0.0.1"], 7448, False, local="tcp/0.0.0.0:7449") == 2
    assert "must stay on loopback" in capsys.readouterr().err and not (tmp_path / "d").exists()  # nothing written
