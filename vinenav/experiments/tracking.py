"""``vinenav track-lane``: one lane tracked end to end in the simulator, and how well.

Two references for the same controller (control.py), on the in-process stack (the simulator's
lockstep loop, perception and the tracking controller as coroutines on in-memory bus peers:
``launcher.inprocess``; frame k -> path -> command -> physics step k):
- ``truth``: the lane's true centre line in base_link from the simulator (the controller alone);
- ``perception``: the path network on the front camera (path.py), as the planner runs it.
Deviation (the paper's measures): positional = signed distance of the robot from the lane's
centre line, heading = robot heading minus the lane direction, from the simulator's true pose
downsampled to 1 Hz, while *tracking*: farther than 12 m from both lane end points.

``camera="front+back"`` is the paper's state 1 in isolation: the front camera until 12 m before
the lane's end, then the back camera to the end, one tracker throughout (the planner's handover).
As in the planner, the front camera's paths are fused too over the state's first
``front_support_m`` while it still sees the lane (0: the back camera alone, as in the paper).
``exit_*`` are the deviations over that last stretch, every tick.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field

import numpy as np

from vinenav import cliargs
from vinenav.autonomy.control import ControlParams
from vinenav.mapping.geo import wrap_angle

#: the paper's state 1: the back camera over the last 12 m of a lane
STATE1_M = 12.0


def truth_path(field_, lane: int, e: float, n: float, yaw: float, forward: bool = True) -> tuple[float, float]:
    """(psi, c) of the lane's true centre line in base_link of a robot at (e, n, yaw)."""
    lane_yaw = field_.yaw + (0.0 if forward else math.pi)
    psi = float(wrap_angle(lane_yaw - yaw))
    s0, _ = field_.lane_ends(lane)
    rel = s0 - np.array([e, n])
    xr = math.cos(yaw) * rel[0] + math.sin(yaw) * rel[1]
    yr = -math.sin(yaw) * rel[0] + math.cos(yaw) * rel[1]
    return psi, yr - xr * math.tan(psi)


@dataclass
class TrackResult:
    vineyard: str
    reference: str
    lane: str
    t: list = field(default_factory=list)
    e: list = field(default_factory=list)
    n: list = field(default_factory=list)
    pos_dev: list = field(default_factory=list)
    head_dev: list = field(default_factory=list)
    along: list = field(default_factory=list)
    interventions: list = field(default_factory=list)
    omega: list = field(default_factory=list)
    no_path_frames: int = 0
    frames: int = 0
    #: perception against the truth, per frame with a path: (lateral position of the line at the
    #: centre of its points measured, and true; heading measured, and true), base_link
    seen: list = field(default_factory=list)
    #: the camera that gave each tick's path
    cams: list = field(default_factory=list)

    def perception_fit(self) -> dict:
        """How the perceived line follows the true one: slope of measured on true lateral
        position at the path's points (1 = right; below 1 = offsets seen too small) and of the
        heading, and the lateral residual about that fit."""
        if len(self.seen) < 20:
            return {}
        y_m, y_t, p_m, p_t = np.array(self.seen).T
        gy = np.polyfit(y_t, y_m, 1)
        gp = np.polyfit(p_t, p_m, 1)
        return {"lateral_gain": round(float(gy[0]), 3), "lateral_resid_m": round(float(np.std(y_m - np.polyval(gy, y_t))), 3),
                "heading_gain": round(float(gp[0]), 3), "heading_bias_deg": round(math.degrees(float(gp[1])), 2)}

    def exit_figures(self, length_m: float, stretch_m: float = STATE1_M) -> dict:
        """Deviation over the lane's last ``stretch_m`` (the paper's state 1), every tick."""
        along = np.array(self.along)
        last = along > length_m - stretch_m
        if last.sum() < 2:
            return {}
        pd = np.abs(np.array(self.pos_dev))[last]
        w = np.array(self.omega)[last]
        return {"exit_mean_pos_dev_m": round(float(pd.mean()), 4), "exit_max_pos_dev_m": round(float(pd.max()), 4),
                "exit_mean_head_dev_deg": round(float(np.degrees(np.abs(np.array(self.head_dev))[last]).mean()), 3),
                "exit_omega_jerk_radps2": round(float(np.mean(np.abs(np.diff(w)))) * 15, 4)}

    def summary(self, end_radius_m: float = 12.0, length_m: float = 0.0) -> dict:
        t = np.array(self.t)
        keep = np.zeros(len(t), bool)
        if len(t):
            sec = np.floor(t).astype(int)
            first = np.concatenate([[True], np.diff(sec) > 0])  # 1 Hz
            along = np.array(self.along)
            keep = first & (along > end_radius_m) & (along < length_m - end_radius_m)
        pd = np.abs(np.array(self.pos_dev))[keep]
        hd = np.abs(np.array(self.head_dev))[keep]
        return {"vineyard": self.vineyard, "reference": self.reference, "lane": self.lane,
                "samples_1hz": int(keep.sum()),
                "mean_pos_dev_m": round(float(pd.mean()), 4) if len(pd) else None,
                "max_pos_dev_m": round(float(pd.max()), 4) if len(pd) else None,
                "mean_head_dev_deg": round(float(np.degrees(hd).mean()), 3) if len(hd) else None,
                "interventions": len(self.interventions), "no_path_frames": self.no_path_frames,
                "omega_jerk_radps2": round(float(np.mean(np.abs(np.diff(self.omega)))) * 15, 4) if len(self.omega) > 1 else None,
                "frames": self.frames, "reached_m": round(max(self.along), 2) if self.along else 0.0,
                **self.perception_fit(), **self.exit_figures(length_m)}


