"""`rigid-env bench train`: PPO training throughput by VecEnv kind
(rigid_env.agents.bench_train)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

import torch  # stable-baselines3 brings it

from rigid_env.agents.bench_train import ROLLOUT, TEAM_ROLLOUT, TEAM_RUNNERS, run_train_bench
from rigid_env.agents.ppo import TrainConfig, make_vec_env
from rigid_env.core.config import EstimatorConfig, RewardConfig, ScenarioConfig


@pytest.mark.slow
def test_bench_writes_every_case_and_the_goal_ratio(tmp_path: Path) -> None:
    cases = [("dummy", 2), ("subproc", 2), ("batched", 4)]
    # the team entries have their own tests below (at the default sizes they train MAPPO,
    # IPPO and SB3 for minutes)
    res = run_train_bench(tmp_path, timesteps=ROLLOUT, cases=cases, team_cases=[])
    doc = json.loads((tmp_path / "train.json").read_text())
    assert doc["team"]["entries"] == []
    assert doc == json.loads(json.dumps(res))
    assert [(c["vec"], c["n_envs"]) for c in doc["cases"]] == cases
    for c in doc["cases"]:
        assert c["n_envs"] * c["n_steps"] == ROLLOUT and c["timesteps"] == ROLLOUT
        assert c["env_steps_per_s"] > 0
    goal = doc["goal_rigidity"]
    rates = {c["vec"]: c["env_steps_per_s"] for c in doc["cases"]}
    assert goal["batched_over_subproc"] == pytest.approx(rates["batched"] / rates["subproc"])
    assert goal["met"] == (goal["batched_over_subproc"] >= 3.0)
    assert (tmp_path / "train.png").stat().st_size > 10_000


@pytest.mark.slow
def test_bench_team_entries_and_their_goal(tmp_path: Path) -> None:
    """The two SB3 shared entries on the team of 4: the same env steps and PPO settings, the
    goal ratio of the batched kernel over the PettingZoo copies, the VecEnv-alone rates."""
    team = [
        ("sb3-shared-pettingzoo", 2),
        ("sb3-shared-batched", 2),
        ("sb3-shared-batched-b2048", 2),
    ]
    res = run_train_bench(tmp_path, cases=[], team_cases=team, team_timesteps=TEAM_ROLLOUT)
    doc = json.loads((tmp_path / "train.json").read_text())
    assert doc == json.loads(json.dumps(res))
    rows = doc["team"]["entries"]
    assert [(r["entry"], r["n_envs"]) for r in rows] == team
    assert doc["team"]["scenario"]["num_uavs"] == 4
    for r in rows:
        assert r["env_steps"] == TEAM_ROLLOUT and r["sb3_timesteps"] == 4 * TEAM_ROLLOUT
        assert r["n_envs"] * r["n_steps"] == TEAM_ROLLOUT
        batch = 2048 if r["entry"].endswith("b2048") else 256
        assert (r["batch_size"], r["n_epochs"]) == (batch, 10)
        assert r["env_steps_per_s"] > 0 and r["vecenv_env_steps_per_s"] > r["env_steps_per_s"]
        # the update alone is part of the training wall time: its bound lies above the rate
        assert 0 < r["update_s"] < r["wall_s"]
        assert r["update_bound_env_steps_per_s"] > r["env_steps_per_s"]
    goal = doc["goal_sb3_shared"]
    assert goal["update_bound_env_steps_per_s"] == pytest.approx(
        rows[1]["update_bound_env_steps_per_s"]
    )
    assert goal["variant_batch_size"] == 2048
    assert goal["variant_over_pettingzoo"] == pytest.approx(
        rows[2]["env_steps_per_s"] / rows[0]["env_steps_per_s"]
    )
    assert goal["batched_over_pettingzoo"] == pytest.approx(
        rows[1]["env_steps_per_s"] / rows[0]["env_steps_per_s"]
    )
    assert goal["met"] == (goal["batched_over_pettingzoo"] >= 3.0)
    assert (tmp_path / "train.png").stat().st_size > 10_000


def test_bench_marl_entries_and_their_goals(tmp_path: Path) -> None:
    """MAPPO, IPPO and the two batched envs alone, with their goals (tiny sizes)."""
    import rigid_env.agents.bench_train as bt

    pytest.importorskip("torchrl")
    team = [("gym-vector-alone", 4), ("marl-env-alone", 4), ("mappo", 4), ("ippo", 4)]
    team += [("mappo-torch2", 4), ("mappo-e4-torch2", 4)]
    threads = torch.get_num_threads()
    res = run_train_bench(tmp_path, cases=[], team_cases=team, team_timesteps=TEAM_ROLLOUT)
    rows = {r["entry"]: r for r in res["team"]["entries"]}
    assert set(rows) == {name for name, _ in team}
    for name in ("mappo", "ippo"):  # at least MARL_ROLLOUTS rollouts of 4 envs x 32 steps
        assert rows[name]["env_steps"] >= bt.MARL_ROLLOUTS * 4 * 32
        assert rows[name]["env_steps"] % (4 * 32) == 0
        assert rows[name]["agent_id"] == "onehot"
    assert (rows["mappo"]["torch_threads"], rows["mappo-torch2"]["torch_threads"]) == (1, 2)
    assert torch.get_num_threads() == threads  # the 2-thread entry gives the threads back
    goal = res["goal_mappo"]
    assert goal["torch2_env_steps_per_s"] == rows["mappo-torch2"]["env_steps_per_s"]
    assert (rows["mappo-e4-torch2"]["n_epochs"], rows["mappo"]["n_epochs"]) == (4, 10)
    assert goal["e4_torch2_env_steps_per_s"] == rows["mappo-e4-torch2"]["env_steps_per_s"]
    assert goal["env_steps_per_s"] == rows["mappo"]["env_steps_per_s"]
    assert goal["met"] == (goal["env_steps_per_s"] >= 10_000)
    env_goal = res["goal_marl_env"]
    assert env_goal["ratio"] == pytest.approx(
        rows["marl-env-alone"]["env_steps_per_s"] / rows["gym-vector-alone"]["env_steps_per_s"]
    )
    assert json.loads((tmp_path / "train.json").read_text())["goal_marl_env"] == env_goal


def test_bench_rejects_bad_cases(tmp_path: Path) -> None:
    assert set(TEAM_RUNNERS) >= {"sb3-shared-batched", "sb3-shared-pettingzoo", "mappo", "ippo"}
    with pytest.raises(ValueError, match="entry must be one of"):
        run_train_bench(tmp_path, cases=[], team_cases=[("mappo-typo", 2)])
    with pytest.raises(ValueError, match="n_envs"):
        run_train_bench(tmp_path, cases=[], team_cases=[("sb3-shared-batched", 0)])
    with pytest.raises(ValueError, match="team_timesteps"):
        run_train_bench(tmp_path, cases=[], team_timesteps=TEAM_ROLLOUT - 1)
    with pytest.raises(ValueError, match="timesteps"):
        run_train_bench(tmp_path, timesteps=ROLLOUT - 1)
    with pytest.raises(ValueError, match="vec"):
        run_train_bench(tmp_path, cases=[("threads", 2)])
    with pytest.raises(ValueError, match="n_envs"):
        run_train_bench(tmp_path, cases=[("batched", 0)])


def test_subproc_vec_env_steps_the_same_episodes_as_dummy() -> None:
    import numpy as np

    scenario = ScenarioConfig(horizon_epochs=12)
    envs = {
        vec: make_vec_env(
            TrainConfig(vec=vec, n_envs=2), scenario, EstimatorConfig(), RewardConfig()
        )
        for vec in ("dummy", "subproc")
    }
    try:
        for v in envs.values():
            v.seed(7)
        obs = {k: v.reset() for k, v in envs.items()}
        np.testing.assert_array_equal(obs["dummy"], obs["subproc"])
        rng = np.random.default_rng(0)
        for _ in range(30):  # across an autoreset
            a = rng.integers(0, 41, size=(2, scenario.num_uavs))
            out = {k: v.step(a) for k, v in envs.items()}
            (o1, r1, d1, _), (o2, r2, d2, _) = out["dummy"], out["subproc"]
            np.testing.assert_array_equal(o1, o2)
            np.testing.assert_array_equal(d1, d2)
            # DummyVecEnv keeps the rewards in float32, SubprocVecEnv in float64
            np.testing.assert_allclose(r1, r2, rtol=1e-6)
    finally:
        for v in envs.values():
            v.close()
    with pytest.raises(ValueError, match="needs mode='central'"):
        TrainConfig(mode="shared", vec="subproc")


def test_auto_vec_is_the_batched_env_in_the_central_mode() -> None:
    from rigid_env.agents.sb3_adapters import BatchedVecEnv, ParallelEnvVecEnv, SharedBatchedVecEnv

    scenario, est, rew = ScenarioConfig(horizon_epochs=5), EstimatorConfig(), RewardConfig()
    central = make_vec_env(TrainConfig(n_envs=3), scenario, est, rew)
    shared = make_vec_env(TrainConfig(mode="shared", n_envs=3), scenario, est, rew)
    copies = make_vec_env(
        TrainConfig(mode="shared", n_envs=3, vec="pettingzoo"), scenario, est, rew
    )
    try:
        assert isinstance(central.venv, BatchedVecEnv) and central.num_envs == 3
        assert isinstance(shared.venv, SharedBatchedVecEnv)
        assert isinstance(copies.venv, ParallelEnvVecEnv)
        assert shared.num_envs == copies.num_envs == 3 * scenario.num_uavs  # a slot per UAV
    finally:
        central.close()
        shared.close()
        copies.close()
