"""An RTK collection drive in one process, without Zenoh: the simulator stepped by the RTK
follower (with heading excursions), its messages written to MCAP exactly as the recorder
writes them. For tests and benchmarks that need a realistic recording in seconds; users run
``vinenav collect``, which is the same drive as separate services.
"""

from __future__ import annotations

from pathlib import Path

from schemas import CLOCK, RGBD_TOPIC, RTK, SIM_TRUTH, encode
from vinenav.autonomy.rtk_follower import Follower, FollowerParams, plan_route
from vinenav.geometry.frames import rtk_base_pose
from vinenav.mapping.fieldmap import parse_field_map
from vinenav.mapping.geo import heading_to_yaw
from vinenav.recording.mcapio import RecordingWriter
from vinenav.sim.core import SimOptions, Simulator, lane_index
from vinenav.sim.spec import VineyardSpec


def drive_and_record(spec: VineyardSpec, out: str | Path, seconds: float, lanes: list[str] | None = None,
                     size: tuple[int, int] = (640, 480), params: FollowerParams | None = None,
                     start_x_m: float = 1.0, keys: tuple = (RTK, SIM_TRUTH, CLOCK)) -> dict:
    """Drive for ``seconds`` of sim time recording the front camera every tick; returns counts.
    Also writes the vineyard's ``field.geojson`` and ``spec.yaml`` next to the recording."""
    import json

    import yaml

    out = Path(out)
    out.with_name("spec.yaml").write_text(yaml.safe_dump(json.loads(spec.model_dump_json()), sort_keys=False))
    first = int(lanes[0][1:]) - 1 if lanes else 0
    sim = Simulator(spec, SimOptions(width=size[0], height=size[1], start_lane=first, start_x_m=start_x_m))
    doc = sim.field.field_map()
    sim.field.write_field_map(out.with_name("field.geojson"))
    fm = parse_field_map(doc)
    fol = Follower(plan_route(fm, lanes), params or FollowerParams())
    writer = RecordingWriter(out, metadata={"source": "vinenav.learning.drives"})
    front = RGBD_TOPIC.key(cam="front")
    wanted = {t.key() for t in keys}
    v = w = 0.0
    frames = 0
    try:
        while sim.now_ns < seconds * 1e9 and not fol.done:
            for f in sim.frames(["front"]):
                writer.write(front, encode(f), f.stamp_ns, f.stamp_ns)
                frames += 1
            sim.nav_lane = lane_index(fol.leg.lane_id) if fol.leg else None
            for topic, params_, msg in sim.tick(v, w):
                key = topic.key(**params_)
                if topic is RTK:
                    p, _ = rtk_base_pose(msg, fm.enu, sim.robot.ins.position)
                    v, w = fol.command(float(p[0]), float(p[1]), heading_to_yaw(msg.azimuth_deg), msg.stamp_ns / 1e9)
                if key in wanted:
                    writer.write(key, encode(msg), msg.stamp_ns, msg.stamp_ns)
    finally:
        writer.close()
        sim.close()
    return {"frames": frames, "sim_s": sim.now_ns / 1e9, "interventions": len(sim.interventions),
            "excursions": fol.excursions_done}


def survey_drive(spec: VineyardSpec, out: str | Path, seed: int = 0, wobble_m: float = 0.15,
                 wobble_period_s: float = 9.0, lanes: list[str] | None = None, say=None) -> dict:
    """Someone teleoperates the robot down every lane (serpentine, in-place turns in the headland)
    with an RTK GNSS-INS recording: the drive ``vinenav field survey`` makes a field map from.

    The driver weaves about the lane centre as a person does with a joystick (a sway of
    ``wobble_m`` over ``wobble_period_s`` plus a random drift of a third of it), and drives past each
    lane end by 1.2-2.2 m before turning. Rendering is off: only ``gps/rtk``, ``sim/truth`` and
    ``clock`` are recorded. Writes ``field-truth.geojson`` (the vineyard's lanes without survey
    noise: what a survey is measured against) beside the recording.
    """
    import math

    import numpy as np

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    truth_spec = spec.model_copy(update={"survey_noise_m": 0.0})
    rng = np.random.default_rng(seed)
    sim = Simulator(truth_spec, SimOptions(start_lane=0, start_x_m=float(rng.uniform(-1.5, -0.5)), seed=seed),
                    render=False)
    sim.field.write_field_map(out.with_name("field-truth.geojson"))
    fm = parse_field_map(sim.field.field_map())
    overrun = float(rng.uniform(1.2, 2.2))
    fol = Follower(plan_route(fm, lanes, headland_m=overrun), FollowerParams(headland_m=overrun))
    writer = RecordingWriter(out, metadata={"source": "vinenav sim survey-drive", "vineyard": spec.name,
                                            "seed": str(seed), "wobble_m": str(wobble_m)})
    phase = float(rng.uniform(0, 2 * math.pi))
    drift = 0.0
    v = w = 0.0
    fixes = 0
    limit_s = 4 * 3600.0
    try:
        while not fol.done and sim.now_ns < limit_s * 1e9:
            for topic, params_, msg in sim.tick(v, w):
                key = topic.key(**params_)
                if topic is RTK:
                    t = msg.stamp_ns / 1e9
                    drift += -drift * 0.1 / 15 + rng.normal(0, wobble_m / 3 * math.sqrt(2 * 0.1 / 15))
                    off = wobble_m * math.sin(2 * math.pi * t / wobble_period_s + phase) + drift
                    p, _ = rtk_base_pose(msg, fm.enu, sim.robot.ins.position)
                    yaw = heading_to_yaw(msg.azimuth_deg)
                    # the follower is shown the robot ``off`` to the right of where it is: it steers left
                    e, n = float(p[0]) + off * math.sin(yaw), float(p[1]) - off * math.cos(yaw)
                    v, w = fol.command(e, n, yaw, t)
                    fixes += 1
                    if say and fixes % 1500 == 0:
                        say(f"  {t:.0f} s of the drive, leg {fol.i + 1}/{len(fol.legs)}")
                if key in (RTK.key(), SIM_TRUTH.key(), CLOCK.key()):
                    writer.write(key, encode(msg), msg.stamp_ns, msg.stamp_ns)
    finally:
        writer.close()
        sim.close()
    return {"sim_s": sim.now_ns / 1e9, "rtk_fixes": fixes, "lanes": len(lanes or fm.lanes), "overrun_m": overrun,
            "done": fol.done, "recording": str(out), "truth": str(out.with_name("field-truth.geojson"))}
