"""The planner's controllers, as the control loop (``runtime/control.py``) runs them: the lane
tracker on one camera's path (:func:`plan`), and the lane state machine over the whole vineyard
(:func:`supervise`: the navigator, the base station's job, help requests and teleoperation,
the state file a restarted planner carries on from).

``services/planner`` runs them on Zenoh; the trials, the process replay and the tests run them
on an in-memory bus.
"""

from __future__ import annotations

import logging

from schemas import (
    CAMERAS,
    DGPS,
    HELP,
    JOB,
    NAV_STATE,
    ODOM,
    PATH,
    RGBD_TOPIC,
    TELEOP,
    HelpRequest,
    LaneState,
    NavState,
)
from vinenav.autonomy.control import ControlParams
from vinenav.autonomy.job import Job
from vinenav.autonomy.job import apply as apply_job
from vinenav.autonomy.job import teleop as teleop_twist
from vinenav.autonomy.lane_tracker import LaneTracker
from vinenav.autonomy.persistence import save_state
from vinenav.runtime import Bus
from vinenav.runtime.control import Output, Tick, run_controller

log = logging.getLogger("vinenav.planner")

ODOM_MAX_AGE_S = 0.5  # odometry older than this: the lane state machine's command is not valid
HELP_FRAME_WAIT_S = 1.0  # a help request waits this long for the front camera's frame
PACE_PERIODS = 1.5  # on the robot: a command at least every this many frame periods, without a new path


class TrackLane:
    """The lane tracker on one camera's path as a controller of the control loop: HELP when it
    has stopped for want of a path, else TRACK_FRONT."""

    def __init__(self, bus: Bus, params: ControlParams | None = None, camera: str = "front"):
        self.bus, self.camera = bus, camera
        self.paths = bus.subscribe(PATH, cam=camera)
        self.tracker = LaneTracker(params)
        self.path = None
        self.last_status = None

    async def pace(self) -> None:  # on the robot: every path is answered
        self.path = await self.paths.recv()

    def hold(self) -> None:  # an e-stop holds the base: start again from zero
        self.tracker.lim.reset()

    async def step(self, tick: Tick) -> Output:
        if tick.sim is not None:
            ref = tick.now_ns
            self.path = await tick.answer(self.paths, 2.0)
            if self.path is None:
                log.warning("tick %d: no path for the frame of this tick", tick.sim.tick)
        else:
            ref = self.path.ref_stamp_ns
        now = self.bus.clock.now_ns()
        v, w, status = self.tracker.step(self.path, now)
        if status != self.last_status:
            log.info("%s", status)
            self.last_status = status
        helpless = status.startswith("no path")
        state = NavState(state=LaneState.HELP if helpless else LaneState.TRACK_FRONT, active_cameras=[self.camera],
                         reason=status)
        return Output(v, w, ref, state, key=(status,), now_ns=now)


async def plan(bus: Bus, params: ControlParams | None = None, camera: str = "front") -> None:
    """Lane tracking alone on ``path/<camera>``: ``cmd_vel`` for every path (every tick in the simulator)."""
    await run_controller(bus, TrackLane(bus, params, camera), NAV_STATE)


