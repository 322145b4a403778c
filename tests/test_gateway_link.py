"""The robot's stack behind its gateway, across processes as on the robot: the gateway (``vinenav
gateway``) and two of the robot's services (plain vinenav sessions on the hub) started in either
order. The services hear each other, the base station watches over mutual TLS, its stop reaches
the services, and what it may not send reaches nobody. (One process's sessions hear each other
even where separate processes do not: these run as processes.)"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest
import zenoh
from conftest import free_port, vinenav_cmd

from schemas import DGPS, ESTOP, ODOM, PATH
from vinenav.runtime.security import certs, client_profile

# a robot-side service: publishes odom for a while, counts what it hears on the other keys
SERVICE = """
import sys, time, json
from vinenav.runtime import open_session
role, seconds = sys.argv[1], float(sys.argv[2])
s = open_session()
got = {}

def seen(k, x):
    got[k] = got.get(k, 0) + 1
    if x.payload.to_bytes() == b"forged":
        got["forged " + k] = got.get("forged " + k, 0) + 1

subs = [s.declare_subscriber(k, lambda x, k=k: seen(k, x)) for k in ("odom", "estop", "path/front", "gps/dgps")]
subs.append(s.liveliness().declare_subscriber("health/*", lambda x: got.__setitem__(str(x.key_expr), 1)))
t0 = time.time()
while time.time() - t0 < seconds:
    if role == "talker":
        s.put("odom", b"x")
    time.sleep(0.1)
print(json.dumps(got), flush=True)
s.close()
"""


def _service(role: str, seconds: float, env: dict) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", SERVICE, role, str(seconds)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)


@pytest.mark.integration
@pytest.mark.parametrize("gateway_first", [True, False], ids=["gateway-first", "stack-first"])
def test_the_stack_behind_the_gateway_in_either_order(tmp_path, gateway_first):
    d = tmp_path / "certs"
    local, tls = f"tcp/127.0.0.1:{free_port()}", free_port()
    certs(str(d), ["127.0.0.1"], tls_port=tls, local=local)
    env = dict(os.environ, VINENAV_ZENOH_HUB=f"tcp/127.0.0.1:{free_port()}", VINENAV_ZENOH_GATEWAY=local)
    procs = []

    def gateway():
        procs.append(subprocess.Popen(vinenav_cmd("gateway", "--profile", str(d / "robot.json5")), env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        time.sleep(1.5)

    try:
        if gateway_first:
            gateway()
        listener, talker = _service("listener", 9, env), _service("talker", 8.5, env)
        time.sleep(1.0)
        if not gateway_first:
            gateway()
        station = zenoh.open(zenoh.Config.from_json5(json.dumps(client_profile(d, "basestation", f"tls/127.0.0.1:{tls}"))))
        seen = [0]
        sub = station.declare_subscriber(ODOM.key(), lambda s: seen.__setitem__(0, seen[0] + 1))
        time.sleep(1.5)
        token = station.liveliness().declare_token("health/planner")
        for _ in range(10):
            station.put(ESTOP.key(), b"stop")
            for key in (PATH.key(cam="front"), ODOM.key(), DGPS.key()):
                station.put(key, b"forged")
            time.sleep(0.05)
        time.sleep(1.0)
        token.undeclare()
        sub.undeclare()
        station.close()
        heard = json.loads(listener.communicate(timeout=20)[0].strip().splitlines()[-1])
        talker.wait(timeout=20)
    finally:
        for p in procs:
            p.terminate()
            p.wait(timeout=10)
    assert heard.get("odom", 0) >= 60  # the robot's services hear each other (10 Hz for about 7 s)
    assert seen[0] >= 10  # the base station watches
    assert heard.get("estop", 0) == 10  # its stop reaches the robot's services
    # what it may not send reaches nobody: a path, odometry, a fix, a service's liveliness
    assert heard.get("path/front", 0) == heard.get("gps/dgps", 0) == heard.get("forged odom", 0) == 0
    assert "health/planner" not in heard
