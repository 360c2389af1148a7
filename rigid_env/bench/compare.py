"""Old commit against new, side by side (``rigid-env bench compare --base REV``).

Times the paper scenario's throughput figures of ``bench env`` (``gym.make`` and the PettingZoo
parallel env, random actions) and of ``bench vector`` (the batched env at 1,024 envs, rigidity
and sparse reward, whole episodes) in two source trees: the checkout this package runs from
(uncommitted changes included) and ``base``, a commit checked out into a temporary
``git worktree``. A machine shared with other jobs drifts by 10-30 % within minutes, so the two
trees are timed in alternating rounds, each measurement a fresh process running
:data:`CHILD` (the same code for both trees; only ``import rigid_env`` differs, the tree first
on ``sys.path``), the order flipped every round (old-new, new-old, ...), and the figure of
merit is the **median over the rounds of new / old** for each measure; the json keeps every
round's rates. One untimed warm-up process per tree first fills its numba cache (a fresh
worktree compiles every kernel once).

Writes ``out_dir / "compare.json"`` with the command, both commits, the per-round rates and
ratios, and ``goal``: every median ratio at least ``1 - max_slowdown`` (issue 23: within 5 %).
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rigid_env.fileio import atomic_write

__all__ = ["CHILD", "MEASURES", "run_compare_bench"]

MEASURES = ("gym_make", "parallel_env", "batched_rigidity", "batched_sparse")
"""What each round times in each tree (env steps per second)."""

CHILD = r"""
import json, sys, time
import numpy as np
import gymnasium as gym
import rigid_env
from rigid_env.core.config import RewardConfig
from rigid_env.envs.vector_env import RSSLocalizationVectorEnv

steps, num_envs, threads, warm = (int(a) for a in sys.argv[1:5])
out = {"rigid_env": rigid_env.__file__}

def rate_single(env, n, parallel):
    rng = np.random.default_rng(0)
    if parallel:
        agents = list(env.possible_agents)
        acts = rng.integers(0, env.action_space(agents[0]).n, size=(n, len(agents)))
        env.reset(seed=0)
        t0 = time.perf_counter()
        for k in range(n):
            if not env.agents:
                env.reset()
            env.step(dict(zip(agents, acts[k].tolist())))
        return n / (time.perf_counter() - t0)
    nvec = env.action_space.nvec
    acts = rng.integers(0, nvec, size=(n, len(nvec)))
    env.reset(seed=0)
    t0 = time.perf_counter()
    for k in range(n):
        _, _, term, trunc, _ = env.step(acts[k])
        if term or trunc:
            env.reset()
    return n / (time.perf_counter() - t0)

def rate_batched(kind, n):
    env = RSSLocalizationVectorEnv(num_envs=n, reward=RewardConfig(kind=kind), num_threads=threads)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    nvec = env.single_action_space.nvec
    calls = env.sim.scenario.horizon_epochs + 1  # a whole episode of every sub-env, its reset
    acts = rng.integers(0, nvec, size=(calls + 1, n, len(nvec)))
    env.step(acts[0])  # warm-up (first-call allocations)
    t0 = time.perf_counter()
    for k in range(calls):
        env.step(acts[k + 1])
    return calls * n / (time.perf_counter() - t0)