class Supervise:
    """The lane state machine (``navigator.Navigator``) as a controller of the control loop."""

    def __init__(self, bus: Bus, nav, exit_when_done: bool, path_timeout_s: float, require: tuple[str, ...],
                 state_file: str | None, new_nav=None):
        self.bus, self.nav, self.exit_when_done = bus, nav, exit_when_done
        self.path_timeout_s, self.require, self.state_file = path_timeout_s, require, state_file
        self.new_nav, self.job = new_nav, Job()
        self.jobs, self.teleop = bus.subscribe(JOB, depth=JOB.depth), bus.subscribe(TELEOP)
        self.front = None  # the front camera's frames while a help request waits for one (it is then active)
        self.help_asked: tuple[NavState, int] | None = None  # the help request waiting for its frame, since
        self.help_pub = bus.publisher(HELP)
        self.paths = {c: bus.subscribe(PATH, cam=c) for c in CAMERAS}
        self.odom, self.dgps = bus.subscribe(ODOM, depth=64), bus.subscribe(DGPS)
        # the lane end, the turns and the lane count ride on odometry: without it the base stops
        self.required = {"odom": (self.odom, ODOM_MAX_AGE_S)}
        self.services = bus.watch_services() if require else None
        self.held = ""
        self.last = (None, None)  # (state, lane) last logged

    def hold(self) -> None:  # the base is held at zero (an e-stop, a pause, a service gone): start again from zero
        self.nav.tracker.lim.reset()

    async def pace(self) -> None:
        """On the robot and in the real-time simulator: the next path of the camera in use (one
        newer than the last one taken and than now), at most a period and a half of its frames
        (a frame's jitter is waited for: a command at each period's end would answer the old
        path once more). Just handed over to, a camera's frames do not flow yet (``ready``): the
        path waited for is then one of the cameras the tick uses meanwhile (the one handed over
        from), not one that cannot come."""
        sub = self.paths[self.paced_by(self.bus.clock.now_ns())]
        after = max(self.bus.clock.now_ns(), sub.latest.stamp_ns + 1 if sub.latest is not None else 0)
        await sub.recv_covering(after, timeout_s=PACE_PERIODS / RGBD_TOPIC.rate_hz)

    def paced_by(self, now_ns: int) -> str:
        """The camera whose next path paces the loop: the one in use where its frames flow, else
        one the tick uses (a camera along the lane first: the tracker's), else the front camera."""
        nav = self.nav
        if nav.ready(nav.action.camera, now_ns):
            return nav.action.camera
        wanted = nav.wanted(now_ns)
        return next((c for c in ("front", "back", *wanted) if c in wanted), "front")

    async def _lockstep_inputs(self, tick: Tick) -> dict:
        nav = self.nav
        for sub, topic, handler in ((self.odom, ODOM, nav.on_odom), (self.dgps, DGPS, nav.on_dgps)):
            await tick.feed(sub, topic.key(), handler)  # this tick's samples may still be on their way
        got = {}
        for cam in nav.wanted(tick.now_ns):
            p = await tick.answer(self.paths[cam], self.path_timeout_s)
            if p is None:
                log.warning("tick %d: no path/%s for this tick's frame", tick.sim.tick, cam)
                continue
            got[cam] = p
        return got

    def _live_inputs(self, now: int) -> dict:
        nav = self.nav
        for sub, handler in ((self.odom, nav.on_odom), (self.dgps, nav.on_dgps)):
            m = sub.poll()
            if m is not None:
                handler(m)
        got = {}
        for c in nav.wanted(now):
            p = self.paths[c].poll() or self.paths[c].latest
            if p is not None and (now - p.ref_stamp_ns) / 1e9 <= 0.3:
                got[c] = p
        return got

    def _hold_for_the_gone(self, state: NavState, v: float, w: float):
        """A service the robot drives on died: stop now, carry on when the launcher has it back."""
        gone = [r for r in self.require if self.services.lost(r)] if self.services is not None else []
        if gone:
            v = w = 0.0
            self.hold()
            state = state.model_copy(update={"reason": f"{', '.join(gone)} gone: stopped until it is back"})
            if not self.held:
                log.warning("%s gone: stopping the base", ", ".join(gone))
        elif self.held:
            log.info("%s back: carrying on", self.held)
        self.held = ", ".join(gone)
        return state, v, w

    def _take_jobs(self, now: int) -> None:
        for cmd in self.jobs.drain():
            self.nav, what = apply_job(self.job, cmd, self.nav, self.new_nav, now)
            (log.warning if "refused" in what else log.info)("%s", what)
            if cmd.action == "start" and self.state_file:
                save_state(self.state_file, self.nav)

    def _answer_the_job(self, state: NavState, v: float, w: float):
        """The job's hold (paused, aborted) or the base station's teleop while it asks for help."""
        why = self.job.holding()
        if why:
            self.hold()
            return state.model_copy(update={"reason": why}), 0.0, 0.0
        if state.state == LaneState.HELP:
            tw = teleop_twist(self.teleop.poll() or self.teleop.latest, self.teleop.age_s())
            if tw is not None:
                return state.model_copy(update={"reason": f"teleop from the base station ({state.reason})"}), *tw
        return state, v, w

    def _ask_for_help(self, now: int) -> None:
        """``nav/help`` once the robot has stopped to ask: why, where, and the front camera's next
        frame (subscribed to only while a request waits for it: a camera nobody needs is not
        rendered); without a frame after ``HELP_FRAME_WAIT_S``, the request goes without one."""
        from vinenav.recording.export import jpeg

        state, since = self.help_asked
        if self.front is None:
            self.front = self.bus.subscribe(RGBD_TOPIC, cam="front")
        frame = self.front.poll()
        if frame is None and (now - since) / 1e9 < HELP_FRAME_WAIT_S:
            return
        self.front.close()
        self.front, self.help_asked = None, None
        data, stamp = b"", 0
        if frame is not None:
            rgb = frame.rgb.array()
            data, _ = jpeg(rgb if frame.rgb.encoding == "rgb8" else rgb[:, :, ::-1], quality=80)
            stamp = frame.stamp_ns
        self.help_pub.publish(HelpRequest(state=state.state, lane_id=state.lane_id, reason=state.reason, camera="front",
                                          frame_stamp_ns=stamp, jpeg=data))
        log.warning("help requested: %s (%s)", state.reason, "with the front frame" if data else "no frame to show")

    async def step(self, tick: Tick) -> Output:
        nav = self.nav
        if tick.lockstep:
            now = ref = tick.now_ns
            got = await self._lockstep_inputs(tick)
        else:  # on the robot, or the simulator in real time (its clock ticks pace the loop)
            now = self.bus.clock.now_ns()
            got = self._live_inputs(now)
            ref = max((p.ref_stamp_ns for p in got.values()), default=0)
        self._take_jobs(now)
        nav = self.nav
        v, w, state = nav.step(now, got)
        state, v, w = self._hold_for_the_gone(state, v, w)
        state, v, w = self._answer_the_job(state, v, w)
        if (state.state, state.lane_id) != self.last:
            self.help_asked = (state, now) if state.state == LaneState.HELP else None
            self.last = (state.state, state.lane_id)
            if self.state_file:
                save_state(self.state_file, nav)
            k = nav.plan.lanes.index(state.lane_id) + 1 if state.lane_id in nav.plan.lanes else 0
            log.info("%s %s (lane %d of %d, %.0f s): %s", state.state.name, state.lane_id, k,
                     len(nav.plan.lanes), (now - (now if nav.t0 is None else nav.t0)) / 1e9, state.reason)
        if self.help_asked is not None:
            self._ask_for_help(now)
        done = self.exit_when_done and nav.state == LaneState.DONE and abs(v) < 1e-3 and abs(w) < 1e-3
        return Output(v, w, ref, state, key=(state.state, state.lane_id, tuple(state.active_cameras), state.reason),
                      now_ns=now, done=nav.state.name if done else None, state_at_end=True)


