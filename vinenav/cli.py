"""The ``vinenav`` command."""

from __future__ import annotations

import argparse
import json
import os
import sys

from vinenav import __version__


def process_entry(process: str, name: str, module: str = "main"):
    """A process's entry, by its name (``vinenav.runtime.service.process_entry``), imported
    only when its command runs."""
    from vinenav.runtime.service import process_entry as entry

    return entry(process, name, module)


def _cams(text: str) -> list[str]:
    from schemas import CAMERAS

    cams = [c.strip() for c in text.split(",") if c.strip()]
    bad = [c for c in cams if c not in CAMERAS]
    if bad or not cams:
        raise argparse.ArgumentTypeError(f"unknown camera {', '.join(bad) or text!r}; cameras are {', '.join(CAMERAS)}")
    return cams


def _seeds(text: str) -> list[int]:
    """``1-12`` or ``3,5,9`` -> seeds; ValueError naming the problem."""
    try:
        if "-" in text and "," not in text:
            a, b = (int(v) for v in text.split("-"))
            if b < a:
                raise ValueError
            return list(range(a, b + 1))
        return [int(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"--seeds {text!r}: expected A-B or a comma list of integers") from None


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not WIDTHxHEIGHT") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError("width and height must be > 0")
    return w, h


def _lane_range(text: str | None, skip: int = 0) -> tuple[str | None, int | None]:
    """'A-B' -> (first lane id, how many lanes are driven from A to B every skip+1-th); None: all."""
    if text in (None, "", "all"):
        return None, None
    try:
        a, b = (int(x.strip().lstrip("Ll")) for x in text.split("-", 1)) if "-" in text else (int(text.lstrip("Ll")),) * 2
    except ValueError:
        raise ValueError(f"--lanes {text!r}: expected A-B, e.g. 1-4") from None
    if a < 1 or b < a:
        raise ValueError(f"--lanes {text!r}: expected A-B with 1 <= A <= B")
    if skip < 0:
        raise ValueError(f"--skip {skip}: must be 0 or more")
    return f"L{a}", len(range(a, b + 1, skip + 1))


def _lanes(text: str) -> list[str] | None:
    """'all' -> None; '1-3' -> L1,L2,L3; '2,4' or 'L2,L4' -> L2,L4."""
    if text in ("", "all"):
        return None
    out: list[str] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                a, b = (int(x.strip().lstrip("Ll")) for x in part.split("-", 1))
                if a < 1 or b < a:
                    raise ValueError
                out += [f"L{k}" for k in range(a, b + 1)]
            elif part:
                out.append(f"L{int(part.lstrip('Ll'))}" if part.lstrip("Ll").isdigit() else part)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: lanes are 'all', a range like 1-3, or ids like L1,L3") from None
    return out


def _excursion_args(s: argparse.ArgumentParser, default_every: float) -> None:
    s.add_argument("--excursion-every-m", type=float, default=default_every, metavar="M",
                   help=f"heading excursion every M metres along a lane, 0 = none (default {default_every:g})")
    s.add_argument("--excursion-deg", type=float, default=30.0, help="excursion amplitude, up to 30 deg (default 30)")
    s.add_argument("--excursion-s", type=float, default=10.0, help="length of one excursion (default 10 s)")
    s.add_argument("--seed", type=int, default=0, help="seed of the excursions' amplitudes and sides")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vinenav", description="Camera-only vineyard navigation over Zenoh.")
    p.add_argument("--version", action="version", version=f"vinenav {__version__}")
    z = p.add_argument_group("zenoh (default: peer on loopback, multicast scouting off)")
    z.add_argument("--connect", metavar="ENDPOINTS", help="comma-separated endpoints to connect to, e.g. tcp/10.0.0.2:7447")
    z.add_argument("--listen", metavar="ENDPOINTS", help="comma-separated endpoints to listen on")
    z.add_argument("--zenoh-config", metavar="FILE", help="a full Zenoh JSON5 config file")
    sub = p.add_subparsers(dest="cmd", metavar="COMMAND")

    s = sub.add_parser("demo", help="the main job: a simulated vineyard navigated on cameras alone, evaluated, reported")
    s.add_argument("-o", "--output", default="runs/demo", help="folder for the vineyard, recording, plot and report")
    s.add_argument("--vineyard", default="crt", help="preset (crt, vg3, rn) or a spec file")
    s.add_argument("--lanes", default=None, help="A-B: the lanes to navigate, in order, or all (default: 1-5, the "
                   "paper's trial of five lanes and four switches)")
    s.add_argument("--size", type=_size, default=(320, 240), help="camera WIDTHxHEIGHT (default 320x240)")
    s.add_argument("--seed", type=int, default=1, help="sensor noise seed")
    s.add_argument("--weights", help="WEIGHTS.pt or MODEL.onnx for perception (default: the packaged weights)")

    s = sub.add_parser("collect", help="drive lanes with RTK waypoint navigation and heading excursions, recording for annotation")
    s.add_argument("-o", "--output", required=True, help="FILE.mcap (in sim, the vineyard is built beside it)")
    s.add_argument("--vineyard", default="crt", help="preset (crt, vg3, rn) or a spec file (simulation)")
    s.add_argument("--lanes", type=_lanes, default=["L1", "L2", "L3"], help="lanes to drive: 1-3 (default), L2,L4 or all")
    s.add_argument("--size", type=_size, default=(640, 480), help="camera WIDTHxHEIGHT (simulation)")
    _excursion_args(s, default_every=30.0)
    s.add_argument("--cameras", type=_cams, default=["front"], help="cameras to record (default front; e.g. front,back)")
    s.add_argument("--robot", action="store_true", help="on the robot: record from the real drivers (compose/collect_robot.yaml)")
    s.add_argument("--field", help="FIELD.geojson (required with --robot)")
    s.add_argument("--random", type=int, metavar="N", help="N random vineyards (training seeds from --random-from), "
                   "each recorded to OUT/random-<seed>/run.mcap; -o is then a folder")
    s.add_argument("--random-from", type=int, default=1, metavar="SEED", help="the first random vineyard's seed")

    s = sub.add_parser("annotate", help="label every front frame of an RTK drive with its lane (heatmap dataset)")
    s.add_argument("recording", help="RUN.mcap from vinenav collect")
    s.add_argument("--field", required=True, help="FIELD.geojson of the vineyard")
    s.add_argument("-o", "--output", required=True, help="DATASET folder (new or empty)")
    s.add_argument("--preview", type=int, default=0, metavar="N", help="write N overlay PNGs to DATASET/preview/")
    s.add_argument("--stride", type=int, default=2,
                   help="keep every Nth frame (default 2: 7.5 frames/s, consecutive frames at 15 Hz are near copies)")
    s.add_argument("--split", choices=["segment", "lane"], default="segment",
                   help="train/val split by time segment (default) or by lane")
    s.add_argument("--val-fraction", type=float, default=0.2, help="segment split: share of validation blocks")
    s.add_argument("--segment-s", type=float, default=20.0, help="segment split: block length in seconds")
    s.add_argument("--val-lanes", default="", help="lane split: validation lane ids, e.g. L3")
    s.add_argument("--time-offset-ms", type=float, default=0.0, help="camera clock minus GNSS clock")
    s.add_argument("--sigma-px", type=float, default=15.0, help="label Gaussian sigma at 640 px width (default 15)")
    s.add_argument("--label-scale", type=float, default=0.5,
                   help="label resolution relative to the image (default 0.5: the network's heatmap)")
    s.add_argument("--camera", default="front", choices=["front", "back", "left", "right"])
    s.add_argument("--robot", help="robot description YAML (default: the packaged Husky)")

    s = sub.add_parser("label-quality", help="auto labels vs the simulator's true lane centre line, and their sensitivity to the camera mount")
    s.add_argument("recording", help="RUN.mcap of a simulated collection (needs sim/truth)")
    s.add_argument("--vineyard", required=True, help="the vineyard's folder (spec.yaml, field.geojson) from the collection")
    s.add_argument("--stride", type=int, default=5, help="check every Nth frame (default 5)")
    s.add_argument("--json", action="store_true")

    s = sub.add_parser("dataset", help="annotated datasets")
    dsub = s.add_subparsers(dest="dataset_cmd", metavar="DATASETCOMMAND", required=True)
    t = dsub.add_parser("info", help="frames, splits, lanes, sizes and what was skipped")
    t.add_argument("dataset", help="DATASET folder")
    t.add_argument("--json", action="store_true")

    s = sub.add_parser("train", help="train the path network on an annotated dataset")
    s.add_argument("dataset", nargs="+", help="DATASET folder(s) from vinenav annotate (several train as one)")
    s.add_argument("-o", "--output", required=True, help="runs/NAME: weights, metrics, loss curve")
    s.add_argument("--recipe", choices=["scratch", "paper"], default="scratch",
                   help="scratch (default): lr 1e-3 cosine, wd 1e-4, batch 32; paper: Adam lr 1e-5, wd 0.004, batch 64")
    s.add_argument("--epochs", type=int, default=12)
    s.add_argument("--lr", type=float, help="learning rate (default: the recipe's)")
    s.add_argument("--weight-decay", type=float, help="Adam weight decay (default: the recipe's)")
    s.add_argument("--batch", type=int, help="batch size (default: the recipe's)")
    s.add_argument("--input", type=_size, default=(160, 120), help="network input WIDTHxHEIGHT (default 160x120; the paper 640x480)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--init", metavar="WEIGHTS", help="start from these weights (fine-tuning on a new collection)")
    s.add_argument("--resume", metavar="LAST.pt", help="continue a run from its last.pt")
    s.add_argument("--threads", type=int, default=0, help="torch CPU threads (default: torch's)")
    s.add_argument("--max-train-frames", type=int, help="use at most this many training frames of each dataset (evenly spread)")

    s = sub.add_parser("adapt", help="one RTK drive of a new field -> weights fine-tuned for it, with their card")
    s.add_argument("-o", "--output", required=True, help="folder for the drive, the datasets, the training and adapted.pt")
    s.add_argument("--vineyard", default="crt", help="preset, random:N or a spec file (simulation)")
    s.add_argument("--lanes", type=_lanes, default=["L1", "L2", "L3"], help="lanes to drive: 1-3 (default)")
    s.add_argument("--epochs", type=int, default=4)
    s.add_argument("--init", metavar="WEIGHTS", help="the weights to start from (default: the packaged ones)")
    s.add_argument("--size", type=_size, default=(320, 240), help="camera WIDTHxHEIGHT of the drive (simulation)")
    s.add_argument("--cameras", type=_cams, default=["front", "back"], help="cameras to record and train on")
    s.add_argument("--robot", action="store_true", help="on the robot: record from the real drivers")
    s.add_argument("--field", help="FIELD.geojson (required with --robot)")
    s.add_argument("--threads", type=int, default=0, help="torch CPU threads (default: torch's)")

    s = sub.add_parser("package-weights", help="a training run's weights as shipped: fp16, with size and sha256 for the model card")
    s.add_argument("weights", help="BEST.pt from vinenav train")
    s.add_argument("-o", "--output", required=True, help="OUT.pt")

    s = sub.add_parser("export-onnx", help="the path network's weights as an ONNX file (fixed input size)")
    s.add_argument("weights", help="WEIGHTS.pt from vinenav train")
    s.add_argument("-o", "--output", required=True, help="MODEL.onnx")
    s.add_argument("--input", type=_size, help="network input WIDTHxHEIGHT (default: the one it was trained at)")

    s = sub.add_parser("perception", help="perception service: the path network on the active cameras -> path/<cam>")
    s.add_argument("--weights", help="WEIGHTS.pt or MODEL.onnx (default: the packaged crt weights)")
    s.add_argument("--backend", choices=["onnx", "torch"], default="onnx")
    s.add_argument("--cameras", type=_cams, default=["front"], help="active cameras until nav/state says otherwise")
    s.add_argument("--threads", type=int, default=0, help="inference threads (default: the backend's)")
    s.add_argument("--stale-s", type=float, default=0.3, help="frames older than this give invalid paths")
    s.add_argument("--robot", help="robot description YAML (default: the packaged Husky)")
    s.add_argument("--max-hz", type=float, help="answer at most this many frames a second per camera (fault tests)")

    s = sub.add_parser("evaluate-images", help="the path network on hand-marked frames of other cameras (real vineyards)")
    s.add_argument("frames", help="DIR with frames.json (or the frames.json itself)")
    s.add_argument("--weights", help="WEIGHTS.pt or MODEL.onnx (default: the packaged weights)")
    s.add_argument("--backend", choices=["onnx", "torch"], default="onnx")
    s.add_argument("--floor", type=float, help="acceptance floor (default: the navigator's: the calibration's)")
    s.add_argument("--calibration", help="a calibration file for the weights (default: the one beside them)")
    s.add_argument("--level", action="store_true", help="also turn each frame to the packaged camera's pitch")
    s.add_argument("-o", "--output", default="runs/evaluate-images", help="folder for overlays.png and scores.json")
    s.add_argument("--json", action="store_true", help="the summary as one JSON line last")

    s = sub.add_parser("calibrate", help="fit the calibrated path confidence, its acceptance floor and slow-down on "
                       "held-out simulated vineyards (calibration seeds 800000 on)")
    s.add_argument("--weights", help="WEIGHTS.pt or MODEL.onnx (default: the packaged weights)")
    s.add_argument("--backend", choices=["onnx", "torch"], default="onnx")
    s.add_argument("--vineyards", type=int, default=12, metavar="K", help="how many (seeds 800000, 800001, ...; "
                   "two thirds fit, one third held out)")
    s.add_argument("--out", help="the calibration file (default: WEIGHTS.calibration.json beside the weights)")
    s.add_argument("-o", "--output", default="runs/calibrate", help="folder for the per-vineyard features and reliability.png")
    s.add_argument("--json", action="store_true", help="the summary as one JSON line last")

    s = sub.add_parser("evaluate-detection", help="the paper's Table 1 in sim: detected vs true heading in a 360 deg turn")
    s.add_argument("--vineyard", default="crt", help="preset(s) or spec file(s), comma-separated (default crt)")
    s.add_argument("--weights", help="WEIGHTS.pt or MODEL.onnx (default: the packaged crt weights)")
    s.add_argument("--backend", choices=["onnx", "torch"], default="onnx")
    s.add_argument("--rate", type=float, default=0.15, help="turn rate, rad/s (default 0.15)")
    s.add_argument("--worst", type=int, default=0, metavar="N", help="write overlays of the N worst frames to -o")
    s.add_argument("-o", "--output", help="folder for the worst-case overlays")
    s.add_argument("--json", action="store_true", help="also print the results as JSON (last line)")
    s.add_argument("--zero-depth", action="store_true", help="give the network depth all zeros (depth lost outdoors)")

    s = sub.add_parser("planner", help="planner service: lane state machine + BEV controller on path/<cam> -> cmd_vel, nav/state")
    s.add_argument("--offset", type=float, default=0.0, help="lateral setpoint, m left of the lane centre")
    s.add_argument("--v-max", type=float, default=0.8, help="top speed, m/s")
    s.add_argument("--field", help="FIELD.geojson: drive the lane sequence with the lane state machine "
                   "(without: track the lane ahead with the front camera)")
    s.add_argument("--lanes", default="all", help="with --field: A-B, lanes A to B in driving order (default all)")
    s.add_argument("--skip", type=int, default=0, help="with --field: lanes skipped at each switch")
    s.add_argument("--exit-when-done", action="store_true", help="with --field: exit after the last lane")
    s.add_argument("--require", default="", help="services the robot drives on (e.g. perception,camera): "
                   "if one dies the base is stopped at once until it is back")
    s.add_argument("--state-file", help="with --field: keep where the sequence stands here; a restarted planner "
                   "carries on from it")

    s = sub.add_parser("track-lane", help="one lane tracked end to end in sim by the BEV controller; deviation figures")
    s.add_argument("--vineyard", default="crt", help="preset(s) or spec file(s), comma-separated (default crt)")
    s.add_argument("--reference", default="perception", help="truth, perception or truth,perception")
    s.add_argument("--weights", help="WEIGHTS.pt or MODEL.onnx (default: the packaged crt weights)")
    s.add_argument("--backend", choices=["onnx", "torch"], default="onnx")
    s.add_argument("--offset", type=float, default=0.0, help="lateral setpoint, m left of the lane centre")
    s.add_argument("--camera", choices=["front", "back", "front+back"], default="front",
                   help="the camera perception tracks with; front+back: the front until 12 m before the lane's end, "
                        "then the back (the paper's state 1)")
    s.add_argument("--front-support", type=float, default=None, metavar="M",
                   help="front+back: the front camera's paths fused too over the back camera's first M metres "
                        "while it sees the lane (default: the planner's, 0: the back camera alone, as in the paper)")
    s.add_argument("--fuse", choices=["on", "off", "both"], default="on",
                   help="Kalman filter of the line with odometry (on), raw paths (off), or both side by side")
    s.add_argument("--plot", help="PNG of the lateral deviation along the lane")
    s.add_argument("--json", action="store_true")

    s = sub.add_parser("up", help="launch the services of a compose file as local processes")
    s.add_argument("compose", help="compose/FILE.yaml")
    s.add_argument("--abort-on-exit", action="store_true", help="stop everything when one service exits for good")

    s = sub.add_parser("status", help="list the live services (liveliness tokens health/<service>)")
    s.add_argument("--timeout", type=float, default=1.0, help="seconds to wait for answers")
    s.add_argument("--json", action="store_true")

    s = sub.add_parser("record", help="record topics to an MCAP file")
    s.add_argument("-o", "--output", required=True, help="FILE.mcap")
    s.add_argument("keyexprs", nargs="*", help="key expressions (default: every recorded topic)")
    s.add_argument("--compression", choices=["lz4", "zstd", "none"], default="lz4")
    s.add_argument("--duration", type=float, help="stop after this many seconds")
    s.add_argument("--every", action="append", metavar="KEYEXPR=SECONDS",
                   help="keep one message per key and period of the keys matched (e.g. cams/*/rgbd=2); repeatable")

    s = sub.add_parser("replay", help="publish a recording back with its original timing")
    s.add_argument("file", help="FILE.mcap")
    s.add_argument("--speed", type=float, default=1.0, help="time scale; 0 = as fast as the transport allows")
    s.add_argument("--loop", action="store_true")
    s.add_argument("--only", action="append", default=[], metavar="KEYEXPR")
    s.add_argument("--skip", action="append", default=[], metavar="KEYEXPR")

    s = sub.add_parser("info", help="topics, counts, rates and duration of a recording")
    s.add_argument("file", help="FILE.mcap")
    s.add_argument("--json", action="store_true")

    s = sub.add_parser("listen", help="print the rate (and with --echo, the content) of live topics")
    s.add_argument("keyexpr", help="a registry key or key expression, e.g. cams/*/rgbd")
    s.add_argument("--echo", action="store_true", help="print each message (images summarized)")
    s.add_argument("--count", type=int, help="exit after this many messages")
    s.add_argument("--duration", type=float, help="exit after this many seconds")

    s = sub.add_parser("camera", help="camera source service: Intel RealSense D435s, their .bag recordings, or a test pattern")
    s.add_argument("--source", choices=["testpattern", "realsense"], default="testpattern")
    s.add_argument("--serials", help="realsense: CAMERA=SERIAL,... e.g. front=123622270001,back=123622270002")
    s.add_argument("--bag", help="realsense: play recordings instead, CAMERA=FILE.bag,...")
    s.add_argument("--cams", type=_cams, default=["front", "back", "left", "right"])
    s.add_argument("--rate", type=float, default=15.0, help="Hz")
    s.add_argument("--size", type=_size, default=(640, 480), help="WIDTHxHEIGHT")

    s = sub.add_parser("bench", help="benchmarks; each prints one JSON line last")
    s.add_argument("name", choices=["bus", "sim", "annotate", "perception", "bev"])
    s.add_argument("--weights", help="perception: WEIGHTS.pt (default: the packaged crt weights)")
    s.add_argument("--frames", type=int, default=300, help="frames per path in the latency phase (bus, perception)")
    s.add_argument("--rate", type=float, default=30.0, help="Hz per path in the latency phase")
    s.add_argument("--seconds", type=float, default=3.0, help="length of the throughput phase")
    s.add_argument("--no-options", action="store_true", help="sim: leave out the cost of each option of the look")

    s = sub.add_parser("benchmark", help="benchmarks of the whole system: generalization to vineyards never seen")
    bsub = s.add_subparsers(dest="benchmark_cmd", metavar="BENCHMARK", required=True)
    t = bsub.add_parser("generalization", help="Table 1 and a three-lane trial on random vineyards from the "
                        "evaluation seeds")
    t.add_argument("--vineyards", type=int, default=10, metavar="K", help="how many (seeds 900000, 900001, ...)")
    t.add_argument("--weights", help="WEIGHTS.pt or MODEL.onnx for Table 1 and the trials (default: the packaged weights)")
    t.add_argument("--backend", choices=["onnx", "torch"], default="onnx")
    t.add_argument("--size", type=_size, default=(320, 240), help="camera WIDTHxHEIGHT of the trials")
    t.add_argument("--no-navigate", action="store_true", help="Table 1 only")
    t.add_argument("-o", "--output", default="runs/benchmark", help="folder for the results and the trials")
    t.add_argument("--json", action="store_true", help="the summary as one JSON line last")
    t.add_argument("--resume", action="store_true", help="keep the vineyards already measured under -o, run the rest")

    s = sub.add_parser("field", help="field maps made on site: survey a drive, from points, show, check")
    fsub = s.add_subparsers(dest="field_cmd", metavar="FIELDCOMMAND", required=True)
    t = fsub.add_parser("survey", help="a field map from an RTK recording of a drive or walk down every lane")
    t.add_argument("runs", nargs="+", metavar="RUN.mcap")
    t.add_argument("-o", "--output", required=True, help="field.geojson")
    t.add_argument("--robot", help="robot description YAML, for the INS lever arm (default: the packaged Husky)")
    t.add_argument("--no-lever", action="store_true", help="the fixes are of the point surveyed (a receiver on a pole)")
    t.add_argument("--overrun", type=float, default=1.5, metavar="M", help="taken off each end of a lane's passes")
    t.add_argument("--min-pass", type=float, default=20.0, metavar="M", help="shortest pass that counts as a lane")
    t.add_argument("--truth", metavar="FIELD.geojson", help="a known map to measure the survey against")
    t = fsub.add_parser("from-points", help="a field map from surveyed vine-line points (CSV line,lat,lon or GeoJSON)")
    t.add_argument("points", metavar="POINTS.csv|geojson")
    t.add_argument("-o", "--output", required=True, help="field.geojson")
    t = fsub.add_parser("show", help="the map with lane names and recorded trajectories over it, as a PNG")
    t.add_argument("field", metavar="FIELD.geojson")
    t.add_argument("runs", nargs="*", metavar="RUN.mcap")
    t.add_argument("-o", "--output", required=True, help="map.png")
    t.add_argument("--robot", help="robot description YAML, for the INS lever arm")
    t.add_argument("--no-lever", action="store_true", help="draw the fixes as reported")
    t = fsub.add_parser("check", help="validate a field map: widths, parallelism, overlaps")
    t.add_argument("field", metavar="FIELD.geojson")

    s = sub.add_parser("sim", help="the simulated vineyard")
    simsub = s.add_subparsers(dest="sim_cmd", metavar="SIMCOMMAND", required=True)
    t = simsub.add_parser("make-vineyard", help="build a vineyard world and its field map from a spec")
    t.add_argument("spec", help="preset (crt, vg3, rn) or a YAML/JSON spec file")
    t.add_argument("-o", "--output", required=True, help="folder for world.xml, field.geojson, spec.yaml")
    t = simsub.add_parser("run", help="run the simulated vineyard as a service (cameras, GNSS, base)")
    t.add_argument("--vineyard", default="crt", help="preset (crt, vg3, rn) or a YAML/JSON spec file")
    t.add_argument("--mode", choices=["realtime", "lockstep"], default="realtime")
    t.add_argument("--size", type=_size, default=(640, 480), help="camera WIDTHxHEIGHT")
    t.add_argument("--duration", type=float, help="stop after this much sim time, seconds")
    t.add_argument("--start-lane", type=int, default=1, help="lane (1-based) the robot starts in")
    t.add_argument("--start-x", type=float, default=1.0, metavar="M", help="metres along that lane from its start")
    t.add_argument("--always-render", type=_cams, default=[], help="cameras to render even if nobody listens")
    t.add_argument("--seed", type=int, help="sensor noise seed (default: the vineyard's)")
    t.add_argument("--fault", action="append", metavar="KIND@START:SECONDS",
                   help="inject a fault: frames-stop, depth-zero, dgps-loss or gnss-jump, from START (sim seconds, "
                   "or end-M: M metres before a lane end) for SECONDS")
    t = simsub.add_parser("random-vineyard", help="a vineyard drawn at random from wide distributions, built")
    t.add_argument("--seed", type=int, required=True, help="which one (900000-900999 are reserved for evaluation)")
    t.add_argument("-o", "--output", required=True, help="folder for world.xml, field.geojson, spec.yaml")
    t = simsub.add_parser("random-grid", help="the front camera of several random vineyards, tiled, as a PNG")
    t.add_argument("--seeds", default="1-12", help="A-B or a comma list")
    t.add_argument("-o", "--output", required=True, help="grid.png")
    t = simsub.add_parser("survey-drive", help="a teleoperated RTK drive down every lane, recorded (no cameras)")
    t.add_argument("spec", help="preset (crt, vg3, rn) or a YAML/JSON spec file")
    t.add_argument("-o", "--output", required=True, help="run.mcap (field-truth.geojson is written beside it)")
    t.add_argument("--seed", type=int, default=0, help="the driver's weave and overrun")
    t.add_argument("--wobble", type=float, default=0.15, metavar="M", help="the driver's sway about the lane centre")
    t = simsub.add_parser("snapshot", help="the four cameras' RGB and depth side by side, as a PNG")
    t.add_argument("spec", help="preset (crt, vg3, rn) or a YAML/JSON spec file")
    t.add_argument("-o", "--output", required=True, help="snap.png")
    t.add_argument("--pose", help="east,north,yaw_deg in ENU (default: 3 m into the first lane)")
    t.add_argument("--size", type=_size, default=(640, 480), help="WIDTHxHEIGHT")

    s = sub.add_parser("navigate", help="complete autonomous trials through a simulated vineyard, recorded")
    s.add_argument("--vineyard", default="crt", help="preset (crt, vg3, rn) or a YAML/JSON spec file")
    s.add_argument("--trials", type=int, default=1, help="trials, seeds --seed, --seed+1, ...")
    s.add_argument("--seed", type=int, default=1, help="the first trial's seed (sensor noise)")
    s.add_argument("--lanes", default="1-4", help="A-B: lanes A to B in driving order (default 1-4)")
    s.add_argument("--skip", type=int, default=0, help="lanes skipped at each switch (1 = every other lane)")
    s.add_argument("-o", "--output", default="runs/navigate", help="folder for the trials' recordings and results")
    s.add_argument("--size", type=_size, default=(640, 480), help="camera WIDTHxHEIGHT")
    s.add_argument("--max-s", type=float, default=0.0, help="sim-time limit of a trial (default: from the lanes)")
    s.add_argument("--json", action="store_true", help="print the results as one JSON line last")
    s.add_argument("--weights", help="WEIGHTS.pt or MODEL.onnx for perception (default: the packaged weights)")
    s.add_argument("--rtk", action="store_true", help="the RTK reference trial: the RTK waypoint navigator instead of the cameras")
    s.add_argument("--field", metavar="FIELD.geojson", help="the planner drives on this map (a surveyed one) instead of "
                   "the vineyard's; the trial is measured against the vineyard's own")

    s = sub.add_parser("evaluate", help="trajectory analysis of recordings (gps/rtk, field map, interventions) in the paper's Table 2 layout")
    s.add_argument("recordings", nargs="+", metavar="RUN.mcap", help="trial recordings; LABEL=RUN.mcap names a row")
    s.add_argument("--field", help="FIELD.geojson (default: vineyard/field.geojson beside each recording)")
    s.add_argument("--reference", metavar="RTK.mcap", help="the RTK reference trial, a row of its own (RTK-GPS)")
    s.add_argument("--json", metavar="OUT.json", help="write the evaluation as JSON")
    s.add_argument("--plot", metavar="OUT.png", help="trajectories, maximum deviations and interventions")
    s.add_argument("--radius", type=float, default=12.0, help="lane-end circles (m) that split exiting/entering (default 12)")
    s.add_argument("--title", default="", help="a line printed above the table")
    s.add_argument("--robot", help="robot description YAML, for the INS lever arm (default: the packaged Husky)")
    s.add_argument("--at-ins", action="store_true", help="measure the gps/rtk point as reported, not base_link")

    s = sub.add_parser("report", help="one HTML page: the evaluation tables, the trajectory plot, camera frames with the path drawn in")
    s.add_argument("recordings", nargs="+", metavar="RUN.mcap", help="trial recordings; LABEL=RUN.mcap names a row")
    s.add_argument("-o", "--output", default="report.html", help="REPORT.html (the plot and JSON are written beside it)")
    s.add_argument("--field", help="FIELD.geojson (default: vineyard/field.geojson beside each recording)")
    s.add_argument("--reference", metavar="RTK.mcap", help="the RTK reference trial, a row of its own")
    s.add_argument("--frames", type=int, default=6, help="camera frames shown, spread over the first recording")
    s.add_argument("--title", default="vinenav trial report")

    s = sub.add_parser("export", help="rewrite a recording in Foxglove's schemas (cameras, map, poses, the detected path)")
    s.add_argument("recording", metavar="RUN.mcap")
    s.add_argument("--foxglove", action="store_true", help="Foxglove schemas (the one format)")
    s.add_argument("-o", "--output", required=True, metavar="VIEW.mcap")
    s.add_argument("--field", help="FIELD.geojson for the map and the ENU frame (default: beside the recording)")
    s.add_argument("--robot", help="robot description YAML (camera mounts, INS lever arm)")
    s.add_argument("--jpeg", action="store_true", help="colour images as JPEG (CompressedImage)")

    s = sub.add_parser("process-replay", help="a recorded segment through perception and planner in lockstep, vs the committed references")
    s.add_argument("--update", action="store_true", help="accept the outputs as the new references")
    s.add_argument("--record", action="store_true", help="record the segment from the simulator again first")
    s.add_argument("--segment-dir", help="folder of the generated segment (default: ~/.cache/vinenav/replay)")

    s = sub.add_parser("gnss", help="GNSS service: NovAtel SPAN (OEM7 ASCII) -> gps/rtk, Swift Duro (NMEA) -> gps/dgps")
    s.add_argument("--rtk", metavar="SOURCE", help="the NovAtel: /dev/ttyUSB0[@BAUD], serial:DEV@BAUD or tcp:HOST:PORT")
    s.add_argument("--dgps", metavar="SOURCE", help="the Duro: /dev/ttyUSB1[@BAUD], serial:DEV@BAUD or tcp:HOST:PORT")
    s.add_argument("--check", nargs="+", metavar="LOG", help="decode receiver log files offline and count every line by outcome")
    s.add_argument("--json", action="store_true", help="with --check: one JSON line with every file's counts")

    s = sub.add_parser("base-driver", help="Husky A200 base driver: cmd_vel -> the MCU's serial protocol; odom, base/status")
    s.add_argument("--port", required=True, help="serial device of the MCU, e.g. /dev/husky (udev) or /dev/ttyUSB0")
    s.add_argument("--baud", type=int, default=115200)
    s.add_argument("--robot", help="robot description YAML (track, wheel radius, limits; default: the packaged Husky)")

    s = sub.add_parser("husky-emulator", help="a Husky MCU on a pseudo-terminal, for the base driver without a robot")
    s.add_argument("--link", required=True, help="path of the symlink to the pty, e.g. /tmp/husky")
    s.add_argument("--corrupt-every", type=int, default=0, help="garble every N-th frame sent")
    s.add_argument("--drop-ack-every", type=int, default=0, help="leave out every N-th acknowledgement")

    s = sub.add_parser("faults", help="the fault suite in sim, real time: kills, camera stall, GNSS loss and jump, zero depth, starved perception")
    s.add_argument("-o", "--output", default="runs/faults", help="folder for the results and each fault's recording")
    s.add_argument("--only", action="append", help="run the faults whose name contains this (repeatable)")
    s.add_argument("--seconds", type=float, default=45.0, help="sim seconds per fault (the fault strikes at 15 s)")

    s = sub.add_parser("soak", help="four cameras, perception, planner and recorder in the real-time sim for minutes: RSS, control gaps, drops")
    s.add_argument("--minutes", type=float, default=10.0)
    s.add_argument("-o", "--output", default="runs/soak")
    s.add_argument("--size", default="320x240", help="camera WIDTHxHEIGHT")
    s.add_argument("--keep", action="store_true", help="keep the recording (gigabytes)")

    s = sub.add_parser("certs", help="a CA and certificates (robot, planner, basestation) and the Zenoh profiles for mutual TLS")
    s.add_argument("-o", "--output", required=True, help="folder for the CA, certificates and profiles")
    s.add_argument("--robot-host", action="append", default=[], help="the robot's address as the base station reaches it (repeatable)")
    s.add_argument("--tls-port", type=int, default=7448)
    s.add_argument("--overwrite", action="store_true", help="make a new CA even if the folder has one")

    s = sub.add_parser("gateway", help="the robot's Zenoh gateway: local hub + mutual TLS for the network, with access control")
    s.add_argument("--profile", required=True, help="robot.json5 from vinenav certs")

    s = sub.add_parser("rtk-nav", help="RTK waypoint navigation along the surveyed lanes (planner service)")
    s.add_argument("--field", required=True, help="FIELD.geojson")
    s.add_argument("--lanes", help="comma-separated lane ids in driving order, or 'all' (default: all, in order)")
    s.add_argument("--exit-when-done", action="store_true", help="exit after the last lane (in simulation too)")
    s.add_argument("--cameras", default="front", help="cameras to keep active in nav/state, comma-separated, or 'none'")
    _excursion_args(s, default_every=0.0)
    s.add_argument("--robot", help="robot description YAML (default: the packaged Husky)")

    s = sub.add_parser("topics", help="the topic registry")
    s.add_argument("--json", action="store_true")
    return p


def _apply_zenoh_args(args: argparse.Namespace) -> None:
    if args.connect:
        os.environ["VINENAV_ZENOH_CONNECT"] = args.connect
    if args.listen:
        os.environ["VINENAV_ZENOH_LISTEN"] = args.listen
    if args.zenoh_config:
        os.environ["VINENAV_ZENOH_CONFIG"] = args.zenoh_config


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.cmd is None:
        parser.print_help()
        return 0
    _apply_zenoh_args(args)

    if args.cmd == "demo":
        from vinenav.experiments.demo import demo

        return demo(args.output, args.vineyard, args.lanes, args.size, args.seed, args.weights)
    if args.cmd == "collect":
        from vinenav.learning.collect import collect

        if not 0 <= args.excursion_deg <= 30:
            parser.error(f"--excursion-deg must be within 0..30, got {args.excursion_deg:g}")
        if args.random is not None:
            from vinenav.learning.collect import collect_random

            return collect_random(args.output, args.random, args.random_from, args.lanes, args.size,
                                  args.excursion_every_m, args.excursion_deg, args.excursion_s, args.seed,
                                  tuple(args.cameras))
        return collect(args.output, args.vineyard, args.lanes, args.size, args.excursion_every_m, args.excursion_deg,
                       args.excursion_s, args.seed, args.robot, args.field, tuple(args.cameras))
    if args.cmd == "annotate":
        from vinenav.learning.annotate import run_annotate

        return run_annotate(args)
    if args.cmd == "label-quality":
        from vinenav.learning.labelcheck import main as label_quality

        return label_quality(args.recording, args.vineyard, args.stride, args.json)
    if args.cmd == "dataset":
        from vinenav.learning.dataset import info

        return info(args.dataset, args.json)
    if args.cmd == "train":
        from vinenav.model.train import main as train

        return train(args)
    if args.cmd == "adapt":
        from vinenav.learning.adapt import main as adapt

        return adapt(args)
    if args.cmd == "package-weights":
        from vinenav.model.train import package_weights

        try:
            info = package_weights(args.weights, args.output)
        except (ValueError, FileNotFoundError, OSError) as e:
            print(f"vinenav package-weights: {e}", file=sys.stderr)
            return 2
        print(f"{info['file']}: {info['bytes'] / 1e6:.1f} MB, sha256 {info['sha256']}, {info['parameters'] / 1e6:.1f} M "
              f"parameters, input {info['input']}, epoch {info['epoch']}")
        return 0
    if args.cmd == "export-onnx":
        from vinenav.model.infer import export_onnx

        try:
            out = export_onnx(args.weights, args.output, args.input)
        except (ValueError, FileNotFoundError) as e:
            print(f"vinenav export-onnx: {e}", file=sys.stderr)
            return 2
        print(f"wrote {out} ({os.path.getsize(out) / 1e6:.1f} MB)")
        return 0
    if args.cmd == "perception":
        perception = process_entry("perception", "main")

        return perception(args.weights, args.backend, tuple(args.cameras), args.threads, args.stale_s, args.robot,
                          args.max_hz)
    if args.cmd == "calibrate":
        from vinenav.learning.calibrate import main as calibrate

        return calibrate(args)
    if args.cmd == "evaluate-images":
        from vinenav.experiments.evaluate_images import main as evaluate_images

        return evaluate_images(args)
    if args.cmd == "evaluate-detection":
        from vinenav.model.evaluate import main as evaluate

        if args.worst and not args.output:
            parser.error("--worst needs -o FOLDER")
        return evaluate([v.strip() for v in args.vineyard.split(",") if v.strip()], args.weights, args.backend,
                        args.json, args.worst, args.output, args.rate, args.zero_depth)
    if args.cmd == "planner":
        planner = process_entry("planner", "main")
        main_navigate = process_entry("planner", "main_navigate")

        if args.field:
            try:
                first, count = _lane_range(args.lanes, args.skip)
            except ValueError as e:
                parser.error(str(e))
            return main_navigate(args.field, first, count, args.skip, args.exit_when_done, args.offset, args.v_max,
                                 tuple(r.strip() for r in args.require.split(",") if r.strip()), args.state_file)
        return planner(args.offset, args.v_max)
    if args.cmd == "navigate":
        from vinenav.experiments.trials import navigate

        try:
            first, count = _lane_range(args.lanes, args.skip)
        except ValueError as e:
            parser.error(str(e))
        return navigate(args.vineyard, args.trials, args.seed, first, count, args.skip, args.output, args.size,
                        args.max_s, args.json, args.rtk, args.field, args.weights)
    if args.cmd == "evaluate":
        from vinenav.experiments.metrics import main as evaluate_runs

        return evaluate_runs(args)
    if args.cmd == "report":
        from vinenav.experiments.report import main as report

        return report(args)
    if args.cmd == "export":
        from vinenav.recording.export import main as export

        return export(args)
    if args.cmd == "process-replay":
        from vinenav.experiments.process_replay import main as process_replay

        return process_replay(args.record, args.update, args.segment_dir)
    if args.cmd == "gnss":
        if args.check:
            check = process_entry("gnss", "main", module="check")

            return check(args.check, args.json)
        gnss = process_entry("gnss", "main")

        return gnss(args.rtk, args.dgps)
    if args.cmd == "base-driver":
        base_driver = process_entry("base_driver", "main")

        return base_driver(args.port, args.baud, args.robot)
    if args.cmd == "husky-emulator":
        from vinenav.hardware.husky_emulator import main as emulator

        return emulator(args.link, args.corrupt_every, args.drop_ack_every)
    if args.cmd == "faults":
        from vinenav.experiments.faults import main as faults

        return faults(args.output, args.only, args.seconds)
    if args.cmd == "soak":
        from vinenav.experiments.soak import main as soak

        return soak(args.minutes, args.output, args.size, args.keep)
    if args.cmd == "certs":
        from vinenav.runtime.security import main_certs

        return main_certs(args.output, args.robot_host, args.tls_port, args.overwrite)
    if args.cmd == "gateway":
        from vinenav.runtime.security import main_gateway

        return main_gateway(args.profile)
    if args.cmd == "track-lane":
        from vinenav.experiments.tracking import main as track_lane

        refs = [r.strip() for r in args.reference.split(",") if r.strip()]
        if not refs or set(refs) - {"truth", "perception"}:
            parser.error("--reference is truth, perception or both, comma-separated")
        fuse = {"on": (True,), "off": (False,), "both": (False, True)}[args.fuse]
        return track_lane([v.strip() for v in args.vineyard.split(",") if v.strip()], refs, args.weights,
                          args.backend, args.offset, args.plot, args.json, args.camera, fuse, args.front_support)
    if args.cmd == "up":
        from vinenav.launcher.up import up

        return up(args.compose, args.abort_on_exit)
    if args.cmd == "status":
        from vinenav.runtime.introspect import status

        return status(args.timeout, args.json)
    if args.cmd == "record":
        record = process_entry("recorder", "main")

        return record(args.output, args.keyexprs, args.compression, args.duration, args.every)
    if args.cmd == "replay":
        replay = process_entry("replay", "main")

        return replay(args.file, args.speed, args.loop, args.only, args.skip)
    if args.cmd == "info":
        from vinenav.recording.mcapio import recording_info

        if not os.path.isfile(args.file):
            print(f"vinenav info: no such file: {args.file}", file=sys.stderr)
            return 2
        info = recording_info(args.file)
        print(json.dumps(info.to_json()) if args.json else info.render())
        return 0
    if args.cmd == "listen":
        from vinenav.runtime.introspect import listen

        return listen(args.keyexpr, args.echo, args.count, args.duration)
    if args.cmd == "camera":
        camera = process_entry("camera", "main")
        main_realsense = process_entry("camera", "main_realsense")

        if args.source == "realsense":
            return main_realsense(args.serials, args.bag, *args.size, int(args.rate))
        return camera(args.cams, args.rate, *args.size)
    if args.cmd == "bench":
        if args.name == "sim":
            from bench.sim import main as bench_sim

            return bench_sim(options=not args.no_options)
        if args.name == "bev":
            from bench.bev import main as bench_bev

            return bench_bev()
        if args.name == "perception":
            from bench.perception import main as bench_perception

            return bench_perception(args.weights, args.frames)
        if args.name == "annotate":
            from bench.annotate import main as bench_annotate

            return bench_annotate()
        from bench.bus import main as bench_bus

        return bench_bus(args.frames, args.rate, args.seconds)
    if args.cmd == "benchmark":
        from vinenav.experiments.benchmark import main as generalization

        return generalization(args.vineyards, args.weights, args.backend, args.output, args.size, 3,
                              not args.no_navigate, args.json, resume=args.resume)
    if args.cmd == "field":
        from vinenav.mapping import survey as fs

        if args.field_cmd == "survey":
            return fs.main_survey(args.runs, args.output, args.robot, args.no_lever, args.overrun, args.min_pass,
                                  args.truth)
        if args.field_cmd == "from-points":
            return fs.main_from_points(args.points, args.output)
        if args.field_cmd == "show":
            return fs.main_show(args.field, args.runs, args.output, args.robot, args.no_lever)
        return fs.main_check(args.field)
    if args.cmd == "sim":
        from vinenav.sim import commands as simtools

        if args.sim_cmd == "make-vineyard":
            return simtools.make_vineyard(args.spec, args.output)
        if args.sim_cmd == "random-vineyard":
            return simtools.random_vineyard(args.seed, args.output)
        if args.sim_cmd == "random-grid":
            try:
                seeds = _seeds(args.seeds)
            except ValueError as e:
                parser.error(str(e))
            return simtools.random_grid(seeds, args.output)
        if args.sim_cmd == "survey-drive":
            return simtools.survey_drive(args.spec, args.output, args.seed, args.wobble)
        if args.sim_cmd == "run":
            run_cli = process_entry("sim", "run_cli")

            return run_cli(args.vineyard, args.mode, *args.size, args.duration, args.start_lane - 1,
                                tuple(args.always_render), args.seed, args.fault, args.start_x)
        return simtools.snapshot(args.spec, args.output, args.pose, *args.size)
    if args.cmd == "rtk-nav":
        rtk_nav = process_entry("rtk_nav", "main")
        from vinenav.autonomy.rtk_follower import FollowerParams

        lanes = _lanes(args.lanes or "all")
        cams = () if args.cameras == "none" else tuple(_cams(args.cameras))
        try:
            params = FollowerParams(excursion_every_m=args.excursion_every_m, excursion_deg=args.excursion_deg,
                                    excursion_s=args.excursion_s, seed=args.seed)
        except ValueError as e:
            parser.error(str(e))
        return rtk_nav(args.field, lanes, args.exit_when_done, cams, params, args.robot)
    if args.cmd == "topics":
        from vinenav.runtime.introspect import topics

        return topics(args.json)
    parser.error(f"unknown command {args.cmd}")
    return 2
