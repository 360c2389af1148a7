"""The estimator's model options: the transmit power unknown, the UAVs' height above the target.

The known-power, ``dz = 0`` path against the kernels as they were (``frozen_kernels_main``),
bit for bit; the three-parameter path against the slow numpy oracle
(``oracle_estimator.profiled_grid``, ``refine_three``, ``crlb_three``) and against its
Cramer-Rao bound over many seeds.
"""

from __future__ import annotations

import dataclasses

import numba
import numpy as np
import pytest

from rigid_env.core.channel import log_range_coefficient
from rigid_env.core.config import EstimatorConfig, RewardConfig, ScenarioConfig, model_height_m
from rigid_env.core.estimator import GridEstimator, covariance_crlb, power_at, sse_at
from rigid_env.core.fim import fisher_coefficient

UNKNOWN = EstimatorConfig(transmit_power="unknown")


def _rss(
    positions: np.ndarray, target: np.ndarray, p0: float | np.ndarray, beta: float, dz: float = 0.0
) -> np.ndarray:
    """Noise-free RSS [dBm] with the 3-D range ``sqrt(|p - x|^2 + dz^2)`` (s0 = 1 m)."""
    d2 = ((positions - target) ** 2).sum(axis=-1) + dz * dz
    return p0 - 5.0 * beta / np.log(10.0) * np.log(np.maximum(d2, 1.0))


def _feed(est: GridEstimator, pos: np.ndarray, rss: np.ndarray, per_epoch: int = 2) -> None:
    for k in range(0, pos.shape[1], per_epoch):
        est.add(slice(None), pos[:, k : k + per_epoch], rss[:, k : k + per_epoch])


# ------------------------------------------------------------------------ configuration


def test_options_are_validated_with_the_field_named() -> None:
    with pytest.raises(ValueError, match="transmit_power"):
        EstimatorConfig(transmit_power="maybe")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="height_difference_m"):
        EstimatorConfig(height_difference_m=-1.0)
    assert not EstimatorConfig().power_unknown and UNKNOWN.power_unknown
    assert model_height_m(ScenarioConfig(), EstimatorConfig()) == 0.0
    assert model_height_m(ScenarioConfig(), EstimatorConfig(height_difference_m=60.0)) == 60.0


# ------------------------------------------- power known, dz = 0: the old kernels, bit for bit


def test_known_power_without_height_is_the_old_kernels_bit_for_bit() -> None:
    """Episodes of 2-3 UAVs flown epoch by epoch through the grid, estimate and CRLB kernels,
    new (power known, dz2 = 0) against the frozen copy of the kernels before the model
    options: every grid cell, estimate, covariance and information equal, on 24 seeds."""
    import frozen_kernels_main as old

    from rigid_env.core.kernels import estimator as K

    grid = np.linspace(-500.0, 500.0, 51)
    region = np.array([-500.0, 500.0, -500.0, 500.0])
    c, p0, s0, b, prior = log_range_coefficient(2.0), 3.0, 1.0, fisher_coefficient(2.0, 5.0), 707.0
    for seed in range(24):
        rng = np.random.default_rng(seed)
        ni, epochs = 2 + seed % 2, 60
        target = rng.uniform(-250, 250, 2)
        start = rng.uniform(-200, 200, (ni, 2))
        heading = rng.uniform(-np.pi, np.pi, (epochs, ni)).cumsum(axis=0) * 0.1
        pos = start + 5.0 * np.stack((np.cos(heading), np.sin(heading)), -1).cumsum(axis=0)
        pos = pos.reshape(-1, 2)
        if seed == 3:
            pos[7] = target  # a UAV over the target: the clamp and the no-direction term
        rss = _rss(pos, target, p0, 2.0) + rng.normal(0, 5, pos.shape[0])
        sse_new, sse_old = np.zeros((51, 51)), np.zeros((51, 51))
        e_new, e_old = np.zeros(2), np.zeros(2)
        C_new, J_new, C_old, J_old = (np.empty((2, 2)) for _ in range(4))
        for ep in range(epochs):
            sl = slice(ep * ni, (ep + 1) * ni)
            n = (ep + 1) * ni
            K.grid_add_one(sse_new, grid, grid, pos[sl], rss[sl], p0, c, s0, 0.0)
            old.grid_add_one(sse_old, grid, grid, pos[sl], rss[sl], p0, c, s0)
            np.testing.assert_array_equal(sse_new, sse_old)
            K.estimate_one(sse_new, grid, grid, pos, rss, n, e_new, ep > 0, True, 8, region, p0,
                           c, s0, 0.0, False, e_new)  # fmt: skip
            old.estimate_one(sse_old, grid, grid, pos, rss, n, e_old, ep > 0, True, 8, region,
                             p0, c, s0, e_old)  # fmt: skip
            np.testing.assert_array_equal(e_new, e_old)
            K.crlb_one(e_new, pos, n, b, s0, 0.0, False, prior, C_new, J_new)
            old.crlb_one(e_old, pos, n, b, s0, prior, C_old, J_old)
            np.testing.assert_array_equal(C_new, C_old)
            np.testing.assert_array_equal(J_new, J_old)
        assert np.hypot(*(e_new - target)) < 200.0  # the episodes did localise something


