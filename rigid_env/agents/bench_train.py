"""PPO training throughput by VecEnv kind (``rigid-env bench train``).

Trains PPO (``rigid-env train``'s own :func:`rigid_env.agents.ppo.train`, central mode, paper
defaults, rigidity reward) for the same number of timesteps with each VecEnv: SB3's ``DummyVecEnv``
and ``SubprocVecEnv`` of single envs, and the numpy-batched env behind
:class:`rigid_env.agents.sb3_adapters.BatchedVecEnv`, at several ``n_envs``. Every case keeps the
rollout at the same size (``n_envs * n_steps`` transitions) and the same update (minibatch, epochs),
so the cases differ only in how the transitions are collected. Writes ``train.json`` and
``train.png``: env steps/s of ``model.learn`` (collection and updates; SubprocVecEnv's worker
start-up excluded), and the goal ratio best batched / best SubprocVecEnv.

The team entries (:data:`TEAM_CASES`, on ``rigid_env/RSSSearchTeam-v0``, 4 UAVs) train one
multi-agent learner each for the same env steps, and report env steps/s (an env step is one
epoch of the whole team: ``I`` agent samples): ``sb3-shared-pettingzoo`` (SB3 shared PPO on
:class:`rigid_env.agents.sb3_adapters.ParallelEnvVecEnv` copies of the PettingZoo env: the path
before the batched one) and ``sb3-shared-batched`` (the same PPO on
:class:`rigid_env.agents.sb3_adapters.SharedBatchedVecEnv`: one batched simulation call per step),
with the shared run's hyper-parameters of ``results/suite/make.sh`` (2,048 env steps = 8,192
samples per rollout, minibatch 256, 10 epochs) in every entry. Each entry also reports its
VecEnv alone (``vecenv_env_steps_per_s``: random actions, no learner), which separates the
collection from PPO's update, and PPO's update alone (``update_s``: one ``model.train()`` on the
last rollout; ``update_bound_env_steps_per_s``: the rate those hyper-parameters allow with an env
that costs nothing). ``sb3-shared-batched-b2048`` is the batched entry with a minibatch of
:data:`SB3_LARGE_BATCH` (the goal's intent with other hyper-parameters). MAPPO and IPPO
(``mappo``, ``ippo``: :func:`rigid_env.agents.marl.train_marl` with
:class:`~rigid_env.agents.marl.MarlConfig`'s defaults,
at least :data:`MARL_ROLLOUTS` rollouts; ``mappo-torch2``: the same with the update on two torch
threads; ``mappo-e4-torch2``: with 4 epochs too) and the two batched envs alone
(``gym-vector-alone``: the Gymnasium vector env; ``marl-env-alone``: the TorchRL multi-agent
view, stepped as a collector steps it) are entries too. A learner is
one function in :data:`TEAM_RUNNERS` (name -> ``(n_envs, timesteps, scenario, reward,
folder) -> row``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rigid_env.fileio import atomic_write

if TYPE_CHECKING:
    from rigid_env.core.config import ScenarioConfig

__all__ = ["DEFAULT_CASES", "TEAM_CASES", "TEAM_RUNNERS", "TEAM_SCENARIO", "run_train_bench"]

ROLLOUT = 2048
"""Transitions per rollout in every case (``n_envs * n_steps``)."""

DEFAULT_CASES: tuple[tuple[str, int], ...] = (
    ("dummy", 8),
    ("subproc", 2),
    ("subproc", 8),
    ("batched", 8),
    ("batched", 64),
    ("batched", 256),
    ("batched", 1024),
)
"""``(vec, n_envs)`` of the default run; ``n_steps = ROLLOUT // n_envs``."""


TEAM_SCENARIO = "rigid_env/RSSSearchTeam-v0"
"""The team entries' scenario (unless the bench is given one)."""
TEAM_ROLLOUT = 2048
"""Env steps per rollout of the team entries (``n_envs * n_steps``; ``x I`` agent samples)."""
TEAM_CASES: tuple[tuple[str, int], ...] = (
    ("gym-vector-alone", 1024),
    ("marl-env-alone", 1024),
    ("mappo", 512),
    ("mappo-torch2", 512),
    ("mappo-e4-torch2", 512),
    ("ippo", 512),
    ("sb3-shared-pettingzoo", 16),
    ("sb3-shared-batched", 16),
    ("sb3-shared-batched", 64),
    ("sb3-shared-batched", 256),
    ("sb3-shared-batched-b2048", 256),
)
"""``(entry, n_envs)`` of the default run's team entries (``n_steps = TEAM_ROLLOUT // n_envs``;
16 is ``results/suite/make.sh``'s)."""


