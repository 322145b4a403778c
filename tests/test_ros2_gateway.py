"""The ros2 gateway (``services/ros2``): CDR in the key layout of zenoh-bridge-ros2dds, checked
against an independent CDR reader and writer (``mcap-ros2-support``'s dynamic codec, from the
message definitions), both ways, on the in-memory bus."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from schemas import CMD_VEL, DGPS, ODOM, RGBD_TOPIC, CmdVel
from vinenav.runtime import MemoryBus, SteppedClock

NS = "a200_0000"


def _codec(msgtype: str):
    """mcap-ros2-support's decoder and encoder of ``msgtype`` (the definition text from rosbags)."""
    from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic
    from rosbags.typesys import Stores, get_typestore

    text = get_typestore(Stores.ROS2_HUMBLE).generate_msgdef(msgtype, ros_version=2)[0]
    name = msgtype.replace("/msg/", "/")
    return generate_dynamic(name, text)[name], serialize_dynamic(name, text)[name]


def _gateway_map(**kw):
    from vinenav.recording.ros2 import GatewayMap

    return GatewayMap(**kw)


async def _run(m, feed, n_ros: int):
    """The gateway on one peer; ``feed(bus)`` publishes on another; returns the outside bus."""
    from vinenav.recording.ros2 import bridge

    bus = MemoryBus(SteppedClock())
    gw_bus = bus.peer(SteppedClock())
    task = asyncio.ensure_future(bridge(gw_bus, m, 0.555, max_samples=n_ros if n_ros else None))
    await asyncio.sleep(0.01)
    await feed(bus)
    await asyncio.sleep(0.05)
    task.cancel()
    await asyncio.gather(task, return_exceptions=True)
    return bus


def test_cmd_vel_goes_out_as_a_twist_an_independent_reader_decodes():
    decode, _ = _codec("geometry_msgs/msg/Twist")
    got = []

    async def feed(bus):
        sub = bus.subscribe_raw([f"{NS}/cmd_vel"])
        pub = bus.publisher(CMD_VEL)
        for v, w in ((0.5, 0.125), (0.25, -0.3)):
            pub.publish(CmdVel(stamp_ns=1, linear_mps=v, angular_radps=w))
            await asyncio.sleep(0.01)
            got.append(decode(bytes((await sub.recv())[1])))

    asyncio.run(_run(_gateway_map(cmd_vel=f"{NS}/cmd_vel", stale_s=5.0), feed, 0))
    assert [(t.linear.x, t.angular.z, t.linear.y) for t in got] == [(0.5, 0.125, 0.0), (0.25, -0.3, 0.0)]


def test_no_command_for_a_while_sends_zero_twists():
    decode, _ = _codec("geometry_msgs/msg/Twist")
    got = []

    async def feed(bus):
        sub = bus.subscribe_raw([f"{NS}/cmd_vel"])
        bus.publisher(CMD_VEL).publish(CmdVel(stamp_ns=1, linear_mps=0.8, angular_radps=0.0))
        await asyncio.sleep(0.25)
        while (item := sub.poll()) is not None:
            got.append(decode(bytes(item[1])).linear.x)

    asyncio.run(_run(_gateway_map(cmd_vel=f"{NS}/cmd_vel", stale_s=0.05), feed, 0))
    assert got[0] == 0.8 and len(got) >= 3 and set(got[1:]) == {0.0}


