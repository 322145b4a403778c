"""The lane state machine over every state x event, and the navigation sequence."""

import math
from dataclasses import replace

import numpy as np
import pytest

from schemas import LaneState as S
from vinenav.autonomy.supervisor import (
    Inputs,
    Memory,
    Params,
    PathObs,
    Plan,
    plan_sequence,
    step,
)
from vinenav.mapping.fieldmap import parse_field_map
from vinenav.sim.field import Field
from vinenav.sim.spec import load_spec

P = Params()
PLAN = Plan(("L1", "L2", "L3"), (True, False, True), (1, 1, 1), (6.0, 6.0, 0.0))
GOOD = PathObs(True, 0.0, 0.0, 0.9, 0.05)
OFF = PathObs(True, math.radians(30), 1.0, 0.9, 0.05)  # a lane in view, not centred
STALE2 = PathObs(True, 0.0, 0.0, 0.9, 2.0)
STALE4 = PathObs(True, 0.0, 0.0, 0.9, 4.0)

# events: what the inputs say, on top of a quiet baseline (all paths good, far from the end)
BASE = dict(dist_to_end_m=50.0, front=GOOD, back=GOOD, side=OFF, side_depth_rise=False, odom_yaw_rad=0.0, odom_dist_m=0.0)
EVENTS = {
    "nothing": {},
    "end_near": {"dist_to_end_m": 11.0},
    "depth_rise": {"side_depth_rise": True},  # 50 m from the lane end: not the turning point
    "depth_rise_at_end": {"side_depth_rise": True, "dist_to_end_m": 2.0},
    "side_centred_after_turn": {"side": GOOD, "odom_yaw_rad": math.radians(90)},
    "side_centred_too_early": {"side": GOOD, "odom_yaw_rad": math.radians(20)},
    "front_centred_after_turn": {"odom_yaw_rad": math.radians(90)},
    "over_turned": {"odom_yaw_rad": math.radians(130), "front": OFF},
    "paths_stale_2s": {"front": STALE2, "back": STALE2},
    "paths_stale_4s": {"front": STALE4, "back": STALE4},
    "moved_far": {"odom_dist_m": 40.0},
}
H, D = S.HELP, S.DONE
# expected next state for state (rows) x event (columns), lane 0 of three
EXPECT = {
    S.TRACK_FRONT: dict(nothing=S.TRACK_FRONT, end_near=S.TRACK_BACK, depth_rise=S.TRACK_FRONT, depth_rise_at_end=S.TRACK_BACK,
                        side_centred_after_turn=S.TRACK_FRONT, side_centred_too_early=S.TRACK_FRONT,
                        front_centred_after_turn=S.TRACK_FRONT, over_turned=S.TRACK_FRONT, paths_stale_2s=S.TRACK_FRONT,
                        paths_stale_4s=H, moved_far=S.TRACK_FRONT),
    S.TRACK_BACK: dict(nothing=S.TRACK_BACK, end_near=S.TRACK_BACK, depth_rise=S.TRACK_BACK, depth_rise_at_end=S.TURN_OUT,
                       side_centred_after_turn=S.TRACK_BACK, side_centred_too_early=S.TRACK_BACK,
                       front_centred_after_turn=S.TRACK_BACK, over_turned=S.TRACK_BACK, paths_stale_2s=S.TRACK_BACK,
                       paths_stale_4s=H, moved_far=H),
    S.TURN_OUT: dict(nothing=S.TURN_OUT, end_near=S.TURN_OUT, depth_rise=S.TURN_OUT, depth_rise_at_end=S.TURN_OUT,
                     side_centred_after_turn=S.TRANSIT,
                     side_centred_too_early=S.TURN_OUT, front_centred_after_turn=S.TURN_OUT, over_turned=H,
                     paths_stale_2s=S.TURN_OUT, paths_stale_4s=S.TURN_OUT, moved_far=S.TURN_OUT),
    S.TRANSIT: dict(nothing=S.TRANSIT, end_near=S.TRANSIT, depth_rise=S.TRANSIT, depth_rise_at_end=S.TRANSIT,
                    side_centred_after_turn=S.TURN_IN,
                    side_centred_too_early=S.TURN_IN, front_centred_after_turn=S.TRANSIT, over_turned=S.TRANSIT,
                    paths_stale_2s=S.TRANSIT, paths_stale_4s=S.TRANSIT, moved_far=H),
    S.TURN_IN: dict(nothing=S.TURN_IN, end_near=S.TURN_IN, depth_rise=S.TURN_IN, depth_rise_at_end=S.TURN_IN,
                    side_centred_after_turn=S.TRACK_FRONT,
                    side_centred_too_early=S.TURN_IN, front_centred_after_turn=S.TRACK_FRONT, over_turned=H,
                    paths_stale_2s=S.TURN_IN, paths_stale_4s=S.TURN_IN, moved_far=S.TURN_IN),
    S.DONE: {e: D for e in EVENTS},
    S.HELP: {e: H for e in EVENTS},
}


