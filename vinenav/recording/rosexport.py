"""``vinenav export RUN.mcap --rosbag2 -o OUT/`` (``--storage mcap|sqlite3``) and ``--rosbag1
-o OUT.bag``: a vinenav recording as a ROS bag of standard message types, written by the
``rosbags`` library, which ``ros2 bag play``, ``rosbag play`` and RViz take as they are.

| vinenav | ROS topic | ROS type |
|---|---|---|
| ``cams/<cam>/rgbd`` | ``/<cam>/color/image_raw``, ``/<cam>/aligned_depth_to_color/image_raw``, ``/<cam>/color/camera_info`` | ``sensor_msgs/Image`` (rgb8; 16UC1 mm), ``CameraInfo`` |
| ``gps/rtk`` | ``/novatel/oem7/inspvax`` | ``novatel_oem7_msgs/INSPVAX`` |
| ``gps/dgps`` | ``/gps/fix``; ``/vinenav/gps/dgps`` | ``sensor_msgs/NavSatFix``; ``vinenav_msgs/GnssFix`` (every field) |
| ``odom`` | ``/odom``; ``/vinenav/odom`` | ``nav_msgs/Odometry``; ``vinenav_msgs/WheelOdometry`` (every field) |
| ``cmd_vel`` | ``/cmd_vel``; ``/vinenav/cmd_vel`` | ``geometry_msgs/Twist`` (stamped by the bag's time); ``vinenav_msgs/VelocityCommand`` (every field) |
| ``path/<cam>`` | ``/<cam>/path``; ``/vinenav/<cam>/path`` | ``nav_msgs/Path`` in ``base_link``; ``vinenav_msgs/DetectedPath`` (every field) |
| ``nav/state`` | ``/nav/state`` | ``std_msgs/String``: the NavState as JSON (read back as it) |
| (what those leave out) | ``/vinenav/meta`` | ``vinenav_msgs/MessageMeta``: a frame's and an RTK fix's ``seq``, validity, exposure and depth scale |
| (the robot description) | ``/tf_static`` | ``tf2_msgs/TFMessage``: ``base_link`` -> ``<cam>_optical`` |

The names are the RealSense and NovAtel drivers' defaults, so ``vinenav import`` reads the bag back
with no ``--map``: images bit for bit, stamps to the nanosecond, numbers exactly (the RTK fix's
standard deviations are float32 in INSPVAX: read back as the shortest decimal of that float32, so
0.01 comes back as 0.01). NavSatFix has no room for the DGPS fix's GGA quality, satellites, HDOP,
speed and course, nor nav_msgs/Odometry for the wheels' travel, nor nav_msgs/Path for what the
network said of the path (heading, offset, confidence, heatmap peaks): those three go out twice, as the
standard type for ROS tools and as vinenav's own (``vinenav/data/ros/vinenav_msgs/``, its
definition carried in the bag, so any ROS reader decodes it), which the import prefers.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from schemas import RGBD_TOPIC, RTK
from vinenav.recording.rosimport import INS_STATUS, META_TOPIC, POS_TYPES, typestore

FORMATS = ("ros1", "sqlite3", "mcap")


@dataclass
class ExportReport:
    written: Counter = field(default_factory=Counter)  # ROS topic -> messages
    left_out: Counter = field(default_factory=Counter)  # vinenav key -> messages with no ROS type here


class _Bag:
    """One output bag: its type store, writer and connections."""

    def __init__(self, out: Path, fmt: str):
        if fmt not in FORMATS:
            raise ValueError(f"bag format {fmt!r}: one of {', '.join(FORMATS)}")
        self.ros1 = fmt == "ros1"
        self.ts = typestore(self.ros1)
        if self.ros1:
            from rosbags.rosbag1 import Writer

            self.w = Writer(out)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            self.w = Writer(out, version=8, storage_plugin=StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3)
        self.conns: dict[str, object] = {}
        self.report = ExportReport()

    def __getattr__(self, name: str):  # message classes by their short name: self.Image, ...
        for pkg in ("sensor_msgs", "std_msgs", "geometry_msgs", "nav_msgs", "tf2_msgs", "novatel_oem7_msgs",
                    "vinenav_msgs"):
            cls = self.ts.types.get(f"{pkg}/msg/{name}")
            if cls is not None:
                return cls
        raise AttributeError(name)

    def header(self, t: int, frame_id: str):
        stamp = self.ts.types["builtin_interfaces/msg/Time"](sec=t // 1_000_000_000, nanosec=t % 1_000_000_000)
        return self.Header(seq=0, stamp=stamp, frame_id=frame_id) if self.ros1 else self.Header(stamp=stamp, frame_id=frame_id)

    def put(self, topic: str, msg, t: int) -> None:
        msgtype = msg.__msgtype__
        conn = self.conns.get(topic)
        if conn is None:
            conn = self.conns[topic] = self.w.add_connection(topic, msgtype, typestore=self.ts)
        data = self.ts.serialize_ros1(msg, msgtype) if self.ros1 else self.ts.serialize_cdr(msg, msgtype)
        self.w.write(conn, t, data)
        self.report.written[topic] += 1


def _image(b: _Bag, t: int, frame: str, arr: np.ndarray, encoding: str):
    arr = np.ascontiguousarray(arr)
    step = arr.shape[1] * (arr.shape[2] if arr.ndim == 3 else 1) * arr.dtype.itemsize
    return b.Image(header=b.header(t, frame), height=arr.shape[0], width=arr.shape[1], encoding=encoding,
                   is_bigendian=0, step=step, data=np.frombuffer(arr.astype(arr.dtype.newbyteorder("<")).tobytes(), np.uint8))


def _camera_info(b: _Bag, t: int, frame: str, intr):
    k = np.array([intr.fx, 0, intr.cx, 0, intr.fy, intr.cy, 0, 0, 1], float)
    p = np.array([intr.fx, 0, intr.cx, 0, 0, intr.fy, intr.cy, 0, 0, 0, 1, 0], float)
    arrays = {"d": np.array(intr.distortion, float), "k": k, "r": np.eye(3).ravel(), "p": p}
    roi = b.RegionOfInterest(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return b.CameraInfo(header=b.header(t, frame), height=intr.height, width=intr.width,
                        distortion_model=intr.distortion_model, binning_x=0, binning_y=0, roi=roi,
                        **{(n.upper() if b.ros1 else n): v for n, v in arrays.items()})


def _rgbd(b: _Bag, m) -> None:
    cam, t = m.camera, m.stamp_ns
    frame = m.frame_id or f"{cam}_optical"
    b.put(f"/{cam}/color/camera_info", _camera_info(b, t, frame, m.intrinsics), t)
    b.put(f"/{cam}/color/image_raw", _image(b, t, frame, m.rgb.array(), "rgb8"), t)
    if m.depth.width and m.depth.height:
        b.put(f"/{cam}/aligned_depth_to_color/image_raw", _image(b, t, frame, m.depth.array(), "16UC1"), t)
    _meta(b, RGBD_TOPIC.key(cam=cam), m, {"exposure_us": m.exposure_us, "depth_scale_m": m.depth_scale_m})


def _meta(b: _Bag, key: str, m, extra: dict) -> None:
    """``vinenav_msgs/MessageMeta``: what the standard type of ``m`` leaves out of it."""
    b.put(META_TOPIC, b.MessageMeta(header=b.header(m.stamp_ns, m.frame_id), key=key, seq=m.seq, valid=m.valid,
                                    extra=json.dumps(extra, sort_keys=True)), m.stamp_ns)


STATUS_NUMBER = {v: k for k, v in INS_STATUS.items()}


POS_NUMBER = {v: k for k, v in POS_TYPES.items()}


def _rtk(b: _Bag, m) -> None:
    """``gps/rtk`` as NovAtel's ``INSPVAX``: the INS pose with its position type and standard
    deviations (float32 on the wire, read back as the shortest decimal that gives the same float32)."""
    ms = round(m.gps_seconds * 1000)
    nov = b.Oem7Header(message_name="INSPVAX", message_id=1465, message_type=0, sequence_number=m.seq, time_status=180,
                       gps_week_number=m.gps_week, gps_week_milliseconds=ms)
    st = STATUS_NUMBER.get(m.ins_status, 3 if m.valid else 0)
    f32 = np.float32
    b.put("/novatel/oem7/inspvax", b.INSPVAX(
        header=b.header(m.stamp_ns, m.frame_id or "gps"), nov_header=nov, ins_status=b.InertialSolutionStatus(status=st),
        pos_type=b.PositionOrVelocityType(type=POS_NUMBER.get(m.pos_type, 0)), latitude=m.lat_deg, longitude=m.lon_deg,
        height=m.height_m, undulation=f32(0), north_velocity=m.north_mps, east_velocity=m.east_mps, up_velocity=m.up_mps,
        roll=m.roll_deg, pitch=m.pitch_deg, azimuth=m.azimuth_deg, latitude_stdev=f32(m.lat_std_m),
        longitude_stdev=f32(m.lon_std_m), height_stdev=f32(m.height_std_m), north_velocity_stdev=f32(0),
        east_velocity_stdev=f32(0), up_velocity_stdev=f32(0), roll_stdev=f32(m.roll_std_deg),
        pitch_stdev=f32(m.pitch_std_deg), azimuth_stdev=f32(m.azimuth_std_deg),
        ext_sol_status=b.INSExtendedSolutionStatus(status=0), time_since_update=0), m.stamp_ns)
    _meta(b, RTK.key(), m, {})


def _dgps(b: _Bag, m) -> None:
    status = -1 if not m.valid or m.quality == 0 else {1: 0, 2: 1}.get(m.quality, 2)
    fix = b.NavSatFix(header=b.header(m.stamp_ns, m.frame_id or "gps"), status=b.NavSatStatus(status=status, service=1),
                      latitude=m.lat_deg, longitude=m.lon_deg, altitude=_nan(m.alt_m),
                      position_covariance=np.zeros(9), position_covariance_type=0)
    b.put("/gps/fix", fix, m.stamp_ns)
    b.put("/vinenav/gps/dgps", b.GnssFix(
        header=b.header(m.stamp_ns, m.frame_id), seq=m.seq, latitude=m.lat_deg, longitude=m.lon_deg,
        altitude=_nan(m.alt_m), quality=m.quality, num_sats=m.num_sats, hdop=m.hdop,
        speed=_nan(m.speed_mps), course=_nan(m.course_deg),
        heading=_nan(m.heading_deg), valid=m.valid), m.stamp_ns)


def _nan(v: float | None) -> float:
    """An optional number as vinenav's own ROS types carry it: NaN for none (``rosimport._opt``)."""
    return math.nan if v is None else v


