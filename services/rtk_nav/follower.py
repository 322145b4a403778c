"""Pure pursuit along the surveyed lanes with in-place turns at the lane ends. No I/O.

Route (serpentine, as the field trials drive): lane 1 start -> end and ``headland_m`` beyond,
turn in place toward the next lane, drive across to its entry point, turn in place to face
along it, track it end -> start, and so on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...fieldmap import FieldMap
from ...geo import wrap_angle


@dataclass(frozen=True)
class Leg:
    kind: str  # "follow" | "turn"
    lane_id: str
    a: np.ndarray | None = None
    b: np.ndarray | None = None
    yaw: float = 0.0
    in_lane: bool = False  # a follow leg down a lane (vs across the headland)


@dataclass
class FollowerParams:
    speed_mps: float = 0.8
    turn_rate_radps: float = 0.6
    lookahead_m: float = 1.6
    headland_m: float = 1.8
    turn_tolerance_deg: float = 1.5
    end_slowdown_m: float = 1.5


def plan_route(fm: FieldMap, lane_ids: list[str] | None = None, headland_m: float = 1.8) -> list[Leg]:
    lanes = [fm.lane(i) for i in lane_ids] if lane_ids else list(fm.lanes)
    legs: list[Leg] = []
    for i, lane in enumerate(lanes):
        a, b = (lane.start, lane.end) if i % 2 == 0 else (lane.end, lane.start)
        d = (b - a) / np.linalg.norm(b - a)
        exit_pt = b + d * headland_m
        legs.append(Leg("follow", lane.id, a - d * 0.5, exit_pt, in_lane=True))
        if i + 1 < len(lanes):
            nxt = lanes[i + 1]
            na = nxt.end if i % 2 == 0 else nxt.start  # the next lane is entered from this end
            entry = na + d * headland_m
            across = entry - exit_pt
            legs.append(Leg("turn", nxt.id, yaw=math.atan2(across[1], across[0])))
            legs.append(Leg("follow", nxt.id, exit_pt, entry))
            legs.append(Leg("turn", nxt.id, yaw=math.atan2(-d[1], -d[0])))
    return legs


class Follower:
    def __init__(self, legs: list[Leg], params: FollowerParams | None = None):
        if not legs:
            raise ValueError("empty route")
        self.legs = legs
        self.p = params or FollowerParams()
        self.i = 0

    @property
    def done(self) -> bool:
        return self.i >= len(self.legs)

    @property
    def leg(self) -> Leg | None:
        return None if self.done else self.legs[self.i]

    def command(self, e: float, n: float, yaw: float) -> tuple[float, float]:
        """(v, omega) for the robot at ENU (e, n) with ENU yaw; advances through the legs."""
        while not self.done:
            leg = self.legs[self.i]
            if leg.kind == "turn":
                err = float(wrap_angle(leg.yaw - yaw))
                if abs(err) < math.radians(self.p.turn_tolerance_deg):
                    self.i += 1
                    continue
                w = float(np.clip(2.0 * err, -self.p.turn_rate_radps, self.p.turn_rate_radps))
                if abs(w) < 0.08:
                    w = math.copysign(0.08, err)
                return 0.0, w
            pos = np.array([e, n])
            seg = leg.b - leg.a
            length = float(np.linalg.norm(seg))
            u = seg / length
            s = float(np.dot(pos - leg.a, u))
            if s >= length - 0.05:
                self.i += 1
                continue
            target = leg.a + u * min(s + self.p.lookahead_m, length)
            rel = target - pos
            alpha = float(wrap_angle(math.atan2(rel[1], rel[0]) - yaw))
            if abs(alpha) > math.radians(60):  # far off heading: turn on the spot first
                return 0.0, float(np.clip(2.0 * alpha, -self.p.turn_rate_radps, self.p.turn_rate_radps))
            v = self.p.speed_mps
            left = length - s
            if left < self.p.end_slowdown_m and not leg.in_lane:
                v = max(0.25, v * left / self.p.end_slowdown_m)
            ld = max(float(np.linalg.norm(rel)), 0.3)
            return v, float(np.clip(2 * v * math.sin(alpha) / ld, -1.5, 1.5))
        return 0.0, 0.0
