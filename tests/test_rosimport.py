"""``vinenav import``: ROS bags in the layout a RealSense and a NovAtel driver record (colour
rgb8, aligned depth 16UC1, CameraInfo, INSPVA, NavSatFix, Odometry, Twist), written here by the
``rosbags`` writers as ROS 1, rosbag2 sqlite3 and rosbag2 MCAP (no bag is committed), and
imported with no ``--map``."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from schemas import decode
from vinenav.recording.mcapio import read_messages
from vinenav.recording.rosimport import (
    import_bags,
    list_bags,
    parse_maps,
    render_report,
)

T0 = 1_700_000_000_000_000_000
W, H, N = 64, 48, 12  # frames of 64x48 at 15 Hz
COLOR, DEPTH, INFO = "/camera/color/image_raw", "/camera/aligned_depth_to_color/image_raw", "/camera/color/camera_info"
INSPVA, FIX, ODOM, CMD = "/novatel/oem7/inspva", "/gps/fix", "/odometry/filtered", "/cmd_vel"


def frame(k: int, w: int | None = None, h: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(k)
    w, h = w or W, h or H
    return rng.integers(0, 256, (h, w, 3), dtype=np.uint8), rng.integers(0, 9000, (h, w), dtype=np.uint16)


class _Types:
    def __init__(self, ros1: bool):
        from vinenav.recording.rosimport import typestore

        self.ros1 = ros1
        self.ts = typestore(ros1)

    def __getattr__(self, name):
        return self.ts.types[name]

    def header(self, t: int, frame_id: str = "camera"):
        stamp = self.ts.types["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9)
        if self.ros1:
            return self.ts.types["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame_id)
        return self.ts.types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    def ser(self, msg, msgtype: str) -> bytes:
        return self.ts.serialize_ros1(msg, msgtype) if self.ros1 else self.ts.serialize_cdr(msg, msgtype)


def _messages(ty: _Types, bad_image: bool = False):
    """(topic, type, bag time, message) of a 0.8 s drive, in receive order."""
    t_ = ty.ts.types
    out = []
    K = [300.0, 0, 32.0, 0, 301.0, 24.0, 0, 0, 1]
    arrays = {"d": np.zeros(5), "k": np.array(K, float), "r": np.eye(3).ravel(),
              "p": np.array([300.0, 0, 32, 0, 0, 301, 24, 0, 0, 0, 1, 0])}
    kw = {(k.upper() if ty.ros1 else k): v for k, v in arrays.items()}
    roi = t_["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    for k in range(N):
        t = T0 + k * 66_666_667
        rgb, mm = frame(k)
        info = t_["sensor_msgs/msg/CameraInfo"](header=ty.header(t), height=H, width=W, distortion_model="plumb_bob",
                                                binning_x=0, binning_y=0, roi=roi, **kw)
        out.append((INFO, "sensor_msgs/msg/CameraInfo", t + 1_000_000, info))
        data = rgb.tobytes()[:-7] if bad_image and k == 3 else rgb.tobytes()
        img = t_["sensor_msgs/msg/Image"](header=ty.header(t), height=H, width=W, encoding="rgb8", is_bigendian=0,
                                          step=W * 3, data=np.frombuffer(data, np.uint8))
        out.append((COLOR, "sensor_msgs/msg/Image", t + 2_000_000, img))
        dep = t_["sensor_msgs/msg/Image"](header=ty.header(t + 3_000_000), height=H, width=W, encoding="16UC1",
                                          is_bigendian=0, step=W * 2, data=np.frombuffer(mm.tobytes(), np.uint8))
        out.append((DEPTH, "sensor_msgs/msg/Image", t + 9_000_000, dep))
        if k % 3 == 0:
            nov = t_["novatel_oem7_msgs/msg/Oem7Header"](message_name="INSPVA", message_id=507, message_type=0,
                                                         sequence_number=k, time_status=180, gps_week_number=2290,
                                                         gps_week_milliseconds=100_000 + k * 67)
            ins = t_["novatel_oem7_msgs/msg/INSPVA"](header=ty.header(t, "gps"), nov_header=nov,
                                                     latitude=44.1 + k * 1e-6, longitude=7.5, height=300.0,
                                                     north_velocity=0.5, east_velocity=0.1, up_velocity=0.0, roll=1.0,
                                                     pitch=-2.0, azimuth=91.5,
                                                     status=t_["novatel_oem7_msgs/msg/InertialSolutionStatus"](status=3))
            out.append((INSPVA, "novatel_oem7_msgs/msg/INSPVA", t + 4_000_000, ins))
            st = t_["sensor_msgs/msg/NavSatStatus"](status=1, service=1)
            fix = t_["sensor_msgs/msg/NavSatFix"](header=ty.header(t, "gps"), status=st, latitude=44.1, longitude=7.5,
                                                  altitude=301.0, position_covariance=np.zeros(9),
                                                  position_covariance_type=0)
            out.append((FIX, "sensor_msgs/msg/NavSatFix", t + 5_000_000, fix))
        vec = t_["geometry_msgs/msg/Vector3"]
        tw = t_["geometry_msgs/msg/Twist"](linear=vec(x=0.5, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=0.2))
        pose = t_["geometry_msgs/msg/PoseWithCovariance"](
            pose=t_["geometry_msgs/msg/Pose"](position=t_["geometry_msgs/msg/Point"](x=0.5 * k / 15, y=0.0, z=0.0),
                                              orientation=t_["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
            covariance=np.zeros(36))
        od = t_["nav_msgs/msg/Odometry"](header=ty.header(t, "odom"), child_frame_id="base_link", pose=pose,
                                         twist=t_["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=np.zeros(36)))
        out.append((ODOM, "nav_msgs/msg/Odometry", t + 6_000_000, od))
        out.append((CMD, "geometry_msgs/msg/Twist", t + 7_000_000, tw))  # no header: the bag's time
    out.append(("/rosout_agg_text", "std_msgs/msg/String", T0 + 10**9, t_["std_msgs/msg/String"](data="hello")))
    out.sort(key=lambda m: m[2])
    return out


def write_bag(path: Path, fmt: str, bad_image: bool = False) -> Path:
    """A bag of ``fmt``: ros1, sqlite3 or mcap."""
    ty = _Types(fmt == "ros1")
    return _write(path, ty, _messages(ty, bad_image), fmt)


def _read(path: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    for m in read_messages(path):
        out.setdefault(m.key, []).append(decode(m.key, m.payload))
    return out


@pytest.mark.parametrize("fmt", ["ros1", "sqlite3", "mcap"])
def test_a_realsense_and_novatel_bag_imports_with_no_map(tmp_path, fmt):
    bag = write_bag(tmp_path / ("drive.bag" if fmt == "ros1" else "drive"), fmt)
    listed = list_bags([str(bag)], {})
    assert f"{COLOR}" in listed and "cams/front/rgbd (colour)" in listed and "gps/rtk" in listed
    assert "skipped: no kind for std_msgs/msg/String" in listed
    out = tmp_path / "run.mcap"
    report = import_bags([str(bag)], str(out), progress=False)
    got = _read(out)
    frames = got["cams/front/rgbd"]
    assert len(frames) == N and report.unpaired_color == 0
    for k, f in enumerate(frames):
        rgb, mm = frame(k)
        assert f.stamp_ns == T0 + k * 66_666_667  # the colour frame's header stamp, to the nanosecond
        assert np.array_equal(f.rgb.array(), rgb) and np.array_equal(f.depth.array(), mm)  # bit for bit
        assert (f.intrinsics.fx, f.intrinsics.cy, f.intrinsics.width) == (300.0, 24.0, W)
    rtk = got["gps/rtk"]
    assert len(rtk) == 4 and rtk[1].lat_deg == 44.1 + 3e-6 and rtk[1].azimuth_deg == 91.5 and rtk[1].valid
    assert rtk[1].gps_week == 2290 and rtk[1].gps_seconds == pytest.approx(100.201)
    assert got["gps/dgps"][0].quality == 2  # SBAS and got["gps/dgps"][0].alt_m == 301.0
    odom = got["odom"]
    assert len(odom) == N and odom[-1].linear_mps == 0.5
    track = 0.555  # the packaged Husky's track width
    dt = (N - 1) * 66_666_667 / 1e9
    assert odom[-1].left_travel_m == pytest.approx(dt * (0.5 - 0.2 * track / 2), rel=1e-3)
    assert len(got["cmd_vel"]) == N and report.bag_time == N  # Twist has no header: the bag's time
    stamps = [m.log_time_ns for m in read_messages(out)]
    assert stamps == sorted(stamps)
    assert "skipped 1 of /rosout_agg_text" in render_report(report, str(out))


def test_a_bad_image_is_named_and_the_rest_converted(tmp_path):
    bag = write_bag(tmp_path / "bad.bag", "ros1", bad_image=True)
    out = tmp_path / "run.mcap"
    report = import_bags([str(bag)], str(out), progress=False)
    why = [w for (topic, w), n in report.skipped.items() if topic == COLOR]
    assert len(why) == 1 and "64x48 rgb8 needs 9216 bytes" in why[0], report.skipped
    assert len(_read(out)["cams/front/rgbd"]) == N - 1


def _cut_drive(path: Path, fmt: str, compression: str) -> tuple[Path, Path, list]:
    """A 3 s drive of 320x240 frames (several 1 MiB chunks), written as ``fmt`` with chunks
    compressed by ``compression``; (bag, its data file, its messages in the order written)."""
    global W, H, N
    size = W, H, N
    W, H, N = 320, 240, 45
    try:
        ty = _Types(fmt == "ros1")
        msgs = sorted(_messages(ty), key=lambda m: m[2])
        bag = _write(path, ty, msgs, fmt, compression)
    finally:
        W, H, N = size
    data = bag if fmt == "ros1" else next(p for p in bag.iterdir() if p.suffix in (".mcap", ".db3"))
    return bag, data, [(topic, t, bytes(ty.ser(m, msgtype))) for topic, msgtype, t, m in msgs]


@pytest.mark.parametrize("fmt,compression", [("ros1", ""), ("ros1", "lz4"), ("ros1", "bz2"), ("mcap", ""),
                                             ("mcap", "zstd"), ("sqlite3", "")])
def test_a_bag_cut_at_three_quarters_keeps_what_came_before_the_cut_and_says_what_was_lost(tmp_path, fmt,
                                                                                          compression):
    bag, data_file, msgs = _cut_drive(tmp_path / ("drive.bag" if fmt == "ros1" else "drive"), fmt, compression)
    data = data_file.read_bytes()
    cut = len(data) * 3 // 4
    data_file.write_bytes(data[:cut])
    if compression or fmt == "sqlite3":  # bytes not findable in the file: the share of the file before the cut
        before = int(len(msgs) * 0.75)
    else:  # the messages whose bytes end before the cut, found in the file in the order written
        before, at = 0, 0
        for _, _, raw in msgs:
            at = data.index(raw, at) + len(raw)
            before += at <= cut
    from vinenav.recording.salvage import CutBag

    reader = CutBag(bag, None)
    try:
        read = [(c.topic, t, raw) for c, t, raw in reader.messages()]
    finally:
        reader.close()
    assert len(read) >= 0.95 * before, (len(read), before)
    assert set(read) <= set(msgs)  # every message read is one written, byte for byte, at its time
    report = import_bags([str(bag)], str(tmp_path / "run.mcap"), progress=False)
    assert "cut short" in report.truncated and "lost" in report.truncated, report.truncated
    if fmt != "ros1":  # rosbag2's metadata counts the messages: the loss is exact
        assert f"{len(msgs) - len(read)} of its {len(msgs)} messages lost" in report.truncated
    frames = _read(tmp_path / "run.mcap")["cams/front/rgbd"]
    assert len(frames) >= 0.95 * 0.75 * 45 - 2
    for f in frames:  # each a whole frame, bit for bit (the one whose depth came after the cut: none)
        rgb, mm = frame(round((f.stamp_ns - T0) / 66_666_667), 320, 240)
        assert np.array_equal(f.rgb.array(), rgb)
        assert np.array_equal(f.depth.array(), mm) or not f.depth.array().any()
    assert report.unpaired_color <= 1
    assert "cut short" in list_bags([str(bag)], {}).splitlines()[0]


def test_a_rosbag2_whose_recorder_was_killed_before_its_metadata_is_read_from_its_storage_file(tmp_path):
    """``ros2 bag record`` killed: no metadata.yaml, the MCAP without its summary. The folder is
    read from its storage file, and the summary says the lost part is unknown."""
    bag, data_file, msgs = _cut_drive(tmp_path / "killed", "mcap", "")
    data = data_file.read_bytes()
    data_file.write_bytes(data[: len(data) * 3 // 4])
    (bag / "metadata.yaml").unlink()
    report = import_bags([str(bag)], str(tmp_path / "run.mcap"), progress=False)
    assert "cut short" in report.truncated and "the rest of it is lost" in report.truncated, report.truncated
    assert len(_read(tmp_path / "run.mcap")["cams/front/rgbd"]) >= 0.95 * 0.75 * 45 - 2


def test_maps_are_checked_and_override_the_defaults():
    assert parse_maps(["/cam/x=color:left"])["/cam/x"].camera == "left"
    assert parse_maps(["/a=skip"])["/a"].kind == "skip"
    with pytest.raises(ValueError, match="KIND one of"):
        parse_maps(["/a=lidar"])
    with pytest.raises(ValueError, match="not front, back, left or right"):
        parse_maps(["/a=color:top"])


def test_32fc1_depth_becomes_millimetres_and_bgr_becomes_rgb():
    from types import SimpleNamespace

    from vinenav.recording.rosimport import color_rgb, depth_mm

    m = np.array([[1.234, np.nan], [0.0, 70.0]], np.float32)
    d = SimpleNamespace(encoding="32FC1", width=2, height=2, step=8, is_bigendian=0, data=m.tobytes())
    assert depth_mm(d).tolist() == [[1234, 0], [0, 0]]
    bgr = np.array([[[1, 2, 3]]], np.uint8)
    c = SimpleNamespace(encoding="bgr8", width=1, height=1, step=3, is_bigendian=0, data=bgr.tobytes())
    assert color_rgb(c).tolist() == [[[3, 2, 1]]]
    assert math.isclose(float(depth_mm(SimpleNamespace(encoding="16UC1", width=1, height=1, step=2, is_bigendian=1,
                                                       data=np.array([1000], ">u2").tobytes()))[0, 0]), 1000)


def _vinenav_recording(path: Path) -> None:
    """A short vinenav recording: RGBD frames, RTK, DGPS, odometry, commands, a path, states."""
    from schemas import (
        CMD_VEL,
        DGPS,
        NAV_STATE,
        ODOM,
        PATH,
        RGBD,
        RGBD_TOPIC,
        RTK,
        CmdVel,
        DetectedPath,
        GnssFix,
        Image,
        Intrinsics,
        LaneState,
        NavState,
        Odometry,
        RtkFix,
        encode,
    )
    from vinenav.recording.mcapio import RecordingWriter

    intr = Intrinsics(width=W, height=H, fx=300.5, fy=301.25, cx=31.5, cy=23.5, distortion_model="plumb_bob",
                      distortion=[0.01, -0.02, 0.0, 0.0, 0.003])
    w = RecordingWriter(path)
    for k in range(N):
        t = T0 + k * 66_666_667
        rgb, mm = frame(k)
        msgs = [(RGBD_TOPIC.key(cam="front"), RGBD(stamp_ns=t, frame_id="front_optical", camera="front",
                                                     rgb=Image.from_array(rgb, "rgb8"), depth=Image.from_array(mm, "16UC1"),
                                                     intrinsics=intr, valid=k != 4, exposure_us=8000.0 + k,
                                                     depth_scale_m=0.001)),
                (ODOM.key(), Odometry(stamp_ns=t + 1, frame_id="odom", linear_mps=0.5 + k / 100, angular_radps=-0.125,
                                      x_m=k * 0.1, y_m=0.25, yaw_rad=0.3, left_wheel_mps=0.45 + k / 100,
                                      right_wheel_mps=0.55 + k / 100, left_travel_m=k * 0.0333,
                                      right_travel_m=k * 0.0367, valid=k != 3)),
                (CMD_VEL.key(), CmdVel(stamp_ns=t + 2, linear_mps=0.75, angular_radps=0.0625, ref_stamp_ns=t,
                                       valid=k != 5)),
                (RTK.key(), RtkFix(stamp_ns=t + 3, frame_id="gps", lat_deg=44.123456789 + k * 1e-7, lon_deg=7.5, height_m=300.25,
                                   roll_deg=1.5, pitch_deg=-0.5, azimuth_deg=271.25, north_mps=0.1, east_mps=-0.2,
                                   up_mps=0.0, lat_std_m=0.01, lon_std_m=0.012, height_std_m=0.015, roll_std_deg=0.1,
                                   pitch_std_deg=0.1, azimuth_std_deg=0.2, pos_type="INS_RTKFIXED",
                                   ins_status="INS_SOLUTION_GOOD", gps_week=2290, gps_seconds=100.5 + k)),
                (DGPS.key(), GnssFix(stamp_ns=t + 4, frame_id="gps", lat_deg=44.12 + k * 1e-6, lon_deg=7.51,
                                     alt_m=301.5 if k % 2 else None, quality=(1, 2, 4, 5, 0)[k % 5], num_sats=7 + k,
                                     hdop=0.9 + k / 10, speed_mps=0.5 if k % 3 else None,
                                     course_deg=88.25 if k % 3 else None, heading_deg=None if k % 2 else 87.5,
                                     valid=k % 5 != 4)),
                (PATH.key(cam="front"), DetectedPath(stamp_ns=t + 5, frame_id="base_link", camera="front", found=k != 2,
                                                     ref_stamp_ns=t, u_px=[80.5, 81.0], v_px=[119.0, 110.0],
                                                     score=[0.9, 0.75], bev_x_m=[1.0, 2.0], bev_y_m=[0.1, 0.2],
                                                     heading_rad=0.0125 * k, offset_m=-0.03, confidence=0.87,
                                                     curvature_1pm=0.002, near_fraction=0.25,
                                                     structure_fraction=0.125 if k % 2 else None,
                                                     p_right=0.93 if k % 3 else None, floor=0.5, slow_below=0.8,
                                                     reason="" if k != 2 else "flat heatmap: too few confident rows")),
                (NAV_STATE.key(), NavState(stamp_ns=t + 6, state=LaneState.TRACK_FRONT, lane_index=0, lane_id="L1",
                                           active_cameras=["front"]))]
        for i, (key, m) in enumerate(msgs):  # each publisher's own sequence numbers, none of them 0
            m = m.model_copy(update={"seq": 1000 * (i + 1) + k})
            w.write(key, encode(m), m.stamp_ns, m.stamp_ns)
    w.close()


@pytest.mark.parametrize("fmt", ["ros1", "sqlite3", "mcap"])
def test_a_recording_exported_and_imported_again_is_the_same(tmp_path, fmt):
    from vinenav.recording.rosexport import export_bag

    run = tmp_path / "run.mcap"
    _vinenav_recording(run)
    bag = tmp_path / ("out.bag" if fmt == "ros1" else "out")
    rep = export_bag(str(run), str(bag), fmt, progress=False)
    assert rep.written["/front/color/image_raw"] == N and rep.written["/tf_static"] == 1
    assert rep.written["/front/path"] == N and rep.written["/vinenav/front/path"] == N and rep.written["/nav/state"] == N
    back = tmp_path / "back.mcap"
    import_bags([str(bag)], str(back), progress=False)
    a, b = _read(run), _read(back)
    assert a.keys() == b.keys()
    for x, y in zip(a["cams/front/rgbd"], b["cams/front/rgbd"], strict=True):  # every field, pixels bit for bit
        assert np.array_equal(x.rgb.array(), y.rgb.array()) and np.array_equal(x.depth.array(), y.depth.array())
        assert x.model_dump(exclude={"rgb", "depth"}) == y.model_dump(exclude={"rgb", "depth"})
        assert (x.rgb.width, x.rgb.height, x.rgb.encoding) == (y.rgb.width, y.rgb.height, y.rgb.encoding)
    # every field of every other message, seq and validity included: the RTK fix's pose, position
    # type and deviations; the DGPS fix's quality, satellites, HDOP, speed; the wheels' travel; the
    # path's heatmap peaks, confidence, statistics; the command's frame; the navigator's state
    for key in ("gps/rtk", "gps/dgps", "odom", "path/front", "nav/state", "cmd_vel"):
        assert [x.model_dump() for x in a[key]] == [y.model_dump() for y in b[key]], key


def test_the_ros1_bag_reads_with_ros_s_own_rosbag(tmp_path):
    """Debian's python3-rosbag (ROS's own reader, installed by .ci/run) reads the exported bag."""
    import shutil
    import subprocess

    from vinenav.recording.rosexport import export_bag

    py = shutil.which("python3", path="/usr/bin")
    probe = subprocess.run([py, "-c", "import rosbag"], check=False, capture_output=True) if py else None
    assert probe is not None and probe.returncode == 0, \
        "ROS's rosbag reader is missing: apt-get install python3-rosbag (.ci/run installs it)"
    run, bag = tmp_path / "run.mcap", tmp_path / "out.bag"
    _vinenav_recording(run)
    export_bag(str(run), str(bag), "ros1", progress=False)
    code = ("import rosbag, sys\n"
            "b = rosbag.Bag(sys.argv[1])\n"
            "n = 0\n"
            "for topic, msg, t in b.read_messages(topics=['/front/color/image_raw', '/novatel/oem7/inspvax',\n"
            "                                             '/vinenav/gps/dgps', '/vinenav/odom']):\n"
            "    n += 1\n"
            "    if topic == '/novatel/oem7/inspvax': lat = msg.latitude; az = msg.azimuth\n"
            "    elif topic == '/vinenav/gps/dgps': sats, q = msg.num_sats, msg.quality\n"
            "    elif topic == '/vinenav/odom': travel = msg.right_travel\n"
            "    else: w, enc, stamp = msg.width, msg.encoding, msg.header.stamp.to_nsec()\n"
            "print(n, w, enc, stamp, repr(lat), az, sats, q, repr(travel))\n")
    out = subprocess.run([py, "-c", code, str(bag)], check=False, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    n, w, enc, stamp, lat, az, sats, q, travel = out.stdout.split()
    assert (int(n), int(w), enc) == (4 * N, W, "rgb8") and int(stamp) == T0 + (N - 1) * 66_666_667
    assert float(lat) == 44.123456789 + (N - 1) * 1e-7 and float(az) == 271.25
    # vinenav's own types, decoded by ROS from the definitions the bag carries
    assert (int(sats), int(q)) == (7 + N - 1, (1, 2, 4, 5, 0)[(N - 1) % 5]) and float(travel) == (N - 1) * 0.0367


def test_the_rosbag2_mcap_decodes_with_mcap_ros2_support(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from vinenav.recording.rosexport import export_bag

    run, bag = tmp_path / "run.mcap", tmp_path / "out"
    _vinenav_recording(run)
    export_bag(str(run), str(bag), "mcap", progress=False)
    (f,) = bag.glob("*.mcap")
    seen = {}
    with open(f, "rb") as fh:
        for _, channel, message, ros in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            seen.setdefault(channel.topic, []).append((message.log_time, ros))
    img = seen["/front/color/image_raw"][0][1]
    assert (img.width, img.height, img.encoding) == (W, H, "rgb8")
    assert bytes(img.data) == frame(0)[0].tobytes()
    fix = seen["/novatel/oem7/inspvax"][2][1]
    assert fix.latitude == 44.123456789 + 2e-7 and fix.nov_header.gps_week_number == 2290 and fix.pos_type.type == 56
    assert len(seen["/tf_static"][0][1].transforms) == 4
    dgps = seen["/vinenav/gps/dgps"][8][1]  # vinenav's own type, from the schema the file carries
    assert (dgps.quality, dgps.num_sats, dgps.hdop, dgps.speed) == (5, 15, 0.9 + 8 / 10, 0.5)
    assert math.isnan(seen["/vinenav/gps/dgps"][3][1].speed)  # no speed: NaN


ROS_WRITER = r'''
import sys
from pathlib import Path
import rosbag, rospy
from sensor_msgs.msg import CameraInfo, Image, NavSatFix, NavSatStatus
from nav_msgs.msg import Odometry
from geometry_msgs.msg import Twist
T0, W, H, N = int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
with rosbag.Bag(sys.argv[1], "w") as bag:
    for k in range(N):
        t = rospy.Time(nsecs=T0 + k * 66666667)
        rgb = Path(sys.argv[6], f"rgb{k}").read_bytes()  # the frames' bytes, made by the test
        mm = Path(sys.argv[6], f"mm{k}").read_bytes()
        info = CameraInfo(width=W, height=H, distortion_model="plumb_bob", D=[0.0] * 5,
                          K=[300.0, 0, 32.0, 0, 301.0, 24.0, 0, 0, 1])
        info.header.stamp = t
        bag.write("/camera/color/camera_info", info, t)
        img = Image(width=W, height=H, encoding="rgb8", step=W * 3, data=rgb)
        img.header.stamp = t
        bag.write("/camera/color/image_raw", img, t)
        dep = Image(width=W, height=H, encoding="16UC1", step=W * 2, data=mm)
        dep.header.stamp = t
        bag.write("/camera/aligned_depth_to_color/image_raw", dep, t)
        fix = NavSatFix(latitude=44.1, longitude=7.5, altitude=300.0, status=NavSatStatus(status=0, service=1))
        fix.header.stamp = t
        bag.write("/gps/fix", fix, t)
        od = Odometry()
        od.header.stamp = t
        od.twist.twist.linear.x = 0.5
        od.pose.pose.orientation.w = 1.0
        bag.write("/odom", od, t)
        bag.write("/cmd_vel", Twist(), t)
'''


def test_a_bag_written_by_ros_s_own_writer_imports(tmp_path):
    import shutil
    import subprocess

    py = shutil.which("python3", path="/usr/bin")
    bag = tmp_path / "ros.bag"
    for k in range(N):
        rgb, mm = frame(k)
        (tmp_path / f"rgb{k}").write_bytes(rgb.tobytes())
        (tmp_path / f"mm{k}").write_bytes(mm.astype("<u2").tobytes())
    out = subprocess.run([py, "-c", ROS_WRITER, str(bag), str(T0), str(W), str(H), str(N), str(tmp_path)],
                         check=False, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, ("ROS's rosbag writer (apt-get install python3-rosbag python3-sensor-msgs "
                                 "python3-nav-msgs python3-geometry-msgs; .ci/run installs them): " + out.stderr[-800:])
    run = tmp_path / "run.mcap"
    report = import_bags([str(bag)], str(run), progress=False)
    got = _read(run)
    assert len(got["cams/front/rgbd"]) == N and report.unpaired_color == 0 and not report.skipped
    for k, f in enumerate(got["cams/front/rgbd"]):
        rgb, mm = frame(k)
        assert f.stamp_ns == T0 + k * 66_666_667
        assert np.array_equal(f.rgb.array(), rgb) and np.array_equal(f.depth.array(), mm)
    assert [m.quality for m in got["gps/dgps"]] == [1] * N and got["odom"][3].linear_mps == 0.5
    assert len(got["cmd_vel"]) == N


@pytest.mark.integration
@pytest.mark.parametrize("fmt", ["ros1", "sqlite3", "mcap"])
def test_annotate_and_evaluate_on_a_re_imported_drive_give_the_same_results(tmp_path, fmt):
    """A simulated RTK drive (process replay's segment: 4 s of crt lane 1, its front camera,
    RTK and odometry) exported to a bag and imported again is annotated to the same dataset and
    evaluated (``vinenav evaluate``'s reading of a run) to the same track."""
    from vinenav.experiments.process_replay import FIELD, SEGMENT, ensure_segment
    from vinenav.learning.annotate import annotate
    from vinenav.recording.rosexport import export_bag

    seg = ensure_segment()  # recorded from its seed when missing
    bag = tmp_path / ("drive.bag" if fmt == "ros1" else "drive")
    export_bag(str(seg / SEGMENT), str(bag), fmt, progress=False)
    back = tmp_path / "back.mcap"
    import_bags([str(bag)], str(back), progress=False)
    a = annotate(str(seg / SEGMENT), str(seg / FIELD), str(tmp_path / "a"))
    b = annotate(str(back), str(seg / FIELD), str(tmp_path / "b"))
    assert a.written > 20 and (a.frames_in_recording, a.written, a.skipped) == (b.frames_in_recording, b.written, b.skipped)
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    assert files and files == sorted(p.relative_to(tmp_path / "b") for p in (tmp_path / "b").rglob("*") if p.is_file())
    import json

    for rel in files:
        pa, pb = tmp_path / "a" / rel, tmp_path / "b" / rel
        if rel.suffix == ".npy":  # images, depth and labels
            assert np.array_equal(np.load(pa), np.load(pb)), rel
        elif rel.name == "frames.jsonl":  # per frame: stamp, pose, lane, label path
            assert pa.read_text() == pb.read_text()
        elif rel.name == "dataset.json":  # the same but for the recording it names
            da, db = json.loads(pa.read_text()), json.loads(pb.read_text())
            assert {k: v for k, v in da.items() if k not in ("source", "seconds")} == \
                {k: v for k, v in db.items() if k not in ("source", "seconds")}
    from vinenav.experiments.metrics import read_run

    ra, rb = read_run(seg / SEGMENT), read_run(back)
    assert len(ra.t_s) > 20
    for k in ("t_s", "lat", "lon", "azimuth_deg", "height_m", "roll_deg", "pitch_deg"):
        assert np.array_equal(getattr(ra, k), getattr(rb, k)), k


@pytest.mark.parametrize("fmt", ["ros1", "mcap"])
def test_inspvax_and_bestpos_carry_their_standard_deviations_and_position_type(tmp_path, fmt):
    ty = _Types(fmt == "ros1")
    t_ = ty.ts.types
    nov = t_["novatel_oem7_msgs/msg/Oem7Header"](message_name="INSPVAX", message_id=1465, message_type=0,
                                                 sequence_number=1, time_status=180, gps_week_number=2290,
                                                 gps_week_milliseconds=123_456)
    x = t_["novatel_oem7_msgs/msg/INSPVAX"](
        header=ty.header(T0, "gps"), nov_header=nov, ins_status=t_["novatel_oem7_msgs/msg/InertialSolutionStatus"](status=3),
        pos_type=t_["novatel_oem7_msgs/msg/PositionOrVelocityType"](type=56), latitude=44.2, longitude=7.6, height=301.0,
        undulation=47.5, north_velocity=0.1, east_velocity=0.2, up_velocity=0.0, roll=0.5, pitch=-1.0, azimuth=359.5,
        latitude_stdev=0.015625, longitude_stdev=0.03125, height_stdev=0.0625, north_velocity_stdev=0.01,
        east_velocity_stdev=0.01, up_velocity_stdev=0.01, roll_stdev=0.125, pitch_stdev=0.125, azimuth_stdev=0.25,
        ext_sol_status=t_["novatel_oem7_msgs/msg/INSExtendedSolutionStatus"](status=0), time_since_update=0)
    bp = t_["novatel_oem7_msgs/msg/BESTPOS"](
        header=ty.header(T0 + 5, "gps"), nov_header=nov, sol_status=t_["novatel_oem7_msgs/msg/SolutionStatus"](status=0),
        pos_type=t_["novatel_oem7_msgs/msg/PositionOrVelocityType"](type=34), lat=44.21, lon=7.61, hgt=302.0,
        undulation=47.5, datum_id=61, lat_stdev=0.2, lon_stdev=0.2, hgt_stdev=0.4, stn_id="0", diff_age=1.0, sol_age=0.0,
        num_svs=20, num_sol_svs=17, num_sol_l1_svs=17, num_sol_multi_svs=17, reserved=0,
        ext_sol_stat=t_["novatel_oem7_msgs/msg/BestExtendedSolutionStatus"](status=0), galileo_beidou_sig_mask=0,
        gps_glonass_sig_mask=0)
    bag = tmp_path / ("n.bag" if fmt == "ros1" else "n")
    if fmt == "ros1":
        from rosbags.rosbag1 import Writer

        w = Writer(bag)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        w = Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP)
    with w:
        for topic, msg, t in (("/novatel/oem7/inspvax", x, T0), ("/novatel/oem7/bestpos", bp, T0 + 5)):
            c = w.add_connection(topic, msg.__msgtype__, typestore=ty.ts)
            w.write(c, t, ty.ser(msg, msg.__msgtype__))
    out = tmp_path / "run.mcap"
    import_bags([str(bag)], str(out), progress=False)
    got = _read(out)
    (r,) = got["gps/rtk"]
    assert (r.pos_type, r.ins_status, r.valid, r.lat_std_m, r.lon_std_m, r.azimuth_std_deg) == \
        ("INS_RTKFIXED", "INS_SOLUTION_GOOD", True, 0.015625, 0.03125, 0.25)
    assert (r.azimuth_deg, r.gps_seconds) == (359.5, 123.456)
    (d,) = got["gps/dgps"]
    assert (d.lat_deg, d.lon_deg, d.alt_m, d.quality, d.num_sats, d.valid) == (44.21, 7.61, 302.0, 5, 17, True)


