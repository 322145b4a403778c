"""``vinenav import``: ROS bags (ROS 1 ``.bag``, rosbag2 folders or files, sqlite3 or MCAP) into
a vinenav recording with the registry's topics and types, so that ``annotate``, ``train``,
``evaluate``, ``report``, ``export`` and ``replay`` work on it unchanged.

Reading is the ``rosbags`` library's (pure Python, no ROS install); message definitions come from
the bag where it carries them (ROS 1 bags, rosbag2 MCAP), else from ROS 2 Humble's standard
types and the definitions under ``vinenav/data/ros/`` (NovAtel OEM7's, vinenav's own).

What each ROS topic becomes (its *kind*), by message type and, for images, by encoding:

| kind | ROS types | vinenav |
|---|---|---|
| ``color`` | ``sensor_msgs/Image`` (rgb8, bgr8, mono8), ``sensor_msgs/CompressedImage`` (JPEG, PNG) | ``cams/<cam>/rgbd`` (rgb) |
| ``depth`` | ``sensor_msgs/Image`` (16UC1 millimetres, 32FC1 metres) | ``cams/<cam>/rgbd`` (depth, aligned) |
| ``info`` | ``sensor_msgs/CameraInfo`` | the frames' intrinsics |
| ``dgps`` | ``sensor_msgs/NavSatFix``, ``novatel_oem7_msgs/BESTPOS``, ``vinenav_msgs/GnssFix`` | ``gps/dgps`` |
| ``rtk`` | ``novatel_oem7_msgs/INSPVA``, ``INSPVAX`` (with its position type and standard deviations) | ``gps/rtk`` |
| ``odom`` | ``nav_msgs/Odometry``, ``vinenav_msgs/WheelOdometry`` | ``odom`` (from ``nav_msgs/Odometry``: wheel travel integrated from the twist with the robot's track width) |
| ``cmd`` | ``geometry_msgs/Twist``, ``TwistStamped`` | ``cmd_vel`` |
| ``path`` | ``vinenav_msgs/DetectedPath`` | ``path/<cam>`` |
| ``state`` | ``std_msgs/String`` on ``.../nav/state``: the NavState as JSON | ``nav/state`` |

A colour frame and the depth frame of the same camera nearest in time (within ``pair_tol_s``)
make one ``RGBD``; a colour frame without one gets an empty depth (as a camera without depth
gives). The camera is the word ``front``, ``back``/``rear``, ``left`` or ``right`` in the topic,
else ``front``; ``--map TOPIC=KIND[:CAMERA]`` overrides a topic (``skip`` leaves it out).
``vinenav_msgs/GnssFix``, ``WheelOdometry`` and ``VelocityCommand`` (what ``vinenav export``
writes beside ``NavSatFix``, ``Odometry`` and ``Twist``) carry every field of vinenav's message: where a bag has one, the
standard topics of that kind are the same data and are left out (``--list`` says so).

Time: each message's header stamp; where a header is zero, the bag's receive time (the summary
says how many). Bad input is counted and named, never fatal: a message type with no kind, an
image whose size does not match its encoding, a message that does not deserialize; a bag that
ends short keeps what was read before it (``salvage.py`` reads a bag that lost its index from its
start, and the summary says how much was lost).
"""

from __future__ import annotations

import argparse
import functools
import heapq
import logging
import math
import sys
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

KINDS = ("color", "depth", "info", "dgps", "rtk", "solution", "bestpos", "odom", "cmd", "path", "state", "meta",
         "skip")
META_TOPIC = "/vinenav/meta"  # what vinenav export writes beside the standard types that lack a field
CAMERA_WORDS = (("front", "front"), ("back", "back"), ("rear", "back"), ("left", "left"), ("right", "right"))
ROS_MSG_DIR = Path(__file__).resolve().parents[1] / "data" / "ros"  # <package>/<Type>.msg: NovAtel's, vinenav's
TYPE_KINDS = {
    "sensor_msgs/msg/CompressedImage": "color", "sensor_msgs/msg/CameraInfo": "info",
    "sensor_msgs/msg/NavSatFix": "dgps", "novatel_oem7_msgs/msg/BESTPOS": "dgps",
    "novatel_oem7_msgs/msg/INSPVA": "rtk", "novatel_oem7_msgs/msg/INSPVAX": "rtk", "nav_msgs/msg/Odometry": "odom",
    "geometry_msgs/msg/Twist": "cmd", "geometry_msgs/msg/TwistStamped": "cmd",
    "vinenav_msgs/msg/GnssFix": "dgps", "vinenav_msgs/msg/WheelOdometry": "odom",
    "vinenav_msgs/msg/DetectedPath": "path", "vinenav_msgs/msg/VelocityCommand": "cmd",
    "vinenav_msgs/msg/MessageMeta": "meta",
}
#: vinenav's own types (what ``vinenav export`` writes beside the standard ones): every field of
#: the vinenav message; where a bag has one, the standard topics of that kind are the same data
FULL_TYPES = {"vinenav_msgs/msg/GnssFix": "dgps", "vinenav_msgs/msg/WheelOdometry": "odom",
              "vinenav_msgs/msg/VelocityCommand": "cmd"}
DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")
COLOR_ENCODINGS = ("rgb8", "bgr8", "mono8", "rgba8", "bgra8")


class ImportError_(ValueError):
    """A bag that cannot be opened or an option that makes no sense: named, the command exits 2."""


@dataclass(frozen=True)
class Route:
    kind: str
    camera: str = "front"


@dataclass
class Report:
    converted: Counter = field(default_factory=Counter)  # vinenav key -> messages written
    skipped: Counter = field(default_factory=Counter)  # (ROS topic, why) -> messages left out
    bag_time: int = 0  # messages stamped with the bag's receive time (no header stamp)
    unpaired_color: int = 0
    unpaired_depth: int = 0
    truncated: str = ""
    layouts: Counter = field(default_factory=Counter)  # (ROS type, the layout it was read with) -> messages


