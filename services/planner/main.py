"""``vinenav planner``: the BEV controller on ``path/<cam>``, publishing ``cmd_vel``.

Inputs: ``path/front`` (the lane, from perception), ``clock`` in simulation.
Outputs: ``cmd_vel`` (``ref_stamp_ns`` = the stamp of the frame whose path it used, or of the
tick it answers in lockstep), ``nav/state`` (tracking with the front camera; the lane state
machine of the row switching takes this place later).

Lockstep (simulation): for every tick the planner waits for the path of that tick's frame
(``recv_covering``), so a run depends only on its seed. On the robot it answers every path.
Fail safe: a path not found keeps the last line and slows down; no valid path for
``--stop-after-s`` (default 3 s), or none at all yet, stops the robot and says so in
``nav/state``.
"""

from __future__ import annotations

import logging

from ...control import ControlParams, LineFilter, RateLimiter, track
from ...runtime import Bus, SteppedClock, run_service
from ...schemas import CLOCK, CMD_VEL, NAV_STATE, PATH, CmdVel, LaneState, NavState

log = logging.getLogger("vinenav.planner")


class LaneTracker:
    """The controller with its memory: the last path, since when there is none, rate limits."""

    def __init__(self, params: ControlParams | None = None, slow_after_s: float = 1.0, stop_after_s: float = 3.0,
                 fuse: bool = True):
        self.p = params or ControlParams()
        self.lim = RateLimiter(self.p)
        self.filter = LineFilter() if fuse else None
        self.slow_after_s, self.stop_after_s = slow_after_s, stop_after_s
        self.line: tuple[float, float, float] | None = None  # psi, c, curvature
        self.last_good_ns: int | None = None
        self.last_ns: int | None = None

    def step(self, path, now_ns: int, odom: tuple[float, float] | None = None) -> tuple[float, float, str]:
        """(v, omega, status) for the newest path (or None) at ``now_ns``; ``odom`` = the base's
        measured (v, omega) since the last step (default: the last command)."""
        dt = 1 / 15 if self.last_ns is None else max(1e-3, min(0.5, (now_ns - self.last_ns) / 1e9))
        self.last_ns = now_ns
        conf = 0.0
        if self.filter is not None:
            self.filter.predict(*(odom if odom is not None else (self.lim.v, self.lim.w)), dt)
        if path is not None and path.valid and path.found:
            used = True
            if self.filter is not None:
                used = self.filter.update(path.heading_rad, path.offset_m, path.confidence, path.camera)
            if used:
                self.line = (path.heading_rad, path.offset_m, path.curvature_1pm)
                self.last_good_ns = now_ns
                conf = path.confidence
        if self.filter is not None and self.line is not None and self.filter.line() is not None:
            psi, c = self.filter.line()
            self.line = (psi, c, self.line[2])
        since = float("inf") if self.last_good_ns is None else (now_ns - self.last_good_ns) / 1e9
        if self.line is None or since > self.stop_after_s:
            v, w = self.lim(0.0, 0.0, dt)
            return v, w, "no path: stopped, asking for help" if self.line is not None else "waiting for a path"
        if since > self.slow_after_s:
            conf = 0.0  # creep on the last line
        v, w = track(self.line[0], self.line[1], self.line[2], conf, self.p)
        v, w = self.lim(v, w, dt)
        return v, w, "tracking" if since <= self.slow_after_s else "path lost: slowing down"


async def plan(bus: Bus, params: ControlParams | None = None, camera: str = "front") -> None:
    paths = bus.subscribe(PATH, cam=camera)
    cmd_pub, nav_pub = bus.publisher(CMD_VEL), bus.publisher(NAV_STATE)
    sim = isinstance(bus.clock, SteppedClock)
    ticks = bus.subscribe(CLOCK, depth=4) if sim else None
    tracker = LaneTracker(params)
    last_status, last_nav_ns = None, -(10**18)
    while True:
        if ticks is not None:
            tick = await ticks.recv()
            ref = tick.stamp_ns
            path = await paths.recv_covering(ref, timeout_s=2.0)
            if path is None:
                log.warning("tick %d: no path for the frame of this tick", tick.tick)
        else:
            path = await paths.recv()
            ref = path.ref_stamp_ns
        now = bus.clock.now_ns()
        v, w, status = tracker.step(path, now)
        cmd_pub.publish(CmdVel(linear_mps=v, angular_radps=w, ref_stamp_ns=ref, valid=True))
        if status != last_status or now - last_nav_ns >= 1_000_000_000:
            helpless = status.startswith("no path")
            nav_pub.publish(NavState(state=LaneState.HELP if helpless else LaneState.TRACK_FRONT,
                                     active_cameras=[camera], reason=status))
            if status != last_status:
                log.info("%s", status)
            last_status, last_nav_ns = status, now


def main(offset_m: float = 0.0, v_max: float = 0.8) -> int:
    async def run(bus: Bus) -> None:
        await plan(bus, ControlParams(offset_setpoint_m=offset_m, v_max_mps=v_max))

    return run_service("planner", run)
