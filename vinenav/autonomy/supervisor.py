"""The lane state machine of the row switching (the paper's states 0-4), as a pure function.

    0 TRACK_FRONT  track the lane with the front camera, until the low-cost GPS puts the robot
                   within ``end_radius_m`` (12 m) of the lane's surveyed end
    1 TRACK_BACK   track with the back camera and watch the turn-side camera's depth: where it
                   rises (past the last vines) is the turning point; on the last lane: DONE
    2 TURN_OUT     turn 90 deg in place toward the next lane until the side camera sees the
                   just-finished lane centred
    3 TRANSIT      drive straight along the headland until the side camera sees the next lane
                   centred (counting the lanes passed, to skip some), then on slowly until its
                   centre line runs through the robot's centre
    4 TURN_IN      turn 90 deg in place, the same way (a quarter turn from the transit's heading,
                   which the side camera kept square to the lanes), until the front camera sees
                   the lane ahead; then 0 on the new lane

``step(mem, inputs, params, plan) -> (mem, action)``: no I/O, no clock; everything it knows comes
in ``Inputs`` (the caller measures odometry and path ages), everything it decides goes out in
``Action``. Fail safe: the path a state steers by older than ``slow_after_s`` (1 s) -> slow down;
older than ``stop_after_s`` (3 s), a turn past ``max_turn_deg``, or a transit past its length ->
HELP (stop and ask), never a guess; only at a lane's entrance and at its end, where the view from
the headland is refused most, a slow creep straight on the lane's heading comes first, a metre or
two at most (``entry_creep_m``, ``exit_creep_m``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from schemas import LaneState
from vinenav.mapping.fieldmap import FieldMap


@dataclass(frozen=True)
class PathObs:
    found: bool
    heading_rad: float = 0.0
    offset_m: float = 0.0
    confidence: float = 0.0
    age_s: float = 0.0  # since this camera last gave a usable path (found, confident): 0 when this one is


@dataclass(frozen=True)
class Inputs:
    dist_to_end_m: float | None = None  # low-cost GPS to the current lane's surveyed end
    front: PathObs | None = None
    back: PathObs | None = None
    side: PathObs | None = None  # the turn-side camera
    side_depth_rise: bool = False  # the turn-side camera's depth rose: past the last vines
    odom_yaw_rad: float = 0.0  # integrated odometry yaw (unwrapped)
    odom_dist_m: float = 0.0  # integrated odometry distance


@dataclass(frozen=True)
class Params:
    end_radius_m: float = 12.0
    centred_offset_m: float = 0.25
    centred_heading_deg: float = 8.0
    min_turn_deg: float = 60.0  # a turn cannot end before this
    max_turn_deg: float = 120.0  # past this: HELP
    slow_after_s: float = 1.0
    stop_after_s: float = 3.0
    slow_scale: float = 0.3
    max_back_track_m: float = 30.0  # no turning point within this: HELP
    min_lane_spacing_m: float = 1.5  # a lane counts in TRANSIT only this far from the last one counted
    spacing_fraction: float = 0.7  # ... and at least this share of the plan's lane spacing (no map spacing)
    # with the map's lane spacing: a lane counts only where the map puts it, within this much of
    # the spacing from the last one counted (odometry over a few metres is good to centimetres):
    # looked along from the headland a vine line can pass for a lane centred
    spacing_tol_m: float = 0.4
    spacing_tol_fraction: float = 0.15
    back_speed_scale: float = 0.5  # the lane's last metres on the back camera, slower: the turn comes
    # a depth rise is the turning point only from this far before the lane's surveyed end on (by
    # the gated GPS position, along the lane; past the end always): a D435 that loses the vines'
    # depth in the sun or at thin trunks "rises" too, and a turn 7-13 m early goes into the vine
    # line (measured on random vineyards with D435 depth)
    rise_max_dist_m: float = 5.0
    heading_gain: float = 0.1  # TRANSIT: how much each side-camera view corrects the headland heading
    # TRANSIT, the next lane counted (first seen within centred_offset_m): on at this share of the
    # transit speed until the side camera has the lane's centre line this close to the robot's
    # centre, then the turn in (the paper's "row at the centre of the side view"): turned in at the
    # band's edge, the robot stood 0.2 m off the new lane's centre line, where its paths are refused.
    # The side camera's offset of a lane beside it reads short (about half the true distance, in
    # the simulator: the network draws the line toward the image's middle), but it crosses zero
    # where the true one does: 0 turns in where the line is seen through the robot's centre
    home_speed_scale: float = 0.3
    home_tol_m: float = 0.0
    home_max_m: float = 0.6  # ... and at most this far on from the count (a view lost on the way)
    # ... and, with the map's lane spacing, not before this much short of where the map and
    # odometry put the lane (one spacing from the last one counted): on random vineyards the side
    # camera read a lane 0.3-0.6 m off as 0.0 +- 0.05 m and the turn in came 0.25-0.30 m short
    home_map_margin_m: float = 0.1
    heading_min_confidence: float = 0.4
    heading_max_offset_m: float = 0.3
    turn_tol_deg: float = 2.0  # TURN_IN: done this close to the target heading
    # the end of TURN_IN (square to the lanes, centred by the side camera) and TRACK_FRONT in a lane
    # just turned into: when the front camera's paths are refused there (entered off the centre
    # line, they can fall below the calibrated floor, and standing still the view never changes),
    # creep straight on the lane's heading this far for a view it accepts before asking for help
    entry_creep_m: float = 2.0
    # TRACK_BACK at the lane's end with the back camera's paths refused for ``stop_after_s``: past
    # the line's end it looks into the lane from the headland, a lane entrance's view (on reserved
    # vineyard 900008 they fell under the floor 0.3 m past the line's end, the turning point 1.7 m
    # on). Within ``exit_window_m`` of the surveyed end by the gated GPS (or past it; the DGPS reads
    # up to 2 m behind), creep straight on the state's entry heading at the slow speed, the
    # turn-side camera watching for the turning point (1.9 m past the end post at the median, 2.6 m
    # at most, on training-side random vineyards; their headlands 5-14 m), for ``exit_creep_m`` by
    # the odometry at most; then help
    exit_window_m: float = 2.0
    exit_creep_m: float = 2.0
    support_after_s: float = 0.3  # TRACK_FRONT: no front path this long -> the back camera helps out
    support_release_ticks: int = 15  # ... until the front camera has given paths this many ticks in a row
    front_support_m: float = 0.0  # TRACK_BACK: the front camera's paths are fused too over the state's
    # first metres while it still sees the lane (0: the back camera alone, as in the paper; see
    # docs/control.md for what 12 m does)


@dataclass(frozen=True)
class Plan:
    """The navigation sequence: the lanes in driving order, the turn direction at the end of
    each (True = left), how many lanes the transit after it passes, its length limit."""

    lanes: tuple[str, ...]
    turn_left: tuple[bool, ...]
    passes: tuple[int, ...]
    transit_max_m: tuple[float, ...]
    lane_spacing_m: tuple[float, ...] = ()  # per transit: the distance from one lane to the next

    def lane_id(self, i: int) -> str:
        return self.lanes[min(i, len(self.lanes) - 1)]

    @staticmethod
    def forward(i: int) -> bool:
        """The i-th lane is driven from its surveyed start to its end (serpentine: every other
        one the other way)."""
        return i % 2 == 0


@dataclass(frozen=True)
class Memory:
    state: LaneState = LaneState.TRACK_FRONT
    lane: int = 0  # index into Plan.lanes
    entry_yaw: float = 0.0
    entry_dist: float = 0.0
    passed: int = 0  # lanes seen centred in TRANSIT
    counted_at: float = 0.0  # odometry distance where TRANSIT last counted a lane (or began)
    home_at: float | None = None  # TRANSIT: odometry distance of the counted lane's centre line (side camera)
    map_at: float | None = None  # ... and where the map's spacing puts it (odometry distance)
    yaw_ref: float | None = None  # odometry yaw to hold in TRANSIT, or to reach in TURN_IN
    support: bool = False  # TRACK_FRONT: the back camera helps while the front one sees no lane
    front_ok: int = 0  # ticks in a row with a front path
    turned_in: bool = False  # the state was entered from TURN_IN (TRACK_FRONT's entry creep)
    crept_from: float | None = None  # TRACK_BACK: odometry distance where its exit creep began
    reason: str = ""


@dataclass(frozen=True)
class Action:
    mode: str  # "track" | "turn" | "straight" | "stop"
    camera: str = "front"  # the camera tracked
    turn_dir: int = 0  # +1 left, -1 right
    speed_scale: float = 1.0  # a cap: at most this share of the top speed
    active_cameras: tuple[str, ...] = ("front",)
    reason: str = ""
    yaw_target: float | None = None  # "straight": the heading to hold; "turn": the heading to stop at


def remaining_m(mem: Memory, inp: Inputs, prm: Params) -> float:
    """TRACK_BACK: how far the lane's surveyed end still is, by the (odometry-gated) GPS
    position, or without one by the odometry since the state began ``end_radius_m`` from it."""
    if inp.dist_to_end_m is not None:
        return inp.dist_to_end_m
    return prm.end_radius_m - (inp.odom_dist_m - mem.entry_dist)


def centred(p: PathObs | None, prm: Params) -> bool:
    return (p is not None and p.found and p.age_s <= prm.slow_after_s and abs(p.offset_m) <= prm.centred_offset_m
            and abs(math.degrees(p.heading_rad)) <= prm.centred_heading_deg)


def _enter(mem: Memory, state: LaneState, inp: Inputs, reason: str, turned_in: bool = False, **kw) -> Memory:
    return replace(mem, state=state, entry_yaw=inp.odom_yaw_rad, entry_dist=inp.odom_dist_m, reason=reason,
                   turned_in=turned_in, crept_from=None, **kw)


def _creep(why: str, yaw: float, cam: str, cams: tuple[str, ...], prm: Params) -> Action:
    """At a lane's entrance with the front camera's paths refused, or at its end with the back
    camera's (``cam``, whose next path is awaited): straight on ``yaw`` at the slow speed
    (``entry_creep_m`` or ``exit_creep_m`` at most, counted by the caller) for a view the floor
    accepts, or the turning point."""
    return Action("straight", cam, speed_scale=prm.slow_scale, active_cameras=cams,
                  reason=f"{why}: creeping straight", yaw_target=yaw)


def _side(plan: Plan, lane: int) -> str:
    return "left" if plan.turn_left[min(lane, len(plan.turn_left) - 1)] else "right"


def front_helps_back(moved_m: float, front: PathObs | None, prm: Params) -> bool:
    """TRACK_BACK, ``moved_m`` into it: the front camera still sees the lane ahead and its paths
    are fused with the back camera's (``front_support_m``)."""
    return moved_m < prm.front_support_m and front is not None and front.age_s <= prm.slow_after_s


