"""``vinenav benchmark generalization [--vineyards K]``: the path network on vineyards it has
never seen.

K random vineyards from the seeds reserved for evaluation (``randomize.EVAL_SEEDS``: 900000 on,
never trained on): on each, the paper's Table 1 (``evaluate-detection``: a 360 deg in-place turn
mid-lane, detected vs true heading per bin) and a three-lane camera-only ``navigate`` trial
(lanes 1-3, two switches). Prints one table, writes ``generalization.json`` under ``-o`` and,
with ``--json``, the same as its last line. A vineyard whose trial fails still reports (the
trial's own result says what could not be measured).

The bar it is held to (issue 19): Table 1 mean at most 2.0 deg in the three central bins and
3.0 deg in every bin, the path found in at least 95 % of central-bin frames; navigation with 0
interventions on at least 9 of 10 vineyards and at most 2 in all. And (issue 20), as the
navigator takes the paths (at or above its acceptance floor: the calibration's): no wrong path
(over 5 deg or 0.25 m) accepted in any Table 1 frame, the path accepted in at least 90 % of the
central-bin frames.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from vinenav import cliargs
from vinenav.runtime.cluster import ray_argument

CENTRAL = (1, 2, 3)  # bins -15..-5, -5..5, 5..15 deg


def run_one(seed: int, model, out: Path, size: tuple[int, int], lanes: int, nav: bool, say=print,
            weights: str | None = None) -> dict:
    from vinenav.experiments.trials import navigate
    from vinenav.model.evaluate import evaluate

    name = f"random:{seed}"
    say(f"[{name}] Table 1 ...")
    t1 = evaluate(name, model)
    row = {"seed": seed, "vineyard": name, "table1": t1}
    if nav:
        say(f"[{name}] navigate lanes 1-{lanes} at {size[0]}x{size[1]} ...")
        vdir = out / f"random-{seed}"
        code = navigate(name, 1, 1, "L1", lanes, 0, str(vdir), size, weights=weights)
        res = vdir / f"random-{seed}-results.json"
        if res.is_file():
            rep = json.loads(res.read_text())
            trial = rep["trials"][0] if rep["trials"] else {}
            row["navigate"] = {"completed": bool(rep["completed"]), "interventions": rep["interventions"],
                               "help_requests": rep["help_requests"], "exit": code,
                               "not_measured": trial.get("not_measured", []),
                               "tracking_m": trial.get("position_m", {}).get("tracking", {}).get("mean"),
                               "paths_accepted": trial.get("paths_accepted"), "paths_wrong": trial.get("paths_wrong")}
        else:
            row["navigate"] = {"completed": False, "interventions": None, "help_requests": None, "exit": code,
                               "not_measured": [f"the trial wrote no results (launcher exit {code})"]}
    return row


def _row_task(seed: int, weights: str | None, backend: str, out: str, size: tuple[int, int], lanes: int,
              nav: bool) -> dict:
    """``run_one`` as a Ray task: its own network, its progress in its worker's log."""
    from vinenav.model.infer import PathModel

    return run_one(seed, PathModel(weights, backend), Path(out), size, lanes, nav,
                   say=lambda m: print(f"  {m}", flush=True), weights=weights)


def _central_share(t1: dict, key: str) -> float:
    """The share ``key`` (per bin) of one vineyard's Table 1 over its three central bins' frames."""
    n = sum(t1["frames"][b] for b in CENTRAL)
    return sum(t1["frames"][b] * t1[key][b] for b in CENTRAL) / max(n, 1)