def test_vinenav_s_own_types_stand_in_for_the_standard_topics_of_the_same_data(tmp_path):
    """An exported bag carries the DGPS fix and odometry twice (NavSatFix and Odometry for ROS
    tools, vinenav_msgs for every field): the import takes vinenav's and says why it leaves the
    others out; a --map of the standard topic still takes it."""
    from vinenav.recording.rosexport import export_bag
    from vinenav.recording.rosimport import list_bags, parse_maps

    run, bag = tmp_path / "run.mcap", tmp_path / "out"
    _vinenav_recording(run)
    export_bag(str(run), str(bag), "mcap", progress=False)
    listing = list_bags([str(bag)], {})
    assert "skipped: the same dgps as /vinenav/gps/dgps, which carries every field" in listing
    assert "skipped: the same odom as /vinenav/odom, which carries every field" in listing
    rows = {ln.split()[0]: ln for ln in listing.splitlines()[2:]}
    assert rows["/vinenav/gps/dgps"].endswith("gps/dgps") and rows["/vinenav/odom"].endswith("odom")
    mapped = {ln.split()[0]: ln for ln in list_bags([str(bag)], parse_maps(["/gps/fix=dgps"])).splitlines()[2:]}
    assert mapped["/gps/fix"].endswith("gps/dgps")


