"""Where episodes run: local worker processes or Ray tasks, each yielding results as they end.

Both executors take the tasks of a phase and yield ``(task, result)`` pairs in completion
order; a worker that dies comes back as a failed result, like an episode that raised. Local
workers end with the evaluation, also when it is killed (:func:`_exit_with_parent`); so does a
local Ray that the evaluation starts (:func:`_start_ray_reaper`). A Ray cluster address is
probed first (:func:`check_ray`): nothing listening there is a one-line error within
:data:`RAY_CONNECT_TIMEOUT_S`, not Ray's minutes of retries.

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
import socket
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Iterator
from typing import Any, Literal

from rigid_env.evaluation.runner import _run_task, _Task

__all__ = ["RAY_CONNECT_TIMEOUT_S", "Backend", "check_ray"]

RAY_CONNECT_TIMEOUT_S = 5.0
"""How long :func:`check_ray` waits for a Ray cluster's address to accept a connection [s]."""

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


def check_ray(address: str | None) -> None:
    """Fail fast, in one line, when Ray is missing or nothing listens at its address.

    ``address`` (else ``$RAY_ADDRESS``): ``HOST:PORT`` (the head's GCS port), ``ray://HOST:PORT``
    (Ray Client), ``auto`` or ``local`` (Ray's own, fast, checks). Without this, ``ray.init``
    retries a dead address for minutes. A port that listens but is not Ray is left to Ray.

    Raises
    ------
    ValueError
        Ray is not installed, or the address is not of these forms.
    ConnectionError
        Nothing accepts a connection at the address within :data:`RAY_CONNECT_TIMEOUT_S`.
    """
    try:
        import ray  # noqa: F401
    except ImportError as exc:
        raise ValueError(
            "--backend ray needs Ray: pip install 'ray[default]' (or use --backend process)"
        ) from exc
    address = address or os.environ.get("RAY_ADDRESS")
    if not address or address in ("auto", "local"):
        return
    target = address.split("://", 1)[-1].rstrip("/")
    host, sep, port = target.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ValueError(
            f"--ray-address must be HOST:PORT, ray://HOST:PORT, auto or local, got {address!r}"
        )
    try:
        with socket.create_connection((host.strip("[]"), int(port)), RAY_CONNECT_TIMEOUT_S):
            pass
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise ConnectionError(
            f"--ray-address {address}: no Ray cluster answers at {host}:{port} ({why}, "
            f"waited up to {RAY_CONNECT_TIMEOUT_S:g} s); start one with 'ray start --head' "
            "or leave out --ray-address (and $RAY_ADDRESS) for a local Ray"
        ) from None


_REAPER_SOURCE = r"""
import os, signal, sys, threading

signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the driver; we wait for its end
roots, seen, done = set(), {}, threading.Event()


def table():
    t = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat", "rb") as f:
                    rest = f.read().rsplit(b")", 1)[1].split()
                t[int(d)] = (int(rest[1]), rest[19])  # ppid, start time
            except (OSError, IndexError, ValueError):
                pass
    return t


def tree(t):
    keep = {p: t[p][1] for p in roots if p in t}
    grew = True
    while grew:
        grew = False
        for p, (pp, st) in t.items():
            if pp in keep and p not in keep:
                keep[p] = st
                grew = True
    return keep


def read():
    for line in sys.stdin:
        roots.update(int(x) for x in line.split())
    done.set()  # EOF: the driver is gone (killed, or ended)


threading.Thread(target=read, daemon=True).start()
while not done.wait(1.0):
    seen.update(tree(table()))
t = table()
seen.update(tree(t))
for p, st in seen.items():
    if p != os.getpid() and p in t and t[p][1] == st:  # the same process, not a reused pid
        try:
            os.kill(p, signal.SIGKILL)
        except OSError:
            pass
"""
_reaper: subprocess.Popen[bytes] | None = None


def _children() -> set[int]:
    """The pids of this process's children (Linux ``/proc``)."""
    me, out = os.getpid(), set()
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat", "rb") as f:
                    if int(f.read().rsplit(b")", 1)[1].split()[1]) == me:
                        out.add(int(d))
            except (OSError, IndexError, ValueError):
                pass
    return out


def _start_ray_reaper() -> set[int]:
    """Start the process that ends a local Ray with this one; return the children before Ray.

    Ray's head processes (GCS, raylet, monitor, dashboard head, log monitor) are children of
    the driver; the raylet starts the workers and two agents. On a ``kill -9`` of the driver
    the head processes leave within seconds, but the agents (``ray::DashboardAgent``,
    ``ray::RuntimeEnvAgent``) stayed for minutes. The reaper (a small Python process) reads
    the head's pids from a pipe, follows their process tree once a second, and at the pipe's
    end (the driver gone, however it ended) kills what is left of that tree. Linux only (it
    reads ``/proc``); elsewhere Ray's own clean-up applies.
    """
    global _reaper
    if not os.path.isdir("/proc"):
        return set()
    if _reaper is None or _reaper.poll() is not None:
        _reaper = subprocess.Popen(
            [sys.executable, "-c", _REAPER_SOURCE],
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    return _children()


def _watch_ray(before: set[int]) -> None:
    """Hand the processes that ``ray.init`` started to the reaper."""
    if _reaper is None or _reaper.stdin is None:
        return
    new = _children() - before - {_reaper.pid}
    try:
        _reaper.stdin.write((" ".join(map(str, sorted(new))) + "\n").encode())
        _reaper.stdin.flush()
    except OSError:  # the reaper is gone: Ray's own clean-up applies
        pass


def _ray_results(
    tasks: list[_Task], workers: int, address: str | None
) -> Iterator[tuple[_Task, dict[str, Any]]]:
    check_ray(address)
    import ray

    if not ray.is_initialized():
        if address or os.environ.get("RAY_ADDRESS"):
            ray.init(address=address, log_to_driver=False)
        else:
            before = _start_ray_reaper()
            num_cpus = max(1, min(workers, len(tasks)))
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
            _watch_ray(before)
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
