"""``vinenav bench annotate``: how fast ``vinenav annotate`` labels a 640x480 RTK drive.

A drive down the crt preset's first lane with heading excursions is recorded first (not timed),
then, in the same process:
- read_frames_per_s: the baseline, reading and decoding the recording's front frames only;
- frames_per_s: the whole of ``annotate`` (both passes over the recording, labels, shards and
  index written), every frame (stride 1), labels at the heatmap resolution (320x240);
- frames_per_s_full_label: the same with labels at 640x480;
- label_only_frames_per_s: pose, projection and heatmap of one frame, no I/O.
Medians of three runs. The last line printed is one JSON object.
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
import time
from pathlib import Path


def _read(path: Path) -> float:
    from schemas import RGBD_TOPIC, decode
    from vinenav.recording.mcapio import read_messages

    key = RGBD_TOPIC.key(cam="front")
    t0 = time.perf_counter()
    n = 0
    for m in read_messages(path):
        if m.key == key:
            f = decode(m.key, m.payload)
            f.rgb.array()
            f.depth.array()
            n += 1
    return n / (time.perf_counter() - t0)


def main(seconds: float = 30.0) -> int:
    from schemas import RTK, decode
    from vinenav.autonomy.rtk_follower import FollowerParams
    from vinenav.geometry.camera_model import CameraModel
    from vinenav.hardware.robot import load_robot
    from vinenav.learning.annotate import (
        HeatmapRenderer,
        LabelParams,
        PoseTrack,
        SplitRule,
        annotate,
        build_lanes,
        label_frame,
    )
    from vinenav.learning.drives import drive_and_record
    from vinenav.mapping.fieldmap import load_field_map
    from vinenav.recording.mcapio import read_messages
    from vinenav.sim.spec import load_spec

    tmp = Path(tempfile.mkdtemp(prefix="vinenav-bench-annotate-"))
    try:
        rec = tmp / "run.mcap"
        print(f"bench annotate: recording {seconds:g} s of the crt preset at 640x480 (not timed)", file=sys.stderr, flush=True)
        got = drive_and_record(load_spec("crt"), rec, seconds, ["L1"], params=FollowerParams(excursion_every_m=8.0))
        print(f"  {got['frames']} frames, {got['excursions']} heading excursions", file=sys.stderr, flush=True)
        field = tmp / "field.geojson"
        runs_read, runs_ann, runs_full = [], [], []
        for k in range(3):
            runs_read.append(_read(rec))
            for scale, runs in ((0.5, runs_ann), (1.0, runs_full)):
                out = tmp / f"ds{k}_{scale}"
                t0 = time.perf_counter()
                r = annotate(str(rec), str(field), str(out), split=SplitRule(), stride=1, label_scale=scale)
                runs.append(r.written / (time.perf_counter() - t0))
                shutil.rmtree(out)
        # label only: pose, projection, heatmap
        robot = load_robot()
        fm = load_field_map(field)
        fixes = [decode(m.key, m.payload) for m in read_messages(rec) if m.key == RTK.key()]
        p = LabelParams()
        track = PoseTrack.from_fixes(fixes, fm.enu, robot.ins.position, p.max_gap_s, p.max_std_m, p.smooth_s)
        lanes = build_lanes(fm, track)
        from vinenav.sim.world import sim_intrinsics

        cam = CameraModel.of(sim_intrinsics(robot, 640, 480), robot.cameras["front"])
        heat = HeatmapRenderer(320, 240, p.sigma_for(320), 640, 480)
        ts = track.t_ns[5:-5]
        t0 = time.perf_counter()
        for t in ts:
            pose = track.at(int(t))
            heat.render(label_frame(cam, lanes, pose[0], pose[1], p).pieces)
        label_only = len(ts) / (time.perf_counter() - t0)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    med = lambda xs: sorted(xs)[len(xs) // 2]  # noqa: E731
    fps, read_fps, full = med(runs_ann), med(runs_read), med(runs_full)
    print(f"  annotate: {fps:.0f} frames/s (labels 320x240), {full:.0f} frames/s (labels 640x480); "
          f"reading and decoding alone: {read_fps:.0f} frames/s; label only: {label_only:.0f} frames/s",
          file=sys.stderr, flush=True)
    print(json.dumps({"bench": "annotate", "width": 640, "height": 480, "frames": got["frames"],
                      "frames_per_s": round(fps, 1), "frames_per_s_full_label": round(full, 1),
                      "read_frames_per_s": round(read_fps, 1), "ratio_to_read": round(fps / read_fps, 3),
                      "label_only_frames_per_s": round(label_only, 1)}), flush=True)
    return 0
