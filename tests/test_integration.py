"""Several OS processes over real Zenoh on loopback (each test on its own private hub port)."""

import asyncio
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from conftest import ROOT, Lines, vinenav_cmd

from schemas import RGBD_TOPIC, CmdVel, decode
from vinenav.recording.mcapio import read_messages, recording_info
from vinenav.runtime import ZenohBus, open_session

pytestmark = pytest.mark.integration


def test_frames_cross_processes_and_garbage_is_dropped(spawn):
    cam = spawn("camera", "--cams", "front,left", "--size", "64x48", "--rate", "30")
    listener = Lines(spawn("listen", "cams/left/rgbd", "--count", "20"))

    async def main():
        bus = ZenohBus(open_session())
        try:
            sub = bus.subscribe(RGBD_TOPIC, cam="front")
            frames = [await asyncio.wait_for(sub.recv(), 20) for _ in range(5)]
            garbage, _ = bus.raw_publisher("cams/left/rgbd")
            for _ in range(20):
                garbage(b"\x93\x01\x02")
                await asyncio.sleep(0.01)
            return frames
        finally:
            bus.close()

    frames = asyncio.run(main())
    assert all(f.camera == "front" and f.rgb.array().shape == (48, 64, 3) for f in frames)
    assert [f.seq for f in frames] == sorted(f.seq for f in frames)
    assert listener.proc.wait(timeout=30) == 0
    out = listener.text()
    assert "malformed: cams/left/rgbd: payload does not fit RGBD" in out
    assert "received 20 messages on cams/left/rgbd" in out
    assert cam.poll() is None  # the source never noticed


def test_status_lists_live_services(spawn):
    spawn("camera", "--cams", "front", "--size", "32x24")
    deadline = time.monotonic() + 15
    while True:
        out = subprocess.run(vinenav_cmd("status", "--json"), capture_output=True, text=True, timeout=20)
        names = json.loads(out.stdout)["services"]
        if "camera" in names or time.monotonic() > deadline:
            break
    assert names == ["camera"]


