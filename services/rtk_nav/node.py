"""The rtk_nav process's contract: the topics it takes and gives (the RTK fix in, commands and the lane
state out; the stops).

Light on purpose (schemas only): ``vinenav topics --graph`` reads it without the process's
libraries, and the runtime hands the process only these publishers and subscriptions
(``vinenav/runtime/bus.py`` ``Contract``), refusing any other at start. The command line's options
are here too: the graph parses a compose file's commands with them.
"""

import argparse

from schemas import CMD_VEL, ESTOP, NAV_STATE, RTK
from vinenav import cliargs

INPUTS = (RTK, ESTOP)
OUTPUTS = (CMD_VEL, NAV_STATE)


def arguments_rtk_nav(s: argparse.ArgumentParser) -> None:
    s.add_argument("--field", required=True, help="FIELD.geojson")
    s.add_argument("--lanes", help="comma-separated lane ids in driving order, or 'all' (default: all, in order)")
    s.add_argument("--exit-when-done", action="store_true", help="exit after the last lane (in simulation too)")
    s.add_argument("--cameras", default="front", help="cameras to keep active in nav/state, comma-separated, or 'none'")
    cliargs.excursion_args(s, default_every=0.0)
    s.add_argument("--robot", help="robot description YAML (default: the packaged Husky)")