def _twist(b: _Bag, v: float, w: float):
    return b.Twist(linear=b.Vector3(x=float(v), y=0.0, z=0.0), angular=b.Vector3(x=0.0, y=0.0, z=float(w)))


def _odom(b: _Bag, m) -> None:
    q = b.Quaternion(x=0.0, y=0.0, z=math.sin(m.yaw_rad / 2), w=math.cos(m.yaw_rad / 2))
    pose = b.PoseWithCovariance(pose=b.Pose(position=b.Point(x=m.x_m, y=m.y_m, z=0.0), orientation=q),
                                covariance=np.zeros(36))
    tw = b.TwistWithCovariance(twist=_twist(b, m.linear_mps, m.angular_radps), covariance=np.zeros(36))
    b.put("/odom", b.Odometry(header=b.header(m.stamp_ns, "odom"), child_frame_id="base_link", pose=pose, twist=tw),
          m.stamp_ns)
    b.put("/vinenav/odom", b.WheelOdometry(
        header=b.header(m.stamp_ns, m.frame_id), seq=m.seq, linear=m.linear_mps, angular=m.angular_radps, x=m.x_m,
        y=m.y_m,
        yaw=m.yaw_rad, left_wheel=m.left_wheel_mps, right_wheel=m.right_wheel_mps, left_travel=m.left_travel_m,
        right_travel=m.right_travel_m, valid=m.valid), m.stamp_ns)


