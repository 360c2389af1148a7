"""SuperSuit + stable-baselines3, as PettingZoo's own SB3 tutorial does it: the parallel env as a
vector env of agents (a shared policy), concatenated copies, PPO for one short rollout."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("supersuit", reason="SuperSuit is not installed (extra: clients)")
pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed (extra: rl)")

# the functions, not the module: supersuit's module __getattr__ raises ImportError for unknown
# names, which breaks pytest's collection (it probes ``__wrapped__``)
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor
from supersuit import concat_vec_envs_v1, pettingzoo_env_to_vec_env_v1

import rigid_env
from rigid_env.core.info import INFO_KEYS

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::UserWarning")


def test_ppo_on_the_supersuit_vec_env() -> None:
    env = rigid_env.parallel_env(horizon_epochs=8)
    env = pettingzoo_env_to_vec_env_v1(env)
    env = concat_vec_envs_v1(env, 2, num_cpus=0, base_class="stable_baselines3")
    env = VecMonitor(env, info_keywords=("is_success", "search_time_s"))
    assert env.num_envs == 4  # 2 copies x 2 UAVs
    obs = env.reset()
    assert obs.shape == (4, env.observation_space.shape[0])
    _, _, dones, infos = env.step(np.array([env.action_space.sample() for _ in range(4)]))
    assert not dones.any()
    assert all(set(INFO_KEYS) <= set(info) for info in infos)
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=32, n_epochs=1, device="cpu")
    # no PPO(seed=...): SuperSuit's ConcatVecEnv has no seed() (seed it with env.reset(seed=s))
    model.learn(total_timesteps=64)
    assert model.num_timesteps >= 64
    assert len(model.ep_info_buffer) > 0  # episodes of 8 epochs ended and were logged
    assert "is_success" in model.ep_info_buffer[0]
    env.close()
