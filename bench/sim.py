"""``vinenav bench sim``: how fast the simulated vineyard renders and runs.

- renders_per_s_640 / _320: RGB-D renders (colour and depth from one pass, converted to the
  driver's uint16 millimetres with noise) per second on the crt preset from a pose inside a lane,
  the four cameras per call as the simulator renders a tick (depth post-processing of one camera
  overlaps the next one's render); ``*_single``: one camera per call, no overlap; medians of
  three batches;
- lockstep_realtime_factor: sim time / wall time of the lockstep loop with all four cameras
  rendered and published at 15 Hz each over an in-memory bus, and a trivial controller that
  answers every tick.

- the baseline, in the same run: MuJoCo's own renderer (``mujoco.Renderer``) alone drawing the
  same scene from the same four cameras at the same sizes, colour only (no depth read back, no
  culling, no conversion); ``ratio_to_baseline_640`` (and ``_320``) is the simulator's renders/s
  over it: the simulator's RGB-D frames against what MuJoCo draws on this machine at all, a
  figure that does not wander with the machine as the absolute one does.

The last line printed is one JSON object.
"""

from __future__ import annotations

import asyncio
import json
import sys
import time

from schemas import CLOCK, CMD_VEL, CmdVel
from vinenav.runtime import MemoryBus, SteppedClock, serve

#: each option of the look (spec fields ``look``, ``camera_effects``, ``depth_effects``) alone on crt
OPTIONS: dict[str, dict] = {
    "look.textures": {"look": {"textures": True}},
    "look.shadows": {"look": {"shadows": True}},
    "look.background": {"look": {"background": True}},
    "look.objects=12": {"look": {"objects": 12}},
    "look.borders": {"look": {"borders": True}},
    "look.fog_m=150": {"look": {"fog_m": 150.0}},
    "camera_effects (all)": {"camera_effects": {"exposure_ev": 0.3, "auto_exposure_s": 1.0, "white_balance": (1.1, 1.0, 0.9),
                                                "noise_std": 4.0, "motion_blur_ms": 10.0, "vignetting": 0.3,
                                                "jpeg_quality": 70}},
    "camera_effects.jpeg_quality=70": {"camera_effects": {"jpeg_quality": 70}},
    "camera_effects.noise_std=4": {"camera_effects": {"noise_std": 4.0}},
    "depth_effects (all)": {"depth_effects": {"edge_holes_px": 2, "sun_dropout": 0.3, "flying_pixels": 0.2}},
}


def _spec(extra: dict | None = None):
    from vinenav.sim.spec import PRESETS, VineyardSpec

    return VineyardSpec.model_validate({**PRESETS["crt"], **(extra or {})})


