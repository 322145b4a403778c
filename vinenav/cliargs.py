"""Argument types the commands share: camera lists, image sizes, lane ranges and lists, seed
lists, and the heading excursions of a collection drive. Each names what is wrong with a bad
value, so a bad command line fails at once with the option's name."""

from __future__ import annotations

import argparse

BACKENDS = ("onnx", "int8", "torch")  # the path network's: ONNX Runtime fp32 and 8-bit (model/quantize.py), torch eager


def cameras(text: str) -> list[str]:
    from schemas import CAMERAS

    cams = [c.strip() for c in text.split(",") if c.strip()]
    bad = [c for c in cams if c not in CAMERAS]
    if bad or not cams:
        raise argparse.ArgumentTypeError(f"unknown camera {', '.join(bad) or text!r}; cameras are {', '.join(CAMERAS)}")
    return cams


def seeds(text: str) -> list[int]:
    """``1-12`` or ``3,5,9`` -> seeds; ValueError naming the problem."""
    try:
        if "-" in text and "," not in text:
            a, b = (int(v) for v in text.split("-"))
            if b < a:
                raise ValueError
            return list(range(a, b + 1))
        return [int(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"--seeds {text!r}: expected A-B or a comma list of integers") from None


def size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not WIDTHxHEIGHT") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError("width and height must be > 0")
    return w, h


def lane_range(text: str | None, skip: int = 0) -> tuple[str | None, int | None]:
    """'A-B' -> (first lane id, how many lanes are driven from A to B every skip+1-th); None: all."""
    if text in (None, "", "all"):
        return None, None
    try:
        a, b = (int(x.strip().lstrip("Ll")) for x in text.split("-", 1)) if "-" in text else (int(text.lstrip("Ll")),) * 2
    except ValueError:
        raise ValueError(f"--lanes {text!r}: expected A-B, e.g. 1-4") from None
    if a < 1 or b < a:
        raise ValueError(f"--lanes {text!r}: expected A-B with 1 <= A <= B")
    if skip < 0:
        raise ValueError(f"--skip {skip}: must be 0 or more")
    return f"L{a}", len(range(a, b + 1, skip + 1))


def lanes(text: str) -> list[str] | None:
    """'all' -> None; '1-3' -> L1,L2,L3; '2,4' or 'L2,L4' -> L2,L4."""
    if text in ("", "all"):
        return None
    out: list[str] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                a, b = (int(x.strip().lstrip("Ll")) for x in part.split("-", 1))
                if a < 1 or b < a:
                    raise ValueError
                out += [f"L{k}" for k in range(a, b + 1)]
            elif part:
                out.append(f"L{int(part.lstrip('Ll'))}" if part.lstrip("Ll").isdigit() else part)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: lanes are 'all', a range like 1-3, or ids like L1,L3") from None
    return out


def excursion_args(s: argparse.ArgumentParser, default_every: float) -> None:
    s.add_argument("--excursion-every-m", type=float, default=default_every, metavar="M",
                   help=f"heading excursion every M metres along a lane, 0 = none (default {default_every:g})")
    s.add_argument("--excursion-deg", type=float, default=30.0, help="excursion amplitude, up to 30 deg (default 30)")
    s.add_argument("--excursion-s", type=float, default=10.0, help="length of one excursion (default 10 s)")
    s.add_argument("--seed", type=int, default=0, help="seed of the excursions' amplitudes and sides")
