from __future__ import annotations

import numpy as np
import pytest

from rigid_env.core.config import EstimatorConfig, ScenarioConfig
from rigid_env.core.estimator import GridEstimator, covariance_crlb
from rigid_env.core.fim import fisher_coefficient


def _fit(positions: np.ndarray, rss: np.ndarray, est: GridEstimator) -> np.ndarray:
    est.reset(slice(None))
    est.add(slice(None), positions[None], rss[None])
    mask = np.ones((1, len(rss)), dtype=bool)
    return est.estimate(slice(None), positions[None], rss[None], mask)[0]


def _noise_free_rss(cfg: ScenarioConfig, positions: np.ndarray, target: np.ndarray) -> np.ndarray:
    from rigid_env.core.channel import mean_rss

    return mean_rss(positions, target, cfg)


@pytest.mark.parametrize("target", [(0.0, 0.0), (37.3, -81.9), (-212.0, 143.5)])
def test_zero_noise_recovers_the_target_to_under_a_metre(target: tuple[float, float]) -> None:
    cfg = ScenarioConfig(shadowing_std_db=0.0)
    est = GridEstimator(cfg, EstimatorConfig(), 1)
    t = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    pos = np.stack((150 * np.cos(t) - 40, 120 * np.sin(t) + 10), axis=1)
    x = _fit(pos, _noise_free_rss(cfg, pos, np.array(target)), est)
    assert np.hypot(*(x - target)) < 1.0


def test_grid_spacing_does_not_limit_accuracy() -> None:
    cfg = ScenarioConfig(shadowing_std_db=0.0)
    target = np.array([13.0, -7.0])  # far from every cell centre of a 50 m grid
    t = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    pos = np.stack((100 * np.cos(t), 100 * np.sin(t)), axis=1)
    rss = _noise_free_rss(cfg, pos, target)
    coarse = _fit(pos, rss, GridEstimator(cfg, EstimatorConfig(grid_spacing_m=50.0), 1))
    no_refine = _fit(
        pos, rss, GridEstimator(cfg, EstimatorConfig(grid_spacing_m=50.0, refine="none"), 1)
    )
    assert np.hypot(*(coarse - target)) < 0.1
    assert np.hypot(*(no_refine - target)) > 5.0


def test_collinear_measurements_keep_both_mirror_solutions() -> None:
    cfg = ScenarioConfig(shadowing_std_db=0.0)
    est = GridEstimator(cfg, EstimatorConfig(), 1)
    target = np.array([40.0, 120.0])  # a cell centre of the default 20 m grid
    pos = np.stack((np.linspace(-200, 200, 30), np.zeros(30)), axis=1)  # all on y = 0
    est.add(slice(None), pos[None], _noise_free_rss(cfg, pos, target)[None])
    ll = est.log_likelihood(0)
    ix = int(np.argmin(np.abs(est.grid_x - 40.0)))
    iy_up = int(np.argmin(np.abs(est.grid_y - 120.0)))
    iy_dn = int(np.argmin(np.abs(est.grid_y + 120.0)))
    # both mirror images are exact fits (log-likelihood 0 up to rounding) and equally likely
    assert ll[iy_up, ix] == pytest.approx(0.0, abs=1e-9)
    assert ll[iy_dn, ix] == pytest.approx(ll[iy_up, ix], abs=1e-9)
    # and they are the two best cells: each a strict local maximum, better than everything else
    order = np.argsort(ll.ravel())[::-1][:2]
    best = {tuple(np.unravel_index(k, ll.shape)) for k in order}
    assert best == {(iy_up, ix), (iy_dn, ix)}


