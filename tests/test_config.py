from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import pytest

import rigid_env
from rigid_env.core.config import EstimatorConfig, RewardConfig, ScenarioConfig, check_compatible


def test_defaults_are_the_papers() -> None:
    c = ScenarioConfig()
    assert c.num_uavs == 2
    assert c.starts() == ((-125.0, -125.0), (-125.0, -122.5))
    assert (c.speed_mps, c.epoch_s, c.turn_limit_deg, c.num_headings) == (5.0, 1.0, 20.0, 41)
    assert (c.tx_power_dbm, c.reference_distance_m, c.path_loss_exponent) == (3.0, 1.0, 2.0)
    assert (c.shadowing_std_db, c.success_radius_m, c.horizon_epochs) == (5.0, 50.0, 200)
    assert c.target_position_m == (0.0, 0.0)
    assert EstimatorConfig().region_m == (-500.0, 500.0, -500.0, 500.0)


BAD_SCENARIO = [
    ("num_uavs", 0),
    ("num_uavs", -1),
    ("num_uavs", 2.5),
    ("num_uavs", True),
    ("speed_mps", 0.0),
    ("speed_mps", -5.0),
    ("speed_mps", math.nan),
    ("epoch_s", 0.0),
    ("turn_limit_deg", 0.0),
    ("turn_limit_deg", -10.0),
    ("turn_limit_deg", 180.5),
    ("turn_limit_deg", math.inf),
    ("num_headings", 0),
    ("num_headings", 40),
    ("tx_power_dbm", math.nan),
    ("reference_distance_m", 0.0),
    ("path_loss_exponent", 0.0),
    ("shadowing_std_db", -1.0),
    ("success_radius_m", 0.0),
    ("horizon_epochs", 0),
    ("initial_heading_deg", math.inf),
    ("target_position_m", (0.0, math.nan)),
    ("target_position_m", (1.0,)),
    ("target_sampling", "gaussian"),
    ("target_region_m", (10.0, -10.0, -5.0, 5.0)),
    ("start_positions_m", ((0.0, 0.0),)),
    ("start_positions_m", ((0.0, 0.0), (math.inf, 0.0))),
    ("start_positions_m", ((0.0, 0.0), (1.0, math.nan))),
]


@pytest.mark.parametrize(
    ("name", "value"), BAD_SCENARIO, ids=[f"{n}={v!r}" for n, v in BAD_SCENARIO]
)
def test_bad_scenario_value_names_field_and_value(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name) as exc:
        ScenarioConfig(**{name: value})  # type: ignore[arg-type]
    msg = str(exc.value)
    if isinstance(value, tuple):  # structured values name the offending element
        assert "got " in msg
    else:
        assert f"got {value!r}" in msg


BAD_ESTIMATOR = [
    ("grid_spacing_m", 0.0),
    ("grid_spacing_m", 5000.0),
    ("region_m", (0.0, 0.0, -1.0, 1.0)),
    ("refine", "newton"),
    ("refine_iterations", -1),
    ("prior_std_m", 0.0),
]


@pytest.mark.parametrize(
    ("name", "value"), BAD_ESTIMATOR, ids=[f"{n}={v!r}" for n, v in BAD_ESTIMATOR]
)
def test_bad_estimator_value(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name):
        EstimatorConfig(**{name: value})  # type: ignore[arg-type]


BAD_REWARD = [
    ("kind", "dense"),
    ("w_success", -1.0),
    ("gamma", 0.0),
    ("gamma", 1.5),
    ("rigidity_scale", 0.0),
    ("error_scale", 0.0),
    ("error_scale", float("nan")),
    ("rigidity_prune_k", 0),
    ("rigidity_priority", "oldest"),
    ("rigidity_edges", "star"),
    ("rigidity_unit_rows", "yes"),
]


@pytest.mark.parametrize(("name", "value"), BAD_REWARD, ids=[f"{n}={v!r}" for n, v in BAD_REWARD])
def test_bad_reward_value(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name):
        RewardConfig(**{name: value})  # type: ignore[arg-type]