def _path(b: _Bag, m) -> None:
    poses = [b.PoseStamped(header=b.header(m.stamp_ns, "base_link"),
                           pose=b.Pose(position=b.Point(x=float(x), y=float(y), z=0.0),
                                       orientation=b.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)))
             for x, y in zip(m.bev_x_m, m.bev_y_m)]
    b.put(f"/{m.camera}/path", b.Path(header=b.header(m.stamp_ns, "base_link"), poses=poses), m.stamp_ns)
    f64 = np.float64
    b.put(f"/vinenav/{m.camera}/path", b.DetectedPath(
        header=b.header(m.stamp_ns, m.frame_id), seq=m.seq, camera=m.camera, ref_stamp_ns=m.ref_stamp_ns,
        u_px=np.array(m.u_px, f64), v_px=np.array(m.v_px, f64), score=np.array(m.score, f64),
        bev_x_m=np.array(m.bev_x_m, f64), bev_y_m=np.array(m.bev_y_m, f64), heading_rad=m.heading_rad,
        offset_m=m.offset_m, confidence=m.confidence, found=m.found, curvature_1pm=m.curvature_1pm,
        near_fraction=m.near_fraction, structure_fraction=_nan(m.structure_fraction),
        p_right=_nan(m.p_right), floor=m.floor, slow_below=m.slow_below, valid=m.valid, reason=m.reason),
        m.stamp_ns)


