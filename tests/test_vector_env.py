from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rigid_env
from rigid_env import ENV_ID
from rigid_env.core.info import INFO_KEYS, reward_terms
from rigid_env.envs.vector_env import RSSLocalizationVectorEnv


def test_make_vec_vector_entry_point() -> None:
    envs = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", num_uavs=3)
    assert isinstance(envs.unwrapped, RSSLocalizationVectorEnv)
    assert envs.single_action_space == gym.spaces.MultiDiscrete([41] * 3)
    assert envs.observation_space.shape == (3, 25)
    obs, info = envs.reset(seed=0)
    assert obs.shape == (3, 25) and obs.dtype == np.float32
    assert envs.observation_space.contains(obs)
    assert info["error_m"].shape == (3,)
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP


@pytest.mark.parametrize("bad", [0, -3, 2.5, True])
def test_bad_num_envs(bad: object) -> None:
    with pytest.raises(ValueError, match="num_envs"):
        RSSLocalizationVectorEnv(num_envs=bad)  # type: ignore[arg-type]


def test_bad_actions() -> None:
    envs = RSSLocalizationVectorEnv(num_envs=2)
    with pytest.raises(RuntimeError, match="reset"):
        envs.step(np.zeros((2, 2), dtype=np.int64))
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros((3, 2), dtype=np.int64))
    with pytest.raises(ValueError, match=r"\[0, 41\)"):
        envs.step(np.full((2, 2), 41))


