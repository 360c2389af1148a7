"""One episode: :func:`run_episode` runs a policy through the env and returns its records.

An experiment is a list of tasks (:func:`_tasks`), one per phase, policy and episode;
:func:`_run_task` runs one in whatever process an executor gives it, with BLAS single-threaded,
and never raises (a failure comes back as data, and becomes a :class:`Failure`). The records'
columns (:data:`COLUMNS`, :data:`EPISODE_COLUMNS`) are defined here, beside the code that fills
them.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from rigid_env.core.config import EstimatorConfig, RewardConfig, ScenarioConfig
from rigid_env.core.info import search_time
from rigid_env.evaluation.config import EvaluationConfig, Phase
from rigid_env.evaluation.policies import PolicySpec

__all__ = ["COLUMNS", "EPISODE_COLUMNS", "WALL_TIME_COLUMNS", "Failure", "run_episode"]

COLUMNS: tuple[str, ...] = (
    "policy",
    "episode",
    "seed",
    "epoch",
    "time_s",
    "error_m",
    "success",
    "estimate_x_m",
    "estimate_y_m",
    "num_measurements",
    "framework_measurements",
    "decision_time_s",
    "search_time_s",
)
"""Columns of ``records.csv.gz`` and ``timing.csv.gz``: one row per episode and epoch.

``error_m``, ``success`` (0/1), the estimate and ``num_measurements`` hold after the epoch's
measurements; ``framework_measurements`` and ``decision_time_s`` describe the decision taken at
that epoch (empty at the last epoch, which has none); ``search_time_s`` is the episode's (empty
when never successful), repeated on each of its rows."""

WALL_TIME_COLUMNS: tuple[str, ...] = ("decision_time_s",)
"""Columns that hold wall times: they differ between two runs of the same experiment."""

EPISODE_COLUMNS: tuple[str, ...] = (
    "policy",
    "episode",
    "seed",
    "epochs",
    "search_time_s",
    "final_error_m",
    "mean_decision_time_s",
    "wall_time_s",
)
"""Columns of ``episodes.csv``: one row per episode (``wall_time_s``: the whole episode)."""


@dataclass(frozen=True)
class Failure:
    """An episode that raised: where, with which seed, and why."""

    phase: str
    policy: str
    episode: int
    seed: int
    error: str


def run_episode(
    spec: PolicySpec,
    scenario: ScenarioConfig,
    estimator: EstimatorConfig,
    *,
    episode: int,
    seed: int,
    literal: bool = False,
) -> dict[str, Any]:
    """Run one whole episode (to the horizon) and return its record.

    Returns
    -------
    dict
        ``rows``: one list per epoch in the order of :data:`COLUMNS`; ``episode``: a dict in
        the order of :data:`EPISODE_COLUMNS`.
    """
    from rigid_env.envs.gym_env import RSSLocalizationEnv

    # The reward is not needed here; "sparse" skips its rigidity potential (it does not
    # change the episode: the reward never feeds back into the dynamics or the estimate).
    env = RSSLocalizationEnv(scenario, estimator=estimator, reward=RewardConfig(kind="sparse"))
    policy = spec.make(literal=literal)
    t0 = time.perf_counter()
    policy.reset(seed=seed)
    _, info = env.reset(seed=seed)
    infos = [info]
    decisions: list[tuple[int | None, float]] = []
    pop = getattr(policy, "pop_records", None)
    privileged = bool(getattr(policy, "privileged", False))
    while True:
        td = time.perf_counter()
        # the oracle reads the true target from the env; every other policy sees only the
        # planner-facing state
        action = policy.act_privileged(env) if privileged else policy.act(env.state)
        td = time.perf_counter() - td
        recs = pop() if callable(pop) else []
        if recs:
            decisions.append((int(recs[-1].framework_measurements), float(recs[-1].wall_time_s)))
        else:  # a custom policy without records: time the call here
            decisions.append((None, td))
        _, _, term, trunc, info = env.step(action)
        infos.append(info)
        if term or trunc:
            break
    wall = time.perf_counter() - t0
    env.close()
    search = search_time(info)
    rows: list[list[Any]] = []
    for t, inf in enumerate(infos):
        fw, dt = decisions[t] if t < len(decisions) else (None, None)
        est = inf["estimate"]
        rows.append(
            [
                spec.label,
                episode,
                seed,
                int(inf["epoch"]),
                int(inf["epoch"]) * scenario.epoch_s,
                float(inf["error_m"]),
                int(bool(inf["success"])),
                float(est[0]),
                float(est[1]),
                int(inf["num_measurements"]),
                fw,
                dt,
                search,
            ]
        )
    dts = [d for _, d in decisions]
    ep = [
        spec.label,
        episode,
        seed,
        len(infos) - 1,
        search,
        float(info["error_m"]),
        float(np.mean(dts)),
        wall,
    ]
    return {"rows": rows, "episode": ep}


@dataclass(frozen=True)
class _Task:
    phase: Phase
    index: int
    spec: PolicySpec
    episode: int
    seed: int
    scenario: ScenarioConfig
    estimator: EstimatorConfig


def _run_task(task: _Task) -> dict[str, Any]:
    """Run one task and never raise: errors come back with their traceback.

    BLAS runs single-threaded inside (threadpoolctl), in the workers and in this process
    alike: with one worker per core, a multi-threaded OpenBLAS is many times slower on the
    planners' small matrices, and the timing phase measures what the Monte Carlo phase runs.
    This is what ``OPENBLAS_NUM_THREADS=1`` did from outside before.
    """
    # threadpoolctl limits the libraries loaded so far: load scipy's OpenBLAS (numpy has its own)
    import scipy.linalg  # noqa: F401

    with threadpool_limits(limits=1, user_api="blas"):
        return _run_task_unlimited(task)


def _run_task_unlimited(task: _Task) -> dict[str, Any]:
    try:
        res = run_episode(
            task.spec,
            task.scenario,
            task.estimator,
            episode=task.episode,
            seed=task.seed,
            literal=task.phase == "timing",
        )
        return {"ok": True, **res}
    except Exception as exc:
        return {
            "ok": False,
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": (traceback.format_exc()),
        }


def _tasks(config: EvaluationConfig, phase: Phase) -> list[_Task]:
    n = config.episodes if phase == "mc" else min(config.timing_episodes, config.episodes)
    seeds = config.seeds()
    est = config.estimator
    assert est is not None  # EvaluationConfig resolves it
    # episode-major: a partial run holds the same episodes of every policy
    return [
        _Task(phase, i, spec, e, seeds[e], config.phase_scenario(phase), est)
        for e in range(n)
        for i, spec in enumerate(config.policies)
    ]
