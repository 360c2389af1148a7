"""Where episodes run: local worker processes or Ray tasks, each yielding results as they end.

Both executors take the tasks of a phase and yield ``(task, result)`` pairs in completion
order; a worker that dies comes back as a failed result, like an episode that raised. Local
workers end with the evaluation, also when it is killed (:func:`_exit_with_parent`).

There are never more workers than tasks. The first episode of each policy runs alone, one
after another (:func:`_pilots`), before the others start: it compiles the numba kernels that
the policy and the env need (or loads them) and writes numba's cache, which every later worker
then loads; started together on a cold cache, every worker compiled the same kernels (twice
the CPU with two workers). They run in a worker, not in this process: a parallel kernel run
here would start GNU OpenMP's threads, and a process forked after that aborts.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import threading
import time
import traceback
from collections.abc import Iterator
from typing import Any, Literal

from rigid_env.evaluation.runner import _run_task, _Task

__all__ = ["Backend"]

Backend = Literal["process", "ray"]
"""The executors: local processes (:class:`concurrent.futures.ProcessPoolExecutor`) or Ray."""

_WATCHDOG_PERIOD_S = 0.5


def _exit_with_parent() -> None:
    """Worker initializer: end this worker soon after the evaluation process is gone.

    A ``kill -9`` of the evaluation gives its pool no chance to stop the workers; without this
    they would run their episode to the end and linger. A thread polls the parent's pid: a
    worker is re-parented once its parent dies (the evaluation with "fork" and "spawn"; the
    fork server with "forkserver", which itself ends with the evaluation), and then leaves
    with ``os._exit``.
    """
    parent = os.getppid()
    if parent == 1:  # already orphaned
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(_WATCHDOG_PERIOD_S)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _pilots(tasks: list[_Task]) -> tuple[list[_Task], list[_Task]]:
    """The first task of each policy (by label), and the others, each in their order."""
    seen: set[str] = set()
    pilots: list[_Task] = []
    rest: list[_Task] = []
    for t in tasks:
        (rest if t.spec.label in seen else pilots).append(t)
        seen.add(t.spec.label)
    return pilots, rest


def _died(exc: Exception) -> dict[str, Any]:
    """The result of a task whose worker died (killed, out of memory)."""
    return {
        "ok": False,
        "error": f"{type(exc).__name__}: {exc}",
        "traceback": traceback.format_exc(),
    }


def _local_results(tasks: list[_Task], workers: int) -> Iterator[tuple[_Task, dict[str, Any]]]:
    workers = min(workers, len(tasks))
    if workers <= 1:
        for t in tasks:
            yield t, _run_task(t)
        return
    pilots, rest = _pilots(tasks)
    with cf.ProcessPoolExecutor(max_workers=workers, initializer=_exit_with_parent) as pool:
        for t in pilots:  # one at a time: see the module
            try:
                res = pool.submit(_run_task, t).result()
            except Exception as exc:
                res = _died(exc)
            yield t, res
        futs = {pool.submit(_run_task, t): t for t in rest}
        try:
            for fut in cf.as_completed(futs):
                try:
                    res = fut.result()
                except Exception as exc:
                    res = _died(exc)
                yield futs[fut], res
        finally:
            for f in futs:
                f.cancel()


def _ray_results(
    tasks: list[_Task], workers: int, address: str | None
) -> Iterator[tuple[_Task, dict[str, Any]]]:
    try:
        import ray
    except ImportError as exc:
        raise ValueError(
            "--backend ray needs Ray: pip install 'ray[default]' (or use --backend process)"
        ) from exc
    if not ray.is_initialized():
        if address or os.environ.get("RAY_ADDRESS"):
            ray.init(address=address, log_to_driver=False)
        else:
            num_cpus = max(1, min(workers, len(tasks)))
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(_run_task)
    pilots, rest = _pilots(tasks)
    pending: dict[Any, _Task] = {}
    try:
        for t in pilots:  # one at a time: see the module
            ref = remote.remote(t)
            pending[ref] = t
            try:
                res = ray.get(ref)
            except Exception as exc:
                res = _died(exc)
            del pending[ref]
            yield t, res
        pending.update({remote.remote(t): t for t in rest})
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                task = pending.pop(ref)
                try:
                    res = ray.get(ref)
                except Exception as exc:  # the worker died
                    res = _died(exc)
                yield task, res
    finally:
        for ref in pending:
            ray.cancel(ref)
