"""``vinenav bench import``: how fast ``vinenav import`` converts a RealSense-layout RGB-D bag.

A rosbag2 MCAP bag is written first (not timed): ``--bag-seconds`` (default 20) of 15 Hz colour
(rgb8) and aligned depth (16UC1) at 640x480 with their CameraInfo, 10 Hz INSPVA and NavSatFix,
50 Hz odometry. Then, in the same process, ``--runs`` times each (default 3; the median):
- read_bag_s: the baseline, reading and deserializing every message of the bag (``rosbags``);
- import_s: the whole of ``vinenav import`` (deserialize, pair colour and depth, convert, encode,
  write the vinenav recording).
``realtime_factor`` is the bag's duration over the median import time (above 1: faster than
real time). The conversion streams (memory does not grow with the bag), so a 10-minute bag
(``--bag-seconds 600 --runs 1``, 13 GB) converts at the same rate. The last line printed is one JSON object.
"""

from __future__ import annotations

import json
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def write_bag(path: Path, seconds: float, width: int = 640, height: int = 480) -> int:
    """A RealSense + NovAtel layout bag of ``seconds``; returns its message count."""
    from schemas import Intrinsics
    from vinenav.recording.rosexport import _Bag, _camera_info, _image, _twist

    b = _Bag(path, "mcap")
    intr = Intrinsics(width=width, height=height, fx=615.0, fy=615.0, cx=319.5, cy=239.5)
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    mm = rng.integers(300, 9000, (height, width), dtype=np.uint16)
    t0 = 1_700_000_000_000_000_000
    with b.w:
        for k in range(int(seconds * 50)):
            t = t0 + k * 20_000_000
            if (k * 15) // 50 != ((k - 1) * 15) // 50 or k == 0:  # 15 Hz
                b.put("/camera/color/camera_info", _camera_info(b, t, "camera_color_optical_frame", intr), t)
                b.put("/camera/color/image_raw", _image(b, t, "camera_color_optical_frame", rgb, "rgb8"), t)
                b.put("/camera/aligned_depth_to_color/image_raw", _image(b, t, "camera_color_optical_frame", mm, "16UC1"),
                      t + 5_000_000)
            if k % 5 == 0:  # 10 Hz
                st = b.InertialSolutionStatus(status=3)
                nov = b.Oem7Header(message_name="INSPVA", message_id=507, message_type=0, sequence_number=k,
                                   time_status=180, gps_week_number=2290, gps_week_milliseconds=k * 20)
                b.put("/novatel/oem7/inspva", b.INSPVA(header=b.header(t, "gps"), nov_header=nov, latitude=44.0,
                                                       longitude=7.5, height=300.0, north_velocity=0.5, east_velocity=0.0,
                                                       up_velocity=0.0, roll=0.0, pitch=0.0, azimuth=0.0, status=st), t)
            q = b.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
            pose = b.PoseWithCovariance(pose=b.Pose(position=b.Point(x=0.0, y=0.0, z=0.0), orientation=q),
                                        covariance=np.zeros(36))
            tw = b.TwistWithCovariance(twist=_twist(b, 0.5, 0.0), covariance=np.zeros(36))
            b.put("/odom", b.Odometry(header=b.header(t, "odom"), child_frame_id="base_link", pose=pose, twist=tw), t)
    return sum(b.report.written.values())


def _read(path: Path) -> float:
    from rosbags.highlevel import AnyReader

    from vinenav.recording.rosimport import typestore

    t0 = time.perf_counter()
    with AnyReader([path], default_typestore=typestore()) as r:
        for conn, _, raw in r.messages():
            r.deserialize(raw, conn.msgtype)
    return time.perf_counter() - t0


def main(seconds: float = 20.0, runs: int = 3) -> int:
    from schemas import RGBD_TOPIC
    from vinenav.recording.rosimport import import_bags

    tmp = Path(tempfile.mkdtemp(prefix="vinenav-bench-import-"))
    try:
        bag = tmp / "drive"
        print(f"bench import: writing {seconds:g} s of a 640x480 RealSense + NovAtel bag (not timed)", file=sys.stderr,
              flush=True)
        n = write_bag(bag, seconds)
        size = sum(p.stat().st_size for p in bag.rglob("*") if p.is_file())
        reads, imports = [], []
        for k in range(max(1, runs)):
            reads.append(_read(bag))
            out = tmp / f"run{k}.mcap"
            t0 = time.perf_counter()
            rep = import_bags([str(bag)], str(out), progress=False)
            imports.append(time.perf_counter() - t0)
            frames = rep.converted.get(RGBD_TOPIC.key(cam="front"), 0)
            out.unlink()
            print(f"  run {k + 1}: read {reads[-1]:.1f} s, import {imports[-1]:.1f} s ({frames} RGB-D frames)",
                  file=sys.stderr, flush=True)
        res = {"bench": "import", "bag_s": seconds, "runs": len(imports), "messages": n, "bag_mb": round(size / 1e6, 1),
               "rgbd_frames": frames, "read_bag_s": round(statistics.median(reads), 2),
               "import_s": round(statistics.median(imports), 2),
               "realtime_factor": round(seconds / statistics.median(imports), 2),
               "import_over_read": round(statistics.median(imports) / statistics.median(reads), 2)}
        print(json.dumps(res))
        return 0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