def test_odometry_and_fix_come_in_from_cdr_an_independent_writer_made():
    _, enc_odom = _codec("nav_msgs/msg/Odometry")
    _, enc_fix = _codec("sensor_msgs/msg/NavSatFix")
    t0 = 1_700_000_000_123_456_789
    stamp = {"sec": t0 // 10**9, "nanosec": t0 % 10**9}
    odom = {"header": {"stamp": stamp, "frame_id": "odom"}, "child_frame_id": "base_link",
            "pose": {"pose": {"position": {"x": 1.5, "y": -2.0, "z": 0.0},
                              "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(0.2), "w": math.cos(0.2)}},
                     "covariance": [0.0] * 36},
            "twist": {"twist": {"linear": {"x": 0.6, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.1}},
                      "covariance": [0.0] * 36}}
    fix = {"header": {"stamp": stamp, "frame_id": "gps"}, "status": {"status": 1, "service": 1}, "latitude": 44.25,
           "longitude": 7.125, "altitude": 310.5, "position_covariance": [0.0] * 9, "position_covariance_type": 0}
    out = {}

    async def feed(bus):
        subs = {"odom": bus.subscribe(ODOM), "fix": bus.subscribe(DGPS)}
        bus.inject(f"{NS}/platform/odom", enc_odom(odom))
        bus.inject(f"{NS}/gps/fix", enc_fix(fix))
        bus.inject(f"{NS}/gps/fix", b"\x00\x01garbage")  # counted, logged, dropped
        await asyncio.sleep(0.02)
        out.update({k: s.poll() for k, s in subs.items()})

    asyncio.run(_run(_gateway_map(odom=f"{NS}/platform/odom", fix=f"{NS}/gps/fix"), feed, 3))
    o, f = out["odom"], out["fix"]
    assert (o.stamp_ns, o.x_m, o.y_m, o.linear_mps, o.angular_radps) == (t0, 1.5, -2.0, 0.6, 0.1)
    assert o.yaw_rad == pytest.approx(0.4)
    assert (f.stamp_ns, f.lat_deg, f.lon_deg, f.alt_m, f.quality, f.valid) == (t0, 44.25, 7.125, 310.5, 2, True)


def test_a_camera_s_colour_depth_and_info_become_rgbd():
    _, enc_img = _codec("sensor_msgs/msg/Image")
    _, enc_info = _codec("sensor_msgs/msg/CameraInfo")
    t0 = 1_700_000_000_000_000_000
    hdr = {"stamp": {"sec": t0 // 10**9, "nanosec": 0}, "frame_id": "camera"}
    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 256, (6, 8, 3), dtype=np.uint8)
    mm = rng.integers(0, 5000, (6, 8), dtype=np.uint16)
    info = {"header": hdr, "height": 6, "width": 8, "distortion_model": "plumb_bob", "d": [0.0] * 5,
            "k": [7.0, 0, 3.5, 0, 7.0, 2.5, 0, 0, 1], "r": [1.0, 0, 0, 0, 1, 0, 0, 0, 1],
            "p": [7.0, 0, 3.5, 0, 0, 7.0, 2.5, 0, 0, 0, 1, 0], "binning_x": 0, "binning_y": 0,
            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}}
    color = {"header": hdr, "height": 6, "width": 8, "encoding": "rgb8", "is_bigendian": 0, "step": 24,
             "data": rgb.tobytes()}
    depth = {"header": hdr, "height": 6, "width": 8, "encoding": "16UC1", "is_bigendian": 0, "step": 16,
             "data": mm.tobytes()}
    keys = (f"{NS}/cam/color/image", f"{NS}/cam/depth/image", f"{NS}/cam/color/camera_info")
    got = {}

    async def feed(bus):
        sub = bus.subscribe(RGBD_TOPIC, cam="front")
        bus.inject(keys[2], enc_info(info))
        bus.inject(keys[1], enc_img(depth))
        bus.inject(keys[0], enc_img(color))
        await asyncio.sleep(0.02)
        got["f"] = sub.poll()

    asyncio.run(_run(_gateway_map(cameras={"front": keys}), feed, 3))
    f = got["f"]
    assert f is not None and f.stamp_ns == t0 and f.intrinsics.fx == 7.0
    assert np.array_equal(f.rgb.array(), rgb) and np.array_equal(f.depth.array(), mm)


def test_camera_options_are_checked():
    import argparse

    from vinenav.recording.ros2 import parse_camera

    assert parse_camera("left=a,b,c") == ("left", ("a", "b", "c"))
    with pytest.raises(argparse.ArgumentTypeError, match="CAM=COLOR_KEY"):
        parse_camera("top=a,b,c")


def test_ros_topic_names_become_the_bridges_keys():
    """zenoh-bridge-ros2dds carries /a200_0000/cmd_vel on a200_0000/cmd_vel: a ROS name is taken as
    the user writes it; a name that is no key even without its slashes is refused by name."""
    import argparse
    import subprocess
    import sys

    from vinenav.recording.ros2 import parse_camera, ros_key

    assert ros_key("/a200_0000/cmd_vel") == ros_key("a200_0000/cmd_vel") == "a200_0000/cmd_vel"
    assert parse_camera("front=/camera/color/image_raw,/camera/aligned_depth_to_color/image_raw,"
                        "/camera/color/camera_info")[1][0] == "camera/color/image_raw"
    with pytest.raises(argparse.ArgumentTypeError, match="not a topic name"):
        ros_key("/a200_0000//cmd_vel")
    r = subprocess.run([sys.executable, "-m", "vinenav", "ros2", "--cmd-vel", "/robot//cmd_vel"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "--cmd-vel" in r.stderr and "Traceback" not in r.stderr
