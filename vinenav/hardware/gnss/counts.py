"""What a receiver line became, counted: shared by the NMEA and the NovAtel decoder.

Every candidate sentence or log in a line gets exactly one outcome; a line with none gets
``garbage``. Nothing a receiver sends is dropped without being counted, and the first message of
each kind of refusal is kept so the service can say what went wrong.
"""

from __future__ import annotations

import math
import re
from collections import Counter

#: outcome -> what it means (the order is the order of the service's summary)
OUTCOMES: dict[str, str] = {
    "fix": "a position published as a valid fix",
    "no_fix": "a position sentence or log saying there is no usable solution (published as not valid)",
    "aux": "speed, course, heading or standard deviations kept for the next fix",
    "ignored": "a known sentence or log this decoder does not use (satellites, proprietary, ...)",
    "unknown": "a well-formed sentence or log of a type this decoder does not know",
    "bad_checksum": "checksum or CRC missing or wrong",
    "bad_field": "a field missing, empty where required, or not a number",
    "out_of_range": "a field that parses but is impossible (latitude 91, minutes 60, nan, ...)",
    "garbage": "no sentence or log start in the line",
}
BAD = ("bad_checksum", "bad_field", "out_of_range", "garbage")

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)\Z")  # no exponent, no nan/inf, no spaces


class FieldError(ValueError):
    """One field of a sentence or log is unusable; ``outcome`` says how (bad_field or out_of_range)."""

    def __init__(self, message: str, outcome: str = "bad_field"):
        super().__init__(message)
        self.outcome = outcome


def number(text: str, name: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    """A finite decimal number within [lo, hi]; FieldError naming the field otherwise."""
    t = text.strip()
    if not _NUMBER.match(t):
        raise FieldError(f"{name} {text[:20]!r} is not a number")
    v = float(t)
    if not lo <= v <= hi:
        raise FieldError(f"{name} {v} outside [{lo}, {hi}]", "out_of_range")
    return v


def optional(text: str, name: str, lo: float = -math.inf, hi: float = math.inf) -> float | None:
    """Like ``number``, but an empty field is None (unknown)."""
    return None if text.strip() == "" else number(text, name, lo, hi)


class Outcomes:
    """Counts by outcome, the first message of each refused kind, and the newest error."""

    def __init__(self):
        self.counts: Counter[str] = Counter()
        self.types: Counter[str] = Counter()  # sentence / log names seen, whatever became of them
        self.first_error: dict[str, str] = {}
        self.last_error = ""
        self.line_outcomes: list[str] = []  # of the line fed last

    def count(self, outcome: str, detail: str = "", kind: str = "") -> None:
        self.counts[outcome] += 1
        self.line_outcomes.append(outcome)
        if kind:
            self.types[kind] += 1
        if detail and outcome not in ("fix", "aux", "ignored"):
            self.last_error = detail
            self.first_error.setdefault(outcome, detail)

    @property
    def bad(self) -> int:
        return sum(self.counts[k] for k in BAD)

    def summary(self) -> str:
        """``fix 120, aux 240, ignored 30, bad_checksum 1`` (outcomes that happened, in order)."""
        return ", ".join(f"{k} {self.counts[k]}" for k in OUTCOMES if self.counts[k]) or "nothing yet"
