"""``vinenav live``: the running robot in Foxglove, over its WebSocket protocol (the Foxglove
SDK's server: ``foxglove.websocket.v1``'s operations, under the subprotocol name
``foxglove.sdk.v1``), in the schemas ``vinenav export --foxglove`` writes (its converters,
``export._Foxglove``): open Foxglove, "Open connection", ws://HOST:8765.

Run it on the robot (``vinenav live``: loopback only, tunnel it) or at the base station over the
secure link (``vinenav --zenoh-config certs/basestation.json5 live --host 0.0.0.0``). Channels:

- ``/cams/<cam>/rgb`` of the cameras the planner uses (``nav/state``; the front one before it
  says) (CompressedImage: JPEG, ``--width`` px wide, ``--quality``, at most ``--camera-hz`` a camera) with ``/cams/<cam>/path`` (ImageAnnotations: the path found in that
  frame) and ``/cams/<cam>/calibration``; ``/path/<cam>/bev`` (SceneUpdate) and ``/path/<cam>``;
- ``/field`` (GeoJson, again every 5 s for clients that join late), ``/gps/rtk``, ``/gps/dgps``
  (LocationFix, the RTK solution's quality in ``/gps/rtk/quality``), ``/tf`` (the robot in the map);
- ``/nav/state`` (Log), ``/health`` (the live services, 1 Hz), ``/nav/help`` (the help request's
  reason, and its frame as ``/nav/help/frame``).

The defaults (four cameras at 2 Hz, 320 px, JPEG quality 60: about 0.8 Mbit/s) fit a field link of
about 2 Mbit/s. A client may publish (Foxglove's Publish panel, JSON) on ``/estop`` (``{"engaged":
true, "reason": ..., "source": ...}``), ``/job`` (``{"action": "resume"}``, also pause, abort,
start with ``lanes``, ``skip``) and ``/teleop`` (``{"linear": m/s, "angular": rad/s}``, taken by
the planner only while the robot asks for help). Publishing is offered only where the server
listens on loopback or its Zenoh session holds the base-station certificate (the robot's gateway
then still checks every put); elsewhere the server is view-only.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from foxglove.websocket import ServerListener

from schemas import CAMERAS, DGPS, ESTOP, HELP, JOB, NAV_STATE, PATH, RGBD_TOPIC, RTK, TELEOP, CmdVel, EStop, JobCommand
from vinenav.recording.export import _Foxglove, _ts

log = logging.getLogger("vinenav.live")

LOOPBACK = ("127.0.0.1", "localhost", "::1")


@dataclass
class LiveRates:
    camera_hz: float = 2.0
    width: int = 320
    quality: int = 60
    fix_hz: float = 2.0
    path_hz: float = 5.0
    field_every_s: float = 5.0


def publishing_allowed(host: str, config_file: str | None) -> bool:
    """Client publishing on loopback, or with the base station's certificate (its common name)."""
    if host in LOOPBACK:
        return True
    if not config_file:
        return False
    try:
        from cryptography import x509
        from cryptography.x509.oid import NameOID

        conf = json.loads(Path(config_file).read_text())
        pem = Path(conf["transport"]["link"]["tls"]["connect_certificate"]).read_bytes()
        cn = x509.load_pem_x509_certificate(pem).subject.get_attributes_for_oid(NameOID.COMMON_NAME)
        return bool(cn) and cn[0].value == "basestation"
    except (OSError, KeyError, ValueError, TypeError):
        return False


