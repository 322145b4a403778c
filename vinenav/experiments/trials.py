"""``vinenav navigate``: complete autonomous trials through a simulated vineyard.

Each trial builds the vineyard, launches ``compose/sim.yaml`` (the simulator in lockstep,
perception, the planner with the lane state machine, a recorder) with its own seed, waits for the
planner to finish the sequence (or ask for help), and then reads the trial's recording: the
interventions and where they happened, the state transitions, and the deviation from the lane
centre while tracking, exiting and entering, measured as ``vinenav evaluate`` does (1 Hz
``gps/rtk``, ``evaluate.py``). ``--rtk`` runs the RTK reference trial instead
(``compose/rtk.yaml``: the RTK waypoint navigator on the same vineyard).

``drive_inprocess`` runs the same services (the simulator's loop, perception, the planner) in one
process, their coroutines on in-memory bus peers (``launcher.inprocess``): the tests use it.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field

import numpy as np

from schemas import LaneState
from vinenav import cliargs


@dataclass
class TrialResult:
    name: str
    vineyard: str
    lanes: tuple[str, ...]
    seed: int
    t: list = field(default_factory=list)
    e: list = field(default_factory=list)
    n: list = field(default_factory=list)
    yaw: list = field(default_factory=list)
    interventions: list = field(default_factory=list)  # (t_s, e, n, detail)
    help_requests: list = field(default_factory=list)  # (t_s, reason): the planner stopped and asked
    transitions: list = field(default_factory=list)  # (t_s, state, lane, reason)
    end_state: str = ""
    sim_s: float = 0.0
    wall_s: float = 0.0
    recording: str = ""
    # the front and back paths the navigator would take: (frame stamp s, camera, heading rad, offset m)
    accepted: list = field(default_factory=list)

    def deviations(self, fm) -> dict:
        from vinenav.geometry.trajectory import deviation_table, downsample_1hz, split

        t = np.asarray(self.t)
        i = downsample_1hz(t)
        s = split(fm, np.asarray(self.e)[i], np.asarray(self.n)[i], np.asarray(self.yaw)[i])
        return deviation_table(s)

    def judged(self, fm) -> dict:
        """The accepted front and back paths against the truth, at the true pose of each frame's
        stamp, as the calibration judges a path against the lanes (``quality.judge``): wrong when
        over 5 deg or 0.25 m from the nearest lane's centre line."""
        from vinenav.model.quality import judge

        t = np.asarray(self.t)
        wrong = []
        for ts, cam, heading, offset in self.accepted if len(t) else []:
            i = min(int(np.searchsorted(t, ts)), len(t) - 1)
            _, bad, dh, do = judge(heading, offset, lanes_from(self.e[i], self.n[i], self.yaw[i], fm))
            if bad:
                wrong.append({"t_s": round(ts, 2), "camera": cam, "heading_err_deg": round(dh, 1),
                              "offset_err_m": round(do, 2)})
        return {"paths_accepted": len(self.accepted), "paths_wrong": len(wrong), "paths_wrong_at": wrong[:20]}

    def summary(self, fm) -> dict:
        return {"name": self.name, "vineyard": self.vineyard, "lanes": list(self.lanes), "seed": self.seed,
                "completed": self.end_state == LaneState.DONE.name, "end_state": self.end_state,
                "interventions": len(self.interventions), "help_requests": len(self.help_requests),
                "help": [{"t_s": round(t, 1), "why": why} for t, why in self.help_requests],
                "where": [{"t_s": round(t, 1), "e_m": round(e, 2), "n_m": round(n, 2), "what": d}
                          for t, e, n, d in self.interventions],
                **self.deviations(fm), **self.judged(fm), "sim_s": round(self.sim_s, 1),
                "wall_s": round(self.wall_s, 1), "recording": self.recording}


def lanes_from(e: float, n: float, yaw: float, fm) -> list[tuple[float, float]]:
    """(heading, offset) in base_link of every lane centre line of the field map, seen from the
    pose (e, n, yaw): the line's direction to the robot's x axis, and where it crosses y at x = 0."""
    import math

    c, s = math.cos(yaw), math.sin(yaw)
    out = []
    for ln in fm.lanes:
        d = ln.direction
        a = (math.atan2(d[1], d[0]) - yaw + math.pi / 2) % math.pi - math.pi / 2  # a line has no direction
        dx, dy = ln.start[0] - e, ln.start[1] - n
        px, py = c * dx + s * dy, -s * dx + c * dy
        out.append((a, py - px * math.tan(a)))
    return out


