"""``vinenav demo``: the main job, one command on a fresh install.

Until the simulated vineyard is in place it runs the backbone end to end: four synthetic RGB-D
cameras at 15 Hz (``compose/demo.yaml``) recorded to MCAP while a listener reports rates, then
prints what the recording holds.
"""

from __future__ import annotations

import asyncio
import os
import sys
from pathlib import Path

from .launcher.compose import ComposeError, load_compose
from .launcher.up import Launcher

SOURCE_ROOT = Path(__file__).resolve().parents[1]


def find_compose(name: str) -> Path:
    for base in (Path.cwd(), SOURCE_ROOT):
        p = base / "compose" / name
        if p.is_file():
            return p
    raise ComposeError(f"compose/{name} not found in {Path.cwd()} or {SOURCE_ROOT}")


def demo(out_dir: str = "runs/demo", seconds: float = 10.0) -> int:
    from .services.recorder.mcapio import recording_info

    out = Path(out_dir) / "demo.mcap"
    out.parent.mkdir(parents=True, exist_ok=True)
    os.environ["DEMO_OUT"] = str(out)
    os.environ["DEMO_SECONDS"] = f"{seconds:g}"
    try:
        path = find_compose("demo.yaml")
        compose = load_compose(path)
    except ComposeError as e:
        print(f"vinenav demo: {e}", file=sys.stderr)
        return 2
    print(f"vinenav demo: {path.name}: {', '.join(compose.services)} for {seconds:g} s", flush=True)
    code = asyncio.run(Launcher(compose, path.parent, abort_on_exit=True).run())
    if not out.is_file():
        print(f"vinenav demo: no recording was written ({out})", file=sys.stderr)
        return code or 1
    info = recording_info(out)
    print()
    print(info.render())
    print(f"\nrecording: {out.resolve()}\nreplay it: vinenav replay {out}\n", flush=True)
    return code