class _Listener(ServerListener):
    """What a Foxglove client publishes, as the base station's messages on the bus (from the
    server's threads onto the loop). Malformed JSON is counted and dropped. (The other callbacks
    of ``ServerListener``, subscriptions and the like, keep its defaults.)"""

    def __init__(self, loop, bus, allowed: bool):
        self.loop, self.allowed = loop, allowed
        self.pubs = {"/estop": bus.publisher(ESTOP), "/job": bus.publisher(JOB), "/teleop": bus.publisher(TELEOP)}
        self.topics: dict[tuple[int, int], str] = {}
        self.received: dict[str, int] = {}
        self.bad = 0

    def on_client_advertise(self, client, channel) -> None:
        self.topics[(client.id, channel.id)] = channel.topic

    def on_client_unadvertise(self, client, client_channel_id: int) -> None:
        self.topics.pop((client.id, client_channel_id), None)

    def on_message_data(self, client, client_channel_id: int, data: bytes) -> None:
        topic = self.topics.get((client.id, client_channel_id), "")
        if not self.allowed or topic not in self.pubs:
            return
        try:
            d = json.loads(bytes(data))
            if topic == "/estop":
                msg = EStop(engaged=bool(d.get("engaged", True)), source=str(d.get("source", "foxglove")),
                            reason=str(d.get("reason", "from Foxglove")))
            elif topic == "/job":
                msg = JobCommand(action=d["action"], lanes=str(d.get("lanes", "")), skip=int(d.get("skip", 0)),
                                 source=str(d.get("source", "foxglove")))
            else:
                msg = CmdVel(linear_mps=float(d.get("linear", 0.0)), angular_radps=float(d.get("angular", 0.0)))
        except (ValueError, KeyError, TypeError, AttributeError) as e:
            self.bad += 1
            log.warning("%s from client %s dropped: %s", topic, client.id, e)
            return
        self.received[topic] = self.received.get(topic, 0) + 1
        self.loop.call_soon_threadsafe(self.pubs[topic].publish, msg)


class _Live:
    """The bus's newest messages, throttled into the Foxglove channels."""

    def __init__(self, bus, fox, rates: LiveRates, field_path: Path | None):
        self.bus, self.fox, self.rates, self.field_path = bus, fox, rates, field_path
        self.frames: dict = {}
        self.watch(("front",))
        self.paths = bus.subscribe(PATH, depth=64)
        self.states, self.helps = bus.subscribe(NAV_STATE, depth=16), bus.subscribe(HELP, depth=8)
        self.fixes = {RTK.key(): bus.subscribe(RTK), DGPS.key(): bus.subscribe(DGPS)}
        self.pending: dict[str, tuple[object, float]] = {}  # camera -> (frame waiting for its path, since)
        self.sent: dict[str, float] = {}
        self.services = bus.watch_services()

    def watch(self, cams) -> None:
        """Subscribe to the frames of ``cams`` only (in the simulator a camera nobody listens to
        is not rendered; on a field link a camera nobody drives on is not worth its bytes)."""
        for c in [c for c in self.frames if c not in cams]:
            self.frames.pop(c).close()
            self.pending.pop(c, None)
        for c in cams:
            if c in CAMERAS and c not in self.frames:
                self.frames[c] = self.bus.subscribe(RGBD_TOPIC, cam=c)

    def _due(self, what: str, hz: float, now: float) -> bool:
        if now - self.sent.get(what, -1e9) < 1.0 / hz:
            return False
        self.sent[what] = now
        return True

    def tick(self, now: float) -> None:
        fox, r, t = self.fox, self.rates, self.bus.clock.now_ns()
        for c, sub in self.frames.items():
            f = sub.poll()
            if f is not None and c not in self.pending and now - self.sent.get(c, -1e9) >= 1.0 / r.camera_hz:
                self.pending[c] = (f, now)
        for p in self.paths.drain():
            waiting = self.pending.get(p.camera)
            if waiting is not None and waiting[0].stamp_ns == p.ref_stamp_ns or self._due(f"path/{p.camera}", r.path_hz,
                                                                                          now):
                fox.path(p, t)
        for c, (f, since) in list(self.pending.items()):
            if (c, f.stamp_ns) in fox.paths_by_frame or now - since > 0.3:  # its path, or none came
                fox.rgbd(f, t)
                self.sent[c] = now
                del self.pending[c]
        for key, sub in self.fixes.items():
            m = sub.poll()
            if m is not None and self._due(key, r.fix_hz, now):
                fox.fix(key, m, key == RTK.key(), t)
                if key == RTK.key():
                    fox.log("/gps/rtk/quality", fox.fg.Channel, {"pos_type": m.pos_type, "ins_status": m.ins_status,
                                                                "lat_std_m": m.lat_std_m, "lon_std_m": m.lon_std_m}, t)
        for st in self.states.drain():
            fox.other(NAV_STATE.key(), st, t)
            self.watch(tuple(st.active_cameras) or ("front",))
        for h in self.helps.drain():
            fox.log("/nav/help", fox.ch.LogChannel, fox.fm_.Log(timestamp=_ts(t), level=fox.fm_.LogLevel.Warning,
                                                              name="planner", message=f"HELP {h.lane_id}: {h.reason}"), t)
            if h.jpeg:
                fox.log("/nav/help/frame", fox.ch.CompressedImageChannel, fox.fm_.CompressedImage(
                    timestamp=_ts(t), frame_id=h.camera, data=bytes(h.jpeg), format="jpeg"), t)
        if self._due("health", 1.0, now):
            fox.log("/health", fox.fg.Channel, {"services": sorted(self.services.alive),
                                                "lost": sorted(self.services.lost_at)}, t)
        if self.field_path is not None and self._due("field", 1.0 / r.field_every_s, now):
            fox.log("/field", fox.ch.GeoJsonChannel, fox.fm_.GeoJson(geojson=self.field_path.read_text()), t)


