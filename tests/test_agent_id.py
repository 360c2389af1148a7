"""The agent-identity option of the per-agent observations (ObservationConfig.agent_id)."""

from __future__ import annotations

import numpy as np
import pytest

from rigid_env.agents.observation import observation_from_state
from rigid_env.core.config import ObservationConfig, ScenarioConfig, estimator_for
from rigid_env.core.observation import agent_id_features, agent_obs_bounds, agent_obs_size
from rigid_env.envs.pettingzoo_env import RSSLocalizationParallelEnv

TEAM = ScenarioConfig(num_uavs=4, horizon_epochs=6)
KINDS = ["none", "onehot", "index"]


def test_identity_features_by_hand() -> None:
    np.testing.assert_array_equal(
        agent_id_features(3, ObservationConfig(agent_id="onehot")), np.eye(3)
    )
    ids = agent_id_features(4, ObservationConfig(agent_id="index"))
    np.testing.assert_allclose(ids[:, 0], [0.0, 1 / 3, 2 / 3, 1.0], rtol=1e-7)
    assert agent_id_features(1, ObservationConfig(agent_id="index")).tolist() == [[0.0]]
    assert agent_id_features(4, ObservationConfig()).shape == (4, 0)
    for kind, extra in (("none", 0), ("onehot", 4), ("index", 1)):
        cfg = ObservationConfig(agent_id=kind)  # type: ignore[arg-type]
        assert agent_obs_size(4, cfg) == 6 * 4 + 7 + extra
        lo, hi = agent_obs_bounds(4, cfg)
        assert lo.shape == hi.shape == (agent_obs_size(4, cfg),) and lo.dtype == np.float32


def test_bad_agent_id_names_the_field() -> None:
    with pytest.raises(ValueError, match="agent_id must be one of"):
        ObservationConfig(agent_id="name")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="agent_id"):
        RSSLocalizationParallelEnv(TEAM, agent_id="one-hot")  # type: ignore[arg-type]


@pytest.mark.parametrize("observation", ["vector", "likelihood"])
@pytest.mark.parametrize("kind", KINDS)
def test_parallel_env_appends_the_identity(kind: str, observation: str) -> None:
    """The identity follows the unchanged view; the state and every other value are as without
    it, for several steps; the observations lie in their spaces."""
    base = RSSLocalizationParallelEnv(TEAM, observation=observation)  # type: ignore[arg-type]
    env = RSSLocalizationParallelEnv(TEAM, observation=observation, agent_id=kind)  # type: ignore[arg-type]
    cfg = env.observation_config
    ids = agent_id_features(4, cfg)
    ob, _ = base.reset(seed=3)
    oe, _ = env.reset(seed=3)
    d = base.observation_space("uav_0").shape[0]
    assert env.observation_space("uav_0").shape == (d + ids.shape[1],)
    assert env.state_space == base.state_space
    rng = np.random.default_rng(0)
    for _ in range(TEAM.horizon_epochs):
        np.testing.assert_array_equal(env.state(), base.state())
        for i, a in enumerate(env.possible_agents):
            np.testing.assert_array_equal(oe[a][:d], ob[a])
            np.testing.assert_array_equal(oe[a][d:], ids[i])
            assert env.observation_space(a).contains(oe[a])
        acts = {a: int(rng.integers(0, 41)) for a in env.possible_agents}
        ob, *_ = base.step(acts)
        oe, *_ = env.step(acts)


def test_onehot_tells_apart_the_uavs_of_one_base() -> None:
    """At reset the UAVs of one base have nearly the same view; with the one-hot id no two
    agent observations are closer than sqrt(2) (the id's own distance)."""
    env = RSSLocalizationParallelEnv(TEAM, agent_id="onehot")
    obs, _ = env.reset(seed=0)
    x = np.stack([obs[a] for a in env.possible_agents])
    gaps = [np.linalg.norm(x[i] - x[j]) for i in range(4) for j in range(i)]
    assert min(gaps) >= np.sqrt(2.0) - 1e-6


@pytest.mark.parametrize("kind", KINDS)
def test_observation_from_state_has_the_identity(kind: str) -> None:
    """A trained shared policy rebuilds the same per-agent observation from the state."""
    env = RSSLocalizationParallelEnv(TEAM, agent_id=kind)  # type: ignore[arg-type]
    obs, _ = env.reset(seed=1)
    est = estimator_for(TEAM)
    for _ in range(3):
        central, per_agent = observation_from_state(env.planner_state, est, env.observation_config)
        np.testing.assert_array_equal(central, env.state())
        for i, a in enumerate(env.possible_agents):
            np.testing.assert_array_equal(per_agent[i], obs[a])
        obs, *_ = env.step({a: 20 for a in env.possible_agents})


def test_simulation_agent_observations_are_batched() -> None:
    """Simulation.agent_observations (what every multi-agent view reads): episode b, agent i
    equals the single PettingZoo env of the same seed, for a batch."""
    from gymnasium.utils import seeding

    from rigid_env.core.simulation import build_simulation

    cfg = ObservationConfig(agent_id="onehot")
    sim = build_simulation(
        TEAM, {}, estimator=None, reward=None, terminate_on_success=False, render_mode=None,
        render_modes=(), batch=3, observation=cfg,
    )  # fmt: skip
    sim.reset(np.arange(3), [seeding.np_random(10 + b)[0] for b in range(3)])
    per = sim.agent_observations()
    assert per.shape == (3, 4, agent_obs_size(4, cfg)) and per.dtype == np.float32
    for b in range(3):
        env = RSSLocalizationParallelEnv(TEAM, agent_id="onehot")
        obs, _ = env.reset(seed=10 + b)
        for i, a in enumerate(env.possible_agents):
            np.testing.assert_array_equal(per[b, i], obs[a])
