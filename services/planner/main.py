"""``vinenav planner``: the lane tracker on ``path/front`` alone, or with ``--navigate`` the whole
sequence: the lane state machine (``supervise``, the navigator of ``vinenav.autonomy``), both
publishing ``cmd_vel``.

Inputs: ``path/<cam>`` (the lanes, from perception), with ``--navigate`` also ``odom`` and
``gps/dgps``; ``clock`` in simulation.
Outputs: ``cmd_vel`` (``ref_stamp_ns`` = the stamp of the frame whose path it used, or of the
tick it answers in lockstep), ``nav/state`` (the lane state, the active cameras, the reason;
on change and at 1 Hz).

Lockstep (simulation): for every tick the planner waits for the path of that tick's frame
(``recv_covering``), so a run depends only on its seed. On the robot it answers every path.
Fail safe: a path not found keeps the last line and slows down; no valid path for
``--stop-after-s`` (default 3 s), or none at all yet, stops the robot and says so in
``nav/state``.
"""

from __future__ import annotations

import argparse
import logging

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
from vinenav import cliargs
from vinenav.autonomy.control import ControlParams
from vinenav.autonomy.lane_tracker import LaneTracker
from vinenav.autonomy.persistence import resume_state, save_state
from vinenav.runtime import Bus, SteppedClock, run_service

log = logging.getLogger("vinenav.planner")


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


def main_navigate(field_path: str, first: str | None, count: int | None, skip: int, exit_when_done: bool,
                  offset_m: float = 0.0, v_max: float = 0.8, require: tuple[str, ...] = (),
                  state_file: str | None = None) -> int:
    from vinenav.autonomy.navigator import Navigator, NavParams
    from vinenav.autonomy.supervisor import plan_sequence
    from vinenav.mapping.fieldmap import load_field_map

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


# ---------------------------------------------------------------------------- the command line


def arguments_planner(s: argparse.ArgumentParser) -> None:
    s.add_argument("--offset", type=float, default=0.0, help="lateral setpoint, m left of the lane centre")
    s.add_argument("--v-max", type=float, default=0.8, help="top speed, m/s")
    s.add_argument("--field", help="FIELD.geojson: drive the lane sequence with the lane state machine "
                   "(without: track the lane ahead with the front camera)")
    s.add_argument("--lanes", default="all", help="with --field: A-B, lanes A to B in driving order (default all)")
    s.add_argument("--skip", type=int, default=0, help="with --field: lanes skipped at each switch")
    s.add_argument("--exit-when-done", action="store_true", help="with --field: exit after the last lane")
    s.add_argument("--require", default="", help="services the robot drives on (e.g. perception,camera): "
                   "if one dies the base is stopped at once until it is back")
    s.add_argument("--state-file", help="with --field: keep where the sequence stands here; a restarted planner "
                   "carries on from it")


def run_planner(args: argparse.Namespace) -> int:
    planner = main

    if args.field:
        try:
            first, count = cliargs.lane_range(args.lanes, args.skip)
        except ValueError as e:
            args.parser.error(str(e))
        return main_navigate(args.field, first, count, args.skip, args.exit_when_done, args.offset, args.v_max,
                             tuple(r.strip() for r in args.require.split(",") if r.strip()), args.state_file)
    return planner(args.offset, args.v_max)
