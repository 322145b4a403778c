"""``vinenav soak [--minutes 10]``: four cameras, perception, the planner and a recorder for a
long while in the real-time simulator; is anything growing?

``compose/soak.yaml`` runs the simulator in real time with all four cameras rendered at 15 Hz,
perception on all four, the planner driving the lane sequence, and a recorder of everything
(the four camera streams included). Every 10 s the runner samples each service's resident
memory (RSS) and, from the bus, the control loop:
- each control tick (the simulator's ``clock``, 15 Hz) and the ``cmd_vel`` that answers it: a
  tick is missed when no command follows it within ``RESPONSE_BOUND_S`` (100 ms, a period and a
  half);
- the gaps between consecutive ``cmd_vel`` against 200 ms and the base's 500 ms watchdog, and
  the gaps between clock ticks (the simulator drops a tick's frames rather than fall behind
  real time, and says how many);
- the recorder's count of messages dropped by a full queue;
- from frame to command: for each ``cmd_vel``, the time from the capture stamp of the newest
  frame whose path it used (its ``ref_stamp_ns``, simulation time, put on this machine's clock by
  the clock ticks) to its arrival here: p50, p99 and max.
At the end it prints the RSS of each service at the start and the end and its slope over the
second half (MB/min), the control figures, the recorder's drops; its last line is one JSON object
with ``frame_to_cmd_p99_ms`` and ``max_cmd_gap_ms`` beside the rest; and it writes ``soak.json`` and
``soak.png`` (RSS over time).
The recording is deleted at the end unless ``--keep``: four cameras fill gigabytes.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

GAP_BOUND_S = 0.2
WATCHDOG_S = 0.5  # a gap this long would stop the base (the cmd_vel watchdog)
RESPONSE_BOUND_S = 0.1  # a control tick not answered within this is missed


def _ms(x) -> float | None:
    return round(float(x) * 1e3, 1)


def control_figures(ticks, cmds) -> dict:
    """From arrival times (s) of clock ticks and of cmd_vel: the response to each tick (time to
    the first command after it), ticks missed (no command within ``RESPONSE_BOUND_S``), the gaps
    between commands and between ticks."""
    import numpy as np

    ticks, cmds = np.sort(np.asarray(ticks, float)), np.sort(np.asarray(cmds, float))
    out: dict = {"ticks": int(len(ticks)), "commands": int(len(cmds)), "response_bound_ms": _ms(RESPONSE_BOUND_S),
                 "bound_ms": _ms(GAP_BOUND_S), "watchdog_ms": _ms(WATCHDOG_S)}
    if len(ticks) and len(cmds):
        i = np.searchsorted(cmds, ticks)
        resp = np.where(i < len(cmds), cmds[np.minimum(i, len(cmds) - 1)] - ticks, np.inf)
        answered = resp[np.isfinite(resp)]
        out.update(response_p50_ms=_ms(np.percentile(answered, 50)) if len(answered) else None,
                   response_p99_ms=_ms(np.percentile(answered, 99)) if len(answered) else None,
                   response_max_ms=_ms(answered.max()) if len(answered) else None,
                   missed=int((resp > RESPONSE_BOUND_S).sum()))
    for name, ts in (("gap", cmds), ("tick_gap", ticks)):
        g = np.diff(ts)
        if len(g):
            out.update({f"{name}_p50_ms": _ms(np.percentile(g, 50)), f"{name}_p99_ms": _ms(np.percentile(g, 99)),
                        f"{name}_max_ms": _ms(g.max())})
        top = np.argsort(g)[::-1][:5]
        out[f"largest_{name}s"] = [[round(float(ts[i] - ts[0]), 2), _ms(g[i])] for i in top]  # [s from the first, ms]
        if name == "gap":
            out.update(over_bound=int((g > GAP_BOUND_S).sum()), over_watchdog=int((g > WATCHDOG_S).sum()))
    return out


class _Listener:
    """On the stack's Zenoh: the arrival of each clock tick and ``cmd_vel`` (monotonic s), each
    tick's simulation stamp and each command's frame stamp (``ref_stamp_ns``), and each
    ``nav/state`` (its lane state and active cameras)."""

    def __init__(self, session):
        from schemas import CLOCK, CMD_VEL, NAV_STATE

        self.session, self.ticks, self.cmds = session, [], []
        self.tick_stamps: list[tuple[float, int]] = []  # (arrival, the tick's sim stamp ns)
        self.refs: list[tuple[float, int]] = []  # (arrival, the stamp of the frame the command used)
        self.states: list[tuple[float, str]] = []  # (arrival, "STATE cam,cam")
        self.subs = [session.declare_subscriber(CMD_VEL.key(), lambda s: self._on(CMD_VEL, "ref_stamp_ns", s, self.cmds,
                                                                                 self.refs)),
                     session.declare_subscriber(CLOCK.key(), lambda s: self._on(CLOCK, "stamp_ns", s, self.ticks,
                                                                               self.tick_stamps)),
                     session.declare_subscriber(NAV_STATE.key(), self._on_state)]

    @staticmethod
    def _decoded(topic, sample):
        """The sample's message, or None where it does not decode (it then gives no figure)."""
        from schemas import decode

        try:
            return decode(topic, sample.payload.to_bytes())
        except Exception:  # noqa: BLE001 - any undecodable payload alike
            return None

    def _on_state(self, sample) -> None:
        from schemas import NAV_STATE, LaneState

        msg = self._decoded(NAV_STATE, sample)
        if msg is not None:
            self.states.append((time.monotonic(), f"{LaneState(msg.state).name} {','.join(msg.active_cameras)}"))

    @classmethod
    def _on(cls, topic, stamp_field: str, sample, arrivals: list, stamps: list) -> None:
        now = time.monotonic()
        arrivals.append(now)
        msg = cls._decoded(topic, sample)
        if msg is None:
            return
        stamp = getattr(msg, stamp_field)
        if stamp:
            stamps.append((now, int(stamp)))

    def close(self) -> None:
        for s in self.subs:
            s.undeclare()
        self.session.close()


