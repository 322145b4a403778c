"""The perception process's contract: the topics it takes and gives (the active cameras' frames in
(nav/state names them), their paths out; a job's weights).

Light on purpose (schemas only): ``vinenav topics --graph`` reads it without the process's
libraries, and the runtime hands the process only these publishers and subscriptions
(``vinenav/runtime/bus.py`` ``Contract``), refusing any other at start. The command line's options
are here too: the graph parses a compose file's commands with them.
"""

import argparse

from schemas import JOB, NAV_STATE, PATH, RGBD_TOPIC
from vinenav import cliargs

INPUTS = (NAV_STATE, RGBD_TOPIC, JOB)
OUTPUTS = (PATH,)


def arguments_perception(s: argparse.ArgumentParser) -> None:
    s.add_argument("--weights", help="WEIGHTS.pt or MODEL.onnx (default: the packaged crt weights)")
    s.add_argument("--backend", choices=cliargs.BACKENDS, default="int8",
                   help="int8 (default): the network in 8 bits (model/quantize.py); onnx: in fp32; torch: eager")
    s.add_argument("--cameras", type=cliargs.cameras, default=["front"], help="active cameras until nav/state says otherwise")
    s.add_argument("--threads", type=int, default=0, help="inference threads (default: the backend's)")
    s.add_argument("--stale-s", type=float, default=0.3, help="frames older than this give invalid paths")
    s.add_argument("--robot", help="robot description YAML (default: the packaged Husky)")
    s.add_argument("--max-hz", type=float, help="answer at most this many frames a second per camera (fault tests)")