def _write(path: Path, ty: _Types, msgs, fmt: str = "mcap", compression: str = "") -> Path:
    """A bag of (topic, type, bag time, message); ROS 1 chunks compressed by ``compression`` (lz4,
    bz2), an MCAP's by zstd."""
    if fmt == "ros1":
        from rosbags.rosbag1 import Writer

        w = Writer(path)
        if compression:
            w.set_compression(getattr(Writer.CompressionFormat, compression.upper()))
    else:
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

        w = Writer(path, version=8, storage_plugin=StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3)
        if compression:
            w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with w:
        conns = {}
        for topic, msgtype, t, msg in sorted(msgs, key=lambda m: m[2]):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ty.ts)
            w.write(conns[topic], t, ty.ser(msg, msgtype))
    return path


def _renamed(msgs, names: dict[str, str]):
    return [(names.get(t, t), ty, bt, m) for t, ty, bt, m in msgs]


def test_two_realsense_cameras_under_the_drivers_default_names_are_refused_with_the_map_to_give(tmp_path):
    ty = _Types(False)
    one = [m for m in _messages(ty) if m[0] in (COLOR, DEPTH, INFO)]
    msgs = _renamed(one, {COLOR: "/camera1/color/image_raw", DEPTH: "/camera1/aligned_depth_to_color/image_raw",
                          INFO: "/camera1/color/camera_info"})
    msgs += _renamed(one, {COLOR: "/camera2/color/image_raw", DEPTH: "/camera2/aligned_depth_to_color/image_raw",
                           INFO: "/camera2/color/camera_info"})
    bag = _write(tmp_path / "two", ty, msgs)
    listed = list_bags([str(bag)], {})
    assert "cameras camera1, camera2 would all be front" in listed
    assert "--map /camera2/color/image_raw=color:back" in listed and "--map /camera1/color/image_raw=color:front" in listed
    from vinenav.recording.rosimport import ImportError_

    with pytest.raises(ImportError_, match="would all be front"):
        import_bags([str(bag)], str(tmp_path / "run.mcap"), progress=False)
    maps = parse_maps([f"/camera2/{p}={k}:back" for p, k in (("color/image_raw", "color"), ("color/camera_info", "info"),
                                                               ("aligned_depth_to_color/image_raw", "depth"))])
    import_bags([str(bag)], str(tmp_path / "run.mcap"), maps, progress=False)
    got = _read(tmp_path / "run.mcap")
    assert len(got["cams/front/rgbd"]) == len(got["cams/back/rgbd"]) == N