async def serve_live(bus, host: str = "127.0.0.1", port: int = 8765, rates: LiveRates | None = None,
                     field: str | None = None, allowed: bool | None = None, duration_s: float | None = None,
                     say=print) -> dict:
    """The live view until cancelled (or ``duration_s``); returns what it sent and received."""
    import foxglove

    from vinenav.hardware.robot import load_robot
    from vinenav.mapping.fieldmap import load_field_map
    rates = rates or LiveRates()
    allowed = publishing_allowed(host, None) if allowed is None else allowed
    field_path = Path(field) if field else None
    enu = load_field_map(field_path).enu if field_path else None
    rob = load_robot()
    ctx = foxglove.Context()
    fox = _Foxglove(ctx, rob, np.array([rob.ins.x_m, rob.ins.y_m, rob.ins.z_m]), enu, jpeg=True, depth=False,
                    jpeg_width=rates.width, quality=rates.quality)
    listener = _Listener(asyncio.get_running_loop(), bus, allowed)
    server = foxglove.start_server(name="vinenav live", host=host, port=port, context=ctx, server_listener=listener,
                                   capabilities=[foxglove.Capability.ClientPublish] if allowed else [],
                                   supported_encodings=["json"])
    live = _Live(bus, fox, rates, field_path)
    fox.mounts(bus.clock.now_ns())
    port = server.port
    say(f"Foxglove: ws://{host}:{port} ({'view and publish /estop /job /teleop' if allowed else 'view only'})")
    t0 = last_say = time.monotonic()
    try:
        while duration_s is None or time.monotonic() - t0 < duration_s:
            now = time.monotonic()
            live.tick(now)
            if now - last_say >= 10.0:
                last_say = now
                say(f"  {now - t0:.0f} s: sent {sum(fox.counts.values())} messages, "
                    f"{sum(fox.bytes.values()) * 8 / 1e6 / (now - t0):.2f} Mbit/s of camera JPEG")
            await asyncio.sleep(0.02)
    finally:
        server.stop()
    return {"port": port, "sent": dict(fox.counts), "jpeg_bytes": dict(fox.bytes),
            "received": dict(listener.received), "bad": listener.bad}


def main(args: argparse.Namespace) -> int:
    from vinenav.runtime import ZenohOptions
    from vinenav.runtime.service import run_tool

    rates = LiveRates(camera_hz=args.camera_hz, width=args.width, quality=args.quality)
    if not (0 < rates.camera_hz <= 15 and 64 <= rates.width <= 1920 and 10 <= rates.quality <= 95):
        print("vinenav live: --camera-hz within 0..15, --width 64..1920, --quality 10..95", file=sys.stderr)
        return 2
    allowed = publishing_allowed(args.host, ZenohOptions.from_env().config_file)

    async def run(bus) -> int:
        res = await serve_live(bus, args.host, args.port, rates, args.field, allowed, args.duration)
        print(json.dumps({"live": res}))
        return 0

    return run_tool("live", run)


def arguments_live(s: argparse.ArgumentParser) -> None:
    s.add_argument("--host", default="127.0.0.1", help="address to listen on (default loopback)")
    s.add_argument("--port", type=int, default=8765)
    s.add_argument("--field", help="FIELD.geojson: the field map on the Map and 3D panels")
    s.add_argument("--camera-hz", type=float, default=2.0, help="frames a second per camera (default 2)")
    s.add_argument("--width", type=int, default=320, help="JPEG width in pixels (default 320)")
    s.add_argument("--quality", type=int, default=60, help="JPEG quality (default 60)")
    s.add_argument("--duration", type=float, default=None, help="stop after this many seconds (default: Ctrl-C)")


def run_live(args: argparse.Namespace) -> int:
    return main(args)
