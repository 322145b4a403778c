"""Perception as a service runs it: the cameras ``nav/state`` names active (a camera nobody
needs is not subscribed), each camera's newest frame only, and one inference thread through which
the newest frames of every camera that has one go together with the passes that judge their paths
(``PathModel.detect_many``). A frame older than ``stale_s`` when inference starts, or one marked
invalid, gives a path marked invalid (and not found). A job with other weights loads them beside
the running ones and swaps them in when ready.

``services/perception`` runs :func:`perceive` on Zenoh; the in-process stack
(``launcher/inprocess.py``) and the tests run it on an in-memory bus.
"""

from __future__ import annotations

import asyncio
import logging
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from schemas import CAMERAS, JOB, NAV_STATE, PATH, RGBD_TOPIC, DetectedPath
from vinenav.geometry.camera_model import CameraModel
from vinenav.hardware.robot import load_robot
from vinenav.model.infer import PathModel
from vinenav.model.message import SIDE_CAMERAS, path_message
from vinenav.runtime import Bus

log = logging.getLogger("vinenav.perception")


class _Perception:
    """The cameras perception serves (those ``nav/state`` names active), their newest frames and
    the one inference thread."""

    def __init__(self, bus: Bus, model: PathModel, cameras: tuple[str, ...], stale_s: float, robot_path: str | None,
                 max_hz: float | None):
        self.bus, self.model, self.stale_s, self.max_hz = bus, model, stale_s, max_hz
        self.robot = load_robot(robot_path)
        self.pubs = {c: bus.publisher(PATH, cam=c) for c in CAMERAS}
        self.subs: dict = {}
        self.tasks: dict[str, asyncio.Task] = {}
        self.cams_models: dict[tuple, CameraModel] = {}
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="infer")
        self.active = set(cameras)
        self.processed = 0
        self.last_ns: dict[str, int] = {}
        self.loading: asyncio.Future | None = None  # a job's weights being loaded

    def sync(self) -> None:
        """Subscribe to the active cameras' frames, and only to those."""
        for c in list(self.subs):
            if c not in self.active:
                self.tasks.pop(c).cancel()
                self.subs.pop(c).close()
                log.info("camera %s inactive", c)
        for c in sorted(self.active - set(self.subs)):
            if c not in self.robot.cameras:
                log.warning("camera %s is not in the robot description: ignored", c)
                continue
            self.subs[c] = self.bus.subscribe(RGBD_TOPIC, cam=c)
            self.tasks[c] = asyncio.ensure_future(self.subs[c].recv())
            log.info("camera %s active", c)

    def _invalid(self, cam: str, frame) -> bool:
        """A stale or invalid frame is answered at once with a path marked invalid."""
        age = (self.bus.clock.now_ns() - frame.stamp_ns) / 1e9
        if frame.valid and age <= self.stale_s:
            return False
        why = f"frame {'invalid' if not frame.valid else 'stale'} ({age:.2f} s old)"
        self.pubs[cam].publish(DetectedPath(stamp_ns=frame.stamp_ns, frame_id="base_link", camera=cam,
                                            ref_stamp_ns=frame.stamp_ns, valid=False, found=False, reason=why))
        log.debug("%s: %s: path marked invalid", cam, why)
        self.processed += 1
        return True

    def _camera_model(self, cam: str, frame) -> CameraModel:
        key = (cam, frame.intrinsics.width, frame.intrinsics.height, frame.intrinsics.fx, frame.intrinsics.cx)
        cm = self.cams_models.get(key)
        if cm is None:
            cm = self.cams_models[key] = CameraModel.of(frame.intrinsics, self.robot.cameras[cam])
        return cm

    async def answer(self, frames: list) -> None:
        """The paths of the newest frames ``(camera, frame)`` of the cameras that have one, all
        through the network in one call (``PathModel.detect_many``), each published."""
        todo = []
        for cam, frame in frames:
            if self.max_hz and frame.stamp_ns - self.last_ns.get(cam, -(10**18)) < 1e9 / self.max_hz:
                continue
            self.last_ns[cam] = frame.stamp_ns
            if self._invalid(cam, frame):
                continue
            rgb, depth = frame.rgb.array(), frame.depth.array()
            if frame.rgb.encoding == "bgr8":
                rgb = rgb[:, :, ::-1]
            # the calibration is of cameras looking along a lane (front, back): a side camera's
            # path is judged by the lane state machine, not by it
            todo.append((cam, frame, depth, (rgb, depth, self._camera_model(cam, frame), cam not in SIDE_CAMERAS, cam,
                                             frame.stamp_ns)))
        if not todo:
            return
        loop = asyncio.get_running_loop()
        paths = await loop.run_in_executor(self.pool, self.model.detect_many, [t[3] for t in todo])
        for (cam, frame, depth, job), (path, _) in zip(todo, paths):
            # the depth statistics (near share, standing structure) are the side cameras' turning-point cue only
            self.pubs[cam].publish(path_message(cam, frame, path, depth if cam in SIDE_CAMERAS else None, job[2]))
            self.processed += 1
            if self.processed % 150 == 0:
                j = self.model.judged
                log.info("%d frames; %s: %s, heading %.1f deg, offset %.2f m, confidence %.2f%s; paths judged whole "
                         "%d, with one pass made %d, on held passes %d", self.processed, cam, "found" if path.found else "no path",
                         np.degrees(path.heading_rad), path.offset_m, path.confidence,
                         "" if path.p_right is None else f", p_right {path.p_right:.2f}", j["whole"], j["part"], j["held"])

    def close(self) -> None:
        if self.loading is not None:
            self.loading.cancel()
        for t in self.tasks.values():
            t.cancel()
        for s in self.subs.values():
            s.close()
        self.pool.shutdown(wait=False)


