"""The planner's brain for a whole vineyard: the lane state machine (supervisor.py) on top of
the lane controller (control.py), fed by typed messages, no I/O.

Every control tick the caller hands in what arrived: each active camera's ``path/<cam>``, the
newest ``odom`` and ``gps/dgps``; ``step`` returns the command and the ``nav/state``.

- **Inputs of the state machine** are measured here: per camera the age of its last usable path
  (found, confident); the distance to the surveyed end of the lane from the low-cost GPS, checked
  against odometry and carried on it through a loss (``dgps_gate``); odometry yaw
  (unwrapped) and distance travelled; the turn-side camera's near-depth share and standing
  structure (``DetectedPath.near_fraction``, ``structure_fraction``) through ``DepthRise``.
- **Modes**: ``track`` steers with ``LaneTracker`` (the PD + feedback-linearization controller
  behind a line filter that carries the estimate across frames and cameras), ``turn`` turns in
  place at ``turn_rate_radps``, ``straight`` drives the headland holding the odometry heading at
  the start of the transit, ``stop`` brakes within the acceleration limits.
- **Camera hand-over**: a camera that becomes active is used only ``handover_ticks`` ticks later,
  when its frames are sure to flow (in lockstep the planner waits for the path of every camera it
  uses, so a run does not depend on how fast a subscription propagates). Until then the
  previous camera's line (kept by the filter) steers.
- **Help**: in HELP the robot stands still and says why. Someone puts it back on a lane, facing
  along it (or the paths come back by themselves); once the front camera sees a lane, confidently
  and within twice the centred offset and heading, for ``resume_s`` it carries on with the lane
  that ``nav/state`` named. A person's ``resume`` from the base station (``resume_by_person``)
  carries on at once; with ``auto_resume`` off only that does (``planner --help-resume person``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from schemas import RGBD_TOPIC, LaneState, NavState
from vinenav.autonomy import speed
from vinenav.autonomy.control import ControlParams, FilterParams
from vinenav.autonomy.dgps_gate import DgpsGate, GateParams
from vinenav.autonomy.lane_tracker import LaneTracker
from vinenav.autonomy.path_ages import PathAges
from vinenav.autonomy.refusals import Refusals
from vinenav.autonomy.supervisor import (
    Action,
    Inputs,
    Memory,
    Params,
    PathObs,
    Plan,
    distance_to_lane_end,
    remaining_m,
    step,
)
from vinenav.geometry.depth import DepthRise
from vinenav.mapping.fieldmap import FieldMap
from vinenav.mapping.geo import wrap_angle
from vinenav.model.quality import UNCALIBRATED_FLOOR, usable

TICK_NS = round(1e9 / RGBD_TOPIC.rate_hz)  # a control tick: one camera period (the registry's rate)
SWITCHING = (LaneState.TURN_OUT, LaneState.TRANSIT, LaneState.TURN_IN)


@dataclass
class NavParams:
    control: ControlParams = field(default_factory=ControlParams)
    supervisor: Params = field(default_factory=Params)
    turn_rate_radps: float = 0.5
    transit_speed_mps: float = 0.4
    heading_gain: float = 1.5  # transit: omega = gain * (heading to hold - yaw)
    turn_gain: float = 2.0  # TURN_IN: omega = gain * (target heading - yaw), at most turn_rate
    handover_ticks: int = 3
    back_omega_max_radps: float = 0.3  # tracking on the back camera
    min_confidence: float = UNCALIBRATED_FLOOR  # a found path below this is not usable (uncalibrated weights)
    full_rate_interval_s: float = 0.135  # paths at least this often (7.5 Hz): full speed
    slow_rate_interval_s: float = 0.4  # this seldom (2.5 Hz) or less: 30 % of the top speed
    gate: GateParams = field(default_factory=GateParams)  # DGPS checked against odometry (dgps_gate.py)
    heading_learn_rad: float = 0.05  # the front path this straight (and centred): the robot faces along the lane
    rise_open_below: float = 0.003  # the turn-side camera's near share below this is open (past the vines)
    # ... and its share of standing structure below this (the next line over gone too: not a gap
    # of dead vines whose wire the depth lost)
    rise_structure_below: float = 0.004
    rise_frames: int = 8  # open frames in a row ...
    # ... over at least this much travel: the turning point (a gap of dead vines whose next line
    # the depth also lost reads open for a few tenths of a metre)
    rise_open_m: float = 0.6
    resume_s: float = 1.0
    # the lane line fused over time from every camera's path (control.LineFilter)
    filter: FilterParams = field(default_factory=FilterParams)
    tracker_slow_scale: float = 0.3  # the lane tracker's speed share after supervisor.slow_after_s with no path
    tracker_unsure_scale: float = 0.5  # ... and with paths under the calibration's slow-down


class Navigator:
    def __init__(self, fm: FieldMap, plan: Plan, params: NavParams | None = None):
        self.fm, self.plan = fm, plan
        self.p = params or NavParams()
        self.ages = PathAges()  # one fail-safe timer per camera, the state machine's and the tracker's
        self.tracker = LaneTracker(self.p.control, self.p.supervisor.slow_after_s, self.p.supervisor.stop_after_s,
                                   filter_params=self.p.filter, slow_scale=self.p.tracker_slow_scale,
                                   unsure_scale=self.p.tracker_unsure_scale, min_confidence=self.p.min_confidence,
                                   ages=self.ages)
        self.limited_by = ""  # tracking: the speed constraint (speed.py) that bound the last command
        self.mem = Memory()
        self.rise = DepthRise(self.p.rise_open_below, self.p.rise_frames, self.p.rise_structure_below,
                              self.p.rise_open_m)
        self.active: tuple[str, ...] = ("front",)
        self.yaw = 0.0  # unwrapped odometry yaw
        self.dist = 0.0  # odometry distance travelled
        self._odom: tuple[float, float, float] | None = None  # yaw, left, right travel of the last sample
        self.odom_vw: tuple[float, float] | None = None
        self.gate = DgpsGate(self.p.gate)  # the position the lane end is measured from
        self.near: float | None = None
        self._resume_since: int | None = None
        self.help_lane = 0  # the lane nav/state named when help was asked for
        self.auto_resume = True  # HELP ends by itself when the front camera sees the lane again
        self.path_interval_s: dict[str, float] = {}  # per camera: smoothed time between its paths
        self._last_ref: dict[str, int] = {}
        self.refusals = Refusals()  # why each camera's last paths were not driven: told with a help request
        self._noted: dict[str, int] = {}  # per camera: the frame stamp of the last path noted in it
        self.action = Action("track", "front")
        self.transitions: list[tuple[int, LaneState, str, str]] = []  # (stamp, state, lane, reason)

    @property
    def t0(self) -> int | None:
        """The first tick: no camera's path is older than that."""
        return self.ages.start_ns

    # ------------------------------------------------------------------------------ inputs

    def on_odom(self, odom) -> None:
        if self._odom is not None:
            y0, l0, r0 = self._odom
            dl, dr = odom.left_travel_m - l0, odom.right_travel_m - r0
            mid = self.yaw + 0.5 * float(wrap_angle(odom.yaw_rad - y0))
            self.yaw += float(wrap_angle(odom.yaw_rad - y0))
            self.dist += (abs(dl) + abs(dr)) / 2
            self.gate.move((dl + dr) / 2, mid)
        self._odom = (odom.yaw_rad, odom.left_travel_m, odom.right_travel_m)
        self.odom_vw = (odom.linear_mps, odom.angular_radps)

    def on_dgps(self, fix) -> None:
        """A low-cost GPS fix: used for the lane end only when odometry agrees (``dgps_gate``)."""
        if fix.valid and fix.quality > 0:
            e, n, _ = self.fm.enu.to_enu(fix.lat_deg, fix.lon_deg)
            self.gate.fix(float(e), float(n))

    def _learn_heading(self, front: PathObs | None) -> None:
        """Tracking a lane, centred and straight: the robot faces along the lane as driven."""
        if (self.mem.state == LaneState.TRACK_FRONT and front is not None and front.found and front.age_s == 0.0
                and abs(front.heading_rad) <= self.p.heading_learn_rad
                and abs(front.offset_m) <= self.p.supervisor.centred_offset_m):
            d = self.fm.lane(self.plan.lane_id(self.mem.lane)).direction
            lane_yaw = math.atan2(d[1], d[0]) + (0.0 if Plan.forward(self.mem.lane) else math.pi)
            self.gate.observe_heading(self.yaw, lane_yaw - front.heading_rad)

    def ready(self, cam: str, now_ns: int) -> bool:
        """An active camera whose frames surely flow: the planner may wait for its paths."""
        return cam in self.active and now_ns - self.ages.on_ns(cam) >= self.p.handover_ticks * TICK_NS

    def wanted(self, now_ns: int) -> list[str]:
        return [c for c in self.active if self.ready(c, now_ns)]

    # ------------------------------------------------------------------------------ the tick

    @property
    def state(self) -> LaneState:
        return self.mem.state

    def lane_step(self, mem: Memory | None = None) -> int:
        """Index into the plan of the lane the robot is in or heading for (the next one from the
        turn out on)."""
        mem = mem or self.mem
        if mem.state == LaneState.HELP:
            return self.help_lane
        return mem.lane + (1 if mem.state in SWITCHING else 0)

    def lane_id(self, mem: Memory | None = None) -> str:
        return self.plan.lane_id(self.lane_step(mem))

    def _obs(self, cam: str, paths: dict, now_ns: int) -> PathObs | None:
        if cam not in self.active:
            return None
        p = paths.get(cam)
        ok = usable(p, self.p.min_confidence)
        if p is not None and p.valid:
            last = self._last_ref.get(cam)
            if last is not None and p.ref_stamp_ns > last:
                dt = min(2.0, (p.ref_stamp_ns - last) / 1e9)
                prev = self.path_interval_s.get(cam, dt)
                self.path_interval_s[cam] = prev + 0.3 * (dt - prev)
            self._last_ref[cam] = max(p.ref_stamp_ns, last or 0)
        if p is not None and p.ref_stamp_ns != self._noted.get(cam):  # a new frame's path (or its invalid mark)
            self._noted[cam] = p.ref_stamp_ns
            self.refusals.note(cam, "" if ok else p.reason or ("refused: confidence below the floor" if p.found
                                                               else "no path found"))
        if ok:
            self.ages.path(cam, now_ns)
            return PathObs(True, p.heading_rad, p.offset_m, p.confidence, 0.0)
        return PathObs(False, age_s=self.ages.age_s(cam, now_ns))

    def step(self, now_ns: int, paths: dict) -> tuple[float, float, NavState]:
        """(v, omega, nav/state) for this tick; ``paths``: camera -> DetectedPath (or missing)."""
        self.ages.start(now_ns)
        mem0 = self.mem
        side = "left" if self.plan.turn_left[min(mem0.lane, len(self.plan.turn_left) - 1)] else "right"
        dist = None
        at = self.gate.position  # the newest accepted fix, moved on by odometry
        if at is not None and mem0.state in (LaneState.TRACK_FRONT, LaneState.TRACK_BACK):
            dist = distance_to_lane_end(self.fm, self.plan.lane_id(mem0.lane), Plan.forward(mem0.lane), *at)
        if mem0.state == LaneState.TRACK_BACK and side in paths and self.ready(side, now_ns):
            self.near = paths[side].near_fraction
            rise = self.rise(self.near, paths[side].structure_fraction,
                             self.dist if self._odom is not None else None)
            probe = Inputs(dist_to_end_m=dist, odom_dist_m=self.dist)
            if remaining_m(mem0, probe, self.p.supervisor) > self.p.supervisor.rise_max_dist_m:
                self.rise.reset()  # the open frames must come near the end: one run there is the rise
                rise = False
        else:
            rise = False
        inp = Inputs(dist_to_end_m=dist, front=self._obs("front", paths, now_ns), back=self._obs("back", paths, now_ns),
                     side=self._obs(side, paths, now_ns), side_depth_rise=rise, odom_yaw_rad=self.yaw,
                     odom_dist_m=self.dist)
        self._learn_heading(inp.front)
        if mem0.state == LaneState.HELP and self.auto_resume:
            self._maybe_resume(inp, now_ns)
            mem0 = self.mem
        mem, act = step(self.mem, inp, self.p.supervisor, self.plan)
        if mem.state != mem0.state:
            if mem.state == LaneState.HELP:
                self.help_lane = mem0.lane + (1 if mem0.state in SWITCHING else 0)
                mem, act = self._why(mem, act)
            self.transitions.append((now_ns, mem.state, self.plan.lane_id(mem.lane), mem.reason))
            self.rise.reset()
            if mem.state in (LaneState.TURN_OUT, LaneState.TURN_IN):
                self.tracker.reset()
            if mem.state == LaneState.TRACK_FRONT and mem0.state == LaneState.TURN_IN:
                self.tracker.reset()  # a new lane, straight ahead: the turn squared the robot to it
                self.tracker.seed(0.0, 0.0, now_ns)
        self.mem, self.action, self.inputs = mem, act, inp
        self._set_active(act.active_cameras, now_ns)
        v, w = self._command(act, paths, now_ns)
        nav = NavState(state=mem.state, lane_index=self.fm.lane_index(self.lane_id()), lane_id=self.lane_id(),
                       active_cameras=list(self.active), reason=act.reason or mem.reason,
                       lane_forward=Plan.forward(self.lane_step()))
        return v, w, nav

    def _why(self, mem: Memory, act: Action) -> tuple[Memory, Action]:
        """A help request's reason with why the camera it waited on drove nothing (``Refusals``)."""
        why = self.refusals.summary(act.camera)
        if not why:
            return mem, act
        reason = f"{mem.reason}; {act.camera} camera: {why}"
        return replace(mem, reason=reason), replace(act, reason=reason)

    def _set_active(self, cams: tuple[str, ...], now_ns: int) -> None:
        if self.mem.state == LaneState.HELP:
            cams = ("front",)  # to see the lane it is put back on
        for c in cams:
            if c not in self.active:
                self.ages.switched_on(c, now_ns)
                self._last_ref.pop(c, None)  # its path rate is measured afresh
                self.path_interval_s.pop(c, None)
        # the cameras handed over from stay on until the new ones are ready
        warming = any(now_ns - self.ages.on_ns(c) < self.p.handover_ticks * TICK_NS for c in cams)
        stay = tuple(c for c in self.active if c not in cams) if warming else ()
        self.active = tuple(dict.fromkeys(tuple(cams) + stay))

    def _command(self, act: Action, paths: dict, now_ns: int) -> tuple[float, float]:
        tr, p = self.tracker, self.p
        dt = 1 / RGBD_TOPIC.rate_hz
        if act.mode == "track":
            # every ready camera that looks along the lane (the tracked one, a helper, the one
            # handed over from): the line filter fuses them, each by its noise
            used = [paths[c] for c in ("front", "back") if c in paths and self.ready(c, now_ns)]
            v, w, _ = tr.step(used, now_ns, self.odom_vw,
                              caps=[speed.state(act.speed_scale, p.control), self.rate_limit(act.camera)])
            if act.camera == "back":  # the lane's last straight metres: a sharp turn can only be a bad line
                w = max(-p.back_omega_max_radps, min(p.back_omega_max_radps, w))
            self.limited_by = tr.limited_by  # the constraint that bound this tick's speed
            return v, w
        tr.last_ns = now_ns
        if act.mode == "turn":
            w = act.turn_dir * p.turn_rate_radps
            if act.yaw_target is not None:  # slow down into the target heading
                w = max(-p.turn_rate_radps, min(p.turn_rate_radps, p.turn_gain * (act.yaw_target - self.yaw)))
            return tr.lim(0.0, w, dt)
        if act.mode == "straight":
            target = self.mem.entry_yaw if act.yaw_target is None else act.yaw_target
            return tr.lim(p.transit_speed_mps * act.speed_scale, p.heading_gain * (target - self.yaw), dt)
        return tr.lim(0.0, 0.0, dt)

    def rate_limit(self, cam: str) -> speed.Limit:
        """Speed limit for a starved perception: full speed with paths at least every
        ``full_rate_interval_s``, down to 30 % at ``slow_rate_interval_s`` and below."""
        p = self.p
        return speed.perception_rate(self.path_interval_s.get(cam), p.full_rate_interval_s, p.slow_rate_interval_s,
                                     p.control)

    def _resumable(self, p: PathObs | None) -> bool:
        """The front camera sees a lane to carry on in: confidently, at most twice the offset and
        heading that count as centred (the tracker steers the rest)."""
        prm = self.p.supervisor
        return (p is not None and p.found and p.age_s <= prm.slow_after_s and p.confidence >= 0.5
                and abs(p.offset_m) <= 2 * prm.centred_offset_m
                and abs(math.degrees(p.heading_rad)) <= 2 * prm.centred_heading_deg)

    def resume_by_person(self, now_ns: int, who: str) -> bool:
        """A person answered the help request (``job resume``): carry on in the lane ``nav/state``
        named, from TRACK_FRONT. False when the robot was not asking for help."""
        if self.mem.state != LaneState.HELP:
            return False
        self._carry_on(now_ns, f"resumed by {who}: carrying on")
        return True

    def _carry_on(self, now_ns: int, reason: str) -> None:
        """Out of HELP into TRACK_FRONT, in the lane ``nav/state`` named when help was asked for."""
        self.mem = replace(self.mem, state=LaneState.TRACK_FRONT, lane=self.help_lane, reason=reason, turned_in=False)
        self.transitions.append((now_ns, self.mem.state, self.lane_id(), self.mem.reason))
        self.tracker.reset()
        self._resume_since = None

    def _maybe_resume(self, inp: Inputs, now_ns: int) -> None:
        if self._resumable(inp.front):
            if self._resume_since is None:
                self._resume_since = now_ns
            elif now_ns - self._resume_since >= self.p.resume_s * 1e9:
                self._carry_on(now_ns, "put back on the lane: carrying on")
        else:
            self._resume_since = None
