"""The big jobs on Ray (``--ray``): the same per-vineyard results as the plain run."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from vinenav.runtime.cluster import ClusterError, as_completed, run_tasks


def _square(x: int, add: int = 0) -> int:
    return x * x + add


def test_without_ray_the_tasks_run_here_in_order():
    assert list(as_completed(_square, [(1,), (2, 1), (3,)], None)) == [(0, 1), (1, 5), (2, 9)]
    assert run_tasks(_square, [], None) == []


def test_the_tasks_say_their_progress_by_name(capsys):
    assert run_tasks(_square, [(1,), (2,)], None, names=["random:1", "random:2"]) == [1, 4]
    assert capsys.readouterr().out.splitlines() == ["[1/2] random:1", "[2/2] random:2"]


def test_ray_missing_is_named(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_ray(name, *a, **k):
        if name == "ray":
            raise ImportError("no ray")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(ClusterError, match=r"pip install 'vinenav\[cluster\]'"):
        run_tasks(_square, [(1,)], "local")


def _run(*args, cwd, timeout=900):
    env = dict(os.environ, RAY_DEDUP_LOGS="0", RAY_USAGE_STATS_ENABLED="0")
    r = subprocess.run([sys.executable, "-m", "vinenav", *args], capture_output=True, text=True, timeout=timeout,
                       cwd=cwd, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    return r


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_the_generalization_benchmark_on_a_local_ray_cluster_gives_the_plain_runs_figures(tmp_path):
    """``benchmark generalization --vineyards 2 --no-navigate``: once here, once with each
    vineyard a task on a local Ray cluster; every figure of every vineyard the same."""
    pytest.importorskip("ray")
    plain = _run("benchmark", "generalization", "--vineyards", "2", "--no-navigate", "-o", str(tmp_path / "plain"),
                 "--json", cwd=tmp_path)
    on_ray = _run("benchmark", "generalization", "--vineyards", "2", "--no-navigate", "-o", str(tmp_path / "ray"),
                  "--json", "--ray", "local", cwd=tmp_path)
    assert "ray: 2 tasks on a cluster of" in on_ray.stderr
    a, b = (json.loads(r.stdout.strip().splitlines()[-1]) for r in (plain, on_ray))
    assert a == b and a["vineyards"] == 2
    rows = [json.loads((tmp_path / d / "generalization.json").read_text())["rows"] for d in ("plain", "ray")]
    assert [r["seed"] for r in rows[1]] == [900000, 900001]  # in the seeds' order, whichever finished first
    assert rows[0] == rows[1]
