"""Robot and base station over Zenoh with mutual TLS and access control.

The default stays one machine, loopback only, nothing to configure. For a robot that a base
station watches over a network:

- ``vinenav certs -o certs --robot-host 10.0.0.2`` makes a certificate authority and one
  certificate per identity (``robot``: the robot's gateway; ``planner``: allowed to command the
  base from another machine; ``basestation``: watches), and one Zenoh config per machine:
  ``robot.json5`` for the gateway, ``basestation.json5`` and ``planner.json5`` for the others.
  Keep ``ca.key`` off the robot.
- On the robot, ``vinenav gateway --profile certs/robot.json5`` (``compose/gateway.yaml``)
  is a Zenoh router on its own loopback endpoint (``tcp/127.0.0.1:7449``, which every local
  service connects to in the background, ``runtime/config.py``: started before the stack or
  after it, it sees every service directly, and the services keep their own mesh on the hub)
  and on ``tls/0.0.0.0:7448`` for the network, with mutual TLS (a peer
  without a certificate from this CA cannot even connect) and access control by certificate:

  | who | may |
  |---|---|
  | local services (tcp, loopback) | everything |
  | ``planner`` | everything, ``cmd_vel`` included |
  | ``basestation`` | receive cameras, GNSS, odometry, paths, states, help requests, status, health; send ``estop``, its heartbeat (``basestation/heartbeat``), ``job/command`` and ``teleop/cmd_vel``, nothing else: no data, no liveliness token |
  | any other identity | nothing |

- On the base station, every vinenav command takes ``--zenoh-config certs/basestation.json5``
  (a Zenoh client of the robot's gateway), e.g. ``vinenav --zenoh-config
  certs/basestation.json5 listen cams/front/rgbd``.
"""

from __future__ import annotations

import argparse
import datetime
import ipaddress
import json
import sys
from pathlib import Path

from schemas import (
    BASE_STATUS,
    CLOCK,
    DGPS,
    ESTOP,
    HEALTH_KEYEXPR,
    HEARTBEAT,
    HELP,
    JOB,
    NAV_STATE,
    ODOM,
    PATH,
    RGBD_TOPIC,
    RTK,
    TELEOP,
)
from vinenav.runtime.config import DEFAULT_GATEWAY

ROBOT_TLS = "tls/0.0.0.0:7448"
ALL_MESSAGES = ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable", "liveliness_token",
                "declare_liveliness_subscriber", "liveliness_query"]
# an observer may ask for what it watches (ingress), and what it watches reaches it (egress); it
# puts nothing on those keys and holds no liveliness token there: no forged path, odometry, fix,
# state or service health
OBSERVE_ASK = ["declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query"]
OBSERVE_GET = ["put", "reply", "liveliness_token"]


def _glob(topic) -> str:
    """A topic's key expression with its parameters as wildcards (cams/*/rgbd)."""
    import re

    return re.sub(r"\{\w+\}", "*", topic.pattern)


OBSERVED = [_glob(t) for t in (RGBD_TOPIC, RTK, DGPS, ODOM, BASE_STATUS, PATH, NAV_STATE, HELP, CLOCK)] + [HEALTH_KEYEXPR]
#: the keys the base station owns: it may put on these and on nothing else
BASE_STATION_KEYS = [ESTOP.key(), HEARTBEAT.key(), JOB.key(), TELEOP.key()]


class CertError(ValueError):
    pass


def _key():
    from cryptography.hazmat.primitives.asymmetric import ec

    return ec.generate_private_key(ec.SECP256R1())


def _write(path: Path, key, cert) -> None:
    from cryptography.hazmat.primitives import serialization

    path.with_suffix(".key").write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                                           serialization.NoEncryption()))
    path.with_suffix(".key").chmod(0o600)
    path.with_suffix(".pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))


def make_ca(out: Path, name: str = "vinenav CA", days: int = 3650):
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import NameOID

    now = datetime.datetime.now(datetime.timezone.utc)
    key = _key()
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    cert = (x509.CertificateBuilder().subject_name(subject).issuer_name(subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number()).not_valid_before(now - datetime.timedelta(hours=1))
            .not_valid_after(now + datetime.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                         content_commitment=False, key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, encipher_only=False, decipher_only=False), critical=True)
            .sign(key, hashes.SHA256()))
    _write(out / "ca", key, cert)
    return key, cert


