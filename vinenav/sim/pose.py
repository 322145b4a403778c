"""Where a robot standing on the terrain is: height, roll and pitch from its four wheel contacts."""

from __future__ import annotations

import math

import numpy as np

from vinenav.hardware.robot import RobotDescription
from vinenav.sim.field import Field


def terrain_pose(field: Field, e: float, n: float, yaw: float, robot: RobotDescription) -> tuple[float, float, float]:
    """(z, roll, pitch) in ENU for a base at (e, n) with ENU yaw; roll/pitch follow the plane
    through the wheel contacts (pitch positive nose down, ROS convention)."""
    c, s = math.cos(yaw), math.sin(yaw)
    hx, hy = robot.wheelbase_m / 2, robot.track_m / 2
    pts = np.array([[hx, hy], [hx, -hy], [-hx, hy], [-hx, -hy]])
    we = e + c * pts[:, 0] - s * pts[:, 1]
    wn = n + s * pts[:, 0] + c * pts[:, 1]
    fx, fy = field.to_field(we, wn)
    z = field.terrain.height(fx, fy)
    front, back = z[:2].mean(), z[2:].mean()
    left, right = z[[0, 2]].mean(), z[[1, 3]].mean()
    pitch = -math.atan2(front - back, 2 * hx)  # nose up on an uphill: negative pitch
    roll = math.atan2(left - right, 2 * hy)  # left side higher: positive roll about +x
    return float(z.mean()), roll, pitch


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """MuJoCo (w, x, y, z) quaternion of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])
