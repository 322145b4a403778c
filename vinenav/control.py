"""Lane tracking control in the bird's-eye view: pure functions, no I/O.

The reference is the detected path in base_link (x forward, y left): a line with heading
``psi`` (direction relative to the robot's x axis, counter-clockwise positive) and offset ``c``
(its y at x = 0). With a lateral setpoint ``d`` (0 = on the path, the lane centre; positive =
keep the robot ``d`` metres to the left of it, e.g. to image one side of a lane at a constant
distance) the errors are

    e_y   = -c cos(psi) - L sin(psi) - d   (the look-ahead point's signed distance left of the line)
    e_psi = -psi                  (the robot's heading relative to the line)

The unicycle relative to a straight line: d(e_y)/dt = v sin(e_psi), d(e_psi)/dt = omega. Feedback
linearization takes the lateral acceleration as the input, d2(e_y)/dt2 = v cos(e_psi) omega = u,
and a PD law on the lateral error sets it, u = -kp e_y - kd d(e_y)/dt, so

    omega = (-kp e_y - kd v sin(e_psi)) / (v cos(e_psi))

which makes the lateral error a critically damped second-order system (kd = 2 sqrt(kp)) at any
speed. The errors are taken at a look-ahead ``lookahead_m`` along the robot's axis, which
absorbs the frame-to-command latency. Speed: ``v_max`` scaled down by the path's curvature and
by a low confidence; then velocity and acceleration limits (``RateLimiter``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class ControlParams:
    v_max_mps: float = 0.8
    v_min_mps: float = 0.15
    omega_max_radps: float = 0.8
    accel_mps2: float = 0.5
    alpha_radps2: float = 1.5
    natural_freq: float = 0.8  # rad/s of the lateral error dynamics (kp = w^2, kd = 2 w)
    lookahead_m: float = 0.3
    offset_setpoint_m: float = 0.0
    curvature_gain: float = 4.0  # v = v_max / (1 + gain * |curvature|)
    confidence_full: float = 0.6  # at or above: full speed
    confidence_min: float = 0.2  # below: creep at v_min
    max_heading_err_rad: float = math.radians(60)


def errors(psi: float, c: float, d: float = 0.0, lookahead_m: float = 0.0) -> tuple[float, float]:
    """(e_y, e_psi) of the robot relative to the path line, ``lookahead_m`` ahead along the robot."""
    # signed distance of the look-ahead point (L, 0) from the line through (0, c) along
    # (cos psi, sin psi), positive to the line's left: cross(direction, point - (0, c))
    e_y = -c * math.cos(psi) - lookahead_m * math.sin(psi)
    return e_y - d, -psi


def pd_feedback_linearized(e_y: float, e_psi: float, v: float, p: ControlParams) -> float:
    """omega from the PD law on the lateral error through feedback linearization."""
    kp = p.natural_freq**2
    kd = 2.0 * p.natural_freq
    e_psi = max(-p.max_heading_err_rad, min(p.max_heading_err_rad, e_psi))
    v = max(abs(v), p.v_min_mps) * (1 if v >= 0 else -1)
    u = -kp * e_y - kd * v * math.sin(e_psi)
    w = u / (v * math.cos(e_psi))
    return max(-p.omega_max_radps, min(p.omega_max_radps, w))


def speed_for(curvature: float, confidence: float, p: ControlParams) -> float:
    v = p.v_max_mps / (1.0 + p.curvature_gain * abs(curvature))
    if confidence >= p.confidence_full:
        scale = 1.0
    elif confidence <= p.confidence_min:
        scale = 0.0
    else:
        scale = (confidence - p.confidence_min) / (p.confidence_full - p.confidence_min)
    return max(p.v_min_mps, min(p.v_max_mps, p.v_min_mps + (v - p.v_min_mps) * scale))


def track(psi: float, c: float, curvature: float, confidence: float, p: ControlParams) -> tuple[float, float]:
    """(v, omega) that bring the robot onto the path (plus its setpoint) and along it."""
    v = speed_for(curvature, confidence, p)
    e_y, e_psi = errors(psi, c, p.offset_setpoint_m, p.lookahead_m)
    return v, pd_feedback_linearized(e_y, e_psi, v, p)


class RateLimiter:
    """Velocity and acceleration limits on (v, omega), stateful across control ticks."""

    def __init__(self, p: ControlParams):
        self.p = p
        self.v = 0.0
        self.w = 0.0

    def __call__(self, v: float, w: float, dt: float) -> tuple[float, float]:
        p = self.p
        v = max(-p.v_max_mps, min(p.v_max_mps, v))
        w = max(-p.omega_max_radps, min(p.omega_max_radps, w))
        dv, dw = p.accel_mps2 * dt, p.alpha_radps2 * dt
        self.v += max(-dv, min(dv, v - self.v))
        self.w += max(-dw, min(dw, w - self.w))
        return self.v, self.w

    def reset(self, v: float = 0.0, w: float = 0.0) -> None:
        self.v, self.w = v, w
