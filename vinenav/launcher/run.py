"""A job as a compose file: ``run_compose`` launches ``compose/NAME`` as local processes until
one exits, the way ``demo``, ``collect`` and ``navigate`` run their jobs. The file is looked up
in the working directory, then in the source tree the package was installed from."""

from __future__ import annotations

import asyncio
import os
import sys
from dataclasses import dataclass
from pathlib import Path

from vinenav.launcher.compose import ComposeError, load_compose
from vinenav.launcher.up import Launcher

SOURCE_ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class SimLaunch:
    """What ``compose/sim.yaml`` (``rtk.yaml``) is launched with for one trial: the vineyard (a
    preset, ``random:N`` or a spec file's path), the output folder, the cameras' size, the lanes
    (first and last, every ``skip + 1``-th), the sensor seed, the sim-time limit and the weights;
    ``env()`` is how the compose file reads them."""

    vineyard: str
    out: Path
    size: tuple[int, int]
    lanes: tuple[int, int]
    seed: int
    max_s: float
    weights: Path | str
    skip: int = 0
    field_name: str | None = None  # the planner drives on this map of the vineyard folder
    log_data: str | None = None  # perception's and the recorder's log level

    def env(self) -> dict[str, str]:
        a, last = self.lanes
        env = {"PERCEPTION_WEIGHTS": str(self.weights), "VINEYARD": self.vineyard, "NAV_OUT": str(self.out),
               "NAV_SIZE": f"{self.size[0]}x{self.size[1]}", "NAV_START_LANE": str(a), "NAV_SEED": str(self.seed),
               "NAV_MAX_S": f"{self.max_s:.0f}", "NAV_LANES": f"{a}-{last}", "NAV_SKIP": str(self.skip),
               "NAV_LANE_IDS": ",".join(f"L{j}" for j in range(a, last + 1, self.skip + 1))}
        if self.field_name:
            env["NAV_FIELD_NAME"] = self.field_name
        if self.log_data:
            env["NAV_LOG_DATA"] = self.log_data
        return env


def find_compose(name: str) -> Path:
    for base in (Path.cwd(), SOURCE_ROOT):
        p = base / "compose" / name
        if p.is_file():
            return p
    raise ComposeError(f"compose/{name} not found in {Path.cwd()} or {SOURCE_ROOT}")


def own_bus(environ) -> str | None:
    """A simulated job's own hub: a free loopback endpoint, set in ``environ`` (the gateway's
    endpoint cleared), unless the user chose the bus (a hub, or explicit endpoints or a config
    file: ``ZenohOptions``). On the default hub a simulated job would share the bus with whatever
    else runs on the machine: a second trial's cameras and commands, or a robot's own stack, whose
    base would take the simulation's ``cmd_vel``. Returns the hub chosen, or None."""
    from vinenav.runtime import ZenohOptions, free_local_endpoint

    if environ.get("VINENAV_ZENOH_HUB") or ZenohOptions.from_env(environ).explicit:
        return None
    hub = free_local_endpoint()
    environ["VINENAV_ZENOH_HUB"], environ["VINENAV_ZENOH_GATEWAY"] = hub, ""
    return hub


def run_compose(name: str, env: dict[str, str], prog: str, what: str) -> int:
    """Launch ``compose/NAME`` with ``env`` as local processes until one exits, on a bus of its
    own (``own_bus``); a broken compose file: 2, said."""
    os.environ.update(env)
    hub = own_bus(os.environ)
    if hub:
        print(f"{prog}: on a bus of its own, {hub} (to watch it: VINENAV_ZENOH_HUB={hub} vinenav live)", flush=True)
    try:
        path = find_compose(name)
        compose = load_compose(path)
    except ComposeError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 2
    # the planner's parameters: the committed compose/params/navigation.yaml beside the compose file found
    os.environ.setdefault("NAV_PARAMS", str(path.parent / "params" / "navigation.yaml"))
    print(f"{prog}: {what}: {', '.join(compose.services)} from {path}", flush=True)
    return asyncio.run(Launcher(compose, path.parent, abort_on_exit=True).run())
