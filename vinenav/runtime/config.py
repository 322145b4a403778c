"""The one place a Zenoh configuration is built.

Default (one machine, nothing to configure): every session is a *peer* on loopback with
multicast scouting off. The first vinenav process to start listens on the well-known local
endpoint (``tcp/127.0.0.1:7447``); every later one listens on an ephemeral loopback port and
connects to it. Gossip then meshes the peers directly, so the first process may exit and the
others keep talking; whoever starts next takes the free well-known port over and the others
reconnect to it.

**The gateway's endpoint.** Every such session also connects, in the background, to the loopback
endpoint where the robot's gateway to a base station listens for the robot's own services
(``VINENAV_ZENOH_GATEWAY``, default ``tcp/127.0.0.1:7449`` beside the default hub; none beside
another hub unless it is set). The gateway (``vinenav gateway``, ``runtime/security.py``) never
takes the hub: whichever starts first, the services reach it when it comes (a retry every second)
and it sees every service's topics directly.

Multi-machine use names endpoints explicitly (``--connect``/``--listen`` or the
``VINENAV_ZENOH_CONNECT``/``VINENAV_ZENOH_LISTEN`` variables, comma separated) or a full Zenoh
config file (``--zenoh-config``/``VINENAV_ZENOH_CONFIG``); with explicit endpoints nothing is
guessed.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

log = logging.getLogger("vinenav.zenoh")

DEFAULT_HUB = "tcp/127.0.0.1:7447"
DEFAULT_GATEWAY = "tcp/127.0.0.1:7449"  # beside the hub (7447) and the gateway's TLS port (7448)
EPHEMERAL = "tcp/127.0.0.1:0"


class ZenohConfigError(ValueError):
    pass


@dataclass
class ZenohOptions:
    mode: str = "peer"
    listen: list[str] = field(default_factory=list)
    connect: list[str] = field(default_factory=list)
    config_file: str | None = None
    hub: str = DEFAULT_HUB
    gateway: str | None = None  # the robot gateway's local endpoint, reached in the background (None: none)

    @property
    def explicit(self) -> bool:
        return bool(self.listen or self.connect or self.config_file)

    @classmethod
    def from_env(cls, env: dict[str, str] | None = None) -> ZenohOptions:
        env = os.environ if env is None else env

        def split(name: str) -> list[str]:
            return [e.strip() for e in env.get(name, "").split(",") if e.strip()]

        hub = env.get("VINENAV_ZENOH_HUB", DEFAULT_HUB)
        return cls(
            mode=env.get("VINENAV_ZENOH_MODE", "peer"),
            listen=split("VINENAV_ZENOH_LISTEN"),
            connect=split("VINENAV_ZENOH_CONNECT"),
            config_file=env.get("VINENAV_ZENOH_CONFIG") or None,
            hub=hub,
            gateway=env.get("VINENAV_ZENOH_GATEWAY", DEFAULT_GATEWAY if hub == DEFAULT_HUB else "") or None,
        )

    def to_env(self) -> dict[str, str]:
        """Environment that gives a child process the same options."""
        out = {"VINENAV_ZENOH_MODE": self.mode, "VINENAV_ZENOH_HUB": self.hub, "VINENAV_ZENOH_GATEWAY": self.gateway or ""}
        if self.listen:
            out["VINENAV_ZENOH_LISTEN"] = ",".join(self.listen)
        if self.connect:
            out["VINENAV_ZENOH_CONNECT"] = ",".join(self.connect)
        if self.config_file:
            out["VINENAV_ZENOH_CONFIG"] = self.config_file
        return out


def _check_endpoint(ep: str, what: str) -> None:
    proto, sep, addr = ep.partition("/")
    if not sep or not proto or not addr:
        raise ZenohConfigError(f"{what}: {ep!r} is not a Zenoh endpoint like tcp/127.0.0.1:7447")


def build_config(opts: ZenohOptions, listen: list[str], connect: list[str]) -> zenoh.Config:
    if opts.mode not in ("peer", "client", "router"):
        raise ZenohConfigError(f"VINENAV_ZENOH_MODE: {opts.mode!r} is not peer, client or router")
    for ep in listen:
        _check_endpoint(ep, "listen")
    for ep in connect:
        _check_endpoint(ep, "connect")
    if opts.config_file:
        path = Path(opts.config_file)
        if not path.is_file():
            raise ZenohConfigError(f"zenoh config file {path} does not exist")
        try:
            conf = zenoh.Config.from_file(str(path))
        except zenoh.ZError as e:
            raise ZenohConfigError(f"zenoh config file {path}: {e}") from None
    else:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(opts.mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
        # keep retrying in the background: services may start in any order (a timeout of 0 would
        # mean one try; after this one the session opens and the retries go on)
        conf.insert_json5("connect/timeout_ms", "100")
        conf.insert_json5("connect/exit_on_failure", "false")
        conf.insert_json5(
            "connect/retry",
            json.dumps({"period_init_ms": 200, "period_max_ms": 1000, "period_increase_factor": 2}),
        )
    return conf


def open_session(opts: ZenohOptions | None = None) -> zenoh.Session:
    """Open a session with ``opts`` (default: from the environment)."""
    opts = ZenohOptions.from_env() if opts is None else opts
    if opts.explicit:
        conf = build_config(opts, opts.listen, opts.connect)
        try:
            return zenoh.open(conf)
        except zenoh.ZError as e:
            # zenoh's message ends with the place in its own source ("... at /root/.cargo/..."): not the user's
            why = str(e).split("  at /")[0].rstrip(". ")
            raise ZenohConfigError(f"cannot open zenoh session: {why}") from None
    gateway = [opts.gateway] if opts.gateway and opts.gateway != opts.hub else []
    try:
        session = zenoh.open(build_config(opts, [opts.hub], gateway))
        log.debug("listening on the hub endpoint %s", opts.hub)
        return session
    except zenoh.ZError:
        pass  # someone already holds the hub port: join it
    return zenoh.open(build_config(opts, [EPHEMERAL], [opts.hub, *gateway]))


def env_int(name: str, value: str, lo: int, hi: int) -> int:
    """``value`` of the setting ``name`` as an integer in [lo, hi]; ValueError naming it otherwise."""
    try:
        n = int(value)
    except ValueError:
        n = None
    if n is None or not lo <= n <= hi:
        raise ValueError(f"{name} must be an integer from {lo} to {hi}, got {value!r}")
    return n


def free_local_endpoint() -> str:
    """A loopback TCP endpoint on a port free right now: a private hub for a launch of its own
    (faults, soak, benchmarks, tests) beside whatever else runs on the default hub."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"
