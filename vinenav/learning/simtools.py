"""``vinenav sim make-vineyard`` and ``vinenav sim snapshot``."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import yaml

from vinenav import cliargs
from vinenav.hardware.robot import load_robot
from vinenav.runtime import MonotonicClock
from vinenav.runtime.estop import deadman_argument
from vinenav.sim.field import Field
from vinenav.sim.spec import SpecError, load_spec
from vinenav.sim.world import build_mjcf


def make_vineyard(spec_arg: str, out_dir: str) -> int:
    try:
        spec = load_spec(spec_arg)
    except SpecError as e:
        print(f"vinenav sim make-vineyard: {e}", file=sys.stderr)
        return 2
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    clock = MonotonicClock()
    t0 = clock.now_ns()
    field = Field(spec)
    xml = build_mjcf(field, load_robot())
    (out / "world.xml").write_text(xml)
    field.write_field_map(out / "field.geojson")
    (out / "spec.yaml").write_text(yaml.safe_dump(json.loads(spec.model_dump_json()), sort_keys=False))
    alive = sum(p.alive for p in field.plants)
    print(f"vineyard {spec.name} (seed {spec.seed}): {spec.lanes} lanes of {spec.line_length_m:g} m, "
          f"{len(field.posts)} posts, {alive} vines ({len(field.plants) - alive} dead), built in {(clock.now_ns() - t0) / 1e9:.1f} s")
    for name in ("world.xml", "field.geojson", "spec.yaml"):
        print(f"  {out / name}")
    return 0


def _parse_pose(text: str | None, field: Field) -> tuple[float, float, float]:
    """'e,n,yaw_deg' in ENU, or the start of the first lane, 3 m in, facing along it."""
    if text:
        try:
            e, n, yaw = (float(v) for v in text.split(","))
        except ValueError:
            raise SpecError(f"--pose {text!r} is not east,north,yaw_deg") from None
        return e, n, math.radians(yaw)
    e, n = field.to_enu(3.0, field.lane_center_y(0))
    return float(e), float(n), field.yaw


def _posed_renderer(field: Field, robot, e: float, n: float, yaw: float, width: int, height: int):
    """(renderer, MjData, (roll, pitch)): the vineyard's world with the robot at (e, n, yaw) on its ground."""
    import mujoco

    from vinenav.sim.pose import quat_from_rpy, terrain_pose
    from vinenav.sim.render import RGBDRenderer

    model = mujoco.MjModel.from_xml_string(build_mjcf(field, robot, width, height))
    data = mujoco.MjData(model)
    z, roll, pitch = terrain_pose(field, e, n, yaw, robot)
    data.mocap_pos[0] = [e, n, z]
    data.mocap_quat[0] = quat_from_rpy(roll, pitch, yaw)
    mujoco.mj_forward(model, data)
    return RGBDRenderer(model, width, height), data, (roll, pitch)


