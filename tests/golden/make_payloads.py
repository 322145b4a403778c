"""Writes v<N>_payloads.json, N the registry version (``schemas.REGISTRY_VERSION``): the wire bytes
of every example message as that version encodes them. Each file is frozen: later versions must
keep decoding it (fields are only ever added, with defaults). Run only when a new registry
version adds a topic, to freeze its generation (v1: the first registry; v3: the heartbeat):

    python tests/golden/make_payloads.py
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _examples import examples  # noqa: E402

from schemas import REGISTRY_VERSION, TOPICS, encode  # noqa: E402

out = {}
ex = examples()
for t in TOPICS:
    msg = ex[t.model]
    out[t.keys()[0]] = {"model": t.model.__name__, "hex": encode(msg).hex(), "json": msg.model_dump(mode="json", exclude={"rgb", "depth", "jpeg"})}
dest = Path(__file__).with_name(f"v{REGISTRY_VERSION}_payloads.json")
if dest.exists():
    sys.exit(f"{dest} exists: a frozen generation is never written again")
dest.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
print(f"wrote {len(out)} payloads to {dest}")
