"""``vinenav rtk-nav --field FIELD.geojson [--lanes L1,L2,...]``: RTK waypoint navigation.

With ``--excursion-every-m M`` it swings the heading away from the lane and back every M metres
(data collection, see follower.py).

Inputs: ``gps/rtk`` (pose), ``clock`` in simulation (each tick gets a command covering it).
Outputs: ``cmd_vel`` and ``nav/state`` (lane being driven or headed for; the cameras to keep
active, by default the front one, whose frames a data collection records).
A stale RTK fix (older than 0.5 s) or an invalid one stops the robot.
"""

from __future__ import annotations

import argparse
import logging

from services.rtk_nav.node import INPUTS, OUTPUTS
from vinenav import cliargs
from vinenav.autonomy.rtk_follower import FollowerParams
from vinenav.autonomy.rtk_route import navigate
from vinenav.runtime import Bus, run_service

log = logging.getLogger("vinenav.rtk_nav")

def main(field_path: str, lane_ids: list[str] | None = None, exit_when_done: bool = False,
         cameras: tuple[str, ...] = ("front",), params: FollowerParams | None = None,
         robot_path: str | None = None) -> int:
    async def run(bus: Bus) -> None:
        f = await navigate(bus, field_path, lane_ids, params, exit_when_done=exit_when_done, cameras=cameras,
                           robot_path=robot_path)
        if f.p.excursion_every_m > 0:
            log.info("%d heading excursions", f.excursions_done)

    return run_service("rtk_nav", run, node=(INPUTS, OUTPUTS))


# ---------------------------------------------------------------------------- the command line


def run_rtk_nav(args: argparse.Namespace) -> int:
    rtk_nav = main
    from vinenav.autonomy.rtk_follower import FollowerParams

    lanes = cliargs.lanes(args.lanes or "all")
    cams = () if args.cameras == "none" else tuple(cliargs.cameras(args.cameras))
    try:
        params = FollowerParams(excursion_every_m=args.excursion_every_m, excursion_deg=args.excursion_deg,
                                excursion_s=args.excursion_s, seed=args.seed)
    except ValueError as e:
        args.parser.error(str(e))
    return rtk_nav(args.field, lanes, args.exit_when_done, cams, params, args.robot)
