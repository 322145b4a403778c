"""The camera process's contract: the topics it takes and gives (the cameras' frames out).

Light on purpose (schemas only): ``vinenav topics --graph`` reads it without the process's
libraries, and the runtime hands the process only these publishers and subscriptions
(``vinenav/runtime/bus.py`` ``Contract``), refusing any other at start. The command line's options
are here too: the graph parses a compose file's commands with them.
"""

import argparse

from schemas import RGBD_TOPIC
from vinenav import cliargs

INPUTS = ()
OUTPUTS = (RGBD_TOPIC,)


def arguments_camera(s: argparse.ArgumentParser) -> None:
    s.add_argument("--source", choices=["testpattern", "realsense"], default="testpattern")
    s.add_argument("--serials", help="realsense: CAMERA=SERIAL,... e.g. front=123622270001,back=123622270002")
    s.add_argument("--bag", help="realsense: play recordings instead, CAMERA=FILE.bag,...")
    s.add_argument("--cams", type=cliargs.cameras, default=["front", "back", "left", "right"])
    s.add_argument("--rate", type=float, default=15.0, help="Hz")
    s.add_argument("--size", type=cliargs.size, default=(640, 480), help="WIDTHxHEIGHT")
