"""Process replay: a short recorded segment through perception and the planner, each alone and
together, in lockstep, their outputs compared with committed references.

A change to the path network, the path extraction, the line filter, the controller or the state
machine then shows up as a reviewed diff of the references rather than as a surprise in a field
trial, and the replay of each process alone says which process it is in.

- **The segment** (``record_segment``: generated, never committed; recorded from its seed in 7 s
  into ``~/.cache/vinenav/replay`` when missing, so an installed copy makes its own): the simulator (crt, lane 1, 160x120 cameras: the network input, seed 1) driven for
  4 s by the real perception and planner in lockstep on the in-memory bus; what the simulator
  published (camera frames, odometry, GNSS, clock, ...) and what the live perception and planner
  published (``path/<cam>``, ``cmd_vel``, ``nav/state``), recorded to MCAP. ``--record`` makes it
  again (after a simulator change). The reviewed references are committed as package data
  (``vinenav/data/replay/reference.json``).
- **The replays** (``REPLAYS``): ``RecordedSim`` plays the simulator's part from the segment
  through the simulator's own lockstep loop (``run_sim``). Each process's replay names what it is
  fed and what is compared: ``stack`` (perception and planner together: the sim's outputs in;
  paths, commands and states out), ``perception`` alone (frames and the recorded ``nav/state`` in,
  the recorded commands keeping the lockstep; its paths out) and ``planner`` alone (the recorded
  paths in for each frame, odometry, GNSS, clock; its commands and states out).
- **The comparison** (``compare``): per topic and field, within the process's tolerances (CPU
  float differences between machines stay far inside them; a changed model or gain does not).

    vinenav process-replay                       # every process, compared; the differences printed
    vinenav process-replay --process planner     # one process alone
    vinenav process-replay --update              # accept the new outputs as the references
    vinenav process-replay --record --segment-dir DIR   # record the segment again from its seed
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from dataclasses import dataclass
from pathlib import Path

from schemas import CLOCK, CMD_VEL, DGPS, NAV_STATE, ODOM, PATH, RGBD_TOPIC, RTK, Topic

DATA = Path(__file__).resolve().parents[1] / "data" / "replay"  # the committed references (package data)
SEGMENT = "segment.mcap"
FIELD = "field.geojson"
REFERENCE = "reference.json"

# per output (paths: path/<cam>, commands: cmd_vel, states: nav/state changes): field -> absolute
# tolerance (0: exactly equal)
TOLERANCES: dict[str, dict[str, float]] = {
    "paths": {"found": 0, "heading_rad": 2e-3, "offset_m": 5e-3, "confidence": 1e-2, "curvature_1pm": 5e-3},
    "commands": {"ref_stamp_ns": 0, "linear_mps": 5e-3, "angular_radps": 5e-3},
    "states": {"state": 0, "lane_id": 0, "active_cameras": 0},
}


@dataclass(frozen=True)
class ProcessReplay:
    """A process replayed alone (or the stack): what it is fed from the segment (the sim's
    outputs, and the other process's recorded ones), the outputs compared with the references,
    and their tolerances."""

    inputs: tuple[Topic, ...]
    recorded: tuple[Topic, ...]
    outputs: tuple[str, ...]

    def tolerances(self) -> dict[str, dict[str, float]]:
        return {k: TOLERANCES[k] for k in self.outputs}

    def fed(self) -> str:
        return ", ".join([t.keyexpr for t in self.inputs] + [f"{t.keyexpr} (recorded)" for t in self.recorded])


REPLAYS = {
    "stack": ProcessReplay((RGBD_TOPIC, ODOM, RTK, DGPS, CLOCK), (), ("paths", "commands", "states")),
    "perception": ProcessReplay((RGBD_TOPIC,), (NAV_STATE, CMD_VEL), ("paths",)),
    "planner": ProcessReplay((ODOM, DGPS, CLOCK), (PATH,), ("commands", "states")),
}
LIVE = {PATH.keyexpr: "paths", CMD_VEL.keyexpr: "commands", NAV_STATE.keyexpr: "states"}  # the live perception's and planner's outputs


class RecordedSim:
    """The simulator's part (``frames``, ``tick``, ``clock_msg``) played from a recording."""

    def __init__(self, path: str | Path):
        from schemas import CLOCK, RGBD_TOPIC, decode, lookup
        from vinenav.recording.mcapio import read_messages

        self.first_clock = None
        self.frames_at: dict[int, list] = {}
        outs: list[tuple[int, object, object]] = []
        self.live: dict[str, list] = {"paths": [], "commands": [], "states": []}
        for m in read_messages(path):
            msg = decode(m.key, m.payload)
            if lookup(m.key).keyexpr in LIVE:  # what the live perception and planner said: not the sim's
                self.live[LIVE[lookup(m.key).keyexpr]].append(msg)
            elif lookup(m.key) is RGBD_TOPIC:
                self.frames_at.setdefault(msg.stamp_ns, []).append(msg)
            elif m.key == CLOCK.key() and self.first_clock is None:
                self.first_clock = msg
            else:
                outs.append((msg.stamp_ns, lookup(m.key), msg))
        if self.first_clock is None or not self.frames_at:
            raise ValueError(f"{path}: not a replay segment (needs a first clock and camera frames)")
        self.ticks = sorted(self.frames_at)
        self.out_of: dict[int, list] = {t: [] for t in self.ticks}
        for stamp, topic, msg in outs:  # a tick's outputs are stamped after its frames, up to the next tick
            k = max(0, sum(1 for t in self.ticks if t < stamp) - 1)
            self.out_of[self.ticks[k]].append((topic, {}, msg))
        self.k = 0
        self.nav_lane = 0
        self.interventions: list = []

        class _Spec:
            name, lanes = "replay", 0

        class _Opts:
            width, height = self.frames_at[self.ticks[0]][0].rgb.width, self.frames_at[self.ticks[0]][0].rgb.height

        class _Base:
            class state:
                e = n = 0.0

        self.spec, self.opts, self.base = _Spec, _Opts, _Base
        self.renders = True

    @property
    def now_ns(self) -> int:
        if self.k < len(self.ticks):
            return self.ticks[self.k]
        return self.ticks[-1] + round((self.k - len(self.ticks) + 1) * 1e9 / 15)  # past the end: time goes on

    @property
    def duration_s(self) -> float:
        """Sim time the replay runs: every recorded tick answered."""
        return (self.ticks[-1] - self.ticks[0]) / 1e9 + 1 / 15

    def clock_msg(self, lockstep: bool = False):
        return self.first_clock.model_copy(update={"lockstep": lockstep})

    def frames(self, cams: list[str]) -> list:
        return [f for f in self.frames_at.get(self.now_ns, []) if f.camera in cams]

    def tick(self, v: float, omega: float, lockstep: bool = False) -> list:
        out = self.out_of.get(self.now_ns, [])
        self.k += 1
        return out


def _recording_tap(sim, writer):
    """The real simulator, every message it publishes also written to a recording."""
    from schemas import CLOCK, RGBD_TOPIC, encode
    from vinenav.launcher.inprocess import TappedSim

    def write(key: str, msg) -> None:
        writer.write(key, encode(msg), msg.stamp_ns, msg.stamp_ns)

    def frames(fs) -> None:
        for f in fs:
            write(RGBD_TOPIC.key(cam=f.camera), f)

    def tick(_sim, out) -> None:
        for topic, params, msg in out:
            write(topic.key(**params), msg)

    return TappedSim(sim, on_frames=frames, on_tick=tick, on_clock=lambda m: write(CLOCK.key(), m))


async def _stack(sim, field_path: Path, seconds: float, weights=None, threads: int = 1, nav_params=None,
                 alone: str = "stack", live: dict | None = None) -> dict:
    """Simulator (or its recording) + perception + planner on the in-memory bus, in lockstep
    (``launcher.inprocess.run_stack``); with ``alone`` ``perception`` or ``planner`` the other one
    is played from ``live`` (the segment's recorded outputs)."""
    from schemas import CAMERAS, CMD_VEL, NAV_STATE, PATH
    from vinenav.autonomy.navigator import Navigator
    from vinenav.autonomy.planner import supervise
    from vinenav.autonomy.supervisor import plan_sequence
    from vinenav.launcher.inprocess import run_stack
    from vinenav.mapping.fieldmap import load_field_map
    from vinenav.model.infer import PathModel

    fm = load_field_map(field_path)
    nav = Navigator(fm, plan_sequence(fm, "L1", 2), nav_params)
    model = None if alone == "planner" else PathModel(weights, "onnx", threads=threads)
    controller = (lambda b: _recorded_planner(b, live)) if alone == "perception" else (lambda b: supervise(b, nav))
    perception = (lambda b: _recorded_perception(b, live)) if alone == "planner" else None
    bus = await run_stack(sim, controller, model, ("front",), seconds, timeout_s=30 + 20 * seconds,
                          perception=perception)
    return {"paths": [m for c in CAMERAS for m in bus.messages(PATH, cam=c)],
            "commands": bus.messages(CMD_VEL), "states": bus.messages(NAV_STATE)}


async def _recorded_perception(bus, live: dict) -> None:
    """Perception played from the segment: for each camera frame, the path the live run gave it."""
    from schemas import PATH, RGBD_TOPIC

    by_frame = {(p.camera, p.ref_stamp_ns): p for p in live["paths"]}
    frames = bus.subscribe(RGBD_TOPIC)  # every camera
    pubs: dict = {}
    while True:
        f = await frames.recv()
        p = by_frame.get((f.camera, f.stamp_ns))
        if p is not None:
            pubs.setdefault(f.camera, bus.publisher(PATH, cam=f.camera)).publish(p)


async def _recorded_planner(bus, live: dict) -> None:
    """The planner played from the segment: its states up to each path, and the command the live
    run gave that path's frame (what keeps the simulator's lockstep going)."""
    from schemas import CMD_VEL, NAV_STATE, PATH

    cmds = {c.ref_stamp_ns: c for c in live["commands"]}
    states = sorted(live["states"], key=lambda st: st.stamp_ns)
    paths, cmd_pub, nav_pub = bus.subscribe(PATH), bus.publisher(CMD_VEL), bus.publisher(NAV_STATE)
    while True:
        p = await paths.recv()
        while states and states[0].stamp_ns <= p.ref_stamp_ns:
            nav_pub.publish(states.pop(0))
        if p.ref_stamp_ns in cmds:
            cmd_pub.publish(cmds[p.ref_stamp_ns])


def outputs_of(got: dict) -> dict:
    """The compared fields of what perception and the planner published."""
    paths = sorted(got["paths"], key=lambda p: (p.ref_stamp_ns, p.camera))
    nav, last = [], None
    for s in got["states"]:
        key = (s.state.name, s.lane_id, list(s.active_cameras))
        if key != last:
            nav.append({"stamp_ns": s.stamp_ns, "state": key[0], "lane_id": key[1], "active_cameras": key[2]})
            last = key
    return {
        "paths": [{"stamp_ns": p.ref_stamp_ns, "camera": p.camera, "found": p.found,
                  **{k: round(float(getattr(p, k)), 6) for k in ("heading_rad", "offset_m", "confidence", "curvature_1pm")}}
                 for p in paths],
        "commands": [{"ref_stamp_ns": c.ref_stamp_ns, "linear_mps": round(c.linear_mps, 6),
                      "angular_radps": round(c.angular_radps, 6)} for c in got["commands"]],
        "states": nav,
    }


def record_segment(out_dir: str | Path, vineyard: str = "crt", seconds: float = 4.0, size=(160, 120),
                   seed: int = 1) -> Path:
    """Drive lane 1 of ``vineyard`` for ``seconds`` with the live stack; record what the
    simulator published and, after it, what the live perception and planner published, with the
    field map beside it (a replay must reproduce the live run)."""
    from schemas import CMD_VEL, NAV_STATE, PATH, encode
    from vinenav.recording.mcapio import RecordingWriter
    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.spec import load_spec

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sim = Simulator(load_spec(vineyard), SimOptions(width=size[0], height=size[1], seed=seed, start_lane=0))
    (out / FIELD).write_text(json.dumps(sim.field.field_map(), indent=1) + "\n")
    w = RecordingWriter(out / SEGMENT, metadata={"made_by": "vinenav process-replay --record",
                                                 "vineyard": vineyard, "seed": str(seed)}, compression="zstd")
    try:
        got = asyncio.run(_stack(_recording_tap(sim, w), out / FIELD, seconds))
        for key_of, msgs in ((lambda m: PATH.key(cam=m.camera), got["paths"]),
                             (lambda m: CMD_VEL.key(), got["commands"]), (lambda m: NAV_STATE.key(), got["states"])):
            for m in msgs:
                w.write(key_of(m), encode(m), m.stamp_ns, m.stamp_ns)
    finally:
        w.close()
        sim.close()
    return out / SEGMENT


def cache_dir() -> Path:
    import os

    return Path(os.environ.get("VINENAV_CACHE", Path.home() / ".cache" / "vinenav")) / "replay"


def ensure_segment(seg_dir: str | Path | None = None) -> Path:
    """The folder of the segment (default: the cache), recorded from its seed first if it is not there."""
    d = Path(seg_dir) if seg_dir else cache_dir()
    if not (d / SEGMENT).is_file() or not (d / FIELD).is_file():
        record_segment(d)
    return d


def replay_segment(seg_dir: str | Path | None = None, weights=None, nav_params=None, alone: str = "stack") -> dict:
    """The outputs of ``alone`` (``stack``, ``perception`` or ``planner``; ``REPLAYS``) replayed
    on the segment in ``seg_dir`` (default: the cache's, recorded from its seed when missing)."""
    data = ensure_segment(seg_dir)
    sim = RecordedSim(data / SEGMENT)
    got = outputs_of(asyncio.run(_stack(sim, data / FIELD, sim.duration_s, weights, nav_params=nav_params,
                                        alone=alone, live=sim.live)))
    return {k: got[k] for k in REPLAYS[alone].outputs}


def live_outputs(seg_dir: str | Path | None = None) -> dict:
    """What the live perception and planner published when the segment was recorded."""
    return outputs_of(RecordedSim(ensure_segment(seg_dir) / SEGMENT).live)


def compare(got: dict, ref: dict, tolerances: dict | None = None) -> list[str]:
    """Every difference beyond the tolerances, as 'topic[i].field: got vs reference' lines."""
    tol = tolerances or TOLERANCES
    out = []
    for topic, fields in tol.items():
        a, b = got.get(topic, []), ref.get(topic, [])
        if len(a) != len(b):
            out.append(f"{topic}: {len(a)} messages, the reference has {len(b)}")
        for i, (x, y) in enumerate(zip(a, b)):
            for f, t in fields.items():
                if f not in y:
                    continue
                xv, yv = x.get(f), y[f]
                if isinstance(yv, (int, float)) and not isinstance(yv, bool) and t > 0:
                    if xv is None or abs(float(xv) - float(yv)) > t:
                        out.append(f"{topic}[{i}].{f}: {xv} vs {yv} (tolerance {t})")
                elif xv != yv:
                    out.append(f"{topic}[{i}].{f}: {xv!r} vs {yv!r}")
    return out


def main(record: bool = False, update: bool = False, seg_dir: str | None = None, process: str = "all") -> int:
    seg = Path(seg_dir) if seg_dir else cache_dir()
    if record:
        p = record_segment(seg)
        print(f"recorded {p} ({p.stat().st_size / 1e6:.1f} MB); replaying it")
    ref_path = DATA / REFERENCE
    names = list(REPLAYS) if process == "all" else [process]
    if update or not ref_path.is_file():
        got = replay_segment(seg)
        ref_path.write_text(json.dumps(got, indent=0) + "\n")
        print(f"references written: {ref_path} ({', '.join(f'{len(v)} {k}' for k, v in got.items())})")
        return 0
    ref, total = json.loads(ref_path.read_text()), 0
    for name in names:
        got = replay_segment(seg, alone=name)
        diffs = compare(got, ref, REPLAYS[name].tolerances())
        for d in diffs[:20]:
            print(f"  {name}: {d}")
        fed = REPLAYS[name].fed()
        print(f"process replay {name} ({fed} in): {', '.join(f'{len(v)} {k}' for k, v in got.items())}; "
              f"{len(diffs)} differences beyond the tolerances")
        total += len(diffs)
    if total:
        print("accept them with: vinenav process-replay --update")
    return 1 if total else 0


# ---------------------------------------------------------------------------- the command line


def arguments_process_replay(s: argparse.ArgumentParser) -> None:
    s.add_argument("--process", choices=["all", *REPLAYS], default="all",
                   help="one process alone (its inputs played from the segment), the stack, or all (default)")
    s.add_argument("--update", action="store_true", help="accept the outputs as the new references")
    s.add_argument("--record", action="store_true", help="record the segment from the simulator again first")
    s.add_argument("--segment-dir", help="folder of the generated segment (default: ~/.cache/vinenav/replay)")


def run_process_replay(args: argparse.Namespace) -> int:
    try:
        return main(args.record, args.update, args.segment_dir, args.process)
    except FileNotFoundError as e:
        print(f"vinenav process-replay: {e}", file=sys.stderr)
        return 2
