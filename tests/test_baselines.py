"""Heuristic planners: registry, valid and deterministic actions, solver equivalences."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rigid_env.baselines import (
    BasePolicy,
    DecisionRecord,
    Policy,
    RigidityPolicy,
    available_policies,
    make_policy,
)
from rigid_env.bench.planners import synthetic_episode
from rigid_env.core.config import ScenarioConfig
from rigid_env.core.fim import fim_det_with_candidates, fisher_coefficient, fisher_information
from rigid_env.envs.gym_env import RSSLocalizationEnv

pytestmark = pytest.mark.usefixtures("one_blas_thread")


ALL = available_policies()


@pytest.fixture(scope="module")
def episodes() -> list[list]:
    return [synthetic_episode(np.random.default_rng(s), 25) for s in range(3)]


def sample_states(episodes: list[list], step: int = 4) -> list:
    return [s for ep in episodes for s in ep[::step]]


# ------------------------------------------------------------------------------- registry


def test_unknown_name_lists_the_known_ones() -> None:
    # the full list of names is asserted, in order, in tests/test_planner_registry.py
    with pytest.raises(ValueError, match=r"unknown policy 'svd'.*full_svd.*rsv"):
        make_policy("svd")


def test_unknown_option_and_bad_values() -> None:
    with pytest.raises(TypeError, match=r"'fim'.*'prune_k'"):
        make_policy("fim", prune_k=3)
    with pytest.raises(TypeError, match=r"'random'.*'seed'"):
        make_policy("random", seed=3)
    with pytest.raises(ValueError, match=r"solver.*'qr'"):
        make_policy("rsv", solver="qr")
    with pytest.raises(ValueError, match=r"prune_k.*0"):
        make_policy("rsv", prune_k=0)
    with pytest.raises(ValueError, match=r"priority.*'loud'"):
        make_policy("rs", priority="loud")
    with pytest.raises(ValueError, match=r"search.*'all'"):
        make_policy("fim", search="all")


def test_presets() -> None:
    cfg = {n: make_policy(n).config for n in ("full_svd", "r", "rs", "rsv")}  # type: ignore[attr-defined]
    assert (cfg["full_svd"].solver, cfg["full_svd"].scoring, cfg["full_svd"].prune_k) == (
        "svd",
        "exact",
        None,
    )
    assert (cfg["r"].solver, cfg["r"].scoring) == ("randomized", "exact")
    assert (cfg["rs"].solver, cfg["rs"].scoring, cfg["rs"].prune_k) == (
        "randomized",
        "smooth",
        None,
    )
    assert (cfg["rsv"].prune_k, cfg["rsv"].priority) == (20, "rss")
    assert make_policy("full_svd", solver="exact").config.solver == "exact"  # type: ignore[attr-defined]


# ------------------------------------------------------------- validity and determinism


@pytest.mark.parametrize("name", ALL)
def test_valid_actions_deterministic_records(name: str, episodes) -> None:
    states = sample_states(episodes, step=8)
    opts = {"solver": "exact"} if name in ("full_svd", "r") else {}
    runs = []
    for _ in range(2):
        p = make_policy(name, **opts)
        assert isinstance(p, Policy) and isinstance(p, BasePolicy)
        p.reset(seed=123)
        acts = []
        for s in states:
            a = p.act(s)
            assert a.shape == (s.num_uavs,) and a.dtype == np.int64
            assert np.all((a >= 0) & (a < s.config.num_headings))
            acts.append(a)
        recs = p.pop_records()
        assert len(recs) == len(states) and p.decision_records == []
        assert all(isinstance(r, DecisionRecord) and r.wall_time_s >= 0.0 for r in recs)
        assert [r.num_measurements for r in recs] == [s.num_measurements for s in states]
        runs.append(np.array(acts))
    np.testing.assert_array_equal(runs[0], runs[1])
    par = p.act_parallel(states[-1])
    assert list(par) == ["uav_0", "uav_1"] and all(isinstance(v, int) for v in par.values())


def test_homing_flies_at_the_estimate_as_the_oracle_at_the_target(episodes) -> None:
    from rigid_env.evaluation.oracle import OraclePolicy

    for s in sample_states(episodes):
        a = make_policy("homing").act(s)
        want = OraclePolicy.actions(s.positions, s.headings, s.estimate, s.turn_offsets())
        np.testing.assert_array_equal(a, want)
    # by hand: a UAV at the origin heading east, the estimate due north -> the full left turn;
    # due east -> straight on; 10 deg to the right -> the candidate 10 deg right
    s = episodes[0][5]
    for est, idx in (([0.0, 500.0], 40), ([500.0, 0.0], 20), ([500.0, -88.16], 10)):
        t = dataclasses.replace(
            s,
            positions=np.zeros((2, 2)),
            headings=np.zeros(2),
            estimate=np.array(est),
        )
        assert make_policy("homing").act(t).tolist() == [idx, idx], est
    # a team of 4 splits up: spread_m moves the aim points, 0 sends all four at the estimate
    t = dataclasses.replace(
        s,
        positions=np.zeros((4, 2)),
        headings=np.zeros(4),
        estimate=np.array([150.0, 0.0]),
    )
    spread = make_policy("homing").act(t).tolist()
    bunched = make_policy("homing", spread_m=0.0).act(t).tolist()
    assert bunched == [20, 20, 20, 20]  # the estimate straight ahead
    assert spread == [38, 40, 0, 2]  # aims at 45, 135, 225, 315 deg, 100 m from it
    with pytest.raises(ValueError, match=r"spread_m.*-1"):
        make_policy("homing", spread_m=-1)


def test_random_and_straight(episodes) -> None:
    s = episodes[0][5]
    assert make_policy("straight").act(s).tolist() == [20, 20]
    p = make_policy("random")
    p.reset(seed=1)
    a = [p.act(s).tolist() for _ in range(5)]
    p.reset(seed=1)
    assert a == [p.act(s).tolist() for _ in range(5)]
    assert len({tuple(x) for x in a}) > 1


def test_records_framework_size_after_pruning(episodes) -> None:
    p = make_policy("rsv", prune_k=6, solver="exact")
    p.reset(seed=0)
    for s in episodes[0][:8]:
        p.act(s)
    recs = p.pop_records()
    assert [r.framework_measurements for r in recs] == [min(6, 2 * (e + 1)) for e in range(8)]
    assert [r.num_measurements for r in recs] == [2 * (e + 1) for e in range(8)]


# ------------------------------------------------------------------- solver equivalences


def test_solvers_make_identical_decisions(episodes) -> None:
    """Exact fast solver, literal Full SVD and randomized SVD on the same states."""
    states = [s for ep in episodes for s in ep[1::6]]
    names = [("full_svd", {}), ("full_svd", {"solver": "exact"}), ("r", {})]
    acts = {}
    for name, opts in names:
        p = make_policy(name, **opts)
        p.reset(seed=0)
        acts[(name, str(opts))] = np.array([p.act(s) for s in states])
    ref = acts[("full_svd", "{}")]
    for a in acts.values():
        np.testing.assert_array_equal(a, ref)


@pytest.mark.parametrize(
    "opts",
    [{"unit_rows": True}, {"edges": "sparse"}, {"edges": "sparse", "unit_rows": True}],
    ids=["unit", "sparse", "sparse-unit"],
)
def test_exact_and_svd_identical_for_other_frameworks(opts, episodes) -> None:
    states = [s for ep in episodes[:2] for s in ep[2::7]]
    a = make_policy("full_svd", **opts)
    b = make_policy("full_svd", solver="exact", **opts)
    for p in (a, b):
        p.reset(seed=0)
    for s in states:
        np.testing.assert_array_equal(a.act(s), b.act(s))


def test_smooth_reference_solvers_agree(episodes) -> None:
    states = sample_states(episodes, step=8)
    ps = [make_policy("rs", solver=sv) for sv in ("svd", "randomized", "exact")]
    for p in ps:
        p.reset(seed=0)
    for s in states:
        a = [p.act(s) for p in ps]
        np.testing.assert_array_equal(a[0], a[1])
        np.testing.assert_array_equal(a[0], a[2])


def test_smooth_update_agreement_rate() -> None:
    """How often R+S picks the heading that exact scoring picks (measured, reported)."""
    agree = total = 0
    for seed in range(3):
        states = synthetic_episode(np.random.default_rng(100 + seed), 80)[::3]
        ex, sm = make_policy("rigidity"), make_policy("rs", solver="exact")
        ex.reset(seed=seed)
        sm.reset(seed=seed)
        for s in states:
            a, b = ex.act(s), sm.act(s)
            agree += int((a == b).sum())
            total += a.size
    rate = agree / total
    print(f"\nsmooth-update heading agreement with exact scoring: {rate:.3f} ({agree}/{total})")
    assert rate >= 0.85


@pytest.mark.parametrize("solver", ["randomized", "exact"])
def test_rsv_with_large_k_equals_rs(solver: str, episodes) -> None:
    states = episodes[0]
    a = make_policy("rs", solver=solver)
    b = make_policy("rsv", solver=solver, prune_k=1000)
    for p in (a, b):
        p.reset(seed=7)
    for s in states:
        np.testing.assert_array_equal(a.act(s), b.act(s))


@pytest.mark.parametrize("priority", ["rss", "recent", "fisher"])
def test_incremental_queue_equals_rebuild(priority: str, episodes) -> None:
    """The policy's running heap keeps what a fresh top-K selection keeps."""
    run = make_policy("rsv", solver="exact", prune_k=7, priority=priority)
    run.reset(seed=0)
    for s in episodes[1]:
        fresh = make_policy("rsv", solver="exact", prune_k=7, priority=priority)
        fresh.reset(seed=0)
        np.testing.assert_array_equal(run.act(s), fresh.act(s))
    assert isinstance(run, RigidityPolicy)
    # and a new episode without reset is noticed
    np.testing.assert_array_equal(run.act(episodes[2][3]), fresh.act(episodes[2][3]))


