"""``vinenav sim run --vineyard SPEC [--mode lockstep|realtime]``: the simulator as a service.

Inputs: ``cmd_vel`` (the base's command), ``nav/state`` (which cameras are active, which lane
the robot is heading for: the sim renders only cameras someone listens to, and counts entering
another lane as an intervention).
Outputs: ``cams/<cam>/rgbd``, ``gps/rtk``, ``gps/dgps``, ``odom``, ``base/status``, ``clock``,
``sim/truth``, ``sim/event`` — the real drivers' topics and types, plus the evaluation-only ones.

Lockstep: render the frames of tick k, then wait for a ``cmd_vel`` whose ``ref_stamp_ns`` covers
tick k before stepping; a run is the same whatever the CPU speed. Real time: ticks follow the
wall clock; a ``cmd_vel`` older than 0.5 s means stop, and so does the planner's liveliness
token going away (a killed planner: the base stops at the next tick, as the Husky driver does).

Faults on purpose (``--fault KIND@START:SECONDS``, sim time; ``vinenav faults`` uses them):
``frames-stop`` (no camera frames), ``depth-zero`` (depth images all zeros), ``blind`` (the front
and back cameras' colour and depth all black: the lenses covered; the back camera alone keeps a
robot with a covered front camera in its lane), ``dgps-loss`` (no
``gps/dgps``), ``gnss-jump`` (``gps/dgps`` 10 m east of the truth). START is seconds of sim time,
or ``end-M``: the first moment the robot, in a lane, is M metres from the end it drives toward
(``gnss-jump@end-15:30``: a jump 15 m before the lane end, for 30 s).

E-stop: the base holds its wheels at zero while an ``estop`` holds (``runtime/estop.py``
``StopGuard``: latched per source; with ``--deadman S`` also when the base station's heartbeat is
missing for S seconds), braking at the motors' rate rather than the commanded one, whatever
``cmd_vel`` says; a ``sim/event`` note says when it holds and when it is released.
"""

from __future__ import annotations

import sys

from services.sim.node import INPUTS, OUTPUTS
from vinenav.runtime import Bus, run_service
from vinenav.sim.core import SimOptions, Simulator
from vinenav.sim.loop import parse_faults, run_sim
from vinenav.sim.spec import SpecError, VineyardSpec, load_spec


def main(spec: VineyardSpec, mode: str, width: int, height: int, duration_s: float | None, start_lane: int,
         always_cams: tuple[str, ...] = (), seed: int | None = None, faults: list[str] | None = None,
         start_x_m: float = 1.0, deadman_s: float | None = None) -> int:
    try:
        planned = parse_faults(faults)
    except ValueError as e:
        print(f"vinenav sim run: {e}")
        return 2

    async def run(bus: Bus) -> None:
        sim = Simulator(spec, SimOptions(width=width, height=height, start_lane=start_lane, seed=seed,
                                              start_x_m=start_x_m))
        try:
            await run_sim(bus, sim, mode, duration_s, always_cams, planned, deadman_s)
        finally:
            sim.close()

    return run_service("sim", run, node=(INPUTS, OUTPUTS))


def run_cli(spec_arg: str, mode: str, width: int, height: int, duration_s: float | None, start_lane: int,
        always_cams: tuple[str, ...] = (), seed: int | None = None, faults: list[str] | None = None,
        start_x_m: float = 1.0, deadman_s: float | None = None) -> int:
    """``vinenav sim run``: the spec loaded and the start checked, then the service."""
    try:
        spec = load_spec(spec_arg)
        if not 0 <= start_lane < spec.lanes:
            raise SpecError(f"--start-lane {start_lane + 1}: the vineyard has lanes 1..{spec.lanes}")
        if not 0 <= start_x_m <= spec.line_length_m:
            raise SpecError(f"--start-x {start_x_m:g}: the lanes are {spec.line_length_m:g} m long")
        if deadman_s is not None and not deadman_s > 0:
            raise SpecError(f"--deadman {deadman_s:g}: the seconds without a heartbeat must be > 0")
    except SpecError as e:
        print(f"vinenav sim run: {e}", file=sys.stderr)
        return 2
    return main(spec, mode, width, height, duration_s, start_lane, always_cams, seed, faults, start_x_m, deadman_s)


def run_sim_run(args) -> int:
    """``vinenav sim run`` (its options are ``vinenav/learning/simtools.py``'s, with the simulator's other tools)."""
    return run_cli(args.vineyard, args.mode, *args.size, args.duration, args.start_lane - 1,
                   tuple(args.always_render), args.seed, args.fault, args.start_x, args.deadman)
