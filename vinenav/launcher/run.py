"""A job as a compose file: ``run_compose`` launches ``compose/NAME`` as local processes until
one exits, the way ``demo``, ``collect`` and ``navigate`` run their jobs. The file is looked up
in the working directory, then in the source tree the package was installed from."""

from __future__ import annotations

import asyncio
import os
import sys
from pathlib import Path

from vinenav.launcher.compose import ComposeError, load_compose
from vinenav.launcher.up import Launcher

SOURCE_ROOT = Path(__file__).resolve().parents[2]


def find_compose(name: str) -> Path:
    for base in (Path.cwd(), SOURCE_ROOT):
        p = base / "compose" / name
        if p.is_file():
            return p
    raise ComposeError(f"compose/{name} not found in {Path.cwd()} or {SOURCE_ROOT}")


def run_compose(name: str, env: dict[str, str], prog: str, what: str) -> int:
    """Launch ``compose/NAME`` with ``env`` as local processes until one exits; a broken compose
    file: 2, said."""
    os.environ.update(env)
    try:
        path = find_compose(name)
        compose = load_compose(path)
    except ComposeError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 2
    print(f"{prog}: {what}: {', '.join(compose.services)} from {path}", flush=True)
    return asyncio.run(Launcher(compose, path.parent, abort_on_exit=True).run())
