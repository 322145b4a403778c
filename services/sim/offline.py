"""An RTK collection drive in one process, without Zenoh: the simulator stepped by the RTK
follower (with heading excursions), its messages written to MCAP exactly as the recorder
writes them. For tests and benchmarks that need a realistic recording in seconds; users run
``vinenav collect``, which is the same drive as separate services.
"""

from __future__ import annotations

from pathlib import Path

from ...fieldmap import parse_field_map
from ...frames import rtk_base_pose
from ...geo import heading_to_yaw
from ...schemas import CLOCK, RGBD_TOPIC, RTK, SIM_TRUTH, encode
from ..recorder.mcapio import RecordingWriter
from ..rtk_nav.follower import Follower, FollowerParams, plan_route
from .core import SimOptions, Simulator, lane_index
from .spec import VineyardSpec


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
    writer = RecordingWriter(out, metadata={"source": "services.sim.offline"})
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