@pytest.mark.parametrize("state", list(EXPECT), ids=lambda s: s.name)
@pytest.mark.parametrize("event", list(EVENTS))
def test_every_state_and_event(state, event):
    mem = Memory(state=state, lane=0, counted_at=-10.0)
    inp = Inputs(**{**BASE, **EVENTS[event]})
    new, act = step(mem, inp, P, PLAN)
    assert new.state == EXPECT[state][event], (state.name, event, new.reason)
    if new.state in (S.HELP, S.DONE):
        assert act.mode == "stop" and act.reason
    if new.state == S.TURN_IN and state == S.TRANSIT:
        assert act.turn_dir == 1  # the end of L1 turns left
    if new.state == S.TRACK_FRONT and state == S.TURN_IN:
        assert new.lane == 1  # on the next lane


def test_slow_down_before_asking_for_help():
    _, act = step(Memory(), Inputs(**{**BASE, "front": STALE2, "back": STALE2}), P, PLAN)
    assert act.mode == "track" and act.speed_scale == P.slow_scale
    _, act = step(Memory(), Inputs(**BASE), P, PLAN)
    assert act.speed_scale == 1.0 and act.active_cameras == ("front",)


def test_back_camera_helps_while_the_front_one_sees_no_lane():
    now = PathObs(True, 0.0, 0.0, 0.9, 0.0)
    lost = PathObs(False, age_s=0.5)
    mem, act = step(Memory(), Inputs(**{**BASE, "front": lost, "back": None}), P, PLAN)
    assert act.active_cameras == ("front", "back") and mem.support  # asks for the back camera
    mem, act = step(mem, Inputs(**{**BASE, "front": PathObs(False, age_s=2.0), "back": now}), P, PLAN)
    assert act.speed_scale == 1.0 and mem.state == S.TRACK_FRONT  # the back camera's lane: no slowing
    mem, _ = step(mem, Inputs(**{**BASE, "front": PathObs(False, age_s=3.5), "back": now}), P, PLAN)
    assert mem.state == S.TRACK_FRONT  # not blind: no help needed
    for k in range(P.support_release_ticks):
        assert mem.support, k  # the front camera must be back for a while
        mem, act = step(mem, Inputs(**{**BASE, "front": now, "back": now}), P, PLAN)
    assert not mem.support and act.active_cameras == ("front",)


def test_last_lane_ends_at_the_turning_point():
    new, act = step(Memory(state=S.TRACK_BACK, lane=2), Inputs(**{**BASE, "side_depth_rise": True, "dist_to_end_m": 1.0}),
                    P, PLAN)
    assert new.state == S.DONE and act.mode == "stop"


def test_transit_counts_the_lanes_it_passes_to_skip_some():
    plan = Plan(("L1", "L3"), (True, True), (2, 2), (20.0, 0.0))  # skip one lane
    mem = Memory(state=S.TRANSIT)  # the finished lane is centred as the transit starts
    # leave it, flicker back to centred too soon (not a lane), pass L2 at 3 m, then L3 comes centred at 6 m
    seq = [(GOOD, 0.0), (OFF, 0.5), (GOOD, 0.8), (OFF, 1.5), (GOOD, 3.0), (OFF, 4.0), (GOOD, 6.0)]
    states = []
    for side, dist in seq:
        mem, _ = step(mem, Inputs(**{**BASE, "side": side, "odom_dist_m": dist}), P, plan)
        states.append(mem.state)
    assert states[:6] == [S.TRANSIT] * 6 and states[6] == S.TURN_IN