def drive_inprocess(spec_arg: str, first: str = "L1", count: int = 2, skip: int = 0, seed: int | None = None,
                    model=None, size=(640, 480), max_s: float = 1500.0, params=None, verbose: bool = False,
                    start_lane: int | None = None) -> TrialResult:
    """A trial in one process: the simulator's loop, perception and the planner's lane state
    machine, the services' own coroutines on in-memory bus peers (``launcher.inprocess``), until
    the sequence is done or ``max_s`` of sim time; the true pose every tick."""
    import asyncio
    import time

    from vinenav.autonomy.navigator import Navigator, NavParams
    from vinenav.autonomy.planner import supervise
    from vinenav.autonomy.supervisor import plan_sequence
    from vinenav.launcher.inprocess import TappedSim, run_stack
    from vinenav.mapping.fieldmap import parse_field_map
    from vinenav.model.infer import PathModel
    from vinenav.sim.core import SimOptions, Simulator, lane_index
    from vinenav.sim.spec import load_spec

    spec = load_spec(spec_arg)
    t_wall = time.monotonic()
    sim = Simulator(spec, SimOptions(width=size[0], height=size[1], seed=seed,
                                     start_lane=lane_index(first) if start_lane is None else start_lane))
    try:
        fm = parse_field_map(sim.field.field_map())
        plan = plan_sequence(fm, first, count, skip)
        nav = Navigator(fm, plan, params or NavParams())
        res = TrialResult(f"{spec.name}-s{seed if seed is not None else spec.seed}", spec.name, plan.lanes,
                          spec.seed if seed is None else seed)
        asyncio.run(run_stack(TappedSim(sim, on_tick=lambda s, _out: _note_tick(res, s, nav, verbose)),
                              lambda bus: supervise(bus, nav, exit_when_done=True), model or PathModel(None, "onnx"),
                              ("front",), max_s, keep_sent=False))
        _note_tick(res, sim, nav, verbose, pose=False)  # what the last tick decided
        res.end_state = nav.state.name
        res.sim_s = sim.now_ns / 1e9
        res.wall_s = time.monotonic() - t_wall
        return res
    finally:
        sim.close()


def _note_tick(res: TrialResult, sim, nav, verbose: bool, pose: bool = True) -> None:
    """After a tick of the in-process trial: the true pose, new interventions, new transitions."""
    if pose:
        s = sim.base.state
        res.t.append(sim.now_ns / 1e9)
        res.e.append(s.e)
        res.n.append(s.n)
        res.yaw.append(s.yaw)
    for ev in sim.interventions[len(res.interventions):]:
        res.interventions.append((ev.stamp_ns / 1e9, ev.x_m, ev.y_m, ev.detail))
        if verbose:
            print(f"  t={ev.stamp_ns / 1e9:6.1f} s INTERVENTION {ev.detail}", file=sys.stderr, flush=True)
    while len(res.transitions) < len(nav.transitions):
        ts, st, ln, why = nav.transitions[len(res.transitions)]
        res.transitions.append((ts / 1e9, st.name, ln, why))
        if st == LaneState.HELP:
            res.help_requests.append((ts / 1e9, why))
        if verbose:
            print(f"  t={ts / 1e9:6.1f} s {st.name:<11} {ln:<4} {why}", file=sys.stderr, flush=True)