def _track(mem: Memory, p: PathObs | None, cam: str, active: tuple[str, ...], prm: Params, inp: Inputs
           ) -> tuple[Memory, Action] | None:
    """The fail-safe of a tracking state: HELP when its path is gone too long, else None."""
    age = math.inf if p is None else p.age_s
    if age > prm.stop_after_s:
        m = _enter(mem, LaneState.HELP, inp, f"{cam} camera: no path for {prm.stop_after_s:g} s")
        return m, Action("stop", cam, active_cameras=active, reason=m.reason)
    return None


@dataclass(frozen=True)
class _Step:
    """What every state's step reads: the turn and distance since the state began, whether this
    is the last lane, the turn side and direction (+1 left)."""

    turned: float
    moved: float
    last: bool
    side: str
    tdir: int


def step(mem: Memory, inp: Inputs, prm: Params, plan: Plan) -> tuple[Memory, Action]:
    """One tick of the lane state machine: the state's own step (``_track_front`` ... ``_turn_in``)."""
    if mem.state in (LaneState.DONE, LaneState.HELP):
        return mem, Action("stop", reason=mem.reason or mem.state.name.lower())
    state_step = _STEPS.get(mem.state)
    if state_step is None:
        raise ValueError(f"unknown state {mem.state!r}")
    side = _side(plan, mem.lane)
    k = _Step(turned=abs(inp.odom_yaw_rad - mem.entry_yaw), moved=inp.odom_dist_m - mem.entry_dist,
              last=mem.lane >= len(plan.lanes) - 1, side=side, tdir=1 if side == "left" else -1)
    return state_step(mem, inp, prm, plan, k)


