"""The reward's accuracy term (``RewardConfig.w_accuracy``, ``accuracy_scale_m``; issue 21).

``- w_accuracy log1p(e_t / accuracy_scale_m)`` every epoch, ``e_t`` the estimate's true error:
off by default, bit for bit (the Gymnasium env, the batched env and PettingZoo against a default
env with the same seed and actions, and the reward the sum the kernel computed before the term:
``shaping + w_success [success] - w_time``); on, the reward differs from the same rollout
without it by exactly the term, computed from the info's ``error_m`` at every step; bad values
refused naming the field; the CLI options; the task return leaves it out.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import rigid_env
from rigid_env import ENV_ID
from rigid_env.cli import build_parser
from rigid_env.core.config import MAX_WEIGHT, REWARD_KINDS, RewardConfig, ScenarioConfig
from rigid_env.core.config import EstimatorConfig as _Est
from rigid_env.core.info import INFO_KEYS, REWARD_TERMS, TASK_TERMS
from rigid_env.core.stages import stage_params

SEARCH = "rigid_env/RSSSearch-v0"
STEPS = 40
KW: dict[str, Any] = {"horizon_epochs": 25, "terminate_on_success": True}
"""Short episodes that end on success: the terminal step and (batched env) autoresets too."""


def _term(error_m: float, w: float, scale: float) -> float:
    return -w * math.log1p(error_m / scale)


def _gym_rollout(reward: dict[str, Any] | None, seed: int, actions: np.ndarray) -> list[tuple]:
    env = gym.make(SEARCH, reward=reward, **KW)
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, False, False, info)]
    for a in actions:
        obs, r, te, tr, info = env.step(a)
        out.append((obs, r, te, tr, info))
        if te or tr:
            obs, info = env.reset()
            out.append((obs, 0.0, False, False, info))
    env.close()
    return out


def _assert_infos_equal(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert tuple(a) == tuple(b) == INFO_KEYS
    for k in INFO_KEYS:
        np.testing.assert_array_equal(a[k], b[k])


def _actions(n: int, *shape: int) -> np.ndarray:
    return np.random.default_rng(3).integers(0, 41, size=(n, *shape))


# ---------------------------------------------------------------- off by default, bit for bit
@pytest.mark.parametrize("kind", REWARD_KINDS)
def test_gym_default_is_off_bit_for_bit(kind: str) -> None:
    actions = _actions(STEPS, 2)
    base = _gym_rollout({"kind": kind}, 5, actions)
    zero = _gym_rollout({"kind": kind, "w_accuracy": 0.0, "accuracy_scale_m": 17.0}, 5, actions)
    assert len(base) == len(zero) > STEPS
    for (o0, r0, te0, tr0, i0), (o1, r1, te1, tr1, i1) in zip(base, zero, strict=True):
        np.testing.assert_array_equal(o0, o1)
        assert (r0, te0, tr0) == (r1, te1, tr1)
        _assert_infos_equal(i0, i1)
        assert i1["reward_accuracy"] == 0.0
        # the reward as the kernel summed it before the term, exactly (no rounding slack)
        assert r1 == i1["reward_shaping"] + i1["reward_success"] + i1["reward_time"]


def test_vector_env_default_is_off_bit_for_bit() -> None:
    n = 4
    actions = _actions(STEPS, n, 2)
    envs = [
        gym.make_vec(SEARCH, num_envs=n, vectorization_mode="vector_entry_point", reward=r, **KW)
        for r in (None, {"w_accuracy": 0.0})
    ]
    for e in envs:
        e.reset(seed=9)
    for a in actions:
        (o0, r0, te0, tr0, i0), (o1, r1, te1, tr1, i1) = (e.step(a) for e in envs)
        for x, y in ((o0, o1), (r0, r1), (te0, te1), (tr0, tr1)):
            np.testing.assert_array_equal(x, y)
        assert set(i0) == set(i1)
        for k in i0:
            np.testing.assert_array_equal(i0[k], i1[k])
        np.testing.assert_array_equal(i1["reward_accuracy"], 0.0)
        np.testing.assert_array_equal(
            r1, i1["reward_shaping"] + i1["reward_success"] + i1["reward_time"]
        )
    for e in envs:
        e.close()


def test_pettingzoo_default_is_off_bit_for_bit() -> None:
    actions = _actions(STEPS, 2)
    envs = [rigid_env.parallel_env(reward=r, **KW) for r in (None, {"w_accuracy": 0.0})]
    for e in envs:
        e.reset(seed=2)
    for a in actions:
        act = {f"uav_{i}": int(x) for i, x in enumerate(a)}
        (o0, r0, te0, tr0, i0), (o1, r1, te1, tr1, i1) = (e.step(act) for e in envs)
        assert (r0, te0, tr0) == (r1, te1, tr1)
        for agent in o0:
            np.testing.assert_array_equal(o0[agent], o1[agent])
            _assert_infos_equal(i0[agent], i1[agent])
            info = i1[agent]
            assert info["reward_accuracy"] == 0.0
            assert (
                r1[agent] == info["reward_shaping"] + info["reward_success"] + info["reward_time"]
            )
        if te1["uav_0"] or tr1["uav_0"]:
            for e in envs:
                e.reset()


def test_stage_params_carry_the_fields() -> None:
    rc = RewardConfig(w_accuracy=0.25, accuracy_scale_m=3.0)
    p = stage_params(ScenarioConfig(), _Est(), rc, terminate_on_success=False)[0]["reward"]
    assert (p["w_accuracy"], p["accuracy_scale_m"]) == (0.25, 3.0)
    d = stage_params(ScenarioConfig(), _Est(), RewardConfig(), terminate_on_success=False)
    assert (d[0]["reward"]["w_accuracy"], d[0]["reward"]["accuracy_scale_m"]) == (0.0, 5.0)


# ---------------------------------------------------------------- on: exactly the term
@pytest.mark.parametrize("kind", REWARD_KINDS)
@pytest.mark.parametrize(("w", "scale"), [(0.5, 5.0), (2.0, 12.0)])
def test_gym_reward_difference_is_the_term(kind: str, w: float, scale: float) -> None:
    actions = _actions(STEPS, 2)
    base = _gym_rollout({"kind": kind}, 5, actions)
    acc = _gym_rollout({"kind": kind, "w_accuracy": w, "accuracy_scale_m": scale}, 5, actions)
    assert len(base) == len(acc)
    stepped = 0
    for (o0, r0, te0, tr0, i0), (o1, r1, te1, tr1, i1) in zip(base, acc, strict=True):
        np.testing.assert_array_equal(o0, o1)  # the observation is unchanged
        assert (te0, tr0) == (te1, tr1)
        assert i1["error_m"] == i0["error_m"]
        for t in ("shaping", "success", "time"):
            assert i1[f"reward_{t}"] == i0[f"reward_{t}"]
        if i1["epoch"] == 0:  # a reset: no reward
            assert (r1, i1["reward_accuracy"]) == (0.0, 0.0)
            continue
        stepped += 1
        want = _term(float(i1["error_m"]), w, scale)
        assert i1["reward_accuracy"] == pytest.approx(want, rel=1e-14, abs=1e-15)
        assert r1 - r0 == pytest.approx(want, rel=1e-12, abs=1e-12)
        assert r1 == pytest.approx(sum(i1[f"reward_{t}"] for t in REWARD_TERMS), abs=1e-12)
        assert i1["reward_accuracy"] < 0.0 or i1["error_m"] == 0.0
    assert stepped == STEPS


def test_vector_env_reward_difference_is_the_term() -> None:
    n, w, scale = 5, 0.7, 4.0
    actions = _actions(STEPS, n, 2)
    envs = [
        gym.make_vec(SEARCH, num_envs=n, vectorization_mode="vector_entry_point", reward=r, **KW)
        for r in (None, {"w_accuracy": w, "accuracy_scale_m": scale})
    ]
    for e in envs:
        e.reset(seed=4)
    resets = 0
    for a in actions:
        (_, r0, _, _, i0), (_, r1, _, _, i1) = (e.step(a) for e in envs)
        np.testing.assert_array_equal(i1["error_m"], i0["error_m"])
        fresh = i1["epoch"] == 0  # NEXT_STEP autoreset: this step reset the sub-env
        resets += int(fresh.sum())
        want = np.where(fresh, 0.0, -w * np.log1p(i1["error_m"] / scale))
        np.testing.assert_allclose(i1["reward_accuracy"], want, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(r1 - r0, want, rtol=1e-12, atol=1e-12)
        total = sum(i1[f"reward_{t}"] for t in REWARD_TERMS)
        np.testing.assert_allclose(r1, total, rtol=0, atol=1e-12)
    assert resets > 0
    for e in envs:
        e.close()


def test_pettingzoo_reward_difference_is_the_term() -> None:
    w, scale = 1.5, 5.0
    actions = _actions(STEPS, 2)
    envs = [
        rigid_env.parallel_env(reward=r, **KW)
        for r in (None, {"w_accuracy": w, "accuracy_scale_m": scale})
    ]
    for e in envs:
        e.reset(seed=2)
    for a in actions:
        act = {f"uav_{i}": int(x) for i, x in enumerate(a)}
        (_, r0, te0, tr0, i0), (_, r1, te1, tr1, i1) = (e.step(act) for e in envs)
        assert (te0, tr0) == (te1, tr1)
        for agent in r1:  # the team reward: every agent's is the same
            info = i1[agent]
            assert info["error_m"] == i0[agent]["error_m"]
            want = _term(float(info["error_m"]), w, scale)
            assert info["reward_accuracy"] == pytest.approx(want, rel=1e-14, abs=1e-15)
            assert r1[agent] - r0[agent] == pytest.approx(want, rel=1e-12, abs=1e-12)
            total = sum(info[f"reward_{t}"] for t in REWARD_TERMS)
            assert r1[agent] == pytest.approx(total, abs=1e-12)
        if te1["uav_0"] or tr1["uav_0"]:
            for e in envs:
                e.reset()


def test_the_documented_costs() -> None:
    """At the default scale 8 m costs 0.96 w per epoch, 0.5 m 0.095 w (docs/method.md)."""
    env = rigid_env.RSSLocalizationEnv(reward={"w_accuracy": 1.0})
    assert env.unwrapped.sim.reward_config.accuracy_scale_m == 5.0
    assert _term(8.0, 1.0, 5.0) == pytest.approx(-0.96, abs=5e-3)
    assert _term(0.5, 1.0, 5.0) == pytest.approx(-0.095, abs=5e-4)


# ---------------------------------------------------------------- the task return
def test_task_return_leaves_the_accuracy_term_out() -> None:
    """The task return (curves.csv) is the success and time terms, with or without the term."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("torchrl", reason="TorchRL is not installed (extra: marl)")
    from collections import deque

    from rigid_env.agents.marl import _episode_stats
    from rigid_env.torchrl import GROUP, RSSMultiAgentEnv

    assert TASK_TERMS == ("success", "time")
    env = RSSMultiAgentEnv(
        "rigid_env/RSSSearchTeam-v0", num_envs=2, horizon_epochs=4, reward={"w_accuracy": 1.0}
    )
    env.set_seed(0)
    td = env.rollout(8, break_when_any_done=False)  # two episodes per sub-env
    nxt = td["next"]
    info = nxt["info"]
    assert set(INFO_KEYS) <= set(info.keys())
    acc = info["reward_accuracy"].double()
    assert bool((acc < 0.0).all())
    want = -torch.log1p(info["error_m"].double() / 5.0)
    torch.testing.assert_close(acc, want, rtol=1e-12, atol=1e-12)
    total = sum(info[f"reward_{t}"].double() for t in REWARD_TERMS)
    team = nxt[GROUP, "reward"][..., 0, 0].double()
    torch.testing.assert_close(team, total, rtol=0, atol=1e-6)  # the reward spec is float32
    window: deque = deque()
    ended = _episode_stats(td, np.zeros(2), np.zeros(2), window)
    assert ended == 4  # each sub-env ends at steps 3 and 7, in this order
    task = (info["reward_success"] + info["reward_time"]).double().numpy()
    ret = team.numpy()
    for (b, t0), (r, tk, *_) in zip(((0, 0), (1, 0), (0, 4), (1, 4)), window, strict=True):
        assert tk == pytest.approx(task[b, t0 : t0 + 4].sum(), abs=1e-12)
        assert r == pytest.approx(ret[b, t0 : t0 + 4].sum(), abs=1e-9)
        rest = (info["reward_shaping"] + info["reward_accuracy"]).double().numpy()
        assert r - tk == pytest.approx(rest[b, t0 : t0 + 4].sum(), abs=1e-5)  # float32 rewards
    env.close()


