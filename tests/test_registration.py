"""Issue 22 row 25: every scenario registered with its horizon as ``max_episode_steps``.

``gymnasium.wrappers.TimeAwareObservation(gym.make(id))`` raised "The environment must be
wrapped by a TimeLimit wrapper or the spec specify a max_episode_steps". The env still truncates
itself at ``horizon_epochs``; Gymnasium's TimeLimit, now added by ``gym.make``, cuts at the same
epoch, so nothing is cut twice and no result changes.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rigid_env
from rigid_env import SCENARIOS

IDS = sorted(SCENARIOS)


@pytest.mark.parametrize("scenario_id", IDS)
def test_the_registry_spec_holds_the_horizon(scenario_id: str) -> None:
    spec = gym.spec(scenario_id)
    assert spec.max_episode_steps == SCENARIOS[scenario_id].config().horizon_epochs == 200


def test_time_aware_observation_wraps_the_made_env() -> None:
    env = gym.wrappers.TimeAwareObservation(gym.make(rigid_env.ENV_ID))
    obs, _ = env.reset(seed=0)
    inner = env.env.observation_space.shape[0]  # type: ignore[union-attr]
    assert obs.shape == (inner + 1,)
    assert obs[-1] == 0.0
    obs, *_ = env.step(np.array([20, 20]))
    assert obs[-1] == 1.0  # TimeAwareObservation counts the steps: one step taken


def _rollout(env: gym.Env, steps: int) -> list[tuple[np.ndarray, float, bool, bool]]:
    obs, _ = env.reset(seed=3)
    out = [(obs, 0.0, False, False)]
    for t in range(steps):
        action = np.array([(7 * t) % 41, (3 * t + 5) % 41])
        obs, r, term, trunc, _ = env.step(action)
        out.append((obs, float(r), bool(term), bool(trunc)))
        if term or trunc:
            break
    return out


def test_the_time_limit_changes_no_result_and_cuts_once() -> None:
    wrapped = gym.make(rigid_env.ENV_ID)
    assert any(isinstance(w, gym.wrappers.TimeLimit) for w in _wrappers(wrapped))
    bare = gym.make(rigid_env.ENV_ID, max_episode_steps=-1)  # Gymnasium: no TimeLimit
    assert not any(isinstance(w, gym.wrappers.TimeLimit) for w in _wrappers(bare))
    a, b = _rollout(wrapped, 250), _rollout(bare, 250)
    assert len(a) == len(b) == 201  # 200 steps, then truncated
    for (oa, ra, ta, ua), (ob, rb, tb, ub) in zip(a, b, strict=True):
        np.testing.assert_array_equal(oa, ob)
        assert (ra, ta, ua) == (rb, tb, ub)
    assert [x[3] for x in a].count(True) == 1 and a[-1][3]


def test_a_shorter_horizon_is_the_envs_own_truncation() -> None:
    steps = _rollout(gym.make(rigid_env.ENV_ID, horizon_epochs=7), 50)
    assert len(steps) == 8 and steps[-1][3]


def test_a_longer_horizon_with_its_max_episode_steps() -> None:
    env = gym.make(rigid_env.ENV_ID, horizon_epochs=230, max_episode_steps=230)
    assert len(_rollout(env, 300)) == 231


def _wrappers(env: gym.Env) -> list[gym.Env]:
    out = [env]
    while isinstance(out[-1], gym.Wrapper):
        out.append(out[-1].env)
    return out


@pytest.mark.parametrize("scenario_id", IDS)
def test_check_env_passes_for_every_registered_env(scenario_id: str) -> None:
    # Gymnasium's checker takes the raw env (it warns on a wrapped one)
    check_env(gym.make(scenario_id, horizon_epochs=6).unwrapped, skip_render_check=True)


def test_the_spec_round_trips() -> None:
    env = gym.make(rigid_env.ENV_ID, horizon_epochs=9)
    again = gym.make(gym.envs.registration.EnvSpec.from_json(env.spec.to_json()))
    assert again.spec.max_episode_steps == 200
    assert len(_rollout(again, 50)) == 10


def test_the_vector_entry_point_takes_the_registered_limit() -> None:
    venv = gym.make_vec(rigid_env.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    assert venv.spec is not None and venv.spec.kwargs["max_episode_steps"] == 200
    venv.close()
    short = gym.make_vec(
        rigid_env.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", horizon_epochs=5
    )
    short.reset(seed=0)
    for _ in range(4):
        short.step(np.full((2, 2), 20))
    *_, trunc, _ = short.step(np.full((2, 2), 20))
    assert trunc.all()
    short.close()


def test_a_vector_limit_below_the_horizon_is_refused() -> None:
    with pytest.raises(ValueError, match=r"max_episode_steps=200 .* horizon_epochs=500"):
        gym.make_vec(
            rigid_env.ENV_ID,
            num_envs=2,
            vectorization_mode="vector_entry_point",
            horizon_epochs=500,
        )
    venv = gym.make_vec(
        rigid_env.ENV_ID,
        num_envs=2,
        vectorization_mode="vector_entry_point",
        horizon_epochs=500,
        max_episode_steps=500,
    )
    assert venv.unwrapped.config.horizon_epochs == 500  # type: ignore[attr-defined]
    venv.close()
    with pytest.raises(ValueError, match="max_episode_steps must be None or an integer >= 1"):
        rigid_env.envs.vector_env.RSSLocalizationVectorEnv(2, max_episode_steps=0)
