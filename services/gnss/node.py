"""The gnss process's contract: the topics it takes and gives (the receivers' fixes out (their serial
lines are not topics)).

Light on purpose (schemas only): ``vinenav topics --graph`` reads it without the process's
libraries, and the runtime hands the process only these publishers and subscriptions
(``vinenav/runtime/bus.py`` ``Contract``), refusing any other at start. The command line's options
are here too: the graph parses a compose file's commands with them.
"""

import argparse

from schemas import DGPS, RTK

INPUTS = ()
OUTPUTS = (RTK, DGPS)


def arguments_gnss(s: argparse.ArgumentParser) -> None:
    s.add_argument("--rtk", metavar="SOURCE", help="the NovAtel: /dev/ttyUSB0[@BAUD], serial:DEV@BAUD, tcp:HOST:PORT "
                   "or file:LOG[@LINES_PER_S] (a log played in a loop)")
    s.add_argument("--dgps", metavar="SOURCE", help="the Duro: /dev/ttyUSB1[@BAUD], serial:DEV@BAUD, tcp:HOST:PORT "
                   "or file:LOG[@LINES_PER_S]")
    s.add_argument("--check", nargs="+", metavar="LOG", help="decode receiver log files offline and count every line by outcome")
    s.add_argument("--json", action="store_true", help="with --check: one JSON line with every file's counts")
    s.add_argument("--format", choices=["nmea", "novatel"], help="with --check: this decoder for every line (default: "
                   "each line's own, by its sentence or log start)")