async def supervise(bus: Bus, nav, exit_when_done: bool = False, path_timeout_s: float = 2.0,
                    require: tuple[str, ...] = (), state_file: str | None = None, new_nav=None) -> str:
    """The lane state machine (``navigator.Navigator``) on ``path/<cam>``, ``odom`` and
    ``gps/dgps``: ``cmd_vel`` every tick, ``nav/state`` on change and at 1 Hz (its active
    cameras tell perception and the simulator which cameras to serve). Returns the final state
    when ``exit_when_done`` and the sequence is done."""
    log.info("plan: %s, turning %s", " -> ".join(nav.plan.lanes),
             ", ".join("left" if t else "right" for t in nav.plan.turn_left[:-1]) or "-")
    return await run_controller(bus, Supervise(bus, nav, exit_when_done, path_timeout_s, require, state_file, new_nav), NAV_STATE)


def navigators(field_path: str, first: str | None, count: int | None, skip: int, params=None,
               help_resume: str = "auto"):
    """The navigator of the lane sequence ``first`` (``count`` lanes, ``skip`` at each switch) on
    the field map ``field_path``, and how a job from the base station makes a new one (its lanes
    ``A-B``, from the first); ``help_resume`` ``auto``: the front camera seeing the lane again
    also ends a help request, ``person``: only a person's resume."""
    from vinenav import cliargs
    from vinenav.autonomy.navigator import Navigator, NavParams
    from vinenav.autonomy.supervisor import plan_sequence
    from vinenav.mapping.fieldmap import load_field_map

    fm = load_field_map(field_path)

    def new_nav(lanes: str, skip_: int) -> Navigator:
        try:
            first_, count_ = cliargs.lane_range(lanes, skip_)
            nav_ = Navigator(fm, plan_sequence(fm, first_, count_, skip_), params or NavParams())
        except (KeyError, IndexError) as e:
            raise ValueError(f"lanes {lanes!r}: {e}") from None
        nav_.auto_resume = help_resume == "auto"
        return nav_

    nav = Navigator(fm, plan_sequence(fm, first, count, skip), params or NavParams())
    nav.auto_resume = help_resume == "auto"
    return nav, new_nav
