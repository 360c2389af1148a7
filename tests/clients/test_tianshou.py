"""Tianshou 2.x: its vector env over the Gymnasium env, and its PettingZoo (AEC) wrapper."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("tianshou", reason="Tianshou is not installed (extra: clients)")

from tianshou.env import DummyVectorEnv
from tianshou.env.pettingzoo_env import PettingZooEnv

import rigid_env
from rigid_env import ENV_ID
from rigid_env.core.info import INFO_KEYS

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::UserWarning")


def test_dummy_vector_env() -> None:
    venv = DummyVectorEnv([lambda: gym.make(ENV_ID, horizon_epochs=3) for _ in range(2)])
    obs, info = venv.reset(seed=0)
    assert obs.shape[0] == 2
    assert all(set(INFO_KEYS) <= set(i) for i in info)
    for _ in range(3):
        obs, rew, term, trunc, info = venv.step(np.full((2, 2), 20))
        assert rew.shape == (2,) and not term.any()
        assert all(set(INFO_KEYS) <= set(i) for i in info)
    assert trunc.all()
    venv.close()


def test_pettingzoo_env() -> None:
    env = PettingZooEnv(rigid_env.env(horizon_epochs=3))
    obs, info = env.reset(seed=0)
    assert obs["agent_id"] == "uav_0"
    done, steps = False, 0
    while not done:
        obs, rew, term, trunc, info = env.step(20)
        done = term or trunc
        steps += 1
    assert steps == 6  # 3 epochs x 2 agents, turn by turn
    assert len(rew) == 2 and trunc and set(INFO_KEYS) <= set(info)
