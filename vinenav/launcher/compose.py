"""Compose files: docker-compose format, validated before anything starts.

``vinenav up`` honours ``command``, ``environment``, ``restart``, ``depends_on`` (with
``condition: service_started | service_healthy``) and ``working_dir``; keys that only a
container engine uses (``image``, ``build``, ``devices``, ...) are accepted and ignored, so the
same file runs under ``docker compose`` on a robot. Anything else is an error that names the
service and the field.
"""

from __future__ import annotations

import os
import re
import shlex
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from schemas.validation import problems

#: accepted for docker compose, no meaning for ``vinenav up``
CONTAINER_ONLY_KEYS = frozenset({
    "image", "build", "network_mode", "networks", "ipc", "pid", "volumes", "devices", "privileged",
    "container_name", "labels", "logging", "healthcheck", "stop_grace_period", "stop_signal", "user",
    "ulimits", "cap_add", "cap_drop", "group_add", "init", "tty", "stdin_open", "deploy", "hostname",
    "extra_hosts", "shm_size", "platform", "runtime", "security_opt", "env_file", "ports", "expose",
    "pull_policy", "entrypoint", "tmpfs", "sysctls", "mem_limit", "cpus",
})


class ComposeError(ValueError):
    pass


class Dependency(BaseModel):
    model_config = ConfigDict(extra="forbid")
    condition: Literal["service_started", "service_healthy", "service_completed_successfully"] = "service_started"
    required: bool = True
    restart: bool = False


_RESTART = re.compile(r"^(no|always|unless-stopped|on-failure(:\d+)?)$")


class ServiceSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")

    command: list[str]
    environment: dict[str, str] = Field(default_factory=dict)
    restart: str = "no"
    depends_on: dict[str, Dependency] = Field(default_factory=dict)
    working_dir: str | None = None

    @field_validator("command", mode="before")
    @classmethod
    def _command(cls, v: Any) -> list[str]:
        if isinstance(v, str):
            v = shlex.split(v)
        if not isinstance(v, list) or not v or not all(isinstance(a, (str, int, float)) for a in v):
            raise ValueError("must be a non-empty string or list of strings")
        return [str(a) for a in v]

    @field_validator("environment", mode="before")
    @classmethod
    def _environment(cls, v: Any) -> dict[str, str]:
        if v is None:
            return {}
        if isinstance(v, list):
            out = {}
            for item in v:
                if not isinstance(item, str):
                    raise ValueError(f"list entries must be NAME=value strings, got {item!r}")
                name, sep, value = item.partition("=")
                out[name] = value if sep else os.environ.get(name, "")
            return out
        if isinstance(v, dict):
            return {str(k): "" if val is None else (str(val).lower() if isinstance(val, bool) else str(val))
                    for k, val in v.items()}
        raise ValueError("must be a mapping or a list of NAME=value")

    @field_validator("restart", mode="before")
    @classmethod
    def _restart(cls, v: Any) -> str:
        v = "no" if v is False else str(v)
        if not _RESTART.match(v):
            raise ValueError(f"{v!r} is not one of no, always, unless-stopped, on-failure[:N]")
        return v

    @field_validator("depends_on", mode="before")
    @classmethod
    def _depends_on(cls, v: Any) -> dict:
        if v is None:
            return {}
        if isinstance(v, list):
            return {str(name): {} for name in v}
        return v

    @property
    def restart_policy(self) -> tuple[str, int | None]:
        """(policy, max retries for on-failure or None)."""
        name, _, n = self.restart.partition(":")
        return name, int(n) if n else None


