"""The likelihood observation (``observation="likelihood"``): layout, bounds, every view, the
planner state, validation, and a tiny PPO run that trains and evaluates with it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import rigid_env
from rigid_env.agents.observation import observation_from_state
from rigid_env.core.config import EstimatorConfig, ObservationConfig, RewardConfig, ScenarioConfig
from rigid_env.core.estimator import GridEstimator
from rigid_env.core.observation import likelihood_image, obs_bounds, obs_size, pool_starts
from rigid_env.envs.gym_env import RSSLocalizationEnv
from rigid_env.envs.pettingzoo_env import RSSLocalizationParallelEnv
from rigid_env.envs.vector_env import RSSLocalizationVectorEnv

SEARCH = "rigid_env/RSSSearch-v0"
D2 = obs_size(2)  # the vector of two UAVs: 19
LIK = ObservationConfig(observation="likelihood")


def _image(obs: np.ndarray, cells: int = 10) -> np.ndarray:
    return np.asarray(obs[-cells * cells :]).reshape(cells, cells)


def _best_cell(sse: np.ndarray) -> tuple[int, int]:
    """The grid's best cell as the estimator takes it (the first minimum, row-major)."""
    iy, ix = np.unravel_index(int(np.argmin(sse)), sse.shape)
    return int(iy), int(ix)


def _block(cell: int, n: int, cells: int) -> int:
    starts = pool_starts(n, cells)
    return int(np.searchsorted(starts, cell, side="right") - 1)


# ------------------------------------------------------------------ layout and bounds
def test_sizes_and_bounds() -> None:
    assert obs_size(2, LIK) == D2 + 100 == 119
    assert obs_size(2, ObservationConfig()) == obs_size(2) == D2
    lo, hi = obs_bounds(3, ObservationConfig(observation="likelihood", likelihood_cells=4))
    lo0, hi0 = obs_bounds(3)
    assert lo.shape == hi.shape == (obs_size(3) + 16,) and lo.dtype == np.float32
    np.testing.assert_array_equal(lo[: obs_size(3)], lo0)
    np.testing.assert_array_equal(hi[: obs_size(3)], hi0)
    assert (lo[obs_size(3) :] == 0.0).all() and (hi[obs_size(3) :] == 1.0).all()
    env = RSSLocalizationEnv(observation="likelihood", likelihood_cells=7)
    assert env.observation_space.shape == (D2 + 49,)