def test_a_compressed_copy_and_unaligned_depth_beside_the_raw_streams_are_left_out(tmp_path):
    """realsense-ros with image_transport: colour raw and compressed, depth aligned and not, each
    with its CameraInfo. Every stamp gives one frame, raw colour, aligned depth, colour intrinsics."""
    import cv2

    ty = _Types(False)
    t_ = ty.ts.types
    msgs = _messages(ty)
    extra = []
    for topic, msgtype, bt, m in msgs:
        if topic == COLOR:
            ok, jpg = cv2.imencode(".jpg", np.zeros((H, W, 3), np.uint8))
            extra.append((COLOR + "/compressed", "sensor_msgs/msg/CompressedImage", bt + 1,
                          t_["sensor_msgs/msg/CompressedImage"](header=m.header, format="jpeg",
                                                                data=np.frombuffer(jpg.tobytes(), np.uint8))))
        elif topic == DEPTH:
            extra.append(("/camera/depth/image_rect_raw", msgtype, bt + 1, m))
        elif topic == INFO:
            bent = t_["sensor_msgs/msg/CameraInfo"](**{**{f: getattr(m, f) for f in m.__dataclass_fields__},
                                                       "k": np.array([1.0, 0, 2, 0, 1.0, 3, 0, 0, 1])})
            extra.append(("/camera/depth/camera_info", msgtype, bt + 1, bent))
    bag = _write(tmp_path / "rs", ty, msgs + extra)
    listed = list_bags([str(bag)], {})
    assert f"camera front's color comes from {COLOR}" in listed and f"camera front's depth comes from {DEPTH}" in listed
    assert f"camera front's info comes from {INFO}" in listed
    import_bags([str(bag)], str(tmp_path / "run.mcap"), progress=False)
    frames = _read(tmp_path / "run.mcap")["cams/front/rgbd"]
    assert len(frames) == N and len({f.stamp_ns for f in frames}) == N
    for k, f in enumerate(frames):
        rgb, mm = frame(k)
        assert np.array_equal(f.rgb.array(), rgb) and np.array_equal(f.depth.array(), mm) and f.intrinsics.fx == 300.0