def _track_front(mem: Memory, inp: Inputs, prm: Params, plan: Plan, k: _Step) -> tuple[Memory, Action]:
    side = k.side
    if inp.dist_to_end_m is not None and inp.dist_to_end_m <= prm.end_radius_m:
        mem = _enter(mem, LaneState.TRACK_BACK, inp, f"{inp.dist_to_end_m:.1f} m to the lane end: back camera")
        return mem, Action("track", "back", active_cameras=("back", side), reason=mem.reason)
    # a stretch where the front camera sees no lane (a gap in the vines, glare): the back camera,
    # which still has the lane behind, helps out until the front one is back for a while
    f_age = math.inf if inp.front is None else inp.front.age_s
    front_ok = mem.front_ok + 1 if f_age == 0.0 else 0
    support = (mem.support or f_age > prm.support_after_s) and front_ok < prm.support_release_ticks
    mem = replace(mem, support=support, front_ok=front_ok)
    cams = ("front", "back") if support else ("front",)
    best = inp.front
    if support and inp.back is not None and (best is None or inp.back.age_s < best.age_s):
        best = inp.back
    help_ = _track(mem, best, "front", cams, prm, inp)
    if help_ and mem.turned_in and k.moved < prm.entry_creep_m:
        return mem, _creep("no path accepted since the turn in", mem.entry_yaw, "front", cams, prm)
    if help_:
        return help_
    slow = best is None or best.age_s > prm.slow_after_s
    why = "front path lost: slowing down" if slow else (
        "tracking the lane (the back camera helps)" if support else "tracking the lane")
    return mem, Action("track", "front", speed_scale=prm.slow_scale if slow else 1.0, active_cameras=cams,
                       reason=why)


