"""Batched-env throughput against ``num_envs`` (``rigid-env bench vector``).

Writes ``vector.json`` and ``vector.png``: env steps/s (sub-env steps per second, random
actions, paper defaults, one process) of the numpy-batched env
(:class:`~rigid_env.envs.vector_env.RSSLocalizationVectorEnv`) with the default rigidity reward and
with the sparse reward, of ``gym.make_vec(..., vectorization_mode="sync")`` over the single env,
and, from the same run when installed (the optional ``bench`` extra), PettingZoo MPE
``simple_spread`` (3 agents, ``mpe2``) and VMAS ``simple_spread`` on the CPU (``vmas``), and
``step_breakdown`` (:func:`step_breakdown`): where one step call at 1,024 envs spends its time.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
import platform
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numba
import numpy as np

from rigid_env.bench.planners import blas_threads
from rigid_env.core.config import EstimatorConfig, ScenarioConfig
from rigid_env.core.kernels import numba_threads_available
from rigid_env.fileio import atomic_write

__all__ = ["run_vector_bench", "step_breakdown"]

DEFAULT_SIZES = (1, 4, 16, 64, 256, 1024, 4096)


def _rate(
    step: Callable[[], object], num_envs: int, min_env_steps: int, min_calls: int = 3
) -> float:
    """Sub-env steps per second of ``step`` (one call steps ``num_envs`` sub-envs)."""
    calls = max(min_calls, -(-min_env_steps // num_envs))
    step()  # warm-up (first-call allocations)
    t0 = time.perf_counter()
    for _ in range(calls):
        step()
    return calls * num_envs / (time.perf_counter() - t0)


def _episode_calls(scenario: ScenarioConfig | None = None) -> int:
    """Step calls that take every sub-env through one whole episode and its autoreset.

    The cost of an epoch grows with the episode (more measurements for the estimator's
    refinement, a larger rigidity framework until pruning caps it), so a rate taken over the
    first few epochs after a reset overstates the throughput several times.
    """
    return (scenario if scenario is not None else ScenarioConfig()).horizon_epochs + 1


def _batched(
    n: int,
    kind: str,
    min_env_steps: int,
    threads: int,
    scenario: ScenarioConfig | None = None,
    estimator: EstimatorConfig | None = None,
) -> float:
    from rigid_env.core.config import RewardConfig
    from rigid_env.envs.vector_env import RSSLocalizationVectorEnv

    env = RSSLocalizationVectorEnv(
        num_envs=n,
        config=scenario,
        estimator=estimator,
        reward=RewardConfig(kind=kind),  # type: ignore[arg-type]
        num_threads=threads,
    )
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    nvec = env.single_action_space.nvec  # type: ignore[attr-defined]
    return _rate(
        lambda: env.step(rng.integers(0, nvec, size=(n, len(nvec)))),
        n,
        min_env_steps,
        min_calls=_episode_calls(scenario),
    )


def _sync(
    n: int,
    min_env_steps: int,
    scenario: ScenarioConfig | None = None,
    estimator: EstimatorConfig | None = None,
) -> float:
    import gymnasium as gym

    import rigid_env

    envs = gym.make_vec(
        rigid_env.ENV_ID,
        num_envs=n,
        vectorization_mode="sync",
        config=scenario,
        estimator=estimator,
    )
    envs.reset(seed=0)
    envs.action_space.seed(0)
    return _rate(
        lambda: envs.step(envs.action_space.sample()),
        n,
        min_env_steps,
        min_calls=_episode_calls(scenario),
    )


def mpe_simple_spread_rate(min_env_steps: int) -> float | dict[str, str]:
    """Env steps/s of PettingZoo MPE ``simple_spread`` (3 agents, ``mpe2``), random actions.

    ``mpe2`` 1.2 renamed ``simple_spread_v3`` to ``simple_spread_v4``: the newest present is
    used. A missing reference is an ``{"error": ...}`` entry, never a silent null.
    """
    try:
        import mpe2
    except ImportError as exc:
        return {"error": f"mpe2 is not installed (pip install 'rigid-env[bench]'): {exc}"}
    module = None
    for name in ("simple_spread_v4", "simple_spread_v3"):
        try:
            module = importlib.import_module(f"mpe2.{name}")
            break
        except ImportError:
            continue
    if module is None:
        version = getattr(mpe2, "__version__", "?")
        return {"error": f"mpe2 {version} has neither simple_spread_v4 nor simple_spread_v3"}
    env = module.parallel_env(N=3, max_cycles=25)
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def step() -> None:
        if not env.agents:
            env.reset()
        env.step({a: int(rng.integers(0, env.action_space(a).n)) for a in env.agents})

    return _rate(step, 1, min_env_steps)


def _vmas(n: int, min_env_steps: int, threads: int) -> float:
    import torch
    import vmas

    old = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        torch.manual_seed(0)
        env = vmas.make_env(
            "simple_spread", num_envs=n, device="cpu", continuous_actions=False, seed=0
        )
        env.reset()

        def step() -> None:
            env.step([torch.randint(0, 5, (n,)) for _ in range(env.n_agents)])

        return _rate(step, n, min_env_steps)
    finally:
        torch.set_num_threads(old)


def _vmas_rates(sizes: Sequence[int], min_env_steps: int, threads: Sequence[int]) -> dict[str, Any]:
    try:
        import torch  # noqa: F401
        import vmas  # noqa: F401
    except ImportError as exc:
        return {"error": f"vmas is not installed (pip install 'rigid-env[bench]'): {exc}"}
    return {str(t): [_vmas(n, min_env_steps, t) for n in sizes] for t in threads}


def step_breakdown(
    num_envs: int,
    *,
    warm_calls: int = 100,
    calls: int = 20,
    scenario: ScenarioConfig | None = None,
    estimator: EstimatorConfig | None = None,
) -> dict[str, Any]:
    """Where one step call of the batched env (rigidity reward) spends its time.

    The env is stepped ``warm_calls`` times (to mid-episode, where the estimator's refinement
    runs over ~200 measurements), then ``calls`` more with the simulation's parts wrapped in
    timers. Returns milliseconds per step call: the epoch kernel (flight, measurement,
    likelihood grid, estimate, Cramer-Rao covariance, reward queue and reward), the
    observations, everything else (actions, infos, the vector API), the total, and
    ``of_which_rigidity_reward``: the reward's ``sigma_k`` solves of the same frameworks timed
    on their own (a part of the epoch kernel).
    """
    from rigid_env.envs.vector_env import RSSLocalizationVectorEnv

    env = RSSLocalizationVectorEnv(num_envs=num_envs, config=scenario, estimator=estimator)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    nvec = env.single_action_space.nvec  # type: ignore[attr-defined]
    for _ in range(warm_calls):
        env.step(rng.integers(0, nvec, size=(num_envs, len(nvec))))
    spent = {"epoch_kernel": 0.0, "observations": 0.0}
    sim = env.sim

    def timed(key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def run(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[key] += time.perf_counter() - t0

        return run

    sim._epoch = timed("epoch_kernel", sim._epoch)  # type: ignore[method-assign]
    sim.central_observations = timed(  # type: ignore[method-assign]
        "observations", sim.central_observations
    )
    t0 = time.perf_counter()
    for _ in range(calls):
        env.step(rng.integers(0, nvec, size=(num_envs, len(nvec))))
    total = time.perf_counter() - t0
    out = {k: 1e3 * v / calls for k, v in spent.items()}
    out["other"] = 1e3 * total / calls - sum(out.values())
    out["total"] = 1e3 * total / calls
    # The kernel computes the reward's sigma_k inside the epoch; time the same solves (the
    # frameworks of the last epoch) on their own, as a part of epoch_kernel.
    from rigid_env.core.rigidity import sigma_k_sizes

    sigma_k_sizes(sim.frame, sim.frame_n)  # untimed: loads (or compiles) the kernel
    t0 = time.perf_counter()
    for _ in range(calls):
        sigma_k_sizes(sim.frame, sim.frame_n)
    out["of_which_rigidity_reward"] = 1e3 * (time.perf_counter() - t0) / calls
    return {
        "num_envs": num_envs,
        "after_calls": warm_calls,
        "threads": numba.get_num_threads(),
        "ms_per_step_call": out,
    }


def _best(per_threads: dict[str, list[float]]) -> list[float]:
    """Per size, the rate at the fastest thread count."""
    return [max(v) for v in zip(*per_threads.values(), strict=True)]


def run_vector_bench(
    out_dir: Path,
    *,
    sizes: Sequence[int] = DEFAULT_SIZES,
    sync_max: int = 64,
    min_env_steps: int = 4096,
    threads: Sequence[int] | None = None,
    scenario: ScenarioConfig | None = None,
    estimator: EstimatorConfig | None = None,
) -> dict[str, Any]:
    """Measure, write ``out_dir / "vector.json"`` and ``vector.png``; return the figures.

    ``threads``: the kernel (and VMAS torch) thread counts to measure, default 1 and every
    count up to the cores numba sees (2 here). ``scenario``: our envs' (default: the paper's);
    ``estimator``: our envs' (default: the scenario's).
    """
    if not sizes or any(int(n) < 1 for n in sizes):
        raise ValueError(f"sizes must be integers >= 1, got {tuple(sizes)!r}")
    if min_env_steps < 1:
        raise ValueError(f"min_env_steps must be >= 1, got {min_env_steps}")
    top = numba_threads_available()
    threads = tuple(range(1, min(top, 2) + 1)) if threads is None else tuple(threads)
    if not threads or any(isinstance(t, bool) or not 1 <= int(t) <= top for t in threads):
        raise ValueError(f"threads must be integers in [1, {top}], got {threads!r}")
    out_dir.mkdir(parents=True, exist_ok=True)
    sizes = [int(n) for n in sizes]
    with blas_threads(1) as blas:
        res = _measure(sizes, sync_max, min_env_steps, threads, top, scenario, estimator)
    res["machine"]["blas_threads"] = blas
    atomic_write(out_dir / "vector.json", (json.dumps(res, indent=2) + "\n").encode())
    _plot(res, out_dir / "vector.png")
    return res


def _measure(
    sizes: list[int],
    sync_max: int,
    min_env_steps: int,
    threads: tuple[int, ...],
    top: int,
    scenario: ScenarioConfig | None = None,
    estimator: EstimatorConfig | None = None,
) -> dict[str, Any]:
    res: dict[str, Any] = {
        "command": "rigid-env bench vector",
        "machine": {
            "platform": platform.platform(),
            "cpu_count": os.cpu_count(),
            "numba_threads": top,
            "openblas_num_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        },
        "num_envs": sizes,
        "threads": list(threads),
        "min_env_steps": min_env_steps,
        "scenario": None if scenario is None else dataclasses.asdict(scenario),
        "estimator": None if estimator is None else dataclasses.asdict(estimator),
        "rigid_env_calls_per_rate": (
            f"at least {_episode_calls(scenario)} (a whole episode of every sub-env and its "
            "autoreset)"
        ),
    }
    for kind in ("rigidity", "sparse"):
        per = {
            str(t): [_batched(n, kind, min_env_steps, t, scenario, estimator) for n in sizes]
            for t in threads
        }
        res[f"batched_{kind}_by_threads"] = per
        res[f"batched_{kind}"] = _best(per)
    res["sync_num_envs"] = [n for n in sizes if n <= sync_max]
    res["sync"] = [_sync(n, min_env_steps, scenario, estimator) for n in res["sync_num_envs"]]
    res["mpe_simple_spread_single"] = mpe_simple_spread_rate(min_env_steps)
    vm = _vmas_rates(sizes, min_env_steps, threads)
    res["vmas_simple_spread_by_threads"] = vm
    res["vmas_simple_spread"] = vm if "error" in vm else _best(vm)
    goal_n = 1024
    res["step_breakdown"] = step_breakdown(
        min(goal_n, max(sizes)), scenario=scenario, estimator=estimator
    )
    if goal_n in sizes:
        i = sizes.index(goal_n)
        ours = res["batched_rigidity"][i]
        goal: dict[str, Any] = {
            "num_envs": goal_n,
            "batched_rigidity": ours,
            "measure": "batched env (rigidity reward, whole episodes) / VMAS simple_spread CPU, "
            "each at its fastest thread count",
            "target_ratio": 0.25,
        }
        if "error" in vm:
            goal["error"] = vm["error"]
        else:
            goal["vmas_simple_spread"] = res["vmas_simple_spread"][i]
            goal["ratio"] = ours / res["vmas_simple_spread"][i]
            goal["met"] = bool(goal["ratio"] >= 0.25)
        res["goal"] = goal
    return res


def _plot(res: dict[str, Any], path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 4.8), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    n = res["num_envs"]
    ax.loglog(
        n,
        res["batched_rigidity"],
        "o-",
        label="rigid-env batched (rigidity reward, fastest threads)",
    )
    ax.loglog(n, res["batched_sparse"], "o-", label="rigid-env batched (sparse reward)")
    ax.loglog(res["sync_num_envs"], res["sync"], "s--", label="gym.make_vec sync (single env)")
    if "error" not in res["vmas_simple_spread_by_threads"]:
        ax.loglog(n, res["vmas_simple_spread"], "^-", label="VMAS simple_spread (CPU)")
    if not isinstance(res["mpe_simple_spread_single"], dict):
        ax.axhline(res["mpe_simple_spread_single"], ls=":", c="grey", label="MPE simple_spread")
    ax.set_xlabel("num_envs (episodes per step call)")
    ax.set_ylabel("env steps / s (one process)")
    ax.set_title("Throughput of batched environments")
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
