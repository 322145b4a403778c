"""The import rules of the tree: every module imports from a plain checkout by the dotted path
of its file; the import graph has no circle; a process file is imported by nobody outside its
own folder (the command line starts a process by its module's name, ``vinenav/cli.py``'s table;
what the in-process runs share with a process, its loop, is in the library; tests and benchmarks,
which test and measure each process alone, may import them)."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

from conftest import ROOT

PACKAGES = ("vinenav", "schemas", "services", "bench")


def _modules() -> dict[str, Path]:
    out = {}
    for top in PACKAGES:
        for py in sorted((ROOT / top).rglob("*.py")):
            parts = list(py.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = py
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """Every module ``name`` imports, at the top or inside a function (a lazy import is still a
    dependency), resolved to the modules of this tree."""
    is_pkg = path.name == "__init__.py"
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = name.split(".") if is_pkg else name.split(".")[:-1]
                pkg = pkg[: len(pkg) - node.level + 1]
                base = ".".join(pkg + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in MODULES:  # ``import a.b.c`` of a name inside a.b: the module a.b
                t = t.rpartition(".")[0]
            if t and t != name:
                out.add(t)
    return out


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def test_every_module_imports_from_a_plain_checkout_by_its_own_path():
    """With only the repository root on the path (no install), each module imports and is the
    file its dotted name says: no remap an install makes true."""
    code = (
        "import importlib, json, sys\n"
        f"sys.path[:0] = [{str(ROOT)!r}]\n"
        "bad = {}\n"
        f"for name in {sorted(n for n in MODULES if not n.endswith('__main__'))!r}:\n"
        "    try:\n"
        "        m = importlib.import_module(name)\n"
        "        bad[name] = m.__file__\n"
        "    except Exception as e:\n"
        "        bad[name] = f'ERROR {type(e).__name__}: {e}'\n"
        "print(json.dumps(bad))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, "-c", code], cwd="/", capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    files = json.loads(r.stdout.strip().splitlines()[-1])
    wrong = {n: f for n, f in files.items() if f.startswith("ERROR") or Path(f).resolve() != MODULES[n].resolve()}
    assert not wrong, "modules that do not import as the file they name:\n" + "\n".join(f"{n}: {f}" for n, f in wrong.items())


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circle():
    # a package's __init__ that re-exports its modules is the package's face, not a circle:
    # its modules import one another directly, never through it
    reexports = {n for n, p in MODULES.items() if p.name == "__init__.py"}
    graph = {n: {t for t in deps if not (t in reexports and n.startswith(t + "."))} for n, deps in GRAPH.items()}
    cycles = _cycles(graph)
    assert not cycles, "import circles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def _process_of(name: str) -> str | None:
    """``services.perception.main`` and every other module under services/perception/: the
    process ``services.perception``."""
    parts = name.split(".")
    return ".".join(parts[:2]) if parts[0] == "services" and len(parts) > 2 else None


def test_nothing_outside_a_process_imports_its_files():
    hits = []
    for name, deps in GRAPH.items():
        if name.split(".")[0] == "bench":
            continue  # benchmarks measure a process alone
        for t in deps:
            proc = _process_of(t)
            if proc and _process_of(name) != proc:
                hits.append(f"{MODULES[name].relative_to(ROOT)} imports {t}")
    assert not hits, "process files are imported only in their own folder:\n" + "\n".join(sorted(hits))


#: the floors of the tree, lowest first: a module imports its own floor or the ones below, never
#: one above (the message models and the command table below everything; the middleware; the
#: physical world; what is recorded and simulated; perception and navigation; the launcher; the
#: collection and training workflows; the experiments; the processes and the benchmarks)
FLOORS = (
    ("schemas", "vinenav", "vinenav.cliargs", "vinenav.cli", "vinenav.__main__"),
    ("vinenav.runtime",),
    ("vinenav.geometry", "vinenav.mapping", "vinenav.hardware"),
    ("vinenav.recording", "vinenav.sim"),
    ("vinenav.model", "vinenav.autonomy"),
    ("vinenav.launcher",),
    ("vinenav.learning",),
    ("vinenav.experiments",),
    ("services", "bench"),
)


def _floor(name: str) -> int | None:
    """The floor of module ``name``: that of the longest package of ``FLOORS`` it lies in."""
    found = [(len(p), i) for i, f in enumerate(FLOORS) for p in f if name == p or name.startswith(p + ".")]
    return max(found)[1] if found else None


def _upward(graph: dict[str, set[str]]) -> list[str]:
    out = []
    for name, deps in graph.items():
        here = _floor(name)
        out += [f"{name} (floor {here}) imports {t} (floor {_floor(t)})" for t in sorted(deps)
                if here is not None and (_floor(t) or 0) > here]
    return sorted(out)


def test_no_floor_imports_one_above_it():
    """The tree's floors hold: the dataset format lies below the model, the collection drives in
    learning/, the INS lever with the robot description, the field survey's recordings read in
    learning/field.py, the compose graph in launcher/; nothing reaches up, lazily or not."""
    up = _upward(GRAPH)
    assert not up, "imports that run up a floor:\n" + "\n".join(up)


def test_the_middleware_publishes_no_planner_message():
    """The control loop and the rest of runtime/ hand out commands and read states; the planner's
    own message, ``nav/state``, is published only by the autonomy floor's controllers, which name it."""
    import ast

    for f in sorted((ROOT / "vinenav" / "runtime").glob("*.py")):
        tree = ast.parse(f.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "publisher":
                named = {n.id for a in node.args for n in ast.walk(a) if isinstance(n, ast.Name)}
                assert "NAV_STATE" not in named, f"{f.name}:{node.lineno} publishes nav/state"
    src = (ROOT / "vinenav" / "runtime" / "control.py").read_text()
    assert "NavState" not in src and "NAV_STATE" not in src


def test_the_rules_see_what_they_forbid():
    """The checks above can fail: a made-up circle and a made-up import of a process file are found."""
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _process_of("services.planner.main") == "services.planner"
    assert _process_of("vinenav.autonomy.navigator") is None
    assert _upward({"vinenav.model.data": {"vinenav.learning.annotate", "vinenav.sim.core"}}) == [
        "vinenav.model.data (floor 4) imports vinenav.learning.annotate (floor 6)"]
    assert _floor("vinenav.cli") == 0 and _floor("vinenav.runtime.bus") == 1 and _floor("services.sim.main") == 8
    tracked = GRAPH["services.planner.main"]
    assert "vinenav.autonomy.planner" in tracked and "services.planner.node" in tracked
    assert "schemas" in GRAPH["services.planner.node"]