def frame_to_cmd(refs, tick_stamps, states=()) -> dict:
    """Each command's time from the capture of the frame whose path it used (its ``ref_stamp_ns``,
    simulation time) to its arrival here: p50, p99 and max in ms (``frame_to_cmd_*``). Simulation
    time runs with the wall clock in real time; its offset to this machine's monotonic clock is
    the least delayed clock tick's (arrival minus stamp: the offset plus that tick's delivery,
    under a millisecond on loopback). With the ``nav/state`` arrivals ``(t, "STATE cams")``, the
    same per state the command came in (``frame_to_cmd_by_state``: where the tail is)."""
    import bisect

    import numpy as np

    if not len(refs) or not len(tick_stamps):
        return {"frame_to_cmd_n": 0}
    offset = min(t - s / 1e9 for t, s in tick_stamps)
    lat = np.array([t - (r / 1e9 + offset) for t, r in refs])
    out = {"frame_to_cmd_n": int(len(lat)), "frame_to_cmd_p50_ms": _ms(np.percentile(lat, 50)),
           "frame_to_cmd_p99_ms": _ms(np.percentile(lat, 99)), "frame_to_cmd_max_ms": _ms(lat.max())}
    if states:
        at = [t for t, _ in states]
        groups: dict[str, list[float]] = {}
        for (t, _), x in zip(refs, lat):
            i = bisect.bisect_right(at, t) - 1
            groups.setdefault(states[i][1] if i >= 0 else "before any state", []).append(x)
        tail = float(np.percentile(lat, 99))
        out["frame_to_cmd_by_state"] = {
            k: {"n": len(v), "p50_ms": _ms(np.percentile(v, 50)), "p99_ms": _ms(np.percentile(v, 99)),
                "max_ms": _ms(max(v)), "over_p99": int(sum(x > tail for x in v))}
            for k, v in sorted(groups.items(), key=lambda kv: -len(kv[1]))}
    return out


def main(minutes: float = 10.0, out: str = "runs/soak", size: str = "320x240", keep: bool = False) -> int:
    import psutil

    from vinenav.experiments.faults import stop_launch
    from vinenav.launcher.run import find_compose
    from vinenav.runtime import ZenohOptions, free_local_endpoint, open_session

    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    hub = free_local_endpoint()
    seconds = minutes * 60
    env = dict(os.environ, SOAK_OUT=str(root), SOAK_SECONDS=f"{seconds + 30:.0f}", SOAK_SIZE=size,
               VINENAV_ZENOH_HUB=hub, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "vinenav", "up", str(find_compose("soak.yaml"))], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    pids: dict[str, int] = {}
    drops = [0]
    frames_dropped = [0]

    def reader():
        with open(root / "launcher.log", "w") as logf:
            for line in proc.stdout:
                logf.write(line)
                m = re.match(r"(\w+)\s*\| \[vinenav up\] started \(pid (\d+)", line)
                if m:
                    pids[m.group(1)] = int(m.group(2))
                m = re.search(r"recorder.*?(\d+) dropped", line)
                if m:
                    drops[0] = int(m.group(1))
                m = re.search(r"frames of (\d+) ticks dropped", line)
                if m:
                    frames_dropped[0] = int(m.group(1))

    threading.Thread(target=reader, daemon=True).start()
    listen = _Listener(open_session(ZenohOptions(hub=hub)))
    samples: list[dict] = []
    t0 = time.monotonic()
    try:
        print(f"soak: {minutes:g} min, four cameras at 15 Hz ({size}), perception, planner, recorder", flush=True)
        while time.monotonic() - t0 < seconds + 20:
            time.sleep(10)
            row = {"t_s": round(time.monotonic() - t0, 1), "recorder_dropped": drops[0]}
            for name, pid in list(pids.items()):
                try:
                    row[name] = round(psutil.Process(pid).memory_info().rss / 1e6, 1)
                except psutil.Error:
                    pass
            samples.append(row)
            print(f"  t={row['t_s']:5.0f} s  " + "  ".join(f"{k} {v} MB" for k, v in row.items()
                                                         if k not in ("t_s", "recorder_dropped"))
                  + f"  recorder drops {drops[0]}", flush=True)
    finally:
        listen.close()
        stop_launch(proc)
    # skip the first 30 s (start-up, model loading)
    t_stop = t0 + seconds + 20  # the stack is being stopped after this
    control = control_figures([t for t in listen.ticks if t0 + 30 < t < t_stop],
                              [t for t in listen.cmds if t0 + 30 < t < t_stop + 1])
    control["sim_ticks_frames_dropped"] = frames_dropped[0]
    control.update(frame_to_cmd([(t, r) for t, r in listen.refs if t0 + 30 < t < t_stop], listen.tick_stamps,
                                listen.states))
    services = sorted({k for r in samples for k in r if k not in ("t_s", "recorder_dropped", "prepare")})
    rss = rss_figures(samples, services)
    report = {"minutes": minutes, "size": size, "rss": rss, "samples": samples,
              "control": control,
              "recorder_dropped": drops[0]}
    (root / "soak.json").write_text(json.dumps(report, indent=1))
    _plot(samples, services, root / "soak.png")
    if not keep and (root / "run.mcap").exists():
        size_gb = (root / "run.mcap").stat().st_size / 1e9
        (root / "run.mcap").unlink()
        report["recording_gb"] = round(size_gb, 2)
    _say(report)
    return 0