# ---------------------------------------------------------------- validation, CLI
@pytest.mark.parametrize(
    ("field", "value", "why"),
    [
        ("w_accuracy", -0.1, ">= 0"),
        ("w_accuracy", MAX_WEIGHT * 2, "at most"),
        ("w_accuracy", float("nan"), "finite"),
        ("w_accuracy", float("inf"), "finite"),
        ("w_accuracy", "1", "real number"),
        ("w_accuracy", True, "real number"),
        ("accuracy_scale_m", 0.0, "must lie in"),
        ("accuracy_scale_m", -5.0, "must lie in"),
        ("accuracy_scale_m", 1e-4, "must lie in"),
        ("accuracy_scale_m", 2e4, "must lie in"),
        ("accuracy_scale_m", float("nan"), "finite"),
        ("accuracy_scale_m", None, "real number"),
    ],
)
def test_bad_values_are_refused_naming_the_field(field: str, value: object, why: str) -> None:
    with pytest.raises(ValueError, match=f"^{field} .*{why}.*got {value!r}"):
        RewardConfig(**{field: value})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=f"^{field} "):
        gym.make(ENV_ID, reward={field: value})


def test_bounds_are_accepted() -> None:
    for w in (0.0, 1e-9, MAX_WEIGHT):
        assert RewardConfig(w_accuracy=w).w_accuracy == w
    for s in (1e-3, 1e4):
        assert RewardConfig(accuracy_scale_m=s).accuracy_scale_m == s
    assert type(RewardConfig(w_accuracy=np.float32(0.5)).w_accuracy) is float


def test_cli_options(capsys: pytest.CaptureFixture[str]) -> None:
    ns = build_parser().parse_args(
        ["train", "--reward-w-accuracy", "0.3", "--reward-accuracy-scale-m", "2.5"]
    )
    assert (ns.reward_w_accuracy, ns.reward_accuracy_scale_m) == (0.3, 2.5)
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--reward-w-accuracy" in text and "--reward-accuracy-scale-m" in text
    # each option's help is its field's docstring and default
    assert "--reward-w-accuracy REWARD_W_ACCURACY weight of the per-epoch accuracy term" in text
    assert "turns it off, bit for bit (default: 0.0)" in text
    assert "--reward-accuracy-scale-m REWARD_ACCURACY_SCALE_M [m] the accuracy term's scale" in text
    assert "in [1e-3, 1e4] (default: 5.0)" in text
