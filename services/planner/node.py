"""The planner process's contract: the topics it takes and gives (with --field the lane state machine
(paths, odometry, low-cost GPS, the base station's job and teleop, the front frame for help);
without, path/front alone; the stops).

Light on purpose (schemas only): ``vinenav topics --graph`` reads it without the process's
libraries, and the runtime hands the process only these publishers and subscriptions
(``vinenav/runtime/bus.py`` ``Contract``), refusing any other at start. The command line's options
are here too: the graph parses a compose file's commands with them.
"""

import argparse

from schemas import CMD_VEL, DGPS, ESTOP, HELP, JOB, NAV_STATE, ODOM, PATH, RGBD_TOPIC, TELEOP

INPUTS = (PATH, ODOM, DGPS, JOB, TELEOP, RGBD_TOPIC, ESTOP)
OUTPUTS = (CMD_VEL, NAV_STATE, HELP)


def arguments_planner(s: argparse.ArgumentParser) -> None:
    s.add_argument("--offset", type=float, help="lateral setpoint, m left of the lane centre (control.offset_setpoint_m)")
    s.add_argument("--v-max", type=float, help="top speed, m/s (control.v_max_mps, default 0.8)")
    s.add_argument("--params", metavar="NAV.yaml", help="the navigation parameters (any left out keep their defaults; "
                   "--print-params lists them)")
    s.add_argument("--print-params", action="store_true", help="print every navigation parameter at its default, "
                   "with unit and meaning, as a --params file, and exit")
    s.add_argument("--field", help="FIELD.geojson: drive the lane sequence with the lane state machine "
                   "(without: track the lane ahead with the front camera)")
    s.add_argument("--lanes", default="all", help="with --field: A-B, lanes A to B in driving order (default all)")
    s.add_argument("--skip", type=int, default=0, help="with --field: lanes skipped at each switch")
    s.add_argument("--exit-when-done", action="store_true", help="with --field: exit after the last lane")
    s.add_argument("--require", default="", help="services the robot drives on (e.g. perception,camera): "
                   "if one dies the base is stopped at once until it is back")
    s.add_argument("--state-file", help="with --field: keep where the sequence stands here; a restarted planner "
                   "carries on from it")
    s.add_argument("--help-resume", choices=["auto", "person"], default="auto", help="with --field: what ends a "
                   "help request: the front camera seeing the lane again or a person's resume (auto, default), or "
                   "only a person's (vinenav job resume)")
