"""Issue 22 row 27: SB3 (and sbx) on the batched env, discoverable.

``PPO("MlpPolicy", gym.make_vec(id, ..., vectorization_mode="vector_entry_point"))`` fails: SB3
takes its own ``VecEnv``, not a Gymnasium ``VectorEnv``. ``rigid_env.agents.make_sb3_vec_env`` gives
the batched env behind the adapter that works, and the README shows it.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv, VecMonitor

import rigid_env
from rigid_env.agents import make_sb3_vec_env
from rigid_env.agents.sb3_adapters import BatchedVecEnv

README = Path(__file__).resolve().parents[1] / "README.md"


def test_sb3_refuses_the_gymnasium_vector_env() -> None:
    """The reproduction: SB3's own error, which the helper and the README answer."""
    venv = gym.make_vec(rigid_env.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="not a Gymnasium environment"):
        PPO("MlpPolicy", venv)  # type: ignore[arg-type]
    venv.close()


def test_ppo_learns_on_the_helpers_vec_env() -> None:
    venv = make_sb3_vec_env(rigid_env.ENV_ID, 4, horizon_epochs=5, terminate_on_success=True)
    assert isinstance(venv, VecMonitor) and isinstance(venv.venv, BatchedVecEnv)
    assert venv.num_envs == 4
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=16, n_epochs=1, seed=0)
    model.learn(32)
    assert model.num_timesteps >= 32
    bare = make_sb3_vec_env("rigid_env/RSSSearchTeam-v0", 2, monitor=False, horizon_epochs=3)
    assert isinstance(bare, BatchedVecEnv) and isinstance(bare, VecEnv)
    obs = bare.reset()
    assert obs.shape == (2, 6 * 4 + 7)  # the scenario's kwargs apply: 4 UAVs
    assert np.isfinite(obs).all()


def test_the_helper_refuses_an_id_that_is_no_scenario() -> None:
    with pytest.raises(ValueError, match=r"env_id must be a scenario of rigid_env\.SCENARIOS"):
        make_sb3_vec_env("CartPole-v1", 2)


def test_readme_says_how_sb3_and_sbx_take_the_batched_env() -> None:
    text = README.read_text()
    assert "make_sb3_vec_env" in text
    assert "sbx" in text
    assert "BatchedVecEnv" in text
