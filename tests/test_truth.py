"""The truth side of a scenario: the episode's true channel, altitudes, the moving target."""

from __future__ import annotations

import math

import numpy as np
import pytest

import rigid_env
from rigid_env.core.channel import log_range_coefficient
from rigid_env.core.config import ScenarioConfig
from rigid_env.envs.pettingzoo_env import parallel_env
from rigid_env.envs.vector_env import RSSLocalizationVectorEnv

SEARCH = {"target_sampling": "uniform", "horizon_epochs": 40}


def _reset(seed: int, **kw: object) -> rigid_env.RSSLocalizationEnv:
    env = rigid_env.RSSLocalizationEnv(**{**SEARCH, **kw})  # type: ignore[arg-type]
    env.reset(seed=seed)
    return env


@pytest.mark.parametrize(
    "kw",
    [
        {"path_loss_exponent_range": (1.5, 4.0), "shadowing_std_range_db": (2.0, 8.0)},
        {"target_motion": "random_walk"},
        {"uav_altitude_m": 60.0},
    ],
    ids=["channel", "motion", "altitude"],
)
def test_new_draws_leave_the_target_and_shadowing_stream_alone(kw: dict[str, object]) -> None:
    """The truth stages draw after the target and the shadowing: both stay today's."""
    base, other = _reset(5).sim, _reset(5, **kw).sim
    np.testing.assert_array_equal(other.noise, base.noise)
    np.testing.assert_array_equal(other.target, base.target)


def test_default_channel_is_the_nominal_one() -> None:
    sim = _reset(0).sim
    cfg = sim.scenario
    assert sim.chan["c"][0] == log_range_coefficient(cfg.path_loss_exponent)
    assert sim.chan["sigma"][0] == cfg.shadowing_std_db


def test_true_channel_is_drawn_per_episode_and_the_estimator_keeps_the_nominal() -> None:
    kw = {"path_loss_exponent_range": (1.5, 4.0), "shadowing_std_range_db": (2.0, 8.0)}
    betas, sigmas = [], []
    for seed in range(6):
        sim = _reset(seed, **kw).sim
        betas.append(sim.chan["c"][0] * math.log(10.0) / 5.0)
        sigmas.append(sim.chan["sigma"][0])
        est = sim._params[0]["estimator"]
        assert est["c"] == log_range_coefficient(2.0)  # the nominal beta
        assert est["c"] == sim.estimator.c
    assert all(1.5 <= b <= 4.0 for b in betas) and len(set(betas)) == 6
    assert all(2.0 <= s <= 8.0 for s in sigmas) and len(set(sigmas)) == 6
    # reproducible from the seed
    assert _reset(3, **kw).sim.chan["c"][0] == _reset(3, **kw).sim.chan["c"][0]


@pytest.mark.parametrize("alt", [(0.0, 0.0), (60.0, 0.0), (60.0, 1.5)])
def test_rss_uses_the_true_channel_over_the_3d_range(alt: tuple[float, float]) -> None:
    kw = {
        "path_loss_exponent_range": (3.0, 3.5),
        "shadowing_std_range_db": (4.0, 6.0),
        "uav_altitude_m": alt[0],
        "target_altitude_m": alt[1],
    }
    env = _reset(2, **kw)
    sim = env.sim
    for step in range(3):
        if step:
            env.step(np.array([20, 20]))
        ep = int(sim.epoch[0])
        d2 = ((sim.positions[0] - sim.target[0]) ** 2).sum(axis=1) + (alt[0] - alt[1]) ** 2
        want = (
            3.0
            - sim.chan["c"][0] * np.log(np.maximum(d2, 1.0))
            + sim.chan["sigma"][0] * sim.noise[0, ep]
        )
        np.testing.assert_allclose(sim.last_rss[0], want, rtol=0, atol=1e-9)


def test_altitude_bad_values_are_named() -> None:
    with pytest.raises(ValueError, match="uav_altitude_m"):
        ScenarioConfig(uav_altitude_m=math.nan)
    with pytest.raises(ValueError, match="path_loss_exponent_range"):
        ScenarioConfig(path_loss_exponent_range=(4.0, 2.0))
    with pytest.raises(ValueError, match="shadowing_std_range_db"):
        ScenarioConfig(shadowing_std_range_db=(-1.0, 2.0))
    with pytest.raises(ValueError, match="target_motion"):
        ScenarioConfig(target_motion="teleport")
    with pytest.raises(ValueError, match="target_waypoints_m"):
        ScenarioConfig(target_motion="waypoints")