def _track_back(mem: Memory, inp: Inputs, prm: Params, plan: Plan, k: _Step) -> tuple[Memory, Action]:
    moved, last, side, tdir = k.moved, k.last, k.side, k.tdir
    if inp.side_depth_rise and remaining_m(mem, inp, prm) <= prm.rise_max_dist_m:
        if last:
            mem = _enter(mem, LaneState.DONE, inp, "last lane done")
            return mem, Action("stop", reason=mem.reason)
        mem = _enter(mem, LaneState.TURN_OUT, inp, f"turning point: turning {side}")
        return mem, Action("turn", side, tdir, active_cameras=(side,), reason=mem.reason)
    if moved > prm.max_back_track_m:
        mem = _enter(mem, LaneState.HELP, inp, f"no turning point within {prm.max_back_track_m:g} m")
        return mem, Action("stop", reason=mem.reason)
    cams = ("front", "back", side) if front_helps_back(moved, inp.front, prm) else ("back", side)
    help_ = _track(mem, inp.back, "back", cams, prm, inp)
    if help_ and remaining_m(mem, inp, prm) <= prm.exit_window_m:
        start = inp.odom_dist_m if mem.crept_from is None else mem.crept_from
        if inp.odom_dist_m - start < prm.exit_creep_m:
            return replace(mem, crept_from=start), _creep("at the lane's end, no back path accepted", mem.entry_yaw,
                                                          "back", cams, prm)
    if help_:
        return help_
    slow = inp.back is None or inp.back.age_s > prm.slow_after_s
    why = "back path lost: slowing down" if slow else (
        "tracking with the back camera (the front one helps)" if "front" in cams else "tracking with the back camera")
    return mem, Action("track", "back", speed_scale=prm.slow_scale if slow else prm.back_speed_scale,
                       active_cameras=cams, reason=why)