def test_whole_sequence_runs_through_every_state():
    mem = Memory()
    script = [
        (dict(dist_to_end_m=30.0), S.TRACK_FRONT),
        (dict(dist_to_end_m=11.5), S.TRACK_BACK),
        (dict(dist_to_end_m=5.0, side_depth_rise=True, odom_dist_m=8.0), S.TURN_OUT),
        (dict(odom_yaw_rad=math.radians(45), odom_dist_m=8.0), S.TURN_OUT),
        (dict(odom_yaw_rad=math.radians(89), side=GOOD, odom_dist_m=8.0), S.TRANSIT),
        (dict(odom_yaw_rad=math.radians(89), side=OFF, odom_dist_m=9.0), S.TRANSIT),
        (dict(odom_yaw_rad=math.radians(89), side=GOOD, odom_dist_m=10.9), S.TURN_IN),
        (dict(odom_yaw_rad=math.radians(179), odom_dist_m=11.0), S.TRACK_FRONT),
    ]
    for extra, want in script:
        mem, act = step(mem, Inputs(**{**BASE, "side": OFF, **extra}), P, PLAN)
        assert mem.state == want, (want.name, mem.reason)
    assert mem.lane == 1


def test_plan_from_the_field_map():
    fm = parse_field_map(Field(load_spec("crt")).field_map())  # lanes run east, L2 north of L1
    p = plan_sequence(fm)
    assert p.lanes == ("L1", "L2", "L3", "L4", "L5", "L6")
    assert p.turn_left[:3] == (True, False, True)  # serpentine: east end turns left, west end right
    s = plan_sequence(fm, "L2", count=3, skip=1)
    assert s.lanes == ("L2", "L4", "L6") and s.passes == (2, 2, 2)
    assert s.transit_max_m[0] == pytest.approx(2 * 2.9 * 1.5 + 2.0, rel=0.01)


@pytest.mark.integration
@pytest.mark.parametrize("name", ["crt", "vg3", "rn"])
def test_side_depth_rises_past_the_last_vines(name):
    """In each simulated vineyard: beside the vine line the left camera sees near returns; a
    metre past its end none; the detector needs a run of open frames."""
    from vinenav.geometry.depth import DepthRise, side_near_fraction
    from vinenav.sim.core import SimOptions, Simulator

    spec = load_spec(name)
    sim = Simulator(spec, SimOptions(width=320, height=240, start_lane=1, start_x_m=20.0))
    f = sim.field
    frac = {}
    for dx in (-30.0, -4.0, -2.0, 1.0, 2.5):
        e, n = f.to_enu(spec.line_length_m + dx, f.lane_center_y(1))
        sim.base.place(float(e), float(n), f.yaw)
        (fl,) = sim.frames(["left"])
        frac[dx] = side_near_fraction(fl.depth.array())
    sim.close()
    assert min(frac[-30.0], frac[-4.0], frac[-2.0]) > 0.04 and max(frac[1.0], frac[2.5]) < 0.003, frac
    rise = DepthRise(0.003, 3)
    seq = [frac[-4.0], frac[1.0], frac[-2.0], frac[1.0], frac[2.5], frac[2.5]]
    assert [rise(v) for v in seq] == [False, False, False, False, False, True]


@pytest.mark.integration
def test_a_gap_in_young_vines_is_not_the_end_of_the_line():
    """vg3, lane 2 driven west: its last 4 m before the end post have dead vines; the right
    camera sees only the trellis wire there, nothing a metre past the end post."""
    import math

    from vinenav.geometry.depth import DepthRise, side_near_fraction
    from vinenav.sim.core import SimOptions, Simulator

    spec = load_spec("vg3")
    sim = Simulator(spec, SimOptions(start_lane=1))
    f = sim.field
    frac = {}
    for x in (2.5, 1.5, -1.5):
        e, n = f.to_enu(x, f.lane_center_y(1))
        sim.base.place(float(e), float(n), f.yaw + math.pi)
        (fr,) = sim.frames(["right"])
        frac[x] = side_near_fraction(fr.depth.array())
    sim.close()
    assert 0.003 < min(frac[2.5], frac[1.5]) < 0.02 and frac[-1.5] < 0.003, frac
    rise = DepthRise()
    assert not any(rise(frac[2.5]) for _ in range(20))
    assert [rise(frac[-1.5]) for _ in range(rise.frames)][-1]


