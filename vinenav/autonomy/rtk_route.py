"""RTK waypoint navigation as a controller of the control loop (``runtime/control.py``): the
route through the surveyed lanes followed on the RTK fix (``rtk_follower.Follower``), with heading
excursions for data collection; a stale (older than ``STALE_S``) or invalid fix stops the robot.
``nav/state`` names the lane driven or headed for and the cameras a collection records.

``services/rtk_nav`` (``vinenav rtk-nav``) runs :func:`navigate` on Zenoh; the collection drives
and the tests run it on an in-memory bus.
"""

from __future__ import annotations

import logging

from schemas import NAV_STATE, RTK, LaneState, NavState
from vinenav.autonomy.rtk_follower import Follower, FollowerParams, plan_route
from vinenav.geometry.frames import rtk_base_pose
from vinenav.hardware.robot import load_robot
from vinenav.mapping.fieldmap import load_field_map
from vinenav.mapping.geo import heading_to_yaw
from vinenav.runtime import Bus, SteppedClock
from vinenav.runtime.control import Output, Tick, run_controller

log = logging.getLogger("vinenav.rtk_nav")

STALE_S = 0.5


class FollowRoute:
    """The RTK waypoint follower as a controller of the control loop."""

    def __init__(self, bus: Bus, field_path: str, lane_ids: list[str] | None, params: FollowerParams | None,
                 exit_when_done: bool, cameras: tuple[str, ...], robot_path: str | None):
        self.bus, self.exit_when_done, self.cameras = bus, exit_when_done, cameras
        self.fm = load_field_map(field_path)
        self.lever = load_robot(robot_path).ins.position
        self.follower = Follower(plan_route(self.fm, lane_ids, (params or FollowerParams()).headland_m), params)
        self.lane_index = {ln.id: i for i, ln in enumerate(self.fm.lanes)}
        self.last_lane = self.follower.legs[-1].lane_id
        self.rtk = bus.subscribe(RTK)
        self.sim = isinstance(bus.clock, SteppedClock)
        self.fix = None
        self.last_logged = None

    async def pace(self) -> None:  # on the robot: every fix is answered
        self.fix = await self.rtk.recv()

    async def step(self, tick: Tick) -> Output:
        follower, fix = self.follower, self.fix
        if tick.sim is not None:
            ref = tick.sim.stamp_ns
            fix = self.fix = await tick.covering(self.rtk, RTK.key(), fix)
            need = tick.sim.inputs_ns.get(RTK.key(), 0)  # lockstep: the fix of this tick may still be on its way
            if need and (fix is None or fix.stamp_ns < need):
                log.warning("tick %d: the fix stamped %d ns never arrived", tick.sim.tick, need)
        else:
            ref = fix.stamp_ns
        usable = fix is not None and fix.valid and self.rtk.fresh(STALE_S)
        if usable:
            p, _ = rtk_base_pose(fix, self.fm.enu, self.lever)  # the INS lever arm taken off: matters on a slope
            v, w = follower.command(float(p[0]), float(p[1]), heading_to_yaw(fix.azimuth_deg), fix.stamp_ns / 1e9)
        else:
            v, w = 0.0, 0.0
        leg = follower.leg
        state = LaneState.DONE if follower.done else (
            LaneState.TRACK_FRONT if leg.kind == "follow" and leg.in_lane else
            LaneState.TRANSIT if leg.kind == "follow" else LaneState.TURN_OUT)
        lane_id = leg.lane_id if leg else self.last_lane
        reason = "rtk waypoint navigation" + (", heading excursion" if follower.excursion is not None else "")
        key = (state, lane_id, reason)
        if key != self.last_logged:
            self.last_logged = key
            log.info("%s %s%s", state.name, lane_id, " (heading excursion)" if follower.excursion else "")
        msg = NavState(state=state, lane_id=lane_id, lane_index=self.lane_index[lane_id],
                       active_cameras=list(self.cameras), reason=reason)
        done = follower.done and (self.exit_when_done or not self.sim)
        if done:
            log.info("route done")
        return Output(v, w, ref, msg, key, now_ns=self.bus.clock.now_ns(), valid=usable,
                      done=follower if done else None)


async def navigate(bus: Bus, field_path: str, lane_ids: list[str] | None = None,
                   params: FollowerParams | None = None, exit_when_done: bool = False,
                   cameras: tuple[str, ...] = ("front",), robot_path: str | None = None) -> Follower:
    """The route through ``lane_ids`` on RTK: ``cmd_vel`` for every fix (every tick in the simulator)."""
    return await run_controller(bus, FollowRoute(bus, field_path, lane_ids, params, exit_when_done, cameras,
                                                 robot_path), NAV_STATE)