def test_known_power_fim_kernels_are_the_old_ones_bit_for_bit() -> None:
    import frozen_kernels_main as old

    from rigid_env.core.kernels import fim as kfim

    for seed in range(20):
        rng = np.random.default_rng(100 + seed)
        meas = rng.uniform(-300, 300, (40 + seed, 2))
        x = rng.uniform(-50, 50, 2)
        meas[5] = x
        cand = rng.uniform(-300, 300, (2 + seed % 2, 41, 2))
        b = 3.0 + seed
        np.testing.assert_array_equal(
            kfim.fim_decide_sequential(meas, cand, x, b, 1.0, 0.0),
            old.fim_decide_sequential(meas, cand, x, b, 1.0),
        )
        J_new, J_old = np.zeros((2, 2)), np.zeros((2, 2))
        kfim.fim_add(J_new, meas, x, b, 1.0, 0.0)
        old.fim_add(J_old, meas, x, b, 1.0)
        np.testing.assert_array_equal(J_new, J_old)
        pts = np.ascontiguousarray(cand.transpose(1, 0, 2))  # (41, I, 2)
        np.testing.assert_array_equal(
            kfim.fim_det_candidates(J_new, pts, x, b, 1.0, 0.0),
            old.fim_det_candidates(J_old, pts, x, b, 1.0),
        )


# ------------------------------------------------------ the power unknown: the slow oracle