@pytest.mark.integration
def test_the_next_line_over_tells_a_gap_whose_wire_the_depth_lost():
    """vg3, lane 2 driven west, its last 4 m dead vines: with the wire's depth lost (as a D435's
    edge holes lose it) the near share reads open in the gap; the structure share (the next line
    over, standing within 6 m in the central columns) does not, until past the line's end."""
    import math

    from vinenav.geometry.camera_model import CameraModel
    from vinenav.geometry.depth import DepthRise, side_near_fraction, side_structure_fraction
    from vinenav.sim.core import SimOptions, Simulator

    name, lane, cam = "vg3", 1, "right"
    spec = load_spec(name)
    sim = Simulator(spec, SimOptions(width=320, height=240, start_lane=lane))
    f = sim.field
    stats = {}
    for d in (-2.5, -1.5, 1.5, 2.5):  # metres to the line end (x = 0, driven west), past it positive
        e, n = f.to_enu(-d, f.lane_center_y(lane))
        sim.base.place(float(e), float(n), f.yaw + math.pi)
        (fr,) = sim.frames([cam])
        depth = fr.depth.array()
        depth[depth < 2500] = 0  # the wire of the gap lost
        stats[d] = (side_near_fraction(depth),
                    side_structure_fraction(depth, CameraModel.of(fr.intrinsics, sim.robot.cameras[cam])))
    sim.close()
    assert all(near < 0.003 for near, _ in stats.values()), stats
    assert min(st for d, (_, st) in stats.items() if d < 0) > 0.01, stats
    assert max(st for d, (_, st) in stats.items() if d > 0) < 0.004, stats
    rise = DepthRise(0.003, 3, 0.004)
    assert not any(rise(*stats[-2.5]) for _ in range(10))
    assert [rise(*stats[2.5]) for _ in range(3)] == [False, False, True]


def test_depth_rise_needs_both_shares_open_and_reads_the_near_one_alone_without_structure():
    from vinenav.geometry.depth import DepthRise

    rise = DepthRise(0.003, 2, 0.004)
    assert [rise(0.001, 0.05) for _ in range(5)] == [False] * 5  # the next line over stands: a gap
    assert [rise(0.001, 0.001) for _ in range(2)] == [False, True]
    rise.reset()
    assert [rise(0.001, None) for _ in range(2)] == [False, True]  # no structure measured: near alone
    rise.reset()
    assert [rise(0.2, 0.0) for _ in range(3)] == [False] * 3


def test_depth_rise_needs_the_open_stretch_long_enough_as_well():
    """A gap of dead vines whose next line the depth also lost reads open for a few tenths of a
    metre: 8 frames at half speed are 0.2 m; the rise needs ``open_m`` of travel too."""
    from vinenav.geometry.depth import DepthRise

    rise = DepthRise(0.003, 3, 0.004, open_m=0.5)
    # open from 10 m on, 1/16 m a frame: 3 frames are not enough, 0.5 m of travel (8 more) is
    got = [rise(0.001, 0.001, 10.0 + k / 16) for k in range(14)]
    assert got.index(True) == 8 and all(got[8:])
    # a short open stretch (0.375 m), then the vines again: the stretch starts over
    rise.reset()
    assert not any(rise(0.001, 0.001, 20.0 + k / 16) for k in range(7))
    assert not rise(0.05, 0.05, 20.5)
    got = [rise(0.001, 0.001, 20.5 + k / 16) for k in range(1, 10)]
    assert got.index(True) == 8
    rise.reset()
    assert [rise(0.001, 0.001) for _ in range(3)] == [False, False, True]  # no odometry: frames alone


def test_distance_to_the_lane_end_from_the_low_cost_fix():
    from vinenav.autonomy.supervisor import distance_to_lane_end

    fm = parse_field_map(Field(load_spec("crt")).field_map())
    lane = fm.lane("L2")
    p = lane.end - 12.0 * lane.direction
    assert distance_to_lane_end(fm, "L2", True, *p) == pytest.approx(12.0, abs=1e-6)
    assert distance_to_lane_end(fm, "L2", False, *p) == pytest.approx(lane.length_m - 12.0, abs=1e-6)
    # along the lane: 2 m off the centre line changes nothing, and past the end it is negative
    side = np.array([-lane.direction[1], lane.direction[0]])
    assert distance_to_lane_end(fm, "L2", True, *(p + 2.0 * side)) == pytest.approx(12.0, abs=1e-6)
    past = lane.end + 6.0 * lane.direction
    assert distance_to_lane_end(fm, "L2", True, *past) == pytest.approx(-6.0, abs=1e-6)
    assert distance_to_lane_end(fm, "L2", False, *(lane.start - 1.5 * lane.direction)) == pytest.approx(-1.5, abs=1e-6)