class _Tracking:
    """track-lane's controller on the in-process stack (``launcher.inprocess``): the planner's
    lane tracker (``LaneTracker``, with its memory, filter and limits) on the path of the camera
    in use, which perception publishes for the frame the simulator rendered this tick; or, for
    the ``truth`` reference, on the lane's true centre line from ``sim/truth``. The experiment
    reads ``sim/truth`` for where the robot is along the lane (the handover 12 m before the end,
    the end) and for the odometry the tracker predicts with (what the base achieved).

    ``nav/state`` names the cameras to render and serve: the one in use, the next one from a
    metre before its handover (its first frame comes a tick after it is named), and the front
    one while it may help the back one (``front_helps_back``)."""

    def __init__(self, bus, field_, k: int, length: float, reference: str, camera: str, tracker, sp, res: TrackResult,
                 start):
        from schemas import PATH, SIM_TRUTH

        self.bus, self.f, self.k, self.L, self.reference, self.camera = bus, field_, k, length, reference, camera
        self.tracker, self.sp, self.res = tracker, sp, res
        self.paths = {c: bus.subscribe(PATH, cam=c) for c in ("front", "back")}
        self.truth = bus.subscribe(SIM_TRUTH, depth=4)
        self.pose = start  # (e, n, yaw, v, omega) of the frame this tick
        self.front_seen_ns: int | None = None
        self.intervened = False  # set by the simulator's tap: the base was put back, the limiter starts again
        self.finished = False
        self.rendered: list[str] = []  # the cameras named last tick: those the simulator rendered this tick

    async def pace(self) -> None:
        raise RuntimeError("track-lane runs in lockstep with the simulator")

    def _uses(self, x: float) -> str:
        if self.camera != "front+back":
            return self.camera
        return "back" if x > self.L - STATE1_M else "front"

    def _named(self, x: float, now: int) -> list[str]:
        from vinenav.autonomy.supervisor import PathObs, front_helps_back

        if self.reference == "truth":
            return []
        cams = {self._uses(x), self._uses(x + 1.0)}
        if self.camera == "front+back" and x > self.L - STATE1_M - 1.0:
            seen = self.front_seen_ns
            front = None if seen is None else PathObs(True, age_s=(now - seen) / 1e9)
            if front_helps_back(max(0.0, x - (self.L - STATE1_M)), front, self.sp):
                cams.add("front")
        return sorted(cams)

    async def _path(self, cam: str, ref: int):
        p = await self.paths[cam].recv_covering(ref, timeout_s=5.0)
        if p is None or p.ref_stamp_ns != ref:
            raise RuntimeError(f"track-lane: no path/{cam} for the frame of {ref / 1e9:.2f} s")
        if cam == "front" and p.found:
            self.front_seen_ns = ref
        return p

    async def _look(self, x: float, now: int):
        """(the path message of the camera in use, what the tracker steps on)."""
        from schemas import DetectedPath
        from vinenav.autonomy.supervisor import PathObs, front_helps_back

        if self.reference == "truth":
            e, n, yaw = self.pose[:3]
            psi, c = truth_path(self.f, self.k, e, n, yaw)
            msg = DetectedPath(camera="front", heading_rad=psi, offset_m=c, confidence=1.0, found=True)
            return msg, msg
        active = self._uses(x)
        msg = step_in = await self._path(active, now)
        if active == "back" and self.camera == "front+back" and "front" in self.rendered:
            seen = self.front_seen_ns
            front = None if seen is None else PathObs(True, age_s=(now - seen) / 1e9)
            if front_helps_back(x - (self.L - STATE1_M), front, self.sp):  # the planner keeps the front camera too
                step_in = [await self._path("front", now), msg]
        return msg, step_in

    def _seen(self, msg) -> None:
        res = self.res
        res.cams.append(msg.camera)
        res.no_path_frames += not msg.found
        if msg.found and len(msg.bev_x_m):
            at = float(np.mean(msg.bev_x_m))  # where the camera sees the line
            psi_t, c_t = truth_path(self.f, self.k, *self.pose[:3])
            res.seen.append((msg.offset_m + at * math.tan(msg.heading_rad), c_t + at * math.tan(psi_t),
                             msg.heading_rad, psi_t))

    async def step(self, tick):
        from schemas import SIM_TRUTH, LaneState, NavState
        from vinenav.runtime.control import Output

        now = tick.now_ns
        tr = await tick.covering(self.truth, SIM_TRUTH.key())
        if tr is not None:
            self.pose = (tr.x_m, tr.y_m, tr.yaw_rad, tr.linear_mps, tr.angular_radps)
        x = float(self.f.to_field(self.pose[0], self.pose[1])[0])
        named = self._named(x, now)
        state = NavState(state=LaneState.TRACK_FRONT, lane_index=self.k, lane_id=f"L{self.k + 1}",
                         active_cameras=named, lane_forward=True)
        if x >= self.L:
            self.finished = True
            return Output(0.0, 0.0, now, state, key=(), now_ns=now, done="end of the lane")
        msg, step_in = await self._look(x, now)
        self.rendered = named
        if self.reference != "truth":
            self._seen(msg)
        self.res.frames += 1
        if self.intervened:
            self.tracker.lim.reset()
            self.intervened = False
        v, w, status = self.tracker.step(step_in, now, self.pose[3:])
        if x > self.L - 6.0 and status.startswith("no path") and self.camera != "front+back":
            self.finished = True  # the lane ends in front of the camera: the planner has stopped at its end
            return Output(0.0, 0.0, now, state, key=(), now_ns=now, done=status)
        self.res.omega.append(w)
        return Output(v, w, now, state, key=tuple(named), now_ns=now)

    def after_tick(self, sim) -> None:
        """The simulator's tap, after each tick's physics: the true pose, interventions."""
        if self.finished:
            return
        res, s = self.res, sim.base.state
        new = sim.interventions[len(res.interventions):]
        if new:
            res.interventions += [ev.detail for ev in new]
            self.intervened = True
        x, y = self.f.to_field(s.e, s.n)
        res.t.append(sim.now_ns / 1e9)
        res.e.append(s.e)
        res.n.append(s.n)
        res.along.append(float(x))
        res.pos_dev.append(float(y) - self.f.lane_center_y(self.k))
        res.head_dev.append(float(wrap_angle(s.yaw - self.f.yaw)))


