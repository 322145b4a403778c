"""The base station's job, as the planner holds it (``job/command``; no I/O here).

- ``start`` (``lanes``, ``skip``): a new lane sequence from the field map, from its first lane, the
  robot where it stands (as a planner started with those options); the old job is dropped. An
  unknown lane or an empty sequence is refused and the job goes on as it was. (``weights`` are
  perception's: it loads them beside the running ones and swaps when they are ready.)
- ``pause``: the robot holds at zero, the state machine kept where it is; ``resume`` carries on
  from zero speed within the rate limits.
- ``resume`` also answers a help request: a person has looked, and the robot carries on in the
  lane ``nav/state`` named (from TRACK_FRONT, as when the front camera sees the lane again).
- ``abort``: the robot holds at zero until a new ``start``.

Teleop (``teleop/cmd_vel``, the base station's joystick) is taken only while the robot asks for
help, capped at ``TELEOP_MAX``, and only while it keeps coming (``TELEOP_FRESH_S``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

TELEOP_MAX = (0.5, 0.6)  # m/s, rad/s: a person driving from the headland through a video link
TELEOP_FRESH_S = 0.3


@dataclass
class Job:
    """What the base station asked for, and what holds the robot because of it."""

    paused_by: str = ""
    aborted_by: str = ""
    started: int = 0  # jobs started from the base station

    def holding(self) -> str:
        """Why the job holds the robot at zero ("" when it does not)."""
        if self.aborted_by:
            return f"job aborted by {self.aborted_by}: waiting for a job (vinenav job start)"
        if self.paused_by:
            return f"paused by {self.paused_by} (vinenav job resume)"
        return ""


def apply(job: Job, cmd, nav, new_nav: Callable[[str, int], object] | None, now_ns: int):
    """One ``job/command`` on ``job`` and ``nav``: (the navigator to go on with, what was done, to log)."""
    who = cmd.source or "unnamed"
    if cmd.action == "pause":
        job.paused_by = who
        return nav, f"paused by {who}"
    if cmd.action == "abort":
        job.aborted_by, job.paused_by = who, ""
        return nav, f"job aborted by {who}"
    if cmd.action == "resume":
        job.paused_by = ""
        helped = nav.resume_by_person(now_ns, who)
        return nav, f"resumed by {who}" + (" (a help request answered)" if helped else "")
    if new_nav is None:
        return nav, f"start from {who} refused: the planner runs no lane sequence (no --field)"
    try:
        started = new_nav(cmd.lanes or "all", cmd.skip)
    except ValueError as e:
        return nav, f"start from {who} refused: {e}"
    job.paused_by = job.aborted_by = ""
    job.started += 1
    lanes = started.plan.lanes
    return started, f"job started by {who}: {' -> '.join(lanes)} (skip {cmd.skip})"


def teleop(cmd, age_s: float) -> tuple[float, float] | None:
    """The base station's twist as the robot takes it in HELP: capped, or None when stale or invalid."""
    if cmd is None or not cmd.valid or age_s > TELEOP_FRESH_S:
        return None
    vmax, wmax = TELEOP_MAX
    return max(-vmax, min(vmax, cmd.linear_mps)), max(-wmax, min(wmax, cmd.angular_radps))
