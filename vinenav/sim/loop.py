"""The simulator's loop as a service runs it: the ticks in lockstep or real time, the cameras
rendered for whoever listens, the commands (stale ones stop the base; an e-stop holds it), and
the faults on purpose (``--fault KIND@START:SECONDS``: ``frames-stop``, ``depth-zero``, ``blind``,
``dgps-loss``, ``gnss-jump``; START seconds of sim time or ``end-M`` metres before a lane end).

``services/sim`` (``vinenav sim run``) runs :func:`run_sim` on Zenoh; the in-process stack
(``launcher/inprocess.py``), the benchmarks and the tests run it on an in-memory bus.
"""

from __future__ import annotations

import asyncio
import logging
import math
from dataclasses import dataclass

from schemas import (
    CAMERAS,
    CLOCK,
    CMD_VEL,
    DGPS,
    NAV_STATE,
    RGBD_TOPIC,
    SIM_EVENT,
    CmdVel,
    SimEvent,
)
from vinenav.runtime import Bus, MonotonicClock
from vinenav.runtime.estop import StopGuard
from vinenav.sim.core import CAMERA_HZ, Simulator, lane_index

log = logging.getLogger("vinenav.sim")

CMD_TIMEOUT_S = 0.5


FAULTS = ("frames-stop", "depth-zero", "blind", "dgps-loss", "gnss-jump")


@dataclass
class ScheduledFault:
    kind: str
    start_s: float  # sim time; inf until a lane-end trigger fires
    end_s: float
    before_end_m: float | None = None  # triggered this far before a lane end instead of at a time
    seconds: float = 0.0


def parse_faults(items: list[str] | None) -> list[ScheduledFault]:
    """``["frames-stop@20:2", "gnss-jump@end-15:30"]`` -> faults; ValueError naming a bad item."""
    out = []
    for it in items or []:
        kind, _, when = it.partition("@")
        start, _, dur = when.partition(":")
        before = None
        try:
            d = float(dur)
            if start.startswith("end-"):
                before, t0 = float(start[4:].rstrip("m")), math.inf
            else:
                t0 = float(start)
        except ValueError:
            t0 = d = -1.0
        if kind not in FAULTS or t0 < 0 or d <= 0 or (before is not None and before <= 0):
            raise ValueError(f"--fault {it!r}: expected KIND@START:SECONDS with KIND one of {', '.join(FAULTS)} "
                             "and START seconds or end-METRES (before a lane end)")
        out.append(ScheduledFault(kind, t0, t0 + d, before, d))
    return out


def _faulty(faults: list[ScheduledFault], kind: str, t_s: float) -> bool:
    return any(f.kind == kind and f.start_s <= t_s < f.end_s for f in faults)


def to_lane_end_m(sim: Simulator) -> float | None:
    """The robot's true distance to the end of its lane it faces; None outside the lanes."""
    st = sim.base.state
    x, y = sim.field.to_field(st.e, st.n)
    if int(sim.field.lane_at(x, y)) < 0:
        return None
    forward = math.cos(st.yaw - sim.field.yaw) > 0
    return float(sim.spec.line_length_m - x if forward else x)


def _arm(faults: list[ScheduledFault], sim: Simulator, publish) -> None:
    """Start the lane-end faults whose distance has come."""
    for f in faults:
        if f.before_end_m is None or f.start_s != math.inf:
            continue
        d = to_lane_end_m(sim)
        if d is not None and d <= f.before_end_m:
            f.start_s, f.end_s = sim.now_ns / 1e9, sim.now_ns / 1e9 + f.seconds
            log.info("fault %s from t=%.1f s for %.0f s (%.1f m before the lane end)", f.kind, f.start_s, f.seconds, d)
            publish(SIM_EVENT, {}, SimEvent(stamp_ns=sim.now_ns, frame_id="enu", kind="note",
                                            detail=f"fault {f.kind} {d:.1f} m before the lane end",
                                            x_m=sim.base.state.e, y_m=sim.base.state.n))


def _zero_depth(f):
    import numpy as np

    from schemas import Image

    z = np.zeros((f.depth.height, f.depth.width), np.uint16)
    return f.model_copy(update={"depth": Image.from_array(z, "16UC1")})


def _blinded(f):
    """The frame of a covered lens: colour and depth all zero."""
    import numpy as np

    from schemas import Image

    rgb = np.zeros((f.rgb.height, f.rgb.width, 3), np.uint8)
    return _zero_depth(f).model_copy(update={"rgb": Image.from_array(rgb, "rgb8")})


