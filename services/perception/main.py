"""``vinenav perception [--weights W] [--backend onnx|int8|torch]``: the path of each active camera.

Inputs: ``nav/state`` (which cameras are active; before the first one arrives, ``--cameras``),
``cams/<cam>/rgbd`` of the active cameras only: a camera nobody needs is not subscribed, so the
simulator does not render it.
Output: ``path/<cam>`` (``DetectedPath``) for every frame processed, ``ref_stamp_ns`` = the
frame's stamp, with the frame's near-depth share (``near_fraction``: the turning-point cue).

Always the newest frame: each camera's subscription keeps only the newest frame (the registry's
keep-newest queue), and inference runs on a worker thread while newer frames replace older ones,
so no queue of stale frames builds up. The newest frames of every camera that has one go
through the network together, with the mirrored and turned passes that judge their paths: one
call (``PathModel.detect_many``), whatever the number of cameras. A frame older than ``--stale-s`` when inference starts,
or one marked invalid, gives a path marked invalid (and not found): the planner must not steer
on it.
"""

from __future__ import annotations

import argparse
import logging
import os

from services.perception.node import INPUTS, OUTPUTS
from vinenav.model.infer import PathModel
from vinenav.model.perceive import perceive
from vinenav.model.quality import COLOUR_ONLY_BELOW
from vinenav.runtime import Bus, run_service, setup_logging

log = logging.getLogger("vinenav.perception")



def main(weights: str | None, backend: str, cameras: tuple[str, ...], threads: int = 0, stale_s: float = 0.3,
         robot_path: str | None = None, max_hz: float | None = None) -> int:
    # the weights to run: --weights, else VINENAV_WEIGHTS (what navigate, demo and the compose
    # files set), else the packaged default
    weights = weights or os.environ.get("VINENAV_WEIGHTS") or None

    # the network is made ready before the service says it is alive (its health token): the
    # first start of new weights exports them and, in 8 bits, quantizes them (about 25 s), and the
    # planner must not start steering before there are paths
    setup_logging()
    try:
        model = PathModel(weights, backend, threads)
    except (FileNotFoundError, ValueError) as e:
        log.error("perception: %s", e)
        return 2
    log.info("path network %s on %s, input %s", model.weights.name, backend, model.input)
    cal = model.calibration
    if cal is None:
        log.warning("%s has no calibration (vinenav calibrate): paths are accepted on the navigator's constant "
                    "floor, not on a measured one", model.weights.name)
    else:
        log.info("calibrated: paths refused below p_right %.2f, slower below %.2f", cal.floor, cal.slow_below)
        if cal.colour is not None:
            log.info("colour-only frames (depth on under %.0f %% of the frame): refused below %.2f, slower below "
                     "%.2f", 100 * COLOUR_ONLY_BELOW, cal.colour.floor, cal.colour.slow_below)

    async def run(bus: Bus) -> None:
        await perceive(bus, model, cameras, stale_s, robot_path, max_hz=max_hz,
                       loader=lambda w: PathModel(w, backend, threads))

    return run_service("perception", run, node=(INPUTS, OUTPUTS))


# ---------------------------------------------------------------------------- the command line


def run_perception(args: argparse.Namespace) -> int:
    return main(args.weights, args.backend, tuple(args.cameras), args.threads, args.stale_s, args.robot,
                args.max_hz)