class ComposeFile(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str | None = None
    version: str | None = None
    services: dict[str, ServiceSpec]
    networks: dict[str, Any] | None = None
    volumes: dict[str, Any] | None = None

    @model_validator(mode="after")
    def _graph(self) -> ComposeFile:
        if not self.services:
            raise ValueError("no services")
        for name, spec in self.services.items():
            if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
                raise ValueError(f"service name {name!r} must be letters, digits, '_', '.', '-'")
            for dep in spec.depends_on:
                if dep not in self.services:
                    raise ValueError(f"service {name!r}: depends_on names unknown service {dep!r}")
        self.start_order()  # raises on a cycle
        return self

    def start_order(self) -> list[str]:
        order: list[str] = []
        state: dict[str, int] = {}

        def visit(n: str, path: list[str]) -> None:
            if state.get(n) == 2:
                return
            if state.get(n) == 1:
                raise ValueError("depends_on cycle: " + " -> ".join(path + [n]))
            state[n] = 1
            for d in self.services[n].depends_on:
                visit(d, path + [n])
            state[n] = 2
            order.append(n)

        for n in self.services:
            visit(n, [])
        return order


_VAR = re.compile(r"\$\{(\w+)(?:(:?[-?])([^}]*))?\}|\$(\w+)")


class MissingVariable(ValueError):
    pass


def interpolate(text: str, env: dict[str, str]) -> str:
    """docker compose variable substitution: ``${VAR}``, ``${VAR:-default}``, ``${VAR:?message}``
    (an error when unset or empty), ``$VAR``, ``$$``."""
    out = []
    i = 0
    while i < len(text):
        if text.startswith("$$", i):
            out.append("$")
            i += 2
            continue
        m = _VAR.match(text, i)
        if m:
            name = m.group(1) or m.group(4)
            op, arg = m.group(2), m.group(3)
            val = env.get(name)
            empty = val is None or (val == "" and op is not None and op.startswith(":"))
            if op and op.endswith("?") and empty:
                raise MissingVariable(f"variable {name} is not set: {arg or 'required'}")
            out.append(val if not empty and val is not None else (arg if op and op.endswith("-") else "") or "")
            i = m.end()
        else:
            out.append(text[i])
            i += 1
    return "".join(out)


def _interpolate_tree(obj: Any, env: dict[str, str]) -> Any:
    if isinstance(obj, str):
        return interpolate(obj, env)
    if isinstance(obj, list):
        return [_interpolate_tree(o, env) for o in obj]
    if isinstance(obj, dict):
        return {k: _interpolate_tree(v, env) for k, v in obj.items()}
    return obj


def _describe(err: ValidationError, path: str) -> str:
    lines = []
    for loc, msg in problems(err):
        if len(loc) >= 2 and loc[0] == "services":
            where = f"service '{loc[1]}'" + (f", field '{'.'.join(loc[2:])}'" if len(loc) > 2 else "")
        else:
            where = f"field '{'.'.join(loc)}'"
        lines.append(f"{path}: {where}: {msg}" if loc else f"{path}: {msg}")
    return "\n".join(lines)


def active_profiles(env: dict[str, str] | None = None, given: list[str] | None = None) -> set[str]:
    """The profiles a launch runs: those given, else ``COMPOSE_PROFILES`` (comma separated), as
    docker compose takes them."""
    if given:
        return {p.strip() for p in given if p.strip()}
    env = os.environ if env is None else env
    return {p.strip() for p in env.get("COMPOSE_PROFILES", "").split(",") if p.strip()}


def _in_profiles(spec: dict, active: set[str]) -> bool:
    """docker compose's rule: a service without ``profiles`` always runs, one with them only
    when one of them is active."""
    named = spec.pop("profiles", None)
    if named is None:
        return True
    if isinstance(named, str):
        named = [named]
    return bool(set(map(str, named)) & active)


def parse_compose(text: str, path: str = "<compose>", env: dict[str, str] | None = None,
                  profiles: list[str] | None = None) -> ComposeFile:
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ComposeError(f"{path}: not valid YAML: {e}") from None
    if not isinstance(raw, dict):
        raise ComposeError(f"{path}: expected a mapping with 'services:'")
    raw = {k: v for k, v in raw.items() if not str(k).startswith("x-")}
    services = raw.get("services")
    if isinstance(services, dict):
        active = active_profiles(env, profiles)
        # a service of a profile not run is left out before its variables are read
        raw["services"] = services = {n: sp for n, sp in services.items()
                                      if not isinstance(sp, dict) or _in_profiles(sp, active)}
        for name, spec in services.items():
            if isinstance(spec, dict):
                services[name] = {k: v for k, v in spec.items()
                                  if k not in CONTAINER_ONLY_KEYS and not str(k).startswith("x-")}
            elif spec is None:
                services[name] = {}
    try:
        raw = _interpolate_tree(raw, dict(os.environ) if env is None else env)
    except MissingVariable as e:
        raise ComposeError(f"{path}: {e}") from None
    try:
        return ComposeFile.model_validate(raw)
    except ValidationError as e:
        raise ComposeError(_describe(e, path)) from None


def load_compose(path: str | os.PathLike, env: dict[str, str] | None = None,
                 profiles: list[str] | None = None) -> ComposeFile:
    p = Path(path)
    if not p.is_file():
        raise ComposeError(f"{p}: no such compose file")
    return parse_compose(p.read_text(), str(p), env, profiles)


def read_env_file(path: str | os.PathLike) -> dict[str, str]:
    """docker compose's ``--env-file``: ``NAME=value`` lines, ``#`` comments, blank lines."""
    p = Path(path)
    if not p.is_file():
        raise ComposeError(f"{p}: no such env file")
    out = {}
    for k, line in enumerate(p.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        name, sep, value = line.partition("=")
        if not sep or not re.fullmatch(r"[A-Za-z_]\w*", name.strip()):
            raise ComposeError(f"{p}:{k}: expected NAME=value, got {line!r}")
        out[name.strip()] = value.strip().strip('"').strip("'")
    return out