def make_identity(out: Path, ca_key, ca_cert, name: str, hosts: list[str], days: int = 825) -> Path:
    """A certificate with common name ``name`` (what the access control matches), valid as TLS
    server and client, for ``hosts`` (DNS names or IP addresses)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    now = datetime.datetime.now(datetime.timezone.utc)
    key = _key()
    sans = []
    for h in dict.fromkeys(["localhost", "127.0.0.1", *hosts]):
        try:
            sans.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            sans.append(x509.DNSName(h))
    cert = (x509.CertificateBuilder().subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)]))
            .issuer_name(ca_cert.subject).public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(hours=1)).not_valid_after(now + datetime.timedelta(days=days))
            .add_extension(x509.SubjectAlternativeName(sans), critical=False)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .sign(ca_key, hashes.SHA256()))
    _write(out / name, key, cert)
    return out / f"{name}.pem"


def make_ca_identity(out: Path, name: str, hosts: list[str] | None = None) -> Path:
    """Another certificate from the CA in ``out`` (its ``ca.key`` and ``ca.pem``)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import serialization

    ca_key = serialization.load_pem_private_key((out / "ca.key").read_bytes(), None)
    ca_cert = x509.load_pem_x509_certificate((out / "ca.pem").read_bytes())
    return make_identity(out, ca_key, ca_cert, name, hosts or [])


def _tls(out: Path, name: str) -> dict:
    d = out.resolve()
    return {"root_ca_certificate": str(d / "ca.pem"), "enable_mtls": True,
            "listen_private_key": str(d / f"{name}.key"), "listen_certificate": str(d / f"{name}.pem"),
            "connect_private_key": str(d / f"{name}.key"), "connect_certificate": str(d / f"{name}.pem"),
            "verify_name_on_connect": True}


def access_control(commanders: list[str], observers: list[str]) -> dict:
    return {"enabled": True, "default_permission": "deny",
            "rules": [{"id": "everything", "permission": "allow", "messages": ALL_MESSAGES, "key_exprs": ["**"]},
                      {"id": "observe", "permission": "allow", "flows": ["ingress"], "messages": OBSERVE_ASK,
                       "key_exprs": OBSERVED},
                      {"id": "watched", "permission": "allow", "flows": ["egress"], "messages": OBSERVE_GET,
                       "key_exprs": OBSERVED},
                      {"id": "base station", "permission": "allow", "flows": ["ingress", "egress"],
                       "messages": ["put", "declare_subscriber"], "key_exprs": BASE_STATION_KEYS}],
            "subjects": [{"id": "local", "link_protocols": ["tcp"]},
                         {"id": "commanders", "cert_common_names": commanders},
                         {"id": "observers", "cert_common_names": observers}],
            "policies": [{"rules": ["everything"], "subjects": ["local", "commanders"]},
                         {"rules": ["observe", "watched", "base station"], "subjects": ["observers"]}]}


def _check_local(local: str) -> None:
    if not local.startswith("tcp/127.0.0.1:"):
        raise CertError(f"the gateway's local endpoint {local!r} must stay on loopback (tcp/127.0.0.1:PORT): only "
                        "local services may reach it without a certificate")


def robot_profile(out: Path, local: str = DEFAULT_GATEWAY, tls_listen: str = ROBOT_TLS,
                  commanders: tuple[str, ...] = ("planner",), observers: tuple[str, ...] = ("basestation",)) -> dict:
    """The gateway's Zenoh config: a router on ``local`` (the robot's services connect to it) and on
    ``tls_listen``. Gossip stays on for the local peers (a router brokers between peers only with
    it); clients, as the base station is, take no part in gossip."""
    _check_local(local)
    return {"mode": "router", "scouting": {"multicast": {"enabled": False},
                                           "gossip": {"enabled": True, "multihop": False, "autoconnect": {"router": []}}},
            "listen": {"endpoints": [local, tls_listen]}, "transport": {"link": {"tls": _tls(out, "robot")}},
            "access_control": access_control(list(commanders), list(observers))}


