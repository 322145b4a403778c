"""Writes v1_payloads.json: the wire bytes of every example message as encoded by registry
version 1. The file is frozen: later versions must keep decoding it (fields are only ever
added, with defaults). Run only when a new registry version adds a frozen generation:

    python tests/golden/make_v1_payloads.py
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _examples import examples  # noqa: E402

from schemas import TOPICS, encode  # noqa: E402

out = {}
ex = examples()
for t in TOPICS:
    msg = ex[t.model]
    out[t.keys()[0]] = {"model": t.model.__name__, "hex": encode(msg).hex(), "json": msg.model_dump(mode="json", exclude={"rgb", "depth"})}
Path(__file__).with_name("v1_payloads.json").write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
print(f"wrote {len(out)} payloads")