def _turn_out(mem: Memory, inp: Inputs, prm: Params, plan: Plan, k: _Step) -> tuple[Memory, Action]:
    turned, side, tdir = k.turned, k.side, k.tdir
    if turned > math.radians(prm.max_turn_deg):
        mem = _enter(mem, LaneState.HELP, inp, f"turned {math.degrees(turned):.0f} deg without seeing the lane")
        return mem, Action("stop", reason=mem.reason)
    if turned >= math.radians(prm.min_turn_deg) and centred(inp.side, prm):
        # the side camera looks down the finished lane: its heading says how far the robot is
        # from square to it; the transit holds the corrected heading
        mem = _enter(mem, LaneState.TRANSIT, inp, "the finished lane is centred: crossing", passed=0,
                     home_at=None, map_at=None,
                     counted_at=inp.odom_dist_m, yaw_ref=inp.odom_yaw_rad + inp.side.heading_rad)
        return mem, Action("straight", side, active_cameras=(side,), reason=mem.reason, yaw_target=mem.yaw_ref)
    return mem, Action("turn", side, tdir, active_cameras=(side,), reason=mem.reason)


def _transit(mem: Memory, inp: Inputs, prm: Params, plan: Plan, k: _Step) -> tuple[Memory, Action]:
    moved, side, tdir = k.moved, k.side, k.tdir
    limit = plan.transit_max_m[min(mem.lane, len(plan.transit_max_m) - 1)]
    need = plan.passes[min(mem.lane, len(plan.passes) - 1)]
    now = centred(inp.side, prm)
    spacing = plan.lane_spacing_m[min(mem.lane, len(plan.lane_spacing_m) - 1)] if plan.lane_spacing_m else 0.0
    since = inp.odom_dist_m - mem.counted_at
    if spacing > 0:
        # a lane counts when seen centred where the map has it: within the tolerance of one
        # lane spacing from the last one counted (or the transit's start). Centred anywhere
        # else is not a lane (a vine line looked along), and no lane there is a question
        tol = max(prm.spacing_tol_m, prm.spacing_tol_fraction * spacing)
        new_lane = now and abs(since - spacing) <= tol
        if not new_lane and since > spacing + tol and mem.passed + 1 < need:
            # a lane passed on the way (skipped) that the side camera did not see: the map's
            # spacing counts it; the lane to turn into must be seen
            mem = replace(mem, passed=mem.passed + 1, counted_at=mem.counted_at + spacing)
            since = inp.odom_dist_m - mem.counted_at
            new_lane = now and abs(since - spacing) <= tol
        if not new_lane and since > spacing + tol:
            mem = _enter(mem, LaneState.HELP, inp, f"no lane centred within {tol:.2f} m of where the map has "
                         f"lane {plan.lanes[min(mem.lane + 1, len(plan.lanes) - 1)]} ({spacing:.2f} m on)")
            return mem, Action("stop", reason=mem.reason)
    else:
        # no spacing known: far enough from the last one counted (the distance, not a change
        # of view, keeps one lane from counting twice)
        new_lane = now and since >= max(prm.min_lane_spacing_m, prm.spacing_fraction * spacing)
    passed = mem.passed + new_lane
    ref = inp.odom_yaw_rad if mem.yaw_ref is None else mem.yaw_ref
    sd = inp.side
    if (sd is not None and sd.found and sd.age_s == 0.0 and sd.confidence >= prm.heading_min_confidence
            and abs(sd.offset_m) <= prm.heading_max_offset_m):  # seen off-centre, its heading is biased
        ref += prm.heading_gain * (inp.odom_yaw_rad + sd.heading_rad - ref)
    map_at = mem.map_at
    if new_lane and passed >= need and spacing > 0:
        map_at = mem.counted_at + spacing  # where the map has the lane: one spacing from the last one counted
    mem = replace(mem, passed=passed, map_at=map_at,
                  counted_at=inp.odom_dist_m if new_lane else mem.counted_at, yaw_ref=ref)
    if passed >= need:
        home = _home_at(mem, inp, prm, side)
        if not _homed(mem, inp, prm, home):
            mem = replace(mem, home_at=home)
            return mem, Action("straight", side, speed_scale=prm.home_speed_scale, active_cameras=(side,),
                               reason=f"lane {plan.lanes[mem.lane + 1]} in view: to its centre line", yaw_target=ref)
        mem = _enter(mem, LaneState.TURN_IN, inp, f"lane {plan.lanes[mem.lane + 1]} centred: turning in",
                     yaw_ref=ref + tdir * math.pi / 2, home_at=None, map_at=None)
        return mem, Action("turn", "front", tdir, active_cameras=("front",), reason=mem.reason,
                           yaw_target=mem.yaw_ref)
    if moved > limit:
        mem = _enter(mem, LaneState.HELP, inp, f"crossed {moved:.1f} m without finding the next lane")
        return mem, Action("stop", reason=mem.reason)
    return mem, Action("straight", side, active_cameras=(side,), reason=mem.reason, yaw_target=ref)


