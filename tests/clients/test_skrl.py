"""skrl: its Gymnasium wrapper (single and batched env) and its PettingZoo wrapper (which reads
the ``observation_spaces`` / ``action_spaces`` dicts)."""

from __future__ import annotations

import gymnasium as gym
import pytest

pytest.importorskip("skrl", reason="skrl is not installed (extra: clients)")
torch = pytest.importorskip("torch")

from skrl.envs.wrappers.torch import wrap_env  # noqa: E402

import rigid_env  # noqa: E402
from rigid_env import ENV_ID  # noqa: E402
from rigid_env.core.observation import obs_size  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::UserWarning")


@pytest.mark.parametrize("batched", [False, True], ids=["single", "batched"])
def test_gymnasium_wrapper(batched: bool) -> None:
    if batched:
        raw = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    else:
        raw = gym.make(ENV_ID)
    env = wrap_env(raw, wrapper="gymnasium")
    n = 3 if batched else 1
    assert env.num_envs == n
    obs, _ = env.reset()
    assert obs.shape == (n, obs_size(2))
    for _ in range(3):
        actions = torch.stack(
            [torch.as_tensor(env.action_space.sample()) for _ in range(n)]
        ).reshape(n, -1)
        obs, reward, terminated, _, _ = env.step(actions)
        assert reward.shape == (n, 1) and terminated.shape == (n, 1)
        assert obs.shape == (n, obs_size(2))
    env.close()


def test_pettingzoo_wrapper() -> None:
    env = wrap_env(rigid_env.parallel_env(horizon_epochs=4), wrapper="pettingzoo")
    assert env.max_num_agents == 2
    assert set(env.observation_spaces) == {"uav_0", "uav_1"}
    obs, _ = env.reset()
    assert env.num_agents == 2
    assert set(obs) == {"uav_0", "uav_1"}
    for _ in range(4):
        actions = {a: torch.as_tensor([[env.action_spaces[a].sample()]]) for a in env.agents}
        obs, rewards, _, truncated, _ = env.step(actions)
        assert rewards["uav_0"].shape == (1, 1)
    assert bool(truncated["uav_0"])
    assert env.state()["uav_0"].shape[-1] == obs_size(2)
    env.close()
