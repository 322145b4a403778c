"""Who feeds whom in a compose file: each service's command names a process, whose
``INPUTS``/``OUTPUTS`` (``services/<name>/main.py``) say the topics it takes and gives; a
service run with ``VINENAV_CLOCK: sim`` also takes the simulator's ``clock``. The recorder takes
the key expressions it is given, a replay gives every topic a recording can hold; neither needs
a producer; nor do the stop and the base station's heartbeat (``FROM_OUTSIDE``). A compose file that runs beside another on the same network (``x-beside: FILE``,
e.g. the collection drive beside the robot's drivers) counts that file's producers too.

``vinenav topics --graph compose/FILE.yaml`` prints the edges and every input without a
producer (exit 1 when there is one).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import re
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from schemas import CLOCK, ESTOP, HEARTBEAT, JOB, TELEOP, TOPICS

# inputs a person or the base station gives (``vinenav estop``, ``vinenav job``), from outside any compose file: a
# service takes them when they come and needs no producer beside it
FROM_OUTSIDE = {ESTOP.keyexpr, HEARTBEAT.keyexpr, JOB.keyexpr, TELEOP.keyexpr}

# the command's process, where it is not the command's own module (vinenav/cli.py's table)


@dataclass
class Node:
    service: str
    command: str
    inputs: list[str] = field(default_factory=list)  # key expressions
    outputs: list[str] = field(default_factory=list)
    needs_producer: bool = True  # every input must come from another service


@dataclass
class Graph:
    path: Path
    nodes: list[Node]
    beside: list[Node]  # the producers of the files this one runs beside
    edges: list[tuple[str, str, str]]  # (producer, consumer, key expression)
    missing: list[tuple[str, str]]  # (consumer, key expression) without a producer


def _intersects(a: str, b: str) -> bool:
    import zenoh

    return zenoh.KeyExpr(a).intersects(zenoh.KeyExpr(b))


def _node(service: str, spec) -> Node:
    from vinenav.cli import COMMANDS, PROCESS_SUBCOMMANDS, build_parser

    words = list(spec.command)
    node = Node(service, shlex.join(words))
    if len(words) < 2 or Path(words[0]).name != "vinenav":
        return node
    cmd = words[1]
    args = build_parser(only=cmd).parse_args(words[1:])  # the command's own options, as it will read them
    if spec.environment.get("VINENAV_CLOCK", "").strip() == "sim":
        node.inputs.append(CLOCK.keyexpr)
    if cmd == "record":  # the key expressions it is given (default: every recorded topic)
        node.inputs += args.keyexprs or [t.keyexpr for t in TOPICS if t.record]
        node.needs_producer = False
        return node
    if cmd == "replay":
        node.outputs += [t.keyexpr for t in TOPICS if t.record]
        return node
    module = PROCESS_SUBCOMMANDS.get((cmd, getattr(args, f"{cmd}_cmd", "")))
    if module is None:
        module = next((m for n, m, _ in COMMANDS if n == cmd), "")
    if not module.startswith("services."):
        return node  # an offline tool (make-vineyard, listen, ...): no topics it must be fed
    contract = module.rpartition(".")[0] + ".node"  # the process's contract: light, no torch
    mod = importlib.import_module(contract if importlib.util.find_spec(contract) else module)
    node.inputs += [t.keyexpr for t in getattr(mod, "INPUTS", ())]
    node.outputs += [t.keyexpr for t in getattr(mod, "OUTPUTS", ())]
    return node


def _nodes(path: Path) -> tuple[list[Node], list[str]]:
    """The services of ``path`` (its variables at their defaults) and the files it runs beside."""
    from vinenav.launcher.compose import load_compose

    text = path.read_text()
    # the variables a launch must be given: any value will do to see the wiring
    needed = {m.group(1): f"<{m.group(1)}>" for m in re.finditer(r"\$\{(\w+)(?::?\?[^}]*)?\}", text)}
    compose = load_compose(path, env=needed)
    raw = yaml.safe_load(text) or {}
    beside = raw.get("x-beside") or []
    beside = [beside] if isinstance(beside, str) else list(beside)
    return [_node(name, spec) for name, spec in compose.services.items()], beside


def compose_graph(path: str | Path) -> Graph:
    path = Path(path)
    nodes, beside_files = _nodes(path)
    beside = [n for f in beside_files for n in _nodes(path.parent / f)[0]]
    edges, missing = [], []
    for c in nodes:
        for key in c.inputs:
            fed = [p for p in nodes + beside if p is not c and any(_intersects(key, o) for o in p.outputs)]
            edges += [(p.service, c.service, key) for p in fed]
            if not fed and c.needs_producer and key not in FROM_OUTSIDE:
                missing.append((c.service, key))
    return Graph(path, nodes, beside, edges, missing)


def render(g: Graph) -> str:
    lines = [f"{g.path}: {len(g.nodes)} services" + (f", beside {len(g.beside)} more" if g.beside else "")]
    for n in g.nodes:
        lines.append(f"  {n.service:<12} in: {', '.join(n.inputs) or '-'}")
        lines.append(f"  {'':<12} out: {', '.join(n.outputs) or '-'}")
    lines.append("who feeds whom:")
    lines += [f"  {p:>12} -> {c:<12} {k}" for p, c, k in g.edges]
    lines += [f"  NO PRODUCER: {c} needs {k}" for c, k in g.missing]
    return "\n".join(lines)


# ---------------------------------------------------------------------------- the command line


def arguments_topics(s: argparse.ArgumentParser) -> None:
    s.add_argument("--json", action="store_true")
    s.add_argument("--graph", metavar="COMPOSE.yaml", help="who feeds whom in a compose file: each service's inputs "
                   "and outputs, and every input without a producer (exit 1 if there is one)")


def run_topics(args: argparse.Namespace) -> int:
    if args.graph:
        from vinenav.launcher.compose import ComposeError

        try:
            g = compose_graph(args.graph)
        except ComposeError as e:
            print(f"vinenav topics --graph: {e}", file=sys.stderr)
            return 2
        print(render(g))
        return 1 if g.missing else 0
    from vinenav.runtime.introspect import topics

    return topics(args.json)