def test_transit_holds_the_heading_the_side_camera_squares_and_turn_in_stops_at_a_quarter_turn():
    # the turn out ends 7 deg short of square: the side camera sees the finished lane 7 deg off
    side = PathObs(True, math.radians(7), 0.05, 0.9, 0.0)
    mem = Memory(state=S.TURN_OUT, lane=0)
    mem, act = step(mem, Inputs(**{**BASE, "side": side, "odom_yaw_rad": math.radians(83)}), P, PLAN)
    assert mem.state == S.TRANSIT and act.mode == "straight"
    assert math.degrees(act.yaw_target) == pytest.approx(90.0)  # 83 deg turned + 7 deg seen
    # a nearly centred view refines it; one far off the centre (perspective-biased) does not
    off = PathObs(True, math.radians(5), 0.6, 0.9, 0.0)
    m2, a2 = step(mem, Inputs(**{**BASE, "side": off, "odom_yaw_rad": math.radians(90)}), P, PLAN)
    assert math.degrees(a2.yaw_target) == pytest.approx(90.0)
    near = PathObs(True, math.radians(5), 0.1, 0.9, 0.0)
    m3, a3 = step(mem, Inputs(**{**BASE, "side": near, "odom_yaw_rad": math.radians(90)}), P, PLAN)
    assert math.degrees(a3.yaw_target) == pytest.approx(90.0 + P.heading_gain * 5.0)
    # the next lane counted: the turn in aims at a quarter turn from the held heading
    mem = replace(mem, counted_at=-10.0)
    mem, act = step(mem, Inputs(**{**BASE, "side": GOOD, "odom_yaw_rad": math.radians(90), "odom_dist_m": 3.0}),
                    P, PLAN)
    assert mem.state == S.TURN_IN and math.degrees(act.yaw_target) == pytest.approx(180.0)
    # not there yet: keeps turning, whatever the front camera says
    m4, a4 = step(mem, Inputs(**{**BASE, "odom_yaw_rad": math.radians(170)}), P, PLAN)
    assert m4.state == S.TURN_IN and a4.mode == "turn"
    # there, the front camera sees the lane ahead: tracking the next lane
    m5, _ = step(mem, Inputs(**{**BASE, "odom_yaw_rad": math.radians(179)}), P, PLAN)
    assert m5.state == S.TRACK_FRONT and m5.lane == 1
    # there, but no lane ahead for 3 s: nearer the lane's mouth first, then help
    lost = {**BASE, "front": PathObs(False, age_s=3.5), "odom_yaw_rad": math.radians(180)}
    m6, a6 = step(mem, Inputs(**{**lost, "odom_dist_m": 3.0}), P, PLAN)
    assert m6.state == S.TURN_IN and a6.mode == "straight"
    m6, a6 = step(mem, Inputs(**{**lost, "odom_dist_m": 3.0 + P.entry_creep_m}), P, PLAN)
    assert m6.state == H and a6.mode == "stop"


def test_back_camera_state_keeps_the_front_camera_while_it_still_sees_the_lane():
    """State 1 (TRACK_BACK) with ``front_support_m``: over its first metres the front camera
    still sees the lane ahead, and its paths are fused with the back camera's; once it has lost
    the lane, or after ``front_support_m``, the back camera (with the turn side's) goes on alone."""
    from dataclasses import replace

    stale = replace(GOOD, age_s=1.5)
    prm = replace(P, front_support_m=12.0)
    mem = Memory(state=S.TRACK_BACK, lane=0, entry_dist=10.0)
    side = "left"  # PLAN turns left after L1
    cases = [  # (odometry distance, front path) -> active cameras
        (11.0, GOOD, ("front", "back", side)),
        (21.9, GOOD, ("front", "back", side)),
        (22.1, GOOD, ("back", side)),  # 12 m into the state: past the lane's end, the headland ahead
        (12.0, stale, ("back", side)),  # the front camera has lost the lane
        (12.0, None, ("back", side)),
    ]
    for dist, front, cams in cases:
        new, act = step(mem, Inputs(**{**BASE, "odom_dist_m": dist, "front": front}), prm, PLAN)
        assert new.state == S.TRACK_BACK and act.camera == "back" and act.active_cameras == cams, (dist, front)
    _, act = step(mem, Inputs(**{**BASE, "odom_dist_m": 11.0}), P, PLAN)
    assert P.front_support_m == 0 and act.active_cameras == ("back", side)  # the default: the paper's state 1