def _jumped(msg, sim, east_m: float = 10.0):
    enu = sim.dgps.enu
    e, n, u = enu.to_enu(msg.lat_deg, msg.lon_deg, msg.alt_m or 0.0)
    lat, lon, _ = enu.to_geodetic(e + east_m, n, u)
    return msg.model_copy(update={"lat_deg": float(lat), "lon_deg": float(lon)})


class _SimLoop:
    """The simulator's publishers and subscriptions, and what one tick needs of them."""

    def __init__(self, bus: Bus, sim: Simulator, mode: str, always_cams: tuple[str, ...], faults: list[ScheduledFault],
                 deadman_s: float | None = None):
        self.bus, self.sim, self.mode, self.always_cams, self.faults = bus, sim, mode, always_cams, faults
        self.guard, self.stopped_why = StopGuard(bus, deadman_s, "simulator"), ""
        self.lockstep = mode == "lockstep"
        self.services = bus.watch_services() if mode == "realtime" else None
        self.stopped_for_planner = False
        self.pubs: dict = {}
        self.frames = {c: bus.publisher(RGBD_TOPIC, cam=c) for c in CAMERAS}
        self.cmd_sub = bus.subscribe(CMD_VEL, depth=16)
        self.nav_sub = bus.subscribe(NAV_STATE)
        self.wall = MonotonicClock()  # real-time pacing only; never reaches the messages
        self.cmd = CmdVel()
        self.covered_ns = -1
        self.cmd_wall = -1e18
        self.active: set[str] = set(always_cams)
        self.first: tuple[str, ...] = ()  # the cameras nav/state names, in its order
        self.start_wall = self.wall.now_ns()
        self.waited_log = 0.0
        self.skipped = 0  # realtime: ticks whose frames were dropped to keep up

    def publish(self, topic, params, msg) -> None:
        key = (topic.pattern, tuple(sorted(params.items())))
        pub = self.pubs.get(key)
        if pub is None:
            pub = self.pubs[key] = self.bus.publisher(topic, **params)
        pub.publish(msg)

    def render(self) -> None:
        """This tick's frames of the cameras someone needs (``nav/state`` names them, or listens)."""
        sim, faults = self.sim, self.faults
        nav = self.nav_sub.poll()
        if nav is not None:
            self.active = set(nav.active_cameras) | set(self.always_cams)
            self.first = tuple(nav.active_cameras)
            sim.nav_lane = lane_index(nav.lane_id)
            sim.nav_forward = nav.lane_forward
        cams = [c for c in CAMERAS if c in self.active or self.frames[c].matching] if sim.renders else []
        # the cameras the robot steers by first, in the order nav/state names them (the one in use
        # first): their frames go out before the others are rendered
        cams.sort(key=lambda c: self.first.index(c) if c in self.first else len(self.first) + CAMERAS.index(c))
        t_s = sim.now_ns / 1e9
        if cams and _faulty(faults, "frames-stop", t_s):
            cams = []
        if cams and not self.lockstep and self.wall.now_ns() - (self.start_wall + sim.tick_ns(sim.k)) > sim.tick_ns(1):
            # more than a tick behind real time: drop this tick's frames (a camera on a busy bus drops
            # frames too) so that physics, clock and odometry keep their rate and the base its commands
            self.skipped += 1
            cams = []
        # in real time each camera's frame goes out as soon as it is ready (the path of the one in
        # use comes sooner); in lockstep the planner waits for them all, and perception takes them
        # in one call
        for f in (sim.frames(cams) if self.lockstep else sim.frame_stream(cams)) if cams else []:
            if f.camera in ("front", "back") and _faulty(faults, "blind", t_s):
                f = _blinded(f)
            self.frames[f.camera].publish(_zero_depth(f) if _faulty(faults, "depth-zero", t_s) else f)

    async def lockstep_command(self) -> tuple[float, float]:
        """The command covering this tick, waited for (the clock said again every 0.5 s)."""
        sim, tick_ns = self.sim, self.sim.now_ns
        t_wait = self.wall.now_ns()
        while self.covered_ns < tick_ns:
            try:
                self.cmd = await asyncio.wait_for(self.cmd_sub.recv(), 0.5)
                self.covered_ns = max(self.covered_ns, self.cmd.ref_stamp_ns)
            except TimeoutError:
                # a controller that joined late never saw this tick: say it again
                self.publish(CLOCK, {}, sim.clock_msg(lockstep=self.lockstep))
                waited = (self.wall.now_ns() - t_wait) / 1e9
                if waited - self.waited_log >= 5.0:
                    self.waited_log = waited
                    log.info("lockstep: waiting for a cmd_vel covering tick %d (%.0f s)", sim.k, waited)
        self.waited_log = 0.0
        await asyncio.sleep(0)  # let in-process peers run even when the command was already there
        return self.held((self.cmd.linear_mps, self.cmd.angular_radps) if self.cmd.valid else (0.0, 0.0))

    def held(self, cmd: tuple[float, float]) -> tuple[float, float]:
        """The command as the e-stops leave it: zero (and the base braking) while one holds."""
        why = self.guard.check()
        self.sim.base.braking = bool(why)
        if why != self.stopped_why:
            self.stopped_why = why
            self.publish(SIM_EVENT, {}, SimEvent(stamp_ns=self.sim.now_ns, frame_id="enu", kind="note",
                                                 detail=f"e-stop: base stopped ({why})" if why else "e-stop released",
                                                 x_m=self.sim.base.state.e, y_m=self.sim.base.state.n))
        return (0.0, 0.0) if why else cmd

    async def realtime_command(self) -> tuple[float, float]:
        """At the tick's wall time, the newest command if fresh; none, or the planner gone: stop."""
        sim, wall = self.sim, self.wall
        due = self.start_wall + sim.tick_ns(sim.k + 1)
        await wall.sleep((due - wall.now_ns()) / 1e9)
        newest = self.cmd_sub.poll()
        if newest is not None:
            self.cmd, self.cmd_wall = newest, wall.now_ns()
        fresh = (wall.now_ns() - self.cmd_wall) / 1e9 <= CMD_TIMEOUT_S
        v, w = (self.cmd.linear_mps, self.cmd.angular_radps) if fresh and self.cmd.valid else (0.0, 0.0)
        gone = self.services is not None and self.services.lost("planner")
        if gone:
            v = w = 0.0  # the planner died: stop now, not when its last command goes stale
        if gone != self.stopped_for_planner:
            self.stopped_for_planner = gone
            self.publish(SIM_EVENT, {}, SimEvent(stamp_ns=sim.now_ns, frame_id="enu", kind="note",
                                                 detail="planner gone: base stopped" if gone else "planner back",
                                                 x_m=sim.base.state.e, y_m=sim.base.state.n))
        return self.held((v, w))

    def advance(self, v: float, w: float) -> None:
        """One tick of physics with the command, and everything due in it published."""
        sim, faults = self.sim, self.faults
        if faults:
            _arm(faults, sim, self.publish)
        for topic, params, msg in sim.tick(v, w, lockstep=self.lockstep):
            if topic is DGPS and faults:
                if _faulty(faults, "dgps-loss", msg.stamp_ns / 1e9):
                    continue
                if _faulty(faults, "gnss-jump", msg.stamp_ns / 1e9):
                    msg = _jumped(msg, sim)
            self.publish(topic, params, msg)