def _vecenv_rate(venv: Any, env_steps: int, num_agents: int) -> float:
    """Env steps/s of an SB3 VecEnv alone under uniform random actions (``num_agents`` slots
    per env step), over at least one whole episode of every env."""
    import time

    import numpy as np

    rng = np.random.default_rng(0)
    n = venv.action_space.n
    venv.seed(0)
    venv.reset()
    venv.step(rng.integers(0, n, size=venv.num_envs))  # warm-up
    calls = max(-(-env_steps * num_agents // venv.num_envs), 201)
    acts = rng.integers(0, n, size=(calls, venv.num_envs))
    t0 = time.perf_counter()
    for a in acts:
        venv.step(a)
    return calls * venv.num_envs / num_agents / (time.perf_counter() - t0)


SB3_LARGE_BATCH = 2048
"""Minibatch (agent samples) of the ``sb3-shared-batched-b2048`` entry: the same rollout and
epochs with 8x the minibatch of the suite's shared runs, so 8x fewer Adam steps per sample."""


def _sb3_shared(vec: str, batch_size: int | None = None) -> Callable[..., dict[str, Any]]:
    """The runner of SB3 shared PPO with ``vec`` ("batched" or "pettingzoo"), with
    TrainConfig's minibatch or ``batch_size``."""

    def run(
        n_envs: int, timesteps: int, scenario: ScenarioConfig, reward: str, folder: Path
    ) -> dict[str, Any]:
        from rigid_env.agents.ppo import TrainConfig, make_vec_env, train
        from rigid_env.core.config import RewardConfig, estimator_for

        n_steps = max(TEAM_ROLLOUT // n_envs, 2)
        cfg = TrainConfig(
            mode="shared",
            vec=vec,  # type: ignore[arg-type]
            n_envs=n_envs,
            n_steps=n_steps,
            timesteps=timesteps,
            checkpoint_every=0,
            seed=0,
            out=str(folder / f"shared-{vec}-{n_envs}-{reward}-b{batch_size or 'default'}"),
        )
        if batch_size:
            cfg = dataclasses.replace(cfg, batch_size=batch_size)
        rew = RewardConfig(kind=reward)  # type: ignore[arg-type]
        res = train(cfg, scenario, reward=rew, progress=False)
        # the update alone, on the last rollout still in the buffer: the rate this PPO's
        # hyper-parameters allow with an env that costs nothing (the floor of the learner)
        import time

        assert res.model is not None
        t0 = time.perf_counter()
        res.model.train()
        update_s = time.perf_counter() - t0
        venv = make_vec_env(cfg, scenario, estimator_for(scenario), rew)
        alone = _vecenv_rate(venv, min(timesteps, 8192), scenario.num_uavs)
        venv.close()
        return {
            "n_steps": n_steps,
            "batch_size": cfg.batch_size,
            "n_epochs": cfg.n_epochs,
            "env_steps": res.env_steps,
            "sb3_timesteps": res.num_timesteps,
            "wall_s": res.wall_time_s,
            "env_steps_per_s": res.env_steps_per_s,
            "vecenv_env_steps_per_s": alone,
            "update_s": update_s,
            "update_bound_env_steps_per_s": n_envs * n_steps / update_s,
        }

    return run


FAST_MAPPO_EPOCHS = 4
"""Epochs of the ``mappo-e4-torch2`` entry: MarlConfig's defaults with 4 epochs instead of 10
and the update on two torch threads (on the team of 4 it reached the defaults' validation T80
with twice the env steps, in less wall time; docs/method.md 8b)."""

MARL_ROLLOUTS = 3
"""Rollouts that each MAPPO/IPPO entry trains at least (its rollout is ``n_envs x 32`` env
steps, 16,384 at the default 512 envs: far more than the SB3 entries')."""


def _marl(
    algo: str, torch_threads: int = 1, n_epochs: int | None = None
) -> Callable[..., dict[str, Any]]:
    """The runner of ``rigid-env train --algo <algo>`` with MarlConfig's defaults
    (``torch_threads``: the update's torch threads, ``--torch-threads``; the default is 1;
    ``n_epochs``: another number of epochs, ``--n-epochs``)."""

    def run(
        n_envs: int, timesteps: int, scenario: ScenarioConfig, reward: str, folder: Path
    ) -> dict[str, Any]:
        import torch

        from rigid_env.agents.marl import MarlConfig, train_marl
        from rigid_env.core.config import RewardConfig

        base = MarlConfig(algo=algo, n_envs=n_envs, torch_threads=torch_threads)  # type: ignore[arg-type]
        if n_epochs is not None:
            base = dataclasses.replace(base, n_epochs=n_epochs)
        steps = max(timesteps, MARL_ROLLOUTS * base.frames_per_batch)
        cfg = dataclasses.replace(
            base,
            timesteps=steps,
            checkpoint_every=0,
            out=str(folder / f"{algo}-{n_envs}-t{torch_threads}-e{base.n_epochs}"),
        )
        before = torch.get_num_threads()
        rew = RewardConfig(kind=reward)  # type: ignore[arg-type]
        try:
            res = train_marl(cfg, scenario, reward=rew, progress=False)
        finally:
            torch.set_num_threads(before)  # the entries after this one keep the bench's threads
        return {
            "torch_threads": torch_threads,
            "n_steps": cfg.n_steps,
            "batch_size": cfg.batch_size,
            "n_epochs": cfg.n_epochs,
            "net_arch": list(cfg.net_arch),
            "critic_arch": list(cfg.critic_arch),
            "agent_id": cfg.agent_id,
            "env_steps": res.env_steps,
            "wall_s": res.wall_time_s,
            "env_steps_per_s": res.env_steps_per_s,
        }

    return run


def _env_alone(kind: str) -> Callable[..., dict[str, Any]]:
    """The batched env alone under uniform random actions: ``kind`` "gym-vector" (the
    Gymnasium vector env) or "marl" (the TorchRL multi-agent view, through TorchRL's
    ``step_and_maybe_reset`` as a collector steps it)."""

    def run(
        n_envs: int, timesteps: int, scenario: ScenarioConfig, reward: str, folder: Path
    ) -> dict[str, Any]:
        import time

        import numpy as np

        from rigid_env.core.config import RewardConfig

        rew = RewardConfig(kind=reward)  # type: ignore[arg-type]
        calls = max(-(-timesteps // n_envs), 64)
        rng = np.random.default_rng(0)
        acts = rng.integers(0, scenario.num_headings, size=(calls + 1, n_envs, scenario.num_uavs))
        if kind == "gym-vector":
            from rigid_env.envs.vector_env import RSSLocalizationVectorEnv

            venv = RSSLocalizationVectorEnv(n_envs, scenario, reward=rew)
            venv.reset(seed=0)
            venv.step(acts[0])  # warm-up
            t0 = time.perf_counter()
            for a in acts[1:]:
                venv.step(a)
            wall = time.perf_counter() - t0
        else:
            import torch

            from rigid_env.envs.torchrl_env import GROUP, RSSMultiAgentEnv

            env = RSSMultiAgentEnv(scenario, num_envs=n_envs, reward=rew)
            env.set_seed(0)
            td = env.reset()
            t_acts = torch.from_numpy(acts)
            td[GROUP, "action"] = t_acts[0]
            _, td = env.step_and_maybe_reset(td)  # warm-up
            t0 = time.perf_counter()
            for a in t_acts[1:]:
                td[GROUP, "action"] = a
                _, td = env.step_and_maybe_reset(td)
            wall = time.perf_counter() - t0
        return {
            "env_steps": calls * n_envs,
            "wall_s": wall,
            "env_steps_per_s": calls * n_envs / wall,
        }

    return run


TEAM_RUNNERS: dict[str, Callable[..., dict[str, Any]]] = {
    "gym-vector-alone": _env_alone("gym-vector"),
    "marl-env-alone": _env_alone("marl"),
    "mappo": _marl("mappo"),
    "mappo-torch2": _marl("mappo", torch_threads=2),
    "mappo-e4-torch2": _marl("mappo", torch_threads=2, n_epochs=FAST_MAPPO_EPOCHS),
    "ippo": _marl("ippo"),
    "sb3-shared-pettingzoo": _sb3_shared("pettingzoo"),
    "sb3-shared-batched": _sb3_shared("batched"),
    "sb3-shared-batched-b2048": _sb3_shared("batched", SB3_LARGE_BATCH),
}
"""The team entries: name -> ``(n_envs, timesteps, scenario, reward, folder) -> row`` (the
row holds at least ``env_steps_per_s``)."""


def _team_goal(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """SB3 shared PPO on the batched kernel against the PettingZoo path, same everything."""
    old = {r["n_envs"]: r for r in rows if r["entry"] == "sb3-shared-pettingzoo"}
    new = [r for r in rows if r["entry"] == "sb3-shared-batched"]
    same = [r for r in new if r["n_envs"] in old]
    if not old or not new:
        return None
    ref = old[same[0]["n_envs"]] if same else max(old.values(), key=lambda r: r["n_envs"])
    best = max(new, key=lambda r: r["env_steps_per_s"])
    out: dict[str, Any] = {
        "measure": "SB3 shared PPO env steps/s (model.learn wall time), batched kernel / "
        "PettingZoo copies, the same PPO hyper-parameters (rollout, minibatch, epochs)",
        "pettingzoo_n_envs": ref["n_envs"],
        "pettingzoo_steps_per_s": ref["env_steps_per_s"],
        "best_batched_n_envs": best["n_envs"],
        "best_batched_steps_per_s": best["env_steps_per_s"],
        "batched_over_pettingzoo": best["env_steps_per_s"] / ref["env_steps_per_s"],
        "vecenv_alone_batched_over_pettingzoo": max(r["vecenv_env_steps_per_s"] for r in new)
        / ref["vecenv_env_steps_per_s"],
        "target": 3.0,
    }
    if all("update_bound_env_steps_per_s" in r for r in new):
        # SB3's update alone caps any VecEnv at this rate with these hyper-parameters: a ratio
        # below the target means no env, however fast, meets it with the same PPO settings
        bound = max(r["update_bound_env_steps_per_s"] for r in new)
        out["update_bound_env_steps_per_s"] = bound
        out["update_bound_over_pettingzoo"] = bound / ref["env_steps_per_s"]
    if same:
        out["batched_over_pettingzoo_same_n_envs"] = (
            same[0]["env_steps_per_s"] / ref["env_steps_per_s"]
        )
    out["met"] = bool(out["batched_over_pettingzoo"] >= 3.0)
    large = [r for r in rows if r["entry"] == "sb3-shared-batched-b2048"]
    if large:
        # the goal's intent with other hyper-parameters: the batched kernel with a minibatch
        # the update can keep up with (not the literal goal, which fixes the hyper-parameters)
        top = max(large, key=lambda r: r["env_steps_per_s"])
        out["variant_batch_size"] = top["batch_size"]
        out["variant_steps_per_s"] = top["env_steps_per_s"]
        out["variant_over_pettingzoo"] = top["env_steps_per_s"] / ref["env_steps_per_s"]
    return out


def _marl_goals(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """MAPPO's env steps/s against 10,000 (stretch 25,000), and the multi-agent view alone
    against the Gymnasium vector env alone (within 10 %), where both were measured."""
    out: dict[str, Any] = {}
    by = {r["entry"]: r for r in rows}
    if "mappo" in by:
        rate = by["mappo"]["env_steps_per_s"]
        out["goal_mappo"] = {
            "measure": "MAPPO training env steps/s (collection and updates), team of 4, "
            "MarlConfig's defaults",
            "n_envs": by["mappo"]["n_envs"],
            "env_steps_per_s": rate,
            "ippo_env_steps_per_s": by["ippo"]["env_steps_per_s"] if "ippo" in by else None,
            "target": 10_000,
            "stretch": 25_000,
            "met": bool(rate >= 10_000),
            "stretch_met": bool(rate >= 25_000),
        }
        if "mappo-torch2" in by:
            # the same hyper-parameters with the update on both cores (--torch-threads 2): a
            # run alone on the 2-core machine, not the training queue's two runs at a time
            rate2 = by["mappo-torch2"]["env_steps_per_s"]
            out["goal_mappo"]["torch2_env_steps_per_s"] = rate2
            out["goal_mappo"]["torch2_met"] = bool(rate2 >= 10_000)
        if "mappo-e4-torch2" in by:
            # fewer epochs on both cores: hyper-parameters that learn with more env steps
            rate4 = by["mappo-e4-torch2"]["env_steps_per_s"]
            out["goal_mappo"]["e4_torch2_env_steps_per_s"] = rate4
            out["goal_mappo"]["e4_torch2_n_epochs"] = by["mappo-e4-torch2"]["n_epochs"]
            out["goal_mappo"]["e4_torch2_met"] = bool(rate4 >= 10_000)
    if "marl-env-alone" in by and "gym-vector-alone" in by:
        ratio = by["marl-env-alone"]["env_steps_per_s"] / by["gym-vector-alone"]["env_steps_per_s"]
        out["goal_marl_env"] = {
            "measure": "batched multi-agent TorchRL env alone / batched Gymnasium env alone, "
            "random actions, same n_envs",
            "marl_env_steps_per_s": by["marl-env-alone"]["env_steps_per_s"],
            "gym_vector_env_steps_per_s": by["gym-vector-alone"]["env_steps_per_s"],
            "ratio": ratio,
            "target": 0.9,
            "met": bool(ratio >= 0.9),
        }
    return out


def _case(
    vec: str,
    n_envs: int,
    timesteps: int,
    reward: str,
    folder: Path,
    scenario: ScenarioConfig | None = None,
) -> dict[str, Any]:
    from rigid_env.agents.ppo import TrainConfig, train
    from rigid_env.core.config import RewardConfig

    n_steps = max(ROLLOUT // n_envs, 2)
    cfg = TrainConfig(
        mode="central",
        vec=vec,  # type: ignore[arg-type]
        n_envs=n_envs,
        n_steps=n_steps,
        timesteps=timesteps,
        checkpoint_every=0,
        seed=0,
        out=str(folder / f"{vec}-{n_envs}-{reward}"),
    )
    rew = RewardConfig(kind=reward)  # type: ignore[arg-type]
    res = train(cfg, scenario, reward=rew, progress=False)
    return {
        "vec": vec,
        "n_envs": n_envs,
        "n_steps": n_steps,
        "reward": reward,
        "timesteps": res.num_timesteps,
        "wall_s": res.wall_time_s,
        "env_steps_per_s": res.env_steps_per_s,
    }


def run_train_bench(
    out: str | Path,
    *,
    timesteps: int = 16_384,
    cases: Sequence[tuple[str, int]] = DEFAULT_CASES,
    rewards: Sequence[str] = ("rigidity",),
    team_cases: Sequence[tuple[str, int]] = TEAM_CASES,
    team_timesteps: int = 16_384,
    scenario: ScenarioConfig | None = None,
) -> dict[str, Any]:
    """Run every case, write ``train.json`` and ``train.png`` into ``out``; return the figures.

    ``timesteps``: env steps per central case; ``team_timesteps``: env steps per team entry
    (``team_cases``, each ``(name in TEAM_RUNNERS, n_envs)``; empty: none). ``scenario``:
    every case's (default: the paper's for the central cases, :data:`TEAM_SCENARIO`'s for the
    team entries); the team entries need one with several UAVs to mean anything.
    """
    if timesteps < ROLLOUT:
        raise ValueError(f"timesteps must be >= {ROLLOUT} (one rollout), got {timesteps}")
    if team_cases and team_timesteps < TEAM_ROLLOUT:
        raise ValueError(
            f"team_timesteps must be >= {TEAM_ROLLOUT} (one rollout), got {team_timesteps}"
        )
    for name, n in team_cases:
        if name not in TEAM_RUNNERS:
            raise ValueError(
                f"team_cases: entry must be one of {sorted(TEAM_RUNNERS)}, got {name!r}"
            )
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"team_cases: n_envs must be an integer >= 1, got {n!r}")
    for vec, n in cases:
        if vec not in ("dummy", "subproc", "batched"):
            raise ValueError(f"cases: vec must be dummy, subproc or batched, got {vec!r}")
        if not isinstance(n, int) or n < 1:
            raise ValueError(f"cases: n_envs must be an integer >= 1, got {n!r}")
    import torch

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    from rigid_env.bench.planners import blas_threads
    from rigid_env.envs.scenarios import SCENARIOS

    team_scenario = scenario if scenario is not None else SCENARIOS[TEAM_SCENARIO].config()
    team_reward = rewards[0] if rewards else "rigidity"
    team: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp, blas_threads(1):
        for reward in rewards:
            for vec, n in cases:
                rows.append(_case(vec, n, timesteps, reward, Path(tmp), scenario))
                r = rows[-1]
                print(f"{reward:9s} {vec:8s} n_envs={n:5d}  {r['env_steps_per_s']:9.1f} steps/s")
        for name, n in team_cases:
            row = {"entry": name, "n_envs": n, "reward": team_reward}
            row.update(TEAM_RUNNERS[name](n, team_timesteps, team_scenario, team_reward, Path(tmp)))
            team.append(row)
            print(
                f"team {name:22s} n_envs={n:5d}  {row['env_steps_per_s']:9.1f} env steps/s"
                + (
                    f" (VecEnv alone {row['vecenv_env_steps_per_s']:.0f})"
                    if "vecenv_env_steps_per_s" in row
                    else ""
                )
            )
    res: dict[str, Any] = {
        "what": "PPO training env steps/s (model.learn wall time), central mode, paper defaults",
        "rollout_transitions": ROLLOUT,
        "batch_size": 256,
        "n_epochs": 10,
        "timesteps_per_case": timesteps,
        "cases": rows,
        "scenario": None if scenario is None else dataclasses.asdict(scenario),
        "team": {
            "scenario": dataclasses.asdict(team_scenario),
            "scenario_id": TEAM_SCENARIO if scenario is None else None,
            "rollout_env_steps": TEAM_ROLLOUT,
            "timesteps_per_entry": team_timesteps,
            "entries": team,
        },
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "torch_threads": torch.get_num_threads(),
            "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
        },
    }
    for reward in rewards:
        best = {
            vec: max(
                (r["env_steps_per_s"] for r in rows if r["vec"] == vec and r["reward"] == reward),
                default=None,
            )
            for vec in ("dummy", "subproc", "batched")
        }
        if best["batched"] and best["subproc"]:
            ratio = best["batched"] / best["subproc"]
            res[f"goal_{reward}"] = {
                "best_batched_steps_per_s": best["batched"],
                "best_subproc_steps_per_s": best["subproc"],
                "best_dummy_steps_per_s": best["dummy"],
                "batched_over_subproc": ratio,
                "target": 3.0,
                "met": ratio >= 3.0,
            }
    goal = _team_goal(team)
    if goal is not None:
        res["goal_sb3_shared"] = goal
    res.update(_marl_goals(team))
    atomic_write(out / "train.json", (json.dumps(res, indent=2) + "\n").encode())
    _plot(out / "train.png", rows, rewards, team)
    return res


def _plot(
    path: Path,
    rows: list[dict[str, Any]],
    rewards: Sequence[str],
    team: Sequence[dict[str, Any]] = (),
) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    panels = int(bool(rows)) + int(bool(team))
    fig, axes = plt.subplots(
        1, max(panels, 1), figsize=(7.0 * max(panels, 1), 4.5), dpi=120, layout="constrained"
    )
    axes = list(axes) if panels > 1 else [axes]
    if team:
        _plot_team(axes[-1], team)
    if not rows:
        fig.savefig(path)
        plt.close(fig)
        return
    ax = axes[0]
    markers = {"dummy": "s", "subproc": "^", "batched": "o"}
    styles = ("-", "--", ":")
    for i, reward in enumerate(rewards):
        for j, (vec, m) in enumerate(markers.items()):
            pts = sorted(
                (r["n_envs"], r["env_steps_per_s"])
                for r in rows
                if r["vec"] == vec and r["reward"] == reward
            )
            if pts:
                xs, ys = zip(*pts, strict=True)
                ax.plot(
                    xs,
                    ys,
                    marker=m,
                    color=f"C{j}",
                    ls=styles[i % len(styles)],
                    label=f"{vec} ({reward})",
                )
    ax.set_xscale("log", base=2)
    ax.set_xlabel("n_envs (rollout = 2048 transitions in every case)")
    ax.set_ylabel("PPO training env steps/s")
    ax.set_title("PPO training throughput by VecEnv (central mode, paper defaults)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(path)
    plt.close(fig)


def _plot_team(ax: Any, team: Sequence[dict[str, Any]]) -> None:
    """Bars of the team entries: training env steps/s, and the VecEnv alone where measured."""
    labels = [f"{r['entry']}\nn_envs={r['n_envs']}" for r in team]
    xs = range(len(team))
    ax.bar([x - 0.2 for x in xs], [r["env_steps_per_s"] for r in team], 0.4, label="training")
    alone = [r.get("vecenv_env_steps_per_s", float("nan")) for r in team]
    ax.bar([x + 0.2 for x in xs], alone, 0.4, label="VecEnv alone (random actions)")
    ax.set_xticks(list(xs), labels, fontsize=7)
    ax.set_yscale("log")
    ax.set_ylabel("env steps/s (team epochs)")
    ax.set_title("Team of 4: multi-agent training throughput")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8)
