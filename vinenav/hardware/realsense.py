"""Intel RealSense D435 cameras as ``cams/<cam>/rgbd`` (``pip install 'vinenav[realsense]'``).

Each camera is picked by its serial number (``--serials front=123,back=456,...``; the robot's
``compose/robot.yaml`` names them). Colour (rgb8) and depth (z16, millimetres) stream at
640x480, 15 Hz; depth is aligned to colour by librealsense (``rs.align``), so a pixel of depth
belongs to the same pixel of colour, as the simulator delivers them. The intrinsics are read
from each device's colour stream, not assumed. ``--bag FILE.bag`` plays a RealSense recording
instead of a camera (one bag per camera name: ``front=front.bag``).

``pyrealsense2`` is imported only here, when a RealSense source is asked for; without it the
service stops at start and says how to install it. A serial that is not connected stops it at
start naming the camera and listing the serials that are there.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from dataclasses import dataclass

import numpy as np

from schemas import CAMERAS, RGBD, RGBD_TOPIC, Image, Intrinsics

log = logging.getLogger("vinenav.camera")


class CameraError(RuntimeError):
    pass


def import_realsense():
    try:
        import pyrealsense2 as rs  # noqa: PLC0415 - optional, hardware only
    except ImportError:
        raise CameraError("the RealSense source needs pyrealsense2: pip install 'vinenav[realsense]' "
                          "(or pip install pyrealsense2)") from None
    return rs


def parse_assignment(text: str, what: str) -> dict[str, str]:
    """'front=123,back=456' -> {front: 123, back: 456}; CameraError naming a bad item."""
    out = {}
    for item in (t.strip() for t in text.split(",") if t.strip()):
        cam, sep, value = item.partition("=")
        if not sep or cam not in CAMERAS or not value:
            raise CameraError(f"{what} {item!r}: expected CAMERA={what.upper()} with CAMERA one of {', '.join(CAMERAS)}")
        out[cam] = value
    if not out:
        raise CameraError(f"no {what}s given")
    return out


@dataclass
class Stream:
    camera: str
    pipeline: object
    align: object
    intrinsics: Intrinsics
    depth_scale_m: float
    exposure_key: object = None  # rs.frame_metadata_value.actual_exposure


def open_cameras(serials: dict[str, str] | None = None, bags: dict[str, str] | None = None, width: int = 640,
                 height: int = 480, fps: int = 15, rs=None) -> list[Stream]:
    rs = rs or import_realsense()
    streams = []
    if serials:
        present = [d.get_info(rs.camera_info.serial_number) for d in rs.context().query_devices()]
        missing = {c: s for c, s in serials.items() if s not in present}
        if missing:
            raise CameraError("camera " + ", ".join(f"{c} (serial {s})" for c, s in missing.items()) +
                              f" is not connected; connected: {', '.join(present) or 'none'}")
    for cam, src in (serials or bags or {}).items():
        cfg = rs.config()
        if serials:
            cfg.enable_device(src)
        else:
            cfg.enable_device_from_file(src, repeat_playback=False)
        cfg.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
        cfg.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
        pipe = rs.pipeline()
        profile = pipe.start(cfg)
        if bags:
            profile.get_device().as_playback().set_real_time(True)
        col = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        scale = profile.get_device().first_depth_sensor().get_depth_scale()
        intr = Intrinsics(width=col.width, height=col.height, fx=col.fx, fy=col.fy, cx=col.ppx, cy=col.ppy)
        streams.append(Stream(cam, pipe, rs.align(rs.stream.color), intr, float(scale),
                              getattr(getattr(rs, "frame_metadata_value", None), "actual_exposure", None)))
        log.info("%s: %s, %dx%d at %d Hz, fx %.1f, depth scale %.4f m", cam, src, col.width, col.height, fps,
                 col.fx, scale)
    return streams


def frame_message(s: Stream, frames, stamp_ns: int) -> RGBD | None:
    aligned = s.align.process(frames)
    color, depth = aligned.get_color_frame(), aligned.get_depth_frame()
    if not color or not depth:
        return None
    rgb = np.asanyarray(color.get_data())
    z = np.asanyarray(depth.get_data())
    if abs(s.depth_scale_m - 0.001) > 1e-6:  # the topic carries millimetres
        z = np.clip(z.astype(np.float32) * (s.depth_scale_m / 0.001), 0, 65535).astype(np.uint16)
    exposure = 0.0
    if s.exposure_key is not None and color.supports_frame_metadata(s.exposure_key):
        exposure = float(color.get_frame_metadata(s.exposure_key))
    return RGBD(stamp_ns=stamp_ns, frame_id=f"{s.camera}_optical", camera=s.camera,
                rgb=Image.from_array(rgb, "rgb8"), depth=Image.from_array(z, "16UC1"), intrinsics=s.intrinsics,
                exposure_us=max(0.0, exposure))


async def publish_realsense(bus, streams: list[Stream], timeout_ms: int = 1000) -> None:
    """One reader thread per camera (librealsense blocks); frames stamped on arrival."""
    loop = asyncio.get_running_loop()
    pubs = {s.camera: bus.publisher(RGBD_TOPIC, cam=s.camera) for s in streams}
    stop = threading.Event()
    failed: asyncio.Future = loop.create_future()

    def reader(s: Stream) -> None:
        try:
            while not stop.is_set():
                frames = s.pipeline.wait_for_frames(timeout_ms)
                msg = frame_message(s, frames, bus.clock.now_ns())
                if msg is not None:
                    loop.call_soon_threadsafe(pubs[s.camera].publish, msg)
        except Exception as e:  # noqa: BLE001 - a camera that stops: the service stops and says which
            if not stop.is_set():
                err = CameraError(f"camera {s.camera}: {e}")  # built now: `e` is gone after this block
                loop.call_soon_threadsafe(lambda: failed.done() or failed.set_exception(err))

    threads = [threading.Thread(target=reader, args=(s,), name=f"rs-{s.camera}", daemon=True) for s in streams]
    for t in threads:
        t.start()
    try:
        await failed
    finally:
        stop.set()
        for s in streams:
            try:
                s.pipeline.stop()
            except Exception:  # noqa: BLE001
                pass