def rss_figures(samples: list[dict], services: list[str]) -> dict:
    """Per service: resident memory at the start and the end, and its slope over the second half."""
    import numpy as np

    rss = {}
    for name in services:
        pts = [(r["t_s"], r[name]) for r in samples if name in r]
        if len(pts) < 4:
            continue
        t, m = np.array(pts).T
        half = t >= t[len(t) // 2]
        slope = float(np.polyfit(t[half] / 60, m[half], 1)[0]) if half.sum() >= 2 else 0.0
        rss[name] = {"start_mb": float(m[min(3, len(m) - 1)]), "end_mb": float(m[-1]), "slope_mb_per_min": round(slope, 2)}
    return rss


def _say(report: dict) -> None:
    print()
    for name, r in report["rss"].items():
        print(f"{name:<11} RSS {r['start_mb']:7.1f} -> {r['end_mb']:7.1f} MB, second half {r['slope_mb_per_min']:+.2f} MB/min")
    c = report["control"]
    print(f"control: {c['ticks']} ticks, {c['commands']} commands; response p50 {c.get('response_p50_ms')} ms, "
          f"p99 {c.get('response_p99_ms')} ms, max {c.get('response_max_ms')} ms, {c.get('missed')} ticks missed "
          f"(not answered within {c['response_bound_ms']:.0f} ms)")
    print(f"         command gaps p50 {c.get('gap_p50_ms')} ms, p99 {c.get('gap_p99_ms')} ms, max {c.get('gap_max_ms')} ms, "
          f"{c['over_bound']} over {c['bound_ms']:.0f} ms, {c['over_watchdog']} over the {c['watchdog_ms']:.0f} ms "
          f"watchdog; clock tick gaps p99 {c.get('tick_gap_p99_ms')} ms, max {c.get('tick_gap_max_ms')} ms "
          f"(frames of {c['sim_ticks_frames_dropped']} ticks dropped to keep real time)")
    print(f"frame to command: p50 {c.get('frame_to_cmd_p50_ms')} ms, p99 {c.get('frame_to_cmd_p99_ms')} ms, max "
          f"{c.get('frame_to_cmd_max_ms')} ms over {c['frame_to_cmd_n']} commands (from the capture stamp of the frame "
          f"whose path a command used to its arrival)")
    for state, f in c.get("frame_to_cmd_by_state", {}).items():
        print(f"  {state:<28} {f['n']:6d} commands: p50 {f['p50_ms']} ms, p99 {f['p99_ms']} ms, max {f['max_ms']} ms, "
              f"{f['over_p99']} over the run's p99")
    print(f"recorder dropped {report['recorder_dropped']} messages")
    print(json.dumps({"bench": "soak", **{k: v for k, v in report.items() if k != "samples"},
                      "frame_to_cmd_p99_ms": c.get("frame_to_cmd_p99_ms"), "max_cmd_gap_ms": c.get("gap_max_ms")}))


def _plot(samples, services, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.5), dpi=110)
    for name in services:
        pts = [(r["t_s"] / 60, r[name]) for r in samples if name in r]
        if pts:
            t, m = zip(*pts)
            ax.plot(t, m, label=name)
    ax.set_xlabel("minutes")
    ax.set_ylabel("RSS (MB)")
    ax.set_title("soak: resident memory per service")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png)
    plt.close(fig)


# ---------------------------------------------------------------------------- the command line


def arguments_soak(s: argparse.ArgumentParser) -> None:
    s.add_argument("--minutes", type=float, default=10.0)
    s.add_argument("-o", "--output", default="runs/soak")
    s.add_argument("--size", default="320x240", help="camera WIDTHxHEIGHT")
    s.add_argument("--keep", action="store_true", help="keep the recording (gigabytes)")


def run_soak(args: argparse.Namespace) -> int:
    return main(args.minutes, args.output, args.size, args.keep)