def _home_at(mem: Memory, inp: Inputs, prm: Params, side: str) -> float:
    """TRANSIT: where (odometry distance) the counted lane's centre line crosses the headland, by
    the side camera's newest view within the centred band (its offset, in the camera's ground
    frame, is how far ahead of the robot's centre the line is: -y for the left camera, +y for the
    right), else where the last view put it."""
    sd = inp.side
    if sd is not None and sd.found and sd.age_s == 0.0 and abs(sd.offset_m) <= prm.centred_offset_m:
        return inp.odom_dist_m + (sd.offset_m if side == "right" else -sd.offset_m)
    return inp.odom_dist_m if mem.home_at is None else mem.home_at


def _homed(mem: Memory, inp: Inputs, prm: Params, home: float) -> bool:
    """TRANSIT, the lane counted: the robot's centre on its centre line (``home``, by the side
    camera; within ``home_tol_m``), not before ``home_map_margin_m`` short of where the map has it,
    or ``home_max_m`` on since the count (a view lost on the way: turn in where it is)."""
    if mem.map_at is not None:
        home = max(home, mem.map_at - prm.home_map_margin_m)
    return inp.odom_dist_m >= home - prm.home_tol_m or inp.odom_dist_m - mem.counted_at > prm.home_max_m


def _turn_in(mem: Memory, inp: Inputs, prm: Params, plan: Plan, k: _Step) -> tuple[Memory, Action]:
    turned, tdir = k.turned, k.tdir
    if turned > math.radians(prm.max_turn_deg):
        mem = _enter(mem, LaneState.HELP, inp, f"turned {math.degrees(turned):.0f} deg without seeing the lane")
        return mem, Action("stop", reason=mem.reason)
    if mem.yaw_ref is not None:
        # square to the lanes (the transit's heading, from the side camera) and a quarter turn:
        # the front camera, which has the new lane ahead, confirms
        to_go = tdir * (mem.yaw_ref - inp.odom_yaw_rad)
        if to_go <= math.radians(prm.turn_tol_deg):
            f = inp.front
            if f is not None and f.found and abs(f.offset_m) <= 2 * prm.centred_offset_m:
                mem = _enter(mem, LaneState.TRACK_FRONT, inp, "in the next lane", lane=mem.lane + 1, yaw_ref=None,
                             turned_in=True)
                return mem, Action("track", "front", active_cameras=("front",), reason=mem.reason)
            if f is not None and f.age_s > prm.stop_after_s:
                if k.moved < prm.entry_creep_m:
                    # square to the lanes, centred by the side camera: nearer the lane's mouth for
                    # a view the front camera's paths are accepted in, as TRACK_FRONT does on entry
                    return mem, _creep("turned in, no path accepted yet", mem.yaw_ref, "front", ("front",), prm)
                mem = _enter(mem, LaneState.HELP, inp, f"turned in, but no lane ahead for {prm.stop_after_s:g} s")
                return mem, Action("stop", reason=mem.reason)
    elif turned >= math.radians(prm.min_turn_deg) and centred(inp.front, prm):
        mem = _enter(mem, LaneState.TRACK_FRONT, inp, "in the next lane", lane=mem.lane + 1, turned_in=True)
        return mem, Action("track", "front", active_cameras=("front",), reason=mem.reason)
    return mem, Action("turn", "front", tdir, active_cameras=("front",), reason=mem.reason, yaw_target=mem.yaw_ref)


