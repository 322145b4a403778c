"""The RealSense source with a stand-in for pyrealsense2 (no camera here): camera selection by
serial, intrinsics read from the device, depth aligned and in millimetres, clear errors."""

from __future__ import annotations

import types

import numpy as np
import pytest

from vinenav.hardware.realsense import (
    CameraError,
    frame_message,
    import_realsense,
    open_cameras,
    parse_assignment,
)


def fake_rs(connected: list[str], depth_scale: float = 0.001):
    rs = types.SimpleNamespace()
    rs.camera_info = types.SimpleNamespace(serial_number="serial_number")
    rs.stream = types.SimpleNamespace(color="color", depth="depth")
    rs.format = types.SimpleNamespace(rgb8="rgb8", z16="z16")
    rs.frame_metadata_value = types.SimpleNamespace(actual_exposure="exposure")
    started = []

    class Dev:
        def __init__(self, s):
            self.s = s

        def get_info(self, _):
            return self.s

    class Config:
        def __init__(self):
            self.dev, self.streams = None, []

        def enable_device(self, s):
            self.dev = s

        def enable_device_from_file(self, f, repeat_playback=False):
            self.dev = f

        def enable_stream(self, *a):
            self.streams.append(a)

    class Frame:
        def __init__(self, data):
            self.data = data

        def __bool__(self):
            return True

        def get_data(self):
            return self.data

        def supports_frame_metadata(self, key):
            return key == "exposure"

        def get_frame_metadata(self, key):
            return 8500

    class Aligned:
        def get_color_frame(self):
            return Frame(np.full((480, 640, 3), 7, np.uint8))

        def get_depth_frame(self):
            return Frame(np.full((480, 640), 25000, np.uint16))

    class Pipeline:
        def start(self, cfg):
            started.append(cfg)
            intr = types.SimpleNamespace(width=640, height=480, fx=615.2, fy=615.9, ppx=321.0, ppy=239.5)
            vsp = types.SimpleNamespace(get_intrinsics=lambda: intr)
            sensor = types.SimpleNamespace(get_depth_scale=lambda: depth_scale)
            dev = types.SimpleNamespace(first_depth_sensor=lambda: sensor,
                                        as_playback=lambda: types.SimpleNamespace(set_real_time=lambda _: None))
            return types.SimpleNamespace(get_stream=lambda _: types.SimpleNamespace(as_video_stream_profile=lambda: vsp),
                                         get_device=lambda: dev)

    rs.context = lambda: types.SimpleNamespace(query_devices=lambda: [Dev(s) for s in connected])
    rs.config, rs.pipeline = Config, Pipeline
    rs.align = lambda _: types.SimpleNamespace(process=lambda frames: Aligned())
    rs.started = started
    return rs


def test_cameras_are_picked_by_serial_with_the_device_intrinsics():
    rs = fake_rs(["111", "222", "333"])
    streams = open_cameras({"front": "222", "back": "333"}, rs=rs)
    assert [s.camera for s in streams] == ["front", "back"]
    assert [c.dev for c in rs.started] == ["222", "333"]
    assert ("color", 640, 480, "rgb8", 15) in rs.started[0].streams and ("depth", 640, 480, "z16", 15) in rs.started[0].streams
    k = streams[0].intrinsics
    assert (k.fx, k.cx, k.cy) == (615.2, 321.0, 239.5)
    msg = frame_message(streams[0], None, 123)
    assert msg.camera == "front" and msg.stamp_ns == 123 and msg.exposure_us == 8500
    assert msg.rgb.array().shape == (480, 640, 3) and msg.depth.array()[0, 0] == 25000  # mm at scale 0.001


def test_depth_in_other_units_becomes_millimetres():
    rs = fake_rs(["111"], depth_scale=0.0001)  # 0.1 mm units
    (s,) = open_cameras({"front": "111"}, rs=rs)
    assert frame_message(s, None, 0).depth.array()[0, 0] == 2500


def test_a_missing_camera_is_named_with_what_is_connected():
    with pytest.raises(CameraError, match=r"camera back \(serial 999\) is not connected; connected: 111"):
        open_cameras({"front": "111", "back": "999"}, rs=fake_rs(["111"]))


def test_bad_assignments_and_missing_package_say_what_to_do():
    assert parse_assignment("front=1,left=2", "serial") == {"front": "1", "left": "2"}
    with pytest.raises(CameraError, match="CAMERA=SERIAL"):
        parse_assignment("top=1", "serial")
    try:
        import pyrealsense2  # noqa: F401
    except ImportError:
        with pytest.raises(CameraError, match="pip install"):
            import_realsense()
