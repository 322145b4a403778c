"""The gateway to a ROS 2 robot through ``zenoh-bridge-ros2dds``: every ROS 2 topic the bridge
routes is on the Zenoh key of its name without the leading slash (``ros_key``), its payload CDR
with the 4-byte encapsulation header. Read and written with the ``rosbags`` type system (no ROS
install): vinenav ``cmd_vel`` out as ``geometry_msgs/msg/Twist``; ``nav_msgs/msg/Odometry``,
``sensor_msgs/msg/NavSatFix`` and a camera's colour, aligned depth and ``CameraInfo`` in, as
``odom``, ``gps/dgps`` and ``cams/<cam>/rgbd``. A malformed sample is counted, logged and
dropped. No command for ``stale_s``, an e-stop or a missing heartbeat: zero twists.

``services/ros2`` (``vinenav ros2``) runs :func:`bridge` on Zenoh.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
from dataclasses import dataclass, field

import numpy as np

from schemas import CMD_VEL, DGPS, ODOM, RGBD, RGBD_TOPIC, Image
from vinenav.recording.rosimport import (
    OdomIntegrator,
    color_rgb,
    depth_mm,
    dgps_of,
    intrinsics_of,
    typestore,
)
from vinenav.runtime import Bus
from vinenav.runtime.estop import StopGuard

log = logging.getLogger("vinenav.ros2")

# what comes in from the robot, by the gateway's name for it
ROS_TYPES = {"odom": "nav_msgs/msg/Odometry", "fix": "sensor_msgs/msg/NavSatFix", "color": "sensor_msgs/msg/Image",
             "depth": "sensor_msgs/msg/Image", "info": "sensor_msgs/msg/CameraInfo"}


@dataclass
class GatewayMap:
    cmd_vel: str | None = None  # Zenoh key of the robot's Twist command topic
    odom: str | None = None
    fix: str | None = None
    cameras: dict[str, tuple[str, str, str]] = field(default_factory=dict)  # cam -> colour, depth, info keys
    stale_s: float = 0.5  # no cmd_vel this long: zero twists, one every stale_s while it lasts
    deadman_s: float | None = None  # the base station's heartbeat missing this long: an e-stop (off: None)


ESTOP_REPEAT_S = 0.05  # while an e-stop holds, a zero twist at least this often


def ros_key(text: str) -> str:
    """A ROS topic name or a Zenoh key -> the Zenoh key zenoh-bridge-ros2dds carries it on: the
    leading (and any trailing) slash dropped, ``/a200_0000/cmd_vel`` -> ``a200_0000/cmd_vel``;
    ArgumentTypeError naming a name that is no key even so (an empty level, a space)."""
    import zenoh

    key = text.strip().strip("/")
    try:
        zenoh.KeyExpr(key)
    except Exception:  # noqa: BLE001 - zenoh's ZError, whatever its module
        raise argparse.ArgumentTypeError(f"{text!r} is not a topic name: levels between single slashes, "
                                         "none empty (e.g. /a200_0000/cmd_vel)") from None
    return key


def parse_camera(text: str) -> tuple[str, tuple[str, str, str]]:
    cam, sep, keys = text.partition("=")
    parts = keys.split(",")
    if not sep or cam not in ("front", "back", "left", "right") or len(parts) != 3 or not all(parts):
        raise argparse.ArgumentTypeError(f"--camera {text!r}: expected CAM=COLOR_KEY,DEPTH_KEY,INFO_KEY with CAM "
                                         "front, back, left or right")
    try:
        colour, depth, info = (ros_key(p) for p in parts)
    except argparse.ArgumentTypeError as e:
        raise argparse.ArgumentTypeError(f"--camera {text!r}: {e}") from None
    return cam, (colour, depth, info)


class Codec:
    """CDR of the ROS 2 types the gateway carries (rosbags' ROS 2 Humble type store)."""

    def __init__(self):
        self.ts = typestore()
        t = self.ts.types
        self.Twist, self.Vector3 = t["geometry_msgs/msg/Twist"], t["geometry_msgs/msg/Vector3"]

    def twist(self, v: float, w: float) -> bytes:
        msg = self.Twist(linear=self.Vector3(x=float(v), y=0.0, z=0.0), angular=self.Vector3(x=0.0, y=0.0, z=float(w)))
        return bytes(self.ts.serialize_cdr(msg, "geometry_msgs/msg/Twist"))

    def read(self, payload: bytes, msgtype: str):
        return self.ts.deserialize_cdr(payload, msgtype)


class _Camera:
    """One ROS camera's colour frames paired with its newest aligned depth frame."""

    def __init__(self, cam: str, pub, tol_ns: int = 40_000_000):
        self.cam, self.pub, self.tol_ns = cam, pub, tol_ns
        self.depth: tuple[int, np.ndarray] | None = None
        self.info = None

    def color(self, t: int, rgb: np.ndarray) -> bool:
        if self.info is None or (self.info.width, self.info.height) != (rgb.shape[1], rgb.shape[0]):
            return False
        h, w = rgb.shape[:2]
        mm = np.zeros((h, w), np.uint16)
        if self.depth is not None and abs(self.depth[0] - t) <= self.tol_ns and self.depth[1].shape == (h, w):
            mm = self.depth[1]
        self.pub.publish(RGBD(stamp_ns=t, frame_id=f"{self.cam}_optical", camera=self.cam,
                              rgb=Image.from_array(rgb, "rgb8"), depth=Image.from_array(mm, "16UC1"),
                              intrinsics=self.info))
        return True


class Gateway:
    def __init__(self, bus: Bus, m: GatewayMap, track_m: float):
        self.bus, self.m, self.codec = bus, m, Codec()
        self.odom = OdomIntegrator(track_m)
        self.bad = 0
        self.pubs = {"odom": bus.publisher(ODOM), "fix": bus.publisher(DGPS)}
        self.cams = {cam: _Camera(cam, bus.publisher(RGBD_TOPIC, cam=cam)) for cam in m.cameras}
        self.routes: dict[str, tuple[str, str]] = {}  # ROS key -> (what, camera)
        if m.odom:
            self.routes[m.odom] = ("odom", "")
        if m.fix:
            self.routes[m.fix] = ("fix", "")
        for cam, (ck, dk, ik) in m.cameras.items():
            self.routes.update({ck: ("color", cam), dk: ("depth", cam), ik: ("info", cam)})
        self.put = bus.raw_publisher(m.cmd_vel)[0] if m.cmd_vel else None

    def on_ros(self, key: str, payload: bytes, now_ns: int) -> None:
        """One sample from the robot; a malformed one is counted, logged and dropped."""
        what, cam = self.routes.get(key, ("", ""))
        if not what:
            return
        try:
            msg = self.codec.read(payload, ROS_TYPES[what])
            h = msg.header.stamp
            t = int(h.sec) * 1_000_000_000 + int(h.nanosec) or now_ns
            if what == "odom":
                self.pubs["odom"].publish(self.odom(msg, t))
            elif what == "fix":
                self.pubs["fix"].publish(dgps_of(msg, t))
            elif what == "info":
                self.cams[cam].info = intrinsics_of(msg)
            elif what == "depth":
                self.cams[cam].depth = (t, depth_mm(msg))
            elif not self.cams[cam].color(t, color_rgb(msg)):
                log.debug("%s: colour frame before a CameraInfo of its size: dropped", key)
        except Exception as e:  # noqa: BLE001 - one bad sample must not stop the gateway
            self.bad += 1
            if self.bad <= 5 or self.bad % 100 == 0:
                log.warning("%s: malformed %s sample dropped (%d so far): %s", key, what, self.bad, e)

    def command(self, v: float, w: float) -> None:
        if self.put is not None:
            self.put(self.codec.twist(v, w))


async def bridge(bus: Bus, m: GatewayMap, track_m: float, max_samples: int | None = None) -> Gateway:
    """Runs until cancelled (or ``max_samples`` ROS samples handled: tests)."""
    gw = Gateway(bus, m, track_m)
    tasks = []
    if gw.routes:
        sub = bus.subscribe_raw(list(gw.routes))

        async def from_ros() -> None:
            n = 0
            while max_samples is None or n < max_samples:
                key, payload, t = await sub.recv()
                gw.on_ros(str(key), bytes(payload), t)
                n += 1

        tasks.append(asyncio.ensure_future(from_ros()))
    if m.cmd_vel:
        tasks.append(asyncio.ensure_future(_to_ros(bus, gw, m)))
    try:
        if max_samples is not None and tasks:
            await tasks[0]
        else:
            await asyncio.gather(*tasks)
    finally:
        for t in tasks:
            t.cancel()
    return gw


async def _to_ros(bus: Bus, gw: Gateway, m: GatewayMap) -> None:
    """vinenav ``cmd_vel`` -> the robot's Twist; none for ``stale_s``: a zero twist, and again
    every ``stale_s`` while none comes. While an e-stop holds (``runtime/estop.py``): a zero twist
    for every command and every ``ESTOP_REPEAT_S`` between them, whatever ``cmd_vel`` says."""
    sub = bus.subscribe(CMD_VEL, depth=4)
    guard = StopGuard(bus, m.deadman_s, "ros2")
    loop = asyncio.get_running_loop()  # the waits' own time, as wait_for's timeouts run on it
    last_cmd = last_sent = loop.time()
    while True:
        try:
            c = await asyncio.wait_for(sub.recv(), ESTOP_REPEAT_S)
        except TimeoutError:
            c = None
        now, stopped = loop.time(), bool(guard.check())
        if c is not None:
            last_cmd = now
            v, w = (c.linear_mps, c.angular_radps) if c.valid and not stopped else (0.0, 0.0)
        elif (stopped and now - last_sent >= ESTOP_REPEAT_S) or (
                now - last_cmd >= m.stale_s and now - last_sent >= m.stale_s):
            v = w = 0.0
        else:
            continue
        gw.command(v, w)
        last_sent = now
