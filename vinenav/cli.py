"""The ``vinenav`` command: a table of commands, each in the module that does its work (``arguments_<command>(parser)``,
``run_<command>(args) -> int``; a process's in ``services/<name>/main.py``), the only one imported: commands start fast."""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys

from vinenav import __version__

# (command, the module that runs it, what it does)
COMMANDS: list[tuple[str, str, str]] = [
    ("demo", "vinenav.experiments.demo", "the main job: a simulated vineyard navigated on cameras alone, evaluated"),
    ("collect", "vinenav.learning.collect", "drive lanes on RTK with heading excursions, recorded for annotation"),
    ("annotate", "vinenav.learning.annotate", "label every frame of an RTK drive with its lane (heatmap dataset)"),
    ("label-quality", "vinenav.learning.labelcheck", "auto labels vs the simulator's true lane centre line"),
    ("collect-negatives", "vinenav.learning.negatives", "views with no lane (outside the outer vine lines), labelled no path"),
    ("collect-lane-views", "vinenav.learning.laneviews", "views along the lanes of many vineyards, labelled from the pose"),
    ("dataset", "vinenav.recording.dataset", "annotated datasets"),
    ("train", "vinenav.model.train", "train the path network on annotated datasets"),
    ("adapt", "vinenav.learning.adapt", "one RTK drive of a new field -> weights fine-tuned for it"),
    ("package-weights", "vinenav.model.train", "a training run's weights as shipped (fp16, size, sha256)"),
    ("export-onnx", "vinenav.model.infer", "the path network's weights as an ONNX file"),
    ("perception", "services.perception.main", "perception service: the path network -> path/<cam>"),
    ("evaluate-images", "vinenav.experiments.evaluate_images", "the path network on hand-marked real frames"),
    ("calibrate", "vinenav.learning.calibrate", "calibrate the path confidence on held-out vineyards"),
    ("novelty", "vinenav.experiments.novelty", "novelty of frames to the network: fit its statistics, show them"),
    ("evaluate-detection", "vinenav.model.evaluate", "the paper's Table 1 in sim: detected vs true heading"),
    ("evaluate-turning-point", "vinenav.experiments.turning_point", "where the side camera's depth rises vs the line ends"),
    ("evaluate-strips", "vinenav.experiments.strips", "paths taken on strips beside leafy outer lines, unseen vineyards"),
    ("planner", "services.planner.main", "planner service: lane state machine + controller -> cmd_vel"),
    ("track-lane", "vinenav.experiments.tracking", "one lane tracked end to end in sim; deviation figures"),
    ("up", "vinenav.launcher.up", "launch the services of a compose file as local processes"),
    ("status", "vinenav.runtime.introspect", "list the live services (liveliness tokens health/<service>)"),
    ("record", "services.recorder.main", "record topics to an MCAP file"),
    ("replay", "services.replay.main", "publish a recording back with its original timing"),
    ("info", "vinenav.recording.mcapio", "topics, counts, rates and duration of a recording"),
    ("import", "vinenav.recording.rosimport", "ROS 1 / rosbag2 bags into a vinenav recording"),
    ("listen", "vinenav.runtime.introspect", "print the rate (and with --echo, the content) of live topics"),
    ("camera", "services.camera.main", "camera service: RealSense D435s, their .bag files, or a test pattern"),
    ("bench", "bench", "benchmarks; each prints one JSON line last"),
    ("benchmark", "vinenav.experiments.benchmark", "generalization to vineyards never seen"),
    ("field", "vinenav.learning.field", "field maps made on site: survey a drive, from points, show, check"),
    ("sim", "vinenav.learning.simtools", "the simulated vineyard"),
    ("navigate", "vinenav.experiments.trials", "complete autonomous trials through a simulated vineyard"),
    ("evaluate", "vinenav.experiments.metrics", "trajectory analysis of recordings, the paper's Table 2"),
    ("report", "vinenav.experiments.report", "one HTML page: tables, trajectory plot, frames with the path"),
    ("export", "vinenav.recording.export", "a recording in Foxglove's schemas (cameras, map, poses, path)"),
    ("live", "vinenav.recording.live", "the running robot in Foxglove, live (WebSocket): cameras, map, state, health"),
    ("process-replay", "vinenav.experiments.process_replay", "a recorded segment through the stack vs the references"),
    ("gnss", "services.gnss.main", "GNSS service: NovAtel SPAN -> gps/rtk, Duro (NMEA) -> gps/dgps"),
    ("base-driver", "services.base_driver.main", "Husky A200 base driver: cmd_vel -> the MCU; odom"),
    ("husky-emulator", "vinenav.hardware.husky_emulator", "a Husky MCU on a pseudo-terminal"),
    ("faults", "vinenav.experiments.faults", "the fault suite in the real-time sim"),
    ("soak", "vinenav.experiments.soak", "the whole stack in the real-time sim for minutes: memory, gaps, drops"),
    ("certs", "vinenav.runtime.security", "a CA, certificates and Zenoh profiles for mutual TLS"),
    ("gateway", "vinenav.runtime.security", "the robot's Zenoh gateway: hub + mutual TLS, access control"),
    ("estop", "vinenav.runtime.estop", "stop the robot from any machine, or release it; the dead-man's heartbeat"),
    ("job", "vinenav.runtime.basestation", "the base station's job: start, pause, resume, abort; help requests"),
    ("rtk-nav", "services.rtk_nav.main", "RTK waypoint navigation along the surveyed lanes"),
    ("topics", "vinenav.launcher.graph", "the topic registry; --graph: who feeds whom in a compose file"),
    ("ros2", "services.ros2.main", "gateway to a ROS 2 robot through zenoh-bridge-ros2dds (CDR both ways)"),
]
PROCESS_SUBCOMMANDS = {("sim", "run"): "services.sim.main"}  # a process of its own: run_<command>_<subcommand>
ZENOH_OPTIONS = (  # the global options: every Zenoh session of this process and of the services it launches
    ("--connect", "ENDPOINTS", "VINENAV_ZENOH_CONNECT", "comma-separated endpoints to connect to, e.g. tcp/10.0.0.2:7447"),
    ("--listen", "ENDPOINTS", "VINENAV_ZENOH_LISTEN", "comma-separated endpoints to listen on"),
    ("--zenoh-config", "FILE", "VINENAV_ZENOH_CONFIG", "a full Zenoh JSON5 config file"),
)