def test_transit_counts_a_lane_only_where_the_map_has_it():
    """Seen from the headland, a vine line looked along can pass for a lane centred: with the
    map's spacing (3.4 m) a centred view 1 m early does not count; at the spacing it does; none
    there is a question."""
    plan = Plan(("L1", "L2"), (True, True), (1, 1), (20.0, 0.0), (3.4, 3.4))
    mem = Memory(state=S.TRANSIT)
    for side, dist in [(GOOD, 0.0), (OFF, 1.0), (GOOD, 2.4)]:  # the vine line at 2.4 m: not a lane
        mem, act = step(mem, Inputs(**{**BASE, "side": side, "odom_dist_m": dist}), P, plan)
        assert mem.state == S.TRANSIT and act.mode == "straight", dist
    mem, _ = step(mem, Inputs(**{**BASE, "side": GOOD, "odom_dist_m": 3.3}), P, plan)
    assert mem.state == S.TURN_IN
    # nothing centred within the tolerance: stop and ask, never a guess
    mem = Memory(state=S.TRANSIT)
    for dist in (0.0, 2.0, 3.4, 3.8):
        mem, _ = step(mem, Inputs(**{**BASE, "side": OFF, "odom_dist_m": dist}), P, plan)
    assert mem.state == S.TRANSIT
    mem, act = step(mem, Inputs(**{**BASE, "side": OFF, "odom_dist_m": 4.0}), P, plan)
    assert mem.state == S.HELP and act.mode == "stop" and "where the map has lane L2" in mem.reason


def test_transit_with_the_map_counts_an_unseen_skipped_lane_by_its_spacing():
    plan = Plan(("L1", "L3"), (True, True), (2, 2), (20.0, 0.0), (2.8, 2.8))
    mem = Memory(state=S.TRANSIT)
    # L2 is never seen centred; L3 is, 5.6 m on
    for dist in (0.0, 1.5, 2.8, 3.5, 4.5):
        mem, _ = step(mem, Inputs(**{**BASE, "side": OFF, "odom_dist_m": dist}), P, plan)
        assert mem.state == S.TRANSIT, dist
    mem, _ = step(mem, Inputs(**{**BASE, "side": GOOD, "odom_dist_m": 5.5}), P, plan)
    assert mem.state == S.TURN_IN and mem.passed == 2


def test_a_lane_just_turned_into_is_crept_into_before_asking_for_help():
    """The turn in ended on an accepted path; the front camera's paths are refused since: straight
    on at the slow speed on the entry heading for ``entry_creep_m``, then help. Not in a lane the
    robot started in or was put back on (no turn in before)."""
    turning = Memory(state=S.TURN_IN, lane=0, yaw_ref=math.radians(90))
    entered, _ = step(turning, Inputs(**{**BASE, "odom_yaw_rad": math.radians(89.5), "odom_dist_m": 10.0}), P, PLAN)
    assert entered.state == S.TRACK_FRONT and entered.turned_in and entered.lane == 1
    entered = replace(entered, entry_yaw=0.02)
    blind = {**BASE, "front": STALE4, "back": None}
    mem, act = step(entered, Inputs(**{**blind, "odom_dist_m": 10.5}), P, PLAN)
    assert mem.state == S.TRACK_FRONT and act.mode == "straight" and act.yaw_target == 0.02
    assert act.speed_scale == P.slow_scale and "creeping" in act.reason
    mem, act = step(entered, Inputs(**{**blind, "odom_dist_m": 10.0 + P.entry_creep_m}), P, PLAN)
    assert mem.state == S.HELP and act.mode == "stop"
    mem, act = step(replace(entered, turned_in=False), Inputs(**{**blind, "odom_dist_m": 10.5}), P, PLAN)
    assert mem.state == S.HELP and act.mode == "stop" and not mem.turned_in


def test_the_end_of_a_turn_in_creeps_toward_the_lane_before_asking_for_help():
    """Square to the lanes with the front camera's paths refused: straight on the lane's heading at
    the slow speed for ``entry_creep_m``, then help."""
    turning = Memory(state=S.TURN_IN, lane=0, yaw_ref=math.radians(90), entry_dist=5.0)
    square = {**BASE, "front": PathObs(False, age_s=3.5), "back": None, "odom_yaw_rad": math.radians(89.5)}
    mem, act = step(turning, Inputs(**{**square, "odom_dist_m": 5.5}), P, PLAN)
    assert mem.state == S.TURN_IN and act.mode == "straight" and act.yaw_target == math.radians(90)
    assert act.speed_scale == P.slow_scale
    mem, act = step(turning, Inputs(**{**square, "odom_dist_m": 5.0 + P.entry_creep_m}), P, PLAN)
    assert mem.state == S.HELP and act.mode == "stop"


