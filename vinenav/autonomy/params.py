"""The navigation parameters as one set: ``NavParams`` (the navigator's own values) with its
sections ``control`` (the control law, ``ControlParams``), ``supervisor`` (the lane state
machine, ``supervisor.Params``) and ``gate`` (the low-cost GPS gate, ``GateParams``).

``vinenav planner --params nav.yaml`` reads a YAML file of any of them (what it leaves out keeps
its default); ``vinenav planner --print-params`` writes every value with its unit and meaning,
which is also the table of docs/control.md (``params_table``). A name that is not a parameter, or
a value of the wrong type, fails at start naming the field: ``nav.yaml: supervisor.centred_offset:
no such parameter``.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
import textwrap
from pathlib import Path
from typing import Any

import yaml

from vinenav.autonomy.navigator import NavParams

UNITS = (("_radps2", "rad/s^2"), ("_mps2", "m/s^2"), ("_radps", "rad/s"), ("_mps", "m/s"), ("_1pm", "1/m"),
         ("_deg", "deg"), ("_rad", "rad"), ("_hz", "Hz"), ("_m", "m"), ("_s", "s"), ("_ticks", "ticks"), ("_frames", "frames"))


class ParamsError(ValueError):
    pass


def unit_of(name: str) -> str:
    """The unit a parameter's name says (``_mps``: m/s, ...); ``-`` for a ratio, gain or count."""
    return next((u for suffix, u in UNITS if name.endswith(suffix)), "-")


def _comments(cls) -> dict[str, str]:
    """What the source says of each field of the dataclass ``cls``: the comment beside it, a
    comment block just above it, or one just below that continues its own (before a blank line
    or the class's end)."""
    lines = textwrap.dedent(inspect.getsource(cls)).splitlines()
    fields = {}
    for node in ast.parse("\n".join(lines)).body[0].body:
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            fields[node.lineno - 1] = node.target.id
    out = {name: (lines[i].split("#", 1)[1].strip() if "#" in lines[i] else "") for i, name in fields.items()}
    i = 0
    while i < len(lines):
        if not lines[i].strip().startswith("#"):
            i += 1
            continue
        j = i
        while j < len(lines) and lines[j].strip().startswith("#"):
            j += 1
        text = " ".join(ln.strip().lstrip("#").strip() for ln in lines[i:j])
        before, after = fields.get(i - 1), fields.get(j)
        if before and after is None and out[before]:
            out[before] += " " + text  # the comment beside a field, continued
        elif after is not None:
            out[after] = (text + " " + out[after]).strip()
        i = j
    return out


def _rows(cls, prefix: str = "") -> list[tuple[str, Any, str, str]]:
    """(dotted name, default, unit, meaning) of every parameter of ``cls`` and its sections."""
    rows, notes = [], _comments(cls)
    default = cls()
    for f in dataclasses.fields(cls):
        value = getattr(default, f.name)
        if dataclasses.is_dataclass(value):
            rows += _rows(type(value), f"{prefix}{f.name}.")
        else:
            rows.append((prefix + f.name, value, unit_of(f.name), notes.get(f.name, "")))
    return rows


def _build(cls, data: dict, where: str, prefix: str = ""):
    if not isinstance(data, dict):
        raise ParamsError(f"{where}: {prefix.rstrip('.') or 'the file'}: expected a mapping of parameters")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    default = cls()
    kw = {}
    for name, value in data.items():
        if name not in fields:
            raise ParamsError(f"{where}: {prefix}{name}: no such parameter (parameters here: {', '.join(fields)})")
        current = getattr(default, name)
        if dataclasses.is_dataclass(current):
            kw[name] = _build(type(current), value, where, f"{prefix}{name}.")
        elif isinstance(current, bool) or isinstance(value, bool):
            if not (isinstance(current, bool) and isinstance(value, bool)):
                raise ParamsError(f"{where}: {prefix}{name}: {value!r} is not a {type(current).__name__}")
            kw[name] = value
        elif isinstance(current, (int, float)):
            if not isinstance(value, (int, float)) or (isinstance(current, int) and not isinstance(value, int)):
                raise ParamsError(f"{where}: {prefix}{name}: {value!r} is not a {type(current).__name__}")
            if not math.isfinite(value):
                raise ParamsError(f"{where}: {prefix}{name}: {value!r} is not a finite number")
            kw[name] = type(current)(value)
        else:
            kw[name] = value
    try:
        return cls(**kw)
    except (TypeError, ValueError) as e:
        raise ParamsError(f"{where}: {prefix.rstrip('.') or 'parameters'}: {e}") from None


def load_params(path: str | Path) -> NavParams:
    """The parameter set of a YAML file (what it leaves out keeps its default)."""
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except OSError as e:
        raise ParamsError(f"{p}: {e.strerror or e}") from None
    except yaml.YAMLError as e:
        raise ParamsError(f"{p}: not YAML ({e})") from None
    return _build(NavParams, data, str(p))


def params_yaml() -> str:
    """Every parameter at its default, sectioned as the file reads them, with unit and meaning."""
    out = ["# vinenav planner --params FILE: the navigation parameters (any left out keep these defaults)"]
    section = None
    for name, value, unit, note in _rows(NavParams):
        head, _, leaf = name.rpartition(".")
        if head != section:
            section = head
            if head:
                out.append(f"{head}:")
        pad = "  " if head else ""
        text = f"{pad}{leaf}: {yaml.safe_dump(value, default_flow_style=True).strip().removesuffix('...').strip()}"
        out.append(f"{text:<40} # {unit}" + (f"; {note}" if note else ""))
    return "\n".join(out) + "\n"


def params_table() -> str:
    """The parameters as a markdown table (docs/control.md)."""
    rows = ["| parameter | default | unit | meaning |", "|---|---|---|---|"]
    for name, value, unit, note in _rows(NavParams):
        shown = f"{value:.6g}" if isinstance(value, float) else str(value)
        rows.append(f"| `{name}` | {shown} | {unit} | {note.replace('|', '/')} |")
    return "\n".join(rows)


def with_control(path: str | None, **control):
    """The navigation parameters of the file ``path`` (or the defaults), with the control law's
    ``control`` fields that are not None on top (the planner's ``--offset`` and ``--v-max``)."""
    from dataclasses import replace

    from vinenav.autonomy.navigator import NavParams

    p = load_params(path) if path else NavParams()
    over = {k: v for k, v in control.items() if v is not None}
    return replace(p, control=replace(p.control, **over)) if over else p