def test_incremental_grid_equals_recomputation() -> None:
    cfg = ScenarioConfig()
    rng = np.random.default_rng(0)
    pos = rng.uniform(-300, 300, (3, 2, 2))
    rss = rng.normal(-40, 5, (3, 2))
    inc = GridEstimator(cfg, EstimatorConfig(grid_spacing_m=50.0), 1)
    for k in range(3):
        inc.add(slice(None), pos[k][None], rss[k][None])
    once = GridEstimator(cfg, EstimatorConfig(grid_spacing_m=50.0), 1)
    once.add(slice(None), pos.reshape(1, 6, 2), rss.reshape(1, 6))
    np.testing.assert_allclose(inc.sse, once.sse, rtol=1e-12)
    # and one cell against the formula written out
    gx, gy = once.grid_x[3], once.grid_y[5]
    s = np.maximum(np.hypot(pos[..., 0] - gx, pos[..., 1] - gy), 1.0)
    direct = np.sum((rss - 3.0 + 20.0 * np.log10(s)) ** 2)
    assert once.sse[0, 5, 3] == pytest.approx(direct, rel=1e-12)


def test_covariance_matches_the_hand_worked_crlb() -> None:
    # target at the origin, one measurement 10 m east and one 10 m north:
    # J = b (e_x e_x^T / 100 + e_y e_y^T / 100) = b / 100 I, so C = 100 / b I.
    b = fisher_coefficient(2.0, 5.0)
    pos = np.array([[[10.0, 0.0], [0.0, 10.0]]])
    C, J = covariance_crlb(
        np.zeros((1, 2)), pos, np.ones((1, 2), dtype=bool), b=b, s0=1.0, prior_std=1e12
    )
    np.testing.assert_allclose(J[0], b / 100.0 * np.eye(2), rtol=1e-12)
    np.testing.assert_allclose(C[0], 100.0 / b * np.eye(2), rtol=1e-9)
    assert b == pytest.approx((20.0 / (5.0 * np.log(10.0))) ** 2)


def test_covariance_stays_finite_with_one_bearing() -> None:
    b = fisher_coefficient(2.0, 5.0)
    pos = np.array([[[100.0, 0.0], [200.0, 0.0]]])  # collinear with the estimate: det J = 0
    C, _ = covariance_crlb(
        np.zeros((1, 2)), pos, np.ones((1, 2), dtype=bool), b=b, s0=1.0, prior_std=700.0
    )
    assert np.all(np.isfinite(C))
    assert C[0, 1, 1] == pytest.approx(700.0**2)  # the unobserved axis falls back to the prior


# ------------------------------------------------------- the kernels against the numpy oracle
# tests/oracle_estimator.py is the numpy estimator the numba kernels replaced. The kernels run
# the same method; their logarithms (LLVM's libm call) and sums may round differently from
# numpy's (SIMD log, pairwise sums), so cell values agree to a few ulps of the cost, and the LM
# iterates, which stop at a 1 cm step, to well within that tolerance.


def _naive_grid_terms(est: GridEstimator, positions: np.ndarray, rss: np.ndarray) -> np.ndarray:
    """One measurement epoch's grid terms, the formula in one unchunked pass."""
    cfg = est.scenario
    s0 = cfg.reference_distance_m
    dx = est.grid_x - positions[..., 0:1]
    dy = est.grid_y - positions[..., 1:2]
    d2 = np.square(dy)[..., :, None] + np.square(dx)[..., None, :]
    offset = rss - cfg.tx_power_dbm - est.c * np.log(s0 * s0)
    r = est.c * np.log(np.maximum(d2, s0 * s0)) + offset[..., None, None]
    return np.asarray(np.square(r).sum(axis=1))


def test_grid_kernel_is_the_formula_for_any_rows() -> None:
    cfg = ScenarioConfig(num_uavs=3)
    B = 7
    est = GridEstimator(cfg, EstimatorConfig(), B)
    rng = np.random.default_rng(0)
    pos = rng.uniform(-300, 300, (B, 3, 2))
    pos[2, 1] = (est.grid_x[10], est.grid_y[31])  # on a cell centre: the clamp s >= s0 acts
    pos[4, 0] = (est.grid_x[3] + 0.4, est.grid_y[3])  # 0.4 m from one
    rss = rng.uniform(-70, -20, (B, 3))
    want = _naive_grid_terms(est, pos, rss)
    est.add(np.arange(B), pos, rss)
    np.testing.assert_allclose(est.sse, want, rtol=1e-13)
    sub = np.array([5, 1, 3])  # not contiguous, not sorted
    est.add(sub, pos[sub], rss[sub])
    want[sub] += _naive_grid_terms(est, pos[sub], rss[sub])
    np.testing.assert_allclose(est.sse, want, rtol=1e-13)
    assert np.isfinite(est.sse).all()


