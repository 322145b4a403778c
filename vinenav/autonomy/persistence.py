"""Crash-state persistence of the navigation sequence: where it stands (state, lane), written
atomically, so that a planner restarted after a crash carries on in a lane or, between lanes,
asks to be put in the one it was heading for."""

from __future__ import annotations

import json
import os
from dataclasses import replace

from schemas import LaneState


def save_state(path: str, nav) -> None:
    """Where the sequence stands (state, lane), for a planner restarted after a crash."""
    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        json.dump({"state": nav.mem.state.name, "lane": nav.mem.lane, "help_lane": nav.help_lane,
                   "lanes": list(nav.plan.lanes)}, f)
    os.replace(tmp, path)


def resume_state(path: str, nav) -> str | None:
    """Pick the sequence up where a previous planner left it. In a lane it carries on tracking
    that lane; between lanes (its turn angles and counts are gone with it) it asks for help
    naming the lane it was heading for. None: nothing to resume."""
    try:
        with open(path) as f:
            saved = json.load(f)
        st, lane = LaneState[saved["state"]], int(saved["lane"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if saved.get("lanes") != list(nav.plan.lanes) or not 0 <= lane < len(nav.plan.lanes):
        return None  # another sequence: start afresh
    if st in (LaneState.TRACK_FRONT, LaneState.TRACK_BACK):
        nav.mem = replace(nav.mem, state=LaneState.TRACK_FRONT, lane=lane, reason="restarted: carrying on in the lane")
    elif st == LaneState.DONE:
        nav.mem = replace(nav.mem, state=LaneState.DONE, lane=lane, reason="restarted: the sequence was done")
    else:
        ahead = int(saved.get("help_lane", lane + 1)) if st == LaneState.HELP else lane + 1
        nav.help_lane = min(ahead, len(nav.plan.lanes) - 1)
        nav.mem = replace(nav.mem, state=LaneState.HELP, lane=lane,
                          reason=f"restarted between lanes: put me in {nav.plan.lane_id(nav.help_lane)}, facing along it")
    return nav.mem.reason