def test_joint_search(episodes) -> None:
    s = episodes[0][6]
    p = make_policy("fim", search="joint")
    a = p.act(s)
    cfg = s.config
    b = fisher_coefficient(cfg.path_loss_exponent, cfg.shadowing_std_db)
    J0 = fisher_information(s.measurement_positions, s.estimate, b)
    c0, c1 = s.candidate_positions(0), s.candidate_positions(1)
    grid = np.stack(np.broadcast_arrays(c0[:, None], c1[None, :]), axis=2)  # (l, l, 2, 2)
    det = fim_det_with_candidates(J0, grid, s.estimate, b)
    assert det[a[0], a[1]] == pytest.approx(det.max())
    for opts in ({"solver": "exact"}, {"solver": "exact", "scoring": "smooth"}):
        r = make_policy("rigidity", search="joint", **opts).act(s)
        assert r.shape == (2,) and np.all((r >= 0) & (r < 41))


def test_three_uavs() -> None:
    cfg = ScenarioConfig(num_uavs=3)
    states = synthetic_episode(np.random.default_rng(0), 6, config=cfg)
    for name in ("rsv", "fim", "rigidity"):
        a = make_policy(name).act(states[-1])
        assert a.shape == (3,)
    assert make_policy("rsv").act_parallel(states[-1]).keys() == {"uav_0", "uav_1", "uav_2"}


