"""``vinenav up compose/FILE.yaml``: each service its own OS process.

- starts services in ``depends_on`` order (``service_healthy`` waits for the dependency's
  liveliness token ``health/<name>``);
- prefixes every line a service prints with its name;
- says, every ``WAITING_SAY_S`` while a service waits for a dependency to be healthy, why that
  one is not: not started, started without a health token yet, or exiting and restarting (with
  its exit code and the last line it printed);
- restarts per ``restart:`` with exponential backoff (0.5 s doubling to 10 s, reset after 10 s
  of healthy running);
- on Ctrl-C / SIGTERM sends SIGTERM to every service at once and SIGKILL to whatever is left
  after the grace period, so everything is down within 2 s;
- children get PR_SET_PDEATHSIG, so a launcher killed with SIGKILL takes its services with it.

The launcher holds a Zenoh session for the whole run: as the longest-lived process it keeps the
local hub endpoint, and it is how it sees liveliness.
"""

from __future__ import annotations

import argparse
import asyncio
import ctypes
import logging
import os
import signal
import sys
from dataclasses import dataclass, field
from pathlib import Path

from vinenav.launcher.compose import ComposeFile, ServiceSpec
from vinenav.runtime import ZenohBus, ZenohOptions, open_session

log = logging.getLogger("vinenav.up")

GRACE_S = 1.5
BACKOFF_START_S = 0.5
BACKOFF_MAX_S = 10.0
STABLE_S = 10.0
HEALTHY_TIMEOUT_S = 60.0
WAITING_SAY_S = 5.0

_COLOURS = ["36", "33", "35", "32", "34", "31", "96", "93", "95", "92"]


def _pdeathsig() -> None:
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


@dataclass
class ServiceState:
    name: str
    spec: ServiceSpec
    proc: asyncio.subprocess.Process | None = None
    starts: int = 0
    last_code: int | None = None
    last_line: str = ""  # the last line it printed
    started: asyncio.Event = field(default_factory=asyncio.Event)
    ended: asyncio.Event = field(default_factory=asyncio.Event)


