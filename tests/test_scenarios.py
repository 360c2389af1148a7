"""The suite's registered scenarios and the oracle reference."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import rigid_env
from rigid_env import SCENARIOS
from rigid_env.evaluation.oracle import OraclePolicy

IDS = sorted(SCENARIOS)


@pytest.mark.parametrize("scenario_id", IDS)
def test_each_scenario_passes_the_checkers(scenario_id: str) -> None:
    env = gym.make(scenario_id, horizon_epochs=6)
    check_env(env.unwrapped, skip_render_check=True)
    penv = SCENARIOS[scenario_id].parallel_env(max_cycles=6)
    parallel_api_test(penv, num_cycles=8)


def test_scenarios_and_the_registry_agree() -> None:
    ours = {i for i in gym.registry if i.startswith("rigid_env/")}
    assert ours == set(SCENARIOS)
    for sid, sc in SCENARIOS.items():
        assert sc.id == sid and sc.tests and sc.title
        assert dict(gym.spec(sid).kwargs) == sc.registry_kwargs()
    assert SCENARIOS[rigid_env.ENV_ID].kwargs == {}  # the paper's scenario is the defaults


@pytest.mark.parametrize("scenario_id", IDS)
def test_a_scenario_round_trips_through_its_id_and_kwargs(scenario_id: str) -> None:
    sc = SCENARIOS[scenario_id]
    env = gym.make(scenario_id)
    assert env.unwrapped.config == sc.config()
    assert env.unwrapped.config == dataclasses.replace(rigid_env.ScenarioConfig(), **sc.kwargs)
    again = gym.make(EnvSpec.from_json(env.spec.to_json()))
    assert again.unwrapped.config == sc.config()
    assert sc.config().horizon_epochs == rigid_env.ScenarioConfig().horizon_epochs


def test_scenarios_differ_in_what_they_name() -> None:
    cfg = {sid: sc.config() for sid, sc in SCENARIOS.items()}
    assert cfg["rigid_env/RSSSearch-v0"].target_sampling == "uniform"
    assert cfg["rigid_env/RSSSearchHarsh-v0"].shadowing_std_db == 8.0
    assert cfg["rigid_env/RSSSearchTeam-v0"].num_uavs == 4
    starts = np.array(cfg["rigid_env/RSSSearchSeparated-v0"].starts())
    assert np.hypot(*(starts[1] - starts[0])) == pytest.approx(250.0)
    assert cfg["rigid_env/RSSSearchMismatch-v0"].path_loss_exponent_range == (1.5, 4.1)
    assert cfg["rigid_env/RSSSearchMismatch-v0"].path_loss_exponent == 2.0  # assumed
    assert cfg["rigid_env/RSSSearchMoving-v0"].target_motion == "random_walk"
    assert cfg["rigid_env/RSSSearchAltitude-v0"].uav_altitude_m == 60.0
    unknown = SCENARIOS["rigid_env/RSSSearchUnknownPower-v0"]
    assert cfg[unknown.id].tx_power_range_dbm == (-7.0, 13.0)
    assert unknown.estimator_config().power_unknown
    assert gym.make(unknown.id).unwrapped.sim.estimator_config.power_unknown
    exponent = SCENARIOS["rigid_env/RSSSearchUnknownExponent-v0"]
    assert cfg[exponent.id] == cfg["rigid_env/RSSSearchMismatch-v0"]  # its channel's episodes
    assert exponent.estimator_config().exponent_unknown
    assert not exponent.estimator_config().power_unknown
    assert gym.make(exponent.id).unwrapped.sim.estimator_config.exponent_unknown
    fitted = {unknown.id, exponent.id}
    assert not any(sc.estimator for sid, sc in SCENARIOS.items() if sid not in fitted)
    # every scenario differs from the others in its config or its estimator (the exponent's
    # config is the mismatch's)
    assert len({(c, SCENARIOS[sid].estimator_config()) for sid, c in cfg.items()}) == len(cfg)


def test_the_unknown_power_scenario_reaches_every_view() -> None:
    """The scenario's estimator (power unknown) in Gymnasium, PettingZoo, the batched env and
    the evaluation; a scenario field overridden resolves the region against the new config."""
    from rigid_env.evaluation import EvaluationConfig

    sid = "rigid_env/RSSSearchUnknownPower-v0"
    sc = SCENARIOS[sid]
    views = {
        "gym": gym.make(sid).unwrapped.sim,
        "pettingzoo": sc.parallel_env().sim,
        "vector": gym.make_vec(sid, num_envs=2, vectorization_mode="vector_entry_point").sim,
    }
    for name, sim in views.items():
        assert sim.estimator_config == sc.estimator_config(), name
        assert sim.estimator_config.transmit_power == "unknown", name
        assert sim.scenario.tx_power_range_dbm == (-7.0, 13.0), name
    assert EvaluationConfig(scenario=sc.config(), estimator=sc.estimator_config()).estimator == (
        sc.estimator_config()
    )
    small = (-150.0, 150.0, -150.0, 150.0)  # holds the UAVs' base at (-125, -125)
    penv = sc.parallel_env(target_region_m=small)
    assert penv.sim.estimator_config.region_m == small
    assert penv.sim.estimator_config.transmit_power == "unknown"


def test_the_oracle_is_not_a_planner() -> None:
    from rigid_env.baselines import available_policies, make_policy
    from rigid_env.core.state import PlannerState

    assert "oracle" not in available_policies()
    with pytest.raises(ValueError, match="oracle"):
        make_policy("oracle")
    fields = {f.name for f in dataclasses.fields(PlannerState)}
    assert not any("target" in f for f in fields), fields
    env = rigid_env.RSSLocalizationEnv()
    env.reset(seed=0)
    with pytest.raises(TypeError, match="act_privileged"):
        OraclePolicy().act(env.state)


def test_oracle_heads_for_the_target_within_the_turn_limit() -> None:
    offsets = np.radians(np.linspace(-20.0, 20.0, 41))
    pos = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    heading = np.array([0.0, 0.0, np.pi / 2])
    target = np.array([100.0, 100.0 * np.tan(np.radians(6.0))])  # 6 deg left of east
    got = OraclePolicy.actions(pos, heading, target, offsets, spread_m=0.0)
    assert got.tolist()[:2] == [26, 26]  # 1 deg grid, index 20 keeps the heading
    assert got[2] == 0  # heading north, target ~east: the largest right turn
    # a team of four splits up: aim points 100 m from the target at 45, 135, 225, 315 deg
    far = np.array([1000.0, 0.0])
    team = OraclePolicy.actions(np.zeros((4, 2)), np.zeros(4), far, offsets)
    assert len(set(team.tolist())) > 1
    two = OraclePolicy.actions(np.zeros((2, 2)), np.zeros(2), far, offsets)
    assert two.tolist() == [20, 20]  # a pair flies at the target itself
    env = gym.make("rigid_env/RSSSearch-v0")
    env.reset(seed=3)
    pol = OraclePolicy()
    d0 = np.hypot(*(env.unwrapped.sim.positions[0] - env.unwrapped.sim.target[0]).T)
    for _ in range(40):
        env.step(pol.act_privileged(env))
    d1 = np.hypot(*(env.unwrapped.sim.positions[0] - env.unwrapped.sim.target[0]).T)
    assert (d1 < np.minimum(d0, 30.0)).all()  # every UAV reached the target's neighbourhood


@pytest.mark.parametrize("scenario_id", IDS)
def test_a_scenario_estimator_searches_where_its_target_can_be(scenario_id: str) -> None:
    """Every view, the evaluation and training resolve the same search region: the target
    region when the target is drawn uniformly (the ML estimate under the scenario's prior),
    else the default; no estimate then leaves the region."""
    from rigid_env.core.config import EstimatorConfig, estimator_for
    from rigid_env.envs.vector_env import RSSLocalizationVectorEnv
    from rigid_env.evaluation import EvaluationConfig

    cfg = SCENARIOS[scenario_id].config()
    uniform = cfg.target_sampling == "uniform"
    want = cfg.target_region_m if uniform else EstimatorConfig().region_m
    env = gym.make(scenario_id, horizon_epochs=30)
    assert env.unwrapped.sim.estimator_config.region_m == want
    assert SCENARIOS[scenario_id].parallel_env().sim.estimator_config.region_m == want
    assert RSSLocalizationVectorEnv(2, config=cfg).sim.estimator_config.region_m == want
    assert EvaluationConfig(scenario=cfg).estimator.region_m == want
    assert estimator_for(cfg, {"grid_spacing_m": 25.0}).region_m == want
    # a region given is kept, as is an EstimatorConfig instance
    wide = (-600.0, 600.0, -600.0, 600.0)
    given = gym.make(scenario_id, estimator={"region_m": wide}).unwrapped.sim.estimator_config
    assert given.region_m == wide
    assert estimator_for(cfg, EstimatorConfig()).region_m == EstimatorConfig().region_m
    r = np.array(want)
    for seed in range(3):
        env.reset(seed=seed)
        for _ in range(30):
            *_, trunc, _ = env.step(env.action_space.sample())
            x, y = env.unwrapped.sim.estimate[0]
            assert r[0] <= x <= r[1] and r[2] <= y <= r[3]
            if trunc:
                break
