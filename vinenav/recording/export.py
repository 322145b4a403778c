"""``vinenav export RUN.mcap --foxglove -o VIEW.mcap``: a recording in Foxglove's schemas.

vinenav records its own msgpack messages; Foxglove shows its own schemas. The export rewrites a
recording with the Foxglove SDK (``foxglove-sdk``), keeping every message's stamp as log time:

- ``cams/<cam>/rgbd`` -> ``/cams/<cam>/rgb`` and ``/cams/<cam>/depth`` (RawImage rgb8 / 16UC1),
  ``/cams/<cam>/calibration`` (CameraCalibration), and with the path found in that frame
  ``/cams/<cam>/path`` (ImageAnnotations: the per-row peaks, a line through the confident ones);
  ``--jpeg`` writes the colour as CompressedImage instead (a fraction of the size).
- ``gps/rtk``, ``gps/dgps`` -> LocationFix (the Map panel), heading clockwise from north.
- ``gps/rtk`` -> FrameTransform ``map`` -> ``base_link`` (the INS lever arm taken off with the
  fix's attitude; ``map`` is the field map's ENU frame, or the first fix's) and the cameras'
  static transforms ``base_link`` -> ``<cam>`` from the robot description: the 3D panel.
- ``path/<cam>`` -> ``/path/<cam>/bev`` SceneUpdate (the BEV polyline in base_link).
- ``sim/truth`` -> ``/sim/truth`` PoseInFrame in ``map``; ``odom`` -> ``/odom`` PoseInFrame in
  ``odom``; ``nav/state`` -> ``/nav/state`` Log (state, lane, reason).
- the field map (``--field``, or ``vineyard/field.geojson`` beside the recording) -> ``/field``
  GeoJson, once.
- every other topic: JSON (its fields as recorded), plotted as they are.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np


class ExportError(ValueError):
    pass


def _quat_from_matrix(R: np.ndarray):
    from foxglove.messages import Quaternion

    # Shepperd's method, robust for every rotation
    m = R
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        w, x, y, z = 0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        w, x, y, z = (m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        w, x, y, z = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        w, x, y, z = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s
    return Quaternion(x=float(x), y=float(y), z=float(z), w=float(w))


def _yaw_quat(yaw: float):
    from foxglove.messages import Quaternion

    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def jpeg(rgb: np.ndarray, quality: int = 85, width: int | None = None) -> tuple[bytes, float]:
    """An RGB image as JPEG (at most ``width`` pixels wide: scaled down by area); (bytes, the scale).
    The export's, the live view's and the help request's frames are made here."""
    import cv2

    arr, scale = np.ascontiguousarray(rgb), 1.0
    if width and arr.shape[1] > width:
        scale = width / arr.shape[1]
        arr = cv2.resize(arr, (width, round(arr.shape[0] * scale)), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(arr, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    return (buf.tobytes() if ok else b""), scale


def _ts(ns: int):
    from foxglove.messages import Timestamp

    return Timestamp(sec=int(ns // 1_000_000_000), nsec=int(ns % 1_000_000_000))


def _jsonable(msg) -> dict:
    d = msg.model_dump(mode="python")

    def clean(v):
        if isinstance(v, (bytes, bytearray, memoryview)):
            return f"<{len(v)} bytes>"
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        if isinstance(v, float) and not math.isfinite(v):
            return None
        return v.name if hasattr(v, "name") and not isinstance(v, (int, float, str)) else v

    return clean(d)


class _Foxglove:
    """The Foxglove channels of one export and how each vinenav message becomes their messages."""

    def __init__(self, ctx, rob, lever: np.ndarray, enu, jpeg: bool, depth: bool = True, jpeg_width: int | None = None,
                 quality: int = 85):
        import foxglove
        from foxglove import channels as ch
        from foxglove import messages as fm_

        self.fg, self.ch, self.fm_ = foxglove, ch, fm_
        self.ctx, self.rob, self.lever, self.enu, self.jpeg = ctx, rob, lever, enu, jpeg
        # a live view over a field link: colour only, smaller and more compressed (vinenav live)
        self.depth, self.jpeg_width, self.quality = depth, jpeg_width, quality
        self.counts: dict[str, int] = {}
        self.bytes: dict[str, int] = {}  # JPEG bytes per image topic
        self.chans: dict[str, object] = {}
        self.paths_by_frame: dict[tuple[str, int], object] = {}

    def chan(self, topic: str, kind, model=None):
        c = self.chans.get(topic)
        if c is None:
            if kind is self.fg.Channel:  # JSON, with the message's JSON schema (a plain object's without one)
                schema = model.model_json_schema() if model is not None else {"type": "object"}
                c = kind(topic, schema=schema, context=self.ctx)
            else:
                c = kind(topic, context=self.ctx)
            self.chans[topic] = c
        return c

    def log(self, topic: str, kind, msg, t: int, model=None) -> None:
        self.chan(topic, kind, model).log(msg, log_time=int(t))
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def mounts(self, t: int) -> None:
        """The camera mounts as static transforms from base_link."""
        ch, fm_ = self.ch, self.fm_
        for cam, mount in self.rob.cameras.items():
            p = mount.position
            self.log("/tf_static", ch.FrameTransformChannel, fm_.FrameTransform(
                timestamp=_ts(t), parent_frame_id="base_link", child_frame_id=cam,
                translation=fm_.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                rotation=_quat_from_matrix(mount.rotation())), t)

    def rgbd(self, msg, t: int) -> None:
        ch, fm_, log = self.ch, self.fm_, self.log
        cam = msg.camera
        rgb, depth, k = msg.rgb, msg.depth, msg.intrinsics
        scale = 1.0
        if self.jpeg:
            data, scale = jpeg(rgb.array(), self.quality, self.jpeg_width)
            log(f"/cams/{cam}/rgb", ch.CompressedImageChannel, fm_.CompressedImage(
                timestamp=_ts(t), frame_id=cam, data=data, format="jpeg"), t)
            self.bytes[f"/cams/{cam}/rgb"] = self.bytes.get(f"/cams/{cam}/rgb", 0) + len(data)
        else:
            log(f"/cams/{cam}/rgb", ch.RawImageChannel, fm_.RawImage(
                timestamp=_ts(t), frame_id=cam, width=rgb.width, height=rgb.height, encoding=rgb.encoding,
                step=rgb.width * 3, data=bytes(rgb.data)), t)
        if self.depth:
            log(f"/cams/{cam}/depth", ch.RawImageChannel, fm_.RawImage(
                timestamp=_ts(t), frame_id=cam, width=depth.width, height=depth.height, encoding="16UC1",
                step=depth.width * 2, data=bytes(depth.data)), t)
        fx, fy, cx, cy = k.fx * scale, k.fy * scale, k.cx * scale, k.cy * scale
        log(f"/cams/{cam}/calibration", ch.CameraCalibrationChannel, fm_.CameraCalibration(
            timestamp=_ts(t), frame_id=cam, width=round(k.width * scale), height=round(k.height * scale),
            distortion_model="plumb_bob", D=[0.0] * 5, K=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], P=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]), t)
        p = self.paths_by_frame.pop((cam, msg.stamp_ns), None)
        if p is not None:
            _annotate(log, ch, fm_, f"/cams/{cam}/path", p, t, scale)

    def path(self, msg, t: int) -> None:
        ch, fm_ = self.ch, self.fm_
        self.paths_by_frame[(msg.camera, msg.ref_stamp_ns)] = msg
        if len(self.paths_by_frame) > 256:
            self.paths_by_frame.pop(next(iter(self.paths_by_frame)))
        pts = [fm_.Point3(x=float(x), y=float(y), z=0.02) for x, y in zip(msg.bev_x_m, msg.bev_y_m)]
        ents = []
        if msg.found and len(pts) >= 2:
            ents.append(fm_.SceneEntity(
                timestamp=_ts(t), frame_id="base_link", id=f"path_{msg.camera}", lifetime=None,
                lines=[fm_.LinePrimitive(type=fm_.LinePrimitiveLineType.LineStrip, thickness=0.05,
                                         scale_invariant=False, points=pts,
                                         color=fm_.Color(r=0.1, g=0.9, b=0.2, a=min(1.0, 0.3 + msg.confidence)))]))
        deletions = [] if ents else [fm_.SceneEntityDeletion(timestamp=_ts(t), type=fm_.SceneEntityDeletionType.MatchingId,
                                                             id=f"path_{msg.camera}")]
        self.log(f"/path/{msg.camera}/bev", ch.SceneUpdateChannel, fm_.SceneUpdate(deletions=deletions, entities=ents), t)
        self.log(f"/path/{msg.camera}", self.fg.Channel, _jsonable(msg), t, type(msg))

    def fix(self, key: str, msg, rtk: bool, t: int) -> None:
        """A GNSS fix as a LocationFix; the RTK one also as base_link's transform in the map."""
        from vinenav.geometry.frames import base_from_ins, rpy_matrix
        from vinenav.mapping.geo import EnuFrame, heading_to_yaw

        ch, fm_ = self.ch, self.fm_
        if not msg.valid:
            return
        if rtk:
            head = math.radians(msg.azimuth_deg)
            cov = [msg.lon_std_m**2, 0, 0, 0, msg.lat_std_m**2, 0, 0, 0, msg.height_std_m**2]
            fix = fm_.LocationFix(timestamp=_ts(t), frame_id="base_link", latitude=msg.lat_deg,
                                  longitude=msg.lon_deg, altitude=msg.height_m, position_covariance=cov,
                                  position_covariance_type=fm_.LocationFixPositionCovarianceType.DiagonalKnown,
                                  heading=head)
            if self.enu is None:
                self.enu = EnuFrame(msg.lat_deg, msg.lon_deg, msg.height_m)
            R = rpy_matrix(math.radians(msg.roll_deg), math.radians(msg.pitch_deg), heading_to_yaw(msg.azimuth_deg))
            e, nn, u = self.enu.to_enu(msg.lat_deg, msg.lon_deg, msg.height_m)
            b = base_from_ins(np.array([e, nn, u]), R, self.lever)
            self.log("/tf", ch.FrameTransformChannel, fm_.FrameTransform(
                timestamp=_ts(t), parent_frame_id="map", child_frame_id="base_link",
                translation=fm_.Vector3(x=float(b[0]), y=float(b[1]), z=float(b[2])),
                rotation=_quat_from_matrix(R)), t)
        else:
            hdop = max(msg.hdop, 0.5) * 2.0
            fix = fm_.LocationFix(timestamp=_ts(t), frame_id="base_link", latitude=msg.lat_deg,
                                  longitude=msg.lon_deg, altitude=msg.alt_m,
                                  position_covariance=[hdop**2, 0, 0, 0, hdop**2, 0, 0, 0, (2 * hdop) ** 2],
                                  position_covariance_type=fm_.LocationFixPositionCovarianceType.Approximated)
        self.log(f"/{key}", ch.LocationFixChannel, fix, t)

    def other(self, key: str, msg, t: int) -> None:
        """Truth and odometry as poses, lane states as log lines, anything else as JSON."""
        from schemas import NAV_STATE, ODOM, SIM_TRUTH

        ch, fm_, log = self.ch, self.fm_, self.log
        if key == SIM_TRUTH.key():
            log("/sim/truth", ch.PoseInFrameChannel, fm_.PoseInFrame(
                timestamp=_ts(t), frame_id="map", pose=fm_.Pose(
                    position=fm_.Vector3(x=msg.x_m, y=msg.y_m, z=getattr(msg, "z_m", 0.0)),
                    orientation=_yaw_quat(msg.yaw_rad))), t)
        elif key == ODOM.key():
            log("/odom", ch.PoseInFrameChannel, fm_.PoseInFrame(
                timestamp=_ts(t), frame_id="odom", pose=fm_.Pose(
                    position=fm_.Vector3(x=msg.x_m, y=msg.y_m, z=0.0), orientation=_yaw_quat(msg.yaw_rad))), t)
            log("/odom/data", self.fg.Channel, _jsonable(msg), t, type(msg))
        elif key == NAV_STATE.key():
            level = fm_.LogLevel.Warning if msg.state.name == "HELP" else fm_.LogLevel.Info
            log("/nav/state", ch.LogChannel, fm_.Log(
                timestamp=_ts(t), level=level, name="planner",
                message=f"{msg.state.name} {msg.lane_id} [{','.join(msg.active_cameras)}]: {msg.reason}"), t)
        else:
            log(f"/{key}", self.fg.Channel, _jsonable(msg), t, type(msg))


def export_foxglove(src: str | Path, out: str | Path, field_map: str | None = None, robot: str | None = None,
                    jpeg: bool = False, progress: bool = True) -> dict:
    """Rewrite ``src`` as ``out`` in Foxglove schemas; returns message counts per output topic."""
    import foxglove
    from foxglove import channels as ch
    from foxglove import messages as fm_

    from schemas import DGPS, PATH, RGBD_TOPIC, RTK, decode, topic_of
    from schemas.codec import DecodeError
    from vinenav.hardware.robot import load_robot
    from vinenav.mapping.fieldmap import load_field_map
    from vinenav.recording.mcapio import Recording, read_messages

    src, out = Path(src), Path(out)
    if not src.is_file():
        raise ExportError(f"{src}: no such recording")
    if out.resolve() == src.resolve():
        raise ExportError(f"{out}: the export must not overwrite its source")
    field_path = Path(field_map) if field_map else next(
        (p for p in (src.parent / "vineyard" / "field.geojson", src.parent / "field.geojson") if p.is_file()), None)
    fmap = load_field_map(field_path) if field_path else None
    rob = load_robot(robot)
    lever = np.array([rob.ins.x_m, rob.ins.y_m, rob.ins.z_m])
    out.parent.mkdir(parents=True, exist_ok=True)
    ctx = foxglove.Context()
    fox = _Foxglove(ctx, rob, lever, fmap.enu if fmap else None, jpeg)
    rec = Recording(src)
    n = bad = 0
    static_done = False
    with foxglove.open_mcap(str(out), allow_overwrite=True, context=ctx):
        if fmap is not None and field_path is not None:
            fox.log("/field", ch.GeoJsonChannel, fm_.GeoJson(geojson=field_path.read_text()), 0)
        for m in read_messages(src, rec):
            n += 1
            if progress and n % 20000 == 0:
                print(f"  {n} messages", file=sys.stderr, flush=True)
            try:
                msg = decode(m.key, m.payload)
            except (DecodeError, KeyError):
                bad += 1
                continue
            t = m.publish_time_ns or m.log_time_ns
            if not static_done:
                static_done = True
                fox.mounts(t)
            topic = topic_of(m.key)
            if topic is RGBD_TOPIC:
                fox.rgbd(msg, t)
            elif topic is PATH:
                fox.path(msg, t)
            elif m.key in (RTK.key(), DGPS.key()):
                fox.fix(m.key, msg, m.key == RTK.key(), t)
            else:
                fox.other(m.key, msg, t)
    return {"messages_in": n, "undecodable": bad, "complete": rec.complete, "topics": fox.counts}


def _annotate(log, ch, fm_, topic: str, p, t: int, scale: float = 1.0) -> None:
    pts = [fm_.Point2(x=float(u) * scale, y=float(v) * scale) for u, v in zip(p.u_px, p.v_px)]
    cols = [fm_.Color(r=float(1 - s), g=float(s), b=0.0, a=1.0) for s in p.score]
    anns = [fm_.PointsAnnotation(timestamp=_ts(t), type=fm_.PointsAnnotationType.Points, points=pts,
                                 outline_colors=cols, thickness=5.0)]
    good = [q for q, s in zip(pts, p.score) if s >= 0.3]
    if p.found and len(good) >= 2:
        anns.append(fm_.PointsAnnotation(timestamp=_ts(t), type=fm_.PointsAnnotationType.LineStrip, points=good,
                                         outline_color=fm_.Color(r=1.0, g=1.0, b=1.0, a=0.9), thickness=2.0))
    log(topic, ch.ImageAnnotationsChannel, fm_.ImageAnnotations(points=anns), t)


def main(args) -> int:
    from vinenav.mapping.fieldmap import FieldMapError

    if sum((args.foxglove, args.rosbag2, args.rosbag1)) != 1:
        print("vinenav export: say which format: --foxglove, --rosbag2 or --rosbag1", file=sys.stderr)
        return 2
    if not args.foxglove:
        return _export_rosbag(args)
    try:
        res = export_foxglove(args.recording, args.output, args.field, args.robot, args.jpeg)
    except (ExportError, FieldMapError) as e:
        print(f"vinenav export: {e}", file=sys.stderr)
        return 2
    size = Path(args.output).stat().st_size / 1e6
    print(json.dumps(res["topics"], indent=1))
    print(f"wrote {args.output}: {sum(res['topics'].values())} messages on {len(res['topics'])} topics, {size:.1f} MB "
          f"from {res['messages_in']} recorded ({res['undecodable']} undecodable"
          f"{'' if res['complete'] else ', source cut short'}); open it in Foxglove")
    return 0


# ---------------------------------------------------------------------------- the command line


def _export_rosbag(args) -> int:
    from vinenav.recording.rosexport import export_bag

    fmt = "ros1" if args.rosbag1 else args.storage
    try:
        rep = export_bag(args.recording, args.output, fmt, args.robot)
    except (FileExistsError, FileNotFoundError, ValueError) as e:
        print(f"vinenav export: {e}", file=sys.stderr)
        return 2
    print(f"wrote {args.output} ({'ROS 1 bag' if fmt == 'ros1' else f'rosbag2, {fmt}'}): "
          f"{sum(rep.written.values())} messages")
    for topic, n in sorted(rep.written.items()):
        print(f"  {topic:<42} {n:>7}")
    for key, n in sorted(rep.left_out.items()):
        print(f"left out {n} of {key}: no ROS type for it here")
    return 0


def arguments_export(s: argparse.ArgumentParser) -> None:
    s.add_argument("recording", metavar="RUN.mcap")
    s.add_argument("--foxglove", action="store_true", help="Foxglove schemas")
    s.add_argument("--rosbag2", action="store_true", help="a rosbag2 folder of standard ROS 2 types (see --storage)")
    s.add_argument("--rosbag1", action="store_true", help="a ROS 1 .bag of standard types")
    s.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap", help="rosbag2 storage (default mcap)")
    s.add_argument("-o", "--output", required=True, metavar="VIEW.mcap|OUT/|OUT.bag")
    s.add_argument("--field", help="FIELD.geojson for the map and the ENU frame (default: beside the recording)")
    s.add_argument("--robot", help="robot description YAML (camera mounts, INS lever arm)")
    s.add_argument("--jpeg", action="store_true", help="colour images as JPEG (CompressedImage)")


def run_export(args: argparse.Namespace) -> int:
    return main(args)
