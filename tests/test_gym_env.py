from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rigid_env
from rigid_env import ENV_ID, RewardConfig
from rigid_env.core.info import INFO_KEYS, reward_terms
from rigid_env.core.observation import obs_size


def _rollout(env: gym.Env, seed: int, actions: np.ndarray) -> list[tuple]:
    obs, info = env.reset(seed=seed)
    out: list[tuple] = [(obs.copy(), 0.0, False, False, _plain(info))]
    for a in actions:
        obs, r, te, tr, info = env.step(a)
        out.append((obs.copy(), r, te, tr, _plain(info)))
        if te or tr:
            obs, info = env.reset()
            out.append((obs.copy(), 0.0, False, False, _plain(info)))
    return out


def _plain(info: dict) -> dict:
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in info.items()}


def test_check_env_on_the_registered_id_with_render() -> None:
    env = gym.make(ENV_ID, render_mode="rgb_array")
    check_env(env.unwrapped)
    env.close()


def test_check_env_continuous_and_three_uavs() -> None:
    env = gym.make(ENV_ID, continuous_actions=True, num_uavs=3, render_mode="rgb_array")
    assert env.action_space.shape == (3,)
    check_env(env.unwrapped)


def test_make_without_import_syntax() -> None:
    env = gym.make("rigid_env:rigid_env/RSSLocalization-v0", num_uavs=3, shadowing_std_db=8.0)
    assert env.observation_space.shape == (obs_size(3),)
    assert env.unwrapped.config.shadowing_std_db == 8.0  # type: ignore[attr-defined]


def test_sb3_check_env() -> None:
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3_checker.check_env(rigid_env.RSSLocalizationEnv(), warn=True)


def test_determinism_over_many_steps_and_a_reset() -> None:
    actions = np.random.default_rng(5).integers(0, 41, size=(230, 2))
    a = _rollout(gym.make(ENV_ID, horizon_epochs=150), 123, actions)
    b = _rollout(gym.make(ENV_ID, horizon_epochs=150), 123, actions)
    assert len(a) == len(b) == 232
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:] == y[1:]
    c = _rollout(gym.make(ENV_ID, horizon_epochs=150), 124, actions)
    assert not all(np.array_equal(x[0], y[0]) for x, y in zip(a, c, strict=True))


def test_info_reward_terms_and_truncation() -> None:
    env = gym.make(ENV_ID, horizon_epochs=5)
    obs, info = env.reset(seed=0)
    assert tuple(info) == INFO_KEYS
    assert reward_terms(info) == {"shaping": 0.0, "success": 0.0, "time": 0.0, "accuracy": 0.0}
    assert env.observation_space.contains(obs)
    for t in range(1, 6):
        obs, r, te, tr, info = env.step(np.array([20, 20]))
        assert tuple(info) == INFO_KEYS
        terms = reward_terms(info)
        assert r == pytest.approx(sum(terms.values()))
        assert info["epoch"] == t
        assert tr == (t == 5) and te is False
        assert isinstance(te, bool) and isinstance(tr, bool)
    assert info["num_measurements"] == 12


def test_straight_actions_keep_heading_and_speed() -> None:
    env = rigid_env.RSSLocalizationEnv()
    env.reset(seed=0)
    p0 = env.state.positions.copy()
    env.step(np.array([20, 20]))
    np.testing.assert_allclose(env.state.positions - p0, [[5.0, 0.0], [5.0, 0.0]], atol=1e-12)
    env.step(np.array([40, 0]))  # +20 deg and -20 deg
    np.testing.assert_allclose(np.degrees(env.state.headings), [20.0, -20.0], atol=1e-9)


def test_terminate_on_success_and_search_time() -> None:
    # a noise-free channel and a target near the base: success comes quickly
    env = gym.make(
        ENV_ID, terminate_on_success=True, shadowing_std_db=0.0, target_position_m=(-60.0, -90.0)
    )
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(200):
        _, _, te, tr, info = env.step(rng.integers(0, 41, 2))
        if te or tr:
            break
    assert te and not tr
    assert info["success"] and info["error_m"] <= 50.0
    assert info["search_time_s"] == info["epoch"] * 1.0
    assert info["is_success"]
    assert info["reward_success"] == 1.0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([20, 20]))


def test_shaping_is_potential_based() -> None:
    env = rigid_env.RSSLocalizationEnv(reward=RewardConfig(gamma=0.9, w_success=0, w_time=0))
    env.reset(seed=3)
    phi = env.sim.potential[0]
    _, r, *_ = env.step(np.array([10, 30]))
    assert r == pytest.approx(0.9 * env.sim.potential[0] - phi)
    assert env.sim.potential[0] == pytest.approx(env.sim.sigma_k[0] / RewardConfig().rigidity_scale)
    assert env.sim.sigma_k[0] > 0.0


