"""``vinenav gnss --check LOG ...``: a receiver log decoded offline, every line counted.

What a user runs before trusting a new receiver: which sentences or logs it sends, how many
positions come of them, and what was refused and why. The decoder is chosen per file from its
content (more ``#``/``%`` logs than ``$`` sentences: NovAtel). Reads the raw bytes, so a capture
with noise, prompts or binary logs between lines is counted as the service would count it.
"""

from __future__ import annotations

import json
from pathlib import Path

from services.gnss.lines import LineSplitter
from services.gnss.nmea import DuroDecoder
from services.gnss.novatel import NovatelDecoder


def check_file(path: str | Path) -> dict:
    data = Path(path).read_bytes()
    novatel = data.count(b"#") + data.count(b"%") > data.count(b"$")
    dec = NovatelDecoder() if novatel else DuroDecoder()
    split = LineSplitter()
    lines = split.feed(data) + split.feed(b"\n")
    fixes = valid = 0
    for k, line in enumerate(lines):
        for f in dec.feed(line, k):
            fixes += 1
            valid += f.valid
    return {"file": str(path), "decoder": "novatel" if novatel else "nmea", "lines": len(lines),
            "published": fixes, "valid": valid, "outcomes": dict(dec.counts), "over_long": split.dropped,
            "types": dict(dec.types.most_common()), "first_error": dec.first_error}


def main(paths: list[str], as_json: bool = False) -> int:
    results = []
    for p in paths:
        try:
            r = check_file(p)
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
