"""PPO training throughput by VecEnv kind (``rigid-env bench train``).

Trains PPO (``rigid-env train``'s own :func:`agents.ppo.train`, central mode, paper defaults,
rigidity reward) for the same number of timesteps with each VecEnv: SB3's ``DummyVecEnv`` and
``SubprocVecEnv`` of single envs, and the numpy-batched env behind
:class:`agents.sb3_adapters.BatchedVecEnv`, at several ``n_envs``. Every case keeps the rollout
at the same size (``n_envs * n_steps`` transitions) and the same update (minibatch, epochs), so
the cases differ only in how the transitions are collected. Writes ``train.json`` and
``train.png``: env steps/s of ``model.learn`` (collection and updates; SubprocVecEnv's worker
start-up excluded), and the goal ratio best batched / best SubprocVecEnv.
"""

from __future__ import annotations

import json
import os
import platform
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rigid_env.fileio import atomic_write

__all__ = ["DEFAULT_CASES", "run_train_bench"]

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


def _case(vec: str, n_envs: int, timesteps: int, reward: str, folder: Path) -> dict[str, Any]:
    from agents.ppo import TrainConfig, train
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
    res = train(cfg, reward=RewardConfig(kind=reward), progress=False)  # type: ignore[arg-type]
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
) -> dict[str, Any]:
    """Run every case, write ``train.json`` and ``train.png`` into ``out``; return the figures."""
    if timesteps < ROLLOUT:
        raise ValueError(f"timesteps must be >= {ROLLOUT} (one rollout), got {timesteps}")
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

    with tempfile.TemporaryDirectory() as tmp, blas_threads(1):
        for reward in rewards:
            for vec, n in cases:
                rows.append(_case(vec, n, timesteps, reward, Path(tmp)))
                r = rows[-1]
                print(f"{reward:9s} {vec:8s} n_envs={n:5d}  {r['env_steps_per_s']:9.1f} steps/s")
    res: dict[str, Any] = {
        "what": "PPO training env steps/s (model.learn wall time), central mode, paper defaults",
        "rollout_transitions": ROLLOUT,
        "batch_size": 256,
        "n_epochs": 10,
        "timesteps_per_case": timesteps,
        "cases": rows,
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
    atomic_write(out / "train.json", (json.dumps(res, indent=2) + "\n").encode())
    _plot(out / "train.png", rows, rewards)
    return res


def _plot(path: Path, rows: list[dict[str, Any]], rewards: Sequence[str]) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.5), dpi=120, layout="constrained")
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
