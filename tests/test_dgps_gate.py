"""The low-cost GPS checked against odometry (vinenav/autonomy/dgps_gate.py): a jump is refused, a loss is
carried on odometry, a wrong estimate is relocked; and in the navigator, the lane end comes at
the right place through both."""

import math

import numpy as np
import pytest
from test_navigate import FM, _odom, _path

from schemas import GnssFix, LaneState
from vinenav.autonomy.dgps_gate import DgpsGate, GateParams
from vinenav.autonomy.navigator import TICK_NS, Navigator
from vinenav.autonomy.supervisor import plan_sequence


def drive(gate, rng, metres, heading=0.3, step=0.1, fix_every=1, jump=(0.0, 0.0), start=(0.0, 0.0), noise=0.5):
    """Drive straight at ``heading`` (ENU yaw; odometry yaw 0 = ENU ``heading``), a fix every
    ``fix_every`` steps (None: no fixes); returns the estimate's errors and what each fix became."""
    c, s = math.cos(heading), math.sin(heading)
    errs, took = [], []
    for k in range(int(round(metres / step))):
        gate.move(step, 0.0)
        true = (start[0] + (k + 1) * step * c, start[1] + (k + 1) * step * s)
        if fix_every and k % fix_every == 0:
            took.append(gate.fix(true[0] + jump[0] + rng.normal(0, noise), true[1] + jump[1] + rng.normal(0, noise)))
        if gate.position is not None:
            errs.append(math.hypot(gate.position[0] - true[0], gate.position[1] - true[1]))
    return errs, took


def test_a_10m_jump_is_refused_and_the_estimate_stays_on_odometry():
    rng = np.random.default_rng(1)
    g = DgpsGate()
    g.observe_heading(0.0, 0.3)
    drive(g, rng, 20)
    errs, took = drive(g, rng, 24, jump=(10.0, 0.0), start=(20 * math.cos(0.3), 20 * math.sin(0.3)))
    assert not any(took) and g.refused == len(took) and max(errs) < 2.0  # 30 s at 0.8 m/s: all refused
    errs, took = drive(g, rng, 10, start=(44 * math.cos(0.3), 44 * math.sin(0.3)))
    assert all(took) and errs[-1] < 1.5  # the receiver is back: accepted again at once


def test_a_loss_is_carried_on_odometry():
    rng = np.random.default_rng(2)
    g = DgpsGate()
    g.observe_heading(0.0, 0.3)
    drive(g, rng, 10)
    errs, took = drive(g, rng, 40, fix_every=0, start=(10 * math.cos(0.3), 10 * math.sin(0.3)))
    assert took == [] and max(errs) < 1.0 and g.bound_m == pytest.approx(3.0 + 0.05 * 40, abs=0.01)


def test_a_wrong_estimate_is_relocked_when_the_fixes_agree_long_enough():
    rng = np.random.default_rng(3)
    g = DgpsGate(GateParams(relock_after_m=20.0))
    g.observe_heading(0.0, 0.3)
    g.fix(8.0, 0.0)  # a first fix 8 m off
    errs, took = drive(g, rng, 30, noise=0.3)
    assert g.relocks == 1 and took[-1] and errs[-1] < 1.0
    assert sum(took) > 0 and not all(took)


def test_the_estimate_is_unknown_while_moving_with_no_known_heading():
    g = DgpsGate()
    assert g.fix(1.0, 2.0) and g.position == (1.0, 2.0)
    g.move(0.5, 0.0)
    assert g.position is None and g.fix(1.5, 2.0) and g.last == "fix after an unknown stretch"


def _fix_at(e, n):
    lat, lon, _ = FM.enu.to_geodetic(e, n)
    return GnssFix(lat_deg=lat, lon_deg=lon, quality=2, num_sats=10, valid=True)


def _drive_lane(nav, s0, s1, fix=None, step=0.8 / 15):
    """Drive L1 from s0 to s1 m (odometry and a front path every tick); ``fix(s)`` -> GnssFix or None.
    Returns the metres to the lane end at which the back camera took over (None: it did not)."""
    lane = FM.lane("L1")
    yaw0 = 0.7  # the odometry frame is not ENU
    s, k = s0, 0
    nav.on_odom(_odom(yaw0, s0))
    while s < s1:
        s += step
        k += 1
        nav.on_odom(_odom(yaw0, s))
        f = fix(s) if fix else None
        if f is not None:
            nav.on_dgps(f)
        t = k * TICK_NS
        _, _, st = nav.step(t, {"front": _path("front", t)})
        if st.state == LaneState.TRACK_BACK:
            return lane.length_m - s
    return None


def test_navigator_hands_over_at_the_lane_end_through_a_jump_and_a_loss():
    lane = FM.lane("L1")
    plan = plan_sequence(FM, "L1", 2)

    def good(s):
        p = lane.start + lane.direction * s
        return _fix_at(*p)

    def jumped(s):  # 10 m along the lane, toward its end, from 15 m before it
        return _fix_at(*(lane.start + lane.direction * (s + (10.0 if s >= lane.length_m - 15 else 0.0))))

    def lost(s):  # nothing from 25 m before the end
        return good(s) if s < lane.length_m - 25 else None

    at = {name: _drive_lane(Navigator(FM, plan), 70.0, lane.length_m, f) for name, f in
          (("good", good), ("jump", jumped), ("loss", lost))}
    assert at["good"] == pytest.approx(12.0, abs=0.2)
    assert at["jump"] == pytest.approx(12.0, abs=0.5)  # not 22 m: the jump was refused
    assert at["loss"] == pytest.approx(12.0, abs=0.5)  # not never: carried on odometry
    # without the gate, the jump starts the hand-over at once, 15 m before the end (it says 5 m)
    ungated = Navigator(FM, plan)
    ungated.gate.p = GateParams(base_m=1e9, fix_sigma_m=1e-6)  # every fix taken as it comes, as before
    assert _drive_lane(ungated, 70.0, lane.length_m, jumped) == pytest.approx(15.0, abs=0.2)