def _mounts(b: _Bag, robot, t: int) -> None:
    """``/tf_static``: ``base_link`` -> ``<cam>_optical`` of every camera of the robot description."""
    from scipy.spatial.transform import Rotation

    tfs = []
    for cam, mount in robot.cameras.items():
        x, y, z, w = (float(v) for v in Rotation.from_matrix(mount.rotation()).as_quat())
        p = mount.position
        tfs.append(b.TransformStamped(header=b.header(t, "base_link"), child_frame_id=f"{cam}_optical",
                                      transform=b.Transform(translation=b.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                                                            rotation=b.Quaternion(x=x, y=y, z=z, w=w))))
    b.put("/tf_static", b.TFMessage(transforms=tfs), t)


def _nav_state(b: _Bag, m) -> None:
    b.put("/nav/state", b.String(data=m.model_dump_json()), m.stamp_ns)


def export_bag(recording: str, output: str, fmt: str, robot: str | None = None, progress: bool = True) -> ExportReport:
    """``recording`` (a vinenav MCAP) as the ROS bag ``output`` of ``fmt`` (ros1, sqlite3, mcap);
    a progress bar on stderr with ``progress``."""
    import sys

    from tqdm import tqdm

    from schemas import (
        RGBD,
        CmdVel,
        DetectedPath,
        GnssFix,
        NavState,
        Odometry,
        RtkFix,
        UnknownTopic,
        decode,
        lookup,
    )
    from schemas.codec import DecodeError
    from vinenav.hardware.robot import load_robot
    from vinenav.recording.mcapio import read_messages, recording_info

    out = Path(output)
    if out.exists():
        raise FileExistsError(f"{out}: exists (a bag is not overwritten)")
    by_model = {RGBD: _rgbd, RtkFix: _rtk, GnssFix: _dgps, Odometry: _odom, DetectedPath: _path, NavState: _nav_state,
                CmdVel: _cmd}
    total = recording_info(recording).count
    b = _Bag(out, fmt)
    first = True
    with b.w, tqdm(total=total, unit="msg", desc="export", file=sys.stderr, disable=not progress) as bar:
        for m in read_messages(recording):
            bar.update()
            if first:  # stamped as the recording's own first message, so the bag spans what was recorded
                try:
                    t0 = decode(m.key, m.payload).stamp_ns
                except (UnknownTopic, DecodeError):
                    t0 = m.log_time_ns
                _mounts(b, load_robot(robot), t0)
                first = False
            try:
                fn = by_model.get(lookup(m.key).model)
            except UnknownTopic:
                fn = None
            if fn is None:
                b.report.left_out[m.key] += 1
                continue
            try:
                fn(b, decode(m.key, m.payload))
            except DecodeError:
                b.report.left_out[m.key + " (malformed)"] += 1
    return b.report


def _cmd(b: _Bag, m) -> None:
    b.put("/cmd_vel", _twist(b, m.linear_mps, m.angular_radps), m.stamp_ns)
    b.put("/vinenav/cmd_vel", b.VelocityCommand(header=b.header(m.stamp_ns, m.frame_id), seq=m.seq,
                                                linear=m.linear_mps, angular=m.angular_radps,
                                                ref_stamp_ns=m.ref_stamp_ns, valid=m.valid), m.stamp_ns)
