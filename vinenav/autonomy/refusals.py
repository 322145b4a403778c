"""Why a camera gave no path to drive, told with the help request.

A robot that stands and asks in a lane says which camera lost the path; the operator at the
base station also needs to know why, because the answer differs: a lane really not in view
(put the robot back), a network unsure of it (drive on by hand a few metres), or a field whose
frames are unlike anything the weights were trained or calibrated on, where every lane will end
the same way until the weights are adapted to the field (``vinenav adapt``). Each ``path/<cam>``
that is not accepted carries its reason (``DetectedPath.reason``: "flat heatmap: too few
confident rows", "refused: the frame is unlike any the calibration judged (novelty 2.41 over its
ceiling 1.50)", "refused: p_right 0.62 below the calibrated floor 0.93", ...); ``Refusals``
keeps the last of them per camera, and ``summary`` turns them into the words appended to the
help request's reason.
"""

from __future__ import annotations

import re
from collections import Counter, deque

from vinenav.model.quality import NOVELTY_REFUSAL

WINDOW = 45  # the last 3 s of paths at 15 Hz
# a field is "unlike the training" to the operator when at least this share of the frames refused
# in the window were refused for their novelty
UNLIKE_SHARE = 0.5
ADVICE = ("this field looks unlike the frames the weights were trained and calibrated on: adapt them to it "
          "(one RTK drive, `vinenav adapt`) before driving it on cameras")


def kind(reason: str) -> str:
    """A refusal's kind, its figures left out ("refused: p_right 0.62 below ..." -> "refused: p_right
    below the calibrated floor")."""
    head = reason.split(" (", 1)[0]
    return re.sub(r"\s+", " ", re.sub(r"\d+(\.\d+)?", "", head)).replace(" :", ":").strip()


class Refusals:
    """The reasons of each camera's last ``window`` paths ("" for one accepted)."""

    def __init__(self, window: int = WINDOW):
        self.window = window
        self.last: dict[str, deque[str]] = {}

    def note(self, cam: str, reason: str | None) -> None:
        self.last.setdefault(cam, deque(maxlen=self.window)).append(reason or "")

    def summary(self, cam: str) -> str:
        """'' when ``cam`` refused nothing lately; else its refusals by kind, most common first, the
        newest of the commonest kind quoted (its figures), and the advice to adapt when most were
        refused for their novelty."""
        seen = list(self.last.get(cam, ()))
        refused = [r for r in seen if r]
        if not refused:
            return ""
        counts = Counter(kind(r) for r in refused)
        top = counts.most_common(1)[0][0]
        newest = next(r for r in reversed(refused) if kind(r) == top)
        parts = [f"{n} {k}" for k, n in counts.most_common(3)]
        text = f"of its last {len(seen)} paths {len(refused)} not driven ({', '.join(parts)}; last: {newest})"
        novel = counts.get(kind(NOVELTY_REFUSAL), 0)
        if novel >= UNLIKE_SHARE * len(refused):
            text += f"; {ADVICE}"
        return text
