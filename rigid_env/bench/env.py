"""Environment throughput and estimator-accuracy benchmark (``rigid-env bench env``).

Writes ``env.json``: env steps/s with random actions at paper defaults for the Gymnasium env
(raw and through ``gym.make``) and the PettingZoo parallel env, Gymnasium ``CartPole-v1``
steps/s from the same process as the machine's reference, and the estimate error of the
default grid-plus-refinement estimator against a 1 m reference grid on the same episodes.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from rigid_env.core.config import EstimatorConfig, RewardConfig, ScenarioConfig
from rigid_env.fileio import atomic_write

__all__ = ["estimator_accuracy", "run_env_bench"]


def _steps_per_s(env: Any, steps: int, seed: int, *, parallel: bool = False) -> float:
    rng = np.random.default_rng(seed)
    if parallel:
        agents = list(env.possible_agents)
        n = env.action_space(agents[0]).n
        acts = rng.integers(0, n, size=(steps, len(agents)))
        env.reset(seed=seed)
        t0 = time.perf_counter()
        for k in range(steps):
            if not env.agents:
                env.reset()
            env.step(dict(zip(agents, acts[k].tolist(), strict=True)))
        return steps / (time.perf_counter() - t0)
    space = env.action_space
    if isinstance(space, gym.spaces.MultiDiscrete):
        acts = rng.integers(0, space.nvec, size=(steps, len(space.nvec)))
    else:
        acts = rng.integers(0, space.n, size=steps)
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for k in range(steps):
        _, _, term, trunc, _ = env.step(acts[k])
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def estimator_accuracy(
    episodes: int,
    *,
    seed: int = 0,
    reference_spacing_m: float = 1.0,
    scenario: ScenarioConfig | None = None,
    estimator: EstimatorConfig | None = None,
) -> dict[str, Any]:
    """Default estimator against a fine reference grid on the same episodes (random actions).

    Both estimators see the same measurements; the reference keeps the same local refinement,
    so any difference comes from the coarse grid choosing another basin or a worse start.
    ``estimator``: the estimator checked (default ``EstimatorConfig()``); the reference is it
    with the fine grid.
    """
    from rigid_env.core.simulation import Simulation

    scen = scenario if scenario is not None else ScenarioConfig()
    est = estimator if estimator is not None else EstimatorConfig()
    fast = Simulation(scen, est, RewardConfig(kind="sparse"))
    ref_cfg = dataclasses.replace(est, grid_spacing_m=reference_spacing_m)
    ref = Simulation(scen, ref_cfg, RewardConfig(kind="sparse"))
    diffs, err_fast, err_ref = [], [], []
    rng = np.random.default_rng(seed)
    for ep in range(episodes):
        fast.reset([0], [np.random.default_rng([seed, ep])])
        ref.reset([0], [np.random.default_rng([seed, ep])])
        while True:
            a = rng.integers(0, scen.num_headings, size=(1, scen.num_uavs))
            fast.step(fast.headings_from_actions(a))
            ref.step(ref.headings_from_actions(a))
            diffs.append(float(np.hypot(*(fast.estimate[0] - ref.estimate[0]))))
            err_fast.append(float(fast.error[0]))
            err_ref.append(float(ref.error[0]))
            if fast.done[0]:
                break
    d = np.array(diffs)
    ef, er = np.array(err_fast), np.array(err_ref)
    return {
        "episodes": episodes,
        "epochs": int(d.size),
        "reference_spacing_m": reference_spacing_m,
        "default_spacing_m": EstimatorConfig().grid_spacing_m,
        "estimate_difference_m": {
            "median": float(np.median(d)),
            "p95": float(np.quantile(d, 0.95)),
            "max": float(d.max()),
            "fraction_over_1m": float(np.mean(d > 1.0)),
        },
        "rmse_default_m": float(np.sqrt(np.mean(ef**2))),
        "rmse_reference_m": float(np.sqrt(np.mean(er**2))),
        "success_rate_default": float(np.mean(ef <= 50.0)),
        "success_rate_reference": float(np.mean(er <= 50.0)),
    }


_FIRST_STEP = """
import time
t0 = time.perf_counter()
import gymnasium as gym
import rigid_env
env = gym.make("rigid_env/RSSLocalization-v0")
env.reset(seed=0)
env.step(env.action_space.sample())
print(time.perf_counter() - t0)
"""


def startup_times() -> dict[str, Any]:
    """Seconds from a fresh interpreter to the first ``gym.make`` + ``reset`` + ``step``.

    Run twice in new processes that share a new, empty ``NUMBA_CACHE_DIR``: the first compiles
    every kernel the step needs and writes the cache (what a user's first run after install
    costs), the second loads it (every later run).
    """
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory(prefix="rigid-env-numba-cache-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        times = []
        for _ in range(2):
            done = subprocess.run(
                [sys.executable, "-c", _FIRST_STEP],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            times.append(float(done.stdout.strip().splitlines()[-1]))
    return {
        "first_step_cold_cache_s": times[0],
        "first_step_warm_cache_s": times[1],
        "what": "python -c 'import gymnasium, rigid_env; gym.make(...); reset(); step()' in a "
        "new process, with an empty numba cache, then with the cache it wrote",
    }


def run_env_bench(
    out_dir: Path,
    *,
    steps: int = 20_000,
    accuracy_episodes: int = 5,
    seed: int = 0,
    accuracy_scenario: ScenarioConfig | None = None,
    startup: bool = False,
    scenario: ScenarioConfig | None = None,
    estimator: EstimatorConfig | None = None,
) -> dict[str, Any]:
    """Run the benchmark and write ``out_dir / "env.json"``; returns the figures.

    ``scenario``: the scenario of our envs' throughput and (unless ``accuracy_scenario`` is
    given) of the estimator check; default the paper's. ``estimator``: our envs' (default:
    the scenario's, :func:`~rigid_env.core.config.estimator_for`) and the estimator check's.

    ``startup``: also time a fresh process's first ``gym.make`` + ``reset`` + ``step``, with an
    empty numba cache (every kernel compiled) and then with that cache warm
    (:func:`startup_times`).
    """
    import rigid_env  # noqa: F401 - registers the env id

    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    if accuracy_episodes < 0:
        raise ValueError(f"accuracy_episodes must be >= 0, got {accuracy_episodes}")
    out_dir.mkdir(parents=True, exist_ok=True)
    from rigid_env.bench.planners import blas_threads

    with blas_threads(1) as blas:
        if accuracy_scenario is None:
            accuracy_scenario = scenario
        results = _measure(
            steps, accuracy_episodes, seed, accuracy_scenario, startup, scenario, estimator
        )
    results["machine"]["blas_threads"] = blas
    atomic_write(out_dir / "env.json", (json.dumps(results, indent=2) + "\n").encode())
    return results


def _measure(
    steps: int,
    accuracy_episodes: int,
    seed: int,
    accuracy_scenario: ScenarioConfig | None,
    startup: bool,
    scenario: ScenarioConfig | None = None,
    estimator: EstimatorConfig | None = None,
) -> dict[str, Any]:
    results: dict[str, Any] = {
        "command": f"rigid-env bench env --steps {steps} --accuracy-episodes {accuracy_episodes}",
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "python": platform.python_version(),
            "numpy": np.__version__,
        },
        "steps": steps,
        "scenario": None if scenario is None else dataclasses.asdict(scenario),
        "estimator": None if estimator is None else dataclasses.asdict(estimator),
    }
    from rigid_env.bench.vector import mpe_simple_spread_rate

    cart = gym.make("CartPole-v1")
    results["cartpole_v1_steps_per_s"] = _steps_per_s(cart, steps, seed)
    results["mpe_simple_spread_steps_per_s"] = mpe_simple_spread_rate(steps)
    from rigid_env.envs.gym_env import RSSLocalizationEnv
    from rigid_env.envs.pettingzoo_env import parallel_env

    results["gym_raw_steps_per_s"] = _steps_per_s(
        RSSLocalizationEnv(scenario, estimator=estimator), steps, seed
    )
    results["gym_make_steps_per_s"] = _steps_per_s(
        gym.make("rigid_env/RSSLocalization-v0", config=scenario, estimator=estimator), steps, seed
    )
    results["parallel_env_steps_per_s"] = _steps_per_s(
        parallel_env(config=scenario, estimator=estimator), steps, seed, parallel=True
    )
    results["cartpole_v1_steps_per_s_after"] = _steps_per_s(cart, steps, seed)
    results["mpe_simple_spread_steps_per_s_after"] = mpe_simple_spread_rate(steps)
    results["ratio_gym_raw_to_cartpole"] = (
        results["gym_raw_steps_per_s"] / results["cartpole_v1_steps_per_s"]
    )
    mpe = [results["mpe_simple_spread_steps_per_s"], results["mpe_simple_spread_steps_per_s_after"]]
    goal: dict[str, Any] = {
        "measure": "gym.make env steps/s (paper defaults, rigidity reward) / MPE2 simple_spread "
        "(3 agents) steps/s, the mean of the MPE runs before and after, same process",
        "target_ratio": 5.0,
        "stretch_ratio": 10.0,
    }
    if any(isinstance(m, dict) for m in mpe):
        goal["error"] = next(m["error"] for m in mpe if isinstance(m, dict))
    else:
        ref = 0.5 * (float(mpe[0]) + float(mpe[1]))
        goal["ratio_gym_make"] = results["gym_make_steps_per_s"] / ref
        goal["ratio_parallel_env"] = results["parallel_env_steps_per_s"] / ref
        goal["met"] = bool(goal["ratio_gym_make"] >= goal["target_ratio"])
        goal["stretch_met"] = bool(goal["ratio_gym_make"] >= goal["stretch_ratio"])
    results["goal"] = goal
    results["goal_met"] = bool(goal.get("met", False))
    if startup:
        results["startup"] = startup_times()
    if accuracy_episodes > 0:
        results["estimator_accuracy"] = estimator_accuracy(
            accuracy_episodes, seed=seed, scenario=accuracy_scenario, estimator=estimator
        )
    return results