@pytest.mark.parametrize("terminate", [False, True])
def test_error_shaping_is_the_privileged_error_potential(terminate: bool) -> None:
    """kind="error": Phi = -log(1 + e / error_scale) of the estimate's true error (info's
    error_m), Phi(terminal) = 0, and the shaping telescopes over an episode."""
    rc = RewardConfig(kind="error", gamma=0.97, w_shaping=2.0, error_scale=30.0)
    env = rigid_env.RSSLocalizationEnv(
        reward=rc, target_sampling="uniform", terminate_on_success=terminate, horizon_epochs=80
    )
    _, info = env.reset(seed=4)

    def phi(e: float) -> float:
        return -math.log1p(e / 30.0)

    rng = np.random.default_rng(2)
    prev, total, disc, n = phi(info["error_m"]), 0.0, 1.0, 0
    first = prev
    assert env.sim.potential[0] == pytest.approx(prev, rel=1e-12)
    while True:
        _, r, te, tr, info = env.step(rng.integers(0, 41, 2))
        now = 0.0 if te else phi(info["error_m"])
        want = 2.0 * (0.97 * now - prev)
        assert info["reward_shaping"] == pytest.approx(want, rel=1e-12, abs=1e-12)
        assert r == pytest.approx(want + info["reward_success"] + info["reward_time"])
        assert info["reward_success"] == (1.0 if info["error_m"] <= 50.0 else 0.0)
        total += disc * info["reward_shaping"]
        disc *= 0.97
        prev = phi(info["error_m"])
        n += 1
        if te or tr:
            break
    # potential-based: the discounted shaping sums to gamma^n Phi(s_n) - Phi(s_0) (times w)
    last = 0.0 if te else prev
    assert total == pytest.approx(2.0 * (disc * last - first), rel=1e-9, abs=1e-9)
    assert te == terminate or tr
    assert first < -0.5  # the first estimate is far off: the potential has something to pay


@pytest.mark.parametrize("kind", ["sparse", "fim", "rigidity", "error"])
def test_reward_kinds(kind: str) -> None:
    env = rigid_env.RSSLocalizationEnv(reward=RewardConfig(kind=kind))  # type: ignore[arg-type]
    env.reset(seed=1)
    _, r, *_, info = env.step(np.array([20, 20]))
    assert np.isfinite(r)
    if kind == "sparse":
        assert info["reward_shaping"] == 0.0
    else:
        assert info["reward_shaping"] != 0.0


@pytest.mark.parametrize(
    "action",
    [np.array([41, 0]), np.array([-1, 0]), np.array([20])],
    ids=["too-large", "negative", "wrong-shape"],
)
def test_bad_action_is_a_clear_error(action: object) -> None:
    env = rigid_env.RSSLocalizationEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "action",
    [np.array([20.0, 20.0]), "left", np.array([True, False]), [True, 3]],
    ids=["float", "string", "bool", "bool-in-list"],
)
def test_action_of_the_wrong_type_is_a_type_error(action: object) -> None:
    env = rigid_env.RSSLocalizationEnv()
    env.reset(seed=0)
    with pytest.raises(TypeError, match=r"integer candidate indices|booleans"):
        env.step(action)  # type: ignore[arg-type]


def test_bad_continuous_action() -> None:
    env = rigid_env.RSSLocalizationEnv(continuous_actions=True)
    env.reset(seed=0)
    for bad in (np.array([1.5, 0.0]), np.array([np.nan, 0.0])):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    # text is not a number: "0.5" is refused, not read as 0.5
    with pytest.raises(TypeError, match=r"0\.5"):
        env.step(np.array(["0.5", "0"]))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "name", ["continuous_actions", "terminate_on_success", "render_likelihood"]
)
def test_flags_must_be_bools(name: str) -> None:
    # bool("no") is True: a string would silently switch the flag on
    with pytest.raises(TypeError, match=f"{name} must be a bool, got 'no'"):
        rigid_env.RSSLocalizationEnv(**{name: "no"})
    rigid_env.RSSLocalizationEnv(**{name: np.bool_(False)})  # numpy bools are bools


def test_step_and_state_before_reset() -> None:
    env = rigid_env.RSSLocalizationEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([20, 20]))
    with pytest.raises(RuntimeError, match="reset"):
        _ = env.state


def test_bad_render_mode() -> None:
    with pytest.raises(ValueError, match="render_mode"):
        rigid_env.RSSLocalizationEnv(render_mode="ansi")


def test_planner_state_is_read_only_and_hides_the_target() -> None:
    env = rigid_env.RSSLocalizationEnv(target_position_m=(12.0, 34.0))
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.array([20, 25]))
    s = env.state
    assert s.epoch == 3 and s.num_measurements == 8
    assert s.measurement_positions.shape == (8, 2)
    np.testing.assert_array_equal(s.measurement_uav, [0, 1] * 4)
    np.testing.assert_array_equal(s.measurement_epoch, [0, 0, 1, 1, 2, 2, 3, 3])
    np.testing.assert_array_equal(s.measurement_positions[-2:], s.positions)
    with pytest.raises(ValueError):
        s.positions[0, 0] = 1.0
    with pytest.raises(AttributeError):
        s.epoch = 5  # type: ignore[misc]
    names = set(vars(s))
    assert not any("target" in n for n in names)
    assert s.candidate_positions(0).shape == (41, 2)
    np.testing.assert_allclose(s.candidate_positions(0)[20], s.positions[0] + [5.0, 0.0], atol=1e-9)


def test_render_rgb_array_with_likelihood() -> None:
    env = rigid_env.RSSLocalizationEnv(render_mode="rgb_array", render_likelihood=True)
    env.reset(seed=0)
    env.step(np.array([20, 20]))
    img = env.render()
    assert img is not None and img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    assert img.std() > 0  # something was drawn
    env.close()