@pytest.mark.parametrize("side", ["left", "right"])
def test_transit_drives_on_to_the_counted_lane_s_centre_line_before_turning_in(side):
    """The next lane counts when the side camera first sees it within ``centred_offset_m``: the
    robot then drives on at ``home_speed_scale`` until the lane's centre line, by the side
    camera's own view, runs through its centre, and turns in there (turned in at the band's edge
    it stood about 0.2 m off the new lane's centre line); not before ``home_map_margin_m`` short
    of where the map's spacing puts the lane; ``home_max_m`` on at most."""
    plan = Plan(("L1", "L2"), (side == "left", side == "left"), (1, 1), (20.0, 0.0), (2.5, 2.5))
    sign = 1.0 if side == "right" else -1.0  # the side camera's offset of a line ahead (test below)
    mem = Memory(state=S.TRANSIT)
    for dist, ahead in [(2.25, 0.24), (2.35, 0.14), (2.45, 0.05)]:
        mem, act = step(mem, Inputs(**{**BASE, "side": PathObs(True, 0.0, sign * ahead, 0.9, 0.0),
                                       "odom_dist_m": dist}), P, plan)
        assert mem.state == S.TRANSIT and act.mode == "straight" and act.speed_scale == P.home_speed_scale, dist
        assert mem.home_at == pytest.approx(dist + ahead)
    # a frame without the lane: carried on by odometry toward where the last view put the line
    mem, act = step(mem, Inputs(**{**BASE, "side": PathObs(False, age_s=0.1), "odom_dist_m": 2.46}), P, plan)
    assert mem.state == S.TRANSIT and mem.home_at == pytest.approx(2.5)
    mem, act = step(mem, Inputs(**{**BASE, "side": PathObs(True, 0.0, sign * 0.02, 0.9, 0.0),
                                   "odom_dist_m": 2.465}), P, plan)
    assert mem.state == S.TRANSIT and mem.home_at == pytest.approx(2.485)  # 2 cm to go
    mem, act = step(mem, Inputs(**{**BASE, "side": PathObs(True, 0.0, -sign * 0.005, 0.9, 0.0),
                                   "odom_dist_m": 2.475}), P, plan)  # the line just behind the centre
    assert mem.state == S.TURN_IN and act.mode == "turn" and mem.home_at is None
    # a side view that reads the lane centred too early (0.0 m, 0.4 m before the map has it): not
    # before home_map_margin_m short of the map's place, one spacing on from the transit's start
    mem = Memory(state=S.TRANSIT)
    for dist in (2.1, 2.2, 2.3, 2.39):
        mem, act = step(mem, Inputs(**{**BASE, "side": PathObs(True, 0.0, 0.0, 0.9, 0.0), "odom_dist_m": dist}),
                        P, plan)
        assert mem.state == S.TRANSIT and act.speed_scale == P.home_speed_scale, dist
    assert mem.map_at == pytest.approx(2.5)
    mem, _ = step(mem, Inputs(**{**BASE, "side": PathObs(True, 0.0, 0.0, 0.9, 0.0), "odom_dist_m": 2.41}), P, plan)
    assert mem.state == S.TURN_IN and mem.map_at is None
    # the view lost for good right after the count: turned in past the band, not driven on for ever
    mem = Memory(state=S.TRANSIT)
    mem, _ = step(mem, Inputs(**{**BASE, "side": PathObs(True, 0.0, sign * 0.24, 0.9, 0.0), "odom_dist_m": 2.25}),
                  P, plan)
    mem, _ = step(mem, Inputs(**{**BASE, "side": None, "odom_dist_m": 2.30}), P, plan)
    assert mem.state == S.TRANSIT
    mem, _ = step(mem, Inputs(**{**BASE, "side": None, "odom_dist_m": 2.25 + P.home_max_m + 0.01}), P, plan)
    assert mem.state == S.TURN_IN