def _geometry(rng: np.random.Generator, n: int) -> np.ndarray:
    """Two UAV tracks (not a circle: on a circle the target and its inverse point have
    proportional ranges to every measurement, which no power-free model can tell apart)."""
    t = np.linspace(0.0, 1.0, n // 2)
    a = np.stack((-250 + 400 * t, -200 + 120 * np.sin(3 * t)), axis=1)
    b = np.stack((-220 + 60 * np.cos(4 * t), -150 + 380 * t), axis=1)
    return np.concatenate((a, b)) + rng.normal(0, 2.0, (2 * (n // 2), 2))


@pytest.mark.parametrize("dz", [0.0, 60.0], ids=["dz0", "dz60"])
def test_profiled_grid_is_the_brute_force_profile(dz: float) -> None:
    import oracle_estimator as oracle

    cfg = ScenarioConfig()
    B, N = 3, 30
    rng = np.random.default_rng(7)
    est = GridEstimator(cfg, dataclasses.replace(UNKNOWN, height_difference_m=dz), B)
    pos = rng.uniform(-400, 400, (B, N, 2))
    pos[1, 4] = (est.grid_x[10], est.grid_y[31])  # on a cell centre: the clamp acts (dz = 0)
    rss = rng.uniform(-70, -20, (B, N))
    _feed(est, pos, rss)
    assert list(est.count) == [N] * B
    kw = {"p0": cfg.tx_power_dbm, "c": est.c, "s0": 1.0, "dz": dz}
    for e in range(B):
        want = oracle.profiled_grid(est.grid_x, est.grid_y, pos[e], rss[e], **kw)
        # the grid's sum of squares minus the squared sum: a cancellation of a few digits
        np.testing.assert_allclose(est.sse[e], want, rtol=1e-9, atol=1e-9 * want.max())
    # resetting one episode forgets it, and refilling gives the same grid
    est.reset(np.array([1]))
    assert est.count[1] == 0 and not est.sse[1].any() and not est.moments[1].any()


@pytest.mark.parametrize("dz", [0.0, 60.0], ids=["dz0", "dz60"])
def test_profiled_estimate_is_the_three_parameter_fit(dz: float) -> None:
    """The kernel's estimate (best profiled cell, then LM with P0 profiled) lands where a
    literal 3x3 Levenberg-Marquardt over (x, y, P0) from the same cell lands, and its power
    is that fit's. (Iterations raised from 8: a cold start from a cell may need more; in an
    episode each epoch starts from the last estimate.)"""
    import oracle_estimator as oracle

    cfg = ScenarioConfig()
    B, N = 8, 60
    rng = np.random.default_rng(11)
    target = rng.uniform(-150, 150, (B, 2))
    pos = np.stack([_geometry(rng, N) for _ in range(B)])
    p_true = cfg.tx_power_dbm + rng.uniform(-10, 10, B)
    rss = _rss(pos, target[:, None], p_true[:, None], 2.0, dz) + rng.normal(0, 3, (B, N))
    estc = dataclasses.replace(UNKNOWN, height_difference_m=dz, refine_iterations=40)
    est = GridEstimator(cfg, estc, B)
    _feed(est, pos, rss)
    x = est.estimate(slice(None), pos, rss, None)
    p_hat = est.power(x, pos, rss, None)
    kw: dict[str, float] = {"p0": cfg.tx_power_dbm, "c": est.c, "s0": 1.0, "dz": dz}
    for e in range(B):
        grid = oracle.profiled_grid(est.grid_x, est.grid_y, pos[e], rss[e], **kw)
        iy, ix = np.unravel_index(int(grid.argmin()), grid.shape)
        start = np.array([est.grid_x[ix], est.grid_y[iy]])
        theta = oracle.refine_three(start, pos[e], rss[e], p0_start=cfg.tx_power_dbm, c=est.c,
                                    s0=1.0, dz=dz)  # fmt: skip
        assert np.abs(x[e] - theta[:2]).max() < 1e-2, e
        assert p_hat[e] == pytest.approx(theta[2], abs=1e-3)
    # the profiled cost is the cost at the ML power, and the ML power is not the nominal one
    profiled = sse_at(x, pos, rss, None, **kw, power_unknown=True)
    at_power = ((rss - _rss(pos, x[:, None], p_hat[:, None], 2.0, dz)) ** 2).sum(axis=1)
    np.testing.assert_allclose(profiled, at_power, rtol=1e-9)
    assert (sse_at(x, pos, rss, None, **kw, power_unknown=False) > profiled).all()
    np.testing.assert_allclose(power_at(x, pos, rss, None, **kw), p_hat, rtol=0, atol=0)


@pytest.mark.parametrize("dz", [0.0, 60.0], ids=["dz0", "dz60"])
def test_profiled_crlb_is_the_position_block_of_the_inverse_3x3(dz: float) -> None:
    import oracle_estimator as oracle

    rng = np.random.default_rng(13)
    B, N = 6, 25
    pos = rng.uniform(-300, 300, (B, N, 2))
    x = rng.uniform(-100, 100, (B, 2))
    pos[2, 3] = x[2]  # a measurement on the estimate (no direction, but it informs P0)
    mask = np.ones((B, N), dtype=bool)
    mask[4, 10:] = False
    beta, sigma, prior = 2.5, 4.0, 500.0
    b = fisher_coefficient(beta, sigma)
    C, J = covariance_crlb(x, pos, mask, b=b, s0=1.0, prior_std=prior, dz=dz, power_unknown=True)
    C2, _ = covariance_crlb(x, pos, mask, b=b, s0=1.0, prior_std=prior, dz=dz)
    for e in range(B):
        m = mask[e]
        kw = {"s0": 1.0, "prior_std": prior, "dz": dz}
        Cw, Jw = oracle.crlb_three(
            x[e], pos[e, m], path_loss_exponent=beta, shadowing_std_db=sigma, **kw
        )
        np.testing.assert_allclose(C[e], Cw, rtol=1e-9)
        np.testing.assert_allclose(J[e], Jw, rtol=1e-9, atol=1e-12 * np.abs(Jw).max())
        # estimating the power too can only cost information
        assert np.trace(C[e]) >= np.trace(C2[e])
        assert np.linalg.eigvalsh(C[e] - C2[e]).min() > -1e-9 * np.trace(C[e])


def test_unknown_power_mse_approaches_the_three_parameter_crlb() -> None:
    """400 seeds at high SNR (sigma = 1 dB, 80 measurements, the true power 6 dB off the
    nominal): the ML estimate's mean squared position error is within 20 % of the trace of the
    three-parameter CRLB (its sampling spread over 400 seeds is at most 7 %), and the power's
    within 20 % of its bound. The bound is 1.5x the known-power one here, so the test tells them
    apart; the known-power estimator on the same data is biased far beyond either."""
    import oracle_estimator as oracle

    sigma, beta, B, N = 1.0, 2.0, 400, 80
    cfg = ScenarioConfig(shadowing_std_db=sigma)
    rng = np.random.default_rng(2026)
    pos1 = _geometry(rng, N)
    target = np.array([40.0, -30.0])
    p_true = cfg.tx_power_dbm + 6.0
    pos = np.broadcast_to(pos1, (B, N, 2)).copy()
    rss = _rss(pos1, target, p_true, beta)[None] + rng.normal(0, sigma, (B, N))
    est = GridEstimator(cfg, UNKNOWN, B)
    _feed(est, pos, rss)
    x = est.estimate(slice(None), pos, rss, None)
    mse = float(((x - target) ** 2).sum(axis=1).mean())
    C3, _ = oracle.crlb_three(target, pos1, path_loss_exponent=beta, shadowing_std_db=sigma,
                              s0=1.0, prior_std=1e9)  # fmt: skip
    crlb = float(np.trace(C3))
    assert mse == pytest.approx(crlb, rel=0.2)
    C2, _ = covariance_crlb(target[None], pos1[None], None, b=fisher_coefficient(beta, sigma),
                            s0=1.0, prior_std=1e9)  # fmt: skip
    assert crlb > 1.5 * np.trace(C2[0])
    # the power: its bound is the (P0, P0) entry of the inverse 3x3 information
    d = target - pos1
    v = d / (d * d).sum(axis=1, keepdims=True)
    g = np.concatenate((-(10 * beta / np.log(10)) * v, np.ones((N, 1))), axis=1) / sigma
    var_p = float(np.linalg.inv(g.T @ g)[2, 2])
    p_hat = est.power(x, pos, rss, None)
    assert float(((p_hat - p_true) ** 2).mean()) == pytest.approx(var_p, rel=0.2)
    # the power-known model on the same data: 6 dB off in power becomes a large range bias
    known = GridEstimator(cfg, EstimatorConfig(), B)
    _feed(known, pos, rss)
    x_k = known.estimate(slice(None), pos, rss, None)
    assert float(((x_k - target) ** 2).sum(axis=1).mean()) > 10.0 * crlb


# ------------------------------------------------------------------------ the height


@pytest.mark.parametrize("power", ["known", "unknown"])
def test_noise_free_data_from_60_m_up_give_the_target_with_the_height_known(power: str) -> None:
    cfg = ScenarioConfig(shadowing_std_db=0.0)
    rng = np.random.default_rng(3)
    pos = _geometry(rng, 40)[None]
    target = np.array([25.0, -60.0])
    p = cfg.tx_power_dbm + (4.0 if power == "unknown" else 0.0)
    rss = _rss(pos, target, p, 2.0, dz=60.0)
    right = GridEstimator(cfg, EstimatorConfig(transmit_power=power, height_difference_m=60.0), 1)  # type: ignore[arg-type]
    _feed(right, pos, rss)
    x = right.estimate(slice(None), pos, rss, None)[0]
    assert np.hypot(*(x - target)) < 0.1
    flat = GridEstimator(cfg, EstimatorConfig(transmit_power=power), 1)  # type: ignore[arg-type]
    _feed(flat, pos, rss)
    x_flat = flat.estimate(slice(None), pos, rss, None)[0]
    assert np.hypot(*(x_flat - target)) > 1.0  # the 2-D model is wrong about the range


def test_height_grid_and_crlb_are_the_3d_formulas() -> None:
    from rigid_env.core.fim import fisher_information

    cfg = ScenarioConfig()
    rng = np.random.default_rng(17)
    dz = 35.0
    est = GridEstimator(cfg, EstimatorConfig(grid_spacing_m=50.0, height_difference_m=dz), 1)
    pos = rng.uniform(-300, 300, (1, 6, 2))
    rss = rng.normal(-40, 5, (1, 6))
    _feed(est, pos, rss, per_epoch=3)
    gx, gy = est.grid_x[3], est.grid_y[5]
    s = np.sqrt((pos[0, :, 0] - gx) ** 2 + (pos[0, :, 1] - gy) ** 2 + dz * dz)
    assert est.sse[0, 5, 3] == pytest.approx(
        np.sum((rss[0] - 3.0 + 20 * np.log10(s)) ** 2), rel=1e-12
    )
    # the CRLB's information: the numerical Jacobian of the 3-D mean RSS
    x = np.array([12.0, -40.0])
    h = 1e-6
    jac = np.empty((6, 2))
    for i in range(2):
        e = np.zeros(2)
        e[i] = h
        jac[:, i] = (_rss(pos[0], x + e, 3.0, 2.0, dz) - _rss(pos[0], x - e, 3.0, 2.0, dz)) / (
            2 * h
        )
    want = jac.T @ jac / 25.0
    _, J = est.covariance(x[None], pos, None)
    np.testing.assert_allclose(J[0] - np.eye(2) / est.config.prior_std**2, want, rtol=1e-6)
    np.testing.assert_allclose(fisher_information(pos[0], x, est.b, dz=dz), want, rtol=1e-6)


# ------------------------------------------------------------------------ the simulation


def test_simulation_with_the_power_unknown_runs_the_estimator_kernels() -> None:
    """The epoch kernel's profiled path gives what the estimator class gives on the same
    measurements (bit for bit), an episode is the same alone and in a batch on 1 or 2
    threads, and the reward's log det J is the Schur complement's."""
    from rigid_env.core.simulation import Simulation

    scen = ScenarioConfig(target_sampling="uniform", horizon_epochs=40)
    estc = dataclasses.replace(UNKNOWN, region_m=scen.target_region_m, height_difference_m=20.0)

    def run(batch: int, threads: int) -> tuple[Simulation, np.ndarray]:
        sim = Simulation(scen, estc, RewardConfig(kind="fim"), batch=batch)
        prev = numba.get_num_threads()
        numba.set_num_threads(threads)
        try:
            sim.reset(np.arange(batch), [np.random.default_rng([5, b]) for b in range(batch)])
            acts = np.random.default_rng(1).integers(0, 41, (40, 5, 2))[:, :batch]
            est = []
            for t in range(40):
                sim.step(sim.headings_from_actions(acts[t]))
                est.append(sim.estimate.copy())
        finally:
            numba.set_num_threads(prev)
        return sim, np.array(est)

    from rigid_env.core.kernels import numba_threads_available

    sim, est5 = run(5, min(2, numba_threads_available()))
    _, est1 = run(1, 1)
    np.testing.assert_array_equal(est5[:, :1], est1)
    # the class path on the episodes' measurements: the same grid, estimate and bound
    g = GridEstimator(scen, estc, 5)
    n = 41 * 2
    pos, rss = sim.hist_pos[:, :n], sim.hist_rss[:, :n]
    _feed(g, pos, rss)
    np.testing.assert_array_equal(g.sse, sim.estimator.sse)
    x = g.estimate(slice(None), pos, rss, None, previous=est5[-2])
    np.testing.assert_array_equal(x, sim.estimate)
    C, J = g.covariance(x, pos, None)
    np.testing.assert_array_equal(C, sim.covariance)
    np.testing.assert_array_equal(J, sim.information)
    assert sim.planner_state(0).estimator is estc
    assert float(np.median(sim.error)) < 250.0