def test_the_first_frame_is_kept_when_its_camera_info_comes_after_it(tmp_path):
    ty = _Types(True)
    msgs = [(t, typ, bt + (3_000_000 if t == INFO else 0), m) for t, typ, bt, m in _messages(ty)]
    bag = _write(tmp_path / "late.bag", ty, msgs, "ros1")
    report = import_bags([str(bag)], str(tmp_path / "run.mcap"), progress=False)
    assert len(_read(tmp_path / "run.mcap")["cams/front/rgbd"]) == N and not report.skipped.get((COLOR, ""))
    assert not [k for k in report.skipped if k[0] == COLOR]


def test_one_position_source_for_gps_dgps_and_bestpos_gives_gps_rtk_its_solution_type(tmp_path):
    """NavSatFix and BESTPOS beside INSPVA: gps/dgps is the NavSatFix alone; INSPVA, which has no
    position type, gets BESTPOS's (NARROW_INT), so that a survey takes the import."""
    ty = _Types(False)
    t_ = ty.ts.types
    msgs = _messages(ty)
    for topic, msgtype, bt, m in list(msgs):
        if topic == INSPVA:
            bp = t_["novatel_oem7_msgs/msg/BESTPOS"](
                header=m.header, nov_header=m.nov_header, sol_status=t_["novatel_oem7_msgs/msg/SolutionStatus"](status=0),
                pos_type=t_["novatel_oem7_msgs/msg/PositionOrVelocityType"](type=50), lat=44.1, lon=7.5, hgt=300.0,
                undulation=47.5, datum_id=61, lat_stdev=0.01, lon_stdev=0.01, hgt_stdev=0.02, stn_id="0", diff_age=1.0,
                sol_age=0.0, num_svs=20, num_sol_svs=17, num_sol_l1_svs=17, num_sol_multi_svs=17, reserved=0,
                ext_sol_stat=t_["novatel_oem7_msgs/msg/BestExtendedSolutionStatus"](status=0),
                galileo_beidou_sig_mask=0, gps_glonass_sig_mask=0)
            msgs.append(("/novatel/oem7/bestpos", "novatel_oem7_msgs/msg/BESTPOS", bt - 1, bp))
    bag = _write(tmp_path / "gnss", ty, msgs)
    listed = list_bags([str(bag)], {})
    assert "gps/rtk (its position type)" in listed
    import_bags([str(bag)], str(tmp_path / "run.mcap"), progress=False)
    got = _read(tmp_path / "run.mcap")
    assert len(got["gps/dgps"]) == 4 and all(d.quality == 2 for d in got["gps/dgps"])  # the NavSatFix's, alone
    assert [r.pos_type for r in got["gps/rtk"]] == ["NARROW_INT"] * 4


