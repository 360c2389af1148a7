"""The local executor: no more workers than tasks, and each policy's first episode alone first
(issue 22, row 19: on a cold numba cache every worker compiled the same kernels).

The pool is a thread pool standing in for the process pool and the task a stub that sleeps and
logs when it ran, so that the order and the overlap of the episodes can be checked.
"""

from __future__ import annotations

import concurrent.futures as cf
import threading
import time
from typing import Any

import pytest

from rigid_env.core.config import EstimatorConfig, ScenarioConfig
from rigid_env.evaluation import executors
from rigid_env.evaluation.policies import PolicySpec
from rigid_env.evaluation.runner import _Task


class _Pool(cf.ThreadPoolExecutor):
    sizes: list[int] = []

    def __init__(self, max_workers: int, initializer: Any = None) -> None:
        _Pool.sizes.append(max_workers)
        super().__init__(max_workers=max_workers)


def _tasks(policies: list[str], episodes: int) -> list[_Task]:
    scen, est = ScenarioConfig(), EstimatorConfig()
    specs = [PolicySpec.parse(p) for p in policies]
    return [  # episode-major, as runner._tasks
        _Task("mc", i, spec, e, e, scen, est)
        for e in range(episodes)
        for i, spec in enumerate(specs)
    ]


@pytest.fixture
def ran(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, int, float, float]]:
    """(policy, episode, start, end) of every stub task, in the order they ended."""
    log: list[tuple[str, int, float, float]] = []
    lock = threading.Lock()

    def run(task: _Task) -> dict[str, Any]:
        t0 = time.perf_counter()
        time.sleep(0.05)
        with lock:
            log.append((task.spec.label, task.episode, t0, time.perf_counter()))
        return {"ok": True}

    _Pool.sizes = []
    monkeypatch.setattr(executors.cf, "ProcessPoolExecutor", _Pool)
    monkeypatch.setattr(executors, "_run_task", run)
    return log


def test_workers_capped_at_the_number_of_tasks(ran: list[tuple[str, int, float, float]]) -> None:
    tasks = _tasks(["straight", "random"], episodes=2)
    out = list(executors._local_results(tasks, 48))
    assert _Pool.sizes == [4]  # not 48 processes for 4 episodes
    assert sorted((t.spec.label, t.episode) for t, _ in out) == [
        ("random", 0),
        ("random", 1),
        ("straight", 0),
        ("straight", 1),
    ]
    assert all(res["ok"] for _, res in out)


def test_one_task_runs_in_this_process(ran: list[tuple[str, int, float, float]]) -> None:
    out = list(executors._local_results(_tasks(["straight"], episodes=1), 8))
    assert _Pool.sizes == [] and len(out) == 1  # no pool for one episode


def test_first_episode_of_each_policy_runs_alone_first(
    ran: list[tuple[str, int, float, float]],
) -> None:
    """Each policy's first episode compiles (or loads) its kernels with nothing beside it."""
    tasks = _tasks(["straight", "random", "fim"], episodes=3)
    out = list(executors._local_results(tasks, 3))
    assert len(out) == 9 and _Pool.sizes == [3]
    pilots = [(p, e) for p, e, *_ in ran[:3]]
    assert pilots == [("straight", 0), ("random", 0), ("fim", 0)]
    for i, (_, _, start, end) in enumerate(ran[:3]):  # alone: no other task overlaps it
        others = [r for j, r in enumerate(ran) if j != i]
        assert all(o_end <= start or o_start >= end for *_, o_start, o_end in others)
    assert max(end for *_, end in ran[:3]) <= min(start for *_, start, _ in ran[3:])
    # the others do run in parallel
    rest = ran[3:]
    assert any(a[2] < b[3] and b[2] < a[3] for a in rest for b in rest if a is not b)