def track_lane(spec_arg: str, reference: str = "perception", lane: int | None = None, model=None,
               params: ControlParams | None = None, size=(640, 480), max_s: float = 400.0, camera: str = "front",
               fuse: bool = True, front_support_m: float | None = None) -> TrackResult:
    """One lane tracked on the in-process stack: the simulator's lockstep loop, perception (the
    ``perception`` reference) and the tracking controller (``_Tracking``), until the lane's end
    or ``max_s`` of sim time."""
    import asyncio

    from vinenav.autonomy.lane_tracker import LaneTracker
    from vinenav.autonomy.supervisor import Params
    from vinenav.launcher.inprocess import TappedSim, run_stack
    from schemas import NAV_STATE
    from vinenav.runtime.control import run_controller
    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.spec import load_spec

    spec = load_spec(spec_arg)
    k = spec.lanes // 2 if lane is None else lane
    p = params or ControlParams()
    render = reference == "perception"
    if camera not in ("front", "back", "front+back"):
        raise ValueError(f"camera must be front, back or front+back, not {camera!r}")
    # the back camera needs lane behind it: its run starts 15 m in (as state 1 begins 12 m before an end)
    start = 15.0 if camera == "back" else 1.0
    sim = Simulator(spec, SimOptions(width=size[0], height=size[1], start_lane=k, start_x_m=start), render=render)
    sim.nav_lane = k
    sp = Params() if front_support_m is None else Params(front_support_m=front_support_m)
    label = camera + (", back alone" if camera == "front+back" and sp.front_support_m <= 0 else "")
    res = TrackResult(spec.name, reference + ("" if camera == "front" else f" ({label})") + ("" if fuse else ", raw"),
                      f"L{k + 1}")
    s0 = sim.base.state
    holder: dict = {}

    def controller(bus):
        ctl = holder["ctl"] = _Tracking(bus, sim.field, k, spec.line_length_m, reference, camera,
                                        LaneTracker(p, fuse=fuse), sp, res, (s0.e, s0.n, s0.yaw, s0.v, s0.omega))
        return run_controller(bus, ctl, NAV_STATE)

    def after_tick(s, _out):
        if "ctl" in holder:
            holder["ctl"].after_tick(s)

    first = () if not render else ("back",) if camera == "back" else ("front",)
    try:
        asyncio.run(run_stack(TappedSim(sim, on_tick=after_tick), controller, model, first, max_s, keep_sent=False))
    finally:
        sim.close()
    return res


