"""How fast the base may go: speed regulation as named constraints, each a speed limit (m/s)
that can be computed and tested alone, applied by one function, ``regulate``, in one order:

1. ``curvature_and_confidence``: the control law's speed (``control.speed_for``): lower on a
   bending path, down to the creep speed as the path's confidence falls;
2. ``path_age``: the last path older than ``slow_after_s``: a share of the top speed;
3. ``calibration``: a path the calibration of its weights is unsure of: a share of the top speed;
   these three go through the acceleration limit (``control.RateLimiter``);
4. ``state``: the lane state's cap (``supervisor.Action.speed_scale``: the back camera's last
   metres, a lost path, the transit);
5. ``perception_rate``: paths coming seldom (a starved perception): down to 30 % of the top speed;
   these two bound what leaves the limiter, at once (a cap is not ramped).

``slowest(v, limits)`` takes the lowest and names the one that binds; ``regulate`` applies the
whole ladder to a control law's command (the lane tracker's, with the caps its caller adds: the
navigator's state and perception rate), the slowest winning, and reports which bound it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vinenav.autonomy.control import ControlParams, speed_for

NONE = math.inf


@dataclass(frozen=True)
class Limit:
    name: str
    mps: float


def curvature_and_confidence(curvature_1pm: float, confidence: float, p: ControlParams) -> Limit:
    return Limit("curvature and confidence", speed_for(curvature_1pm, confidence, p))


def path_age(since_s: float, slow_after_s: float, scale: float, p: ControlParams) -> Limit:
    return Limit("path age", scale * p.v_max_mps if since_s > slow_after_s else NONE)


def calibration(unsure: bool, scale: float, p: ControlParams) -> Limit:
    return Limit("calibration", scale * p.v_max_mps if unsure else NONE)


def state(speed_scale: float, p: ControlParams) -> Limit:
    return Limit("state", speed_scale * p.v_max_mps)


def perception_rate(interval_s: float | None, full_s: float, slow_s: float, p: ControlParams) -> Limit:
    """Full speed with paths at least every ``full_s``, down to 30 % at ``slow_s`` and beyond."""
    if interval_s is None or interval_s <= full_s:
        return Limit("perception rate", p.v_max_mps)
    a = min(1.0, (interval_s - full_s) / (slow_s - full_s))
    return Limit("perception rate", p.v_max_mps * (1.0 - 0.7 * a))


def regulate(v: float, w: float, ramped: list[Limit], caps: list[Limit], limiter, dt: float) -> tuple[float, float, str]:
    """The speed ladder, applied once: ``v`` bounded by the ``ramped`` limits, then (v, w) through
    the acceleration ``limiter`` (``control.RateLimiter``), then bounded by the ``caps`` at once
    (a cap is not ramped). Returns (v, w, the name of the limit that bound, "" if none): a cap
    that binds names itself, else the ramped limit that did."""
    v, ramp_bound = slowest(v, ramped)
    v, w = limiter(v, w, dt)
    v, cap_bound = slowest(v, caps)
    return v, w, cap_bound or ramp_bound


def slowest(v: float, limits: list[Limit]) -> tuple[float, str]:
    """``v`` bounded by every limit, and the name of the one that binds ("" if none)."""
    binding = ""
    for lim in limits:
        if lim.mps < v:
            v, binding = lim.mps, lim.name
    return v, binding