async def run_sim(bus: Bus, sim: Simulator, mode: str = "realtime", duration_s: float | None = None,
                  always_cams: tuple[str, ...] = (), faults: list[ScheduledFault] | None = None,
                  deadman_s: float | None = None) -> Simulator:
    if mode not in ("lockstep", "realtime"):
        raise ValueError(f"--mode must be lockstep or realtime, got {mode!r}")
    loop = _SimLoop(bus, sim, mode, always_cams, faults or [], deadman_s)
    t_end = None if duration_s is None else Simulator.tick_ns(round(duration_s * CAMERA_HZ))
    loop.publish(CLOCK, {}, sim.clock_msg(lockstep=mode == "lockstep"))
    log.info("%s: %d lanes, %s mode, %dx%d", sim.spec.name, sim.spec.lanes, mode, sim.opts.width, sim.opts.height)
    while t_end is None or sim.now_ns < t_end:
        loop.render()
        v, w = await (loop.lockstep_command() if loop.lockstep else loop.realtime_command())
        loop.advance(v, w)
        if sim.k % 150 == 0:
            s = sim.base.state
            log.info("t=%.0f s: e=%.1f n=%.1f, %d interventions%s", sim.now_ns / 1e9, s.e, s.n, len(sim.interventions),
                     f", frames of {loop.skipped} ticks dropped to keep real time" if mode == "realtime" else "")
    return sim
