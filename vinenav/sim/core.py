"""The simulator without messaging: world, base, receivers, cameras and interventions advanced
tick by tick. ``tick(v, omega)`` returns everything due in that tick as (topic, params, message);
the service (main.py) publishes it. Deterministic for a given spec, seed and command sequence.

Timing: a tick is one camera period (15 Hz). The base is integrated at 150 Hz; odometry is due
at 50 Hz, both receivers at 10 Hz, ``base/status`` at 1 Hz, ``clock`` and ``sim/truth`` every tick.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass

import mujoco
import numpy as np

from schemas import (
    BASE_STATUS,
    CAMERAS,
    CLOCK,
    DGPS,
    ODOM,
    RGBD,
    RGBD_TOPIC,
    RTK,
    SIM_EVENT,
    SIM_TRUTH,
    BaseStatus,
    Image,
    Odometry,
    SimClock,
    SimEvent,
    SimTruth,
    Topic,
)
from vinenav.hardware.robot import RobotDescription, load_robot
from vinenav.sim.field import Field
from vinenav.sim.monitor import Monitor
from vinenav.sim.pose import quat_from_rpy
from vinenav.sim.receivers import DgpsReceiver, RtkReceiver
from vinenav.sim.skid_steer import DiffDriveBase
from vinenav.sim.spec import VineyardSpec
from vinenav.sim.world import build_mjcf, sim_intrinsics

CAMERA_HZ = int(RGBD_TOPIC.rate_hz)  # a tick: one camera period, the registry's rate
SUBSTEPS = 10  # 150 Hz base integration
ODOM_EVERY = 3  # substeps: 50 Hz
GNSS_EVERY = 15  # 10 Hz
STATUS_EVERY = 150  # 1 Hz

Out = tuple[Topic, dict, object]


@dataclass
class SimOptions:
    width: int = 640
    height: int = 480
    seed: int | None = None  # noise seed; default: the spec's seed
    start_lane: int = 0
    start_x_m: float = 1.0  # along the lane from its start
    lane_departure_m: float = 0.6
    stall_s: float = 20.0
    depth_noise: bool = True


class Simulator:
    def __init__(self, spec: VineyardSpec, opts: SimOptions | None = None, robot: RobotDescription | None = None,
                 render: bool = True):
        self.spec = spec
        self.opts = opts or SimOptions()
        self.robot = robot or load_robot()
        self.field = Field(spec)
        seed = spec.seed if self.opts.seed is None else self.opts.seed
        e, n = self.field.to_enu(self.opts.start_x_m, self.field.lane_center_y(self.opts.start_lane))
        self.base = DiffDriveBase(self.robot, self.field, float(e), float(n), self.field.yaw,
                                  np.random.default_rng(seed + 7001))
        self.rtk = RtkReceiver(self.field.enu, np.random.default_rng(seed + 7002), lever_m=self.robot.ins.position)
        self.dgps = DgpsReceiver(self.field.enu, np.random.default_rng(seed + 7003))
        self.monitor = Monitor(self.field, self.robot, self.opts.lane_departure_m, self.opts.stall_s)
        self.k = 0  # tick index
        self._latest: dict[str, int] = {}  # key -> stamp of the newest sample published
        self.substep = 0
        self.nav_lane: int | None = None
        self.nav_forward: bool | None = None  # the way nav/state says that lane is driven
        self.interventions: list[SimEvent] = []
        self._model = self._data = self._renderer = None
        self._depth_noise = None
        self._noise_seed = seed + 7004
        self._post = None
        self._look = None  # camera effects (effects.py), made with the first frame
        self._fx_rng = np.random.default_rng(seed + 7005)
        self._last_frame_ns: dict[str, int] = {}
        if render:
            self._build_world()
        self.intrinsics = sim_intrinsics(self.robot, self.opts.width, self.opts.height)

    # ------------------------------------------------------------ world and cameras
    def _build_world(self) -> None:
        from vinenav.sim.render import RGBDRenderer

        self._model = mujoco.MjModel.from_xml_string(build_mjcf(self.field, self.robot, self.opts.width, self.opts.height))
        self._data = mujoco.MjData(self._model)
        self._renderer = RGBDRenderer(self._model, self.opts.width, self.opts.height)

    def _sync_pose(self) -> None:
        s = self.base.state
        self._data.mocap_pos[0] = [s.e, s.n, s.z]
        self._data.mocap_quat[0] = quat_from_rpy(s.roll, s.pitch, s.yaw)
        mujoco.mj_kinematics(self._model, self._data)
        mujoco.mj_camlight(self._model, self._data)

    @property
    def renders(self) -> bool:
        return self._renderer is not None

    def frames(self, cams: list[str]) -> list[RGBD]:
        """RGB-D of the given cameras at the current tick's time."""
        return list(self.frame_stream(cams))

    def frame_stream(self, cams: list[str]) -> Iterator[RGBD]:
        """``frames`` one camera at a time, each given as soon as it is ready (the next one's render
        overlapping its post-processing), so that a publisher sends the first camera's frame
        before the last one is rendered; the same frames, in the same order."""
        if self._renderer is None:
            raise RuntimeError("this simulator was built without rendering")
        from vinenav.sim.render import (
            DepthNoise,  # loads the GL stack: only when rendering
        )

        if self._depth_noise is None and self.opts.depth_noise:
            self._depth_noise = DepthNoise((self.opts.height, self.opts.width), np.random.default_rng(self._noise_seed))
        self._sync_pose()
        if self._post is None:
            from concurrent.futures import ThreadPoolExecutor

            # depth post-processing (numpy, GIL released) of one camera overlaps the next render
            self._post = ThreadPoolExecutor(max_workers=1, thread_name_prefix="depth")
        cfx, dfx = self.spec.camera_effects, self.spec.depth_effects
        if self._look is None and cfx.active:
            from vinenav.sim.effects import CameraLook

            self._look = CameraLook(cfx, (self.opts.height, self.opts.width), self.intrinsics.fy, self._fx_rng)
        s = self.base.state
        # the depth noise drawn in the cameras' fixed order, whatever the order they render in
        fixed = sorted(cams, key=lambda c: CAMERAS.index(c) if c in CAMERAS else len(CAMERAS))
        noises = {c: self._depth_noise.sample() for c in fixed} if self._depth_noise is not None else {}
        pending: deque = deque()
        for cam in cams:
            rgb, z = self._renderer.render(self._data, cam)
            noise = noises.get(cam)
            dt = (self.now_ns - self._last_frame_ns.get(cam, self.now_ns - self.tick_ns(1))) / 1e9
            self._last_frame_ns[cam] = self.now_ns
            pending.append((cam, self._post.submit(self._post_process, cam, rgb, z, noise, dt, s.omega, abs(s.v),
                                                   cfx.active, dfx)))
            if cam == cams[0] or len(pending) > 1:  # the first at once; then the one before, post-processed
                yield self._frame(*pending.popleft())  # while this one rendered
        while pending:
            yield self._frame(*pending.popleft())

    def _frame(self, cam: str, fut) -> RGBD:
        rgb, depth = fut.result()
        return RGBD(stamp_ns=self.now_ns, frame_id=f"{cam}_optical", camera=cam,
                    rgb=Image.from_array(rgb, "rgb8", copy=False),
                    depth=Image.from_array(depth, "16UC1", copy=False), intrinsics=self.intrinsics)

    def _post_process(self, cam, rgb, z, noise, dt, omega, speed, colour_fx, dfx):
        """Depth to the driver's millimetres and the spec's camera and depth effects (worker
        thread, in submission order: deterministic)."""
        from vinenav.sim.effects import depth_artefacts
        from vinenav.sim.render import depth_to_mm

        depth = depth_to_mm(z, noise, self.robot.depth_max_m, noise_k=dfx.noise_k)
        if dfx.active:
            depth_artefacts(depth, rgb, dfx, self._fx_rng)
        if colour_fx:
            rgb = self._look.apply(cam, rgb, dt, omega, speed)
        return rgb, depth

    # ------------------------------------------------------------ time
    @staticmethod
    def tick_ns(k: int) -> int:
        return round(k * 1e9 / CAMERA_HZ)

    @property
    def now_ns(self) -> int:
        return self.tick_ns(self.k)

    def clock_msg(self, lockstep: bool = False) -> SimClock:
        return SimClock(stamp_ns=self.now_ns, tick=self.k, step_ns=self.tick_ns(self.k + 1) - self.now_ns,
                        inputs_ns=dict(self._latest), lockstep=lockstep)

    # ------------------------------------------------------------ stepping
    def tick(self, v: float, omega: float, lockstep: bool = False) -> list[Out]:
        """Advance one camera period under command (v, omega); returns what fell due, the
        messages stamped with the sim time they belong to. The next tick's frames come from
        ``frames()`` after this returns."""
        out: list[Out] = []
        t0, t1 = self.now_ns, self.tick_ns(self.k + 1)
        dt = (t1 - t0) / 1e9 / SUBSTEPS
        for i in range(SUBSTEPS):
            s = self.base.step(v, omega, dt)
            self.substep += 1
            t = t0 + round((i + 1) * (t1 - t0) / SUBSTEPS)
            if self.substep % ODOM_EVERY == 0:
                out.append((ODOM, {}, Odometry(stamp_ns=t, frame_id="odom", linear_mps=(s.left_mps + s.right_mps) / 2,
                                               angular_radps=(s.right_mps - s.left_mps) / self.robot.track_m,
                                               x_m=s.odom_x, y_m=s.odom_y, yaw_rad=s.odom_yaw,
                                               left_wheel_mps=s.left_mps, right_wheel_mps=s.right_mps,
                                               left_travel_m=s.left_travel_m, right_travel_m=s.right_travel_m)))
            if self.substep % GNSS_EVERY == 0:
                out.append((RTK, {}, self.rtk.fix(s, t)))
                out.append((DGPS, {}, self.dgps.fix(s, t)))
            if self.substep % STATUS_EVERY == 0:
                out.append((BASE_STATUS, {}, BaseStatus(stamp_ns=t, battery_v=25.8, battery_pct=90.0)))
        self.k += 1
        s = self.base.state
        ev = self.monitor.check(s, self.now_ns, self.nav_lane, self.nav_forward)
        if ev is not None:
            msg = SimEvent(stamp_ns=self.now_ns, frame_id="enu", kind="intervention",
                           detail=f"{ev.kind}: {ev.detail}", x_m=ev.e, y_m=ev.n)
            self.interventions.append(msg)
            out.append((SIM_EVENT, {}, msg))
            self.base.place(*ev.reset_to)
            s = self.base.state
        out.append((SIM_TRUTH, {}, SimTruth(stamp_ns=self.now_ns, frame_id="enu", x_m=s.e, y_m=s.n, z_m=s.z,
                                             roll_rad=s.roll, pitch_rad=s.pitch, yaw_rad=s.yaw,
                                             linear_mps=s.v, angular_radps=s.omega)))
        for topic, params, msg in out:
            self._latest[topic.key(**params)] = msg.stamp_ns
        out.append((CLOCK, {}, SimClock(stamp_ns=self.now_ns, tick=self.k, step_ns=t1 - t0, lockstep=lockstep,
                                        inputs_ns=dict(self._latest))))
        return out

    def close(self) -> None:
        if self._post is not None:
            self._post.shutdown(wait=True)
            self._post = None
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def lane_index(lane_id: str) -> int | None:
    """'L3' -> 2 (field map ids are L<order>)."""
    if lane_id.startswith("L") and lane_id[1:].isdigit():
        return int(lane_id[1:]) - 1
    return None

