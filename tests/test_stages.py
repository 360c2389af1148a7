"""The task's stages (rigid_env.core.kernels.stages): named parameters, one reward path."""

from __future__ import annotations

import numpy as np
import pytest

from rigid_env.core.config import EstimatorConfig, RewardConfig, ScenarioConfig
from rigid_env.core.fim import fisher_weights
from rigid_env.core.kernels.stages import PARAMS_DTYPE, sparse_edges_of
from rigid_env.core.rigidity import sigma_k_batch, sigma_k_sparse_batch, sparse_edges
from rigid_env.core.simulation import Simulation
from rigid_env.core.stages import stage_params


@pytest.mark.parametrize("seed", range(8))
def test_kernel_sparse_edges_equal_the_numpy_edges(seed: int) -> None:
    rng = np.random.default_rng(seed)
    ni = int(rng.integers(1, 4))
    n = int(rng.integers(1, 40))
    slots = rng.choice(3 * 20, size=min(n, 60), replace=False).astype(np.int64)
    uav = np.concatenate((slots % ni, [-1]))
    epoch = np.concatenate((slots // ni, [0]))
    np.testing.assert_array_equal(sparse_edges_of(slots, ni), sparse_edges(uav, epoch))


def _oracle_sigma_k(sim: Simulation, b: int) -> float:
    """sigma_k of episode b's reward framework, rebuilt in numpy (the former Python path)."""
    rc, ni = sim.reward_config, sim.num_uavs
    n = int(sim.epoch[b] + 1) * ni
    if rc.rigidity_priority == "fisher":
        pri = fisher_weights(sim.hist_pos[b, :n], sim.estimate[b], 1.0)
        order = np.argsort(-pri[::-1], kind="stable")[: sim.prune_k]
        slots = n - 1 - order
    else:
        slots = sim.kept_idx[b, : sim.kept_n[b]]
    pts = np.concatenate((sim.hist_pos[b, slots], sim.estimate[b][None]))[None]
    if rc.rigidity_edges == "complete":
        return float(sigma_k_batch(pts, unit_rows=rc.rigidity_unit_rows)[0])
    meta = np.full((1, slots.size + 1, 2), -1, dtype=np.int64)
    meta[0, :-1, 0], meta[0, :-1, 1] = slots % ni, slots // ni
    return float(sigma_k_sparse_batch(pts, meta, unit_rows=rc.rigidity_unit_rows)[0])


@pytest.mark.parametrize(
    "rc",
    [
        RewardConfig(rigidity_priority="fisher"),
        RewardConfig(rigidity_edges="sparse"),
        RewardConfig(rigidity_priority="fisher", rigidity_edges="sparse", rigidity_unit_rows=True),
    ],
    ids=["fisher", "sparse", "fisher-sparse-unit"],
)
def test_every_rigidity_option_is_rewarded_in_the_kernel(rc: RewardConfig) -> None:
    """The options once computed in Python (Fisher priority, sparse edges) equal the numpy
    framework bit for bit, and the reward is the shaping of that potential."""
    scen = ScenarioConfig(num_uavs=3, target_sampling="uniform", horizon_epochs=30)
    sim = Simulation(scen, EstimatorConfig(region_m=scen.target_region_m), rc, batch=3)
    sim.reset(np.arange(3), [np.random.default_rng(s) for s in range(3)])
    rng = np.random.default_rng(1)
    for _ in range(12):
        prev = sim.potential.copy()
        res = sim.step(sim.headings_from_actions(rng.integers(0, 41, (3, 3))))
        for b in range(3):
            want = _oracle_sigma_k(sim, b)
            assert sim.sigma_k[b] == want
            assert sim.potential[b] == want / rc.rigidity_scale
        shaping = rc.w_shaping * (rc.gamma * sim.potential - prev)
        np.testing.assert_array_equal(res.terms["shaping"], shaping)


def test_stage_params_are_named_per_stage() -> None:
    """Each reward kind's scale has its own field (not one slot meaning a different scale per
    kind); the estimator assumes the nominal channel."""
    rc = RewardConfig(kind="fim", fim_scale=7.0, error_scale=30.0, rigidity_scale=90.0)
    scen = ScenarioConfig(uav_altitude_m=60.0, target_altitude_m=2.0, success_radius_m=40.0)
    p = stage_params(scen, EstimatorConfig(), rc, terminate_on_success=True)
    assert p.dtype == PARAMS_DTYPE and p.shape == (1,)
    r = p[0]
    assert (r["reward"]["fim_scale"], r["reward"]["error_scale"]) == (7.0, 30.0)
    assert r["reward"]["rigidity_scale"] == 90.0
    assert r["channel"]["dz2"] == 58.0**2
    assert r["termination"]["on_success"] and r["termination"]["success_radius_m"] == 40.0
    assert r["termination"]["horizon_epochs"] == 200
    assert not r["motion"]["moving"]
    assert r["estimator"]["p0"] == scen.tx_power_dbm
