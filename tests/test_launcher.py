"""``vinenav up`` as a user runs it: real processes, real Zenoh, signals."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest
from conftest import ROOT, Lines, vinenav_cmd

pytestmark = pytest.mark.integration


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def test_up_prefixes_restarts_and_stops_within_two_seconds(spawn, zenoh_env):
    up = spawn("up", str(ROOT / "compose" / "selftest.yaml"))
    out = Lines(up)
    _, m = out.wait_for(r"^camera +\| \[vinenav up\] started \(pid (\d+)\)")
    cam_pid = int(m.group(1))
    _, m = out.wait_for(r"^listener \| \[vinenav up\] started \(pid (\d+)\)")
    listener_pid = int(m.group(1))
    out.wait_for(r"^listener \| cams/front/rgbd 1\d\.\d Hz")  # prefixed output of a running service

    # status sees both services through their liveliness tokens
    deadline = time.monotonic() + 10
    while True:
        names = json.loads(subprocess.run(vinenav_cmd("status", "--json"), env=zenoh_env, capture_output=True,
                                          text=True, timeout=20).stdout)["services"]
        if names == ["camera", "listener"] or time.monotonic() > deadline:
            break
    assert names == ["camera", "listener"]

    # a crashed service is restarted per its policy (restart: always)
    n = len(out.lines)
    os.kill(cam_pid, signal.SIGKILL)
    out.wait_for(r"^camera +\| \[vinenav up\] exited \(signal SIGKILL\); restarting in 0\.5 s", start=n)
    _, m = out.wait_for(r"^camera +\| \[vinenav up\] started \(pid (\d+), restart 1\)", start=n)
    new_cam = int(m.group(1))
    out.wait_for(r"^listener \| cams/front/rgbd 1\d\.\d Hz", start=len(out.lines))

    # SIGTERM stops everything within 2 s
    t0 = time.monotonic()
    up.send_signal(signal.SIGTERM)
    code = up.wait(timeout=10)
    took = time.monotonic() - t0
    assert took < 2.0, took
    assert code == 0
    assert not alive(new_cam) and not alive(listener_pid)
    assert "all services stopped" in out.text()


def test_up_ctrl_c_with_a_stubborn_service(tmp_path, spawn):
    compose = tmp_path / "stubborn.yaml"
    compose.write_text(f"""
services:
  stubborn:
    command: ["{sys.executable}", "-c", "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); print('ready', flush=True); time.sleep(60)"]
""")
    up = spawn("up", str(compose))
    out = Lines(up)
    out.wait_for(r"stubborn \| ready")
    t0 = time.monotonic()
    up.send_signal(signal.SIGINT)
    up.wait(timeout=10)
    assert time.monotonic() - t0 < 2.0
    assert "did not stop within 1.5 s: killed" in out.text()


def test_on_failure_restarts_with_backoff_then_gives_up(tmp_path, spawn):
    compose = tmp_path / "flaky.yaml"
    compose.write_text(f"""
services:
  flaky:
    command: ["{sys.executable}", "-c", "print('trying'); raise SystemExit(3)"]
    restart: on-failure:2
""")
    up = spawn("up", str(compose))
    assert up.wait(timeout=30) == 3
    text = Lines(up).text()
    assert text.count("flaky | trying") == 3
    assert "exited (exit code 3); restarting in 0.5 s" in text
    assert "exited (exit code 3); restarting in 1.0 s" in text
    assert re.search(r"flaky \| \[vinenav up\] exited \(exit code 3\)$", text, re.M)


def test_abort_on_exit_stops_the_rest(tmp_path, spawn):
    compose = tmp_path / "job.yaml"
    compose.write_text(f"""
services:
  forever:
    command: ["{sys.executable}", "-c", "import time; time.sleep(60)"]
  job:
    command: ["{sys.executable}", "-c", "print('done')"]
    depends_on: [forever]
""")
    t0 = time.monotonic()
    up = spawn("up", str(compose), "--abort-on-exit")
    assert up.wait(timeout=30) == 0
    assert time.monotonic() - t0 < 10
    assert "job     | done" in Lines(up).text()


def test_broken_compose_fails_at_start_naming_service_and_field(tmp_path, zenoh_env):
    bad = tmp_path / "bad.yaml"
    bad.write_text("services:\n  planner:\n    command: vinenav listen cmd_vel\n    restart: sometimes\n")
    r = subprocess.run(vinenav_cmd("up", str(bad)), env=zenoh_env, capture_output=True, text=True, timeout=30)
    assert r.returncode == 2
    assert f"{bad}: service 'planner', field 'restart'" in r.stderr


def test_unknown_executable_is_reported(tmp_path, spawn):
    compose = tmp_path / "typo.yaml"
    compose.write_text("services:\n  cam:\n    command: vinenav-camera-typo --rate 5\n")
    up = spawn("up", str(compose))
    assert up.wait(timeout=30) != 0
    assert "cannot start 'vinenav-camera-typo'" in Lines(up).text()


def test_service_completed_successfully_orders_a_one_shot_job(tmp_path, spawn):
    marker = tmp_path / "prepared"
    compose = tmp_path / "prep.yaml"
    compose.write_text(f"""