def _targets_gym(seed: int, actions: np.ndarray, **kw: object) -> np.ndarray:
    env = rigid_env.RSSLocalizationEnv(**{**SEARCH, **kw})  # type: ignore[arg-type]
    env.reset(seed=seed)
    out = [env.sim.target[0].copy()]
    for a in actions:
        env.step(a)
        out.append(env.sim.target[0].copy())
    return np.array(out)


def _targets_pz(seed: int, actions: np.ndarray, **kw: object) -> np.ndarray:
    env = parallel_env(config=ScenarioConfig(**{**SEARCH, **kw}))  # type: ignore[arg-type]
    env.reset(seed=seed)
    out = [env.sim.target[0].copy()]
    for a in actions:
        env.step({name: int(a[i]) for i, name in enumerate(env.possible_agents)})
        out.append(env.sim.target[0].copy())
    return np.array(out)


def _targets_vector(seeds: list[int], actions: np.ndarray, **kw: object) -> np.ndarray:
    envs = RSSLocalizationVectorEnv(num_envs=len(seeds), **{**SEARCH, **kw})  # type: ignore[arg-type]
    envs.reset(seed=seeds)
    out = [envs.sim.target.copy()]
    for a in actions:
        envs.step(np.repeat(a[None], len(seeds), axis=0))
        out.append(envs.sim.target.copy())
    return np.array(out)  # (T + 1, B, 2)


@pytest.mark.parametrize(
    "kw",
    [
        {"target_motion": "random_walk"},
        {"target_motion": "waypoints", "target_waypoints_m": ((100.0, 0.0), (100.0, 100.0))},
    ],
    ids=["random_walk", "waypoints"],
)
def test_moving_target_is_reproducible_and_the_same_in_every_view(kw: dict[str, object]) -> None:
    actions = np.random.default_rng(0).integers(0, 41, size=(30, 2))
    seeds = [11, 12, 13]
    gym_paths = [_targets_gym(s, actions, **kw) for s in seeds]
    np.testing.assert_array_equal(_targets_gym(11, actions, **kw), gym_paths[0])
    for s, want in zip(seeds, gym_paths, strict=True):
        np.testing.assert_array_equal(_targets_pz(s, actions, **kw), want)
    np.testing.assert_array_equal(_targets_vector(seeds, actions, **kw), np.stack(gym_paths, 1))
    steps = np.hypot(*np.diff(gym_paths[0], axis=0).T)
    assert steps.max() <= 1.4 + 1e-9 and steps.sum() > 20.0  # walking speed, and it walks
    assert not np.array_equal(gym_paths[0][-1], gym_paths[0][0])


def test_random_walk_stays_in_its_region_and_differs_per_seed() -> None:
    cfg = ScenarioConfig(
        target_motion="random_walk",
        target_speed_mps=20.0,  # fast, so that it meets the edges within the horizon
        target_region_m=(-50.0, 50.0, -50.0, 50.0),
        horizon_epochs=200,
    )
    from rigid_env.core.motion import random_walk_path

    paths = [random_walk_path(np.random.default_rng(s), np.zeros(2), cfg) for s in range(3)]
    for p in paths:
        assert p.shape == (201, 2)
        assert np.abs(p).max() <= 50.0 + 1e-9
        steps = np.hypot(*np.diff(p, axis=0).T)
        assert steps.max() <= 20.0 + 1e-9
    assert not np.array_equal(paths[0], paths[1])


def test_waypoints_walk_through_each_point_and_stop() -> None:
    from rigid_env.core.motion import waypoints_path

    cfg = ScenarioConfig(
        target_motion="waypoints",
        target_waypoints_m=((10.0, 0.0), (10.0, 10.0)),
        target_speed_mps=2.0,
        horizon_epochs=20,
    )
    p = waypoints_path(np.random.default_rng(0), np.zeros(2), cfg)
    np.testing.assert_allclose(p[5], (10.0, 0.0))
    np.testing.assert_allclose(p[10], (10.0, 10.0))
    np.testing.assert_allclose(p[20], (10.0, 10.0))


def test_error_and_success_are_against_the_moving_target() -> None:
    env = _reset(4, target_motion="random_walk", target_speed_mps=5.0)
    for _ in range(10):
        _, _, _, _, info = env.step(np.array([20, 20]))
    sim = env.sim
    assert info["error_m"] == pytest.approx(float(np.hypot(*(sim.estimate[0] - sim.target[0]))))
    assert not np.array_equal(sim.target[0], sim.target_path[0, 0])
    np.testing.assert_array_equal(sim.target[0], sim.target_path[0, 10])
