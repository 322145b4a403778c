"""pydantic validation errors worded for people: one place for messages, spec files and compose
files alike."""

from __future__ import annotations

from pydantic import ValidationError


def problems(err: ValidationError) -> list[tuple[list[str], str]]:
    """(location, message) for each error; unknown and missing fields are named as such."""
    out = []
    for e in err.errors():
        if e["type"] == "extra_forbidden":
            msg = "unknown field"
        elif e["type"] == "missing":
            msg = "required field is missing"
        else:
            msg = e["msg"].removeprefix("Value error, ")
        out.append(([str(p) for p in e["loc"]], msg))
    return out


def field_problems(err: ValidationError, limit: int | None = None) -> list[str]:
    """``field 'a.b': message`` (or just the message for the whole object), at most ``limit``,
    with a last line counting the rest."""
    found = problems(err)
    shown = [f"field '{'.'.join(loc)}': {msg}" if loc else msg for loc, msg in found[:limit]]
    if limit is not None and len(found) > limit:
        shown.append(f"(+{len(found) - limit} more)")
    return shown