def read_trial(mcap, name: str, vineyard: str, lanes, seed: int) -> TrialResult:
    """A trial's result from its recording: true pose, interventions, state transitions."""
    from schemas import NAV_STATE, PATH, SIM_EVENT, SIM_TRUTH, decode
    from vinenav.model.quality import usable
    from vinenav.recording.mcapio import read_messages

    res = TrialResult(name, vineyard, tuple(lanes), seed, recording=str(mcap))
    last = None
    judged = {PATH.key(cam=c) for c in ("front", "back")}
    for m in read_messages(mcap):
        if m.key in judged:
            p = decode(m.key, m.payload)
            if usable(p):  # as the navigator judges it (NavParams' default floor for uncalibrated weights)
                res.accepted.append((p.ref_stamp_ns / 1e9, p.camera, p.heading_rad, p.offset_m))
        elif m.key == SIM_TRUTH.key():
            t = decode(m.key, m.payload)
            res.t.append(t.stamp_ns / 1e9)
            res.e.append(t.x_m)
            res.n.append(t.y_m)
            res.yaw.append(t.yaw_rad)
        elif m.key == SIM_EVENT.key():
            ev = decode(m.key, m.payload)
            if ev.kind == "intervention":
                res.interventions.append((ev.stamp_ns / 1e9, ev.x_m, ev.y_m, ev.detail))
        elif m.key == NAV_STATE.key():
            st = decode(m.key, m.payload)
            if (st.state, st.lane_id) != last:
                if st.state == LaneState.HELP and (last is None or last[0] != LaneState.HELP):
                    res.help_requests.append((st.stamp_ns / 1e9, st.reason))
                last = (st.state, st.lane_id)
                res.transitions.append((st.stamp_ns / 1e9, st.state.name, st.lane_id, st.reason))
                res.end_state = st.state.name
    res.sim_s = res.t[-1] if res.t else 0.0
    return res


def format_trial(s: dict) -> str:
    from vinenav.experiments.metrics import WHY_NO_SAMPLES

    def f(part: str) -> str:
        p, h = s["position_m"][part], s["heading_deg"][part]
        if p["mean"] is None:
            return f"{part:<9} - (not measured: {WHY_NO_SAMPLES[part]})"
        head = ("heading not measured (standing still)" if h["mean"] is None else
                f"{h['mean']:.2f} +- {h['std']:.2f} deg (max {h['max']:+.1f})")
        return f"{part:<9} {p['mean']:.3f} +- {p['std']:.3f} m (max {p['max']:+.2f}), {head}, {p['samples']} s"

    head = (f"{s['name']}: {'completed' if s['completed'] else 'NOT completed (' + (s['end_state'] or 'no nav/state recorded') + ')'} "
            f"{'-'.join(s['lanes'])} in {s['sim_s']:.0f} s sim ({s['wall_s']:.0f} s wall), "
            f"{s['interventions']} interventions, {s['help_requests']} help requests")
    if s.get("paths_accepted"):
        head += f"; {s['paths_accepted']} paths accepted, {s['paths_wrong']} of them wrong"
    lines = [head] + [f"  {f(p)}" for p in ("tracking", "exiting", "entering")]
    lines += [f"  intervention at t={w['t_s']:.1f} s (e={w['e_m']:.1f}, n={w['n_m']:.1f}): {w['what']}" for w in s["where"]]
    lines += [f"  help asked at t={h['t_s']:.1f} s: {h['why']}" for h in s["help"]]
    lines += [f"  wrong path accepted at t={w['t_s']:.1f} s ({w['camera']}): {w['heading_err_deg']} deg, "
              f"{w['offset_err_m']} m off the nearest lane" for w in s.get("paths_wrong_at", [])[:5]]
    if s.get("error"):
        lines.append(f"  not evaluated from gps/rtk: {s['error']}")
    return "\n".join(lines)


def trial_limit_s(spec, lanes: int) -> float:
    """A trial's sim-time limit: each lane at 0.5 m/s plus a minute for its switch, and a minute more."""
    return lanes * (spec.line_length_m / 0.5 + 60.0) + 60.0


def _inputs(vineyard: str, field: str | None, weights: str | None):
    """(the vineyard's spec, the weights' path), or the exit code of what is wrong, said."""
    from vinenav.mapping.fieldmap import FieldMapError, load_field_map
    from vinenav.model.infer import weights_path
    from vinenav.sim.spec import SpecError, load_spec

    try:
        spec = load_spec(vineyard)
    except SpecError as e:
        print(f"vinenav navigate: {e}", file=sys.stderr)
        return 2
    if field:
        try:
            load_field_map(field)
        except FieldMapError as e:
            print(f"vinenav navigate: --field {e}", file=sys.stderr)
            return 2
    try:
        return spec, weights_path(weights)
    except ValueError as e:
        print(f"vinenav navigate: --{e}", file=sys.stderr)
        return 2