s = 200 if warm else steps
b = 2 if warm else num_envs
out["gym_make"] = rate_single(gym.make(rigid_env.ENV_ID), s, False)
out["parallel_env"] = rate_single(rigid_env.parallel_env(), s, True)
out["batched_rigidity"] = rate_batched("rigidity", b)
out["batched_sparse"] = rate_batched("sparse", b)
print("RESULT " + json.dumps(out))
"""
"""The timing process: ``python -c CHILD steps num_envs threads warm`` in a tree; the rates
follow ``rigid-env bench env`` (random actions, autoreset) and ``bench vector`` (a whole
episode of every sub-env per rate) at paper defaults."""


def _git(repo: Path, *args: str) -> str:
    done = subprocess.run(
        ["git", "-C", str(repo), *args], capture_output=True, text=True, check=False
    )
    if done.returncode != 0:
        raise ValueError(f"git {' '.join(args)} failed in {repo}: {done.stderr.strip()}")
    return done.stdout.strip()


def _child_env(tree: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree)
    for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[k] = "1"
    return env


def _run_child(tree: Path, steps: int, num_envs: int, threads: int, warm: bool) -> dict[str, Any]:
    args = [str(steps), str(num_envs), str(threads), "1" if warm else "0"]
    done = subprocess.run(
        [sys.executable, "-c", CHILD, *args],
        cwd=tree,
        env=_child_env(tree),
        capture_output=True,
        text=True,
        check=False,
    )
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith("RESULT ")]
    if done.returncode != 0 or not lines:
        raise RuntimeError(f"the timing process in {tree} failed:\n{done.stderr[-4000:]}")
    res: dict[str, Any] = json.loads(lines[-1][len("RESULT ") :])
    here = Path(res["rigid_env"]).resolve()
    if tree.resolve() not in here.parents:
        raise RuntimeError(f"the timing process in {tree} imported rigid_env from {here}")
    return res


def run_compare_bench(
    out_dir: Path,
    *,
    base: str,
    rounds: int = 7,
    steps: int = 10_000,
    num_envs: int = 1024,
    threads: int = 1,
    max_slowdown: float = 0.05,
    command: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Time ``base`` (a git revision) against this checkout; write ``compare.json``.

    ``rounds`` >= 1 alternating rounds; ``steps`` single-env steps per single-env rate;
    ``num_envs`` the batched env's size; ``threads`` its kernel threads.
    """
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 1:
        raise ValueError(f"rounds must be an integer >= 1, got {rounds!r}")
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads must be an integer >= 1, got {threads!r}")
    if not 0.0 <= max_slowdown < 1.0:
        raise ValueError(f"max_slowdown must lie in [0, 1), got {max_slowdown!r}")
    new_tree = Path(__file__).resolve().parents[2]
    if not (new_tree / ".git").exists():
        raise ValueError(f"bench compare needs a git checkout; {new_tree} is not one")
    base_commit = _git(new_tree, "rev-parse", "--verify", f"{base}^{{commit}}")
    new_commit = _git(new_tree, "rev-parse", "HEAD")
    dirty = bool(_git(new_tree, "status", "--porcelain", "--untracked-files=no"))
    out_dir.mkdir(parents=True, exist_ok=True)
    res: dict[str, Any] = {
        "command": list(command) if command is not None else None,
        "what": "paper scenario, random actions: gym.make and PettingZoo parallel env steps/s "
        f"({steps} steps each), batched env steps/s at {num_envs} envs ({threads} kernel "
        "thread(s), whole episodes), each in a fresh process per tree and round; rounds "
        "alternate the order (old-new, new-old, ...); ratio = new / old per round",
        "base": {"rev": base, "commit": base_commit},
        "new": {"tree": str(new_tree), "commit": new_commit, "uncommitted_changes": dirty},
        "rounds": rounds,
        "steps": steps,
        "num_envs": num_envs,
        "threads": threads,
        "machine": {
            "platform": platform.platform(),
            "cpu_count": os.cpu_count(),
            "python": platform.python_version(),
            "loadavg_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        },
    }
    with tempfile.TemporaryDirectory(prefix="rigid-env-compare-") as tmp:
        old_tree = Path(tmp) / "base"
        _git(new_tree, "worktree", "add", "--detach", str(old_tree), base_commit)
        try:
            trees = {"old": old_tree, "new": new_tree}
            t0 = time.perf_counter()
            for tree in trees.values():  # fills each tree's numba cache; untimed
                _run_child(tree, steps, num_envs, threads, warm=True)
            res["warmup_s"] = time.perf_counter() - t0
            per: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
            for r in range(rounds):
                order = ("old", "new") if r % 2 == 0 else ("new", "old")
                for name in order:
                    got = _run_child(trees[name], steps, num_envs, threads, warm=False)
                    per[name].append({m: float(got[m]) for m in MEASURES})
                    print(
                        f"bench compare: round {r + 1}/{rounds} {name}: "
                        + ", ".join(f"{m} {got[m]:,.0f}" for m in MEASURES),
                        file=sys.stderr,
                    )
        finally:
            _git(new_tree, "worktree", "remove", "--force", str(old_tree))
    res["rates"] = per
    ratios: dict[str, Any] = {}
    for m in MEASURES:
        each = [n[m] / o[m] for o, n in zip(per["old"], per["new"], strict=True)]
        ratios[m] = {
            "median": statistics.median(each),
            "min": min(each),
            "max": max(each),
            "per_round": each,
            "old_median": statistics.median(o[m] for o in per["old"]),
            "new_median": statistics.median(n[m] for n in per["new"]),
        }
    res["ratio_new_to_old"] = ratios
    res["machine"]["loadavg_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    worst = min(ratios[m]["median"] for m in MEASURES)
    res["goal"] = {
        "measure": "median over the rounds of new / old, every measure",
        "at_least": 1.0 - max_slowdown,
        "worst_median": worst,
        "met": bool(worst >= 1.0 - max_slowdown),
    }
    atomic_write(out_dir / "compare.json", (json.dumps(res, indent=2) + "\n").encode())
    return res
