"""TorchRL: ``GymEnv`` on the registered id, ``GymWrapper`` over the batched env, and
``PettingZooWrapper`` over the parallel env, each through ``check_env_specs`` and a rollout."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

torchrl = pytest.importorskip("torchrl", reason="TorchRL is not installed (extra: clients)")
torch = pytest.importorskip("torch")

from torchrl.envs import GymEnv, GymWrapper, PettingZooWrapper  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

import rigid_env  # noqa: E402
from rigid_env import ENV_ID  # noqa: E402
from rigid_env.core.info import INFO_KEYS, REWARD_TERMS  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::UserWarning")


def test_gym_env_with_infos() -> None:
    # GymEnv probes keywords such as frameskip and expects Python's standard TypeError.
    env = GymEnv(ENV_ID, horizon_epochs=6).auto_register_info_dict()
    env.set_seed(0)
    check_env_specs(env)
    td = env.rollout(10)
    assert td.batch_size == torch.Size([6])  # stops at the horizon
    for key in INFO_KEYS:
        assert ("next", key) in td.keys(True, True)
    # +inf exactly while the search has not succeeded
    ok = td["next", "is_success"].reshape(-1)
    torch.testing.assert_close(torch.isinf(td["next", "search_time_s"]).reshape(-1), ~ok)
    total = sum(td["next", f"reward_{t}"] for t in REWARD_TERMS)
    torch.testing.assert_close(total.float(), td["next", "reward"].squeeze(-1).float())
    env.close()


@pytest.mark.parametrize("mode", ["Disabled", "SameStep"])
def test_gym_wrapper_over_the_batched_env(mode: str) -> None:
    venv = gym.make_vec(
        ENV_ID,
        num_envs=3,
        vectorization_mode="vector_entry_point",
        horizon_epochs=4,
        autoreset_mode=mode,
    )
    env = GymWrapper(venv)
    if mode == "Disabled":  # SameStep: TorchRL registers its own reader (final_obs)
        env = env.auto_register_info_dict()
    check_env_specs(env)
    td = env.rollout(9, break_when_any_done=False)
    assert td.batch_size == torch.Size([3, 9])
    # every sub-env went through its horizon and was reset by TorchRL
    assert td["next", "truncated"].any(-2).all()
    if mode == "Disabled":
        epochs = td["next", "epoch"][0].tolist()
        assert max(epochs) == 4 and epochs.count(1) >= 2
    env.close()


def test_pettingzoo_wrapper() -> None:
    env = PettingZooWrapper(rigid_env.parallel_env(horizon_epochs=5), categorical_actions=True)
    check_env_specs(env)
    td = env.rollout(8)
    assert td.batch_size == torch.Size([5])
    assert env.group_map == {"uav": ["uav_0", "uav_1"]}
    assert td["next", "uav", "reward"].shape[:2] == (5, 2)
    for key in INFO_KEYS:  # the infos became tensors ("Could not infer dtype of dict" before)
        assert ("next", "uav", "info", key) in td.keys(True, True)
    assert td["next", "uav", "info", "estimate"].shape == (5, 2, 2)
    np.testing.assert_array_equal(td["next", "uav", "info", "epoch"][:, 0].numpy(), range(1, 6))
    env.close()
