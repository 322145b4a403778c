"""``vinenav camera --source testpattern [--cams front,back,left,right] [--rate 15]``
``vinenav camera --source realsense --serials front=SERIAL,back=SERIAL,... [--bag front=F.bag]``
(``realsense.py``: four D435, colour + depth aligned to colour, 640x480 at 15 Hz)

Output: ``cams/<cam>/rgbd`` for each camera, at ``rate`` Hz on the injected clock. A camera
nobody subscribes to is not rendered (publisher matching status), as the simulator does.
"""

from __future__ import annotations

import argparse
import logging

from schemas import CAMERAS, RGBD_TOPIC
from services.camera.node import INPUTS, OUTPUTS
from vinenav.hardware.testpattern import TestPattern
from vinenav.runtime import Bus, run_service

log = logging.getLogger("vinenav.camera")



async def publish_testpattern(bus: Bus, cams: list[str], rate_hz: float, width: int = 640, height: int = 480,
                              frames: int | None = None, always: bool = False) -> int:
    for c in cams:
        if c not in CAMERAS:
            raise ValueError(f"unknown camera {c!r}; cameras are {', '.join(CAMERAS)}")
    if rate_hz <= 0:
        raise ValueError("--rate must be > 0")
    sources = [(TestPattern(c, width, height, seed=i), bus.publisher(RGBD_TOPIC, cam=c)) for i, c in enumerate(cams)]
    period_ns = int(1e9 / rate_hz)
    next_ns = bus.clock.now_ns()
    sent = i = 0
    log.info("test pattern on %s at %.1f Hz, %dx%d", ", ".join(cams), rate_hz, width, height)
    while frames is None or i < frames:
        for src, pub in sources:
            if always or pub.matching:
                pub.publish(src.frame(i, next_ns))
                sent += 1
        i += 1
        next_ns += period_ns
        await bus.clock.sleep((next_ns - bus.clock.now_ns()) / 1e9)
    return sent


def main(cams: list[str], rate_hz: float, width: int, height: int) -> int:
    async def run(bus: Bus) -> None:
        await publish_testpattern(bus, cams, rate_hz, width, height)

    return run_service("camera", run, node=(INPUTS, OUTPUTS))


def main_realsense(serials: str | None, bags: str | None, width: int = 640, height: int = 480, fps: int = 15) -> int:
    from vinenav.hardware.realsense import (
        CameraError,
        open_cameras,
        parse_assignment,
        publish_realsense,
    )

    try:
        if bool(serials) == bool(bags):
            raise CameraError("give --serials CAMERA=SERIAL,... (cameras) or --bag CAMERA=FILE.bag,... (recordings)")
        streams = open_cameras(parse_assignment(serials, "serial") if serials else None,
                               parse_assignment(bags, "bag") if bags else None, width, height, fps)
    except CameraError as e:
        print(f"vinenav camera: {e}")
        return 2

    async def run(bus: Bus) -> None:
        await publish_realsense(bus, streams)

    return run_service("camera", run, node=(INPUTS, OUTPUTS))


# ---------------------------------------------------------------------------- the command line


def run_camera(args: argparse.Namespace) -> int:
    camera = main

    if args.source == "realsense":
        return main_realsense(args.serials, args.bag, *args.size, int(args.rate))
    return camera(args.cams, args.rate, *args.size)
