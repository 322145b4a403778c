"""One fail-safe timer per camera: ``PathAges``.

Each camera has one record: when it was switched on, when it last gave a usable path (one the
calibration accepts, ``quality.usable``: the judgement every consumer reads) and when a path of
it last corrected the lane line (``control.LineFilter`` may refuse a usable path that disagrees
with the line). Every age the robot acts on is read from these records, against the thresholds
of ``SupervisorParams`` (``slow_after_s``, ``stop_after_s``):

- ``age_s(cam)``: the lane state machine's "no path for 3 s" (``PathObs.age_s``): since the
  camera's last usable path, or since it was switched on, or since the first tick;
- ``line_age_s()``: the lane tracker's slow-down and stop: since any camera's path last
  corrected the line, or since the line was known otherwise (after a turn in), infinite
  without a line.

The navigator keeps one and hands it to its lane tracker; a tracker alone keeps its own."""

from __future__ import annotations

import math
from dataclasses import dataclass

NEVER = -(10**18)


@dataclass
class _Camera:
    on_ns: int = NEVER  # switched on (NEVER: on from the start)
    path_ns: int = NEVER  # its last usable path
    line_ns: int = NEVER  # its last path the lane line took


class PathAges:
    """The path timers of a robot's cameras (module docstring)."""

    def __init__(self) -> None:
        self.cams: dict[str, _Camera] = {}
        self.start_ns: int | None = None  # the first tick: no camera's path is older than that
        self.line_known_ns: int | None = None  # the line known otherwise (after a turn in)

    def _of(self, cam: str) -> _Camera:
        return self.cams.setdefault(cam, _Camera())

    def start(self, now_ns: int) -> None:
        """The first tick (later calls change nothing)."""
        if self.start_ns is None:
            self.start_ns = now_ns

    def switched_on(self, cam: str, now_ns: int) -> None:
        self._of(cam).on_ns = now_ns

    def on_ns(self, cam: str) -> int:
        return self._of(cam).on_ns

    def path(self, cam: str, now_ns: int) -> None:
        """A usable path of ``cam`` now."""
        self._of(cam).path_ns = now_ns

    def took(self, cam: str, now_ns: int) -> None:
        """A path of ``cam`` corrected the lane line now."""
        self._of(cam).line_ns = now_ns

    def age_s(self, cam: str, now_ns: int) -> float:
        """Since ``cam``'s last usable path, or since it was switched on, or since the first tick."""
        c = self._of(cam)
        return (now_ns - max(c.path_ns, c.on_ns, NEVER if self.start_ns is None else self.start_ns)) / 1e9

    def line_age_s(self, now_ns: int) -> float:
        """Since a path last corrected the lane line, or since the line was known otherwise."""
        ref = max([c.line_ns for c in self.cams.values()] + [NEVER if self.line_known_ns is None else self.line_known_ns])
        return math.inf if ref == NEVER else (now_ns - ref) / 1e9

    def forget_line(self) -> None:
        """A new line to find (after a turn): no path has corrected it yet."""
        for c in self.cams.values():
            c.line_ns = NEVER
        self.line_known_ns = None

    def line_known(self, now_ns: int) -> None:
        """The line known otherwise from now (after a turn into a lane: straight ahead)."""
        self.line_known_ns = now_ns
