"""The robot's position for the lane-end trigger: the low-cost GPS checked against odometry.

The DGPS fix says when the lane's end is near (``supervisor.Params.end_radius_m``): the hand-over
to the back camera. A metres-level receiver can jump (multipath under a canopy, a reacquisition)
or go silent, and a 10 m jump near a lane end would start the hand-over 10 m early. So the
position is dead-reckoned on odometry between fixes and every fix is checked against that
prediction:

- **Prediction.** Each odometry increment (signed distance along the robot's heading) moves the
  estimate in ENU along the odometry yaw plus ``yaw_offset``, the angle between the odometry
  frame and ENU. The offset is learnt while the robot tracks a lane: then it faces along the
  lane, whose ENU direction the field map gives (``observe_heading``).
- **Gate.** A fix is accepted when it lies within ``base_m + drift_per_m * travelled`` of the
  prediction, ``travelled`` being the odometry distance since the last accepted fix: the
  receiver's own error (``base_m``, 3 m for a DGPS/SBAS receiver at 2 sigma and more) plus the
  odometry's drift (``drift_per_m``, 5 % of the distance: wheel slip on grass and the heading
  error of a skid-steer base). An accepted fix is blended in by the variances of the two (a
  Kalman update: the receiver's noise ``fix_sigma_m`` against the estimate's, which grows with
  the distance travelled); a refused one is counted and the estimate carries on on odometry.
- **Loss.** With no fix the estimate carries on on odometry alone, so the lane end still comes at
  the right place: over a 120 m lane the drift bound is 6 m, under the 12 m end radius.
- **Relock.** When the refused fixes agree with one another (each within ``base_m`` of the one
  before, moved on by odometry) for ``relock_after_m`` of travel, the estimate, not the receiver,
  is taken to be wrong, and the newest fix is accepted: a wrong first fix or a wrong offset does
  not blind the gate for good.

No I/O: ``Navigator`` feeds it odometry and fixes and asks ``position``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class GateParams:
    base_m: float = 3.0  # the receiver's error that is always allowed
    drift_per_m: float = 0.05  # odometry error per metre travelled since the last accepted fix
    relock_after_m: float = 40.0  # refused fixes that agree with each other this long: accepted
    fix_sigma_m: float = 1.0  # the receiver's noise, one sigma (a DGPS / SBAS fix)
    odom_var_per_m: float = 0.05  # m^2 of position variance added per metre travelled
    heading_gain: float = 0.05  # per observation: how fast the odometry-to-ENU offset is learnt


class DgpsGate:
    def __init__(self, params: GateParams | None = None):
        self.p = params or GateParams()
        self.en: tuple[float, float] | None = None  # the estimate (ENU, m)
        self.yaw_offset: float | None = None  # ENU yaw - odometry yaw (rad)
        self.var = 0.0  # the estimate's variance per axis (m^2)
        self.since_fix_m = 0.0  # odometry distance since the last accepted fix
        self.accepted = 0
        self.refused = 0
        self.relocks = 0
        self.last: str = ""  # what the newest fix became, for nav/state and the log
        self._chain: tuple[float, float] | None = None  # the newest refused fix, moved on by odometry
        self._chain_m = 0.0

    # ------------------------------------------------------------------ inputs

    def observe_heading(self, odom_yaw_rad: float, enu_yaw_rad: float) -> None:
        """The robot is known to face ``enu_yaw_rad`` (tracking a lane, centred and straight)."""
        off = enu_yaw_rad - odom_yaw_rad
        if self.yaw_offset is None:
            self.yaw_offset = off
        else:
            d = math.atan2(math.sin(off - self.yaw_offset), math.cos(off - self.yaw_offset))
            self.yaw_offset += self.p.heading_gain * d

    def move(self, ds_m: float, odom_yaw_rad: float) -> None:
        """An odometry increment: ``ds_m`` along the heading (negative backwards) at ``odom_yaw_rad``."""
        self.since_fix_m += abs(ds_m)
        self.var += self.p.odom_var_per_m * abs(ds_m) + (self.p.drift_per_m * ds_m) ** 2
        if self.yaw_offset is None:
            if self.en is not None and abs(ds_m) > 0:  # moving with no known heading: position unknown
                self.en = None
            return
        c, s = math.cos(odom_yaw_rad + self.yaw_offset), math.sin(odom_yaw_rad + self.yaw_offset)
        if self.en is not None:
            self.en = (self.en[0] + ds_m * c, self.en[1] + ds_m * s)
        if self._chain is not None:
            self._chain = (self._chain[0] + ds_m * c, self._chain[1] + ds_m * s)
            self._chain_m += abs(ds_m)

    def fix(self, e: float, n: float) -> bool:
        """A valid DGPS fix in ENU: accepted (True) or refused (False)."""
        if self.en is None:
            return self._accept(e, n, "first fix" if self.accepted == 0 else "fix after an unknown stretch", reset=True)
        err = math.hypot(e - self.en[0], n - self.en[1])
        bound = self.bound_m
        if err <= bound:
            return self._accept(e, n, f"fix {err:.1f} m from odometry")
        if self._chain is not None and math.hypot(e - self._chain[0], n - self._chain[1]) <= self.p.base_m:
            if self._chain_m >= self.p.relock_after_m:
                self.relocks += 1
                return self._accept(e, n, f"relocked: fixes {err:.1f} m from odometry agreed for "
                                          f"{self._chain_m:.0f} m", reset=True)
        else:
            self._chain_m = 0.0
        self._chain = (e, n)
        self.refused += 1
        self.last = f"fix refused: {err:.1f} m from odometry (bound {bound:.1f} m)"
        return False

    def _accept(self, e: float, n: float, why: str, reset: bool = False) -> bool:
        r = self.p.fix_sigma_m ** 2
        if reset or self.en is None:
            self.en, self.var = (e, n), r
        else:
            k = self.var / (self.var + r)
            self.en = (self.en[0] + k * (e - self.en[0]), self.en[1] + k * (n - self.en[1]))
            self.var *= 1.0 - k
        self.since_fix_m = 0.0
        self._chain, self._chain_m = None, 0.0
        self.accepted += 1
        self.last = why
        return True

    # ------------------------------------------------------------------ outputs

    @property
    def bound_m(self) -> float:
        return self.p.base_m + self.p.drift_per_m * self.since_fix_m

    @property
    def position(self) -> tuple[float, float] | None:
        return self.en