def test_refinement_kernel_alone_batched_and_against_the_oracle() -> None:
    """Each episode's iterates are its own (bit for bit alone or batched, 1 or 2 threads), and
    the kernel lands where the numpy oracle lands, within the 1 cm convergence tolerance."""
    import numba
    import oracle_estimator as oracle

    from rigid_env.core.estimator import refine_gauss_newton

    cfg = ScenarioConfig()
    est = GridEstimator(cfg, EstimatorConfig(), 1)
    rng = np.random.default_rng(3)
    B, N = 11, 40
    pos = rng.uniform(-400, 400, (B, N, 2))
    target = rng.uniform(-200, 200, (B, 2))
    rss = _noise_free_rss(cfg, pos, target[:, None, :]) + rng.normal(0, 5, (B, N))
    # starts: some at the target (converge at once), some far (several LM iterations)
    x0 = target + rng.normal(0, 1, (B, 2)) * np.where(np.arange(B) % 3 == 0, 0.001, 150.0)[:, None]
    mask = np.ones((B, N), dtype=bool)
    mask[::4, N // 2 :] = False  # padded histories
    mask[1, ::3] = False  # and a mask that is not a prefix
    kw = dict(est._kw, iterations=8, region=EstimatorConfig().region_m)
    batch = refine_gauss_newton(x0, pos, rss, mask, **kw)
    alone = np.concatenate(
        [
            refine_gauss_newton(
                x0[b : b + 1], pos[b : b + 1], rss[b : b + 1], mask[b : b + 1], **kw
            )
            for b in range(B)
        ]
    )
    np.testing.assert_array_equal(batch, alone)
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = refine_gauss_newton(x0, pos, rss, mask, **kw)
    finally:
        numba.set_num_threads(threads)
    np.testing.assert_array_equal(batch, one)
    assert not np.array_equal(batch, x0)  # the refinement moved the far starts
    want = oracle.refine_gauss_newton(x0, pos, rss, mask, **kw)
    assert np.abs(batch - want).max() < 1e-2


def test_estimate_and_covariance_kernels_match_the_oracle() -> None:
    import oracle_estimator as oracle

    cfg = ScenarioConfig()
    B, N = 9, 30
    rng = np.random.default_rng(5)
    new = GridEstimator(cfg, EstimatorConfig(), B)
    old = oracle.GridEstimator(cfg, EstimatorConfig(), B)
    target = rng.uniform(-250, 250, (B, 2))
    pos = rng.uniform(-400, 400, (B, N, 2))
    rss = _noise_free_rss(cfg, pos, target[:, None, :]) + rng.normal(0, 5, (B, N))
    for k in range(0, N, 2):
        new.add(slice(None), pos[:, k : k + 2], rss[:, k : k + 2])
        old.add(slice(None), pos[:, k : k + 2], rss[:, k : k + 2])
    np.testing.assert_allclose(new.sse, old.sse, rtol=1e-13)
    mask = np.ones((B, N), dtype=bool)
    prev = target + rng.normal(0, 30, (B, 2))
    x_new = new.estimate(slice(None), pos, rss, mask, previous=prev)
    x_old = old.estimate(slice(None), pos, rss, mask, previous=prev)
    assert np.abs(x_new - x_old).max() < 1e-2
    C_new, J_new = new.covariance(x_old, pos, mask)
    C_old, J_old = old.covariance(x_old, pos, mask)
    np.testing.assert_allclose(J_new, J_old, rtol=1e-12)
    np.testing.assert_allclose(C_new, C_old, rtol=1e-10)
    # and the SSE at the estimate is the grid formula's
    sse = oracle.sse_at(x_old, pos, rss, mask, **new._kw)
    from rigid_env.core.estimator import sse_at

    np.testing.assert_allclose(sse_at(x_old, pos, rss, mask, **new._kw), sse, rtol=1e-12)