def client_profile(out: Path, name: str, robot_tls: str) -> dict:
    return {"mode": "client", "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
            "connect": {"endpoints": [robot_tls], "timeout_ms": 3000, "exit_on_failure": False},
            "transport": {"link": {"tls": _tls(out, name)}}}


def certs(out_dir: str, robot_hosts: list[str], tls_port: int = 7448, local: str = DEFAULT_GATEWAY,
          overwrite: bool = False) -> list[Path]:
    out = Path(out_dir)
    if (out / "ca.pem").exists() and not overwrite:
        raise CertError(f"{out}/ca.pem exists: a new CA would orphan every certificate made with it "
                        "(--overwrite to start again)")
    if not robot_hosts:
        raise CertError("name the robot's address(es) with --robot-host (the base station connects to it)")
    _check_local(local)  # before anything is written
    out.mkdir(parents=True, exist_ok=True)
    ca_key, ca_cert = make_ca(out)
    made = [out / "ca.pem"]
    for name in ("robot", "planner", "basestation"):
        made.append(make_identity(out, ca_key, ca_cert, name, robot_hosts if name == "robot" else []))
    robot_ep = f"tls/{robot_hosts[0]}:{tls_port}"
    profiles = {"robot.json5": robot_profile(out, local, f"tls/0.0.0.0:{tls_port}"),
                "basestation.json5": client_profile(out, "basestation", robot_ep),
                "planner.json5": client_profile(out, "planner", robot_ep)}
    for fname, conf in profiles.items():
        (out / fname).write_text(json.dumps(conf, indent=2) + "\n")
        made.append(out / fname)
    return made


def main_certs(out: str, robot_hosts: list[str], tls_port: int, overwrite: bool, local: str | None = None) -> int:
    from vinenav.runtime.config import ZenohConfigError, ZenohOptions

    try:
        # where the robot's services look for the gateway (VINENAV_ZENOH_GATEWAY)
        local = local or ZenohOptions.from_env().gateway or DEFAULT_GATEWAY
        made = certs(out, robot_hosts, tls_port, local, overwrite=overwrite)
    except (CertError, ZenohConfigError) as e:
        print(f"vinenav certs: {e}", file=sys.stderr)
        return 2
    for p in made:
        print(f"  {p}")
    print(f"on the robot:        vinenav gateway --profile {out}/robot.json5   (compose/gateway.yaml)\n"
          f"on the base station: vinenav --zenoh-config {out}/basestation.json5 listen cams/front/rgbd\n"
          f"keep {out}/ca.key somewhere safe, off the robot")
    return 0


def main_gateway(profile: str) -> int:
    """The robot's gateway: a router with the robot profile."""
    import asyncio
    import os

    from vinenav.runtime import Bus, run_service

    if not Path(profile).is_file():
        print(f"vinenav gateway: {profile}: no such profile (make one with vinenav certs)", file=sys.stderr)
        return 2
    os.environ["VINENAV_ZENOH_CONFIG"] = str(Path(profile).resolve())

    async def run(bus: Bus) -> None:
        await asyncio.Event().wait()  # it only routes

    return run_service("gateway", run)


# ---------------------------------------------------------------------------- the command line


def arguments_certs(s: argparse.ArgumentParser) -> None:
    s.add_argument("-o", "--output", required=True, help="folder for the CA, certificates and profiles")
    s.add_argument("--robot-host", action="append", default=[], help="the robot's address as the base station reaches it (repeatable)")
    s.add_argument("--tls-port", type=int, default=7448)
    s.add_argument("--overwrite", action="store_true", help="make a new CA even if the folder has one")
    s.add_argument("--local", metavar="ENDPOINT", help="the loopback endpoint the gateway listens on for the robot's "
                   f"own services (default: VINENAV_ZENOH_GATEWAY, else {DEFAULT_GATEWAY})")


def run_certs(args: argparse.Namespace) -> int:
    return main_certs(args.output, args.robot_host, args.tls_port, args.overwrite, args.local)


def arguments_gateway(s: argparse.ArgumentParser) -> None:
    s.add_argument("--profile", required=True, help="robot.json5 from vinenav certs")


def run_gateway(args: argparse.Namespace) -> int:
    return main_gateway(args.profile)