def test_a_humble_sqlite3_bag_without_definitions_from_the_driver_s_later_release_imports_its_rtk_fixes(tmp_path):
    """ROS 2 Humble's sqlite3 bags carry no message definitions: the import reads NovAtel's with the
    shipped ones, and where those do not fit the bytes (the driver's later Oem7Header has 8 bytes
    more) with the layouts of the driver's other releases, so the RTK fixes come through."""
    import sqlite3

    from vinenav.recording.rosimport import NOVATEL_LAYOUTS, typestore

    later = next(k for k in NOVATEL_LAYOUTS if "header" in k)
    ty = _Types(False)
    drive = _messages(ty)
    ty.ts = typestore(layout=later)  # the bytes as the later driver writes them
    t_ = ty.ts.types
    msgs = []
    for topic, msgtype, bt, m in drive:
        if topic == INSPVA:
            hdr = t_["novatel_oem7_msgs/msg/Oem7Header"](
                message_name="INSPVA", message_id=507, message_type=0, sequence_number=0, time_status=180,
                gps_week_number=2290, gps_week_milliseconds=m.nov_header.gps_week_milliseconds, receiver_status=0x2000,
                idle_time=71.5)
            m = t_["novatel_oem7_msgs/msg/INSPVA"](**{**{f: getattr(m, f) for f in m.__dataclass_fields__},
                                                     "nov_header": hdr})
            msgs.append((INSPVA, msgtype, bt, m))
            msgs.append(("/novatel/oem7/bestpos", "novatel_oem7_msgs/msg/BESTPOS", bt - 1, t_["novatel_oem7_msgs/msg/BESTPOS"](
                header=m.header, nov_header=hdr, sol_status=t_["novatel_oem7_msgs/msg/SolutionStatus"](status=0),
                pos_type=t_["novatel_oem7_msgs/msg/PositionOrVelocityType"](type=50), lat=44.1, lon=7.5, hgt=300.0,
                undulation=47.5, datum_id=61, lat_stdev=0.01, lon_stdev=0.01, hgt_stdev=0.02, stn_id="0", diff_age=1.0,
                sol_age=0.0, num_svs=20, num_sol_svs=17, num_sol_l1_svs=17, num_sol_multi_svs=17, reserved=0,
                ext_sol_stat=t_["novatel_oem7_msgs/msg/BestExtendedSolutionStatus"](status=0),
                galileo_beidou_sig_mask=0, gps_glonass_sig_mask=0)))
        elif topic in (COLOR, DEPTH, INFO, FIX):
            msgs.append((topic, msgtype, bt, m))
    bag = _write(tmp_path / "humble", ty, msgs, "sqlite3")
    with sqlite3.connect(bag / "humble.db3") as db:  # as Humble writes it: no definitions
        db.execute("DELETE FROM message_definitions")
    report = import_bags([str(bag)], str(tmp_path / "run.mcap"), progress=False)
    got = _read(tmp_path / "run.mcap")
    rtk = got["gps/rtk"]
    assert len(rtk) == 4 and [r.pos_type for r in rtk] == ["NARROW_INT"] * 4, report.skipped
    assert rtk[1].lat_deg == 44.1 + 3e-6 and rtk[1].gps_seconds == pytest.approx(100.201) and rtk[1].azimuth_deg == 91.5
    assert len(got["cams/front/rgbd"]) == N and not report.skipped
    assert report.layouts[("novatel_oem7_msgs/msg/INSPVA", later)] == 4
    assert f"read with {later}" in render_report(report, "run.mcap")