def test_config_is_frozen_and_replaceable() -> None:
    p = make_policy("rsv")
    cfg = p.config  # type: ignore[attr-defined]
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.prune_k = 3
    assert dataclasses.replace(cfg, prune_k=3).prune_k == 3


@pytest.mark.parametrize("name", ALL)
def test_policies_drive_both_env_apis(name: str) -> None:
    import gymnasium as gym

    import rigid_env

    opts = {"solver": "exact"} if name in ("full_svd", "r") else {}
    env = gym.make("rigid_env/RSSLocalization-v0", horizon_epochs=6)
    penv = rigid_env.parallel_env(max_cycles=6)
    policy = make_policy(name, **opts)
    twin = make_policy(name, **opts)
    policy.reset(seed=0)
    twin.reset(seed=0)
    env.reset(seed=0)
    penv.reset(seed=0)
    steps = 0
    while penv.agents:
        action = policy.act(env.unwrapped.state)
        assert env.action_space.contains(action)
        joint = twin.act_parallel(penv.planner_state)
        assert set(joint) == set(penv.agents)
        assert all(penv.action_space(a).contains(v) for a, v in joint.items())
        # same seed, same state: the same decision through both APIs
        assert [joint[a] for a in penv.possible_agents] == action.tolist()
        _, _, term, trunc, _ = env.step(action)
        penv.step(joint)
        steps += 1
        assert (term or trunc) == (not penv.agents)
    assert steps == 6


