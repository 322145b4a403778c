"""Rigid transforms between the world (ENU), ``base_link`` and the camera optical frames.

Conventions (these are the whole stack's; docs/backbone.md): ENU world; ``base_link`` x forward, y left, z up; attitude as
ROS roll (left side up positive), pitch (nose down positive) and ENU yaw (counter-clockwise from
east), composed R = Rz(yaw) Ry(pitch) Rx(roll). ``gps/rtk`` carries roll/pitch in this
convention and the azimuth clockwise from north (``geo.heading_to_yaw`` converts it).
"""

from __future__ import annotations

import numpy as np


def rpy_matrix(roll, pitch, yaw) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll): base_link vectors into the world. Scalars give (3, 3);
    arrays of N angles give (N, 3, 3)."""
    r, p, y = (np.asarray(a, float) for a in (roll, pitch, yaw))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    R = np.stack([
        np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1),
        np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1),
        np.stack([-sp, cp * sr, cp * cr], -1),
    ], -2)
    return R


def base_from_ins(ins_w, R_wb, lever_b) -> np.ndarray:
    """World position of base_link's origin from the world position of the INS reference point
    (what ``gps/rtk`` reports) and its lever arm in base_link. Broadcasts over N poses."""
    return np.asarray(ins_w, float) - np.einsum("...ij,j->...i", R_wb, np.asarray(lever_b, float))


def ins_from_base(base_w, R_wb, lever_b) -> np.ndarray:
    return np.asarray(base_w, float) + np.einsum("...ij,j->...i", R_wb, np.asarray(lever_b, float))


def rtk_base_pose(fix, enu, lever_b) -> tuple[np.ndarray, np.ndarray]:
    """(base_link origin in ENU (3,), R_wb (3, 3)) of one ``gps/rtk`` fix."""
    from vinenav.mapping.geo import heading_to_yaw

    R = rpy_matrix(np.radians(fix.roll_deg), np.radians(fix.pitch_deg), heading_to_yaw(fix.azimuth_deg))
    p = np.array(enu.to_enu(fix.lat_deg, fix.lon_deg, fix.height_m), float)
    return base_from_ins(p, R, lever_b), R
