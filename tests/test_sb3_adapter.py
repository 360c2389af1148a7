"""The SB3 VecEnv adapters (agents.sb3_adapters) against the envs they wrap."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan

from agents.sb3_adapters import BatchedVecEnv, ParallelEnvVecEnv
from rigid_env.core.config import RewardConfig, ScenarioConfig
from rigid_env.envs.gym_env import RSSLocalizationEnv
from rigid_env.envs.pettingzoo_env import RSSLocalizationParallelEnv
from rigid_env.envs.vector_env import RSSLocalizationVectorEnv

SHORT = ScenarioConfig(num_uavs=2, horizon_epochs=4)
# A success radius this large succeeds at once: episodes end by termination, not truncation.
EASY = ScenarioConfig(num_uavs=3, horizon_epochs=6, success_radius_m=2000.0)


@pytest.mark.parametrize("terminate", [False, True], ids=["full-horizon", "end-on-success"])
@pytest.mark.parametrize("kind", ["rigidity", "sparse", "fim"])
def test_sb3_check_env(kind: str, terminate: bool) -> None:
    env = RSSLocalizationEnv(SHORT, reward=RewardConfig(kind=kind), terminate_on_success=terminate)
    check_env(env, warn=True)


def _parallel(n: int, scenario: ScenarioConfig, **kw: Any) -> ParallelEnvVecEnv:
    def make() -> RSSLocalizationParallelEnv:
        return RSSLocalizationParallelEnv(scenario, reward=RewardConfig(kind="sparse"), **kw)

    return ParallelEnvVecEnv([make] * n)


@pytest.mark.parametrize(
    ("scenario", "terminate"),
    [(SHORT, False), (EASY, True)],
    ids=["truncation", "termination"],
)
def test_parallel_adapter_equals_the_parallel_envs(
    scenario: ScenarioConfig, terminate: bool
) -> None:
    """Slot k = agent k % I of copy k // I, step by step, across several auto-resets."""
    n, I = 2, scenario.num_uavs
    venv = _parallel(n, scenario, terminate_on_success=terminate)
    refs = [
        RSSLocalizationParallelEnv(
            scenario, reward=RewardConfig(kind="sparse"), terminate_on_success=terminate
        )
        for _ in range(n)
    ]
    assert venv.num_envs == n * I
    assert venv.seed(7) == [7 + k // I for k in range(n * I)]
    obs = venv.reset()
    ref_obs = [r.reset(seed=7 + c)[0] for c, r in enumerate(refs)]
    agents = refs[0].possible_agents
    assert obs.shape == (n * I, *venv.observation_space.shape)
    assert obs.dtype == venv.observation_space.dtype
    rng = np.random.default_rng(0)
    ends = {"terminated": 0, "truncated": 0}
    for _ in range(3 * scenario.horizon_epochs + 1):
        for c in range(n):
            for i, a in enumerate(agents):
                np.testing.assert_array_equal(obs[c * I + i], ref_obs[c][a])
        actions = rng.integers(0, 41, size=n * I)
        obs, rewards, dones, infos = venv.step(actions)
        assert rewards.shape == dones.shape == (n * I,) and len(infos) == n * I
        assert dones.dtype == np.bool_
        for c, ref in enumerate(refs):
            o, r, term, trunc, inf = ref.step(
                {a: int(actions[c * I + i]) for i, a in enumerate(agents)}
            )
            for i, a in enumerate(agents):
                k = c * I + i
                assert rewards[k] == np.float32(r[a])
                assert dones[k] == (term[a] or trunc[a])
                assert infos[k]["TimeLimit.truncated"] == (trunc[a] and not term[a])
                assert infos[k]["epoch"] == inf[a]["epoch"]
                if dones[k]:
                    np.testing.assert_array_equal(infos[k]["terminal_observation"], o[a])
                else:
                    assert "terminal_observation" not in infos[k]
            if not ref.agents:  # ended: the adapter has reset it, continuing its generator
                ends["terminated" if term[agents[0]] else "truncated"] += 1
                o, reset_info = ref.reset()
                assert venv.reset_infos[c * I]["epoch"] == reset_info[agents[0]]["epoch"] == 0
            ref_obs[c] = o
    assert ends["terminated" if terminate else "truncated"] >= 2 * n
    venv.close()


def test_parallel_adapter_seeding() -> None:
    def run(seed: int) -> np.ndarray:
        venv = _parallel(2, SHORT)
        venv.seed(seed)
        out = [venv.reset()]
        for _ in range(6):
            out.append(venv.step(np.full(venv.num_envs, 20))[0])
        return np.stack(out)

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # copy c is seeded with seed + c: one copy seeded 4 starts as copy 1 of the run seeded 3
    venv = _parallel(1, SHORT)
    venv.seed(4)
    np.testing.assert_array_equal(venv.reset(), a[0][2:])
    # seeds are used once: a second reset() continues the generator (a new episode)
    assert not np.array_equal(venv.reset(), a[0][2:])


def test_parallel_adapter_attr_methods_and_checks() -> None:
    venv = _parallel(2, SHORT)
    assert venv.get_attr("max_cycles") == [4, 4, 4, 4]
    assert venv.get_attr("max_cycles", indices=[3]) == [4]
    venv.set_attr("render_likelihood", True, indices=[0, 1])
    assert venv.get_attr("render_likelihood") == [True, True, False, False]
    venv.seed(0)
    venv.reset()
    states = venv.env_method("state", indices=[0, 2])
    assert len(states) == 2 and states[0].shape == venv.observation_space.shape
    assert venv.env_is_wrapped(DummyVecEnv) == [False] * 4
    with pytest.raises(ValueError, match="new env"):
        e = RSSLocalizationParallelEnv(SHORT)
        ParallelEnvVecEnv([lambda: e, lambda: e])
    with pytest.raises(RuntimeError, match="step_async"):
        venv.step_wait()


def test_ppo_collects_rollouts_on_the_parallel_adapter() -> None:
    """SB3 itself drives the adapter (with NaN checks) across auto-resets."""
    venv = VecCheckNan(_parallel(2, SHORT), raise_exception=True)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(64)
    assert model.num_timesteps == 64


@pytest.mark.parametrize("terminate", [False, True], ids=["truncation", "termination"])
def test_batched_adapter_equals_dummy_vec_env(terminate: bool) -> None:
    """Same-step autoreset over the NEXT_STEP batched env equals SB3's DummyVecEnv of single
    envs with the same seeds: obs, rewards, dones, terminal observations, truncation flags."""
    n = 3
    scenario = EASY if terminate else SHORT
    kw: dict[str, Any] = {
        "reward": RewardConfig(kind="rigidity"),
        "terminate_on_success": terminate,
    }
    batched = BatchedVecEnv(RSSLocalizationVectorEnv(n, scenario, **kw))

    def make() -> RSSLocalizationEnv:
        return RSSLocalizationEnv(scenario, **kw)

    dummy = DummyVecEnv([make] * n)
    assert batched.seed(11) == dummy.seed(11)
    ob, od = batched.reset(), dummy.reset()
    np.testing.assert_array_equal(ob, od)
    rng = np.random.default_rng(1)
    done_count = 0
    for _ in range(3 * scenario.horizon_epochs):
        actions = rng.integers(0, 41, size=(n, scenario.num_uavs))
        ob, rb, db, ib = batched.step(actions)
        od, rd, dd, id_ = dummy.step(actions)
        np.testing.assert_array_equal(ob, od)
        np.testing.assert_allclose(rb, rd, rtol=1e-6)
        np.testing.assert_array_equal(db, dd)
        assert rb.dtype == np.float32 and db.dtype == np.bool_
        for i in range(n):
            assert ib[i]["TimeLimit.truncated"] == id_[i]["TimeLimit.truncated"]
            assert ib[i]["epoch"] == id_[i]["epoch"]
            assert set(ib[i]) == set(id_[i])
            assert ib[i]["search_time_s"] == id_[i]["search_time_s"]
            if db[i]:
                done_count += 1
                np.testing.assert_array_equal(
                    ib[i]["terminal_observation"], id_[i]["terminal_observation"]
                )
                assert batched.reset_infos[i]["epoch"] == 0
                assert id_[i]["TimeLimit.truncated"] == (not terminate)
    assert done_count >= 2 * n


def test_batched_adapter_rejects_other_envs() -> None:
    with pytest.raises(TypeError, match="RSSLocalizationVectorEnv"):
        BatchedVecEnv(DummyVecEnv([lambda: RSSLocalizationEnv(SHORT)]))  # type: ignore[arg-type]
