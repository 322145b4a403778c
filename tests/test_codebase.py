"""Rules of the codebase that a reviewer would otherwise have to remember."""

import ast
import re
import subprocess
from pathlib import Path

import pytest
from conftest import ROOT, vinenav_cmd

from schemas import TOPICS
from vinenav.cli import build_parser

SOURCES = [p for d in ("vinenav", "services", "bench") for p in (ROOT / d).rglob("*.py")]


def _string_literals(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            yield node.lineno, node.value


def test_no_topic_key_literal_outside_the_registry():
    keys = {k for t in TOPICS for k in t.keys()} | {t.pattern for t in TOPICS} | {t.keyexpr for t in TOPICS}
    keys -= {"clock", "odom", "estop"}  # also ordinary words (argparse choices, log text)
    hits = [f"{p.relative_to(ROOT)}:{n}: {s!r}" for p in SOURCES for n, s in _string_literals(p) if s in keys]
    assert not hits, "topic keys belong in schemas/registry.py:\n" + "\n".join(hits)


def test_services_take_time_from_the_injected_clock():
    banned = re.compile(r"\btime\.(time|monotonic|monotonic_ns|time_ns|perf_counter)\(|datetime\.now\(|asyncio\.sleep\(\s*[^0)]")
    allowed = {"vinenav/runtime/clock.py"}
    hits = []
    for p in (ROOT / "services").rglob("*.py"):
        rel = str(p.relative_to(ROOT))
        for n, line in enumerate(p.read_text().splitlines(), 1):
            if banned.search(line) and rel not in allowed:
                hits.append(f"{rel}:{n}: {line.strip()}")
    assert not hits, "services read time through their Clock:\n" + "\n".join(hits)


def test_every_package_is_installed():
    """Every folder of code is a package (an ``__init__.py``: no folder that imports only by
    accident) and the install finds it under the name a checkout imports it by."""
    import tomllib

    from setuptools import find_packages

    include = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]["include"]
    installed = set(find_packages(str(ROOT), include=include))
    folders = set()
    for top in ("vinenav", "schemas", "services", "bench"):
        for py in (ROOT / top).rglob("*.py"):
            folders.add(".".join(py.parent.relative_to(ROOT).parts))
    assert folders <= installed, f"folders of code that are no package: {sorted(folders - installed)}"
    assert {p.split(".")[0] for p in installed} == {"vinenav", "schemas", "services", "bench"}


def test_readme_lists_every_command_and_the_two_setup_commands():
    readme = (ROOT / "README.md").read_text()
    sub = next(a for a in build_parser()._actions if a.dest == "cmd")
    for name in sub.choices:
        assert f"vinenav {name}" in readme, f"README does not mention `vinenav {name}`"
    ci = (ROOT / ".ci" / "run").read_text()
    test_cmd = re.search(r"<!-- test-command -->\n```bash\n(.+?)\n```", readme, re.S).group(1).strip()
    assert test_cmd in ci, "the CI runs the README's test command"
    assert re.search(r"<!-- demo-command -->\n```bash\n(.+?)\n```", readme, re.S)


@pytest.mark.integration
def test_help_runs():
    out = subprocess.run(vinenav_cmd("--help"), capture_output=True, text=True, timeout=30)
    assert out.returncode == 0 and "record" in out.stdout and "replay" in out.stdout


def test_no_undefined_or_dead_names():
    """Names used but never defined (a missing import, an exception variable read after its
    block) fail only when that line runs: on a robot, in a fault. ruff's pyflakes rules find them."""
    import sys

    dirs = [str(ROOT / d) for d in ("vinenav", "services", "schemas", "bench", "tests")]
    r = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--select", "F821,F822,F823,F841",
                        "--output-format", "concise", *dirs], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_functions_are_short_and_the_command_line_is_a_table():
    """No function over 80 lines (a longer one hides its steps), and cli.py a short table."""
    long = []
    for p in [*SOURCES, *(ROOT / "schemas").rglob("*.py")]:
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno >= 80:
                long.append(f"{p.relative_to(ROOT)}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)")
    assert not long, "functions over 80 lines:\n" + "\n".join(long)
    assert len((ROOT / "vinenav" / "cli.py").read_text().splitlines()) < 120


def test_the_perception_doc_is_a_reference_with_its_results_log_beside_it():
    """docs/perception.md says what the code does now, in at most 250 lines; what was measured,
    and the candidates' histories, are in the results log beside it, which it names."""
    ref = (ROOT / "docs" / "perception.md").read_text()
    assert len(ref.splitlines()) <= 250
    assert "perception-results.md" in ref and (ROOT / "docs" / "perception-results.md").is_file()
