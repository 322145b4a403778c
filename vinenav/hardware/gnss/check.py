"""``vinenav gnss --check LOG ...``: a receiver log decoded offline, every line counted.

What a user runs before trusting a new receiver: which sentences or logs it sends, how many
positions come of them, and what was refused and why. The decoder is chosen per line: a line
with an NMEA sentence start (``$GPGGA,``) goes to the NMEA decoder, one with a NovAtel log start
(``#BESTPOSA,`` or ``%INSPVASA,``) to the NovAtel one; a line with neither (a comment, binary
data, noise) goes to the decoder most of the file's lines went to, which counts it. ``--format
nmea|novatel`` names the decoder for every line instead. Reads the raw bytes, so a capture with
noise, prompts or binary logs between lines is counted as the service would count it.
"""

from __future__ import annotations

import json
import re
from collections import Counter
from pathlib import Path

from vinenav.hardware.gnss.lines import LineSplitter
from vinenav.hardware.gnss.nmea import DuroDecoder
from vinenav.hardware.gnss.novatel import NovatelDecoder

NMEA_START = re.compile(r"\$[A-Z][A-Z0-9]{2,9},")
NOVATEL_START = re.compile(r"[#%][A-Z][A-Z0-9]*A,")  # an ASCII log's name ends in A (BESTPOSA, INSPVASA)
FORMATS = ("nmea", "novatel")


def _which(line: str) -> str | None:
    """The decoder a line's first sentence or log start names, or None."""
    n, v = NMEA_START.search(line), NOVATEL_START.search(line)
    if n is None and v is None:
        return None
    if n is None or v is None:
        return "nmea" if v is None else "novatel"
    return "nmea" if n.start() < v.start() else "novatel"


def check_file(path: str | Path, fmt: str | None = None) -> dict:
    data = Path(path).read_bytes()
    split = LineSplitter()
    lines = split.feed(data) + split.feed(b"\n")
    kinds = [fmt] * len(lines) if fmt else [_which(line) for line in lines]
    seen = Counter(k for k in kinds if k)
    most = fmt or ("novatel" if seen["novatel"] > seen["nmea"] else "nmea")
    decoders = {"nmea": DuroDecoder(), "novatel": NovatelDecoder()}
    fixes = valid = 0
    for k, (line, kind) in enumerate(zip(lines, kinds)):
        for f in decoders[kind or most].feed(line, k):
            fixes += 1
            valid += f.valid
    used = [n for n in FORMATS if n == most or seen[n]]
    outcomes, types, first = Counter(), Counter(), {}
    for n in used:
        outcomes.update(decoders[n].counts)
        types.update(decoders[n].types)
        for key, v in decoders[n].first_error.items():
            first.setdefault(key, v)
    return {"file": str(path), "decoder": "+".join(used), "lines": len(lines),
            "lines_by_decoder": {n: seen[n] for n in FORMATS if seen[n]}, "published": fixes, "valid": valid,
            "outcomes": dict(outcomes), "over_long": split.dropped, "types": dict(types.most_common()),
            "first_error": first}


def main(paths: list[str], as_json: bool = False, fmt: str | None = None) -> int:
    results = []
    for p in paths:
        try:
            r = check_file(p, fmt)
        except OSError as e:
            print(f"vinenav gnss --check: {p}: {e.strerror or e}")
            return 2
        results.append(r)
        if not as_json:
            print(f"{r['file']} ({r['decoder']}): {r['lines']} lines -> {r['published']} published, {r['valid']} valid")
            print("  outcomes: " + ", ".join(f"{k} {v}" for k, v in r["outcomes"].items()))
            print("  types:    " + ", ".join(f"{k} {v}" for k, v in r["types"].items()))
            for k, v in r["first_error"].items():
                print(f"  first {k}: {v}")
    print(json.dumps(results if as_json else {"files": len(results), "published": sum(r["published"] for r in results),
                                              "valid": sum(r["valid"] for r in results)}))
    return 0