@pytest.mark.parametrize("name", ["fim", "rigidity"])
def test_joint_search_refuses_sizes_it_cannot_hold(name: str) -> None:
    from rigid_env.baselines.fim import MAX_JOINT_COMBINATIONS, joint_combinations

    policy = make_policy(name, search="joint")
    policy.check_scenario(ScenarioConfig(num_uavs=3))  # 41^3 = 68,921 fits
    with pytest.raises(ValueError, match=r"41\*\*5 = 115,856,201 joint actions.*sequential"):
        policy.check_scenario(ScenarioConfig(num_uavs=5))
    make_policy(name).check_scenario(ScenarioConfig(num_uavs=5))  # sequential: any size
    # the guard also sits in front of the enumeration itself (policies used outside evaluate)
    with pytest.raises(ValueError, match="search='joint'"):
        joint_combinations(5, 41)
    assert 41**3 <= MAX_JOINT_COMBINATIONS < 41**4
    env = RSSLocalizationEnv(num_uavs=5, horizon_epochs=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="joint actions"):
        policy.act(env.state)


# ------------------------------------------------- planners use the estimator's model


def test_fim_planner_uses_the_estimators_model(episodes) -> None:
    """With the power unknown the FIM planner maximises the determinant of the Schur
    complement (numpy's argmax, UAV by UAV), with the height in the range; on these states
    that is another decision than the known-power one at least once."""
    from rigid_env.core.config import EstimatorConfig
    from rigid_env.core.fim import fim_det

    model = EstimatorConfig(transmit_power="unknown", height_difference_m=40.0)
    differs = 0
    for s in sample_states(episodes, step=5):
        su = dataclasses.replace(s, estimator=model)
        a = make_policy("fim").act(su)
        b = fisher_coefficient(s.config.path_loss_exponent, s.config.shadowing_std_db)
        placed = s.measurement_positions
        for i in range(s.num_uavs):
            cand = s.candidate_positions(i)
            kw = {"dz": 40.0, "power_unknown": True}
            stacked = [np.vstack((placed, c[None])) for c in cand]
            det = [fim_det(fisher_information(q, s.estimate, b, **kw)) for q in stacked]
            assert det[a[i]] == pytest.approx(max(det), rel=1e-9)
            placed = np.vstack((placed, cand[a[i]][None]))
        differs += int(not np.array_equal(a, make_policy("fim").act(s)))
        joint = make_policy("fim", search="joint").act(su)
        assert joint.shape == (s.num_uavs,)
    assert differs > 0


def test_rigidity_fisher_priority_uses_the_estimators_model(episodes) -> None:
    from rigid_env.core.config import EstimatorConfig
    from rigid_env.core.fim import fisher_weights
    from rigid_env.core.rigidity import top_k

    model = EstimatorConfig(transmit_power="unknown")
    p = make_policy("rsv", solver="exact", prune_k=6, priority="fisher")
    assert isinstance(p, RigidityPolicy)
    differs = 0
    for s in sample_states(episodes, step=3)[1:]:
        su = dataclasses.replace(s, estimator=model)
        b = fisher_coefficient(s.config.path_loss_exponent, s.config.shadowing_std_db)
        w = fisher_weights(s.measurement_positions, s.estimate, b, power_unknown=True)
        kept = p._retained(su)
        np.testing.assert_array_equal(kept, top_k(w, 6))
        differs += int(not np.array_equal(kept, p._retained(s)))
        assert p.act(su).shape == (s.num_uavs,)
    assert differs > 0