def _renders_per_s(width: int, height: int, frames: int, spec=None,
                   baseline: list | None = None) -> tuple[float, float]:
    """(renders/s as the simulator renders a tick: the four cameras in one call, renders/s one
    camera per call); each the median of three batches, as this machine's speed wanders.
    ``baseline``: a list to append renders/s of MuJoCo's own renderer alone (``mujoco.Renderer``,
    colour only, no post-processing) to, drawing the same scene from the same cameras at the
    same size, a batch of it beside each batch of the simulator's."""
    from vinenav.sim.core import SimOptions, Simulator

    sim = Simulator(spec or _spec(), SimOptions(width=width, height=height, start_lane=2, start_x_m=30.0))
    cams = ["front", "back", "left", "right"]
    sim.frames(cams)  # warm up
    plain = None
    if baseline is not None:
        import mujoco

        plain = mujoco.Renderer(sim._model, height, width)
        plain.update_scene(sim._data, camera=cams[0])
        plain.render()
    batch, single = [], []
    for _ in range(3):
        if plain is not None:
            t0 = time.perf_counter()
            for _ in range(frames // 12):
                for c in cams:
                    plain.update_scene(sim._data, camera=c)
                    plain.render()
            baseline.append(4 * (frames // 12) / (time.perf_counter() - t0))
        t0 = time.perf_counter()
        for _ in range(frames // 12):
            sim.frames(cams)
        batch.append(4 * (frames // 12) / (time.perf_counter() - t0))
        t0 = time.perf_counter()
        for i in range(frames // 3):
            sim.frames([cams[i % 4]])
        single.append((frames // 3) / (time.perf_counter() - t0))
    if plain is not None:
        plain.close()
    sim.close()
    return sorted(batch)[1], sorted(single)[1]


def _lockstep_factor(seconds: float, width: int, height: int) -> float:
    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.loop import run_sim
    from vinenav.sim.spec import load_spec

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


def _option_costs(frames: int) -> dict[str, dict]:
    """Each look option alone on crt at 640x480, four cameras a call, beside the default look
    measured again in turn (the machine's speed wanders): renders/s and the share of frames lost."""
    out = {}
    for name, extra in OPTIONS.items():
        base, _ = _renders_per_s(640, 480, frames, _spec())
        with_, _ = _renders_per_s(640, 480, frames, _spec(extra))
        out[name] = {"renders_per_s": round(with_, 1), "default_renders_per_s": round(base, 1),
                     "cost_pct": round(100 * (1 - with_ / base), 1)}
        print(f"  {name:32s} {with_:6.1f} renders/s (default beside it {base:.1f}): costs {out[name]['cost_pct']:.0f} %",
              file=sys.stderr, flush=True)
    full = {"look": {"textures": True, "shadows": True, "background": True, "objects": 12, "borders": True, "fog_m": 150.0},
            **OPTIONS["camera_effects (all)"], **OPTIONS["depth_effects (all)"]}
    base, _ = _renders_per_s(640, 480, frames, _spec())
    rnd, _ = _renders_per_s(640, 480, frames, _spec(full))
    out["everything"] = {"renders_per_s": round(rnd, 1), "default_renders_per_s": round(base, 1),
                         "cost_pct": round(100 * (1 - rnd / base), 1)}
    print(f"  {'everything':32s} {rnd:6.1f} renders/s (default beside it {base:.1f})", file=sys.stderr, flush=True)
    return out


def main(frames: int = 120, seconds: float = 10.0, options: bool = True) -> int:
    print(f"bench sim: {frames} renders at 640x480 and at 320x240, then {seconds:g} s of lockstep with four "
          "cameras at 640x480", file=sys.stderr, flush=True)
    b640, b320 = [], []
    r640, s640 = _renders_per_s(640, 480, frames, baseline=b640)
    m640 = sorted(b640)[1]
    print(f"  {r640:.1f} renders/s at 640x480 (four cameras a call; {s640:.1f} one camera a call); MuJoCo's renderer "
          f"alone, colour only, beside it: {m640:.1f} (ratio {r640 / m640:.2f})", file=sys.stderr, flush=True)
    r320, s320 = _renders_per_s(320, 240, frames, baseline=b320)
    m320 = sorted(b320)[1]
    print(f"  {r320:.1f} renders/s at 320x240 (four cameras a call; {s320:.1f} one camera a call); MuJoCo's renderer "
          f"alone beside it: {m320:.1f} (ratio {r320 / m320:.2f})", file=sys.stderr, flush=True)
    factor = _lockstep_factor(seconds, 640, 480)
    print(f"  lockstep: {factor:.2f}x real time", file=sys.stderr, flush=True)
    costs = {}
    if options:
        print("  the look's options, each alone on crt at 640x480 (four cameras a call):", file=sys.stderr, flush=True)
        costs = _option_costs(max(frames // 3, 24))
    print(json.dumps({"bench": "sim", "preset": "crt", "look": "default", "renders_per_s_640": round(r640, 1),
                      "renders_per_s_320": round(r320, 1), "renders_per_s_640_single": round(s640, 1),
                      "renders_per_s_320_single": round(s320, 1), "baseline": "mujoco.Renderer alone, colour",
                      "baseline_renders_per_s_640": round(m640, 1), "baseline_renders_per_s_320": round(m320, 1),
                      "ratio_to_baseline_640": round(r640 / m640, 3), "ratio_to_baseline_320": round(r320 / m320, 3),
                      "lockstep_realtime_factor": round(factor, 3),
                      "lockstep_cameras": 4, "lockstep_seconds": seconds, "options": costs}), flush=True)
    return 0
