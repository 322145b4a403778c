"""A Husky-like skid-steer base: acceleration-limited tracking of ``cmd_vel``, wheel slip,
terrain following, and wheel odometry computed the way the real base's driver does (from the
wheel speeds and the nominal track), so odometry drifts as on a real robot. No MuJoCo here."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vinenav.hardware.robot import RobotDescription
from vinenav.sim.field import Field
from vinenav.sim.pose import terrain_pose


@dataclass
class BaseState:
    e: float
    n: float
    yaw: float  # ENU, counter-clockwise from east
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    v: float = 0.0  # achieved forward speed, m/s
    omega: float = 0.0  # achieved yaw rate, rad/s
    # wheel odometry (odom frame = pose at start)
    odom_x: float = 0.0
    odom_y: float = 0.0
    odom_yaw: float = 0.0
    left_travel_m: float = 0.0
    right_travel_m: float = 0.0
    left_mps: float = 0.0
    right_mps: float = 0.0


def _toward(x: float, target: float, max_step: float) -> float:
    return target if abs(target - x) <= max_step else x + math.copysign(max_step, target - x)


#: deceleration of a base whose e-stop holds (the motors braking: from 1 m/s to standstill in a third of a second)
BRAKE_MPS2 = 3.0


class DiffDriveBase:
    """``step(v, omega, dt)`` advances the base. Slip: each side's ground speed differs from its
    wheel speed by a slowly wandering fraction (``slip_std``); in-place turns scrub, so the
    achieved yaw rate is the wheels' nominal rate divided by a skid factor (>1 on soil)."""

    def __init__(self, robot: RobotDescription, field_: Field, e: float, n: float, yaw: float,
                 rng: np.random.Generator, slip_std: float = 0.02, skid: float = 1.08):
        self.robot = robot
        self.field = field_
        self.rng = rng
        self.slip_std = slip_std
        self.skid = skid
        self._slip = np.zeros(2)
        self._cmd = (0.0, 0.0)  # accel-limited command being executed
        self.braking = False  # an e-stop holds: the motors brake at BRAKE_MPS2, not at the commanded rate
        self.state = BaseState(e, n, yaw)
        self._settle()

    def _settle(self) -> None:
        s = self.state
        s.z, s.roll, s.pitch = terrain_pose(self.field, s.e, s.n, s.yaw, self.robot)

    def place(self, e: float, n: float, yaw: float) -> None:
        """Put the base down somewhere (an intervention): stopped, odometry keeps counting."""
        s = self.state
        s.e, s.n, s.yaw, s.v, s.omega = e, n, yaw, 0.0, 0.0
        self._cmd = (0.0, 0.0)
        self._settle()

    def step(self, v_cmd: float, omega_cmd: float, dt: float) -> BaseState:
        r = self.robot
        v_cmd = float(np.clip(v_cmd, -r.max_speed_mps, r.max_speed_mps))
        omega_cmd = float(np.clip(omega_cmd, -r.max_yaw_rate_radps, r.max_yaw_rate_radps))
        v, w = self._cmd
        brake = BRAKE_MPS2 / r.max_accel_mps2 if self.braking else 1.0  # harder, never softer
        v = _toward(v, v_cmd, max(1.0, brake) * r.max_accel_mps2 * dt)
        w = _toward(w, omega_cmd, max(1.0, brake) * r.max_yaw_accel_radps2 * dt)
        self._cmd = (v, w)
        half = r.track_m / 2
        wl, wr = v - w * half, v + w * half  # wheel surface speeds the MCU drives
        vmax = r.max_speed_mps + r.max_yaw_rate_radps * half
        wl, wr = float(np.clip(wl, -vmax, vmax)), float(np.clip(wr, -vmax, vmax))
        # slip wanders (first-order, ~1 s) around zero
        a = min(dt / 1.0, 1.0)
        self._slip += a * (-self._slip) + math.sqrt(2 * a) * self.slip_std * self.rng.standard_normal(2)
        gl, gr = wl * (1 - self._slip[0]), wr * (1 - self._slip[1])
        v_true = (gl + gr) / 2 * math.cos(self.state.pitch)
        w_true = (gr - gl) / (r.track_m * self.skid)
        s = self.state
        yaw_mid = s.yaw + w_true * dt / 2
        s.e += v_true * math.cos(yaw_mid) * dt
        s.n += v_true * math.sin(yaw_mid) * dt
        s.yaw = (s.yaw + w_true * dt + math.pi) % (2 * math.pi) - math.pi
        s.v, s.omega = v_true, w_true
        # odometry as the driver computes it: encoders see wheel speeds, nominal track
        s.left_mps, s.right_mps = wl, wr
        s.left_travel_m += wl * dt
        s.right_travel_m += wr * dt
        v_o, w_o = (wl + wr) / 2, (wr - wl) / r.track_m
        oy = s.odom_yaw + w_o * dt / 2
        s.odom_x += v_o * math.cos(oy) * dt
        s.odom_y += v_o * math.sin(oy) * dt
        s.odom_yaw = (s.odom_yaw + w_o * dt + math.pi) % (2 * math.pi) - math.pi
        self._settle()
        return s
