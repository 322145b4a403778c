"""``vinenav soak [--minutes 10]``: four cameras, perception, the planner and a recorder for a
long while in the real-time simulator; is anything growing?

``compose/soak.yaml`` runs the simulator in real time with all four cameras rendered at 15 Hz,
perception on all four, the planner driving the lane sequence, and a recorder of everything
(the four camera streams included). Every 10 s the runner samples each service's resident
memory (RSS) and, from the bus, the control loop: the gaps between consecutive ``cmd_vel``
(a missed control tick is a gap over the bound, 200 ms at 15 Hz), and the recorder's count of
messages dropped by a full queue. At the end it prints the RSS of each service at the start and
the end and its slope over the second half (MB/min), the control gaps (p50, p99, max, how many
over the bound), the recorder's drops, and writes ``soak.json`` and ``soak.png`` (RSS over time).
The recording is deleted at the end unless ``--keep``: four cameras fill gigabytes.
"""

from __future__ import annotations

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


def main(minutes: float = 10.0, out: str = "runs/soak", size: str = "320x240", keep: bool = False) -> int:
    import numpy as np
    import psutil

    from .demo import find_compose
    from .faults import _free_port, stop_launch
    from .runtime import ZenohOptions, open_session
    from .schemas import CMD_VEL

    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    hub = f"tcp/127.0.0.1:{_free_port()}"
    seconds = minutes * 60
    env = dict(os.environ, SOAK_OUT=str(root), SOAK_SECONDS=f"{seconds + 30:.0f}", SOAK_SIZE=size,
               VINENAV_ZENOH_HUB=hub, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "vinenav", "up", str(find_compose("soak.yaml"))], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    pids: dict[str, int] = {}
    drops = [0]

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

    threading.Thread(target=reader, daemon=True).start()
    session = open_session(ZenohOptions(hub=hub))
    stamps: list[float] = []
    sub = session.declare_subscriber(CMD_VEL.key(), lambda s: stamps.append(time.monotonic()))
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
        sub.undeclare()
        session.close()
        stop_launch(proc)
    # skip the first 30 s (start-up, model loading)
    st = np.array([t for t in stamps if t - t0 > 30])
    gaps = np.diff(st) if len(st) > 1 else np.zeros(0)
    services = sorted({k for r in samples for k in r if k not in ("t_s", "recorder_dropped", "prepare")})
    rss = {}
    for name in services:
        pts = [(r["t_s"], r[name]) for r in samples if name in r]
        if len(pts) < 4:
            continue
        t, m = np.array(pts).T
        half = t >= t[len(t) // 2]
        slope = float(np.polyfit(t[half] / 60, m[half], 1)[0]) if half.sum() >= 2 else 0.0
        rss[name] = {"start_mb": float(m[min(3, len(m) - 1)]), "end_mb": float(m[-1]), "slope_mb_per_min": round(slope, 2)}
    report = {"minutes": minutes, "size": size, "rss": rss, "samples": samples,
              "control": {"ticks": int(len(st)), "gap_p50_ms": round(float(np.percentile(gaps, 50)) * 1e3, 1) if len(gaps) else None,
                          "gap_p99_ms": round(float(np.percentile(gaps, 99)) * 1e3, 1) if len(gaps) else None,
                          "gap_max_ms": round(float(gaps.max()) * 1e3, 1) if len(gaps) else None,
                          "over_bound": int((gaps > GAP_BOUND_S).sum()), "bound_ms": GAP_BOUND_S * 1e3,
                          "over_watchdog": int((gaps > WATCHDOG_S).sum())},
              "recorder_dropped": drops[0]}
    (root / "soak.json").write_text(json.dumps(report, indent=1))
    _plot(samples, services, root / "soak.png")
    if not keep and (root / "run.mcap").exists():
        size_gb = (root / "run.mcap").stat().st_size / 1e9
        (root / "run.mcap").unlink()
        report["recording_gb"] = round(size_gb, 2)
    print()
    for name, r in rss.items():
        print(f"{name:<11} RSS {r['start_mb']:7.1f} -> {r['end_mb']:7.1f} MB, second half {r['slope_mb_per_min']:+.2f} MB/min")
    c = report["control"]
    print(f"control: {c['ticks']} commands, gaps p50 {c['gap_p50_ms']} ms, p99 {c['gap_p99_ms']} ms, max "
          f"{c['gap_max_ms']} ms, {c['over_bound']} over {c['bound_ms']:.0f} ms, {c['over_watchdog']} over the "
          f"{WATCHDOG_S * 1e3:.0f} ms watchdog; recorder dropped {drops[0]}")
    print(json.dumps({"bench": "soak", **{k: v for k, v in report.items() if k != "samples"}}))
    return 0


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
