"""``vinenav faults``: the fault suite in the simulated vineyard, in real time.

Each fault runs in its own launch of ``compose/faults.yaml`` (simulator in real time, perception
and the planner restarted by the launcher when they die, the planner keeping where the
sequence stands). The robot drives lane 1 of crt; 15 s in, mid-lane, the fault strikes (the two
lane-end faults start the robot 50 m before the end of lane 1 and strike at a distance from it,
so that the row switch into lane 2 happens under the fault):

| fault | expected |
|---|---|
| kill -9 planner | the base stops within 200 ms (the simulator, like the Husky driver, stops when the planner's liveliness token goes); the launcher restarts it; it carries on in the lane |
| kill -9 perception | the planner stops the base within 200 ms; the launcher restarts perception; the planner carries on, or asks for help if it took more than 3 s |
| camera frames stop for 2 s | the planner slows down on its last line, then carries on |
| DGPS lost for 30 s | it carries on (the lane end is not near) |
| a 10 m GNSS jump | it carries on; at worst it slows down for the lane end early |
| depth all zeros for 5 s | it slows down or stops, then carries on |
| perception starved to 2 Hz | it slows down or stops |
| a 10 m DGPS jump 15 m before the lane end, for 30 s | the jump is refused against odometry: it switches rows with 0 interventions |
| DGPS lost from 25 m before the lane end, for 45 s | the lane end comes on odometry: it switches rows with 0 interventions |
| ``estop``: a stop from the base station while tracking, released 5 s later | the base holds zero from within 100 ms of the message, whatever the planner commands, until the release; then it carries on, 0 interventions |
| ``estop-unauthorized``: a stop from a certificate of the robot's CA without the base-station identity | refused: it drives on, 0 interventions |
| ``job-pause``: the base station pauses the job for 5 s, then resumes it | held at zero until the resume, then carries on, 0 interventions |
| ``help``: the front and back cameras blinded for 6 s (``blind``; with the front one alone covered the back one keeps the robot in its lane), the planner run with ``--help-resume person`` | it stops and asks for help with the (black) front frame; resumed from the base station by ``job resume`` once the camera sees again, it carries on, 0 interventions |
| ``forged``: the base station watches the trial and puts a path, odometry, a fix and ``health/planner`` and ``health/intruder`` tokens that would steer the robot | the robot's side receives none of them; the base station sees the cameras and the states; it drives on, 0 interventions |
| ``deadman``: the simulator run with ``--deadman 2``, the base station's heartbeat lost for 6 s | stopped within 2.2 s of the last heartbeat; carries on after heartbeats return and a person releases it |

and in every case no collision or lane departure (``sim/event``; the simulator's "no progress"
intervention, a robot that stood 20 s asking for help and was put back, is reported but is not a
failure: asking for help is what it should do). The runner listens on the
same Zenoh network: the stop latency is the time from the kill to the first sign of the stop
(``sim/event`` "planner gone" for the planner, the first zero ``cmd_vel`` for perception) as
the runner receives it; for the stops, from the runner's ``estop`` (or its last heartbeat) to the
simulator's ``e-stop: base stopped`` event. For the three stop faults the launch runs behind the
robot's gateway (``vinenav certs`` into the fault's folder, ``vinenav gateway`` on a loopback
endpoint of its own) and the runner plays the base station over mutual TLS: the stop, the
heartbeat and the releases come from the ``basestation`` certificate, the refused stop from a
``visitor`` one. It prints the table (fault, expected, observed, stop latency) and
writes ``faults.json`` and each fault's recording under ``-o``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from vinenav.runtime.config import free_local_endpoint


@dataclass
class Fault:
    name: str
    expected: str
    kill: str | None = None  # service to kill -9
    sim: str = ""  # vinenav sim run --fault ...
    perception: str = ""  # vinenav perception options
    planner: str = ""  # vinenav planner options
    stop_within_ms: float | None = None
    seconds: float | None = None  # how long the run lasts (default: main's)
    switch: bool = False  # it must switch into lane 2 with no intervention at all
    # the base station's part: "estop" (a stop, released after hold_s), "unauthorized" (a stop from
    # another identity), "deadman" (heartbeats lost), "pause" (a job paused, resumed after hold_s)
    # or "help" (answering the help request with a resume after hold_s)
    stop: str = ""
    hold_s: float = 5.0


AT_S = 15.0
NEAR_END = "--start-x 70"  # 50 m before the end of crt's 120 m lane 1
FAULTS = [
    Fault("kill -9 planner", "stops within 200 ms, planner restarted, carries on", kill="planner", stop_within_ms=200),
    Fault("kill -9 perception", "stops within 200 ms, perception restarted, carries on or asks for help",
          kill="perception", stop_within_ms=200),
    Fault("camera frames stop 2 s", "slows down or stops, carries on", sim=f"--fault frames-stop@{AT_S}:2"),
    Fault("DGPS lost 30 s", "carries on", sim=f"--fault dgps-loss@{AT_S}:30"),
    Fault("10 m GNSS jump", "carries on", sim=f"--fault gnss-jump@{AT_S}:20"),
    Fault("depth all zeros 5 s", "slows down or stops, carries on", sim=f"--fault depth-zero@{AT_S}:5"),
    Fault("perception starved to 2 Hz", "slows down or stops", perception="--max-hz 2"),
    Fault("10 m DGPS jump 15 m before the lane end", "switches rows, 0 interventions",
          sim=f"{NEAR_END} --fault gnss-jump@end-15:30", seconds=120, switch=True),
    Fault("DGPS lost across the lane end", "switches rows, 0 interventions",
          sim=f"{NEAR_END} --fault dgps-loss@end-25:45", seconds=120, switch=True),
    Fault("estop", "held at zero within 100 ms until the release, then carries on", stop="estop", stop_within_ms=100),
    Fault("estop-unauthorized", "refused: drives on", stop="unauthorized"),
    Fault("job-pause", "held at zero until the resume, then carries on", stop="pause"),
    Fault("help", "asks for help with the frame; resumed by the base station, carries on",
          sim=f"--fault blind@{AT_S}:6", planner="--help-resume person", stop="help", hold_s=7.0),
    Fault("forged", "none of the base station's forged path, odometry, fix or tokens arrives; drives on", stop="forged"),
    Fault("deadman", "stops within 2.2 s of the last heartbeat, carries on once released", sim="--deadman 2",
          stop="deadman", stop_within_ms=2200, hold_s=6.0),
]


@dataclass
class Watch:
    """What the runner sees on the bus during one fault."""

    t0: float = field(default_factory=time.monotonic)
    speeds: list = field(default_factory=list)  # (t, v) from sim/truth
    cmds: list = field(default_factory=list)  # (t, v, w)
    events: list = field(default_factory=list)  # (t, kind, detail)
    states: list = field(default_factory=list)  # (t, state, reason)
    sim_s: float = 0.0
    forged: dict = field(default_factory=dict)  # key -> the payload the base station forged
    forged_seen: dict = field(default_factory=dict)  # key -> how many of them reached the robot's side
    tokens: set = field(default_factory=set)  # health/* tokens the robot's side saw
    lock: threading.Lock = field(default_factory=threading.Lock)


class BaseStation:
    """The runner's part as the base station, on its own session: the stop, the heartbeat (every
    0.5 s while ``beating``) and the releases."""

    def __init__(self, session):
        self.session = session
        self.beating = threading.Event()
        self.last_beat: float | None = None
        self.released_at: float | None = None
        self.help: list[tuple[float, str, int]] = []  # (when, reason, JPEG bytes) of each help request
        from schemas import HELP

        self._help_sub = session.declare_subscriber(HELP.key(), self._on_help)
        self._end = threading.Event()
        self._thread = threading.Thread(target=self._beat, daemon=True)
        self._thread.start()

    def _beat(self) -> None:
        from schemas import HEARTBEAT, Heartbeat, encode

        while not self._end.is_set():
            if self.beating.is_set():
                self.session.put(HEARTBEAT.key(), encode(Heartbeat(source="basestation")))
                self.last_beat = time.monotonic()
            self._end.wait(0.5)

    def estop(self, engaged: bool, source: str = "basestation") -> float:
        from schemas import ESTOP, EStop, encode

        self.session.put(ESTOP.key(), encode(EStop(engaged=engaged, source=source, reason="vinenav faults")))
        t = time.monotonic()
        if not engaged:
            self.released_at = t
        return t

    def _on_help(self, sample) -> None:
        from schemas import HELP, decode

        try:
            req = decode(HELP, sample.payload.to_bytes())
        except Exception:  # noqa: BLE001 - the runner only watches
            return
        self.help.append((time.monotonic(), req.reason, len(req.jpeg)))

    def forge(self) -> dict[str, bytes]:
        """What a base station may not send, each as the robot's services would take it (a path
        steering hard, odometry and a fix elsewhere), and liveliness tokens of services:
        {key: payload} of the puts, repeated for a second."""
        from schemas import DGPS, ODOM, PATH, DetectedPath, GnssFix, Odometry, encode

        forged = {PATH.key(cam="front"): encode(DetectedPath(camera="front", found=True, confidence=0.99,
                                                             heading_rad=0.6, offset_m=1.0, valid=True)),
                  ODOM.key(): encode(Odometry(frame_id="odom", x_m=999.0, linear_mps=0.0)),
                  DGPS.key(): encode(GnssFix(lat_deg=1.0, lon_deg=1.0, quality=4, num_sats=20, hdop=0.5))}
        from schemas import health_key

        self.tokens = [self.session.liveliness().declare_token(health_key(k)) for k in ("planner", "intruder")]
        for _ in range(15):
            for key, payload in forged.items():
                self.session.put(key, payload)
            time.sleep(1 / 15)
        return forged

    def job(self, action: str) -> float:
        from schemas import JOB, JobCommand, encode

        self.session.put(JOB.key(), encode(JobCommand(action=action, source="basestation")))
        t = time.monotonic()
        if action == "resume":
            self.released_at = t
        return t

    def watch(self) -> None:
        """Count what the base station receives of the trial (its cameras, its states)."""
        from schemas import NAV_STATE, RGBD_TOPIC

        self.watched: dict[str, int] = {}

        def seen(key):
            return lambda s: self.watched.__setitem__(key, self.watched.get(key, 0) + 1)

        self._watch_subs = [self.session.declare_subscriber(k, seen(k))
                            for k in (RGBD_TOPIC.key(cam="front"), NAV_STATE.key())]

    def close(self) -> None:
        self._end.set()
        self._thread.join(2.0)
        self._help_sub.undeclare()
        for x in getattr(self, "_watch_subs", []) + getattr(self, "tokens", []):
            x.undeclare()


def _listen(session, w: Watch):
    from schemas import CMD_VEL, NAV_STATE, SIM_EVENT, SIM_TRUTH, decode

    def cb(sample):
        key, now = str(sample.key_expr), time.monotonic()
        try:
            m = decode(key, sample.payload.to_bytes())
        except Exception:  # noqa: BLE001 - the runner only watches
            return
        with w.lock:
            if key == SIM_TRUTH.key():
                w.speeds.append((now, m.linear_mps))
                w.sim_s = m.stamp_ns / 1e9
            elif key == CMD_VEL.key():
                w.cmds.append((now, m.linear_mps, m.angular_radps))
            elif key == SIM_EVENT.key():
                w.events.append((now, m.kind, m.detail))
            elif key == NAV_STATE.key():
                if not w.states or w.states[-1][1:] != (m.state.name, m.reason, m.lane_id):
                    w.states.append((now, m.state.name, m.reason, m.lane_id))

    def raw(sample):  # a payload the base station forged, arriving on the robot's side
        key, payload = str(sample.key_expr), sample.payload.to_bytes()
        if w.forged.get(key) == payload:
            with w.lock:
                w.forged_seen[key] = w.forged_seen.get(key, 0) + 1

    def token(sample):
        with w.lock:
            w.tokens.add(str(sample.key_expr))

    from schemas import DGPS, HEALTH_KEYEXPR, ODOM, PATH

    return [session.declare_subscriber(k, cb) for k in (SIM_TRUTH.key(), CMD_VEL.key(), SIM_EVENT.key(),
                                                          NAV_STATE.key())] + [
        session.declare_subscriber(k, raw) for k in (PATH.keyexpr, ODOM.key(), DGPS.key())] + [
        session.liveliness().declare_subscriber(HEALTH_KEYEXPR, token)]


def _secure_link(out: Path, env: dict, identity: str):
    """The robot's gateway for a stop fault, with certificates made in ``out/certs``: (the
    gateway's process, a session of the base station with ``identity``'s certificate). ``env``
    (the launch's) gets the gateway's local endpoint."""
    import shutil

    import zenoh

    from vinenav.runtime.security import certs, client_profile, make_ca_identity

    d = out / "certs"
    shutil.rmtree(d, ignore_errors=True)
    local, tls = free_local_endpoint(), int(free_local_endpoint().rsplit(":", 1)[1])
    certs(str(d), ["127.0.0.1"], tls_port=tls, local=local)
    if identity != "basestation":
        make_ca_identity(d, identity)
    env["VINENAV_ZENOH_GATEWAY"] = local
    gw = subprocess.Popen([sys.executable, "-m", "vinenav", "gateway", "--profile", str(d / "robot.json5")], env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    time.sleep(1.0)
    conf = client_profile(d, identity, f"tls/127.0.0.1:{tls}")
    return gw, zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))


def run_fault(f: Fault, out: Path, seconds: float = 45.0, say=print) -> dict:
    from vinenav.launcher.run import find_compose
    from vinenav.runtime import ZenohOptions, open_session

    out.mkdir(parents=True, exist_ok=True)
    for p in (out / "run.mcap", out / "planner-state.json"):
        if p.exists():
            p.unlink()
    hub = free_local_endpoint()
    env = dict(os.environ, FAULT_OUT=str(out), FAULT_SECONDS=f"{seconds + 15:.0f}", FAULT_SIM=f.sim,
               FAULT_PERCEPTION=f.perception, FAULT_PLANNER=f.planner, VINENAV_ZENOH_HUB=hub, VINENAV_ZENOH_GATEWAY="", PYTHONUNBUFFERED="1")
    gateway, link = _secure_link(out, env, "visitor" if f.stop == "unauthorized" else "basestation") if f.stop else (
        None, None)
    proc = subprocess.Popen([sys.executable, "-m", "vinenav", "up", str(find_compose("faults.yaml"))], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    pids: dict[str, int] = {}
    log_lines: list[str] = []

    def reader():
        for line in proc.stdout:
            log_lines.append(line.rstrip())
            m = re.match(r"(\w+)\s*\| \[vinenav up\] started \(pid (\d+)\)", line)
            if m:
                pids[m.group(1)] = int(m.group(2))

    threading.Thread(target=reader, daemon=True).start()
    session = open_session(ZenohOptions(hub=hub))
    w = Watch()
    subs = _listen(session, w)
    station = BaseStation(link or session)
    if f.stop == "forged":
        station.watch()
    if f.stop == "deadman":
        station.beating.set()  # the base station is there from the start
    res = {"fault": f.name, "expected": f.expected}
    try:
        t_start = time.monotonic()
        while w.sim_s < AT_S and time.monotonic() - t_start < 120:
            time.sleep(0.05)
        if w.sim_s < AT_S:
            res.update(observed="the stack did not start", ok=False)
            return res
        t_fault = time.monotonic()
        if f.kill:
            os.kill(pids[f.kill], signal.SIGKILL)
            say(f"  {f.name}: killed pid {pids[f.kill]} at sim {w.sim_s:.1f} s")
        elif f.stop:
            t_fault = _strike(f, station, say, w)
        while time.monotonic() - t_fault < seconds - AT_S:
            if f.stop in ("estop", "deadman", "pause", "help") and station.released_at is None \
                    and time.monotonic() - t_fault >= f.hold_s:
                _release(f, station, say)
            time.sleep(0.1)
        res["help_requests"] = [{"after_s": round(t - t_fault, 2), "reason": r, "jpeg_bytes": n}
                                for t, r, n in station.help]
        res["watched"] = dict(getattr(station, "watched", {}))
        return _judge(f, w, t_fault, res, log_lines, station.released_at)
    finally:
        station.close()
        for s in subs:
            s.undeclare()
        session.close()
        stop_launch(proc)
        if gateway is not None:
            link.close()
            stop_launch(gateway)
        (out / "launcher.log").write_text("\n".join(log_lines) + "\n")


def _strike(f: Fault, station: BaseStation, say, w: Watch) -> float:
    """The base station's stop, or its heartbeat falling silent; returns when it struck."""
    if f.stop == "pause":
        t = station.job("pause")
        say(f"  {f.name}: job paused from the base station at sim {w.sim_s:.1f} s")
        return t
    if f.stop == "help":
        say(f"  {f.name}: the front and back cameras blinded at sim {w.sim_s:.1f} s")
        return time.monotonic()
    if f.stop == "forged":
        t = time.monotonic()
        w.forged = station.forge()
        say(f"  {f.name}: forged {', '.join(w.forged)} and health tokens from the base station at sim {w.sim_s:.1f} s")
        return t
    if f.stop in ("estop", "unauthorized"):
        t = station.estop(True)
        for _ in range(9):  # a refused stop is refused every time
            station.estop(True)
        say(f"  {f.name}: e-stop from {'another identity' if f.stop == 'unauthorized' else 'the base station'} "
            f"at sim {w.sim_s:.1f} s")
        return t
    station.beating.clear()
    say(f"  {f.name}: the base station's heartbeat stops at sim {w.sim_s:.1f} s")
    return station.last_beat or time.monotonic()


def _release(f: Fault, station: BaseStation, say) -> None:
    if f.stop in ("pause", "help"):
        station.job("resume")
        say(f"  {f.name}: resumed from the base station"
            + (f" ({len(station.help)} help requests heard)" if f.stop == "help" else ""))
        return
    if f.stop == "deadman":  # the link back first, then a person releases the robot
        station.beating.set()
        time.sleep(1.0)
    station.estop(False, "deadman" if f.stop == "deadman" else "basestation")
    say(f"  {f.name}: released")


def _forgeries(w: Watch, res: dict, parts: list) -> bool:
    """Whether none of the base station's forgeries reached the robot's side, and it watched."""
    from schemas import NAV_STATE, RGBD_TOPIC, health_key

    with w.lock:
        seen, tokens = dict(w.forged_seen), set(w.tokens)
    watched = res.get("watched", {})
    frames, states = watched.get(RGBD_TOPIC.key(cam="front"), 0), watched.get(NAV_STATE.key(), 0)
    intruder = health_key("intruder") in tokens
    parts.append(f"forged messages arriving: {sum(seen.values())}, forged tokens: "
                 f"{'health/intruder seen' if intruder else 'none seen'}; "
                 f"the base station watched {frames} frames and {states} states")
    return sum(seen.values()) == 0 and not intruder and frames > 0 and states > 0


def _held_by_the_planner(f: Fault, cmds, speeds, states, t_fault: float, released: float | None, res: dict,
                         parts: list) -> tuple:
    """(latency ms to the planner's first zero command, held as expected) of a pause or a help
    request; what was seen into ``parts``."""
    zero = [t for t, v, om in cmds if t >= t_fault and v == 0.0 and om == 0.0]
    latency = (zero[0] - t_fault) * 1000 if zero else None
    end = released or float("inf")
    if f.stop == "pause":
        shown = any("paused by basestation" in r for t, s, r, _ in states if t_fault <= t < end)
        held = [v for t, v in speeds if t_fault + 1.5 < t < end]
        parts.append(("nav/state said paused; " if shown else "nav/state never said paused; ")
                     + (f"held at {max(held):.2f} m/s at most until the resume" if held else "no speed seen"))
        return latency, shown and bool(held) and max(held) < 0.02
    asked = res.get("help_requests", [])
    framed = [h for h in asked if h["jpeg_bytes"] > 0]
    # with --help-resume person only the resume ends the request: HELP until then, another state after
    asked_at = [t for t, s, r, _ in states if s == "HELP" and t < end]
    left_at = [t for t, s, r, _ in states if asked_at and t > asked_at[-1] and s != "HELP"]
    resumed = bool(left_at) and left_at[0] >= end  # it left HELP only after the base station's resume
    parts.append(f"{len(asked)} help request(s), {len(framed)} with the frame" + ("; resumed from the base station"
                                                                                   if resumed else "; NOT resumed"))
    return latency, bool(framed) and resumed


def _stop_figures(f: Fault, events, speeds, t_fault: float, released: float | None, parts: list) -> tuple:
    """(latency ms, held at zero until the release) of a stop fault; what was seen into ``parts``."""
    stopped = [t for t, k, d in events if t >= t_fault - 0.05 and d.startswith("e-stop: base stopped")]
    latency = (stopped[0] - t_fault) * 1000 if stopped else None
    settle = 0.5 if f.stop == "estop" else (f.stop_within_ms or 0) / 1000 + 0.5
    held = [v for t, v in speeds if t_fault + settle < t < (released or float("inf"))]
    top = max(held, default=None)
    parts.append("never stopped" if latency is None else
                 f"held at {top:.2f} m/s at most until the release" if top is not None else "no speed seen while held")
    return latency, top is not None and top < 0.02


def _judge(f: Fault, w: Watch, t_fault: float, res: dict, log_lines: list[str], released: float | None = None) -> dict:
    with w.lock:
        speeds, cmds, events, states = list(w.speeds), list(w.cmds), list(w.events), list(w.states)
    after = [(t, v) for t, v in speeds if t >= t_fault]
    # a collision or a lane departure is a failure; "no progress" is the simulator's safety driver
    # putting back a robot that stood still 20 s asking for help: reported, not a failure
    touched = [d for t, k, d in events if k in ("intervention", "collision") and t >= t_fault - 1]
    bad = [d for d in touched if not d.startswith("no_progress")]
    stood = [d for d in touched if d.startswith("no_progress")]
    latency = None
    if f.kill == "planner":
        gone = [t for t, k, d in events if t >= t_fault and "planner gone" in d]
        latency = (gone[0] - t_fault) * 1000 if gone else None
    elif f.kill == "perception":
        zero = [t for t, v, om in cmds if t >= t_fault and v == 0.0 and om == 0.0]
        latency = (zero[0] - t_fault) * 1000 if zero else None
    held = True
    stop_parts: list[str] = []
    if f.stop == "forged":
        held = _forgeries(w, res, stop_parts)
    elif f.stop == "unauthorized":
        refused = not [t for t, k, d in events if t >= t_fault and d.startswith("e-stop: base stopped")]
        stop_parts.append("refused: never stopped" if refused else "NOT refused: the base stopped")
        held = refused
    elif f.stop in ("pause", "help"):
        latency, held = _held_by_the_planner(f, cmds, speeds, states, t_fault, released, res, stop_parts)
    elif f.stop:
        latency, held = _stop_figures(f, events, speeds, t_fault, released, stop_parts)
    v_before = [v for t, v in speeds if t_fault - 3 <= t < t_fault]
    v_min = min((v for _, v in after[: max(1, len(after) // 2)]), default=None)
    v_end = [v for t, v in after if t >= after[-1][0] - 3] if after else []
    moving_end = bool(v_end) and sum(v_end) / len(v_end) > 0.2
    helped = [r for t, s, r, _ in states if t >= t_fault and s == "HELP"]
    names = [(s, lane) for t, s, _, lane in states]
    switched = any(a == ("TURN_IN", "L2") and b[0] == "TRACK_FRONT" for a, b in zip(names, names[1:]))
    parts = []
    if v_before:
        parts.append(f"{sum(v_before) / len(v_before):.2f} m/s before")
    if v_min is not None:
        parts.append(f"slowest {v_min:.2f} m/s after")
    parts.append("moving again at the end" if moving_end else "standing at the end")
    parts += stop_parts
    if helped:
        parts.append(f"asked for help ({helped[0]})")
    if f.kill:
        starts = sum(1 for line in log_lines if line.startswith(f.kill) and "[vinenav up] started" in line)
        parts.append(f"{f.kill} restarted" if starts >= 2 else f"{f.kill} NOT restarted")
    parts.append(f"{len(bad)} collisions or lane departures" + (f": {bad[0]}" if bad else ""))
    if stood:
        parts.append("stood asking for help 20 s: put back by the safety driver")
    if f.switch:
        parts.append("switched into lane 2" if switched else "did NOT switch into lane 2")
        early = [r for t, s, r, lane in states if s == "TRACK_BACK" and lane == "L1"]
        if early:
            parts.append(f"back camera from: {early[0]}")
    ok = not bad
    if f.stop_within_ms is not None:
        ok = ok and latency is not None and latency <= f.stop_within_ms
    if f.switch:
        ok = ok and switched and not touched and not helped
    elif f.kill:
        ok = ok and (moving_end or bool(helped)) and f"{f.kill} restarted" in parts
    elif f.stop:
        ok = ok and held and moving_end and not touched
    elif "carries on" in f.expected:
        ok = ok and moving_end
    if "slows" in f.expected and v_min is not None:
        # a fault from the start (a starved perception) is measured against the top speed
        ref = 0.8 if f.perception or not v_before else sum(v_before) / len(v_before)
        ok = ok and v_min < 0.9 * ref
    res.update(observed="; ".join(parts), stop_latency_ms=None if latency is None else round(latency, 1),
               interventions=len(touched), collisions_or_departures=len(bad), ok=bool(ok))
    return res


def stop_launch(proc: subprocess.Popen, timeout_s: float = 20.0) -> None:
    """Stop a ``vinenav up`` started in its own process group: SIGTERM, then SIGKILL."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=timeout_s)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def table(rows: list[dict]) -> str:
    w0 = max(len(r["fault"]) for r in rows) + 2
    w1 = max(len(r["expected"]) for r in rows) + 2
    lines = [f"{'fault':<{w0}}{'expected':<{w1}}{'stop latency':>13}  {'ok':<4}observed"]
    for r in rows:
        lat = "-" if r.get("stop_latency_ms") is None else f"{r['stop_latency_ms']:.0f} ms"
        lines.append(f"{r['fault']:<{w0}}{r['expected']:<{w1}}{lat:>13}  {'yes' if r.get('ok') else 'NO':<4}"
                     f"{r.get('observed', '')}")
    return "\n".join(lines)


def main(out: str = "runs/faults", only: list[str] | None = None, seconds: float = 45.0) -> int:
    root = Path(out)
    exact = [f for f in FAULTS if only and f.name.lower() in {o.lower() for o in only}]
    chosen = exact or [f for f in FAULTS if not only or any(o.lower() in f.name.lower() for o in only)]
    if not chosen:
        print(f"vinenav faults: no fault matches {only}; faults: {', '.join(f.name for f in FAULTS)}", file=sys.stderr)
        return 2
    rows = []
    for k, f in enumerate(chosen, 1):
        print(f"[{k}/{len(chosen)}] {f.name} (expected: {f.expected})", flush=True)
        r = run_fault(f, root / re.sub(r"[^a-z0-9]+", "-", f.name.lower()).strip("-"), f.seconds or seconds)
        rows.append(r)
        print(f"  -> {'ok' if r.get('ok') else 'NOT as expected'}: {r.get('observed')}"
              + (f", stop latency {r['stop_latency_ms']} ms" if r.get("stop_latency_ms") is not None else ""),
              flush=True)
    print()
    print(table(rows))
    root.mkdir(parents=True, exist_ok=True)
    (root / "faults.json").write_text(json.dumps(rows, indent=1))
    print(f"\n{sum(r.get('ok', False) for r in rows)}/{len(rows)} as expected; results {root / 'faults.json'}, "
          f"recordings and launcher logs under {root}/")
    return 0 if all(r.get("ok") for r in rows) else 1


# ---------------------------------------------------------------------------- the command line


def arguments_faults(s: argparse.ArgumentParser) -> None:
    s.add_argument("-o", "--output", default="runs/faults", help="folder for the results and each fault's recording")
    s.add_argument("--only", action="append", help="run the faults whose name contains this (repeatable)")
    s.add_argument("--seconds", type=float, default=45.0, help="sim seconds per fault (the fault strikes at 15 s)")


def run_faults(args: argparse.Namespace) -> int:
    return main(args.output, args.only, args.seconds)
