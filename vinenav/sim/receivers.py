"""Simulated receivers, publishing what the real drivers publish.

- RTK GNSS-INS (NovAtel SMART7-like, ``gps/rtk``): the position of the INS output point (the
  robot description's ``ins`` lever arm) with centimetre noise, attitude with tenth-of-a-degree
  noise, INS_RTKFIXED.
- Low-cost DGPS (Swift Duro-like, ``gps/dgps``): an error that wanders slowly (first-order
  random walk, time constant ``tau_s``) and stays within about ``max_m``; course over ground
  from the motion.
"""

from __future__ import annotations

import math

import numpy as np

from schemas import GnssFix, RtkFix
from vinenav.geometry.frames import ins_from_base, rpy_matrix
from vinenav.mapping.geo import EnuFrame, yaw_to_heading
from vinenav.sim.skid_steer import BaseState


class RtkReceiver:
    def __init__(self, enu: EnuFrame, rng: np.random.Generator, pos_std_m: float = 0.01, att_std_deg: float = 0.1,
                 lever_m: np.ndarray | None = None):
        self.enu, self.rng = enu, rng
        self.pos_std_m, self.att_std_deg = pos_std_m, att_std_deg
        self.lever_m = np.zeros(3) if lever_m is None else np.asarray(lever_m, float)

    def fix(self, s: BaseState, stamp_ns: int) -> RtkFix:
        de, dn, du = self.rng.normal(0, self.pos_std_m, 3)
        pe, pn, pu = ins_from_base([s.e, s.n, s.z], rpy_matrix(s.roll, s.pitch, s.yaw), self.lever_m)
        lat, lon, h = self.enu.to_geodetic(pe + de, pn + dn, pu + du)
        a = self.att_std_deg
        return RtkFix(
            stamp_ns=stamp_ns, frame_id="base_link", lat_deg=lat, lon_deg=lon, height_m=h,
            roll_deg=math.degrees(s.roll) + self.rng.normal(0, a / 2),
            pitch_deg=math.degrees(s.pitch) + self.rng.normal(0, a / 2),
            azimuth_deg=(yaw_to_heading(s.yaw) + self.rng.normal(0, a)) % 360.0,
            north_mps=s.v * math.sin(s.yaw), east_mps=s.v * math.cos(s.yaw),
            lat_std_m=self.pos_std_m, lon_std_m=self.pos_std_m, height_std_m=self.pos_std_m * 1.5,
            roll_std_deg=a / 2, pitch_std_deg=a / 2, azimuth_std_deg=a,
            pos_type="INS_RTKFIXED", ins_status="INS_SOLUTION_GOOD")


class DgpsReceiver:
    def __init__(self, enu: EnuFrame, rng: np.random.Generator, sigma_m: float = 1.8, tau_s: float = 60.0,
                 max_m: float = 5.0):
        self.enu, self.rng = enu, rng
        self.sigma_m, self.tau_s, self.max_m = sigma_m, tau_s, max_m
        self.error = rng.normal(0, sigma_m, 2)
        self._last_ns: int | None = None

    def fix(self, s: BaseState, stamp_ns: int) -> GnssFix:
        if self._last_ns is not None:
            dt = (stamp_ns - self._last_ns) / 1e9
            a = min(dt / self.tau_s, 1.0)
            self.error += -a * self.error + math.sqrt(2 * a) * self.sigma_m * self.rng.standard_normal(2)
            norm = float(np.hypot(*self.error))
            if norm > self.max_m:
                self.error *= self.max_m / norm
        self._last_ns = stamp_ns
        lat, lon, h = self.enu.to_geodetic(s.e + self.error[0], s.n + self.error[1], s.z + self.rng.normal(0, 1.0))
        moving = abs(s.v) > 0.1
        return GnssFix(stamp_ns=stamp_ns, frame_id="gps", lat_deg=lat, lon_deg=lon, alt_m=h, quality=2,
                       num_sats=int(self.rng.integers(12, 19)), hdop=round(float(self.rng.uniform(0.7, 1.2)), 2),
                       speed_mps=abs(s.v), course_deg=yaw_to_heading(s.yaw if s.v >= 0 else s.yaw + math.pi) if moving else None)