def test_pool_starts_rule() -> None:
    assert pool_starts(50, 10).tolist() == list(range(0, 50, 5))  # divisible: 5 x 5 blocks
    starts = pool_starts(51, 10)  # the default 51-cell grid
    sizes = np.diff([*starts.tolist(), 51])
    assert sizes.tolist() == [5] * 9 + [6]
    for n, g in ((51, 7), (41, 41), (13, 1), (100, 30)):
        sizes = np.diff([*pool_starts(n, g).tolist(), n])
        assert len(sizes) == g and set(sizes.tolist()) <= {n // g, -(-n // g)}
    with pytest.raises(ValueError, match="likelihood_cells"):
        pool_starts(5, 6)


def test_grid_shape_is_the_estimators() -> None:
    for est in (
        EstimatorConfig(),
        EstimatorConfig(region_m=(-300.0, 200.0, -250.0, 350.0), grid_spacing_m=25.0),
        EstimatorConfig(grid_spacing_m=33.0),
    ):
        assert GridEstimator(ScenarioConfig(), est, 1).sse.shape[1:] == est.grid_shape
    assert EstimatorConfig().grid_shape == (51, 51)


def test_image_values() -> None:
    rng = np.random.default_rng(0)
    sse = rng.uniform(0.0, 500.0, size=(3, 51, 51))
    img = likelihood_image(sse, 5.0, 10)
    assert img.shape == (3, 10, 10) and img.dtype == np.float32
    assert np.isfinite(img).all() and (img >= 0.0).all() and (img <= 1.0).all()
    assert (img.reshape(3, -1).max(axis=1) == 1.0).all()
    # the definition: max over a block of exp(-(sse - min) / (2 sigma^2))
    lik = np.exp(-(sse - sse.min(axis=(1, 2), keepdims=True)) / 50.0)
    ry, rx = pool_starts(51, 10), pool_starts(51, 10)
    ref = np.maximum.reduceat(np.maximum.reduceat(lik, ry, axis=1), rx, axis=2)
    np.testing.assert_allclose(img, ref, rtol=1e-6, atol=1e-7)
    # no measurement: all ones; noise-free (sigma 0) and huge residuals: finite, 0 or 1
    assert (likelihood_image(np.zeros((1, 51, 51)), 5.0, 10) == 1.0).all()
    hard = likelihood_image(sse * 1e6, 0.0, 10)
    assert np.isfinite(hard).all() and set(np.unique(hard).tolist()) <= {0.0, 1.0}
    assert hard.reshape(3, -1).sum(axis=1).min() >= 1.0


# ------------------------------------------------------------------ the envs
def test_default_observation_is_unchanged_and_the_likelihood_appends() -> None:
    """The default and "vector" give the same observation; "likelihood" the same first part."""
    actions = np.random.default_rng(3).integers(0, 41, size=(40, 2))
    kw: dict[str, Any] = {"target_sampling": "uniform", "horizon_epochs": 40}
    envs = [
        RSSLocalizationEnv(**kw),
        RSSLocalizationEnv(observation="vector", **kw),
        RSSLocalizationEnv(observation="likelihood", **kw),
    ]
    assert envs[0].observation_space == envs[1].observation_space
    obs = [e.reset(seed=11)[0] for e in envs]
    for t in range(41):
        assert obs[0].shape == (D2,) and obs[2].shape == (D2 + 100,)
        np.testing.assert_array_equal(obs[0], obs[1])
        np.testing.assert_array_equal(obs[0], obs[2][:D2])
        img = _image(obs[2])
        assert np.isfinite(img).all() and img.min() >= 0.0 and img.max() == 1.0
        assert envs[2].observation_space.contains(obs[2])
        # the brightest block holds the grid's best cell (the estimator's global step)
        sse = envs[2].sim.estimator.sse[0]
        iy, ix = _best_cell(sse)
        by, bx = np.unravel_index(int(np.argmax(img)), img.shape)
        ny, nx = envs[2].sim.estimator_config.grid_shape  # the target region's 26 x 26
        assert (by, bx) == (_block(iy, ny, 10), _block(ix, nx, 10))
        if t == 40:
            break
        steps = [e.step(actions[t]) for e in envs]
        obs = [s[0] for s in steps]
        assert steps[0][1:4] == steps[1][1:4] == steps[2][1:4]  # reward and flags alike


def test_gymnasium_check_env() -> None:
    env = gym.make(SEARCH, observation="likelihood")
    check_env(env.unwrapped)
    check_env(RSSLocalizationEnv(num_uavs=3, observation="likelihood", likelihood_cells=6))


def test_sb3_check_env() -> None:
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3_checker.check_env(RSSLocalizationEnv(observation="likelihood"), warn=True)


def test_pettingzoo_parallel_api_test() -> None:
    parallel_api_test(
        rigid_env.parallel_env(observation="likelihood", horizon_epochs=60), num_cycles=100
    )


def test_pettingzoo_image_follows_each_agents_vector() -> None:
    penv = rigid_env.parallel_env(num_uavs=3, observation="likelihood", likelihood_cells=5)
    vec = rigid_env.parallel_env(num_uavs=3)
    obs, _ = penv.reset(seed=2)
    ref, _ = vec.reset(seed=2)
    d = obs_size(3)
    state = penv.state()
    assert state.shape == (d + 25,) and penv.state_space.contains(state)
    for a in penv.possible_agents:
        assert obs[a].shape == (d + 25,) and penv.observation_space(a).contains(obs[a])
        np.testing.assert_array_equal(obs[a][:d], ref[a])
        np.testing.assert_array_equal(obs[a][d:], state[d:])  # the image is global


def test_batched_env_equals_single_envs() -> None:
    n, kw = 3, {"target_sampling": "uniform", "horizon_epochs": 12, "observation": "likelihood"}
    venv = RSSLocalizationVectorEnv(n, **kw)  # type: ignore[arg-type]
    singles = [RSSLocalizationEnv(**kw) for _ in range(n)]  # type: ignore[arg-type]
    assert venv.single_observation_space == singles[0].observation_space
    vobs, _ = venv.reset(seed=100)
    sobs = [e.reset(seed=100 + i)[0] for i, e in enumerate(singles)]
    rng = np.random.default_rng(0)
    done = np.zeros(n, dtype=bool)
    for _ in range(12):
        assert vobs.shape == (n, D2 + 100)
        for i in range(n):
            if not done[i]:
                np.testing.assert_array_equal(vobs[i], sobs[i])
        a = rng.integers(0, 41, size=(n, 2))
        vobs, _, term, trunc, _ = venv.step(a)
        for i, e in enumerate(singles):
            if not done[i]:
                sobs[i], *_ = e.step(a[i])
        done |= term | trunc


def test_observation_from_state_equals_the_env_for_both_options() -> None:
    # a grid (25 x 21 cells) that no G divides, a custom G, three UAVs
    est = EstimatorConfig(region_m=(-300.0, 200.0, -250.0, 350.0), grid_spacing_m=25.0)
    scenario = ScenarioConfig(
        num_uavs=3, horizon_epochs=25, target_sampling="uniform",
        target_region_m=(-150.0, 150.0, -150.0, 150.0),
    )  # fmt: skip
    assert est.grid_shape == (25, 21)
    for opt in (
        ObservationConfig(),
        ObservationConfig(observation="likelihood", likelihood_cells=8),
    ):
        kw: dict[str, Any] = {
            "estimator": est,
            "reward": RewardConfig(kind="sparse"),
            "observation": opt.observation,
            "likelihood_cells": opt.likelihood_cells,
        }
        env = RSSLocalizationEnv(scenario, **kw)
        penv = RSSLocalizationParallelEnv(scenario, **kw)
        obs, _ = env.reset(seed=5)
        pobs, _ = penv.reset(seed=5)
        rng = np.random.default_rng(1)
        while True:
            central, per_agent = observation_from_state(env.state, est, opt)
            assert central.dtype == np.float32 and central.shape == obs.shape
            np.testing.assert_array_equal(central, obs)
            np.testing.assert_array_equal(per_agent, env.sim.agent_observations()[0])
            pc, pp = observation_from_state(penv.planner_state, est, opt)
            np.testing.assert_array_equal(pc, penv.state())
            for i, a in enumerate(penv.possible_agents):
                np.testing.assert_array_equal(pp[i], pobs[a])
            if not penv.agents:
                break
            act = rng.integers(0, 41, size=3)
            obs, *_ = env.step(act)
            pobs, *_ = penv.step({a: int(act[i]) for i, a in enumerate(penv.agents)})
    # the string spelling
    np.testing.assert_array_equal(observation_from_state(env.state, est, "likelihood")[0][:-100],
                                  observation_from_state(env.state, est)[0])  # fmt: skip


def test_planner_state_grid_is_a_read_only_copy() -> None:
    env = RSSLocalizationEnv()
    env.reset(seed=0)
    state = env.state
    assert state.grid_sse is not None and state.grid_sse.shape == (51, 51)
    np.testing.assert_array_equal(state.grid_sse, env.sim.estimator.sse[0])
    with pytest.raises(ValueError, match="read-only"):
        state.grid_sse[0, 0] = 1.0
    before = state.grid_sse.copy()
    env.step(np.array([20, 20]))
    np.testing.assert_array_equal(state.grid_sse, before)  # the episode moved on, not the copy
    # a state without the grid (made outside a simulation) cannot give the image
    import dataclasses

    bare = dataclasses.replace(state, grid_sse=None)
    observation_from_state(bare)  # the vector needs no grid
    with pytest.raises(ValueError, match="grid_sse"):
        observation_from_state(bare, observation="likelihood")
    with pytest.raises(ValueError, match="grid_sse"):  # the state of another grid
        observation_from_state(state, EstimatorConfig(grid_spacing_m=25.0), "likelihood")


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    ("make", "n"),
    [
        (lambda **kw: gym.make(SEARCH, **kw), 26),  # the grid of the search task's 500 m square
        (lambda **kw: RSSLocalizationEnv(**kw), 51),
        (lambda **kw: rigid_env.parallel_env(**kw), 51),
        (lambda **kw: RSSLocalizationVectorEnv(2, **kw), 51),
    ],
    ids=["gym.make", "gym", "pettingzoo", "vector"],
)
def test_bad_values_name_the_parameter(make, n: int) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=r"observation must be one of .*got 'grid'"):
        make(observation="grid")
    with pytest.raises(ValueError, match=r"likelihood_cells must be >= 1, got 0"):
        make(observation="likelihood", likelihood_cells=0)
    with pytest.raises(ValueError, match=r"likelihood_cells must be an integer, got 2.5"):
        make(observation="likelihood", likelihood_cells=2.5)
    with pytest.raises(
        ValueError, match=rf"likelihood_cells must not exceed .*{n} x {n}.*got {n + 1}"
    ):
        make(observation="likelihood", likelihood_cells=n + 1)
    make(observation="likelihood", likelihood_cells=n)  # one grid cell per pixel
    make(observation="vector", likelihood_cells=n + 1)  # unused by the vector
    with pytest.raises(TypeError, match="unexpected keyword argument 'likelihood_cell'"):
        make(likelihood_cell=4)