def test_grid_must_contain_the_starts() -> None:
    scen = ScenarioConfig(start_positions_m=((-600.0, 0.0), (0.0, 0.0)))
    with pytest.raises(ValueError, match=r"region_m.*start_positions_m\[0\]"):
        check_compatible(scen, EstimatorConfig())
    with pytest.raises(ValueError, match="region_m"):
        gym.make("rigid_env/RSSLocalization-v0", start_positions_m=((-600.0, 0.0), (0.0, 0.0)))


def test_uniform_target_region_must_fit_the_grid() -> None:
    scen = ScenarioConfig(target_sampling="uniform", target_region_m=(-900.0, 0.0, 0.0, 10.0))
    with pytest.raises(ValueError, match="target_region_m"):
        check_compatible(scen, EstimatorConfig())


def test_unknown_keyword_is_a_type_error() -> None:
    with pytest.raises(TypeError):
        ScenarioConfig(num_uav=3)  # type: ignore[call-arg]
    with pytest.raises(TypeError, match="num_uav"):
        gym.make("rigid_env/RSSLocalization-v0", num_uav=3)


def test_overrides_apply_on_top_of_a_passed_config() -> None:
    base = ScenarioConfig(num_uavs=3, shadowing_std_db=2.0)
    env = gym.make("rigid_env/RSSLocalization-v0", config=base, shadowing_std_db=8.0)
    cfg = env.unwrapped.config  # type: ignore[attr-defined]
    assert cfg == dataclasses.replace(base, shadowing_std_db=8.0)
    assert env.action_space.shape == (3,)


@pytest.mark.parametrize("s0", [500.0, 501.0, 2000.0])
def test_reference_distance_must_lie_below_the_grid_half_width(s0: float) -> None:
    # the observation's RSS feature divides by log10(L / s0): NaN at s0 = L, sign flip beyond
    with pytest.raises(ValueError, match=r"reference_distance_m .*L=500 m.*got " + repr(s0)):
        check_compatible(ScenarioConfig(reference_distance_m=s0), EstimatorConfig())
    with pytest.raises(ValueError, match="reference_distance_m"):
        rigid_env.RSSLocalizationEnv(reference_distance_m=s0)
    check_compatible(ScenarioConfig(reference_distance_m=499.0), EstimatorConfig())


def test_fixed_target_must_lie_on_the_grid() -> None:
    with pytest.raises(ValueError, match=r"target_position_m.*\(2000.0, 0.0\)"):
        check_compatible(ScenarioConfig(target_position_m=(2000.0, 0.0)), EstimatorConfig())
    with pytest.raises(ValueError, match="target_position_m"):
        rigid_env.RSSLocalizationEnv(target_position_m=(2000.0, 0.0))
    # a uniform target ignores target_position_m
    check_compatible(
        ScenarioConfig(target_position_m=(2000.0, 0.0), target_sampling="uniform"),
        EstimatorConfig(),
    )
    check_compatible(ScenarioConfig(target_position_m=(500.0, -500.0)), EstimatorConfig())


def test_estimator_for_resolves_the_search_region_only_when_not_given() -> None:
    from rigid_env.core.config import EstimatorConfig, ScenarioConfig, estimator_for

    box = (-100.0, 300.0, -50.0, 150.0)
    search = ScenarioConfig(
        target_sampling="uniform", target_region_m=box, num_uavs=1, start_positions_m=((0.0, 0.0),)
    )
    assert estimator_for(search).region_m == box
    # a start outside the target region widens the grid to hold it (check_compatible's rule)
    off = dataclasses.replace(search, num_uavs=2, start_positions_m=((-125.0, 0.0), (0.0, 200.0)))
    assert estimator_for(off).region_m == (-125.0, 300.0, -50.0, 200.0)
    assert estimator_for(search, {"grid_spacing_m": 10.0}).grid_spacing_m == 10.0
    assert estimator_for(search, {"grid_spacing_m": 10.0}).region_m == box
    given = (-400.0, 400.0, -400.0, 400.0)
    assert estimator_for(search, {"region_m": [-400, 400, -400, 400]}).region_m == given
    assert estimator_for(search, EstimatorConfig()) == EstimatorConfig()  # an instance is kept
    assert estimator_for(ScenarioConfig()) == EstimatorConfig()  # a fixed target: the default
    with pytest.raises(TypeError, match="estimator must be a EstimatorConfig"):
        estimator_for(search, 3)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="unexpected keyword argument 'spacing'"):
        estimator_for(search, {"spacing": 3})
