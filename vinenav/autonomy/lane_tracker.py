"""The lane tracker: the control law of ``control.track`` with its memory (the last line, since
when there is none, the rate limits, the line filter over several cameras), as the planner and
the navigator run it. ``step`` gives (v, omega, status) for this tick's paths: no path for
``slow_after_s`` slows down on the last line, for ``stop_after_s`` stops; a path the calibration
refuses is no path, one below its slow-down halves the speed. Its path timer is the line's, in
the cameras' records (``path_ages.PathAges``: the navigator's, handed to it)."""

from __future__ import annotations

import math

import numpy as np

from schemas import RGBD_TOPIC
from vinenav.autonomy import speed
from vinenav.autonomy.control import ControlParams, FilterParams, LineFilter, RateLimiter, track
from vinenav.autonomy.path_ages import PathAges
from vinenav.model.quality import UNCALIBRATED_FLOOR, unsure, usable


class LaneTracker:
    """The controller with its memory: the last path, since when there is none, rate limits."""

    def __init__(self, params: ControlParams | None = None, slow_after_s: float = 1.0, stop_after_s: float = 3.0,
                 fuse: bool = True, filter_params: FilterParams | None = None, slow_scale: float = 0.3,
                 unsure_scale: float = 0.5, min_confidence: float = UNCALIBRATED_FLOOR,
                 ages: PathAges | None = None):
        self.p = params or ControlParams()
        self.lim = RateLimiter(self.p)
        self.filter = LineFilter(filter_params) if fuse else None
        self.slow_after_s, self.stop_after_s = slow_after_s, stop_after_s
        self.line: tuple[float, float, float] | None = None  # psi, c, curvature
        self.conf = 0.0
        self.slow_scale = slow_scale
        self.unsure_scale = unsure_scale
        self.min_confidence = min_confidence
        self.ages = ages or PathAges()  # the cameras' path timers: the line's age (path_ages.py)
        self.last_ns: int | None = None
        self.limited_by = ""  # the speed constraint that bound the last step (speed.py), "" for none

    def reset(self) -> None:
        """Forget the line (after a turn there is a new one), keep the rate limits' state."""
        if self.filter is not None:
            self.filter = LineFilter(self.filter.p)
        self.line = None
        self.ages.forget_line()
        self.conf = 0.0

    def seed(self, psi: float, c: float, now_ns: int, sigma_m: float = 0.3, sigma_deg: float = 5.0) -> None:
        """Start from a line known otherwise (after a turn into a lane: straight ahead)."""
        self.line = (psi, c, 0.0)
        self.ages.line_known(now_ns)
        self.conf = 0.5
        if self.filter is not None:
            self.filter.x = np.array([-c * math.cos(psi), -psi])
            self.filter.P = np.diag([sigma_m**2, math.radians(sigma_deg) ** 2])

    def step(self, path, now_ns: int, odom: tuple[float, float] | None = None,
             caps: list[speed.Limit] | None = None) -> tuple[float, float, str]:
        """(v, omega, status) for the newest path (or None, or a list of this tick's paths from
        several cameras, all fused) at ``now_ns``; ``odom`` = the base's measured (v, omega)
        since the last step (default: the last command); ``caps``: the caller's speed limits
        (speed.py: the lane state's, the perception rate's), applied with the tracker's own in
        ``speed.regulate``; ``limited_by`` names the one that bound."""
        dt = 1 / RGBD_TOPIC.rate_hz if self.last_ns is None else max(1e-3, min(0.5, (now_ns - self.last_ns) / 1e9))
        self.last_ns = now_ns
        conf = self.conf * 0.95  # a frame without a path: the last confidence, fading
        if self.filter is not None:
            self.filter.predict(*(odom if odom is not None else (self.lim.v, self.lim.w)), dt)
        got = 0
        unsure_seen = False
        for path in path if isinstance(path, (list, tuple)) else [path]:
            if not usable(path, self.min_confidence):
                continue  # a path refused (by its calibration, or under the constant floor) is no path
            unsure_seen = unsure_seen or unsure(path)
            used = True
            if self.filter is not None:
                at_x = float(np.mean(path.bev_x_m)) if path.bev_x_m else None  # where the camera sees the line
                used = self.filter.update(path.heading_rad, path.offset_m, path.confidence, path.camera, at_x)
            if used:
                if not got or path.camera == "front":
                    self.line = (path.heading_rad, path.offset_m, path.curvature_1pm)
                self.ages.took(path.camera, now_ns)
                conf = max(conf, path.confidence) if got else path.confidence
                got += 1
        if self.filter is not None and self.line is not None and self.filter.line() is not None:
            psi, c = self.filter.line()
            self.line = (psi, c, self.line[2])
        since = self.ages.line_age_s(now_ns)
        if self.line is None or since > self.stop_after_s:
            v, w, bound = speed.regulate(0.0, 0.0, [], caps or [], self.lim, dt)  # ramping down, still capped
            self.limited_by = bound or self.limited_by
            return v, w, "no path: stopped, asking for help" if self.line is not None else "waiting for a path"
        self.conf = conf
        v, w = track(self.line[0], self.line[1], self.line[2], conf, self.p)  # v: curvature and confidence
        ramped = [speed.path_age(since, self.slow_after_s, self.slow_scale, self.p),
                  speed.calibration(unsure_seen, self.unsure_scale, self.p)]
        v, w, self.limited_by = speed.regulate(v, w, ramped, caps or [], self.lim, dt)
        return v, w, "tracking" if since <= self.slow_after_s else "path lost: slowing down"
