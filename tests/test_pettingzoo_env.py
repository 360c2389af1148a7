from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, seed_test

import rigid_env
from rigid_env.envs.gym_env import RSSLocalizationEnv


def test_parallel_api_test() -> None:
    parallel_api_test(rigid_env.parallel_env(), num_cycles=250)


def test_parallel_api_test_continuous_three_uavs() -> None:
    parallel_api_test(rigid_env.parallel_env(num_uavs=3, continuous_actions=True), num_cycles=50)


def test_aec_api_test() -> None:
    api_test(rigid_env.env(), num_cycles=250)


def test_seed_test() -> None:
    seed_test(rigid_env.env, num_cycles=50)


def test_max_cycles_test() -> None:
    max_cycles_test(rigid_env)


def test_agents_and_spaces() -> None:
    env = rigid_env.parallel_env(num_uavs=3)
    assert env.possible_agents == ["uav_0", "uav_1", "uav_2"]
    assert env.action_space("uav_1").n == 41
    assert env.observation_space("uav_0") is env.observation_space("uav_0")
    with pytest.raises(ValueError, match="uav_7"):
        env.action_space("uav_7")


def _run_parallel(seed: int, actions: np.ndarray, **kw: object) -> list:
    env = rigid_env.parallel_env(**kw)
    obs, infos = env.reset(seed=seed)
    out = [(obs, infos)]
    for a in actions:
        if not env.agents:
            out.append(env.reset())
            continue
        out.append(env.step({f"uav_{i}": int(a[i]) for i in range(len(a))}))
    return out


def _same(x: object, y: object) -> bool:
    if isinstance(x, dict):
        return isinstance(y, dict) and x.keys() == y.keys() and all(_same(x[k], y[k]) for k in x)
    if isinstance(x, (tuple, list)):
        return len(x) == len(y) and all(_same(a, b) for a, b in zip(x, y, strict=True))  # type: ignore[arg-type]
    if isinstance(x, np.ndarray):
        return np.array_equal(x, y)  # type: ignore[arg-type]
    return x == y


def test_determinism_over_many_steps() -> None:
    actions = np.random.default_rng(2).integers(0, 41, size=(130, 2))
    a = _run_parallel(9, actions, max_cycles=100)
    b = _run_parallel(9, actions, max_cycles=100)
    assert _same(a, b)
    c = _run_parallel(10, actions, max_cycles=100)
    assert not _same(a, c)


def test_same_simulation_as_the_gym_env() -> None:
    actions = np.random.default_rng(4).integers(0, 41, size=(60, 2))
    genv = RSSLocalizationEnv()
    penv = rigid_env.parallel_env()
    gobs, _ = genv.reset(seed=11)
    pobs, _ = penv.reset(seed=11)
    np.testing.assert_array_equal(penv.state(), gobs)
    for a in actions:
        gobs, gr, _, _, ginfo = genv.step(a)
        pobs, pr, _, _, pinfo = penv.step({"uav_0": int(a[0]), "uav_1": int(a[1])})
        np.testing.assert_array_equal(penv.state(), gobs)
        assert pr["uav_0"] == pr["uav_1"] == gr
        assert pinfo["uav_1"]["error_m"] == ginfo["error_m"]
    # each UAV sees its own block first
    np.testing.assert_array_equal(pobs["uav_0"], gobs)
    np.testing.assert_array_equal(pobs["uav_1"][:6], gobs[6:12])
    np.testing.assert_array_equal(pobs["uav_1"][6:12], gobs[:6])
    np.testing.assert_array_equal(pobs["uav_1"][12:], gobs[12:])


def test_bad_actions() -> None:
    env = rigid_env.parallel_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="missing"):
        env.step({"uav_0": 3})
    with pytest.raises(ValueError, match="action"):
        env.step({"uav_0": 3, "uav_1": 41})
    # True is not index 1, 2.0 is not index 2, "3" is not index 3
    for bad in (True, np.bool_(True), 2.0, "3"):
        with pytest.raises(TypeError, match=f"action of uav_1 must be an integer.*{bad!r}"):
            env.step({"uav_0": 3, "uav_1": bad})


def test_integer_actions_of_mixed_numpy_types() -> None:
    env = rigid_env.parallel_env()
    env.reset(seed=0)
    # int64 and uint64 together make a float64 array in numpy; both are integers
    env.step({"uav_0": np.int64(3), "uav_1": np.uint64(40)})
    assert env.agents
    env.step({"uav_0": np.array(3, dtype=np.uint8), "uav_1": 20})


def test_continuous_action_of_the_wrong_type() -> None:
    env = rigid_env.parallel_env(continuous_actions=True)
    env.reset(seed=0)
    for bad in ("0.5", True, np.array(["0.5"])):
        with pytest.raises(TypeError, match="action of uav_0 must be a number"):
            env.step({"uav_0": bad, "uav_1": 0.0})
    env.step({"uav_0": np.float32(0.5), "uav_1": np.array([-1.0])})
    with pytest.raises(TypeError, match="continuous_actions must be a bool, got 'no'"):
        rigid_env.parallel_env(continuous_actions="no")


def test_step_and_state_before_reset() -> None:
    env = rigid_env.parallel_env()
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"uav_0": 20, "uav_1": 20})
    with pytest.raises(RuntimeError, match="reset"):
        env.state()


def test_render_rgb_array() -> None:
    env = rigid_env.parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img is not None and img.shape[2] == 3
