"""The SB3 VecEnv adapters (rigid_env.agents.sb3_adapters) against the envs they wrap."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan

from rigid_env.agents.sb3_adapters import BatchedVecEnv, ParallelEnvVecEnv, SharedBatchedVecEnv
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


@pytest.mark.parametrize("agent_id", ["none", "onehot"])
@pytest.mark.parametrize(
    ("scenario", "terminate", "kind"),
    [(SHORT, False, "rigidity"), (EASY, True, "sparse")],
    ids=["truncation", "termination"],
)
def test_shared_batched_equals_the_parallel_envs(
    scenario: ScenarioConfig, terminate: bool, kind: str, agent_id: str
) -> None:
    """Slot k = agent k % I of episode k // I of one batched simulation equals, bit for bit,
    that agent of a PettingZoo env with the same seed and actions, across several auto-resets:
    obs, rewards, dones, infos (every key), terminal observations, reset infos."""
    n, I = 5, scenario.num_uavs  # 5 episodes: the parallel (prange) kernel
    kw: dict[str, Any] = {
        "reward": RewardConfig(kind=kind),
        "terminate_on_success": terminate,
        "agent_id": agent_id,
    }
    venv = SharedBatchedVecEnv(n, scenario, **kw)
    refs = [RSSLocalizationParallelEnv(scenario, **kw) for _ in range(n)]
    assert venv.num_envs == n * I
    assert venv.observation_space == refs[0].observation_space("uav_0")
    assert venv.action_space == refs[0].action_space("uav_0")
    assert venv.seed(7) == [7 + k // I for k in range(n * I)]
    obs = venv.reset()
    ref_obs, ref_infos = zip(*(r.reset(seed=7 + c) for c, r in enumerate(refs)), strict=True)
    ref_obs = list(ref_obs)
    agents = refs[0].possible_agents
    for c in range(n):
        for i, a in enumerate(agents):
            assert venv.reset_infos[c * I + i].keys() == ref_infos[c][a].keys()
    assert obs.shape == (n * I, *venv.observation_space.shape)
    assert obs.dtype == np.float32
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(3 * scenario.horizon_epochs + 1):
        for c in range(n):
            for i, a in enumerate(agents):
                np.testing.assert_array_equal(obs[c * I + i], ref_obs[c][a])
        actions = rng.integers(0, 41, size=n * I)
        obs, rewards, dones, infos = venv.step(actions)
        assert rewards.dtype == np.float32 and dones.dtype == np.bool_ and len(infos) == n * I
        for c, ref in enumerate(refs):
            o, r, term, trunc, inf = ref.step(
                {a: int(actions[c * I + i]) for i, a in enumerate(agents)}
            )
            for i, a in enumerate(agents):
                k = c * I + i
                assert rewards[k] == np.float32(r[a])
                assert dones[k] == (term[a] or trunc[a])
                assert infos[k]["TimeLimit.truncated"] == (trunc[a] and not term[a])
                extra = {"TimeLimit.truncated", "terminal_observation"}
                assert set(infos[k]) - extra == set(inf[a])
                for key, value in inf[a].items():
                    np.testing.assert_array_equal(infos[k][key], value)
                    assert type(infos[k][key]) is type(value)
                if dones[k]:
                    np.testing.assert_array_equal(infos[k]["terminal_observation"], o[a])
                else:
                    assert "terminal_observation" not in infos[k]
            if not ref.agents:  # ended: the VecEnv has reset it, continuing its generator
                ends += 1
                o, reset_info = ref.reset()
                for i, a in enumerate(agents):
                    assert venv.reset_infos[c * I + i]["epoch"] == reset_info[a]["epoch"] == 0
            ref_obs[c] = o
    assert ends >= 2 * n


def test_shared_batched_equals_the_pettingzoo_adapter() -> None:
    """The new VecEnv and the PettingZoo-copies adapter (the old --mode shared path) give the
    same slots for the same seed and actions."""
    scenario = ScenarioConfig(num_uavs=4, horizon_epochs=5)
    new = SharedBatchedVecEnv(3, scenario, agent_id="index")
    old = _parallel_kw(3, scenario, agent_id="index")
    new.seed(2), old.seed(2)
    np.testing.assert_array_equal(new.reset(), old.reset())
    rng = np.random.default_rng(3)
    for _ in range(12):
        a = rng.integers(0, 41, size=new.num_envs)
        (o1, r1, d1, i1), (o2, r2, d2, i2) = new.step(a), old.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
        for x, y in zip(i1, i2, strict=True):
            assert x.keys() == y.keys()
            assert x["search_time_s"] == y["search_time_s"]


def _parallel_kw(n: int, scenario: ScenarioConfig, **kw: Any) -> ParallelEnvVecEnv:
    def make() -> RSSLocalizationParallelEnv:
        return RSSLocalizationParallelEnv(scenario, **kw)

    return ParallelEnvVecEnv([make] * n)


def test_shared_batched_api_checks() -> None:
    venv = SharedBatchedVecEnv(2, SHORT)
    with pytest.raises(RuntimeError, match="step_async"):
        venv.step_wait()
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros(4, dtype=np.int64))
    venv.seed(0)
    venv.reset()
    with pytest.raises(ValueError, match=r"\[0, 41\)|range"):
        venv.step(np.full(4, 41))
    with pytest.raises(TypeError, match="integer"):
        venv.step(np.full(4, 0.5))
    with pytest.raises(ValueError, match="num_envs"):
        SharedBatchedVecEnv(0, SHORT)
    with pytest.raises(TypeError, match="unexpected keyword"):
        SharedBatchedVecEnv(1, SHORT, num_uav=3)
    states = venv.env_method("planner_state", indices=[0, 3])
    assert [s.epoch for s in states] == [0, 0]
    assert states[1] is not states[0] and venv.env_method("state", indices=1)[0].shape == (19,)
    assert (
        venv.get_attr("num_agents") == [2] * 4 and venv.env_is_wrapped(DummyVecEnv) == [False] * 4
    )
    with pytest.raises(AttributeError, match="render"):
        venv.env_method("render")


def test_shared_batched_seeding() -> None:
    def run(seed: int) -> np.ndarray:
        venv = SharedBatchedVecEnv(2, SHORT)
        venv.seed(seed)
        out = [venv.reset()]
        for _ in range(6):
            out.append(venv.step(np.full(venv.num_envs, 20))[0])
        return np.stack(out)

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    venv = SharedBatchedVecEnv(1, SHORT)
    venv.seed(4)  # episode c is seeded seed + c
    np.testing.assert_array_equal(venv.reset(), a[0][2:])
    assert not np.array_equal(venv.reset(), a[0][2:])  # seeds are used once


def test_ppo_learns_on_the_shared_batched_env() -> None:
    """SB3 drives the VecEnv (NaN checks, VecMonitor) across auto-resets; the policy's
    parameters move and the monitor counts the episodes."""
    from stable_baselines3.common.vec_env import VecMonitor

    venv = VecMonitor(
        VecCheckNan(SharedBatchedVecEnv(3, SHORT, agent_id="onehot"), raise_exception=True)
    )
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=48, n_epochs=2, seed=0, device="cpu")
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(192)
    assert model.num_timesteps == 192
    assert any(
        not np.array_equal(b.numpy(), p.detach().numpy())
        for b, p in zip(before, model.policy.parameters(), strict=True)
    )
    assert len(model.ep_info_buffer) >= 8 * 3  # 32 steps of 4-epoch episodes, 3 x 2 slots
