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

import numpy as np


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


# ---------------------------------------------------------------------------- fusing paths over time


@dataclass
class FilterParams:
    q_lateral: float = 0.02**2  # m^2/s: lateral drift the odometry does not see (slip, lane bends)
    q_heading: float = math.radians(1.0) ** 2  # rad^2/s
    r_lateral_front: float = 0.03**2  # m^2 at confidence 1: measurement noise of the front camera
    r_heading_front: float = math.radians(0.6) ** 2
    back_scale: float = 6.0  # a back-camera line without its points, extended to the robot: offset worse
    r_lateral_back: float = 0.08**2  # m^2: the back camera's line where it sees it (its points' centre)
    r_heading_back: float = math.radians(1.0) ** 2  # its heading's noise, around its bias
    bias_back: float = math.radians(1.0) ** 2  # prior of the back camera's heading bias (0: none)
    q_bias_back: float = math.radians(0.05) ** 2  # rad^2/s: how fast that bias may change
    gate_sigma: float = 4.0  # a measurement this many sigmas off is not used
    back_reset_scale: int = 3  # refused back-camera lines must agree this many times longer to reset the estimate
    confidence_power: float = 2.0  # measurement noise grows as 1 / confidence**power
    reset_min_confidence: float = 0.5  # refused paths below this never reset the estimate


class LineFilter:
    """A Kalman filter of the robot's pose relative to the lane line, x = (e_y, e_psi) (the
    robot's distance left of the line and its heading to it), propagated with odometry
    (d(e_y)/dt = v sin(e_psi), d(e_psi)/dt = omega) and corrected by every camera's path.

    The paper's back-camera tracking extended the back camera's path ahead of the robot and
    found control less stable: the line is seen 1.5-12 m behind, so at the robot its heading
    noise becomes offset noise. Here each measurement counts by its noise: a back-camera line
    weighs less (``back_scale``), so does a path of low confidence (noise as 1/confidence^2),
    between frames the odometry carries the estimate, and a path far off the prediction
    (``gate_sigma``) is refused. Refused paths restart the filter only when they are confident
    and agree among themselves: on vg3 a blinded front camera gave runs of consistent but
    wrong lines at confidence 0.3-0.5."""

    def __init__(self, p: FilterParams | None = None):
        self.p = p or FilterParams()
        self.x: np.ndarray | None = None  # (e_y, e_psi)
        self.P = np.eye(2)
        self.rejected = 0
        self._refused: list[np.ndarray] = []  # refusals in a row: after ``reset_after`` consistent
        self.reset_after = 8  # ones the filter starts again from the paths
        self.consistent = (0.15, math.radians(3.0))  # m, rad: how close those paths must agree

    @property
    def heading_bias(self) -> float | None:
        """The back camera's heading bias (rad) once its lines are measured where seen."""
        return None if self.x is None or len(self.x) < 3 else float(self.x[2])

    def predict(self, v: float, omega: float, dt: float) -> None:
        if self.x is None:
            return
        n = len(self.x)  # 3 once a back-camera line added its heading bias (a constant)
        ey, ep = self.x[:2]
        F = np.eye(n)
        F[0, 1] = v * dt * math.cos(ep)
        self.x = self.x.copy()
        self.x[:2] = ey + v * dt * math.sin(ep), ep + omega * dt
        q = [self.p.q_lateral * dt, self.p.q_heading * dt, self.p.q_bias_back * dt][:n]
        self.P = F @ self.P @ F.T + np.diag(q)

    @staticmethod
    def _seen_at(x: np.ndarray, at_x: float) -> tuple[np.ndarray, np.ndarray]:
        """A back-camera line as the state predicts it where the camera sees it, (y(at_x),
        heading + bias), and its Jacobian."""
        ey, ep = x[:2]
        b = x[2] if len(x) > 2 else 0.0
        cp = math.cos(ep)
        H = np.array([[-1 / cp, -(ey * math.sin(ep) + at_x) / cp**2, 0.0], [0.0, 1.0, 1.0]])
        return np.array([-ey / cp - at_x * math.tan(ep), ep + b]), H[:, :len(x)]

    def update(self, psi: float, c: float, confidence: float, camera: str = "front",
               at_x: float | None = None) -> bool:
        """Correct with one camera's line (heading psi, offset c in base_link).

        A back-camera line with ``at_x`` (the forward distance, negative, of the centre of the
        points it was fitted to) is measured where the camera sees it: the lateral position of
        the line at ``at_x`` and its heading. Its offset at the robot is not measured but
        follows through the model, y(at_x) = -e_y / cos(e_psi) - at_x tan(e_psi), so a heading
        error is not extended past the robot as an offset error. Such a line's heading is taken
        as e_psi + b: the first one adds the back camera's heading bias b to the state, which
        the robot's motion makes observable (the offsets at the camera change as v sin(e_psi),
        and the odometry says how). Without ``at_x`` (or from the front camera) the line is
        taken at the robot (e_y, e_psi)."""
        scale_c = 1 / max(confidence, 0.05) ** self.p.confidence_power
        z0 = np.array([-c * math.cos(psi), -psi])  # the line as (e_y, e_psi): for a (re)start
        seen = camera == "back" and at_x is not None
        if seen:
            z = np.array([c + at_x * math.tan(psi), -psi])
            R = np.diag([self.p.r_lateral_back * scale_c, self.p.r_heading_back * scale_c])
            J = np.array([[-1.0, -at_x], [0.0, 1.0]])  # d(e_y, e_psi) / d(y(at_x), -psi) near the line
            P0 = J @ R @ J.T
        else:
            z = z0
            scale = (self.p.back_scale if camera == "back" else 1.0) * scale_c
            R = P0 = np.diag([self.p.r_lateral_front * scale, self.p.r_heading_front * max(1.0, scale / 2)])
        if self.x is None:
            self.x, self.P = z0, P0
            return True
        if seen and len(self.x) == 2 and self.p.bias_back > 0:  # add the back camera's bias to the state
            self.x = np.append(self.x, 0.0)
            self.P = np.block([[self.P, np.zeros((2, 1))], [np.zeros((1, 2)), np.array([[self.p.bias_back]])]])
        hx, H = self._seen_at(self.x, at_x) if seen else (self.x[:2], np.eye(2, len(self.x)))
        S = H @ self.P @ H.T + R
        y = z - hx
        if float(y @ np.linalg.solve(S, y)) > self.p.gate_sigma**2:
            self.rejected += 1
            if confidence < self.p.reset_min_confidence:
                return False  # a doubtful path: neither used nor a reason to doubt the estimate
            # the back camera sees the lane 1.5-12 m behind: its line must disagree longer
            need = self.reset_after * (self.p.back_reset_scale if camera == "back" else 1)
            self._refused = (self._refused + [z0])[-need:]
            if len(self._refused) >= need:
                zs = np.array(self._refused)
                spread = np.abs(zs - np.median(zs, axis=0)).max(axis=0)
                if spread[0] <= self.consistent[0] and spread[1] <= self.consistent[1]:
                    # the paths agree with each other, not with the estimate: the estimate is wrong
                    self.x, self.P, self._refused = np.median(zs, axis=0), P0, []
                    return True
            return False
        self._refused = []
        K = self.P @ H.T @ np.linalg.inv(S)
        self.x = self.x + K @ y
        self.P = (np.eye(len(self.x)) - K @ H) @ self.P
        return True

    def line(self) -> tuple[float, float] | None:
        """The filtered line as (psi, c) in base_link."""
        if self.x is None:
            return None
        ey, ep = self.x[:2]
        psi = -ep
        return psi, -ey / math.cos(psi)