def test_spec_json_round_trip() -> None:
    env = gym.make(SEARCH, observation="likelihood", likelihood_cells=5)
    again = gym.make(EnvSpec.from_json(env.spec.to_json()))  # type: ignore[union-attr]
    assert again.observation_space == env.observation_space
    assert again.unwrapped.observation_config == ObservationConfig(  # type: ignore[attr-defined]
        observation="likelihood", likelihood_cells=5
    )
    o1, _ = env.reset(seed=3)
    o2, _ = again.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    vec = gym.make_vec(
        SEARCH, num_envs=2, vectorization_mode="vector_entry_point", observation="likelihood"
    )
    assert vec.single_observation_space.shape == (D2 + 100,)  # type: ignore[attr-defined]


# ------------------------------------------------------------------ PPO
def test_train_config_option() -> None:
    agents_ppo = pytest.importorskip("rigid_env.agents.ppo")
    cfg = agents_ppo.TrainConfig()
    assert cfg.observation == "vector" and cfg.observation_config == ObservationConfig()
    with pytest.raises(ValueError, match=r"observation must be one of .*got 'grid'"):
        agents_ppo.TrainConfig(observation="grid")
    with pytest.raises(ValueError, match="likelihood_cells must be >= 1, got 0"):
        agents_ppo.TrainConfig(likelihood_cells=0)