def plot_tracks(results: list[TrackResult], png: str) -> None:
    """Lateral deviation along the lane for each run (exaggerated scale), one panel."""
    import cv2

    w, h, m = 900, 360, 50
    img = np.full((h, w, 3), 255, np.uint8)
    span = 0.5  # +-0.5 m
    L = max(max(r.along) for r in results if r.along)
    cv2.line(img, (m, h // 2), (w - m, h // 2), (160, 160, 160), 1)
    for yv in (-0.25, 0.25):
        yy = int(h / 2 - yv / span * (h / 2 - m))
        cv2.line(img, (m, yy), (w - m, yy), (225, 225, 225), 1)
        cv2.putText(img, f"{yv:+.2f} m", (4, yy + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (90, 90, 90), 1)
    colours = [(200, 80, 30), (30, 30, 200), (30, 160, 30), (160, 30, 160), (30, 160, 160), (90, 90, 90)]
    for i, r in enumerate(results):
        xs = np.array(r.along)
        ys = np.array(r.pos_dev)
        pts = np.column_stack([m + xs / L * (w - 2 * m), h / 2 - np.clip(ys, -span, span) / span * (h / 2 - m)])
        cv2.polylines(img, [pts.astype(np.int32).reshape(-1, 1, 2)], False, colours[i % len(colours)], 1, cv2.LINE_AA)
        cv2.putText(img, f"{r.vineyard} {r.reference}", (m + 10, 20 + 16 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    colours[i % len(colours)], 1, cv2.LINE_AA)
    cv2.putText(img, "distance along the lane (m) ->", (w // 2 - 100, h - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    cv2.putText(img, "lateral deviation from the lane centre (left +)", (m, h - 30), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    cv2.imwrite(png, img)


def main(vineyards: list[str], references: list[str], weights: str | None, backend: str, offset_m: float,
         png: str | None, as_json: bool, camera: str = "front", fuse_modes: tuple[bool, ...] = (True,),
         front_support_m: float | None = None) -> int:
    from vinenav.sim.spec import SpecError, load_spec

    model = None
    if "perception" in references:
        from vinenav.model.infer import PathModel

        model = PathModel(weights, backend)
    rows, runs = [], []
    try:
        for v in vineyards:
            for ref in references:
                for fuse in fuse_modes if ref == "perception" else (True,):
                    print(f"track-lane: {v} with {ref}{'' if fuse else ' (raw paths)'} ...", file=sys.stderr, flush=True)
                    r = track_lane(v, ref, model=model, params=ControlParams(offset_setpoint_m=offset_m),
                                   camera=camera if ref == "perception" else "front", fuse=fuse,
                                   front_support_m=front_support_m)
                    runs.append(r)
                    rows.append(r.summary(length_m=load_spec(v).line_length_m))
    except (SpecError, FileNotFoundError, ValueError) as e:
        print(f"vinenav track-lane: {e}", file=sys.stderr)
        return 2
    print(f"{'vineyard':<9} {'reference':<24} {'lane':<5} {'mean |pos| m':>13} {'max |pos| m':>12} "
          f"{'mean |head| deg':>16} {'interventions':>14} {'no-path frames':>15} {'reached m':>10} {'|d omega/dt|':>13}"
          f"  perception vs truth: {'lat. gain':>9} {'resid m':>7} {'head. gain':>10}"
          f"  last 12 m: {'mean |pos| m':>12} {'max |pos| m':>11} {'|d omega/dt|':>12}")
    for r in rows:
        def num(x, fmt):
            return "-" if x is None else format(x, fmt)

        print(f"{r['vineyard']:<9} {r['reference']:<24} {r['lane']:<5} {num(r['mean_pos_dev_m'], '>13.3f')} "
              f"{num(r['max_pos_dev_m'], '>12.3f')} {num(r['mean_head_dev_deg'], '>16.2f')} {r['interventions']:>14} "
              f"{r['no_path_frames']:>15} {r['reached_m']:>10.1f} {num(r['omega_jerk_radps2'], '>13.3f')}"
              f"  {'':20} {num(r.get('lateral_gain'), '>9.2f')} {num(r.get('lateral_resid_m'), '>7.3f')} "
              f"{num(r.get('heading_gain'), '>10.2f')}"
              f"  {'':10} {num(r.get('exit_mean_pos_dev_m'), '>12.3f')} {num(r.get('exit_max_pos_dev_m'), '>11.3f')} "
              f"{num(r.get('exit_omega_jerk_radps2'), '>12.3f')}")
    if png:
        plot_tracks(runs, png)
        print(f"plot: {png}")
    if as_json:
        print(json.dumps(rows))
    return 0


# ---------------------------------------------------------------------------- the command line


def arguments_track_lane(s: argparse.ArgumentParser) -> None:
    s.add_argument("--vineyard", default="crt", help="preset(s) or spec file(s), comma-separated (default crt)")
    s.add_argument("--reference", default="perception", help="truth, perception or truth,perception")
    s.add_argument("--weights", help="WEIGHTS.pt or MODEL.onnx (default: the packaged weights)")
    s.add_argument("--backend", choices=cliargs.BACKENDS, default="onnx")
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


def run_track_lane(args: argparse.Namespace) -> int:
    track_lane = main

    refs = [r.strip() for r in args.reference.split(",") if r.strip()]
    if not refs or set(refs) - {"truth", "perception"}:
        args.parser.error("--reference is truth, perception or both, comma-separated")
    fuse = {"on": (True,), "off": (False,), "both": (False, True)}[args.fuse]
    return track_lane([v.strip() for v in args.vineyard.split(",") if v.strip()], refs, args.weights,
                      args.backend, args.offset, args.plot, args.json, args.camera, fuse, args.front_support)