def test_exported_novatel_messages_carry_the_driver_s_md5():
    """The shipped NovAtel definitions are the driver's released ones, constants included: ROS 1's
    MD5 of each is the one the driver's generated code declares (novatel_oem7_msgs 2.x)."""
    from vinenav.recording.rosimport import typestore

    ts = typestore(ros1=True)
    assert ts.generate_msgdef("novatel_oem7_msgs/msg/INSPVAX")[1] == "ed91b0a9b45cec79c5555245c5db0a4e"
    assert ts.generate_msgdef("novatel_oem7_msgs/msg/INSPVA")[1] == "29f9ba1f809b13b4f0eed8681b50004b"
    assert ts.generate_msgdef("novatel_oem7_msgs/msg/BESTPOS")[1] == "31b3dab4b00d6508367964c5496f9450"


def test_a_bag_with_nothing_to_convert_says_so_in_one_line(tmp_path):
    from vinenav.recording.rosimport import ImportError_

    ty = _Types(False)
    bag = _write(tmp_path / "chat", ty, [("/chatter", "std_msgs/msg/String", T0 + k, ty.ts.types["std_msgs/msg/String"](
        data=f"hi {k}")) for k in range(5)])
    with pytest.raises(ImportError_, match="none of its 1 topics converts .*std_msgs/msg/String.*--map"):
        import_bags([str(bag)], str(tmp_path / "run.mcap"), progress=False)


def test_tf_static_is_stamped_within_the_recording_so_the_bag_spans_it(tmp_path):
    from rosbags.highlevel import AnyReader

    from vinenav.recording.rosexport import export_bag

    run = tmp_path / "run.mcap"
    _vinenav_recording(run)
    export_bag(str(run), str(tmp_path / "out"), "mcap", progress=False)
    with AnyReader([tmp_path / "out"]) as r:
        conn = next(c for c in r.connections if c.topic == "/tf_static")
        (_, t, raw), = r.messages(connections=[conn])
        tf = r.deserialize(raw, conn.msgtype)
        assert t == T0 and tf.transforms[0].header.stamp.sec == T0 // 10**9
        assert r.start_time == T0 and r.end_time - r.start_time < 10**9  # 0.8 s of drive, not the export's clock
