"""Interventions, counted as in the field trials, and the person who puts the robot back.

- collision: the footprint touches a post or a trunk;
- lane departure: more than ``lane_departure_m`` from the lane centre while tracking (inside
  the lane, away from its ends);
- no progress: less than ``progress_m`` of travel and ``progress_deg`` of turning in ``stall_s``;
- wrong lane: the robot enters a lane other than the one ``nav/state`` says it is heading for.

After an intervention the robot stands on the centre of the lane it should be in, where it
was along it, stopped, facing the way that lane is driven when ``nav/state`` says so
(``lane_forward``), else the way the robot was facing.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from vinenav.hardware.robot import RobotDescription
from vinenav.sim.field import Field
from vinenav.sim.skid_steer import BaseState

POST_R = 0.06
TRUNK_R = 0.05


@dataclass
class Intervention:
    kind: str  # collision | lane_departure | no_progress | wrong_lane
    detail: str
    e: float
    n: float
    reset_to: tuple[float, float, float]  # e, n, yaw


class Monitor:
    def __init__(self, field: Field, robot: RobotDescription, lane_departure_m: float = 0.6, stall_s: float = 20.0,
                 progress_m: float = 0.3, progress_deg: float = 15.0, end_margin_m: float = 2.0):
        self.field, self.robot = field, robot
        self.lane_departure_m = lane_departure_m
        self.stall_ns = int(stall_s * 1e9)
        self.progress_m, self.progress_rad = progress_m, math.radians(progress_deg)
        self.end_margin_m = end_margin_m
        obs = [(x, y, POST_R) for x, y, _ in field.posts] + [(p.x, p.y, TRUNK_R) for p in field.plants if p.alive]
        self._obs = np.array(obs)
        self._trail: deque[tuple[int, float, float, float]] = deque()
        self._lane_inside: int | None = None
        self.count = 0

    def lane_at(self, x: float, y: float) -> int | None:
        """The lane (index) whose strip contains field point (x, y), if it is between the line ends."""
        k = int(self.field.lane_at(x, y))
        return k if k >= 0 else None

    def _reset_pose(self, lane: int, x: float, yaw: float, forward: bool | None = None) -> tuple[float, float, float]:
        f = self.field
        x = float(np.clip(x, 0.8, f.spec.line_length_m - 0.8))
        e, n = f.to_enu(x, f.lane_center_y(lane))
        if forward is None:
            forward = math.cos(yaw - f.yaw) >= 0
        return float(e), float(n), f.yaw if forward else (f.yaw + math.pi + math.pi) % (2 * math.pi) - math.pi

    def check(self, s: BaseState, t_ns: int, nav_lane: int | None = None, nav_forward: bool | None = None
              ) -> Intervention | None:
        f, r = self.field, self.robot
        x, y = (float(v) for v in f.to_field(s.e, s.n))
        yaw_f = s.yaw - f.yaw
        lane = self.lane_at(x, y)
        near_lane = lane if lane is not None else int(np.clip(round(y / f.spec.lane_width_m - 0.5), 0, f.spec.lanes - 1))
        target = nav_lane if nav_lane is not None else near_lane

        def fire(kind: str, detail: str) -> Intervention:
            self.count += 1
            self._trail.clear()
            self._lane_inside = None
            return Intervention(kind, detail, s.e, s.n, self._reset_pose(target, x, s.yaw, nav_forward))

        # collision: obstacles in the robot frame against the footprint rectangle
        dx, dy = self._obs[:, 0] - x, self._obs[:, 1] - y
        near = (np.abs(dx) < 1.5) & (np.abs(dy) < 1.5)
        if near.any():
            c, sn = math.cos(yaw_f), math.sin(yaw_f)
            bx = c * dx[near] + sn * dy[near]
            by = -sn * dx[near] + c * dy[near]
            rad = self._obs[near, 2]
            hit = (np.abs(bx) < r.length_m / 2 + rad) & (np.abs(by) < r.width_m / 2 + rad)
            if hit.any():
                i = int(np.argmax(hit))
                kind = "post" if rad[i] == POST_R else "trunk"
                return fire("collision", f"hit a {kind} at x={x + dx[near][i]:.1f} m of lane {near_lane + 1}")
        # wrong lane: entering a lane that is not the one being navigated to
        if lane is not None and self._lane_inside is None and nav_lane is not None and lane != nav_lane:
            self._lane_inside = lane
            return fire("wrong_lane", f"entered lane {lane + 1} instead of lane {nav_lane + 1}")
        self._lane_inside = lane
        # lane departure while tracking
        if lane is not None and self.end_margin_m < x < f.spec.line_length_m - self.end_margin_m:
            off = y - f.lane_center_y(lane)
            if abs(off) > self.lane_departure_m:
                return fire("lane_departure", f"{off:+.2f} m from the centre of lane {lane + 1} at x={x:.1f} m")
        # no progress
        self._trail.append((t_ns, s.e, s.n, s.yaw))
        while self._trail and t_ns - self._trail[0][0] > self.stall_ns:
            self._trail.popleft()
        if self._trail and t_ns - self._trail[0][0] >= self.stall_ns * 0.999:
            arr = np.array(self._trail)
            moved = float(np.max(np.hypot(arr[:, 1] - s.e, arr[:, 2] - s.n)))
            turned = float(np.max(np.abs((arr[:, 3] - s.yaw + math.pi) % (2 * math.pi) - math.pi)))
            if moved < self.progress_m and turned < self.progress_rad:
                return fire("no_progress", f"moved {moved:.2f} m in {self.stall_ns / 1e9:.0f} s")
        return None
