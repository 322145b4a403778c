"""``vinenav collect``: the one RTK drive per field whose recording ``vinenav annotate`` labels.

In simulation (default) it builds the vineyard, launches ``compose/collect.yaml`` (simulator in
lockstep, RTK waypoint navigation with heading excursions, a recorder) and drives the chosen
lanes; with ``--robot`` it launches ``compose/collect_robot.yaml`` beside the real drivers.
It ends with what was recorded and the command that annotates it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vinenav import cliargs


def summarize_collection(mcap: Path) -> str:
    from schemas import (
        CLOCK,
        NAV_STATE,
        RGBD_TOPIC,
        RTK,
        SIM_EVENT,
        decode,
        peek_header,
    )
    from vinenav.recording.mcapio import Recording, read_messages

    front = RGBD_TOPIC.key(cam="front")
    counts = {front: 0, RTK.key(): 0, CLOCK.key(): 0}
    interventions: list[str] = []
    excursions = 0
    in_excursion = False
    first = last = None
    rec = Recording(mcap)
    for m in read_messages(mcap, rec):
        if m.key in counts:
            counts[m.key] += 1
        if m.key == front:
            stamp = peek_header(m.payload)[0]
            first = stamp if first is None else first
            last = stamp
        elif m.key == NAV_STATE.key():
            now = "excursion" in decode(m.key, m.payload).reason
            excursions += now and not in_excursion
            in_excursion = now
        elif m.key == SIM_EVENT.key():
            ev = decode(m.key, m.payload)
            if ev.kind == "intervention":
                interventions.append(f"t={ev.stamp_ns / 1e9:.1f} s {ev.detail}")
    lines = [f"recording: {mcap} ({mcap.stat().st_size / 1e9:.2f} GB{'' if rec.complete else ', NOT closed cleanly: ' + rec.problem})",
             f"  front frames: {counts[front]}"
             + (f" over {(last - first) / 1e9:.0f} s" if first is not None and last is not None else ""),
             f"  gps/rtk fixes: {counts[RTK.key()]}",
             f"  heading excursions: {excursions}"]
    ticks = counts[CLOCK.key()]
    if ticks:
        lost = ticks - counts[front]
        lines.append(f"  sim ticks: {ticks}; interventions: {len(interventions)}"
                     + (f"; WARNING: {lost} ticks have no front frame in the recording" if lost > 2 else ""))
        lines += [f"    {i}" for i in interventions]
    return "\n".join(lines)


def collect(out: str, vineyard: str = "crt", lanes: list[str] | None = None, size: tuple[int, int] = (640, 480),
            every_m: float = 30.0, amp_deg: float = 30.0, exc_s: float = 10.0, seed: int = 0,
            robot: bool = False, field: str | None = None, cameras: tuple[str, ...] = ("front",)) -> int:
    from schemas import RGBD_TOPIC
    from vinenav.launcher.run import run_compose

    mcap = Path(out)
    if mcap.suffix != ".mcap":
        print(f"vinenav collect: -o {out}: the recording is an .mcap file", file=sys.stderr)
        return 2
    mcap.parent.mkdir(parents=True, exist_ok=True)
    if mcap.exists():
        mcap.unlink()
    lane_arg = ",".join(lanes) if lanes else "all"
    env = {"COLLECT_MCAP": str(mcap), "COLLECT_LANES": lane_arg, "COLLECT_CAMERAS": ",".join(cameras),
           "COLLECT_RECORD_CAMS": " ".join(RGBD_TOPIC.key(cam=c) for c in cameras), "EXCURSION_EVERY_M": f"{every_m:g}",
           "EXCURSION_DEG": f"{amp_deg:g}", "EXCURSION_S": f"{exc_s:g}", "COLLECT_SEED": str(seed)}
    if robot:
        if not field or not Path(field).is_file():
            print(f"vinenav collect --robot: --field FIELD.geojson is required ({field or 'not given'})", file=sys.stderr)
            return 2
        env["COLLECT_FIELD"] = field
        name = "collect_robot.yaml"
        field_path = Path(field)
    else:
        first = lanes[0][1:] if lanes and lanes[0][1:].isdigit() else "1"
        env.update({"COLLECT_DIR": str(mcap.parent), "VINEYARD": vineyard, "COLLECT_SIZE": f"{size[0]}x{size[1]}",
                    "COLLECT_START_LANE": first})
        name = "collect.yaml"
        field_path = mcap.parent / "vineyard" / "field.geojson"  # compose/collect.yaml builds it there
    where = "the robot" if robot else f"vineyard {vineyard}"
    code = run_compose(name, env, "vinenav collect",
                       f"{where}, lanes {lane_arg}, excursions every {every_m:g} m up to {amp_deg:g} deg")
    if not mcap.is_file():
        print(f"vinenav collect: no recording was written ({mcap})", file=sys.stderr)
        return code or 1
    print()
    print(summarize_collection(mcap))
    print(f"\nnext: vinenav annotate {mcap} --field {field_path} -o {mcap.parent / 'dataset'} --preview 8", flush=True)
    return code


def collect_random(out: str, count: int, first_seed: int = 1, lanes: list[str] | None = None,
                   size: tuple[int, int] = (640, 480), every_m: float = 30.0, amp_deg: float = 30.0,
                   exc_s: float = 10.0, seed: int = 0, cameras: tuple[str, ...] = ("front",), ray: str | None = None) -> int:
    """``vinenav collect --random N -o DIR``: the RTK collection drive in N random vineyards
    (seeds ``first_seed`` on, never the ones reserved for evaluation), one recording each."""
    from vinenav.sim.randomize import CALIBRATION_SEEDS, EVAL_SEEDS, TRAIN_SEEDS

    seeds = list(range(first_seed, first_seed + count))
    bad = [s for s in seeds if s not in TRAIN_SEEDS]
    if count < 1 or bad:
        reserved = [s for s in bad if s in EVAL_SEEDS]
        held = [s for s in bad if s in CALIBRATION_SEEDS]
        why = (f"seeds {reserved[0]}.. are reserved for evaluation ({EVAL_SEEDS.start}-{EVAL_SEEDS.stop - 1})"
               if reserved else
               f"seeds {held[0]}.. are reserved for calibration ({CALIBRATION_SEEDS.start}-{CALIBRATION_SEEDS.stop - 1})"
               if held else f"training seeds are {TRAIN_SEEDS.start}-{TRAIN_SEEDS.stop - 1}")
        print(f"vinenav collect --random {count} --random-from {first_seed}: {why}", file=sys.stderr)
        return 2
    root = Path(out)
    if root.suffix == ".mcap":
        print(f"vinenav collect --random: -o {out}: a folder (each vineyard gets random-<seed>/run.mcap)",
              file=sys.stderr)
        return 2
    from vinenav.runtime.cluster import ClusterError, as_completed

    done, codes = [], {}
    base = root.resolve() if ray else root  # a task's paths hold on the node it runs on
    calls = [(str(base / f"random-{s}" / "run.mcap"), f"random:{s}", lanes, size, every_m, amp_deg, exc_s, seed, False,
              None, cameras) for s in seeds]
    try:
        # a drive is a stack of processes (simulator, RTK, recorder): two CPUs a task
        for i, code in as_completed(collect, calls, ray, cpus=2.0, names=[f"random:{s}" for s in seeds]):
            codes[seeds[i]] = code
            if Path(calls[i][0]).is_file():
                done.append(Path(calls[i][0]))
    except ClusterError as e:
        print(f"vinenav collect --random: {e}", file=sys.stderr)
        return 2
    print(f"\n{len(done)}/{count} random vineyards recorded under {root}/; then, for each:")
    print(f"  vinenav annotate {root}/random-S/run.mcap --field {root}/random-S/vineyard/field.geojson "
          f"-o {root}/random-S/dataset")
    print(f"  vinenav train {root}/random-*/dataset -o runs/pathnet-random   # one model on all of them")
    return 0 if len(done) == count and not any(codes.values()) else 1


# ---------------------------------------------------------------------------- the command line


def arguments_collect(s: argparse.ArgumentParser) -> None:
    s.add_argument("-o", "--output", required=True, help="FILE.mcap (in sim, the vineyard is built beside it)")
    s.add_argument("--vineyard", default="crt", help="preset (crt, vg3, rn) or a spec file (simulation)")
    s.add_argument("--lanes", type=cliargs.lanes, default=["L1", "L2", "L3"], help="lanes to drive: 1-3 (default), L2,L4 or all")
    s.add_argument("--size", type=cliargs.size, default=(640, 480), help="camera WIDTHxHEIGHT (simulation)")
    cliargs.excursion_args(s, default_every=30.0)
    s.add_argument("--cameras", type=cliargs.cameras, default=["front"], help="cameras to record (default front; e.g. front,back)")
    s.add_argument("--robot", action="store_true", help="on the robot: record from the real drivers (compose/collect_robot.yaml)")
    s.add_argument("--field", help="FIELD.geojson (required with --robot)")
    s.add_argument("--random", type=int, metavar="N", help="N random vineyards (training seeds from --random-from), "
                   "each recorded to OUT/random-<seed>/run.mcap; -o is then a folder")
    s.add_argument("--random-from", type=int, default=1, metavar="SEED", help="the first random vineyard's seed")
    from vinenav.runtime.cluster import ray_argument

    ray_argument(s, "each random vineyard's drive (--random)")


def run_collect(args: argparse.Namespace) -> int:
    if not 0 <= args.excursion_deg <= 30:
        args.parser.error(f"--excursion-deg must be within 0..30, got {args.excursion_deg:g}")
    if args.random is not None:

        return collect_random(args.output, args.random, args.random_from, args.lanes, args.size,
                              args.excursion_every_m, args.excursion_deg, args.excursion_s, args.seed,
                              tuple(args.cameras), args.ray)
    return collect(args.output, args.vineyard, args.lanes, args.size, args.excursion_every_m, args.excursion_deg,
                   args.excursion_s, args.seed, args.robot, args.field, tuple(args.cameras))
