"""``vinenav planner``: the lane tracker on ``path/front`` alone, or with ``--field`` the whole
sequence: the lane state machine (``vinenav/autonomy/planner.py``), both publishing ``cmd_vel``.

Inputs: ``path/<cam>``; with ``--field`` also ``odom``, ``gps/dgps``, the base station's
``job/command`` and ``teleop/cmd_vel``, the front camera's frames for a help request; ``clock``
in simulation. Outputs: ``cmd_vel`` (``ref_stamp_ns``: the frame whose path it used, or the tick
it answers in lockstep), ``nav/state`` (on change and at 1 Hz), ``nav/help``.

Fail safe: a path not found keeps the last line and slows down; no valid path for a while, or
none yet, stops the robot and says so. The base station starts, pauses, resumes or aborts a job
with no restart, answers a help request with ``resume`` or drives (``--help-resume``).
"""

from __future__ import annotations

import argparse
import logging

from services.planner.node import INPUTS, OUTPUTS
from vinenav import cliargs
from vinenav.autonomy.control import ControlParams
from vinenav.autonomy.persistence import resume_state
from vinenav.autonomy.planner import navigators, plan, supervise
from vinenav.runtime import Bus, run_service

log = logging.getLogger("vinenav.planner")



def main(control: ControlParams | None = None) -> int:
    """Lane tracking alone, as a service, with the control law's parameters ``control``."""
    async def run(bus: Bus) -> None:
        await plan(bus, control or ControlParams())

    return run_service("planner", run, node=(INPUTS, OUTPUTS))


# ------------------------------------------------------------------------ the whole vineyard


def main_navigate(field_path: str, first: str | None, count: int | None, skip: int, exit_when_done: bool,
                  params=None, require: tuple[str, ...] = (), state_file: str | None = None,
                  help_resume: str = "auto") -> int:
    """The lane state machine on the vineyard's map, with the navigation parameters ``params``
    (``NavParams``; default: the defaults)."""
    nav, new_nav = navigators(field_path, first, count, skip, params, help_resume)

    async def run(bus: Bus) -> None:
        if state_file:
            why = resume_state(state_file, nav)
            if why:
                log.warning("%s (%s %s)", why, nav.mem.state.name, nav.lane_id())
        await supervise(bus, nav, exit_when_done, require=require, state_file=state_file, new_nav=new_nav)

    return run_service("planner", run, node=(INPUTS, OUTPUTS))


# ---------------------------------------------------------------------------- the command line


def _params(args: argparse.Namespace):
    """The navigation parameters: the --params file (or the defaults), --offset and --v-max on top."""
    from vinenav.autonomy.params import ParamsError, with_control

    try:
        return with_control(args.params, offset_setpoint_m=args.offset, v_max_mps=args.v_max)
    except ParamsError as e:
        args.parser.error(f"--params {e}")


def run_planner(args: argparse.Namespace) -> int:
    if args.print_params:
        from vinenav.autonomy.params import params_yaml

        print(params_yaml(), end="")
        return 0
    params = _params(args)
    if args.field:
        try:
            first, count = cliargs.lane_range(args.lanes, args.skip)
        except ValueError as e:
            args.parser.error(str(e))
        return main_navigate(args.field, first, count, args.skip, args.exit_when_done, params,
                             tuple(r.strip() for r in args.require.split(",") if r.strip()), args.state_file,
                             args.help_resume)
    return main(params.control)