def snapshot(spec_arg: str, out: str, pose: str | None = None, width: int = 640, height: int = 480) -> int:
    import cv2

    from vinenav.sim.render import depth_to_mm

    try:
        spec = load_spec(spec_arg)
        field = Field(spec)
        e, n, yaw = _parse_pose(pose, field)
    except SpecError as err:
        print(f"vinenav sim snapshot: {err}", file=sys.stderr)
        return 2
    robot = load_robot()
    renderer, data, (roll, pitch) = _posed_renderer(field, robot, e, n, yaw, width, height)
    rng = np.random.default_rng(spec.seed)
    rows = []
    for cam in ("front", "back", "left", "right"):
        rgb, z_m = renderer.render(data, cam)
        mm = depth_to_mm(z_m, rng, robot.depth_max_m)
        vis = cv2.applyColorMap((np.clip(mm / (robot.depth_max_m * 1000), 0, 1) * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
        vis[mm == 0] = 0
        tile = np.hstack([rgb[:, :, ::-1], vis])
        cv2.putText(tile, cam, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2)
        rows.append(tile)
    renderer.close()
    img = np.vstack(rows)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(out, img)
    print(f"snapshot of {spec.name} at e={e:.2f} n={n:.2f} yaw={math.degrees(yaw):.1f} deg "
          f"(roll {math.degrees(roll):.1f}, pitch {math.degrees(pitch):.1f}): {out} "
          f"({img.shape[1]}x{img.shape[0]}, RGB | depth 0-{robot.depth_max_m:g} m, black = no return)")
    return 0


def survey_drive(spec_arg: str, out: str, seed: int = 0, wobble_m: float = 0.15) -> int:
    """``vinenav sim survey-drive``: a teleoperated RTK drive of every lane, recorded."""
    try:
        spec = load_spec(spec_arg)
    except SpecError as e:
        print(f"vinenav sim survey-drive: {e}", file=sys.stderr)
        return 2
    from vinenav.learning.drives import survey_drive as drive

    print(f"driving every lane of {spec.name} ({spec.lanes} lanes of {spec.line_length_m:g} m), weaving "
          f"{wobble_m:g} m ...", flush=True)
    r = drive(spec, out, seed=seed, wobble_m=wobble_m, say=lambda s: print(s, flush=True))
    print(f"wrote {r['recording']} ({r['rtk_fixes']} RTK fixes, {r['sim_s']:.0f} s of driving, overrun "
          f"{r['overrun_m']:.1f} m) and {r['truth']}; next: vinenav field survey {r['recording']} -o field.geojson "
          f"--truth {r['truth']}")
    return 0 if r["done"] else 1


def random_vineyard(seed: int, out_dir: str) -> int:
    """``vinenav sim random-vineyard --seed N -o DIR``: vineyard N drawn at random, built."""
    from vinenav.sim.randomize import EVAL_SEEDS

    if seed < 0:
        print(f"vinenav sim random-vineyard: --seed {seed}: must be >= 0", file=sys.stderr)
        return 2
    if seed in EVAL_SEEDS:
        print(f"note: seed {seed} is reserved for evaluation ({EVAL_SEEDS.start}-{EVAL_SEEDS.stop - 1}): "
              "do not train on it", flush=True)
    return make_vineyard(f"random:{seed}", out_dir)


def random_grid(seeds: list[int], out: str, cols: int = 4, width: int = 320, height: int = 240) -> int:
    """``vinenav sim random-grid --seeds A-B -o grid.png``: the front camera 3 m into the first lane
    of each random vineyard, tiled, with its seed and what was drawn."""
    import cv2

    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.spec import random_spec

    tiles = []
    for k, seed in enumerate(seeds, 1):
        spec = random_spec(seed)
        # the simulator's own cameras: the look, the camera's effects and all (one frame, so a slow
        # auto-exposure shows where it starts)
        sim = Simulator(spec, SimOptions(width=width, height=height, start_lane=0, start_x_m=3.0))
        rgb = sim.frames(["front"])[0].rgb.array()
        sim.close()
        tile = np.ascontiguousarray(rgb[:, :, ::-1])
        look = spec.look
        label = [f"random:{seed}", f"{spec.canopy} {spec.canopy_density:.1f}, {spec.vine_age}",
                 f"{spec.lane_width_m:.1f} m, grass {spec.grass_height_m:.2f} m",
                 f"sun {spec.sun.azimuth_deg:.0f}/{spec.sun.elevation_deg:.0f} deg",
                 " ".join(w for w, on in (("tex", look.textures), ("shadow", look.shadows), ("bg", look.background),
                                          (f"obj{look.objects}", look.objects), (f"fog{look.fog_m:.0f}", look.fog_m)) if on)]
        for i, text in enumerate(label):
            cv2.putText(tile, text, (6, 16 + 15 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 3)
            cv2.putText(tile, text, (6, 16 + 15 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1)
        tiles.append(tile)
        print(f"  [{k}/{len(seeds)}] random:{seed}: {spec.lanes} lanes of {spec.line_length_m:g} m, {spec.canopy}",
              flush=True)
    while len(tiles) % cols:
        tiles.append(np.zeros_like(tiles[0]))
    grid = np.vstack([np.hstack(tiles[r:r + cols]) for r in range(0, len(tiles), cols)])
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(out, grid)
    print(f"wrote {out} ({len(seeds)} random vineyards, front camera 3 m into lane 1)")
    return 0


# ---------------------------------------------------------------------------- the command line


def arguments_sim(s: argparse.ArgumentParser) -> None:
    simsub = s.add_subparsers(dest="sim_cmd", metavar="SIMCOMMAND", required=True)
    t = simsub.add_parser("make-vineyard", help="build a vineyard world and its field map from a spec")
    t.add_argument("spec", help="preset (crt, vg3, rn) or a YAML/JSON spec file")
    t.add_argument("-o", "--output", required=True, help="folder for world.xml, field.geojson, spec.yaml")
    t = simsub.add_parser("run", help="run the simulated vineyard as a service (cameras, GNSS, base)")
    t.add_argument("--vineyard", default="crt", help="preset (crt, vg3, rn) or a YAML/JSON spec file")
    t.add_argument("--mode", choices=["realtime", "lockstep"], default="realtime")
    t.add_argument("--size", type=cliargs.size, default=(640, 480), help="camera WIDTHxHEIGHT")
    t.add_argument("--duration", type=float, help="stop after this much sim time, seconds")
    t.add_argument("--start-lane", type=int, default=1, help="lane (1-based) the robot starts in")
    t.add_argument("--start-x", type=float, default=1.0, metavar="M", help="metres along that lane from its start")
    t.add_argument("--always-render", type=cliargs.cameras, default=[], help="cameras to render even if nobody listens")
    t.add_argument("--seed", type=int, help="sensor noise seed (default: the vineyard's)")
    t.add_argument("--fault", action="append", metavar="KIND@START:SECONDS",
                   help="inject a fault: frames-stop, depth-zero, blind, dgps-loss or gnss-jump, from START (sim seconds, "
                   "or end-M: M metres before a lane end) for SECONDS")
    deadman_argument(t)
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
    t.add_argument("--size", type=cliargs.size, default=(640, 480), help="WIDTHxHEIGHT")


def run_sim(args: argparse.Namespace) -> int:
    from vinenav.learning import simtools

    if args.sim_cmd == "make-vineyard":
        return simtools.make_vineyard(args.spec, args.output)
    if args.sim_cmd == "random-vineyard":
        return simtools.random_vineyard(args.seed, args.output)
    if args.sim_cmd == "random-grid":
        try:
            seeds = cliargs.seeds(args.seeds)
        except ValueError as e:
            args.parser.error(str(e))
        return simtools.random_grid(seeds, args.output)
    if args.sim_cmd == "survey-drive":
        return simtools.survey_drive(args.spec, args.output, args.seed, args.wobble)
    return simtools.snapshot(args.spec, args.output, args.pose, *args.size)
