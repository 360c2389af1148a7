"""The core (envs, planners, evaluation) must not import the RL stack or Ray."""

from __future__ import annotations

import subprocess
import sys


def test_core_imports_no_rl_dependencies() -> None:
    code = (
        "import sys, gymnasium as gym, rigid_env, baselines, rigid_env.evaluation, rigid_env.cli\n"
        "env = gym.make('rigid_env/RSSLocalization-v0'); env.reset(seed=0)\n"
        "rigid_env.parallel_env().reset(seed=0)\n"
        "rl = ('torch', 'stable_baselines3', 'tensorboard', 'ray', 'torchrl', 'benchmarl')\n"
        "bad = [m for m in rl if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
