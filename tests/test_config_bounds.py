"""Issue 22 rows 17 and 18: the physical bounds of the configs, and numpy scalars accepted.

Row 17: a value whose numerics underflow or overflow (``reference_distance_m=1e-300`` squares
to 0 and put the estimate 707 m off) is refused with the field, the value and the valid range.
Row 18: ``numbers.Integral`` / ``numbers.Real`` (numpy scalars) are accepted wherever an int or
a float is, and stored as Python numbers; ``bool`` stays refused.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import rigid_env
from rigid_env.core.config import (
    EstimatorConfig,
    ObservationConfig,
    RewardConfig,
    ScenarioConfig,
)

# (config class, field, value): every one passed the old checks, and each either breaks the
# numerics (underflow, overflow, a grid that cannot be allocated) or asks for unbounded memory.
OUT_OF_RANGE: list[tuple[type, str, Any]] = [
    (ScenarioConfig, "reference_distance_m", 1e-300),
    (ScenarioConfig, "reference_distance_m", 1e-5),
    (ScenarioConfig, "path_loss_exponent", 1e-300),
    (ScenarioConfig, "path_loss_exponent", 1e3),
    (ScenarioConfig, "tx_power_dbm", 1e300),
    (ScenarioConfig, "shadowing_std_db", 1e300),
    (ScenarioConfig, "speed_mps", 1e-300),
    (ScenarioConfig, "speed_mps", 1e300),
    (ScenarioConfig, "epoch_s", 1e-300),
    (ScenarioConfig, "epoch_s", 1e300),
    (ScenarioConfig, "initial_heading_deg", 1e300),
    (ScenarioConfig, "success_radius_m", 1e300),
    (ScenarioConfig, "target_position_m", (1e300, 0.0)),
    (ScenarioConfig, "target_region_m", (-1e300, 1e300, -1.0, 1.0)),
    (ScenarioConfig, "num_uavs", 10**9),
    (ScenarioConfig, "num_headings", 10**9 + 1),
    (ScenarioConfig, "horizon_epochs", 10**12),
    (ScenarioConfig, "path_loss_exponent_range", (1e-300, 2.0)),
    (ScenarioConfig, "path_loss_exponent_range", (2.0, 1e3)),
    (ScenarioConfig, "shadowing_std_range_db", (0.0, 1e300)),
    (ScenarioConfig, "tx_power_range_dbm", (-1e300, 3.0)),
    (ScenarioConfig, "uav_altitude_m", 1e300),
    (ScenarioConfig, "target_altitude_m", -1e300),
    (ScenarioConfig, "target_speed_mps", 1e-300),
    (ScenarioConfig, "target_speed_mps", 1e300),
    (ScenarioConfig, "target_turn_std_deg", 1e300),
    (EstimatorConfig, "region_m", (-1e300, 1e300, -1e300, 1e300)),
    (EstimatorConfig, "grid_spacing_m", 1e-300),
    (EstimatorConfig, "grid_spacing_m", 1e-3),
    (EstimatorConfig, "refine_iterations", 10**9),
    (EstimatorConfig, "prior_std_m", 1e-300),
    (EstimatorConfig, "prior_std_m", 1e300),
    (EstimatorConfig, "height_difference_m", 1e300),
    (RewardConfig, "w_shaping", 1e300),
    (RewardConfig, "w_success", 1e300),
    (RewardConfig, "w_time", 1e300),
    (RewardConfig, "rigidity_scale", 1e-300),
    (RewardConfig, "fim_scale", 1e-300),
    (RewardConfig, "error_scale", 1e-300),
    (RewardConfig, "rigidity_scale", 1e300),
]


@pytest.mark.parametrize(
    ("cls", "name", "value"),
    OUT_OF_RANGE,
    ids=[f"{c.__name__}.{n}={v!r}" for c, n, v in OUT_OF_RANGE],
)
def test_out_of_range_value_is_refused_with_field_value_and_range(
    cls: type, name: str, value: Any
) -> None:
    with pytest.raises(ValueError, match=name) as exc:
        cls(**{name: value})
    msg = str(exc.value)
    assert repr(value) in msg or repr(value[0]) in msg or repr(value[1]) in msg
    assert "[" in msg or "at most" in msg  # the valid range is stated


def test_tiny_reference_distance_is_refused_not_707_m_off() -> None:
    """The reproduction of row 17: it used to run and end 707 m off the target."""
    with pytest.raises(ValueError, match=r"reference_distance_m must lie in \[0\.001, "):
        gym.make(rigid_env.ENV_ID, reference_distance_m=1e-300)


@pytest.mark.parametrize(
    "kw",
    [
        {"reference_distance_m": 1e-3},
        {"path_loss_exponent": 0.5},
        {"path_loss_exponent": 8.0},
        {"tx_power_dbm": -200.0},
        {"shadowing_std_db": 1e-3},
        {"shadowing_std_db": 50.0},
        {"speed_mps": 1e-3},
    ],
    ids=lambda kw: ",".join(f"{k}={v}" for k, v in kw.items()),
)
def test_values_at_the_bounds_run_with_finite_numbers(kw: dict[str, float]) -> None:
    env = gym.make(rigid_env.ENV_ID, horizon_epochs=8, **kw)
    obs, info = env.reset(seed=0)
    for _ in range(8):
        obs, reward, term, trunc, info = env.step(env.action_space.sample())
        assert np.isfinite(obs).all() and math.isfinite(float(reward))
        assert math.isfinite(info["error_m"])
        if term or trunc:
            break


def test_the_bounds_keep_every_default_and_registered_scenario() -> None:
    ScenarioConfig(), EstimatorConfig(), RewardConfig()
    for sc in rigid_env.SCENARIOS.values():
        sc.config()


# ---- row 18: numpy scalars ----------------------------------------------------------------

NUMPY_SCALARS: list[tuple[type, str, Any, Any]] = [
    (ScenarioConfig, "num_uavs", np.int64(3), 3),
    (ScenarioConfig, "num_headings", np.int32(21), 21),
    (ScenarioConfig, "horizon_epochs", np.uint16(50), 50),
    (ScenarioConfig, "speed_mps", np.float32(4.0), 4.0),
    (ScenarioConfig, "shadowing_std_db", np.int64(4), 4.0),
    (ScenarioConfig, "target_position_m", (np.float32(1.0), np.int64(2)), (1.0, 2.0)),
    (EstimatorConfig, "grid_spacing_m", np.float64(25.0), 25.0),
    (EstimatorConfig, "refine_iterations", np.int8(3), 3),
    (EstimatorConfig, "height_difference_m", np.float32(60.0), 60.0),
    (ScenarioConfig, "uav_altitude_m", np.int64(60), 60.0),
    (ScenarioConfig, "tx_power_range_dbm", (np.float32(-7.0), np.int64(13)), (-7.0, 13.0)),
    (RewardConfig, "gamma", np.float32(0.5), 0.5),
    (RewardConfig, "rigidity_prune_k", np.int64(10), 10),
    (ObservationConfig, "likelihood_cells", np.int64(5), 5),
]


@pytest.mark.parametrize(
    ("cls", "name", "value", "stored"),
    NUMPY_SCALARS,
    ids=[f"{c.__name__}.{n}={type(v).__name__}" for c, n, v, _ in NUMPY_SCALARS],
)
def test_numpy_scalars_are_accepted_and_stored_as_python_numbers(
    cls: type, name: str, value: Any, stored: Any
) -> None:
    cfg = cls(**{name: value})
    got = getattr(cfg, name)
    assert got == stored
    leaves = got if isinstance(got, tuple) else (got,)
    assert all(type(x) in (int, float) for x in leaves), [type(x) for x in leaves]
    json.dumps(asdict(cfg))  # numpy scalars would not serialise (np.int64)


@pytest.mark.parametrize("value", [True, np.bool_(True)], ids=["bool", "np.bool_"])
def test_bools_stay_refused(value: Any) -> None:
    with pytest.raises(ValueError, match="num_uavs"):
        ScenarioConfig(num_uavs=value)
    with pytest.raises(ValueError, match="speed_mps"):
        ScenarioConfig(speed_mps=value)


def test_gym_make_takes_numpy_scalars() -> None:
    env = gym.make(
        rigid_env.ENV_ID, num_uavs=np.int64(3), horizon_epochs=np.int32(4), likelihood_cells=5
    )
    assert env.unwrapped.config.num_uavs == 3  # type: ignore[attr-defined]
    obs, _ = env.reset(seed=np.int64(7))
    ref, _ = gym.make(rigid_env.ENV_ID, num_uavs=3, horizon_epochs=4).reset(seed=7)
    np.testing.assert_array_equal(obs, ref)


def test_env_views_take_numpy_scalars() -> None:
    penv = rigid_env.parallel_env(
        num_uavs=np.int64(2), max_cycles=np.int64(3), likelihood_cells=np.int64(4)
    )
    assert penv.max_cycles == 3 and type(penv.max_cycles) is int
    obs, _ = penv.reset(seed=np.int64(1))
    ref, _ = rigid_env.parallel_env(num_uavs=2, max_cycles=3).reset(seed=1)
    np.testing.assert_array_equal(obs["uav_0"], ref["uav_0"])
    venv = gym.make_vec(
        rigid_env.ENV_ID,
        num_envs=np.int64(2),
        vectorization_mode="vector_entry_point",
        horizon_epochs=np.int64(3),
    )
    vobs, _ = venv.reset(seed=[np.int64(1), np.int64(2)])
    np.testing.assert_array_equal(vobs[0], gym.make(rigid_env.ENV_ID).reset(seed=1)[0])
    venv.close()


def test_num_threads_takes_numpy_integers() -> None:
    from rigid_env.core.kernels import check_num_threads

    assert check_num_threads(np.int64(1)) == 1
    assert type(check_num_threads(np.int64(1))) is int
    with pytest.raises(ValueError, match="num_threads"):
        check_num_threads(True)
    with pytest.raises(ValueError, match="num_threads"):
        check_num_threads(1.0)


def test_planner_options_take_numpy_integers() -> None:
    from rigid_env.baselines import make_policy
    from rigid_env.evaluation.oracle import OraclePolicy

    cfg = make_policy("rsv", prune_k=np.int64(7), power_iterations=np.int32(1)).config
    assert (cfg.prune_k, cfg.power_iterations) == (7, 1)
    assert type(cfg.prune_k) is int and type(cfg.power_iterations) is int
    with pytest.raises(ValueError, match="prune_k"):
        make_policy("rsv", prune_k=True)
    assert OraclePolicy(spread_m=np.float32(10.0)).spread_m == 10.0
    with pytest.raises(ValueError, match="spread_m"):
        OraclePolicy(spread_m=math.inf)


def test_run_configs_take_numpy_scalars() -> None:
    """EvaluationConfig, SuiteConfig and TrainConfig: the same numbers.Integral/Real rule."""
    from rigid_env.agents.ppo import TrainConfig
    from rigid_env.evaluation import EvaluationConfig
    from rigid_env.evaluation.suite import SuiteConfig

    ev = EvaluationConfig(
        episodes=np.int64(3), base_seed=np.uint32(5), timing_horizon_epochs=np.int16(10)
    )
    assert (ev.episodes, ev.base_seed, ev.timing_horizon_epochs) == (3, 5, 10)
    assert {type(ev.episodes), type(ev.base_seed), type(ev.timing_horizon_epochs)} == {int}
    json.dumps({"e": ev.episodes, "s": ev.base_seed})
    assert SuiteConfig(episodes=np.int64(4)).episodes == 4
    tc = TrainConfig(timesteps=np.int64(4096), seed=np.int64(1), learning_rate=np.float32(1e-3))
    assert (tc.timesteps, tc.seed) == (4096, 1)
    assert type(tc.timesteps) is int and type(tc.learning_rate) is float
    with pytest.raises(ValueError, match="episodes"):
        EvaluationConfig(episodes=True)
    with pytest.raises(ValueError, match="seed"):
        TrainConfig(seed=np.bool_(True))