@pytest.mark.parametrize("side", ["left", "right"])
def test_a_side_camera_s_offset_of_a_lane_ahead_has_the_sign_the_transit_reads(side):
    """A lane's centre line 0.2 m ahead of the robot's centre, running off to the side, seen by
    that side's camera (a perfect heatmap): its offset is -0.2 for the left camera, +0.2 for the
    right one, which ``_home_at`` turns into 0.2 m still to drive."""
    from vinenav.autonomy.supervisor import _home_at
    from vinenav.geometry.camera_model import CameraModel, clip_near, clip_to_image
    from vinenav.hardware.robot import load_robot
    from vinenav.learning.annotate import HeatmapRenderer
    from vinenav.model.path import extract_path
    from vinenav.sim.world import sim_intrinsics

    robot = load_robot()
    w, h = 160, 120
    cam = CameraModel.of(sim_intrinsics(robot, 640, 480), robot.cameras[side]).scaled(w, h)
    s = np.linspace(0.5, 30, 200) * (1.0 if side == "left" else -1.0)
    pts = np.column_stack([np.full_like(s, 0.2), s, np.zeros_like(s)])  # x = 0.2 m ahead, along +-y
    pc = cam.world_to_camera(pts, np.zeros(3), np.eye(3))
    pieces = [q for p in clip_near(pc, 0.3) for q in clip_to_image(cam.project(p), w, h)]
    heat = HeatmapRenderer(w // 2, h // 2, 15 * (w // 2) / 640, w, h).render(pieces).astype(np.float32) / 255
    p = extract_path(heat, cam)
    assert p.found, p.reason
    seen = PathObs(True, p.heading_rad, p.offset_m, 0.9, 0.0)
    assert _home_at(Memory(state=S.TRANSIT), Inputs(side=seen, odom_dist_m=5.0), P, side) == pytest.approx(5.2, abs=0.05)


def test_at_the_lane_s_end_the_back_camera_s_refused_paths_are_crept_through_to_the_turning_point():
    """TRACK_BACK with the back camera's paths refused for 3 s: farther than ``exit_window_m``
    from the lane's surveyed end, help (as ever); within it or past the end (the back camera
    looking into the lane from the headland; the DGPS reads metres behind) straight on at the slow
    speed on the state's entry heading, the turn-side camera still on, for ``exit_creep_m`` by the
    odometry at most, then help; a depth rise on the way is the turning point."""
    mem = Memory(state=S.TRACK_BACK, lane=0, entry_yaw=0.03, entry_dist=10.0)
    blind = {**BASE, "back": PathObs(False, age_s=3.5), "front": None, "odom_dist_m": 21.0}
    inside, act = step(mem, Inputs(**{**blind, "dist_to_end_m": P.exit_window_m + 0.5}), P, PLAN)
    assert inside.state == H and act.mode == "stop"
    for dist_to_end in (P.exit_window_m - 0.2, -0.5):
        crept, act = step(mem, Inputs(**{**blind, "dist_to_end_m": dist_to_end}), P, PLAN)
        assert crept.state == S.TRACK_BACK and act.mode == "straight" and act.yaw_target == 0.03
        assert act.speed_scale == P.slow_scale and act.active_cameras == ("back", "left") and "creeping" in act.reason
        assert act.camera == "back" and crept.crept_from == 21.0  # the back camera's next path is awaited
    # on by the odometry: still creeping short of exit_creep_m, help at it (the back path back
    # in between does not start the count again)
    on, act = step(crept, Inputs(**{**blind, "dist_to_end_m": -1.0, "odom_dist_m": 21.0 + P.exit_creep_m - 0.1}),
                   P, PLAN)
    assert on.state == S.TRACK_BACK and act.mode == "straight"
    seen, _ = step(on, Inputs(**{**BASE, "dist_to_end_m": -1.5, "odom_dist_m": 21.0 + P.exit_creep_m - 0.05}), P, PLAN)
    assert seen.state == S.TRACK_BACK and seen.crept_from == 21.0
    far, act = step(seen, Inputs(**{**blind, "dist_to_end_m": -2.0, "odom_dist_m": 21.0 + P.exit_creep_m}), P, PLAN)
    assert far.state == H and act.mode == "stop"
    turn, act = step(on, Inputs(**{**blind, "dist_to_end_m": -1.8, "side_depth_rise": True}), P, PLAN)
    assert turn.state == S.TURN_OUT and act.mode == "turn" and turn.crept_from is None
    # without a fix: the distance to the end by the odometry since the state began (end_radius_m from it)
    nofix, act = step(mem, Inputs(**{**blind, "dist_to_end_m": None, "odom_dist_m": 10.0 + P.end_radius_m - 1.0}),
                      P, PLAN)
    assert nofix.state == S.TRACK_BACK and act.mode == "straight"