@pytest.mark.parametrize("terminate", [False, True], ids=["truncation", "termination"])
def test_each_sub_env_equals_a_single_env(terminate: bool) -> None:
    n, steps = 5, 200
    kw = {"horizon_epochs": 37, "terminate_on_success": terminate}
    envs = RSSLocalizationVectorEnv(num_envs=n, **kw)
    singles = [rigid_env.RSSLocalizationEnv(**kw) for _ in range(n)]
    rng = np.random.default_rng(7)
    actions = rng.integers(0, 41, size=(steps, n, 2))
    vobs, vinfo = envs.reset(seed=100)
    sobs = [e.reset(seed=100 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_allclose(vobs, np.stack(sobs), rtol=0, atol=1e-9)
    pending = np.zeros(n, dtype=bool)
    n_resets = 0
    for t in range(steps):
        vobs, vrew, vterm, vtrunc, vinfo = envs.step(actions[t])
        for i, e in enumerate(singles):
            if pending[i]:  # NEXT_STEP autoreset: this step resets sub-env i
                o, info = e.reset()
                r, te, tr = 0.0, False, False
                n_resets += 1
            else:
                o, r, te, tr, info = e.step(actions[t, i])
            assert set(vinfo) == set(INFO_KEYS) | {"_" + k for k in INFO_KEYS}
            for k in INFO_KEYS:
                assert vinfo["_" + k][i]
            for k, v in reward_terms(info).items():
                assert vinfo[f"reward_{k}"][i] == pytest.approx(v, abs=1e-9)
            np.testing.assert_allclose(vobs[i], o, rtol=0, atol=1e-6)  # float32 observations
            assert vrew[i] == pytest.approx(r, abs=1e-9)
            assert (bool(vterm[i]), bool(vtrunc[i])) == (te, tr)
            assert vinfo["error_m"][i] == pytest.approx(info["error_m"], abs=1e-9)
            np.testing.assert_allclose(vinfo["estimate"][i], info["estimate"], atol=1e-9)
            assert vinfo["epoch"][i] == info["epoch"]
            assert vinfo["search_time_s"][i] == info["search_time_s"]
            assert bool(vinfo["is_success"][i]) == info["is_success"]
            pending[i] = te or tr
    assert n_resets >= n  # every sub-env went through at least one autoreset


def test_gymnasium_vector_checks() -> None:
    from gymnasium.utils.env_checker import data_equivalence

    a = RSSLocalizationVectorEnv(num_envs=4)
    b = RSSLocalizationVectorEnv(num_envs=4)
    oa, ia = a.reset(seed=[1, 2, 3, 4])
    ob, ib = b.reset(seed=1)
    assert data_equivalence(oa, ob) and data_equivalence(ia, ib)
    acts = a.action_space.sample()
    assert a.action_space.contains(acts)
    oa, *_ = a.step(acts)
    assert a.observation_space.contains(oa)


@pytest.mark.parametrize("priority", ["rss", "recent"])
def test_reward_queue_keeps_the_heap_set_alone_and_batched(priority: str) -> None:
    """The reward's size-K queue (the epoch kernel's) keeps exactly what a heap keeps, also with
    many tied priorities; and a batched env's queues are those of single envs."""
    from rigid_env.core.config import EstimatorConfig, RewardConfig, ScenarioConfig
    from rigid_env.core.kernels.epoch import queue_push
    from rigid_env.core.rigidity import PruningQueue
    from rigid_env.core.simulation import Simulation

    K, I, B = 5, 2, 4
    rng = np.random.default_rng(7)
    for _ in range(B):
        kept, pri, count = np.zeros(K, dtype=np.int64), np.zeros(K), 0
        heap = PruningQueue(K)
        for ep in range(15):
            p = rng.integers(-3, 0, I).astype(np.float64)  # few values: many ties
            slots = ep * I + np.arange(I)
            if priority == "recent":
                p = slots.astype(np.float64)
            for s, q in zip(slots.tolist(), p.tolist(), strict=True):
                count = queue_push(kept, pri, count, s, q)
            heap.push_many(p, slots)
        assert sorted(kept[:count].tolist()) == heap.indices().tolist()

    cfg = ScenarioConfig(num_uavs=I)
    rc = RewardConfig(rigidity_prune_k=K, rigidity_priority=priority)  # type: ignore[arg-type]
    batch = Simulation(cfg, EstimatorConfig(), rc, batch=B)
    batch.reset(np.arange(B), [np.random.default_rng(b) for b in range(B)])
    sims = []
    for b in range(B):
        sim = Simulation(cfg, EstimatorConfig(), rc, batch=1)
        sim.reset([0], [np.random.default_rng(b)])
        sims.append(sim)
    acts = rng.integers(0, 41, (15, B, I))
    for ep in range(15):
        batch.step(batch.headings_from_actions(acts[ep]))
        for b in range(B):
            sims[b].step(sims[b].headings_from_actions(acts[ep, b : b + 1]))
    for b in range(B):
        want = sorted(sims[b].kept_idx[0, : sims[b].kept_n[0]].tolist())
        assert sorted(batch.kept_idx[b, : batch.kept_n[b]].tolist()) == want
        assert len(want) == K


@pytest.mark.parametrize(
    "reward",
    [
        {},
        {"kind": "fim"},
        {"kind": "sparse"},
        {"kind": "error"},
        {"rigidity_priority": "recent", "rigidity_unit_rows": True},
        {"rigidity_priority": "fisher"},
        {"rigidity_edges": "sparse"},
    ],
    ids=["rigidity", "fim", "sparse", "error", "recent-unit", "fisher", "sparse-edges"],
)
def test_episodes_are_bit_identical_alone_batched_and_on_any_thread_count(
    reward: dict[str, object],
) -> None:
    """Decision 2 of the compiled-core issue: every episode is the same alone, in a batch (with
    autoresets at different epochs), and with 1 or 2 kernel threads, bit for bit."""
    import numba

    from rigid_env.core.config import RewardConfig

    n, steps = 6, 60
    rc = RewardConfig(**reward)  # type: ignore[arg-type]
    kw: dict[str, object] = {"horizon_epochs": 23, "terminate_on_success": True, "reward": rc}
    rng = np.random.default_rng(11)
    actions = rng.integers(0, 41, size=(steps, n, 2))
    runs = []
    for threads in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}):
        envs = RSSLocalizationVectorEnv(num_envs=n, num_threads=threads, **kw)  # type: ignore[arg-type]
        out = [envs.reset(seed=5)[0]]
        for t in range(steps):
            o, r, te, tr, info = envs.step(actions[t])
            out += [o, r, te, tr, info["estimate"], info["sigma_k"]]
        runs.append(out)
    for a, b in zip(runs[0], runs[-1], strict=True):
        np.testing.assert_array_equal(a, b)
    vec = runs[0]
    for i in range(n):
        env = rigid_env.RSSLocalizationEnv(**kw)  # type: ignore[arg-type]
        o, _ = env.reset(seed=5 + i)
        np.testing.assert_array_equal(vec[0][i], o)
        pending = False
        for t in range(steps):
            if pending:
                o, info = env.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, info = env.step(actions[t, i])
            k = 1 + 6 * t
            np.testing.assert_array_equal(vec[k][i], o)
            assert vec[k + 1][i] == r
            assert (bool(vec[k + 2][i]), bool(vec[k + 3][i])) == (te, tr)
            np.testing.assert_array_equal(vec[k + 4][i], info["estimate"])
            assert vec[k + 5][i] == info["sigma_k"]
            pending = te or tr


@pytest.mark.parametrize("name", ["continuous_actions", "terminate_on_success"])
def test_vector_flags_must_be_bools(name: str) -> None:
    with pytest.raises(TypeError, match=name):
        RSSLocalizationVectorEnv(num_envs=2, **{name: "no"})  # type: ignore[arg-type]


def test_epoch_kernel_state_is_in_the_documented_order() -> None:
    from rigid_env.core.config import EstimatorConfig, RewardConfig, ScenarioConfig
    from rigid_env.core.kernels.epoch import STATE_FIELDS
    from rigid_env.core.simulation import Simulation

    sim = Simulation(ScenarioConfig(), EstimatorConfig(), RewardConfig(), batch=2)
    state = sim._state()
    assert len(state) == len(STATE_FIELDS)
    for name, arr in zip(STATE_FIELDS, state, strict=True):
        want = getattr(sim.estimator, name) if name in ("sse", "moments") else getattr(sim, name)
        assert arr is want, name
