"""The ecosystem's conventions that RL libraries rely on (issue 13): fixed info keys in every
view, Python's unexpected-keyword TypeError, configs as dicts (spec JSON round trip), the
batched env's autoreset modes, PettingZoo's space dicts, the CLI's --version."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec
from gymnasium.vector import AutoresetMode

import rigid_env
from rigid_env import ENV_ID, RewardConfig, ScenarioConfig
from rigid_env.core.info import INFO_KEYS, reward_terms
from rigid_env.envs.vector_env import RSSLocalizationVectorEnv

VECTOR_KEYS = set(INFO_KEYS) | {"_" + k for k in INFO_KEYS}


def _check_values(info: dict[str, object]) -> None:
    for k in INFO_KEYS:
        v = info[k]
        assert isinstance(v, (np.generic, np.ndarray)), (k, type(v))  # a dtype (TorchRL)
    assert np.shape(info["estimate"]) == (2,)


def test_gym_info_keys_equal_at_reset_and_step() -> None:
    env = gym.make(ENV_ID, horizon_epochs=4, terminate_on_success=False)
    _, info = env.reset(seed=0)
    assert tuple(info) == INFO_KEYS
    _check_values(info)
    assert np.isinf(info["search_time_s"]) and not info["is_success"]
    done = False
    while not done:
        _, r, te, tr, info = env.step(env.action_space.sample())
        assert tuple(info) == INFO_KEYS
        _check_values(info)
        assert float(r) == pytest.approx(sum(reward_terms(info).values()))
        done = te or tr


def test_pettingzoo_info_keys_equal_at_reset_and_step() -> None:
    penv = rigid_env.parallel_env(horizon_epochs=3)
    _, infos = penv.reset(seed=0)
    assert all(tuple(i) == INFO_KEYS for i in infos.values())
    while penv.agents:
        acts = {a: penv.action_space(a).sample() for a in penv.agents}
        _, _, _, _, infos = penv.step(acts)
        assert all(tuple(i) == INFO_KEYS for i in infos.values())
    aec = rigid_env.env(horizon_epochs=2)
    aec.reset(seed=0)
    for _agent in aec.agent_iter():
        *_, term, trunc, info = aec.last()
        assert tuple(info) == INFO_KEYS
        aec.step(None if term or trunc else 20)


def test_pettingzoo_space_dicts() -> None:
    penv = rigid_env.parallel_env(num_uavs=3)
    assert list(penv.observation_spaces) == penv.possible_agents
    for a in penv.possible_agents:
        assert penv.observation_spaces[a] is penv.observation_space(a)
        assert penv.action_spaces[a] is penv.action_space(a)


@pytest.mark.parametrize("mode", list(AutoresetMode), ids=lambda m: m.value)
def test_vector_info_keys_equal_at_reset_and_step(mode: AutoresetMode) -> None:
    n = 3
    env = RSSLocalizationVectorEnv(n, horizon_epochs=3, autoreset_mode=mode)
    assert env.metadata["autoreset_mode"] == mode == env.autoreset_mode
    assert env.metadata["render_fps"] == 10
    _, info = env.reset(seed=0)
    assert set(info) == VECTOR_KEYS
    assert info["estimate"].shape == (n, 2)
    for t in range(6):
        if mode == AutoresetMode.DISABLED and t == 3:
            with pytest.raises(RuntimeError, match="reset_mask"):
                env.step(np.full((n, 2), 20))
            mask = np.array([True, True, False])
            _, info = env.reset(options={"reset_mask": mask})
            assert set(info) == VECTOR_KEYS
            np.testing.assert_array_equal(info["_epoch"], mask)
            np.testing.assert_array_equal(info["epoch"], [0, 0, 3])
            with pytest.raises(RuntimeError, match="reset_mask"):
                env.step(np.full((n, 2), 20))  # sub-env 2 still ended
            _, info = env.reset(options={"reset_mask": ~mask})
        _, _, te, tr, info = env.step(np.full((n, 2), 20))
        keys = set(info)
        if mode == AutoresetMode.SAME_STEP and t % 3 == 2:
            assert (te | tr).all()
            assert keys == VECTOR_KEYS | {"final_obs", "_final_obs", "final_info", "_final_info"}
            np.testing.assert_array_equal(info["final_info"]["epoch"], [3, 3, 3])
            np.testing.assert_array_equal(info["epoch"], [0, 0, 0])  # already reset
            assert info["final_obs"][0].shape == env.single_observation_space.shape
        else:
            assert keys == VECTOR_KEYS
    env.close()


def test_same_step_matches_next_step_without_the_reset_steps() -> None:
    kw = {"horizon_epochs": 4, "num_envs": 2}
    a = RSSLocalizationVectorEnv(**kw, autoreset_mode="NextStep")
    b = RSSLocalizationVectorEnv(**kw, autoreset_mode="SameStep")
    a.reset(seed=5)
    b.reset(seed=5)
    act = np.full((2, 2), 25)
    same_step_obs = []
    for _ in range(4):
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        np.testing.assert_array_equal(ra, rb)
        same_step_obs.append(ob)
    oa, ra, *_ = a.step(act)  # NEXT_STEP's reset step: the reset obs SAME_STEP gave at once
    np.testing.assert_array_equal(oa, same_step_obs[-1])
    assert (ra == 0).all()


def test_bad_autoreset_mode() -> None:
    with pytest.raises(ValueError, match="autoreset_mode"):
        RSSLocalizationVectorEnv(2, autoreset_mode="sometimes")


@pytest.mark.parametrize(
    "make",
    [
        lambda **kw: gym.make(ENV_ID, **kw),
        lambda **kw: rigid_env.RSSLocalizationEnv(**kw),
        lambda **kw: rigid_env.parallel_env(**kw),
        lambda **kw: RSSLocalizationVectorEnv(2, **kw),
    ],
    ids=["gym.make", "gym", "pettingzoo", "vector"],
)
def test_unknown_keyword_is_the_standard_type_error(make) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(TypeError, match="got an unexpected keyword argument 'frameskip'"):
        make(frameskip=4)
    with pytest.raises(TypeError, match="unexpected keyword argument 'w_tim'"):
        make(reward={"w_tim": 1.0})
    with pytest.raises(ValueError, match="w_time must be >= 0"):
        make(reward={"w_time": -1.0})
    with pytest.raises(ValueError, match="num_uavs must be >= 1"):
        make(config={"num_uavs": 0})


def test_configs_as_dicts_equal_the_dataclasses() -> None:
    cfg = ScenarioConfig(num_uavs=3, start_positions_m=((0, 0), (5, 0), (0, 5)))
    rew = RewardConfig(w_time=0.02)
    a = rigid_env.RSSLocalizationEnv(cfg, reward=rew)
    b = rigid_env.RSSLocalizationEnv(
        dataclasses.asdict(cfg), reward=dataclasses.asdict(rew), estimator={"grid_spacing_m": 20}
    )
    assert a.config == b.config and a.sim.reward_config == b.sim.reward_config


def test_spec_json_round_trip() -> None:
    cfg = ScenarioConfig(num_uavs=3, horizon_epochs=7)
    env = gym.make(ENV_ID, config=cfg, reward=RewardConfig(kind="fim"), estimator=None)
    again = gym.make(EnvSpec.from_json(env.spec.to_json()))
    assert again.unwrapped.config == cfg
    assert again.unwrapped.sim.reward_config == RewardConfig(kind="fim")
    o1, _ = env.reset(seed=3)
    o2, _ = again.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)


def test_cli_version(capsys: pytest.CaptureFixture[str]) -> None:
    from rigid_env.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"rigid-env {rigid_env.__version__}"


def test_cli_train_without_the_rl_extra(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path
) -> None:  # type: ignore[no-untyped-def]
    from rigid_env import cli

    monkeypatch.setattr(cli, "_missing_rl_packages", lambda: ["stable-baselines3"])
    code = cli.main(["train", "--out", str(tmp_path / "run")])
    assert code == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert "needs the rl extra" in err and "pip install" in err and "Traceback" not in err


def test_single_episode_info_is_the_batched_row() -> None:
    """Simulation.info (the scalar path of the single envs) equals info_arrays' row: the same
    keys in the same order, the same numpy types and values, at reset and after steps."""
    import numpy as np

    from rigid_env.core.info import REWARD_TERMS
    from rigid_env.envs.gym_env import RSSLocalizationEnv

    env = RSSLocalizationEnv(horizon_epochs=40)
    _, info = env.reset(seed=3)
    rng = np.random.default_rng(3)
    for t in range(41):
        terms = None if t == 0 else {k: np.array([info[f"reward_{k}"]]) for k in REWARD_TERMS}
        row = env.sim.info_arrays(terms, np.array([0]))
        assert list(info) == list(row)
        for k, v in row.items():
            assert type(info[k]) is type(v[0]), k
            np.testing.assert_array_equal(info[k], v[0])
        if t < 40:
            _, _, _, _, info = env.step(rng.integers(0, 41, 2))
