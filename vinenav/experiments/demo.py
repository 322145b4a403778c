"""``vinenav demo``: the main job, one command on a fresh install.

Builds the default vineyard (crt), launches ``compose/sim.yaml`` (the simulator in lockstep,
perception with the committed weights, the planner with the lane state machine, a recorder) as
local processes and navigates the paper's trial on cameras alone: five lanes and four switches
(``--lanes all`` for every lane). Then it evaluates the recording as
the paper does (``vinenav evaluate``: the Table 2 layout), writes the trajectory plot and the
report (``vinenav report``), and says where the recording, plot and report are.

The cameras render at 320x240 by default: the path network sees 160x120 anyway, and the run
takes half the time of 640x480 on a two-core machine.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from vinenav import cliargs
from vinenav.launcher.run import SimLaunch, run_compose

DEMO_LANES = 5  # the paper's trial: five lanes, four switches


def demo(out_dir: str = "runs/demo", vineyard: str = "crt", lanes: str | None = None, size=(320, 240),
         seed: int = 1, weights: str | None = None) -> int:
    """Build the vineyard, navigate it on cameras alone (``compose/sim.yaml``), then evaluate the
    recording, write the report and say where everything is."""
    import time

    from vinenav.experiments.metrics import EvaluateError, evaluate
    from vinenav.experiments.report import report
    from vinenav.experiments.trials import trial_limit_s
    from vinenav.model.infer import weights_path
    from vinenav.sim.spec import SpecError, load_spec

    try:
        spec = load_spec(vineyard)
        wpath = weights_path(weights)
    except (SpecError, ValueError) as e:
        print(f"vinenav demo: {e}", file=sys.stderr)
        return 2
    try:
        first, n = cliargs.lane_range(lanes) if lanes is not None else ("L1", min(spec.lanes, DEMO_LANES))
    except ValueError as e:
        print(f"vinenav demo: {e}", file=sys.stderr)
        return 2
    a, b = (1, spec.lanes) if first is None else (int(first[1:]), int(first[1:]) + n - 1)
    if not 1 <= a <= b <= spec.lanes:
        print(f"vinenav demo: --lanes {lanes}: {spec.name} has lanes 1-{spec.lanes}", file=sys.stderr)
        return 2
    count = b - a + 1
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    run = out / "run.mcap"
    if run.exists():
        run.unlink()
    spec_arg = vineyard if vineyard in ("crt", "vg3", "rn") or vineyard.startswith("random:") else str(
        Path(vineyard).resolve())
    limit = trial_limit_s(spec, count)
    env = SimLaunch(spec_arg, out, size, (a, b), seed, limit, wpath,
                    log_data=os.environ.get("NAV_LOG_DATA", "WARNING")).env()
    t0 = time.monotonic()
    code = run_compose("sim.yaml", env, "vinenav demo",
                       f"vineyard {spec.name}, lanes L{a}-L{b} on cameras alone ({size[0]}x{size[1]}), seed {seed}")
    wall = time.monotonic() - t0
    if not run.is_file():
        print(f"vinenav demo: no recording was written ({run})", file=sys.stderr)
        return code or 1
    print()
    try:
        _, ev = evaluate([f"demo={run}"], json_out=str(out / "evaluation.json"), plot_out=str(out / "trajectory.png"),
                         title=f"{spec.name}, lanes L{a}-L{b}: trajectory analysis (the paper's Table 2 layout)",
                         quiet=False)
        page = report([f"demo={run}"], str(out / "report.html"), title=f"vinenav demo: {spec.name} L{a}-L{b}")
    except EvaluateError as e:
        print(f"vinenav demo: {e}", file=sys.stderr)
        return 1
    from vinenav.experiments.trials import read_trial

    from vinenav.mapping.fieldmap import load_field_map

    res = read_trial(run, "demo", spec.name, [f"L{k}" for k in range(a, b + 1)], seed)
    judged = res.judged(load_field_map(out / "vineyard" / "field.geojson"))
    done = res.end_state == "DONE"
    print(f"\n{'completed' if done else 'NOT completed (' + (res.end_state or 'no state') + ')'}: {count} lanes in "
          f"{res.sim_s:.0f} s sim, {wall:.0f} s wall; {ev['trials'][0]['interventions']} interventions, "
          f"{len(res.help_requests)} help requests; {judged['paths_accepted']} paths accepted, "
          f"{judged['paths_wrong']} of them wrong (against the simulator's truth)")
    print(f"recording: {run.resolve()}   (vinenav info {run}; vinenav export {run} --foxglove -o view.mcap)")
    print(f"plot:      {(out / 'trajectory.png').resolve()}")
    print(f"report:    {page.resolve()}")
    print(f"vineyard:  {(out / 'vineyard').resolve()}", flush=True)
    return code if code else (0 if done else 1)


# ---------------------------------------------------------------------------- the command line


def arguments_demo(s: argparse.ArgumentParser) -> None:
    s.add_argument("-o", "--output", default="runs/demo", help="folder for the vineyard, recording, plot and report")
    s.add_argument("--vineyard", default="crt", help="preset (crt, vg3, rn) or a spec file")
    s.add_argument("--lanes", default=None, help="A-B: the lanes to navigate, in order, or all (default: 1-5, the "
                   "paper's trial of five lanes and four switches)")
    s.add_argument("--size", type=cliargs.size, default=(320, 240), help="camera WIDTHxHEIGHT (default 320x240)")
    s.add_argument("--seed", type=int, default=1, help="sensor noise seed")
    s.add_argument("--weights", help="WEIGHTS.pt or MODEL.onnx for perception (default: the packaged weights)")


def run_demo(args: argparse.Namespace) -> int:
    return demo(args.output, args.vineyard, args.lanes, args.size, args.seed, args.weights)