def _launch(vineyard: str, field: str | None, tdir, wpath, size, lanes: tuple[int, int, int], s_k: int,
            limit: float):
    """One trial's launch: lanes (first, last, skip); with ``field`` the planner's own map beside the vineyard's."""
    from pathlib import Path

    from vinenav.launcher.run import SimLaunch

    a, last, skip = lanes
    spec_arg = vineyard if vineyard in ("crt", "vg3", "rn") or vineyard.startswith("random:") else str(
        Path(vineyard).resolve())
    name = None
    if field:  # the planner drives on this map; the trial is measured against the vineyard's own
        (tdir / "vineyard").mkdir(exist_ok=True)
        (tdir / "vineyard" / "planner-field.geojson").write_text(Path(field).read_text())
        name = "planner-field.geojson"
    return SimLaunch(spec_arg, tdir, size, (a, last), s_k, limit, wpath, skip, field_name=name)


def _measure(mcap, name: str, spec, plan_args: tuple, s_k: int, rtk: bool, lever, wall: float):
    """One trial's summary (from its recording), its track for the plots (or None), its map."""
    from vinenav.autonomy.supervisor import plan_sequence
    from vinenav.experiments.metrics import (
        evaluate_run,
        not_measured,
        read_run,
        track_of,
    )
    from vinenav.mapping.fieldmap import load_field_map

    fm = load_field_map(mcap.parent / "vineyard" / "field.geojson")
    plan = plan_sequence(fm, *plan_args)
    res = read_trial(mcap, name, spec.name, plan.lanes, s_k)
    res.wall_s = wall
    summ = res.summary(fm)
    track = None
    # the deviations as the paper measures them (and a real robot's recording allows): gps/rtk
    try:
        run = read_run(mcap, name)
        run.reference = rtk
        ev = evaluate_run(run, fm, lever_m=lever)
        summ.update({"position_m": ev["position_m"], "heading_deg": ev["heading_deg"],
                     "measured_from": "gps/rtk at base_link, 1 Hz",
                     "max_tracking_deviation_at": ev["max_tracking_deviation_at"]})
        track = (name, track_of(run, fm, lever_m=lever), ev)
    except Exception as e:  # noqa: BLE001 - a trial that cannot be evaluated still reports what it has
        summ.update({"measured_from": "sim/truth (gps/rtk could not be evaluated)", "error": f"{type(e).__name__}: {e}"})
    summ["not_measured"] = not_measured(summ)
    return summ, track, fm


def _report(root, spec, rtk: bool, results: list, tracks: list, fm, as_json: bool) -> int:
    """The trials' table, results JSON and trajectory plot; 0 when every trial completed."""
    import json

    from vinenav.experiments.metrics import format_table, plot

    total = sum(r["interventions"] for r in results)
    helps = sum(r["help_requests"] for r in results)
    done = sum(r["completed"] for r in results)
    report = {"vineyard": spec.name, "trials": results, "interventions": total, "help_requests": helps,
              "completed": done}
    tag = f"{spec.name}{'-rtk' if rtk else ''}"
    (root / f"{tag}-results.json").write_text(json.dumps(report, indent=1))
    if fm is not None and tracks:
        plot(fm, tracks, root / f"{tag}-trajectories.png")
    print()
    print(format_table(results, f"{spec.name}: {'RTK reference' if rtk else 'camera-only'} trials"))
    print(f"\n{spec.name}: {done}/{len(results)} trials completed, {total} interventions and {helps} help requests "
          f"in total; "
          f"recordings and results under {root}/, all trajectories in {root / (tag + '-trajectories.png')}", flush=True)
    if as_json:
        print(json.dumps(report))
    return 0 if done == len(results) else 1


