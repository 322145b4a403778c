import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def pytest_collection_finish(session):
    """Stacks that run perception (integration tests) start with the packaged weights in 8 bits,
    which are quantized once per machine on first use (about 25 s, then cached): done here, before
    the first of them, so that no single test's time limit pays for it."""
    if any(item.get_closest_marker("integration") for item in session.items):
        from vinenav.model.infer import PathModel

        PathModel(None, "int8")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def zenoh_env(monkeypatch) -> dict[str, str]:
    """An isolated local Zenoh network: a private hub port for this test's processes."""
    hub = f"tcp/127.0.0.1:{free_port()}"
    monkeypatch.setenv("VINENAV_ZENOH_HUB", hub)
    for k in ("VINENAV_ZENOH_CONNECT", "VINENAV_ZENOH_LISTEN", "VINENAV_ZENOH_CONFIG", "VINENAV_ZENOH_GATEWAY"):
        monkeypatch.delenv(k, raising=False)
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def vinenav_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "vinenav", *args]


@pytest.fixture
def spawn(zenoh_env):
    """Start vinenav processes on the test's private network; all are killed at teardown."""
    procs: list[subprocess.Popen] = []

    def start(*args: str, **kw) -> subprocess.Popen:
        p = subprocess.Popen(vinenav_cmd(*args), env=kw.pop("env", zenoh_env), stdout=kw.pop("stdout", subprocess.PIPE),
                             stderr=kw.pop("stderr", subprocess.STDOUT), text=True, start_new_session=True, **kw)
        procs.append(p)
        return p

    yield start
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.wait(timeout=10)


class Lines:
    """Collects a process's output lines on a thread; ``wait_for`` blocks until a regex matches."""

    def __init__(self, proc: subprocess.Popen):
        import re
        import threading

        self.proc = proc
        self.lines: list[str] = []
        self._re = re
        self._cv = threading.Condition()
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self._cv:
                self.lines.append(line.rstrip("\n"))
                self._cv.notify_all()
        with self._cv:
            self._cv.notify_all()

    def wait_for(self, pattern: str, timeout: float = 20.0, start: int = 0):
        import time

        rx = self._re.compile(pattern)
        deadline = time.monotonic() + timeout
        with self._cv:
            while True:
                for i, line in enumerate(self.lines[start:], start):
                    m = rx.search(line)
                    if m:
                        return i, m
                left = deadline - time.monotonic()
                if left <= 0 or (self.proc.poll() is not None and not self._t.is_alive()):
                    raise AssertionError(f"no line matching {pattern!r}; output:\n" + "\n".join(self.lines[-40:]))
                self._cv.wait(min(left, 0.2))

    def text(self) -> str:
        self._t.join(timeout=5)
        return "\n".join(self.lines)


def pytest_addoption(parser):
    parser.addoption("--update-references", action="store_true",
                     help="process replay: write the outputs as the new references (vinenav/data/replay/reference.json)")