def test_tiny_ppo_with_the_likelihood_trains_resumes_and_evaluates(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("stable_baselines3")
    from rigid_env.agents.ppo import load_run_config
    from rigid_env.agents.ppo_policy import PPOPolicy
    from rigid_env.cli import main

    run = tmp_path / "run"
    base = ["train", "--out", str(run), "--no-progress"]
    opts = ["--n-steps", "64", "--batch-size", "64", "--n-epochs", "1", "--net-arch", "[8]"]
    opts += ["--n-envs", "2", "--horizon-epochs", "15", "--target-sampling", "uniform"]
    opts += ["--checkpoint-every", "128", "--reward", "sparse"]
    args = [*base, *opts, "--timesteps", "256", "--observation", "likelihood"]
    assert main([*args, "--likelihood-cells", "6"]) == 0, capsys.readouterr().err
    doc = json.loads((run / "config.json").read_text())
    assert doc["train"]["observation"] == "likelihood" and doc["train"]["likelihood_cells"] == 6
    policy = PPOPolicy(run / "model.zip")
    assert policy.model.observation_space.shape == (D2 + 36,)
    # --resume keeps the option (and refuses a new one)
    assert main([*base, "--resume", "--observation", "vector"]) == 2
    assert "--observation" in capsys.readouterr().err
    assert main([*base, "--resume", "--timesteps", "384"]) == 0, capsys.readouterr().err
    assert load_run_config(run)[0].observation == "likelihood"
    # the model evaluates through rigid-env evaluate, rebuilding its observation from the state
    out = tmp_path / "eval"
    ev = ["evaluate", "--policy", f"ppo:{run / 'model.zip'}", "--episodes", "2"]
    ev += ["--horizon-epochs", "10", "--timing-episodes", "0", "--no-progress"]
    ev += ["--target-sampling", "uniform"]  # the training scenario, so the training grid
    ev += ["--bootstrap-samples", "50", "--workers", "1", "--out", str(out)]
    assert main(ev) == 0, capsys.readouterr().err
    rows = (out / "episodes.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 and all(r.startswith("ppo:") for r in rows[1:])
    assert [r.split(",")[3] for r in rows[1:]] == ["10", "10"]  # two whole 10-epoch episodes
    # the same grid shape over another region: it runs, with a warning; the training one: quiet
    import warnings

    shifted = EstimatorConfig(region_m=(-260.0, 240.0, -250.0, 250.0))
    assert shifted.grid_shape == policy.estimator.grid_shape
    with pytest.warns(UserWarning, match=r"region_m=\(-250.0, 250.0, -250.0, 250.0\)"):
        policy.check_estimator(shifted)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        policy.check_estimator(policy.estimator)
    # another estimator grid does not fit the image: refused before any episode
    bad = tmp_path / "bad"
    ev_bad = [*ev[:-1], str(bad), "--estimator-grid-spacing-m", "25"]
    assert main(ev_bad) == 2
    assert "likelihood observation" in capsys.readouterr().err


def test_old_config_json_means_the_vector(tmp_path: Path) -> None:
    agents_ppo = pytest.importorskip("rigid_env.agents.ppo")
    import dataclasses

    train = dataclasses.asdict(agents_ppo.TrainConfig())
    del train["observation"], train["likelihood_cells"]
    doc = {
        "train": train,
        "scenario": dataclasses.asdict(ScenarioConfig()),
        "estimator": dataclasses.asdict(EstimatorConfig()),
        "reward": dataclasses.asdict(RewardConfig()),
    }
    (tmp_path / "config.json").write_text(json.dumps(doc))
    cfg = agents_ppo.load_run_config(tmp_path)[0]
    assert cfg.observation == "vector" and cfg.observation_config == ObservationConfig()


def test_tiny_shared_ppo_with_the_likelihood_acts_on_the_state(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    from rigid_env.agents.ppo import TrainConfig, train
    from rigid_env.agents.ppo_policy import PPOPolicy

    cfg = TrainConfig(
        mode="shared", timesteps=128, n_envs=1, n_steps=64, batch_size=64, n_epochs=1,
        net_arch=(8,), checkpoint_every=0, observation="likelihood", likelihood_cells=4,
        out=str(tmp_path / "run"),
    )  # fmt: skip
    scenario = ScenarioConfig(horizon_epochs=10, target_sampling="uniform")
    res = train(cfg, scenario, progress=False)
    assert res.model.observation_space.shape == (D2 + 16,)
    policy = PPOPolicy(tmp_path / "run" / "model.zip")
    env = RSSLocalizationParallelEnv(scenario, observation="likelihood", likelihood_cells=4)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(
        policy.observation(env.planner_state), np.stack([obs[a] for a in env.possible_agents])
    )
    policy.reset(seed=0)
    assert policy.act(env.planner_state).shape == (2,)
