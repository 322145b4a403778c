"""``vinenav bench sim``: how fast the simulated vineyard renders and runs.

- renders_per_s_640 / _320: RGB-D renders (colour and depth from one pass, converted to the
  driver's uint16 millimetres with noise) per second on the crt preset from a pose inside a lane,
  the four cameras per call as the simulator renders a tick (depth post-processing of one camera
  overlaps the next one's render); ``*_single``: one camera per call, no overlap; medians of
  three batches;
- lockstep_realtime_factor: sim time / wall time of the lockstep loop with all four cameras
  rendered and published at 15 Hz each over an in-memory bus, and a trivial controller that
  answers every tick.

Absolute numbers for this machine (bars: >= 100 renders/s at 640x480, factor >= 1.5). The last
line printed is one JSON object.
"""

from __future__ import annotations

import asyncio
import json
import sys
import time

from ..runtime import MemoryBus, SteppedClock, serve
from ..schemas import CLOCK, CMD_VEL, CmdVel


def _renders_per_s(width: int, height: int, frames: int) -> tuple[float, float]:
    """(renders/s as the simulator renders a tick: the four cameras in one call, renders/s one
    camera per call); each the median of three batches, as this machine's speed wanders."""
    from ..services.sim.core import SimOptions, Simulator
    from ..services.sim.spec import load_spec

    sim = Simulator(load_spec("crt"), SimOptions(width=width, height=height, start_lane=2, start_x_m=30.0))
    cams = ["front", "back", "left", "right"]
    sim.frames(cams)  # warm up
    batch, single = [], []
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(frames // 12):
            sim.frames(cams)
        batch.append(4 * (frames // 12) / (time.perf_counter() - t0))
        t0 = time.perf_counter()
        for i in range(frames // 3):
            sim.frames([cams[i % 4]])
        single.append((frames // 3) / (time.perf_counter() - t0))
    sim.close()
    return sorted(batch)[1], sorted(single)[1]


def _lockstep_factor(seconds: float, width: int, height: int) -> float:
    from ..services.sim.core import SimOptions, Simulator
    from ..services.sim.main import run_sim
    from ..services.sim.spec import load_spec

    async def controller(bus) -> None:
        ticks = bus.subscribe(CLOCK, depth=4)
        cmd = bus.publisher(CMD_VEL)
        while True:
            tick = await ticks.recv()
            cmd.publish(CmdVel(linear_mps=0.5, ref_stamp_ns=tick.stamp_ns))

    async def main() -> float:
        sim = Simulator(load_spec("crt"), SimOptions(width=width, height=height, start_lane=2, start_x_m=10.0))
        bus = MemoryBus(keep_sent=False)
        ctl = asyncio.create_task(serve("controller", controller, bus.peer(SteppedClock())))
        await asyncio.sleep(0.05)  # the controller subscribes before the first tick (else the sim waits 0.5 s for it)
        t0 = time.perf_counter()
        await run_sim(bus, sim, "lockstep", duration_s=seconds, always_cams=("front", "back", "left", "right"))
        wall = time.perf_counter() - t0
        ctl.cancel()
        sim.close()
        return seconds / wall

    return asyncio.run(main())


def main(frames: int = 120, seconds: float = 10.0) -> int:
    print(f"bench sim: {frames} renders at 640x480 and at 320x240, then {seconds:g} s of lockstep with four "
          "cameras at 640x480", file=sys.stderr, flush=True)
    r640, s640 = _renders_per_s(640, 480, frames)
    print(f"  {r640:.1f} renders/s at 640x480 (four cameras a call; {s640:.1f} one camera a call)", file=sys.stderr, flush=True)
    r320, s320 = _renders_per_s(320, 240, frames)
    print(f"  {r320:.1f} renders/s at 320x240 (four cameras a call; {s320:.1f} one camera a call)", file=sys.stderr, flush=True)
    factor = _lockstep_factor(seconds, 640, 480)
    print(f"  lockstep: {factor:.2f}x real time", file=sys.stderr, flush=True)
    print(json.dumps({"bench": "sim", "preset": "crt", "renders_per_s_640": round(r640, 1),
                      "renders_per_s_320": round(r320, 1), "renders_per_s_640_single": round(s640, 1),
                      "renders_per_s_320_single": round(s320, 1), "lockstep_realtime_factor": round(factor, 3),
                      "lockstep_cameras": 4, "lockstep_seconds": seconds}), flush=True)
    return 0
