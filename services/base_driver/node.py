"""The base_driver process's contract: the topics it takes and gives (the Husky's commands in, odometry
and health out; the e-stop and the base station's heartbeat).

Light on purpose (schemas only): ``vinenav topics --graph`` reads it without the process's
libraries, and the runtime hands the process only these publishers and subscriptions
(``vinenav/runtime/bus.py`` ``Contract``), refusing any other at start. The command line's options
are here too: the graph parses a compose file's commands with them.
"""

import argparse

from schemas import BASE_STATUS, CMD_VEL, ESTOP, HEARTBEAT, ODOM
from vinenav.runtime.estop import deadman_argument

INPUTS = (CMD_VEL, ESTOP, HEARTBEAT)
OUTPUTS = (ODOM, BASE_STATUS, ESTOP)


def arguments_base_driver(s: argparse.ArgumentParser) -> None:
    s.add_argument("--port", required=True, help="serial device of the MCU, e.g. /dev/husky (udev) or /dev/ttyUSB0")
    s.add_argument("--baud", type=int, default=115200)
    s.add_argument("--robot", help="robot description YAML (track, wheel radius, limits; default: the packaged Husky)")
    deadman_argument(s)
