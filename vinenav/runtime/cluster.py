"""Work past one machine: the big jobs' vineyards as Ray tasks (``--ray ADDRESS`` or ``--ray local``).

The commands that go through many vineyards one after another (``collect --random``,
``collect-lane-views``, ``collect-negatives``, ``calibrate``, ``evaluate-detection`` and
``benchmark generalization``) hand each vineyard's work to ``run_tasks``: on one machine (the
default) it runs here, in order, as it always did; with ``--ray`` each vineyard is a Ray task
on the cluster at ADDRESS (``ray://HEAD:10001`` or ``HEAD:6379``; ``local`` starts a cluster on
this machine), as many at once as the cluster has CPUs for. A task is a module-level function of
its arguments, so it gives the same result wherever it runs; the command writes what comes
back as the plain run does (its per-vineyard files and its resumable summary), as each task
finishes. Ray is an optional extra (``pip install '.[cluster]'``); every node needs vinenav
installed, and files a task writes itself (recordings, datasets) land on the node that ran it
unless ``-o`` is on a filesystem the nodes share (docs/cluster.md).
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable, Iterator, Sequence

log = logging.getLogger("vinenav.cluster")


class ClusterError(RuntimeError):
    """Ray is missing, or its cluster cannot be reached."""


def ray_argument(s: argparse.ArgumentParser, what: str = "each vineyard") -> None:
    s.add_argument("--ray", metavar="ADDRESS", help=f"run {what} as a Ray task on the cluster at ADDRESS "
                   "(ray://HEAD:10001 or HEAD:6379; local: a cluster on this machine); needs pip install "
                   "'.[cluster]' (default: here, one after another)")


def _connect(address: str):
    try:
        import ray
    except ImportError:
        raise ClusterError("--ray needs Ray: pip install 'vinenav[cluster]' (or pip install 'ray>=2.9')") from None
    if not ray.is_initialized():
        try:
            ray.init(address=None if address == "local" else address, include_dashboard=False,
                     log_to_driver=True, logging_level=logging.WARNING)
        except Exception as e:  # noqa: BLE001 - Ray raises several kinds for an unreachable head
            raise ClusterError(f"--ray {address}: no Ray cluster there ({type(e).__name__}: {e})") from None
    return ray


def as_completed(fn: Callable, calls: Sequence[tuple], ray: str | None, cpus: float = 1.0,
                 names: Sequence[str] | None = None) -> Iterator[tuple[int, object]]:
    """``(index, fn(*calls[index]))`` for every call: here in order without ``ray``, else each a
    Ray task of ``cpus`` CPUs, as they finish. A task that raises re-raises here. With ``names``
    (one a call), progress: ``[k/N] NAME`` as each starts here, ``[k/N] NAME done`` as each
    task comes back."""
    n = len(calls)
    if not ray:
        for i, args in enumerate(calls):
            if names:
                print(f"[{i + 1}/{n}] {names[i]}", flush=True)
            yield i, fn(*args)
        return
    r = _connect(ray)
    remote = r.remote(num_cpus=cpus, max_retries=0)(fn)
    pending = {remote.remote(*args): i for i, args in enumerate(calls)}
    total = r.cluster_resources().get("CPU", 0)
    print(f"ray: {n} tasks on a cluster of {total:g} CPUs ({cpus:g} each)", file=sys.stderr, flush=True)
    for k in range(1, n + 1):
        done, _ = r.wait(list(pending), num_returns=1)
        i = pending.pop(done[0])
        res = r.get(done[0])
        if names:
            print(f"[{k}/{n}] {names[i]} done", flush=True)
        yield i, res


def run_tasks(fn: Callable, calls: Sequence[tuple], ray: str | None, cpus: float = 1.0,
              names: Sequence[str] | None = None) -> list:
    """Every ``fn(*call)``'s result, in the order of ``calls`` (see ``as_completed``)."""
    out: list = [None] * len(calls)
    for i, res in as_completed(fn, calls, ray, cpus, names):
        out[i] = res
    return out