_STEPS = {LaneState.TRACK_FRONT: _track_front, LaneState.TRACK_BACK: _track_back, LaneState.TURN_OUT: _turn_out,
          LaneState.TRANSIT: _transit, LaneState.TURN_IN: _turn_in}


def plan_sequence(fm: FieldMap, first: str | None = None, count: int | None = None, skip: int = 0) -> Plan:
    """Lanes in the field map's order from ``first``, every (skip+1)-th, serpentine; at each end
    the turn goes toward the next lane, from the geometry."""
    lanes = list(fm.lanes)
    i0 = 0 if first is None else [ln.id for ln in lanes].index(first)
    picked = lanes[i0::skip + 1]
    if count is not None:
        picked = picked[:count]
    if not picked:
        raise ValueError("no lanes to drive")
    turn_left, transit, spacing = [], [], []
    for j, lane in enumerate(picked):
        fwd = Plan.forward(j)
        d = lane.direction if fwd else -lane.direction
        if j + 1 < len(picked):
            nxt = picked[j + 1]
            end = lane.end if fwd else lane.start
            nxt_entry = nxt.end if fwd else nxt.start
            rel = nxt_entry - end
            turn_left.append(bool(d[0] * rel[1] - d[1] * rel[0] > 0))
            transit.append(float(np.linalg.norm(rel)) * 1.5 + 2.0)
            spacing.append(float(np.linalg.norm(rel)) / (skip + 1))
        else:
            turn_left.append(True)
            transit.append(0.0)
            spacing.append(spacing[-1] if spacing else 0.0)
    return Plan(tuple(ln.id for ln in picked), tuple(turn_left), tuple([skip + 1] * len(picked)), tuple(transit),
                tuple(spacing))


__all__ = ["Action", "Inputs", "Memory", "Params", "PathObs", "Plan", "centred", "front_helps_back", "plan_sequence",
           "step"]


# ---------------------------------------------------------------------------- inputs from sensors


def distance_to_lane_end(fm: FieldMap, lane_id: str, forward: bool, e: float, n: float) -> float:
    """How far (m) an ENU position (the low-cost GPS fix) is from the surveyed end point the
    robot is driving toward (the lane's end when ``forward``, its start otherwise), along the
    lane: negative once past it. (A straight-line distance grows again past the end: with a
    fix 3 m behind, a robot 1.5 m past the end post read 5 m off and its depth rise was refused.)"""
    lane = fm.lane(lane_id)
    end, ahead = (lane.end, lane.direction) if forward else (lane.start, -lane.direction)
    return float((end[0] - e) * ahead[0] + (end[1] - n) * ahead[1])
