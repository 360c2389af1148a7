"""No NaN or inf anywhere, whatever the config and the actions (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

import rigid_env
from rigid_env import RewardConfig, ScenarioConfig


def _finite_info(info: dict) -> bool:
    for k, v in info.items():
        if k == "search_time_s":  # +inf until the search succeeds (rigid_env.core.info); never NaN
            if np.isnan(v):
                return False
        elif isinstance(v, dict):
            if not _finite_info(v):
                return False
        elif isinstance(v, (float, np.floating, np.ndarray)) and not np.all(np.isfinite(v)):
            return False
    return True


def _check_episode(env: rigid_env.RSSLocalizationEnv, seed: int, actions: list[list[int]]) -> None:
    obs, info = env.reset(seed=seed)
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    assert _finite_info(info)
    for a in actions:
        obs, r, te, tr, info = env.step(np.array(a))
        assert np.all(np.isfinite(obs)), obs
        assert env.observation_space.contains(obs), obs
        assert math.isfinite(r)
        assert _finite_info(info), info
        s = env.state
        assert np.all(np.isfinite(s.covariance)) and np.all(np.isfinite(s.estimate))
        if te or tr:
            break


scenarios = st.builds(
    ScenarioConfig,
    num_uavs=st.integers(1, 4),
    shadowing_std_db=st.sampled_from([0.0, 0.5, 5.0, 12.0]),
    turn_limit_deg=st.floats(0.5, 180.0),
    num_headings=st.sampled_from([1, 3, 41]),
    speed_mps=st.floats(0.5, 40.0),
    target_position_m=st.tuples(st.floats(-200, 200), st.floats(-200, 200)),
    horizon_epochs=st.just(12),
)


@given(
    cfg=scenarios,
    kind=st.sampled_from(["rigidity", "fim", "sparse"]),
    unit_rows=st.booleans(),
    priority=st.sampled_from(["rss", "recent", "fisher"]),
    edges=st.sampled_from(["complete", "sparse"]),
    seed=st.integers(0, 2**31 - 1),
    data=st.data(),
)
def test_no_nan_for_any_config_and_actions(
    cfg: ScenarioConfig,
    kind: str,
    unit_rows: bool,
    priority: str,
    edges: str,
    seed: int,
    data: st.DataObject,
) -> None:
    reward = RewardConfig(
        kind=kind,  # type: ignore[arg-type]
        rigidity_unit_rows=unit_rows,
        rigidity_priority=priority,  # type: ignore[arg-type]
        rigidity_prune_k=5,
        rigidity_edges=edges,  # type: ignore[arg-type]
    )
    env = rigid_env.RSSLocalizationEnv(cfg, reward=reward)
    acts = data.draw(
        st.lists(
            st.lists(
                st.integers(0, cfg.num_headings - 1), min_size=cfg.num_uavs, max_size=cfg.num_uavs
            ),
            min_size=12,
            max_size=12,
        )
    )
    _check_episode(env, seed, acts)


@given(noise=st.sampled_from([0.0, 5.0]), unit_rows=st.booleans())
def test_flying_over_the_target(noise: float, unit_rows: bool) -> None:
    # UAV 0 starts 10 m west of the target and flies straight over it; UAV 1 starts on it.
    cfg = ScenarioConfig(
        start_positions_m=((-10.0, 0.0), (0.0, 0.0)), shadowing_std_db=noise, horizon_epochs=6
    )
    env = rigid_env.RSSLocalizationEnv(cfg, reward=RewardConfig(rigidity_unit_rows=unit_rows))
    _check_episode(env, 0, [[20, 20]] * 6)


@given(num_uavs=st.integers(1, 3), noise=st.sampled_from([0.0, 5.0]))
def test_all_positions_collinear(num_uavs: int, noise: float) -> None:
    # every UAV on the x axis, flying east forever: all measurements on one line
    starts = tuple((-300.0 + 10.0 * i, 0.0) for i in range(num_uavs))
    cfg = ScenarioConfig(
        num_uavs=num_uavs,
        start_positions_m=starts,
        target_position_m=(0.0, 0.0),
        shadowing_std_db=noise,
        horizon_epochs=30,
    )
    for kind in ("rigidity", "fim"):
        env = rigid_env.RSSLocalizationEnv(cfg, reward=RewardConfig(kind=kind))  # type: ignore[arg-type]
        _check_episode(env, 1, [[20] * num_uavs] * 30)


@given(seed=st.integers(0, 1000))
def test_parallel_env_observations_are_finite(seed: int) -> None:
    env = rigid_env.parallel_env(num_uavs=3, horizon_epochs=10)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    while env.agents:
        obs, rew, *_ = env.step({a: int(rng.integers(0, 41)) for a in env.agents})
        for a, o in obs.items():
            assert np.all(np.isfinite(o)) and env.observation_space(a).contains(o)
            assert math.isfinite(rew[a])
