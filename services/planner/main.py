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
import math

import numpy as np

from schemas import (
    CAMERAS,
    CLOCK,
    CMD_VEL,
    DGPS,
    NAV_STATE,
    ODOM,
    PATH,
    CmdVel,
    LaneState,
    NavState,
)
from vinenav.control import ControlParams, LineFilter, RateLimiter, track
from vinenav.model.quality import accepted, unsure
from vinenav.runtime import Bus, SteppedClock, run_service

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
        self.conf = 0.0
        self.slow_scale = 0.3
        self.unsure_scale = 0.5
        self.last_good_ns: int | None = None
        self.last_ns: int | None = None

    def reset(self) -> None:
        """Forget the line (after a turn there is a new one), keep the rate limits' state."""
        if self.filter is not None:
            self.filter = LineFilter(self.filter.p)
        self.line = None
        self.last_good_ns = None
        self.conf = 0.0

    def seed(self, psi: float, c: float, now_ns: int, sigma_m: float = 0.3, sigma_deg: float = 5.0) -> None:
        """Start from a line known otherwise (after a turn into a lane: straight ahead)."""
        self.line = (psi, c, 0.0)
        self.last_good_ns = now_ns
        self.conf = 0.5
        if self.filter is not None:
            self.filter.x = np.array([-c * math.cos(psi), -psi])
            self.filter.P = np.diag([sigma_m**2, math.radians(sigma_deg) ** 2])

    def step(self, path, now_ns: int, odom: tuple[float, float] | None = None) -> tuple[float, float, str]:
        """(v, omega, status) for the newest path (or None, or a list of this tick's paths from
        several cameras, all fused) at ``now_ns``; ``odom`` = the base's measured (v, omega)
        since the last step (default: the last command)."""
        dt = 1 / 15 if self.last_ns is None else max(1e-3, min(0.5, (now_ns - self.last_ns) / 1e9))
        self.last_ns = now_ns
        conf = self.conf * 0.95  # a frame without a path: the last confidence, fading
        if self.filter is not None:
            self.filter.predict(*(odom if odom is not None else (self.lim.v, self.lim.w)), dt)
        got = 0
        unsure_seen = False
        for path in path if isinstance(path, (list, tuple)) else [path]:
            if path is None or not path.valid or not path.found or not accepted(path):
                continue  # a path its calibration refuses is no path
            unsure_seen = unsure_seen or unsure(path)
            used = True
            if self.filter is not None:
                at_x = float(np.mean(path.bev_x_m)) if path.bev_x_m else None  # where the camera sees the line
                used = self.filter.update(path.heading_rad, path.offset_m, path.confidence, path.camera, at_x)
            if used:
                if not got or path.camera == "front":
                    self.line = (path.heading_rad, path.offset_m, path.curvature_1pm)
                self.last_good_ns = now_ns
                conf = max(conf, path.confidence) if got else path.confidence
                got += 1
        if self.filter is not None and self.line is not None and self.filter.line() is not None:
            psi, c = self.filter.line()
            self.line = (psi, c, self.line[2])
        since = float("inf") if self.last_good_ns is None else (now_ns - self.last_good_ns) / 1e9
        if self.line is None or since > self.stop_after_s:
            v, w = self.lim(0.0, 0.0, dt)
            return v, w, "no path: stopped, asking for help" if self.line is not None else "waiting for a path"
        self.conf = conf
        v, w = track(self.line[0], self.line[1], self.line[2], conf, self.p)
        if since > self.slow_after_s:
            v = min(v, self.slow_scale * self.p.v_max_mps)  # slow down on the last line
        elif unsure_seen:
            v = min(v, self.unsure_scale * self.p.v_max_mps)  # below the calibration's slow-down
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


# ------------------------------------------------------------------------ the whole vineyard


