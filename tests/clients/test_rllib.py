"""RLlib: the parallel env through ``ParallelPettingZooEnv`` (one policy shared by the UAVs) and
the Gymnasium env by its ``"rigid_env:..."`` id, each for one PPO iteration with tiny batches.

Ray is heavy (hundreds of MB, a minute or more to install and to start), so it is not in the
``clients`` extra and CI skips this module; it runs where ``ray[rllib]`` is installed (the
``ray`` extra).
"""

from __future__ import annotations

import pytest

pytest.importorskip("ray.rllib", reason="RLlib is not installed (extra: ray; not in CI)")
pytest.importorskip("torch")

import ray
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.rllib.policy.policy import PolicySpec
from ray.tune.registry import register_env

import rigid_env

pytestmark = [
    pytest.mark.slow,
    pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::UserWarning"),
]


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def _tiny(config: PPOConfig) -> PPOConfig:
    return config.env_runners(num_env_runners=0).training(
        train_batch_size_per_learner=32, minibatch_size=16, num_epochs=1
    )


def test_parallel_pettingzoo_env_shared_policy(local_ray: None) -> None:
    register_env(
        "rss_parallel",
        lambda cfg: ParallelPettingZooEnv(rigid_env.parallel_env(horizon_epochs=8, **cfg)),
    )
    config = _tiny(
        PPOConfig()
        .environment("rss_parallel")
        .multi_agent(
            policies={"shared": PolicySpec()},
            policy_mapping_fn=lambda agent_id, *args, **kwargs: "shared",
        )
    )
    algo = config.build_algo()
    try:
        result = algo.train()
    finally:
        algo.stop()
    assert result["training_iteration"] == 1


def test_gymnasium_env_by_module_id(local_ray: None) -> None:
    # "module:id" makes gym.make import rigid_env (and so register the id) in every env runner
    config = _tiny(
        PPOConfig().environment(
            "rigid_env:rigid_env/RSSLocalization-v0", env_config={"horizon_epochs": 8}
        )
    )
    algo = config.build_algo()
    try:
        result = algo.train()
    finally:
        algo.stop()
    assert result["training_iteration"] == 1