class Launcher:
    def __init__(self, compose: ComposeFile, compose_dir: Path, abort_on_exit: bool = False,
                 zenoh: ZenohOptions | None = None, out=None):
        self.compose = compose
        self.compose_dir = compose_dir
        self.abort_on_exit = abort_on_exit
        self.zenoh = zenoh or ZenohOptions.from_env()
        self.out = out or sys.stdout
        self.states = {n: ServiceState(n, s) for n, s in compose.services.items()}
        self.width = max(len(n) for n in compose.services)
        self.colour = getattr(self.out, "isatty", lambda: False)() and not os.environ.get("NO_COLOR")
        self._stopping = asyncio.Event()
        self.exit_code = 0
        self.bus: ZenohBus | None = None

    # ------------------------------------------------------------ output
    def _prefix(self, name: str) -> str:
        tag = f"{name:<{self.width}} | "
        if self.colour:
            c = _COLOURS[list(self.states).index(name) % len(_COLOURS)] if name in self.states else "0"
            return f"\x1b[{c}m{tag}\x1b[0m"
        return tag

    def say(self, name: str, line: str) -> None:
        self.out.write(self._prefix(name) + line + "\n")
        self.out.flush()

    # ------------------------------------------------------------ processes
    def _env(self, st: ServiceState) -> dict[str, str]:
        env = dict(os.environ)
        env.update(self.zenoh.to_env())
        env.update(st.spec.environment)
        env["VINENAV_SERVICE_NAME"] = st.name
        env["PYTHONUNBUFFERED"] = "1"
        bindir = str(Path(sys.executable).parent)
        env["PATH"] = bindir + os.pathsep + env.get("PATH", "")
        return env

    async def _spawn(self, st: ServiceState) -> asyncio.subprocess.Process:
        cwd = self.compose_dir / st.spec.working_dir if st.spec.working_dir else None
        return await asyncio.create_subprocess_exec(
            *st.spec.command, env=self._env(st), cwd=cwd, stdin=asyncio.subprocess.DEVNULL,
            stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT,
            start_new_session=True, preexec_fn=_pdeathsig)

    async def _pump(self, st: ServiceState, proc: asyncio.subprocess.Process) -> None:
        assert proc.stdout is not None
        while True:
            try:
                line = await proc.stdout.readline()
            except ValueError:  # a line longer than the stream limit: print what we have
                line = await proc.stdout.read(65536)
            if not line:
                return
            text = line.decode(errors="replace").rstrip("\n")
            if text.strip():
                st.last_line = text.strip()
            self.say(st.name, text)

    def _why_not_healthy(self, name: str) -> str:
        dep = self.states[name]
        if dep.proc is None:
            return "not started yet" + (": it waits for " + ", ".join(dep.spec.depends_on) if dep.spec.depends_on else "")
        if dep.proc.returncode is None and dep.starts <= 1:
            return f"running (pid {dep.proc.pid}) but no health token yet"
        said = f": {dep.last_line[:160]!r}" if dep.last_line else ""
        return f"started {dep.starts} times, last exit code {dep.last_code}{said}"

    async def _wait_healthy(self, name: str, waiter: str = "") -> None:
        assert self.bus is not None
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        deadline, next_say = t0 + HEALTHY_TIMEOUT_S, t0 + WAITING_SAY_S
        while name not in await self.bus.live_services(0.3):
            if self._stopping.is_set():
                return
            if loop.time() > deadline:
                raise TimeoutError(f"{name} did not become healthy within {HEALTHY_TIMEOUT_S:.0f} s "
                                   f"({self._why_not_healthy(name)})")
            if waiter and loop.time() >= next_say:
                next_say += WAITING_SAY_S
                self.say(waiter, f"[vinenav up] waiting {loop.time() - t0:.0f} s for {name} to be healthy: "
                                 f"{self._why_not_healthy(name)}")
            await asyncio.sleep(0.1)

    async def _supervise(self, st: ServiceState) -> None:
        for dep, cond in st.spec.depends_on.items():
            await self.states[dep].started.wait()
            if cond.condition == "service_healthy":
                try:
                    await self._wait_healthy(dep, st.name)
                except TimeoutError as e:  # said now, not when the rest of the launch ends
                    self.say(st.name, f"[vinenav up] not started: {e}")
                    st.ended.set()
                    return
            elif cond.condition == "service_completed_successfully":
                await self.states[dep].ended.wait()
                if self.states[dep].last_code != 0:
                    self.say(st.name, f"[vinenav up] not started: {dep} did not complete successfully")
                    st.ended.set()
                    return
        policy, max_retries = st.spec.restart_policy
        failures = 0
        backoff = BACKOFF_START_S
        loop = asyncio.get_running_loop()
        while not self._stopping.is_set():
            try:
                proc = await self._spawn(st)
            except OSError as e:
                self.say(st.name, f"[vinenav up] cannot start {st.spec.command[0]!r}: {e}")
                st.last_code = 127
                st.started.set()
                break
            st.proc = proc
            st.starts += 1
            st.started.set()
            t0 = loop.time()
            self.say(st.name, f"[vinenav up] started (pid {proc.pid}{', restart %d' % (st.starts - 1) if st.starts > 1 else ''})")
            await self._pump(st, proc)
            code = await proc.wait()
            st.last_code = code
            if self._stopping.is_set():
                break
            ran = loop.time() - t0
            how = f"exit code {code}" if code >= 0 else f"signal {signal.Signals(-code).name}"
            restart = policy in ("always", "unless-stopped") or (policy == "on-failure" and code != 0)
            if restart and policy == "on-failure" and max_retries is not None and failures >= max_retries:
                restart = False
            if not restart:
                self.say(st.name, f"[vinenav up] exited ({how})")
                break
            failures += 1
            if ran >= STABLE_S:
                backoff = BACKOFF_START_S
            self.say(st.name, f"[vinenav up] exited ({how}); restarting in {backoff:.1f} s")
            try:
                await asyncio.wait_for(self._stopping.wait(), backoff)
            except TimeoutError:
                pass
            backoff = min(backoff * 2, BACKOFF_MAX_S)
        st.ended.set()
        one_shot = any(other.spec.depends_on.get(st.name) is not None
                       and other.spec.depends_on[st.name].condition == "service_completed_successfully"
                       for other in self.states.values()) and st.last_code == 0
        if self.abort_on_exit and not self._stopping.is_set() and not one_shot:
            self.exit_code = st.last_code if st.last_code and st.last_code > 0 else self.exit_code
            self._stopping.set()

    async def _stop_all(self) -> None:
        live = [st for st in self.states.values() if st.proc is not None and st.proc.returncode is None]
        for st in live:
            try:
                os.killpg(st.proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        if not live:
            return
        done, pending = await asyncio.wait([asyncio.create_task(st.proc.wait()) for st in live], timeout=GRACE_S)
        for st in live:
            if st.proc.returncode is None:
                self.say(st.name, f"[vinenav up] did not stop within {GRACE_S} s: killed")
                try:
                    os.killpg(st.proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        if pending:
            await asyncio.wait(pending, timeout=0.4)

    async def run(self) -> int:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, self._stopping.set)
        self.bus = ZenohBus(open_session(self.zenoh))
        tasks = [asyncio.create_task(self._supervise(self.states[n]), name=n) for n in self.compose.start_order()]
        all_done = asyncio.gather(*tasks, return_exceptions=True)
        stop = asyncio.create_task(self._stopping.wait())
        await asyncio.wait([all_done, stop], return_when=asyncio.FIRST_COMPLETED)
        if all_done.done():
            for t, r in zip(tasks, all_done.result()):
                if isinstance(r, Exception):
                    self.say(t.get_name(), f"[vinenav up] {r}")
                    self.exit_code = 1
        self._stopping.set()
        await self._stop_all()
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        stop.cancel()
        self.bus.close()
        codes = {n: st.last_code for n, st in self.states.items()}
        summary = ", ".join(f"{n}: {c if c is not None else 'not started'}" for n, c in codes.items())
        self.out.write(f"[vinenav up] all services stopped ({summary})\n")
        self.out.flush()
        if not self.exit_code and all(st.ended.is_set() for st in self.states.values()):
            failed = [c for c in codes.values() if c]
            self.exit_code = max((c for c in failed if c > 0), default=0) if failed else 0
        return self.exit_code


def up(path: str, abort_on_exit: bool = False, profiles: list[str] | None = None, env_file: str | None = None) -> int:
    from vinenav.launcher.compose import ComposeError, load_compose, read_env_file

    try:
        if env_file:  # as docker compose: what the shell sets wins over the file
            for name, value in read_env_file(env_file).items():
                os.environ.setdefault(name, value)
        compose = load_compose(path, profiles=profiles)
    except ComposeError as e:
        print(f"vinenav up: {e}", file=sys.stderr)
        return 2
    return asyncio.run(Launcher(compose, Path(path).resolve().parent, abort_on_exit).run())


# ---------------------------------------------------------------------------- the command line


def arguments_up(s: argparse.ArgumentParser) -> None:
    s.add_argument("compose", help="compose/FILE.yaml")
    s.add_argument("--abort-on-exit", action="store_true", help="stop everything when one service exits for good")
    s.add_argument("--profile", action="append", metavar="NAME", help="also run the services of this profile "
                   "(repeatable; default: COMPOSE_PROFILES); services without profiles always run")
    s.add_argument("--env-file", metavar="FILE", help="NAME=value lines for the file's variables (the shell's win)")


def run_up(args: argparse.Namespace) -> int:
    return up(args.compose, args.abort_on_exit, args.profile, args.env_file)
