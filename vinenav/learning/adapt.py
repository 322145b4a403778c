"""``vinenav adapt --vineyard SPEC -o runs/adapt/NAME``: the paper's promise, one RTK drive per
new field, in one command.

1. **collect**: the RTK collection drive down ``--lanes`` (default 1-3) with heading excursions,
   the front and back cameras recorded (``vinenav collect``; ``--robot --field F`` on the robot);
   or ``--recording RUN.mcap --field F``: a drive recorded before (``vinenav collect --robot``, a
   robot session's recording, a ROS bag brought in by ``vinenav import``), its RTK fixes and
   camera frames used as they are;
2. **annotate** each camera's frames from the RTK track and the field map (``vinenav annotate``);
3. **fine-tune** the weights now in use (``--init``, default the packaged ones) on those frames
   for ``--epochs`` (``vinenav train``; resumable: a second run with the same ``-o`` continues
   the training where it stopped and skips the steps already done);
4. **package** the best epoch as ``adapted.pt`` (fp16) with its model card ``adapted.md`` beside
   it: the base weights, the drive, the frames, the training, the validation figures and the wall
   time of each step;
5. **calibrate** the adapted weights on the drive itself (learning/fieldcal.py): the novelty
   statistics over its training frames (``adapted.novelty.npz``) and p_right fitted and its
   floors set on the segments held out of the fine-tune (``adapted.calibration.json``), so that
   the navigator takes its floors from them and never runs them with the constant floor. With
   ``--calibrate K`` instead on K of the random calibration vineyards (``vinenav calibrate``,
   about 80 s a vineyard; the features under ``OUT/calibrate``, resumable): fitted to one field,
   adapted weights often lose the others, and that calibration then refuses every path (it says
   so).

Then ``vinenav navigate --vineyard SPEC --weights OUT/adapted.pt`` (or ``demo``, or
``PERCEPTION_WEIGHTS=OUT/adapted.pt`` for a compose file) drives on it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from vinenav import cliargs
from vinenav.learning.annotate import SplitRule

# the drive's frames held out of the fine-tune, for its validation and its calibration (fieldcal.py):
# every 4th block of 10 s, spread over every lane and excursion (20 s blocks, every 5th, left a drive
# of 3 lanes with 56 front frames held out, most of them in the turns: too few to calibrate on)
HOLD_OUT = SplitRule(rule="segment", val_fraction=0.25, segment_s=10.0)


def adapt(vineyard: str, out: str, lanes: list[str] | None = None, epochs: int = 4, init: str | None = None,
          size: tuple[int, int] = (320, 240), cameras: tuple[str, ...] = ("front", "back"), lr: float = 3e-4,
          robot: bool = False, field: str | None = None, threads: int = 0, calibrate: int = 0, jobs: int = 1,
          recording: str | None = None, say=print) -> int:
    from vinenav.model.infer import weights_path
    from vinenav.model.train import TrainConfig, package_weights, train

    try:
        base = weights_path(init)
    except ValueError as e:
        print(f"vinenav adapt: --init {e}", file=sys.stderr)
        return 2
    if calibrate and not 3 <= calibrate <= 300:
        print("vinenav adapt: --calibrate must be 0 (none) or 3..300 vineyards", file=sys.stderr)
        return 2
    if recording:
        problem = _recording_problem(recording, field, cameras)
        if problem:
            print(f"vinenav adapt: --recording {problem}", file=sys.stderr)
            return 2
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    lanes = lanes or ["L1", "L2", "L3"]
    mcap = Path(recording) if recording else root / "run.mcap"
    field_path = Path(field) if robot or recording else root / "vineyard" / "field.geojson"
    walls: dict[str, float] = {}
    t_all = time.monotonic()
    # 1. the RTK drive, 2. labels from the RTK track
    datasets = {cam: root / f"dataset-{cam}" for cam in cameras}
    code = _drive_and_label(datasets, mcap, field_path, vineyard, lanes, size, robot, field, recording, walls, say)
    if code:
        return code
    # 3. fine-tuning
    t0 = time.monotonic()
    tdir = root / "train"
    cfg = TrainConfig(dataset=",".join(str(d) for d in datasets.values()), out=str(tdir), epochs=epochs, lr=lr,
                      init=str(base), resume=str(tdir / "last.pt") if (tdir / "last.pt").is_file() else None,
                      threads=threads)
    say(f"[3/5] train: {epochs} epochs from {base.name}" + (" (resuming)" if cfg.resume else ""))
    r = train(cfg)
    walls["train"] = time.monotonic() - t0
    # 4. the weights and their card
    info = package_weights(tdir / "best.pt", root / "adapted.pt")
    hist = r["history"]
    where = (f"the drive recorded in {recording} (field map {field})" if recording else
             f"the robot (field map {field})" if robot else f"the simulated vineyard {vineyard}")
    card = _card(where, vineyard, lanes, cameras, size, base, cfg, hist, info, walls, datasets)
    (root / "adapted.md").write_text(card)
    (root / "adapted.json").write_text(json.dumps({"weights": info, "base": str(base), "vineyard": vineyard,
                                                   "lanes": lanes, "history": hist, "wall_s": walls}, indent=1))
    steps = 5
    say(f"[4/{steps}] {info['file']} ({info['bytes'] / 1e6:.1f} MB) and its card {root / 'adapted.md'}")
    if calibrate:
        code = _calibrate(info, root, calibrate, walls, say, jobs)
        if code:
            return code
    else:
        code = _calibrate_on_drive(info, root, datasets, walls, say)
        if code:
            return code
    total = time.monotonic() - t_all
    say(f"done: {total / 60:.1f} min in all")
    if robot or recording:
        say(f"next: on the robot, FIELD={field} PERCEPTION_WEIGHTS={info['file']} vinenav up compose/robot.yaml"
            + (f"; a simulated drive's: vinenav navigate --vineyard SPEC --weights {info['file']}" if recording else ""))
    else:
        say(f"next: vinenav navigate --vineyard {vineyard} --lanes 1-{len(lanes)} --weights {info['file']}")
    return 0


def _drive_and_label(datasets: dict[str, Path], mcap: Path, field_path: Path, vineyard, lanes, size, robot, field,
                     recording, walls: dict[str, float], say=print) -> int:
    """Steps 1 and 2: the RTK drive (driven now, or ``recording``) and each camera's labels from it;
    skipped where every dataset exists."""
    from vinenav.learning.annotate import annotate
    from vinenav.learning.collect import collect

    if all((d / "dataset.json").is_file() for d in datasets.values()):
        say(f"[1/5] collect: done before ({', '.join(str(d) for d in datasets.values())})")
        return 0
    t0 = time.monotonic()
    if recording:
        say(f"[1/5] collect: the drive recorded in {recording} (field map {field})")
    else:
        cams = tuple(datasets)
        say(f"[1/5] collect: the RTK drive of {vineyard}, lanes {','.join(lanes)}, cameras {','.join(cams)}")
        code = collect(str(mcap), vineyard, lanes, size, robot=robot, field=field, cameras=cams)
        if not mcap.is_file():
            print(f"vinenav adapt: the collection wrote no recording (exit {code})", file=sys.stderr)
            return code or 1
        walls["collect"] = time.monotonic() - t0
    t0 = time.monotonic()
    for cam, d in datasets.items():
        say(f"[2/5] annotate: {cam} camera -> {d}")
        if d.exists():
            import shutil

            shutil.rmtree(d)
        annotate(str(mcap), str(field_path), str(d), camera=cam, stride=2, split=HOLD_OUT)
    walls["annotate"] = time.monotonic() - t0
    return 0


def _calibrate_on_drive(info: dict, root: Path, datasets: dict[str, Path], walls: dict[str, float], say=print) -> int:
    """Step 5 (default): the novelty statistics of the adapted weights over the drive's training
    frames, and their confidence calibrated on the drive's own held-out segments (fieldcal.py):
    the adapted weights then run with a floor of their own, never with the constant one."""
    from vinenav.learning import fieldcal
    from vinenav.model import novelty

    t0 = time.monotonic()
    weights = Path(info["file"])
    say(f"[5/5] calibrate on the drive: novelty over its training frames, p_right on its held-out segments "
        f"-> {root / 'calibrate'}")
    nov, npath = novelty.fit_for_datasets(weights, [str(d) for d in datasets.values()], looks="none",
                                          max_frames=None, say=say)
    front = datasets.get("front", next(iter(datasets.values())))  # the navigator's camera, where it was recorded
    try:
        cal, dest, png = fieldcal.calibrate_on_drive(weights, [str(front)], root / "calibrate", say=say)
    except ValueError as e:  # too few paths in the held-out segments to fit both regimes
        npath.unlink(missing_ok=True)
        print(f"vinenav adapt: the calibration on the drive failed ({e}): drive more lanes; {weights} is not "
              f"fit to run", file=sys.stderr)
        return 2
    walls["calibrate"] = time.monotonic() - t0
    v = cal.validation
    col = cal.colour
    levels = (f"floor {cal.floor:.2f}, slow-down below {cal.slow_below:.2f}"
              + ("" if col is None else f"; colour-only frames: floor {col.floor:.2f}, slow-down below {col.slow_below:.2f}"))
    say(f"  calibrated on the drive ({cal.fitted_on['frames']} held-out frames, {cal.fitted_on['paths']} paths): {levels}; "
        f"levels' half: {v['paths']} paths, {v['wrong']} wrong, accepted {v['accepted']}, of them wrong "
        f"{v['wrong_accepted']}; {dest.name}, {npath.name}; reliability diagram {png}")
    note = _refuses_everywhere(weights)
    if note:
        print(f"vinenav adapt: {note}", file=sys.stderr)
    with open(root / "adapted.md", "a") as fh:
        fh.write(f"- **Calibration** (on the drive's own held-out segments, `vinenav/learning/fieldcal.py`; "
                 f"{walls['calibrate'] / 60:.1f} min): {levels}. On the levels' half of the held-out frames "
                 f"{v['paths']} paths in the navigator's views, {v['wrong']} wrong; accepted {v['accepted']}, of "
                 f"them wrong {v['wrong_accepted']}. Novelty statistics over the drive's {nov.frames} training "
                 f"frames: `{npath.name}`. `{dest.name}` beside the weights.{' ' + note if note else ''}\n")
    return 0


def _calibrate(info: dict, root: Path, k: int, walls: dict[str, float], say=print, jobs: int = 1) -> int:
    """Step 5: the confidence of the adapted weights calibrated on ``k`` vineyards none of them
    saw (``vinenav calibrate``), the calibration beside them and a line in their card."""
    from vinenav.learning import calibrate as cal
    from vinenav.model.quality import calibration_path

    t0 = time.monotonic()
    say(f"[5/5] calibrate: {k} calibration vineyards -> {root / 'calibrate'}")
    parser = argparse.ArgumentParser()
    cal.arguments_calibrate(parser)
    code = cal.main(parser.parse_args(["--weights", str(info["file"]), "--vineyards", str(k), "--jobs", str(jobs),
                                       "-o", str(root / "calibrate")]))
    walls["calibrate"] = time.monotonic() - t0
    if code:
        print(f"vinenav adapt: the calibration failed (exit {code}); {info['file']} runs uncalibrated", file=sys.stderr)
        return code
    note = _refuses_everywhere(info["file"])
    if note:
        print(f"vinenav adapt: {note}", file=sys.stderr)
    with open(root / "adapted.md", "a") as fh:
        fh.write(f"- **Calibration**: `vinenav calibrate --weights {info['file']} --vineyards {k} --jobs {jobs} -o "
                 f"{root / 'calibrate'}` (places {','.join(cal.DEFAULT_PLACES)}; {walls['calibrate'] / 60:.1f} min): "
                 f"`{calibration_path(info['file']).name}` beside the weights.{' ' + note if note else ''}\n")
    return 0


def _refuses_everywhere(weights) -> str:
    """What to tell the user when the calibration beside ``weights`` refuses every path (each
    regime's floor at 1): the calibration vineyards are not the field the weights were fitted to,
    and on them the adapted weights lost the lane; with it the navigator refuses every path, on
    the field too. Empty when it accepts some."""
    from vinenav.model.quality import calibration_path, load_for

    c = load_for(weights)
    if c is None or any(r.floor < 1.0 for r in (c, c.colour) if r is not None):
        return ""
    return (f"the calibration refuses every path (floor 1.00): on the calibration vineyards, none of them this field, "
            f"the adapted weights are not right often enough to accept any. With {calibration_path(weights).name} "
            f"beside them the navigator refuses every path, on this field too; without it (move it away, or adapt "
            f"without --calibrate) they run with the navigator's constant floor, for this field only.")


def _recording_problem(recording: str, field: str | None, cameras) -> str:
    """What keeps ``recording`` from being adapted on ('' when nothing): the file, the field map,
    and the RTK fixes and camera frames that annotate labels from."""
    from schemas import RGBD_TOPIC, RTK
    from vinenav.recording.mcapio import recording_keys

    if not field:
        return f"{recording}: give the field map it was driven in (--field FIELD.geojson)"
    if not Path(field).is_file():
        return f"{recording}: the field map {field} does not exist"
    if not Path(recording).is_file():
        return f"{recording}: no such recording"
    try:
        keys, _ = recording_keys(recording)
    except Exception as e:  # noqa: BLE001 - any reader failure is the file's
        return f"{recording}: cannot be read as a recording ({e})"
    missing = [k for k in (RTK.key(), *(RGBD_TOPIC.key(cam=c) for c in cameras)) if k not in keys]
    return f"{recording}: has no {', '.join(missing)} (it holds {', '.join(keys) or 'nothing'})" if missing else ""


def _card(where, vineyard, lanes, cameras, size, base, cfg, hist, info, walls, datasets) -> str:
    import json as _json

    frames = {}
    for cam, d in datasets.items():
        try:
            meta = _json.loads((d / "dataset.json").read_text())
            frames[cam] = meta.get("frames", meta.get("count", "?"))
        except (OSError, ValueError):
            frames[cam] = "?"
    rows = "\n".join(f"| {h['epoch']} | {h['train_loss']:.4f} | {h['val_loss']:.4f} | {h['val_col_err_px']:.2f} | "
                     f"{100 * h['val_found']:.0f} % |" for h in hist)
    wall = ", ".join(f"{k} {v / 60:.1f} min" for k, v in walls.items())
    return f"""# Model card: `{Path(info['file']).name}` (adapted)

The path network fine-tuned on one RTK drive of {where} by `vinenav adapt`.

- **File**: fp16 state dict, {info['bytes'] / 1e6:.1f} MB, `sha256 {info['sha256']}`, {info['parameters'] / 1e6:.1f} M
  parameters, input {info['input'][0]}x{info['input'][1]}; best epoch {info['epoch']}.
- **Base weights**: `{base}`.
- **Data**: lanes {', '.join(lanes)}, cameras {', '.join(cameras)} at {size[0]}x{size[1]}; frames annotated
  (stride 2): {', '.join(f'{c} {n}' for c, n in frames.items())}. Validation frames come from the same drive
  (blocks of it held out): they say the training worked, not how the model does elsewhere.
- **Training**: {cfg.epochs} epochs, lr {cfg.lr:g} (one warm-up epoch, then cosine), batch {cfg.batch}, the
  augmentations of `vinenav/model/data.py`, seed {cfg.seed}.

| epoch | train loss | val loss | column error px | path found (val) |
|---|---|---|---|---|
{rows}

- **Wall time**: {wall}.
- **Use**: `vinenav navigate --vineyard {vineyard} --weights {info['file']}`, `vinenav demo --weights ...`, or
  `PERCEPTION_WEIGHTS={info['file']}` in a compose file.
"""


def main(args) -> int:
    return adapt(args.vineyard, args.output, args.lanes, args.epochs, args.init, args.size, tuple(args.cameras),
                 robot=args.robot, field=args.field, threads=args.threads, calibrate=args.calibrate, jobs=args.jobs,
                 recording=args.recording)


# ---------------------------------------------------------------------------- the command line


def arguments_adapt(s: argparse.ArgumentParser) -> None:
    s.add_argument("-o", "--output", required=True, help="folder for the drive, the datasets, the training and adapted.pt")
    s.add_argument("--vineyard", default="crt", help="preset, random:N or a spec file (simulation)")
    s.add_argument("--lanes", type=cliargs.lanes, default=["L1", "L2", "L3"], help="lanes to drive: 1-3 (default)")
    s.add_argument("--epochs", type=int, default=4)
    s.add_argument("--init", metavar="WEIGHTS", help="the weights to start from (default: the packaged ones)")
    s.add_argument("--size", type=cliargs.size, default=(320, 240), help="camera WIDTHxHEIGHT of the drive (simulation)")
    s.add_argument("--cameras", type=cliargs.cameras, default=["front", "back"], help="cameras to record and train on")
    s.add_argument("--robot", action="store_true", help="on the robot: record from the real drivers")
    s.add_argument("--field", help="FIELD.geojson (required with --robot and --recording)")
    s.add_argument("--recording", metavar="RUN.mcap", help="adapt on an RTK drive recorded before (vinenav collect "
                   "--robot, a robot session, a bag brought in by vinenav import) instead of driving one")
    s.add_argument("--threads", type=int, default=0, help="torch CPU threads (default: torch's)")
    s.add_argument("--calibrate", type=int, default=0, metavar="K", help="calibrate the adapted weights on K "
                   "calibration vineyards (3..300, about 100 s each on one core) instead of on the drive's held-out "
                   "segments (default 0: on the drive)")
    s.add_argument("--jobs", type=int, default=1, metavar="N", help="with --calibrate: vineyards calibrated at once, "
                   "each in a process")


def run_adapt(args: argparse.Namespace) -> int:
    return main(args)