def test_status_with_a_config_that_cannot_connect_says_so_without_a_traceback(tmp_path):
    cfg = tmp_path / "client.json5"
    cfg.write_text('{ mode: "client", connect: { endpoints: ["tcp/127.0.0.1:1"] } }')  # nothing listens there
    out = subprocess.run(vinenav_cmd("--zenoh-config", str(cfg), "status"), capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stdout + out.stderr
    assert "vinenav status: cannot open zenoh session: Unable to connect" in out.stderr
    assert "tcp/127.0.0.1:1" in out.stderr and "Traceback" not in out.stderr and ".cargo" not in out.stderr


def test_recorder_killed_with_sigkill_loses_at_most_one_second(spawn, tmp_path):
    out = tmp_path / "kill.mcap"
    spawn("camera", "--cams", "front,back,left,right", "--size", "320x240", "--rate", "15")
    rec = spawn("record", "-o", str(out), "cams/*/rgbd")
    deadline = time.monotonic() + 20
    while (not out.exists() or out.stat().st_size < 2_000_000) and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(2.5)
    killed_ns = time.monotonic_ns()
    os.kill(rec.pid, signal.SIGKILL)
    rec.wait(timeout=10)
    info = recording_info(out)
    assert not info.complete
    assert info.count > 4 * 15 * 2  # at least two seconds of four cameras
    last = max(m.log_time_ns for m in read_messages(out))
    assert (killed_ns - last) / 1e9 <= 1.0
    for key, t in info.topics.items():
        assert 12 <= t.rate_hz <= 18, (key, t.rate_hz)
    # and the CLI reads it
    cli = subprocess.run(vinenav_cmd("info", str(out)), capture_output=True, text=True, timeout=60)
    assert cli.returncode == 0 and "NOT closed cleanly" in cli.stdout and "cams/front/rgbd" in cli.stdout


def _record(spawn, out: Path, seconds: float, *keys: str) -> None:
    rec = spawn("record", "-o", str(out), "--duration", str(seconds), *keys)
    assert rec.wait(timeout=seconds + 30) == 0, rec.stdout.read()


def test_record_then_replay_with_timing_and_filters(spawn, tmp_path, zenoh_env):
    out = tmp_path / "drive.mcap"
    cam = spawn("camera", "--cams", "front,back", "--size", "64x48", "--rate", "20")

    async def publish_cmds():
        bus = ZenohBus(open_session())
        pub = bus.publisher(__import__("schemas", fromlist=["CMD_VEL"]).CMD_VEL)
        try:
            for i in range(60):
                pub.publish(CmdVel(linear_mps=i / 100))
                await asyncio.sleep(0.05)
        finally:
            bus.close()

    rec = spawn("record", "-o", str(out), "--duration", "3", "cams/*/rgbd", "cmd_vel")
    time.sleep(0.3)
    asyncio.run(publish_cmds())
    assert rec.wait(timeout=40) == 0
    cam.kill()
    cam.wait()
    info = recording_info(out)
    assert info.complete and set(info.topics) == {"cams/front/rgbd", "cams/back/rgbd", "cmd_vel"}
    n_front = info.topics["cams/front/rgbd"].count
    assert n_front >= 40

    def replay_into(dst: Path, *replay_args: str, stop=signal.SIGINT):
        """Record while `vinenav replay` runs; (replay result, seconds it took)."""
        rec = spawn("record", "-o", str(dst), "cams/**", "cmd_vel")
        time.sleep(1.0)
        t0 = time.monotonic()
        rp = subprocess.run(vinenav_cmd("replay", str(out), *replay_args), env=zenoh_env,
                            capture_output=True, text=True, timeout=60)
        took = time.monotonic() - t0
        time.sleep(0.5)
        rec.send_signal(stop)
        assert rec.wait(timeout=20) == 0
        return rp, took

    # replay at double speed, only the front camera, into a recorder
    out2 = tmp_path / "replayed.mcap"
    rp, took = replay_into(out2, "--speed", "2", "--only", "cams/front/*")
    assert rp.returncode == 0, rp.stderr
    assert f"published {n_front} messages" in rp.stderr
    span = (info.topics["cams/front/rgbd"].last_ns - info.topics["cams/front/rgbd"].first_ns) / 1e9
    assert span / 2 * 0.8 <= took <= span / 2 + 3.0
    info2 = recording_info(out2)
    assert set(info2.topics) == {"cams/front/rgbd"}
    assert info2.topics["cams/front/rgbd"].count >= n_front * 0.95
    replayed_rate = info2.topics["cams/front/rgbd"].rate_hz
    assert replayed_rate == pytest.approx(2 * info.topics["cams/front/rgbd"].rate_hz, rel=0.2)
    # payloads travel untouched
    orig = [m.payload for m in read_messages(out) if m.key == "cams/front/rgbd"]
    again = [m.payload for m in read_messages(out2)]
    assert again and set(again) <= set(orig)

    # --speed 0 and --skip: as fast as possible, everything but cameras
    out3 = tmp_path / "fast.mcap"
    rp, took = replay_into(out3, "--speed", "0", "--skip", "cams/**", stop=signal.SIGTERM)
    assert rp.returncode == 0 and took < span
    cmds = [decode(m.key, m.payload).linear_mps for m in read_messages(out3)]
    assert cmds == [decode(m.key, m.payload).linear_mps for m in read_messages(out) if m.key == "cmd_vel"]


def test_replay_of_missing_file_and_bad_filter(spawn, tmp_path, zenoh_env):
    r = subprocess.run(vinenav_cmd("replay", str(tmp_path / "none.mcap")), env=zenoh_env, capture_output=True, text=True)
    assert r.returncode == 2 and "no such recording" in r.stderr
    r = subprocess.run(vinenav_cmd("info", str(tmp_path / "none.mcap")), env=zenoh_env, capture_output=True, text=True)
    assert r.returncode == 2 and "no such file" in r.stderr


def test_bus_benchmark_runs_and_reports(zenoh_env):
    """The benchmark's plumbing (numbers are its output, not asserted here)."""
    r = subprocess.run(vinenav_cmd("bench", "bus", "--frames", "20", "--rate", "40", "--seconds", "0.3"), env=zenoh_env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout.strip().splitlines()[-1])
    assert {"bench", "p50_ms", "p99_ms", "fps", "raw_p50_ms", "ratio_p50"} <= set(result)
    assert result["bench"] == "bus" and result["frames_received"] == 20 and result["raw_frames_received"] == 20
    assert result["frame_bytes"] == 640 * 480 * 5
    assert result["shm_frames"] >= 20  # the runtime's frames went through its shared-memory pool


def test_rtk_reference_trial_runs_lockstep_reproducibly_across_processes(tmp_path, zenoh_env):
    """`vinenav navigate --rtk` end to end (sim, RTK navigator, recorder as processes), twice:
    the same trajectory bit for bit, whatever the scheduling."""
    from schemas import SIM_TRUTH, decode

    runs = []
    for i in range(2):
        out = tmp_path / f"rtk{i}"
        r = subprocess.run(vinenav_cmd("navigate", "--rtk", "--vineyard", "rn", "--lanes", "1", "-o", str(out)),
                           env=zenoh_env, capture_output=True, text=True, timeout=240, cwd=ROOT)
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
        (trial,) = [p for p in out.iterdir() if p.is_dir()]
        res = json.loads((trial / "result.json").read_text())
        assert res["completed"] and res["interventions"] == 0 and (trial / "trajectory.png").is_file()
        assert "Positional deviation" in r.stdout  # the Table 2 layout at the end
        runs.append({m.stamp_ns: (m.x_m, m.y_m, m.yaw_rad)
                     for m in (decode(x.key, x.payload) for x in read_messages(trial / "run.mcap") if x.key == SIM_TRUTH.key())})
    # sim/truth may be dropped by a starved transport (it is not a BLOCK topic): compare the
    # true poses at every sim time both recordings hold
    common = runs[0].keys() & runs[1].keys()
    assert len(common) > 15 * 60  # a lane of 70 m takes more than a minute of sim time
    assert len(common) >= 0.9 * min(len(runs[0]), len(runs[1]))
    assert all(runs[0][t] == runs[1][t] for t in common)


@pytest.mark.timeout(400)
def test_demo_end_to_end_on_a_small_vineyard(tmp_path, zenoh_env):
    """`vinenav demo` as a user runs it, on a small vineyard: compose/sim.yaml (sim, perception,
    planner, recorder as processes), two lanes and a switch on cameras alone, then the Table 2
    layout, the plot and the report."""
    import yaml

    spec = tmp_path / "small.yaml"
    spec.write_text(yaml.safe_dump({"preset": "crt", "vine_lines": 5, "line_length_m": 30.0, "ditches": []}))
    out = tmp_path / "demo"
    r = subprocess.run(vinenav_cmd("demo", "--vineyard", str(spec), "--lanes", "1-2", "-o", str(out)), env=zenoh_env,
                       capture_output=True, text=True, timeout=380, cwd=ROOT)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "completed: 2 lanes" in r.stdout and "0 interventions" in r.stdout
    assert "Positional deviation" in r.stdout and "TURN_IN L2" in r.stdout  # the Table, the planner's progress
    ev = json.loads((out / "evaluation.json").read_text())
    assert ev["trials"][0]["interventions"] == 0 and ev["trials"][0]["position_m"]["tracking"]["mean"] < 0.2
    for f in ("trajectory.png", "report.html", "run.mcap"):
        assert (out / f).is_file(), f


def test_a_full_disk_stops_the_recorder_cleanly_and_nothing_else(spawn, tmp_path):
    """The recorder's file may not grow past 3 MB (RLIMIT_FSIZE: the kernel answers EFBIG as a
    full disk would answer ENOSPC): it stops with a message, exit 0, the file reads to its last
    complete record, and the camera goes on publishing."""
    import resource

    out = tmp_path / "full.mcap"
    cam = spawn("camera", "--cams", "front,back", "--size", "320x240", "--rate", "15")
    limit = 3_000_000

    def small_disk():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of being killed
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    env = dict(os.environ)
    r = subprocess.run(vinenav_cmd("record", "-o", str(out), "cams/*/rgbd", "--duration", "60"), env=env,
                       capture_output=True, text=True, timeout=90, preexec_fn=small_disk)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "disk full" in r.stderr and "stopped after" in r.stderr
    info = recording_info(out)
    assert info.count > 10 and out.stat().st_size <= limit
    assert cam.poll() is None  # the robot side is undisturbed
    listen = subprocess.run(vinenav_cmd("listen", "cams/front/rgbd", "--count", "5"), capture_output=True, text=True,
                            timeout=30)
    assert listen.returncode == 0, listen.stderr[-1000:]


def test_large_frames_go_through_shared_memory_and_still_reach_a_peer_without_it(zenoh_env, tmp_path):
    """A publisher writes big frames into Zenoh shared memory itself; a peer with shared memory
    off (as one on another machine) gets the same bytes."""
    import numpy as np
    from _examples import small_rgbd

    from vinenav.runtime import ZenohOptions, shm

    no_shm = tmp_path / "no_shm.json5"
    no_shm.write_text('{mode: "peer", scouting: {multicast: {enabled: false}}, transport: {shared_memory: {enabled: false}}}')
    hub = zenoh_env["VINENAV_ZENOH_HUB"]

    async def main():
        pub_bus = ZenohBus(open_session(ZenohOptions(listen=[hub])))
        with_shm = ZenohBus(open_session(ZenohOptions(connect=[hub])))
        without = ZenohBus(open_session(ZenohOptions(connect=[hub], config_file=str(no_shm))))
        try:
            subs = [b.subscribe(RGBD_TOPIC, cam="front", depth=8) for b in (with_shm, without)]
            pub = pub_bus.publisher(RGBD_TOPIC, cam="front")
            for _ in range(100):
                if pub.matching:
                    break
                await asyncio.sleep(0.05)
            await asyncio.sleep(0.5)  # the second peer's subscription too

            pool = shm.frames()
            before = pool.sent
            sent = []
            for seed in range(4):
                frame = small_rgbd(w=320, h=240, seed=seed)  # 384 KB: big enough for shared memory
                sent.append(frame.rgb.array().copy())
                pub.publish(frame)
                await asyncio.sleep(0.1)
            got = [[(await asyncio.wait_for(s.recv(), 10)) for _ in range(4)] for s in subs]
            return pool.sent - before, sent, got
        finally:
            for b in (pub_bus, with_shm, without):
                b.close()

    through_shm, sent, got = asyncio.run(main())
    assert through_shm == 4
    for frames in got:
        assert [f.seq for f in frames] == [1, 2, 3, 4]
        assert all(np.array_equal(f.rgb.array(), s) for f, s in zip(frames, sent))