def summarize(rows: list[dict]) -> dict:
    bins = rows[0]["table1"]["bins"] if rows else []
    per_bin = []
    for b in range(len(bins)):
        vals = [r["table1"]["mean_abs_dev_deg"][b] for r in rows if r["table1"]["mean_abs_dev_deg"][b] is not None]
        per_bin.append(round(float(np.mean(vals)), 2) if vals else None)
    out = {"vineyards": len(rows), "bins": bins, "table1_mean_deg": per_bin,
           "central_found": round(float(np.mean([_central_share(r["table1"], "found") for r in rows])), 3)
           if rows else None}
    judged = [r["table1"] for r in rows if "accepted" in r["table1"]]
    if judged:  # as the navigator takes the paths: at or above the floor
        out["central_accepted"] = round(float(np.mean([_central_share(t, "accepted") for t in judged])), 3)
        out["wrong_accepted"] = int(sum(sum(t["wrong_accepted"]) for t in judged))
        out["floor"] = judged[0]["floor"]
        out["calibrated"] = judged[0]["calibrated"]
    navs = [r["navigate"] for r in rows if "navigate" in r]
    if navs:
        out["nav_zero_interventions"] = sum(1 for n in navs if n["interventions"] == 0 and n["completed"])
        out["nav_interventions"] = sum(n["interventions"] or 0 for n in navs)
        out["nav_failed_to_report"] = sum(1 for n in navs if n["interventions"] is None)
        if any(n.get("paths_accepted") is not None for n in navs):  # the paths driven on, against the truth
            out["nav_paths_accepted"] = sum(n.get("paths_accepted") or 0 for n in navs)
            out["nav_paths_wrong"] = sum(n.get("paths_wrong") or 0 for n in navs)
    return out


def render(rows: list[dict], summ: dict) -> str:
    bins = summ["bins"]
    lines = ["Generalization: random vineyards from the evaluation seeds (never trained on)",
             f"{'vineyard':<16}" + "".join(f"{b:>15}" for b in bins) + "   navigate (lanes 1-3)"]
    for r in rows:
        t = r["table1"]
        cells = [f"{'-' if v is None else f'{v:.2f}'} ({100 * f:.0f}%)" for v, f in zip(t["mean_abs_dev_deg"], t["found"])]
        nav = r.get("navigate")
        if nav is None:
            ntxt = "-"
        elif nav["interventions"] is None:
            ntxt = "no result: " + "; ".join(nav["not_measured"])
        else:
            ntxt = (f"{'completed' if nav['completed'] else 'NOT completed'}, {nav['interventions']} interventions, "
                    f"{nav['help_requests']} help requests")
        lines.append(f"{r['vineyard']:<16}" + "".join(f"{c:>15}" for c in cells) + f"   {ntxt}")
    mean = [f"{'-' if v is None else f'{v:.2f}'}" for v in summ["table1_mean_deg"]]
    lines.append(f"{'mean':<16}" + "".join(f"{c:>15}" for c in mean)
                 + f"   path found in {100 * (summ['central_found'] or 0):.1f} % of central-bin frames")
    if "wrong_accepted" in summ:
        lines.append(f"at the {'calibrated' if summ['calibrated'] else 'constant'} acceptance floor {summ['floor']:g}: "
                     f"path accepted in {100 * summ['central_accepted']:.1f} % of central-bin frames, "
                     f"{summ['wrong_accepted']} wrong paths accepted in all Table 1 frames")
    if "nav_zero_interventions" in summ:
        lines.append(f"navigation: {summ['nav_zero_interventions']}/{summ['vineyards']} completed with 0 "
                     f"interventions, {summ['nav_interventions']} interventions in all"
                     + (f"; {summ['nav_paths_accepted']} paths accepted while driving, {summ['nav_paths_wrong']} "
                        "of them wrong" if "nav_paths_accepted" in summ else ""))
    return "\n".join(lines)


