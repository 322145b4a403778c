"""Pure pursuit along the surveyed lanes with in-place turns at the lane ends. No I/O.

Route (serpentine, as the field trials drive): lane 1 start -> end and ``headland_m`` beyond,
turn in place toward the next lane, drive across to its entry point, turn in place to face
along it, track it end -> start, and so on.

Heading excursions (data collection, as in the paper where a person overrode the heading for
about 10 s mid-lane): every ``excursion_every_m`` along a lane the robot slows down and swings
its heading away from the lane and back, one sine period of ``excursion_s`` seconds whose
amplitude is drawn from [amplitude/2, amplitude] with a random side (seeded), while a weak
lateral term keeps it inside the lane. The images then show the lane from the headings a
camera-driven robot will meet, not only from its centre line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vinenav.mapping.fieldmap import FieldMap
from vinenav.mapping.geo import wrap_angle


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
    excursion_every_m: float = 0.0  # 0: no heading excursions
    excursion_deg: float = 30.0
    excursion_s: float = 10.0
    excursion_speed_mps: float = 0.25
    excursion_margin_m: float = 10.0  # none closer than this to a lane end
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0 <= self.excursion_deg <= 30:
            raise ValueError(f"excursion_deg must be within 0..30, got {self.excursion_deg}")
        if self.excursion_every_m < 0 or self.excursion_s <= 0:
            raise ValueError("excursion_every_m must be >= 0 and excursion_s > 0")


@dataclass
class Excursion:
    start_s_m: float  # where along the leg it starts
    amplitude_rad: float  # signed
    t0: float | None = None  # time it started (seconds, the caller's clock)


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
        self._rng = np.random.default_rng(self.p.seed)
        self._plans: dict[int, list[Excursion]] = {}
        self.excursion: Excursion | None = None  # the one under way
        self.excursions_done = 0

    def _excursions(self, i: int, length: float) -> list[Excursion]:
        plan = self._plans.get(i)
        if plan is None:
            plan = []
            every, margin = self.p.excursion_every_m, self.p.excursion_margin_m
            if every > 0:
                s = every
                while s < length - margin:
                    if s >= margin:
                        amp = math.radians(self.p.excursion_deg) * self._rng.uniform(0.5, 1.0)
                        plan.append(Excursion(float(s), float(amp * self._rng.choice([-1.0, 1.0]))))
                    s += every
            self._plans[i] = plan
        return plan

    @property
    def done(self) -> bool:
        return self.i >= len(self.legs)

    @property
    def leg(self) -> Leg | None:
        return None if self.done else self.legs[self.i]

    def command(self, e: float, n: float, yaw: float, t: float = 0.0) -> tuple[float, float]:
        """(v, omega) for the robot at ENU (e, n) with ENU yaw at time ``t`` (seconds; only
        excursions use it); advances through the legs."""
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
            if leg.in_lane:
                cmd = self._excursion_command(pos, yaw, leg, u, s, length, t)
                if cmd is not None:
                    return cmd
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

    def _excursion_command(self, pos, yaw, leg, u, s, length, t) -> tuple[float, float] | None:
        ex = self.excursion
        if ex is None:
            plan = self._excursions(self.i, length)
            if not plan or s < plan[0].start_s_m:
                return None
            ex = self.excursion = plan.pop(0)
            ex.t0 = t
        tau = t - ex.t0
        if tau >= self.p.excursion_s:
            self.excursion = None
            self.excursions_done += 1
            return None
        lane_yaw = math.atan2(u[1], u[0])
        r = pos - leg.a
        lateral = float(u[0] * r[1] - u[1] * r[0])  # left of the leg positive
        hold = float(np.clip(-0.5 * lateral, -0.2, 0.2))  # rad: stay inside the lane
        lim = math.radians(self.p.excursion_deg)
        want = lane_yaw + float(np.clip(ex.amplitude_rad * math.sin(2 * math.pi * tau / self.p.excursion_s) + hold, -lim, lim))
        w = float(np.clip(2.5 * float(wrap_angle(want - yaw)), -self.p.turn_rate_radps, self.p.turn_rate_radps))
        return self.p.excursion_speed_mps, w