def navigate(vineyard: str, trials: int, seed: int, first: str | None, count: int | None, skip: int, out: str,
             size=(640, 480), max_s: float = 0.0, as_json: bool = False, rtk: bool = False,
             field: str | None = None, weights: str | None = None) -> int:
    import json
    import time
    from pathlib import Path

    from vinenav.experiments.metrics import plot
    from vinenav.hardware.robot import robot_lever
    from vinenav.launcher.run import run_compose

    got = _inputs(vineyard, field, weights)
    if isinstance(got, int):
        return got
    spec, wpath = got
    first = first or "L1"
    a = int(first[1:])
    count = count or len(range(a, spec.lanes + 1, skip + 1))
    last = a + (count - 1) * (skip + 1)
    if trials < 1 or a > spec.lanes or last > spec.lanes:
        print(f"vinenav navigate: lanes {first}..L{last} (skip {skip}) are not all in {spec.name}'s "
              f"{spec.lanes} lanes, or --trials < 1", file=sys.stderr)
        return 2
    limit = max_s or trial_limit_s(spec, count)
    root = Path(out)
    results, tracks, lever = [], [], robot_lever()
    fm = None
    for k in range(trials):
        s_k = seed + k
        name = f"{spec.name}-{'rtk-' if rtk else ''}{first}x{count}{'-skip' + str(skip) if skip else ''}-seed{s_k}"
        tdir = root / name
        tdir.mkdir(parents=True, exist_ok=True)
        mcap = tdir / "run.mcap"
        if mcap.exists():
            mcap.unlink()
        env = _launch(vineyard, field, tdir, wpath, size, (a, last, skip), s_k, limit).env()
        t0 = time.monotonic()
        code = run_compose("rtk.yaml" if rtk else "sim.yaml", env, "vinenav navigate",
                           f"trial {k + 1}/{trials} ({name}): lanes L{a}..L{last}, skip {skip}, seed {s_k}, "
                           f"at most {limit:.0f} s sim")
        wall = time.monotonic() - t0
        if not mcap.is_file():
            print(f"vinenav navigate: trial {name} wrote no recording (launcher exit {code})", file=sys.stderr)
            return code or 1
        summ, track, fm = _measure(mcap, name, spec, (first, count, skip), s_k, rtk, lever, wall)
        results.append(summ)
        (tdir / "result.json").write_text(json.dumps(summ, indent=1))
        if track is not None:
            tracks.append(track)
            plot(fm, [track], tdir / "trajectory.png")
        print(format_trial(summ), flush=True)
        print(f"  recording {mcap}, trajectory {tdir / 'trajectory.png'}", flush=True)
    return _report(root, spec, rtk, results, tracks, fm, as_json)


# ---------------------------------------------------------------------------- the command line


def arguments_navigate(s: argparse.ArgumentParser) -> None:
    s.add_argument("--vineyard", default="crt", help="preset (crt, vg3, rn) or a YAML/JSON spec file")
    s.add_argument("--trials", type=int, default=1, help="trials, seeds --seed, --seed+1, ...")
    s.add_argument("--seed", type=int, default=1, help="the first trial's seed (sensor noise)")
    s.add_argument("--lanes", default="1-4", help="A-B: lanes A to B in driving order (default 1-4)")
    s.add_argument("--skip", type=int, default=0, help="lanes skipped at each switch (1 = every other lane)")
    s.add_argument("-o", "--output", default="runs/navigate", help="folder for the trials' recordings and results")
    s.add_argument("--size", type=cliargs.size, default=(640, 480), help="camera WIDTHxHEIGHT")
    s.add_argument("--max-s", type=float, default=0.0, help="sim-time limit of a trial (default: from the lanes)")
    s.add_argument("--json", action="store_true", help="print the results as one JSON line last")
    s.add_argument("--weights", help="WEIGHTS.pt or MODEL.onnx for perception (default: the packaged weights)")
    s.add_argument("--rtk", action="store_true", help="the RTK reference trial: the RTK waypoint navigator instead of the cameras")
    s.add_argument("--field", metavar="FIELD.geojson", help="the planner drives on this map (a surveyed one) instead of "
                   "the vineyard's; the trial is measured against the vineyard's own")


def run_navigate(args: argparse.Namespace) -> int:
    try:
        first, count = cliargs.lane_range(args.lanes, args.skip)
    except ValueError as e:
        args.parser.error(str(e))
    return navigate(args.vineyard, args.trials, args.seed, first, count, args.skip, args.output, args.size,
                    args.max_s, args.json, args.rtk, args.field, args.weights)
