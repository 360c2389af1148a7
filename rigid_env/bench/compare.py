"""Old commit against new, side by side (``rigid-env bench compare --base REV``).

Times the paper scenario's throughput figures of ``bench env`` (``gym.make`` and the PettingZoo
parallel env, random actions) and of ``bench vector`` (the batched env at 1,024 envs, rigidity
and sparse reward, whole episodes) in two source trees: the checkout this package runs from
(uncommitted changes included) and ``base``, a commit checked out into a temporary
``git worktree``. A machine shared with other jobs drifts by 10-30 % within minutes, so each
tree gets one timing process (:data:`CHILD`, the same code for both; only ``import rigid_env``
differs, the tree first on ``sys.path``) that builds the envs once and then times one measure
per request, and the two are driven in rounds: in each round every measure runs in the old
and the new tree back to back (seconds apart), the order flipped every round (old-new,
new-old, ...). The figure of merit is the **median over the rounds of new / old** for each
measure; the json keeps every round's rates. Each process first runs every measure once,
untimed (a fresh worktree compiles its kernels there).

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

steps, num_envs, threads = (int(a) for a in sys.argv[1:4])
rng = np.random.default_rng(0)

def single(parallel):
    env = rigid_env.parallel_env() if parallel else gym.make(rigid_env.ENV_ID)
    if parallel:
        agents = list(env.possible_agents)
        acts = rng.integers(0, env.action_space(agents[0]).n, size=(steps, len(agents)))
    else:
        acts = rng.integers(0, env.action_space.nvec, size=(steps, len(env.action_space.nvec)))

    def run():
        env.reset(seed=0)
        t0 = time.perf_counter()
        for k in range(steps):
            if parallel:
                if not env.agents:
                    env.reset()
                env.step(dict(zip(agents, acts[k].tolist())))
            else:
                _, _, term, trunc, _ = env.step(acts[k])
                if term or trunc:
                    env.reset()
        return steps / (time.perf_counter() - t0)
    return run

def batched(kind):
    env = RSSLocalizationVectorEnv(num_envs=num_envs, reward=RewardConfig(kind=kind),
                                   num_threads=threads)
    nvec = env.single_action_space.nvec
    calls = env.sim.scenario.horizon_epochs + 1  # a whole episode of every sub-env, its reset
    acts = rng.integers(0, nvec, size=(calls + 1, num_envs, len(nvec)))

    def run():
        env.reset(seed=0)
        env.step(acts[0])  # first-call allocations, untimed
        t0 = time.perf_counter()
        for k in range(calls):
            env.step(acts[k + 1])
        return calls * num_envs / (time.perf_counter() - t0)
    return run

measures = {
    "gym_make": single(False),
    "parallel_env": single(True),
    "batched_rigidity": batched("rigidity"),
    "batched_sparse": batched("sparse"),
}
print("READY " + json.dumps({"rigid_env": rigid_env.__file__}), flush=True)
for line in sys.stdin:
    name = line.strip()
    print("RESULT " + json.dumps({name: measures[name]()}), flush=True)
"""
"""The timing process of one tree (``python -c CHILD steps num_envs threads``): it builds the
envs once, prints ``READY``, then times the measure named on each line of its stdin and
prints ``RESULT {name: env steps/s}``. Each measure repeats the same work every time (a reset
with seed 0, the same actions): ``gym_make`` and ``parallel_env`` as ``rigid-env bench env``
(random actions, autoreset), ``batched_*`` as ``bench vector`` (a whole episode of every
sub-env and its reset) at paper defaults."""


class _Timer:
    """One tree's timing process; only one of the two runs at a time (the other waits on its
    stdin)."""

    def __init__(self, tree: Path, steps: int, num_envs: int, threads: int) -> None:
        self.tree = tree
        self.proc = subprocess.Popen(
            [sys.executable, "-c", CHILD, str(steps), str(num_envs), str(threads)],
            cwd=tree,
            env=_child_env(tree),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        ready = self._line("READY ")
        here = Path(ready["rigid_env"]).resolve()
        if tree.resolve() not in here.parents:
            self.close()
            raise RuntimeError(f"the timing process in {tree} imported rigid_env from {here}")

    def _line(self, head: str) -> dict[str, Any]:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            if line.startswith(head):
                out: dict[str, Any] = json.loads(line[len(head) :])
                return out
        err = self.proc.stderr.read() if self.proc.stderr is not None else ""
        raise RuntimeError(f"the timing process in {self.tree} failed:\n{err[-4000:]}")

    def measure(self, name: str) -> float:
        assert self.proc.stdin is not None
        self.proc.stdin.write(name + "\n")
        self.proc.stdin.flush()
        return float(self._line("RESULT ")[name])

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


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
        "thread(s), a whole episode), one timing process per tree; in each round every "
        "measure runs in both trees back to back, the order flipped every round (old-new, "
        "new-old, ...); ratio = new / old per round",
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
        timers: dict[str, _Timer] = {}
        try:
            t0 = time.perf_counter()
            for name, tree in (("old", old_tree), ("new", new_tree)):
                timers[name] = _Timer(tree, steps, num_envs, threads)
                for m in MEASURES:  # compiles or loads the kernels; untimed
                    timers[name].measure(m)
            res["warmup_s"] = time.perf_counter() - t0
            per: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
            for r in range(rounds):
                order = ("old", "new") if r % 2 == 0 else ("new", "old")
                got: dict[str, dict[str, float]] = {"old": {}, "new": {}}
                for m in MEASURES:  # each measure's pair back to back
                    for name in order:
                        got[name][m] = timers[name].measure(m)
                for name in ("old", "new"):
                    per[name].append(got[name])
                print(
                    f"bench compare: round {r + 1}/{rounds} new/old: "
                    + ", ".join(f"{m} {got['new'][m] / got['old'][m]:.3f}" for m in MEASURES),
                    file=sys.stderr,
                )
        finally:
            for t in timers.values():
                t.close()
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