services:
  prepare:
    command: ["{sys.executable}", "-c", "import pathlib; pathlib.Path('{marker}').write_text('x'); print('prepared')"]
  main:
    command: ["{sys.executable}", "-c", "import pathlib; print('saw', pathlib.Path('{marker}').exists())"]
    depends_on:
      prepare: {{condition: service_completed_successfully}}
  never:
    command: ["{sys.executable}", "-c", "print('should not run')"]
    depends_on:
      broken: {{condition: service_completed_successfully}}
  broken:
    command: ["{sys.executable}", "-c", "raise SystemExit(4)"]
""")
    up = spawn("up", str(compose))
    assert up.wait(timeout=30) == 4  # the failed job's code
    text = Lines(up).text()
    assert "main    | saw True" in text
    assert "never   | [vinenav up] not started: broken did not complete successfully" in text
    assert "should not run" not in text


def test_a_service_waiting_for_one_that_does_not_come_up_is_told_why(tmp_path, spawn):
    """The camera keeps failing (no device): the launcher says, while perception waits for it,
    that it has exited and restarted, with its code and the last line it printed."""
    compose = tmp_path / "nodevice.yaml"
    compose.write_text(f"""
services:
  camera:
    command: ["{sys.executable}", "-c", "print('no RealSense camera found'); raise SystemExit(2)"]
    restart: always
  perception:
    command: ["{sys.executable}", "-c", "print('up')"]
    depends_on:
      camera: {{condition: service_healthy}}
""")
    up = spawn("up", str(compose))
    lines = Lines(up)
    try:
        said = lines.wait_for(r"perception \| \[vinenav up\] waiting \d+ s for camera to be healthy", timeout=20)
    finally:
        up.send_signal(signal.SIGINT)
        up.wait(timeout=10)
    assert said, lines.text()
    assert re.search(r"waiting \d+ s for camera to be healthy: started \d+ times, last exit code 2: "
                     r"'no RealSense camera found'", lines.text())
    assert "perception | up" not in lines.text()


@pytest.mark.slow
def test_the_robot_stack_runs_with_no_hardware(tmp_path, spawn, zenoh_env):
    """``vinenav up compose/robot.yaml --env-file compose/emulated.env`` as a user runs it: every
    robot service comes up on the emulator, the test pattern and the played receiver logs; the
    base reports, the receivers give fixes, and the planner stands, saying why."""
    em = tmp_path / "em"
    env = dict(zenoh_env, HUSKY_PORT=str(tmp_path / "husky"), EMULATED_OUT=str(em),
               FIELD=str(em / "vineyard" / "field.geojson"), RUN_MCAP=str(em / "run.mcap"),
               STATE_FILE=str(em / "state.json"), CAM_SIZE="160x120", CAM_RATE="5")
    up = spawn("up", "compose/robot.yaml", "--env-file", "compose/emulated.env", env=env, cwd=ROOT)
    lines = Lines(up)
    try:
        assert lines.wait_for(r"planner\s+\| \[vinenav up\] started", timeout=120), lines.text()
        time.sleep(6)
        status = subprocess.run(vinenav_cmd("status", "--json"), env=env, capture_output=True, text=True, timeout=30)
        got = {}
        for key in ("odom", "gps/rtk", "gps/dgps", "base/status", "nav/state"):
            r = subprocess.run(vinenav_cmd("listen", key, "--count", "2", "--echo"), env=env, capture_output=True,
                               text=True, timeout=30)
            got[key] = r.stdout
    finally:
        up.send_signal(signal.SIGINT)
        up.wait(timeout=20)
    live = set(json.loads(status.stdout)["services"])
    assert {"base_driver", "gnss", "camera", "perception", "planner"} <= live, status.stdout
    assert all("received 2 messages" in got[k] for k in got), got
    assert '"connected": true' in got["base/status"].replace("'", '"').replace("True", "true")
    assert "no path" in got["nav/state"] or "HELP" in got["nav/state"], got["nav/state"]


def test_a_simulated_job_runs_on_a_bus_of_its_own_unless_the_user_chose_one():
    """demo, navigate and collect (``run_compose``) never join the default hub, where a second
    job's cameras and commands, or a robot's own stack, would share the bus with them."""
    from vinenav.launcher.run import own_bus
    from vinenav.runtime.config import DEFAULT_HUB, ZenohOptions

    env = {"PATH": "/usr/bin"}
    hub = own_bus(env)
    assert hub and hub != DEFAULT_HUB and hub.startswith("tcp/127.0.0.1:")
    opts = ZenohOptions.from_env(env)
    assert opts.hub == hub and not opts.gateway  # every process of the job reads it from its environment
    assert own_bus(env) is None and env["VINENAV_ZENOH_HUB"] == hub  # the job's next trial stays on it
    for chosen in ({"VINENAV_ZENOH_HUB": DEFAULT_HUB}, {"VINENAV_ZENOH_CONNECT": "tcp/10.0.0.2:7447"}):
        env = dict(chosen)
        assert own_bus(env) is None and env == chosen