def _attr(module: str, command: str, what: str):  # arguments_<command> / run_<command>; a process's options: node.py
    node = module.rpartition(".")[0] + ".node" if what == "arguments" and module.startswith("services.") else ""
    module = node if node and importlib.util.find_spec(node) else module
    return getattr(importlib.import_module(module), f"{what}_{command.replace('-', '_')}")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole command line; with ``only``, that command's options alone (no other module imported)."""
    p = argparse.ArgumentParser(prog="vinenav", description="Camera-only vineyard navigation over Zenoh.")
    p.add_argument("--version", action="version", version=f"vinenav {__version__}")
    z = p.add_argument_group("zenoh (default: peer on loopback, multicast scouting off)")
    for option, metavar, _, text in ZENOH_OPTIONS:
        z.add_argument(option, metavar=metavar, help=text)
    sub = p.add_subparsers(dest="cmd", metavar="COMMAND")
    for name, module, text in COMMANDS:
        s = sub.add_parser(name, help=text)
        s.set_defaults(parser=s, module=module)
        if only is None or only == name:
            _attr(module, name, "arguments")(s)
    return p


def _command_word(argv: list[str]) -> str:
    """The command of ``argv``: its first word that is not a global option or its value."""
    words, options = iter(argv), {option for option, *_ in ZENOH_OPTIONS}
    for a in words:
        if a in options:
            next(words, None)
        elif not a.startswith("-"):
            return a
    return ""


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser(only=_command_word(argv))
    args = parser.parse_args(argv)
    if args.cmd is None:
        parser.print_help()
        return 0
    # the Zenoh options for every session this process (and the services it launches) opens
    os.environ.update({var: v for option, _, var, _ in ZENOH_OPTIONS if (v := getattr(args, option[2:].replace("-", "_")))})
    sub = (args.cmd, getattr(args, f"{args.cmd}_cmd", None))
    module, name = (PROCESS_SUBCOMMANDS[sub], "_".join(sub)) if sub in PROCESS_SUBCOMMANDS else (args.module, args.cmd)
    return _attr(module, name, "run")(args)