def main(vineyards: int = 10, weights: str | None = None, backend: str = "onnx", out: str = "runs/benchmark",
         size: tuple[int, int] = (320, 240), lanes: int = 3, nav: bool = True, as_json: bool = False,
         first: int = 0, resume: bool = False, ray: str | None = None) -> int:
    from vinenav.model.infer import PathModel
    from vinenav.runtime.cluster import ClusterError, as_completed
    from vinenav.sim.randomize import EVAL_SEEDS

    if not 1 <= vineyards <= len(EVAL_SEEDS) - first:
        print(f"vinenav benchmark generalization: --vineyards must be 1..{len(EVAL_SEEDS) - first}", file=sys.stderr)
        return 2
    try:
        model = PathModel(weights, backend)
    except (FileNotFoundError, ValueError) as e:
        print(f"vinenav benchmark generalization: {e}", file=sys.stderr)
        return 2
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    done: dict[int, dict] = {}
    if resume and (root / "generalization.json").is_file():  # a run stopped part way goes on where it was
        try:
            done = {r["seed"]: r for r in json.loads((root / "generalization.json").read_text())["rows"]
                    if nav == ("navigate" in r)}
        except (ValueError, KeyError, TypeError) as e:
            print(f"vinenav benchmark generalization --resume: {root / 'generalization.json'} unreadable ({e}): "
                  "starting again", file=sys.stderr)
    seeds = [EVAL_SEEDS[first + k] for k in range(vineyards)]
    got = {s: done[s] for s in seeds if s in done}
    for k, seed in enumerate(seeds):
        if seed in got:
            print(f"vineyard {k + 1}/{vineyards}: random:{seed}: done before (--resume)", flush=True)
    todo = [s for s in seeds if s not in got]
    if ray:
        calls = [(s, weights, backend, str(root.resolve()), size, lanes, nav) for s in todo]
    else:  # here: one network for all, each vineyard's progress as it goes
        calls = [(s, model, root, size, lanes, nav, lambda m: print("  " + m, flush=True), weights) for s in todo]
    try:
        # a trial is a stack of processes (simulator, perception, planner): two CPUs a task
        for i, row in as_completed(_row_task if ray else run_one, calls, ray, cpus=2.0 if nav else 1.0,
                                   names=[f"random:{s}" for s in todo]):
            got[todo[i]] = row
            rows = [got[s] for s in seeds if s in got]  # in the seeds' order, whatever finished first
            (root / "generalization.json").write_text(json.dumps({"rows": rows, "summary": summarize(rows)}, indent=1))
    except ClusterError as e:
        print(f"vinenav benchmark generalization: {e}", file=sys.stderr)
        return 2
    rows = [got[s] for s in seeds]
    summ = summarize(rows)
    print()
    print(render(rows, summ))
    print(f"\nresults: {root / 'generalization.json'}; each vineyard's trial under {root}/random-<seed>/")
    if as_json:
        print(json.dumps({"benchmark": "generalization", **summ}))
    return 0


# ---------------------------------------------------------------------------- the command line


def arguments_benchmark(s: argparse.ArgumentParser) -> None:
    bsub = s.add_subparsers(dest="benchmark_cmd", metavar="BENCHMARK", required=True)
    t = bsub.add_parser("generalization", help="Table 1 and a three-lane trial on random vineyards from the "
                        "evaluation seeds")
    t.add_argument("--vineyards", type=int, default=10, metavar="K", help="how many (seeds 900000, 900001, ...)")
    t.add_argument("--weights", help="WEIGHTS.pt or MODEL.onnx for Table 1 and the trials (default: the packaged weights)")
    t.add_argument("--backend", choices=cliargs.BACKENDS, default="onnx")
    t.add_argument("--size", type=cliargs.size, default=(320, 240), help="camera WIDTHxHEIGHT of the trials")
    t.add_argument("--no-navigate", action="store_true", help="Table 1 only")
    t.add_argument("-o", "--output", default="runs/benchmark", help="folder for the results and the trials")
    t.add_argument("--json", action="store_true", help="the summary as one JSON line last")
    t.add_argument("--resume", action="store_true", help="keep the vineyards already measured under -o, run the rest")
    ray_argument(t)


def run_benchmark(args: argparse.Namespace) -> int:
    return main(args.vineyards, args.weights, args.backend, args.output, args.size, 3,
                not args.no_navigate, args.json, resume=args.resume, ray=args.ray)