async def supervise(bus: Bus, nav, exit_when_done: bool = False, path_timeout_s: float = 2.0,
                    require: tuple[str, ...] = (), state_file: str | None = None) -> str:
    """The lane state machine (``navigator.Navigator``) on ``path/<cam>``, ``odom`` and
    ``gps/dgps``: ``cmd_vel`` every tick, ``nav/state`` on change and at 1 Hz (its active
    cameras tell perception and the simulator which cameras to serve). Returns the final state
    when ``exit_when_done`` and the sequence is done."""
    paths = {c: bus.subscribe(PATH, cam=c) for c in CAMERAS}
    odom, dgps = bus.subscribe(ODOM, depth=64), bus.subscribe(DGPS)
    cmd_pub, nav_pub = bus.publisher(CMD_VEL), bus.publisher(NAV_STATE)
    sim = isinstance(bus.clock, SteppedClock)
    ticks = bus.subscribe(CLOCK, depth=4) if sim else None
    last_key, last_nav_ns = None, -(10**18)
    services = bus.watch_services() if require else None
    held = ""
    log.info("plan: %s, turning %s", " -> ".join(nav.plan.lanes),
             ", ".join("left" if t else "right" for t in nav.plan.turn_left[:-1]) or "-")

    def take(sub, handler) -> None:
        m = sub.poll()
        if m is not None:
            handler(m)

    while True:
        tick = await ticks.recv() if ticks is not None else None
        if tick is not None and tick.lockstep:
            ref = now = tick.stamp_ns
            for sub, topic, handler in ((odom, ODOM, nav.on_odom), (dgps, DGPS, nav.on_dgps)):
                take(sub, handler)
                need = tick.inputs_ns.get(topic.key(), 0)  # lockstep: this tick's samples may still be on their way
                if need and (sub.latest is None or sub.latest.stamp_ns < need):
                    m = await sub.recv_covering(need)
                    if m is not None:
                        handler(m)
            got = {}
            for cam in nav.wanted(ref):
                p = await paths[cam].recv_covering(ref, timeout_s=path_timeout_s)
                if p is None or p.ref_stamp_ns != ref:
                    log.warning("tick %d: no path/%s for this tick's frame", tick.tick, cam)
                    continue
                got[cam] = p
        else:  # on the robot, or the simulator in real time (its clock ticks pace the loop)
            if tick is None:
                cam = nav.action.camera if nav.action.camera in nav.active else "front"
                await paths[cam].recv_covering(bus.clock.now_ns(), timeout_s=1 / 15)  # at most one control period
            take(odom, nav.on_odom)
            take(dgps, nav.on_dgps)
            now = bus.clock.now_ns()
            got = {}
            for c in nav.wanted(now):
                p = paths[c].poll() or paths[c].latest
                if p is not None and (now - p.ref_stamp_ns) / 1e9 <= 0.3:
                    got[c] = p
            ref = max((p.ref_stamp_ns for p in got.values()), default=0)
        v, w, state = nav.step(now, got)
        gone = [r for r in require if services.lost(r)] if services is not None else []
        if gone:  # a service the robot drives on died: stop now, carry on when the launcher has it back
            v = w = 0.0
            nav.tracker.lim.reset()
            state = state.model_copy(update={"reason": f"{', '.join(gone)} gone: stopped until it is back"})
            if not held:
                log.warning("%s gone: stopping the base", ", ".join(gone))
        elif held:
            log.info("%s back: carrying on", held)
        held = ", ".join(gone)
        key = (state.state, state.lane_id, tuple(state.active_cameras), state.reason)
        if key != last_key or now - last_nav_ns >= 1_000_000_000:
            nav_pub.publish(state)
            if key[:2] != (last_key or (None, None))[:2]:
                if state_file:
                    save_state(state_file, nav)
                k = nav.plan.lanes.index(state.lane_id) + 1 if state.lane_id in nav.plan.lanes else 0
                log.info("%s %s (lane %d of %d, %.0f s): %s", state.state.name, state.lane_id, k,
                         len(nav.plan.lanes), (now - (now if nav.t0 is None else nav.t0)) / 1e9, state.reason)
            last_key, last_nav_ns = key, now
        cmd_pub.publish(CmdVel(linear_mps=v, angular_radps=w, ref_stamp_ns=ref, valid=True))
        if exit_when_done and nav.state == LaneState.DONE and abs(v) < 1e-3 and abs(w) < 1e-3:
            nav_pub.publish(state)
            return nav.state.name


def save_state(path: str, nav) -> None:
    """Where the sequence stands (state, lane), for a planner restarted after a crash."""
    import json
    import os

    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        json.dump({"state": nav.mem.state.name, "lane": nav.mem.lane, "help_lane": nav.help_lane,
                   "lanes": list(nav.plan.lanes)}, f)
    os.replace(tmp, path)


def resume_state(path: str, nav) -> str | None:
    """Pick the sequence up where a previous planner left it. In a lane it carries on tracking
    that lane; between lanes (its turn angles and counts are gone with it) it asks for help
    naming the lane it was heading for. None: nothing to resume."""
    import json
    from dataclasses import replace

    try:
        with open(path) as f:
            saved = json.load(f)
        st, lane = LaneState[saved["state"]], int(saved["lane"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if saved.get("lanes") != list(nav.plan.lanes) or not 0 <= lane < len(nav.plan.lanes):
        return None  # another sequence: start afresh
    if st in (LaneState.TRACK_FRONT, LaneState.TRACK_BACK):
        nav.mem = replace(nav.mem, state=LaneState.TRACK_FRONT, lane=lane, reason="restarted: carrying on in the lane")
    elif st == LaneState.DONE:
        nav.mem = replace(nav.mem, state=LaneState.DONE, lane=lane, reason="restarted: the sequence was done")
    else:
        ahead = int(saved.get("help_lane", lane + 1)) if st == LaneState.HELP else lane + 1
        nav.help_lane = min(ahead, len(nav.plan.lanes) - 1)
        nav.mem = replace(nav.mem, state=LaneState.HELP, lane=lane,
                          reason=f"restarted between lanes: put me in {nav.plan.lane_id(nav.help_lane)}, facing along it")
    return nav.mem.reason


def main_navigate(field_path: str, first: str | None, count: int | None, skip: int, exit_when_done: bool,
                  offset_m: float = 0.0, v_max: float = 0.8, require: tuple[str, ...] = (),
                  state_file: str | None = None) -> int:
    from vinenav.fieldmap import load_field_map
    from vinenav.navigator import Navigator, NavParams
    from vinenav.supervisor import plan_sequence

    fm = load_field_map(field_path)
    plan = plan_sequence(fm, first, count, skip)

    async def run(bus: Bus) -> None:
        nav = Navigator(fm, plan, NavParams(control=ControlParams(offset_setpoint_m=offset_m, v_max_mps=v_max)))
        if state_file:
            why = resume_state(state_file, nav)
            if why:
                log.warning("%s (%s %s)", why, nav.mem.state.name, nav.lane_id())
        await supervise(bus, nav, exit_when_done, require=require, state_file=state_file)

    return run_service("planner", run)