async def _new_weights(per: _Perception, job, loader) -> None:
    """A job started with other weights: loaded beside the running ones (on a thread of their
    own: exporting and quantizing new weights takes about 25 s, and the running ones go on
    answering frames meanwhile), swapped in when ready; weights that do not load leave the old."""
    if not job.weights or loader is None:
        return
    loop = asyncio.get_running_loop()
    try:
        model = await loop.run_in_executor(None, loader, job.weights)
    except Exception as e:  # noqa: BLE001 - a bad file from the base station must not stop perception
        log.error("job from %s: weights %s not loaded (%s): the running ones stay", job.source or "unnamed",
                  job.weights, e)
        return
    per.model = model
    log.info("job from %s: now running %s%s", job.source or "unnamed", model.weights.name,
             "" if model.calibration is None else f" (calibrated, floor {model.calibration.floor:.2f})")


async def perceive(bus: Bus, model: PathModel, cameras: tuple[str, ...] = ("front",), stale_s: float = 0.3,
                   robot_path: str | None = None, max_frames: int | None = None, max_hz: float | None = None,
                   loader=None) -> int:
    """Runs until cancelled (or ``max_frames`` frames answered); returns how many were.
    ``max_hz``: answer at most this many frames per second and camera (a starved perception,
    for the fault suite; the frames in between are dropped). ``loader(weights)``: how a job's
    weights (``job/command`` start) are loaded."""
    per = _Perception(bus, model, cameras, stale_s, robot_path, max_hz)
    nav, jobs = bus.subscribe(NAV_STATE), bus.subscribe(JOB, depth=JOB.depth)
    nav_task, job_task = asyncio.ensure_future(nav.recv()), asyncio.ensure_future(jobs.recv())
    per.sync()
    try:
        while max_frames is None or per.processed < max_frames:
            done, _ = await asyncio.wait([nav_task, job_task, *per.tasks.values()], return_when=asyncio.FIRST_COMPLETED)
            if job_task in done:
                job = job_task.result()
                job_task = asyncio.ensure_future(jobs.recv())
                if job.action == "start":
                    # loaded beside the running loop: frames are answered meanwhile
                    per.loading = asyncio.ensure_future(_new_weights(per, job, loader))
            if nav_task in done:
                state = nav_task.result()
                nav_task = asyncio.ensure_future(nav.recv())
                if set(state.active_cameras) != per.active:
                    per.active = set(state.active_cameras)
                    per.sync()
            ready = []
            for cam, t in list(per.tasks.items()):
                if t not in done:
                    continue
                ready.append((cam, per.subs[cam].poll() or t.result()))  # a frame that arrived meanwhile replaces it
                per.tasks[cam] = asyncio.ensure_future(per.subs[cam].recv())
            if ready:
                await per.answer(ready)
    finally:
        nav_task.cancel()
        job_task.cancel()
        per.close()
    return per.processed
