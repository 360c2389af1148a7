"""rigid_env.agents.observation.observation_from_state reproduces the envs' observations exactly."""

from __future__ import annotations

import numpy as np
import pytest

from rigid_env.agents.observation import observation_from_state
from rigid_env.core.config import EstimatorConfig, RewardConfig, ScenarioConfig
from rigid_env.envs.gym_env import RSSLocalizationEnv
from rigid_env.envs.pettingzoo_env import RSSLocalizationParallelEnv

SCENARIOS = {
    "default-2uav": (ScenarioConfig(horizon_epochs=40), EstimatorConfig()),
    "3uav-uniform-small-region": (
        ScenarioConfig(
            num_uavs=3,
            horizon_epochs=40,
            target_sampling="uniform",
            target_region_m=(-150.0, 150.0, -150.0, 150.0),
            tx_power_dbm=-2.0,
            path_loss_exponent=2.5,
        ),
        EstimatorConfig(region_m=(-300.0, 200.0, -250.0, 350.0), grid_spacing_m=25.0),
    ),
    "1uav-noise-free": (
        ScenarioConfig(num_uavs=1, horizon_epochs=40, shadowing_std_db=0.0),
        EstimatorConfig(),
    ),
}


@pytest.mark.parametrize("case", list(SCENARIOS), ids=list(SCENARIOS))
def test_equals_gym_observation_every_step(case: str) -> None:
    scenario, estimator = SCENARIOS[case]
    env = RSSLocalizationEnv(scenario, estimator=estimator, reward=RewardConfig(kind="sparse"))
    rng = np.random.default_rng(1)
    obs, _ = env.reset(seed=3)
    steps = 0
    while True:
        central, per_agent = observation_from_state(env.state, estimator)
        assert central.dtype == np.float32 and central.shape == obs.shape
        np.testing.assert_array_equal(central, obs)
        np.testing.assert_array_equal(per_agent, env.sim.agent_observations()[0])
        # turn hard so that headings, clipping and the covariance axes all move
        obs, _, term, trunc, _ = env.step(rng.integers(0, 41, size=scenario.num_uavs))
        steps += 1
        if term or trunc:
            break
    central, _ = observation_from_state(env.state, estimator)
    np.testing.assert_array_equal(central, obs)  # the final observation too
    assert steps == scenario.horizon_epochs


@pytest.mark.parametrize("case", list(SCENARIOS), ids=list(SCENARIOS))
def test_equals_parallel_observation_every_step(case: str) -> None:
    scenario, estimator = SCENARIOS[case]
    env = RSSLocalizationParallelEnv(
        scenario, estimator=estimator, reward=RewardConfig(kind="sparse")
    )
    rng = np.random.default_rng(2)
    obs, _ = env.reset(seed=4)
    agents = list(env.possible_agents)
    while True:
        central, per_agent = observation_from_state(env.planner_state, estimator)
        np.testing.assert_array_equal(central, env.state())
        for i, a in enumerate(agents):
            assert per_agent[i].dtype == obs[a].dtype
            np.testing.assert_array_equal(per_agent[i], obs[a])
        if not env.agents:
            break
        obs, *_ = env.step({a: int(rng.integers(0, 41)) for a in env.agents})


def test_own_block_first() -> None:
    env = RSSLocalizationEnv(num_uavs=3, horizon_epochs=5)
    env.reset(seed=0)
    env.step(np.array([0, 20, 40]))
    central, per_agent = observation_from_state(env.state)
    blocks = central[:18].reshape(3, 6)
    for i in range(3):
        np.testing.assert_array_equal(per_agent[i, :6], blocks[i])
        np.testing.assert_array_equal(per_agent[i, 6:12], blocks[(i + 1) % 3])
        np.testing.assert_array_equal(per_agent[i, 18:], central[18:])


def test_wrong_estimator_changes_the_observation() -> None:
    """The region is not in the state: passing another one must give another observation."""
    env = RSSLocalizationEnv(horizon_epochs=5)
    obs, _ = env.reset(seed=0)
    other = EstimatorConfig(region_m=(-800.0, 800.0, -800.0, 800.0))
    assert not np.array_equal(observation_from_state(env.state, other)[0], obs)