#: the layouts of NovAtel types other releases of novatel_oem7_driver have, tried where a bag
#: carries no definitions (ROS 2 Humble's sqlite3) and the shipped one does not fit the bytes:
#: its later header with the receiver status and idle time (8 bytes more), its earlier BESTPOS
#: without ``num_sol_multi_svs``
NOVATEL_LAYOUTS = {
    "the driver's later header (receiver status, idle time)":
        {"Oem7Header": lambda text: text + "uint32 receiver_status\nfloat32 idle_time\n"},
    "the driver's earlier BESTPOS (no num_sol_multi_svs)":
        {"BESTPOS": lambda text: text.replace("uint8 num_sol_multi_svs\n", "")},
}


def typestore(ros1: bool = False, layout: str | None = None):
    """ROS 2 Humble's (or with ``ros1`` ROS 1 Noetic's) standard types, the definitions shipped
    with vinenav (NovAtel OEM7's, vinenav's own), and ``tf2_msgs/TFMessage`` where the store lacks
    it; with ``layout`` (a key of ``NOVATEL_LAYOUTS``) the NovAtel types as that release has them."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    types = {}
    changes = NOVATEL_LAYOUTS[layout] if layout else {}
    for p in sorted(ROS_MSG_DIR.glob("*/*.msg")):
        text = changes.get(p.stem, lambda t: t)(p.read_text())
        types.update(get_types_from_msg(text, f"{p.parent.name}/msg/{p.stem}"))
    if "tf2_msgs/msg/TFMessage" not in ts.types:  # ROS 1's store has no tf2_msgs
        types.update(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    ts.register(types)
    return ts


def camera_of(topic: str) -> str:
    words = topic.lower().replace("-", "/").replace("_", "/").split("/")
    for word, cam in CAMERA_WORDS:
        if word in words:
            return cam
    return "front"


def default_route(topic: str, msgtype: str, first=None) -> Route | None:
    """The kind a topic becomes with no ``--map``, from its type (and an Image's encoding)."""
    if msgtype == "sensor_msgs/msg/Image":
        enc = getattr(first, "encoding", "")
        if enc in DEPTH_ENCODINGS or (not enc and "depth" in topic):
            return Route("depth", camera_of(topic))
        return Route("color", camera_of(topic))
    from schemas import NAV_STATE

    if msgtype == "std_msgs/msg/String" and topic.rstrip("/").endswith(NAV_STATE.key()):
        return Route("state")  # what vinenav export writes: the NavState as JSON
    kind = TYPE_KINDS.get(msgtype)
    return None if kind is None else Route(kind, camera_of(topic) if kind in ("color", "info", "path") else "front")


def parse_maps(items: list[str] | None) -> dict[str, Route]:
    out = {}
    for item in items or []:
        topic, sep, rest = item.partition("=")
        kind, _, cam = rest.partition(":")
        if not sep or not topic or kind not in KINDS:
            raise ImportError_(f"--map {item!r}: expected TOPIC=KIND[:CAMERA], KIND one of {', '.join(KINDS)}")
        if cam and cam not in ("front", "back", "left", "right"):
            raise ImportError_(f"--map {item!r}: camera {cam!r} is not front, back, left or right")
        out[topic] = Route(kind, cam or camera_of(topic))
    return out


def stamp_ns(msg, bag_ns: int, report: Report) -> int:
    h = getattr(msg, "header", None)
    if h is not None:
        ns = int(h.stamp.sec) * 1_000_000_000 + int(getattr(h.stamp, "nanosec", getattr(h.stamp, "nsec", 0)))
        if ns > 0:
            return ns
    report.bag_time += 1
    return int(bag_ns)


# ---------------------------------------------------------------------------- message conversion


def _bytes(data) -> np.ndarray:
    if isinstance(data, (bytes, bytearray, memoryview)):
        return np.frombuffer(data, np.uint8)
    return np.asarray(data, dtype=np.uint8)


def image_array(msg) -> np.ndarray:
    """A ``sensor_msgs/Image`` as an array (H, W[, C]); a size that does not match the encoding
    raises ``ValueError`` naming both."""
    enc = msg.encoding
    chans, dtype = {"rgb8": (3, np.uint8), "bgr8": (3, np.uint8), "rgba8": (4, np.uint8), "bgra8": (4, np.uint8),
                    "mono8": (1, np.uint8), "16UC1": (1, np.uint16), "mono16": (1, np.uint16),
                    "32FC1": (1, np.float32)}.get(enc, (None, None))
    if chans is None:
        raise ValueError(f"image encoding {enc!r} is not one vinenav reads ({', '.join(COLOR_ENCODINGS + DEPTH_ENCODINGS)})")
    row = msg.width * chans * np.dtype(dtype).itemsize
    data = _bytes(msg.data)
    if msg.step < row or data.size != msg.step * msg.height:
        raise ValueError(f"{msg.width}x{msg.height} {enc} needs {row * msg.height} bytes "
                         f"(step {msg.step}), the message has {data.size}")
    rows = data.reshape(msg.height, msg.step)[:, :row]
    arr = np.ascontiguousarray(rows).view(np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<"))
    arr = arr.astype(dtype, copy=False).reshape(msg.height, msg.width, chans)
    return arr[:, :, 0] if chans == 1 else arr


def color_rgb(msg) -> np.ndarray:
    """Colour as rgb8 (H, W, 3): raw Image or CompressedImage (JPEG, PNG)."""
    import cv2

    if hasattr(msg, "format"):  # CompressedImage
        bgr = cv2.imdecode(_bytes(msg.data), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ValueError(f"compressed image ({msg.format!r}) does not decode")
        return np.ascontiguousarray(bgr[:, :, ::-1])
    a = image_array(msg)
    if msg.encoding == "mono8":
        return np.repeat(a[:, :, None], 3, axis=2)
    if msg.encoding in ("bgr8", "bgra8"):
        return np.ascontiguousarray(a[:, :, 2::-1])
    return np.ascontiguousarray(a[:, :, :3])


def depth_mm(msg) -> np.ndarray:
    """Depth as the driver's uint16 millimetres (0: no depth); 32FC1 metres converted."""
    a = image_array(msg)
    if a.dtype == np.float32:
        ok = np.isfinite(a) & (a > 0) & (a < 65.535)
        return np.where(ok, np.round(a * 1000.0), 0).astype(np.uint16)
    if msg.encoding not in ("16UC1", "mono16"):
        raise ValueError(f"depth encoding {msg.encoding!r}: expected 16UC1 (mm) or 32FC1 (m)")
    return a.astype(np.uint16, copy=False)


def intrinsics_of(info):
    from schemas import Intrinsics

    k = list(getattr(info, "k", None) if hasattr(info, "k") else info.K)
    d = list(getattr(info, "d", None) if hasattr(info, "d") else info.D)
    return Intrinsics(width=int(info.width), height=int(info.height), fx=float(k[0]), fy=float(k[4]), cx=float(k[2]),
                      cy=float(k[5]), distortion_model=info.distortion_model or "plumb_bob", distortion=[float(v) for v in d])


POS_TYPES = {0: "NONE", 1: "FIXEDPOS", 2: "FIXEDHEIGHT", 8: "DOPPLER_VELOCITY", 16: "SINGLE", 17: "PSRDIFF",
             18: "WAAS", 19: "PROPAGATED", 32: "L1_FLOAT", 34: "NARROW_FLOAT", 48: "L1_INT", 49: "WIDE_INT",
             50: "NARROW_INT", 51: "RTK_DIRECT_INS", 52: "INS_SBAS", 53: "INS_PSRSP", 54: "INS_PSRDIFF",
             55: "INS_RTKFLOAT", 56: "INS_RTKFIXED"}
#: NovAtel position type -> GGA fix quality (0 none, 1 GPS, 2 DGPS/SBAS, 4 RTK fixed, 5 RTK float, 6 dead reckoning)
POS_QUALITY = {0: 0, 1: 1, 2: 1, 16: 1, 17: 2, 18: 2, 19: 6, 32: 5, 34: 5, 48: 4, 49: 4, 50: 4, 52: 2, 53: 1,
               54: 2, 55: 5, 56: 4}


def _opt(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def dgps_of(msg, t_ns: int):
    """``sensor_msgs/NavSatFix``, NovAtel ``BESTPOS`` or ``vinenav_msgs/GnssFix`` -> ``GnssFix``."""
    from schemas import GnssFix

    if hasattr(msg, "hdop"):  # vinenav's own: every field
        return GnssFix(stamp_ns=t_ns, seq=int(msg.seq), frame_id=msg.header.frame_id, valid=bool(msg.valid),
                       lat_deg=float(msg.latitude),
                       lon_deg=float(msg.longitude), alt_m=_opt(msg.altitude), quality=int(msg.quality),
                       num_sats=int(msg.num_sats), hdop=float(msg.hdop), speed_mps=_opt(msg.speed),
                       course_deg=_opt(msg.course), heading_deg=_opt(msg.heading))
    if hasattr(msg, "pos_type"):  # BESTPOS
        q = POS_QUALITY.get(int(msg.pos_type.type), 1)
        ok = int(msg.sol_status.status) == 0 and q > 0
        return GnssFix(stamp_ns=t_ns, frame_id=msg.header.frame_id or "gps", valid=bool(ok),
                       lat_deg=float(msg.lat), lon_deg=float(msg.lon), alt_m=float(msg.hgt), quality=q if ok else 0,
                       num_sats=int(msg.num_sol_svs))
    status = int(msg.status.status)
    quality = {-1: 0, 0: 1, 1: 2, 2: 4}.get(status, 1)  # no fix, GPS, SBAS (DGPS), GBAS (RTK): GGA's quality
    ok = status >= 0 and math.isfinite(msg.latitude) and math.isfinite(msg.longitude)
    alt = float(msg.altitude) if math.isfinite(msg.altitude) else None
    return GnssFix(stamp_ns=t_ns, frame_id=msg.header.frame_id or "gps", valid=bool(ok),
                   lat_deg=float(msg.latitude) if ok else 0.0, lon_deg=float(msg.longitude) if ok else 0.0,
                   alt_m=alt, quality=quality if ok else 0)


INS_STATUS = {0: "INS_INACTIVE", 1: "INS_ALIGNING", 2: "INS_HIGH_VARIANCE", 3: "INS_SOLUTION_GOOD",
              6: "INS_SOLUTION_FREE", 7: "INS_ALIGNMENT_COMPLETE", 8: "DETERMINING_ORIENTATION",
              9: "WAITING_INITIALPOS", 10: "WAITING_AZIMUTH", 11: "INITIALIZING_BIASES", 12: "MOTION_DETECT"}


def f32(v) -> float:
    """A float32 field as the shortest decimal that gives the same float32 (0.01, not 0.0099999998)."""
    return float(np.format_float_positional(np.float32(v), unique=True, trim="-"))


def rtk_of(msg, t_ns: int):
    """NovAtel ``INSPVA`` or ``INSPVAX`` -> ``RtkFix`` (INSPVA has no standard deviations or
    position type: they stay 0 and empty)."""
    from schemas import RtkFix

    x = hasattr(msg, "latitude_stdev")  # INSPVAX
    st = int((msg.ins_status if x else msg.status).status)
    std = {"lat_std_m": f32(msg.latitude_stdev), "lon_std_m": f32(msg.longitude_stdev),
           "height_std_m": f32(msg.height_stdev), "roll_std_deg": f32(msg.roll_stdev),
           "pitch_std_deg": f32(msg.pitch_stdev), "azimuth_std_deg": f32(msg.azimuth_stdev),
           "pos_type": POS_TYPES.get(int(msg.pos_type.type), f"POS_TYPE_{int(msg.pos_type.type)}")} if x else {}
    return RtkFix(stamp_ns=t_ns, frame_id=msg.header.frame_id or "gps", valid=st in (3, 6, 7),
                  lat_deg=float(msg.latitude), lon_deg=float(msg.longitude), height_m=float(msg.height),
                  roll_deg=float(msg.roll), pitch_deg=float(msg.pitch), azimuth_deg=float(msg.azimuth) % 360.0,
                  north_mps=float(msg.north_velocity), east_mps=float(msg.east_velocity), up_mps=float(msg.up_velocity),
                  ins_status=INS_STATUS.get(st, f"INS_STATUS_{st}"), gps_week=int(msg.nov_header.gps_week_number),
                  gps_seconds=int(msg.nov_header.gps_week_milliseconds) / 1000.0, **std)


class OdomIntegrator:
    """``nav_msgs/Odometry`` -> ``Odometry``: the pose and twist as given; the wheels' travel,
    which a Husky's MCU counts and a ROS odometry does not carry, integrated from the twist
    (left = v - w * track / 2) so that the navigator's distance and DGPS gate work on it."""

    def __init__(self, track_m: float):
        self.track_m = track_m
        self.last: tuple[int, float, float] | None = None
        self.left = self.right = 0.0

    def __call__(self, msg, t_ns: int):
        from schemas import Odometry

        if hasattr(msg, "left_travel"):  # vinenav_msgs/WheelOdometry: every field, the travel counted
            return Odometry(stamp_ns=t_ns, seq=int(msg.seq), frame_id=msg.header.frame_id, valid=bool(msg.valid),
                            linear_mps=float(msg.linear), angular_radps=float(msg.angular), x_m=float(msg.x),
                            y_m=float(msg.y), yaw_rad=float(msg.yaw), left_wheel_mps=float(msg.left_wheel),
                            right_wheel_mps=float(msg.right_wheel), left_travel_m=float(msg.left_travel),
                            right_travel_m=float(msg.right_travel))
        v, w = float(msg.twist.twist.linear.x), float(msg.twist.twist.angular.z)
        if self.last is not None and t_ns > self.last[0]:
            dt = (t_ns - self.last[0]) / 1e9
            v0, w0 = self.last[1], self.last[2]
            self.left += dt * ((v + v0) / 2 - (w + w0) / 2 * self.track_m / 2)
            self.right += dt * ((v + v0) / 2 + (w + w0) / 2 * self.track_m / 2)
        self.last = (t_ns, v, w)
        q = msg.pose.pose.orientation
        yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        half = w * self.track_m / 2
        return Odometry(stamp_ns=t_ns, frame_id="odom", linear_mps=v, angular_radps=w,
                        x_m=float(msg.pose.pose.position.x), y_m=float(msg.pose.pose.position.y), yaw_rad=yaw,
                        left_wheel_mps=v - half, right_wheel_mps=v + half, left_travel_m=self.left,
                        right_travel_m=self.right)


def path_of(msg, t_ns: int):
    """``vinenav_msgs/DetectedPath`` -> ``DetectedPath``: every field."""
    from schemas import DetectedPath

    def floats(a) -> list[float]:
        return [float(v) for v in a]

    return DetectedPath(stamp_ns=t_ns, seq=int(msg.seq), frame_id=msg.header.frame_id, valid=bool(msg.valid),
                        camera=msg.camera,
                        ref_stamp_ns=int(msg.ref_stamp_ns), u_px=floats(msg.u_px), v_px=floats(msg.v_px),
                        score=floats(msg.score), bev_x_m=floats(msg.bev_x_m), bev_y_m=floats(msg.bev_y_m),
                        heading_rad=float(msg.heading_rad), offset_m=float(msg.offset_m),
                        confidence=float(msg.confidence), found=bool(msg.found),
                        curvature_1pm=float(msg.curvature_1pm), near_fraction=float(msg.near_fraction),
                        structure_fraction=_opt(msg.structure_fraction), p_right=_opt(msg.p_right),
                        floor=float(msg.floor), slow_below=float(msg.slow_below),
                        reason=str(getattr(msg, "reason", "")))


def state_of(msg, t_ns: int):
    """``std_msgs/String`` holding a NavState as JSON (what ``vinenav export`` writes) -> ``NavState``;
    its own stamp where it has one."""
    from schemas import NavState

    st = NavState.model_validate_json(msg.data)
    return st if st.stamp_ns else st.model_copy(update={"stamp_ns": t_ns})


def cmd_of(msg, t_ns: int):
    from schemas import CmdVel

    if hasattr(msg, "ref_stamp_ns"):  # vinenav's own: every field
        return CmdVel(stamp_ns=t_ns, seq=int(msg.seq), frame_id=msg.header.frame_id, linear_mps=float(msg.linear),
                      angular_radps=float(msg.angular), ref_stamp_ns=int(msg.ref_stamp_ns), valid=bool(msg.valid))
    tw = msg.twist if hasattr(msg, "twist") else msg
    return CmdVel(stamp_ns=t_ns, linear_mps=float(tw.linear.x), angular_radps=float(tw.angular.z))


# ---------------------------------------------------------------------------- the import


class _Out:
    """Messages written in stamp order through a one-second reorder window (a bag is in receive
    order; a colour frame waits for its depth). A ``vinenav_msgs/MessageMeta`` amends the message
    of its key and stamp with the fields its standard type left out, whichever came first."""

    def __init__(self, writer, report: Report, window_ns: int = 1_000_000_000):
        self.w, self.report, self.window_ns = writer, report, window_ns
        self._heap: list = []
        self._n = 0
        self.newest = 0
        self.amends: dict[tuple[str, int], dict] = {}

    def put(self, key: str, msg) -> None:
        self._n += 1
        heapq.heappush(self._heap, (msg.stamp_ns, self._n, key, msg))
        self.newest = max(self.newest, msg.stamp_ns)
        self.drain(self.newest - self.window_ns)

    def amend(self, meta, t_ns: int) -> None:
        import json

        self.amends[(meta.key, t_ns)] = {"seq": int(meta.seq), "valid": bool(meta.valid), **json.loads(meta.extra or "{}")}

    def drain(self, before_ns: int | None = None) -> None:
        from schemas import encode

        while self._heap and (before_ns is None or self._heap[0][0] < before_ns):
            t, _, key, msg = heapq.heappop(self._heap)
            fields = self.amends.pop((key, t), None)
            if fields:
                try:
                    msg = type(msg).model_validate({**dict(msg), **fields})
                except ValueError as e:  # a meta that does not fit its message: the message as it was
                    self.report.skipped[(META_TOPIC, f"does not fit {key}: {e}".splitlines()[0])] += 1
            self.w.write(key, encode(msg), t, t)
            self.report.converted[key] += 1


WAIT_FOR_INFO = 30  # colour frames of a camera held until its CameraInfo comes (2 s at 15 Hz)


class _Cameras:
    """Colour frames paired with the nearest depth frame of the same camera, and intrinsics."""

    def __init__(self, out: _Out, report: Report, tol_ns: int):
        self.out, self.report, self.tol_ns = out, report, tol_ns
        self.depth: dict[str, list[tuple[int, np.ndarray]]] = defaultdict(list)
        self.pending: dict[str, list[tuple[int, np.ndarray]]] = defaultdict(list)
        self.info: dict[str, dict[tuple[int, int], object]] = defaultdict(dict)
        self.depth_used: set[tuple[str, int]] = set()
        self.depth_seen = 0
        self.waiting: dict[str, list[tuple[int, np.ndarray, str]]] = defaultdict(list)  # frames before their CameraInfo

    def on_info(self, cam: str, msg) -> None:
        intr = intrinsics_of(msg)
        self.info[cam][(intr.width, intr.height)] = intr
        held, self.waiting[cam] = self.waiting[cam], []
        for t, rgb, topic in held:  # a driver publishes a frame and its CameraInfo together, in either order
            self.on_color(cam, t, rgb, topic)

    def on_depth(self, cam: str, t: int, mm: np.ndarray) -> None:
        self.depth_seen += 1
        ring = self.depth[cam]
        ring.append((t, mm))
        del ring[:-60]
        self.settle(cam, t)

    def on_color(self, cam: str, t: int, rgb: np.ndarray, topic: str) -> None:
        if (rgb.shape[1], rgb.shape[0]) not in self.info[cam]:
            self.waiting[cam].append((t, rgb, topic))
            for t0, old, tp in self.waiting[cam][:-WAIT_FOR_INFO]:  # never an intrinsics: skipped, counted
                self.report.skipped[(tp, f"no CameraInfo of {old.shape[1]}x{old.shape[0]} for camera {cam}")] += 1
            del self.waiting[cam][:-WAIT_FOR_INFO]
            return
        self.pending[cam].append((t, rgb))
        self.settle(cam, self.depth[cam][-1][0] if self.depth[cam] else None)

    def settle(self, cam: str, newest_depth: int | None, force: bool = False) -> None:
        keep = []
        for t, rgb in self.pending[cam]:
            if force or (newest_depth is not None and newest_depth >= t + self.tol_ns) or self.out.newest > t + 2 * self.tol_ns + 500_000_000:
                self._emit(cam, t, rgb)
            else:
                keep.append((t, rgb))
        self.pending[cam] = keep

    def _emit(self, cam: str, t: int, rgb: np.ndarray) -> None:
        from schemas import RGBD, RGBD_TOPIC, Image

        h, w = rgb.shape[:2]
        best = min(self.depth[cam], key=lambda d: abs(d[0] - t), default=None)
        mm = None
        if best is not None and abs(best[0] - t) <= self.tol_ns and best[1].shape == (h, w):
            mm = best[1]
            self.depth_used.add((cam, best[0]))
        else:
            self.report.unpaired_color += 1
            mm = np.zeros((h, w), np.uint16)
        msg = RGBD(stamp_ns=t, frame_id=f"{cam}_optical", camera=cam, rgb=Image.from_array(rgb, "rgb8"),
                   depth=Image.from_array(mm, "16UC1"), intrinsics=self.info[cam][(w, h)])
        self.out.put(RGBD_TOPIC.key(cam=cam), msg)

    def finish(self) -> None:
        for cam, held in self.waiting.items():
            for _, rgb, topic in held:
                self.report.skipped[(topic, f"no CameraInfo of {rgb.shape[1]}x{rgb.shape[0]} for camera {cam}")] += 1
        for cam in list(self.pending):
            self.settle(cam, None, force=True)
        self.report.unpaired_depth = max(0, self.depth_seen - len(self.depth_used))


@functools.lru_cache(maxsize=None)
def _layout_store(name: str):
    """The ROS 2 store with the NovAtel types of layout ``name``, made once (not per message)."""
    return typestore(layout=name)


class _Decoder:
    """A bag's messages deserialized by its reader; a NovAtel message of a bag without its
    definitions that the shipped definition does not fit (rosbags checks that a message is read
    to its end) is read with the layouts of the driver's other releases, the first that fits,
    and then always with that one."""

    def __init__(self, reader, report: Report):
        self.reader, self.report = reader, report
        self.chosen: dict[str, tuple[str, object]] = {}
        self.without = {c.msgtype for c in reader.connections if getattr(reader, "is2", False)
                        and c.msgtype.startswith("novatel_oem7_msgs/") and not c.msgdef.data}

    def __call__(self, raw: bytes, msgtype: str):
        if msgtype in self.chosen:
            name, store = self.chosen[msgtype]
            self.report.layouts[(msgtype, name)] += 1
            return store.deserialize_cdr(raw, msgtype)
        try:
            return self.reader.deserialize(raw, msgtype)
        except Exception:
            if msgtype not in self.without:
                raise
            for name in NOVATEL_LAYOUTS:
                store = _layout_store(name)
                try:
                    msg = store.deserialize_cdr(raw, msgtype)
                except Exception:  # noqa: BLE001, S112 - not this layout: the next
                    continue
                self.chosen[msgtype] = (name, store)
                self.report.layouts[(msgtype, name)] += 1
                return msg
            raise


def _open(paths: list[str]):
    from rosbags.highlevel import AnyReader

    from vinenav.recording.salvage import NotCut, open_cut

    missing = [p for p in paths if not Path(p).exists()]
    if missing:
        raise ImportError_(f"{missing[0]}: no such bag")
    try:
        reader = AnyReader([Path(p) for p in paths], default_typestore=typestore())
        reader.open()
    except Exception as e:  # noqa: BLE001 - rosbags raises its own errors for files that are not bags
        try:  # a bag cut short has lost its index: read from its start
            return open_cut(paths, typestore())
        except NotCut as why:
            log.debug("not read as a cut bag: %s", why)
        raise ImportError_(f"{', '.join(paths)}: cannot be read as a ROS bag ({type(e).__name__}: {e})") from None
    return reader


def routes_of(reader, maps: dict[str, Route]) -> dict[str, tuple[str, int, Route | None, str]]:
    """Per topic: (type, message count, its route or None, why not)."""
    out = {}
    for conn in reader.connections:
        if conn.topic in out:
            continue
        count = sum(c.msgcount for c in reader.connections if c.topic == conn.topic)
        route, why = maps.get(conn.topic), ""
        if route is None:
            first = None
            if conn.msgtype == "sensor_msgs/msg/Image":
                try:
                    _, _, raw = next(reader.messages(connections=[conn]))
                    first = reader.deserialize(raw, conn.msgtype)
                except Exception:  # noqa: BLE001 - an empty or unreadable topic: judged by its name
                    first = None
            route = default_route(conn.topic, conn.msgtype, first)
            why = "" if route else f"no kind for {conn.msgtype} (--map {conn.topic}=KIND to convert it)"
        elif route.kind == "skip":
            route, why = None, "skipped by --map"
        out[conn.topic] = (conn.msgtype, count, route, why)
    full = {route.kind: topic for topic, (msgtype, _, route, _) in sorted(out.items())
            if route is not None and FULL_TYPES.get(msgtype) == route.kind}
    for topic, (msgtype, count, route, _) in out.items():
        if route is not None and route.kind in full and msgtype not in FULL_TYPES and topic not in maps:
            out[topic] = (msgtype, count, None, f"the same {route.kind} as {full[route.kind]}, which carries every field")
    _one_per_camera(out, maps)
    _one_position_source(out, maps)
    return out


#: the levels of a camera driver's topic below its camera's namespace (realsense-ros and others)
CAMERA_LEVELS = ("color", "depth", "aligned_depth_to_color", "aligned_depth_to_infra1", "infra1", "infra2", "rgb",
                 "image_raw", "image_rect_raw", "image", "camera_info", "compressed", "compressedDepth")


def camera_namespace(topic: str) -> str:
    """``/camera1/color/image_raw`` -> ``camera1``: the levels before the driver's own."""
    parts = [p for p in topic.split("/") if p]
    for i, p in enumerate(parts):
        if p in CAMERA_LEVELS:
            return "/".join(parts[:i]) or "/"
    return "/".join(parts[:-1]) or "/"


def _skip(out: dict, topic: str, why: str) -> None:
    msgtype, count, _, _ = out[topic]
    out[topic] = (msgtype, count, None, why)


def _one_per_camera(out: dict, maps: dict[str, Route]) -> None:
    """By default, one colour, one depth and one intrinsics topic per camera, and one camera per
    namespace: a compressed copy of a raw colour stream, the unaligned depth beside the aligned
    one, and another stream's CameraInfo beside the colour's are left out (``--list`` says which
    was kept); two cameras' namespaces that both default to one camera are refused, with the
    ``--map`` that tells them apart."""
    images = {t: r for t, (_, _, r, _) in out.items() if r is not None and r.kind in ("color", "depth", "info")
              and t not in maps}
    by_cam: dict[str, set[str]] = defaultdict(set)
    for t, r in images.items():
        by_cam[r.camera].add(camera_namespace(t))
    for cam, spaces in by_cam.items():
        if len(spaces) < 2:
            continue
        names = ["front", "back", "left", "right"]
        for t, r in images.items():
            if r.camera == cam:
                _skip(out, t, f"cameras {', '.join(sorted(spaces))} would all be {cam}: name each, e.g. --map "
                              f"{t}={r.kind}:{names[sorted(spaces).index(camera_namespace(t)) % 4]}")
    for kind, prefer in (("color", lambda t, ty: ty == "sensor_msgs/msg/Image"),
                         ("depth", lambda t, ty: "aligned" in t),
                         ("info", lambda t, ty: "/color/" in f"/{t.strip('/')}/" or "/rgb/" in f"/{t.strip('/')}/")):
        groups: dict[str, list[str]] = defaultdict(list)
        for t, (ty, _, r, _) in out.items():
            if r is not None and r.kind == kind and t not in maps:
                groups[r.camera].append(t)
        for cam, topics in groups.items():
            if len(topics) < 2:
                continue
            best = sorted(topics, key=lambda t: (not prefer(t, out[t][0]), "compressed" in t, len(t), t))[0]
            for t in topics:
                if t != best:
                    _skip(out, t, f"camera {cam}'s {kind} comes from {best}")


#: which of several position topics becomes ``gps/dgps``, in this order: vinenav's own, a
#: NavSatFix (the cheap receiver's), NovAtel's BESTPOS
DGPS_ORDER = ("vinenav_msgs/msg/GnssFix", "sensor_msgs/msg/NavSatFix", "novatel_oem7_msgs/msg/BESTPOS")


def _one_position_source(out: dict, maps: dict[str, Route]) -> None:
    """One topic becomes ``gps/dgps`` (``DGPS_ORDER``), never two interleaved; a BESTPOS beside
    an INSPVA(X) is the RTK receiver's own solution: its position type goes to ``gps/rtk``."""
    rtk = any(r is not None and r.kind == "rtk" for _, _, r, _ in out.values())
    dgps = sorted((t for t, (ty, _, r, _) in out.items() if r is not None and r.kind == "dgps" and t not in maps),
                  key=lambda t: (DGPS_ORDER.index(out[t][0]) if out[t][0] in DGPS_ORDER else 9, t))
    named = any(r is not None and r.kind in ("dgps", "bestpos") for t, (_, _, r, _) in out.items() if t in maps)
    keep = None if named else (dgps[0] if dgps else None)  # --map named the source: every other one left out
    for t in dgps:
        ty, count, _, _ = out[t]
        if rtk and ty == "novatel_oem7_msgs/msg/BESTPOS":  # the RTK receiver's own solution, for gps/rtk
            out[t] = (ty, count, Route("bestpos" if t == keep else "solution"), "")
        elif t != keep:
            _skip(out, t, f"a second position source: gps/dgps comes from {keep or 'the --map'} (--map {t}=dgps "
                          "and --map OTHER=skip to choose)")


def _target(route: Route | None) -> str:
    from schemas import CMD_VEL, DGPS, NAV_STATE, ODOM, PATH, RGBD_TOPIC, RTK

    if route is None:
        return "-"
    cam = RGBD_TOPIC.key(cam=route.camera)
    return {"color": f"{cam} (colour)", "depth": f"{cam} (depth)", "info": f"{cam} (intrinsics)",
            "dgps": DGPS.key(), "rtk": RTK.key(), "solution": f"{RTK.key()} (its position type)",
            "bestpos": f"{DGPS.key()}, and {RTK.key()}'s position type", "odom": ODOM.key(),
            "cmd": CMD_VEL.key(),
            "path": PATH.key(cam=route.camera), "state": NAV_STATE.key(),
            "meta": "the fields of the frames and fixes it names"}[route.kind]


def list_bags(paths: list[str], maps: dict[str, Route]) -> str:
    reader = _open(paths)
    try:
        rows = routes_of(reader, maps)
        dur = (reader.end_time - reader.start_time) / 1e9 if reader.message_count else 0.0
        cut = getattr(reader, "cut", "")
    finally:
        reader.close()
    w = max([len(t) for t in rows] + [5])
    lines = [f"{', '.join(paths)}: {len(rows)} topics, {sum(r[1] for r in rows.values())} messages, {dur:.1f} s"
             + (f" ({cut})" if cut else ""),
             f"{'topic':<{w}}  {'type':<36} {'count':>7}  becomes"]
    for topic, (msgtype, count, route, why) in sorted(rows.items()):
        lines.append(f"{topic:<{w}}  {msgtype:<36} {count:>7}  {_target(route) if route else 'skipped: ' + why}")
    return "\n".join(lines)


class Solutions:
    """The RTK receiver's BESTPOS position types (its solution: ``NARROW_INT`` ...), newest first
    within ``SOLUTION_S``, for an INSPVA, which carries none."""

    def __init__(self):
        self.last: tuple[int, str] | None = None

    def put(self, msg, t_ns: int) -> None:
        self.last = (t_ns, POS_TYPES.get(int(msg.pos_type.type), f"POS_TYPE_{int(msg.pos_type.type)}"))

    def attach(self, fix):
        if not fix.pos_type and self.last is not None and abs(fix.stamp_ns - self.last[0]) <= SOLUTION_S * 1e9:
            return fix.model_copy(update={"pos_type": self.last[1]})
        return fix


SOLUTION_S = 1.0  # a BESTPOS this close to an INSPVA gives it its position type (BESTPOS at 1-20 Hz)


def _convert(kind: str, route: Route, msg, t: int, cams: _Cameras, out: _Out, odom: OdomIntegrator, topic: str,
             solutions: Solutions | None = None) -> None:
    from schemas import CMD_VEL, DGPS, NAV_STATE, ODOM, PATH, RTK

    if kind == "color":
        cams.on_color(route.camera, t, color_rgb(msg), topic)
    elif kind == "depth":
        cams.on_depth(route.camera, t, depth_mm(msg))
    elif kind == "info":
        cams.on_info(route.camera, msg)
    elif kind in ("dgps", "bestpos"):
        out.put(DGPS.key(), dgps_of(msg, t))
        if kind == "bestpos" and solutions is not None:
            solutions.put(msg, t)
    elif kind == "rtk":
        fix = rtk_of(msg, t)
        out.put(RTK.key(), fix if solutions is None else solutions.attach(fix))
    elif kind == "solution" and solutions is not None:
        solutions.put(msg, t)
    elif kind == "odom":
        out.put(ODOM.key(), odom(msg, t))
    elif kind == "cmd":
        out.put(CMD_VEL.key(), cmd_of(msg, t))
    elif kind == "path":
        p = path_of(msg, t)
        out.put(PATH.key(cam=p.camera), p)
    elif kind == "state":
        out.put(NAV_STATE.key(), state_of(msg, t))
    elif kind == "meta":
        out.amend(msg, t)


def import_bags(paths: list[str], output: str, maps: dict[str, Route] | None = None, robot: str | None = None,
                pair_tol_s: float = 0.02, progress: bool = True) -> Report:
    """Convert ``paths`` (one recording session) into the vinenav recording ``output``; a
    progress bar on stderr with ``progress``."""
    from tqdm import tqdm

    from vinenav.hardware.robot import load_robot
    from vinenav.recording.mcapio import RecordingWriter

    report = Report()
    reader = _open(paths)
    report.truncated = getattr(reader, "cut", "")
    try:
        rows = routes_of(reader, maps or {})
        clash = sorted(why for _, _, route, why in rows.values() if route is None and why.startswith("cameras "))
        if clash:  # two cameras would be one: nothing is imported rather than one camera's frames mixed or lost
            raise ImportError_(clash[0].split(", e.g. ")[0] + ": " + " ".join(w.split("e.g. ")[1] for w in clash))
        for topic, (_, count, route, why) in rows.items():
            if route is None:
                report.skipped[(topic, why)] += count
        conns = [c for c in reader.connections if rows[c.topic][2] is not None]
        if not conns:  # (an empty list would read every topic)
            kinds = sorted({ty for ty, _, _, _ in rows.values()})
            raise ImportError_(f"{', '.join(map(str, paths))}: " + (
                "no messages" if not reader.message_count else
                f"none of its {len(rows)} topics converts ({', '.join(kinds[:6])}{' ...' if len(kinds) > 6 else ''}); "
                "--list shows what each would become, --map TOPIC=KIND converts one"))
        total = sum(c.msgcount for c in conns)
        writer = RecordingWriter(output, metadata={"made_by": "vinenav import", "source": ", ".join(map(str, paths))})
        out = _Out(writer, report)
        cams = _Cameras(out, report, round(pair_tol_s * 1e9))
        odom, solutions = OdomIntegrator(load_robot(robot).track_m), Solutions()
        done, bar = 0, tqdm(total=total, unit="msg", desc="import", file=sys.stderr, disable=not progress)
        decode = _Decoder(reader, report)
        try:
            it = reader.messages(connections=conns)
            while True:
                try:
                    conn, bag_ns, raw = next(it)
                except StopIteration:
                    break
                except Exception as e:  # noqa: BLE001 - a bag cut short: what was read is kept
                    report.truncated = f"the bag ends early after {done} messages ({type(e).__name__}: {e})"
                    break
                done += 1
                bar.update()
                route = rows[conn.topic][2]
                try:
                    msg = decode(raw, conn.msgtype)
                    _convert(route.kind, route, msg, stamp_ns(msg, bag_ns, report), cams, out, odom, conn.topic,
                             solutions)
                except Exception as e:  # noqa: BLE001 - one bad message is counted and named, the rest converted
                    report.skipped[(conn.topic, f"{type(e).__name__}: {e}")] += 1
            cams.finish()
            out.drain()
            if out.amends:
                report.skipped[(META_TOPIC, "names a message the bag does not hold")] += len(out.amends)
        finally:
            bar.close()
            writer.close()
    finally:
        reader.close()
    return report


def render_report(report: Report, output: str) -> str:
    lines = [f"wrote {output}: {sum(report.converted.values())} messages"]
    for key, n in sorted(report.converted.items()):
        lines.append(f"  {key:<20} {n:>7}")
    lines.append("time: header stamps" + (f"; {report.bag_time} messages without one took the bag's receive time"
                                          if report.bag_time else " throughout"))
    if report.unpaired_color or report.unpaired_depth:
        lines.append(f"colour frames without a depth frame within the pairing tolerance: {report.unpaired_color}; "
                     f"depth frames not used: {report.unpaired_depth}")
    for (topic, why), n in sorted(report.skipped.items()):
        lines.append(f"skipped {n} of {topic}: {why}")
    for (msgtype, layout), n in sorted(report.layouts.items()):
        lines.append(f"{n} {msgtype} read with {layout}: the bag carries no definition and the shipped one did not fit")
    if report.truncated:
        lines.append(report.truncated)
    return "\n".join(lines)


def arguments_import(s: argparse.ArgumentParser) -> None:
    s.add_argument("bags", nargs="+", metavar="BAG", help="ROS 1 .bag files or rosbag2 folders/files (one session)")
    s.add_argument("-o", "--output", help="the vinenav recording to write (RUN.mcap)")
    s.add_argument("--list", action="store_true", help="show the topics, types, counts and what each would become")
    s.add_argument("--map", action="append", metavar="TOPIC=KIND[:CAMERA]",
                   help=f"what a topic becomes ({', '.join(KINDS)}); repeatable")
    s.add_argument("--robot", help="robot description YAML (its track width integrates the wheel travel)")
    s.add_argument("--pair-tol", type=float, default=0.02, metavar="S",
                   help="colour and depth frames at most this far apart in time pair up (default 0.02 s)")


def run_import(args: argparse.Namespace) -> int:
    try:
        maps = parse_maps(args.map)
        if args.list:
            print(list_bags(args.bags, maps))
            return 0
        if not args.output:
            args.parser.error("-o RUN.mcap is needed (or --list)")
        print(f"vinenav import: {', '.join(args.bags)} -> {args.output}", flush=True)
        report = import_bags(args.bags, args.output, maps, args.robot, args.pair_tol)
    except ImportError_ as e:
        print(f"vinenav import: {e}", file=sys.stderr)
        return 2
    print(render_report(report, args.output))
    return 0
