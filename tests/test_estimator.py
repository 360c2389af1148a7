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


# A real episode (RSSSearch-v0, seed 80103403, 45 epochs of a PPO policy): a UAV passed 30 m
# from the target, so the target's basin is narrow and its best grid cell's centre costs more
# (2233) than the wrong local minimum the estimate sat in (2205, 65 m off), while the target
# basin's minimum (2156) is lower. The estimator used to stay in the wrong basin for the rest
# of the episode, with a CRLB of 6 m.
_NARROW_POS = [
    (-125, -125),
    (-125, -122.5),
    (-120.109, -126.04),
    (-120.17, -121.206),
    (-115.542, -128.073),
    (-115.84, -118.706),
    (-111.396, -130.869),
    (-112.626, -114.876),
    (-107.923, -134.466),
    (-110.434, -110.382),
    (-104.984, -138.511),
    (-109.912, -105.409),
    (-101.511, -142.108),
    (-111.121, -100.558),
    (-97.271, -144.757),
    (-111.121, -95.558),
    (-92.897, -147.181),
    (-109.912, -90.706),
    (-88.404, -149.373),
    (-107.564, -86.291),
    (-83.801, -151.327),
    (-106.44, -81.42),
    (-79.103, -153.037),
    (-104.17, -76.965),
    (-74.688, -155.384),
    (-103.13, -72.074),
    (-70.643, -158.323),
    (-100.938, -67.58),
    (-67.046, -161.797),
    (-99.984, -62.672),
    (-63.968, -165.737),
    (-97.871, -58.14),
    (-61.468, -170.067),
    (-97.003, -53.216),
    (-59.595, -174.703),
    (-94.969, -48.648),
    (-58.385, -179.554),
    (-91.891, -44.708),
    (-57.862, -184.527),
    (-87.951, -41.63),
    (-58.037, -189.524),
    (-85.301, -37.39),
    (-57.688, -194.511),
    (-81.705, -33.916),
    (-58.037, -199.499),
    (-78.837, -29.821),
    (-56.659, -204.306),
    (-76.803, -25.253),
    (-54.786, -208.942),
    (-73.725, -21.313),
    (-52.673, -213.473),
    (-69.785, -18.235),
    (-50.325, -217.888),
    (-67.135, -13.994),
    (-47.75, -222.174),
    (-63.538, -10.521),
    (-44.954, -226.319),
    (-61.347, -6.027),
    (-41.945, -230.312),
    (-58.133, -2.197),
    (-38.731, -234.142),
    (-56.422, 2.502),
    (-35.321, -237.799),
    (-53.627, 6.647),
    (-31.724, -241.272),
    (-50.48, 10.532),
    (-27.951, -244.553),
    (-48.852, 15.26),
    (-24.011, -247.631),
    (-46.129, 19.453),
    (-19.915, -250.499),
    (-44.501, 24.181),
    (-15.675, -253.148),
    (-41.778, 28.374),
    (-11.302, -255.572),
    (-40.15, 33.102),
    (-6.808, -257.764),
    (-37.072, 37.042),
    (-2.868, -260.843),
    (-35.038, 41.61),
    (1.228, -263.71),
    (-32.463, 45.896),
    (5.468, -266.36),
    (-31.001, 50.677),
    (9.841, -268.784),
    (-28.426, 54.963),
    (14.335, -270.976),
    (-26.964, 59.744),
    (18.938, -272.93),
    (-24.389, 64.03),
    (23.034, -275.798),
    (-22.927, 68.812),
]
_NARROW_RSS = [
    -28.561,
    -37.339,
    -29.281,
    -29.249,
    -35.022,
    -35.475,
    -37.474,
    -33.05,
    -36.243,
    -30.17,
    -36.05,
    -39.317,
    -36.197,
    -48.777,
    -29.385,
    -43.781,
    -36.612,
    -40.067,
    -32.341,
    -38.675,
    -34.192,
    -49.65,
    -31.26,
    -38.8,
    -29.728,
    -44.246,
    -30.001,
    -35.977,
    -30.616,
    -41.713,
    -26.967,
    -33.316,
    -26.025,
    -49.31,
    -30.487,
    -33.005,
    -28.929,
    -35.48,
    -24.999,
    -29.145,
    -25.976,
    -37.428,
    -23.668,
    -39.592,
    -34.138,
    -46.125,
    -24.204,
    -38.376,
    -28.345,
    -36.768,
    -32.043,
    -47.181,
    -32.949,
    -44.29,
    -32.068,
    -41.682,
    -33.95,
    -40.807,
    -36.472,
    -53.941,
    -31.238,
    -44.408,
    -33.946,
    -31.952,
    -28.929,
    -43.573,
    -43.096,
    -35.772,
    -22.649,
    -47.485,
    -39.095,
    -42.523,
    -37.511,
    -40.899,
    -35.837,
    -47.48,
    -29.435,
    -45.105,
    -34.436,
    -44.46,
    -33.192,
    -50.859,
    -30.377,
    -51.008,
    -34.075,
    -36.739,
    -41.068,
    -42.409,
    -35.702,
    -49.773,
    -40.368,
    -45.762,
]
_NARROW_TARGET = (-34.086, -165.051)


def test_a_narrower_basin_with_a_lower_minimum_wins_over_the_previous_estimate() -> None:
    from rigid_env.core.channel import log_range_coefficient
    from rigid_env.core.kernels.estimator import estimate_one, refine_one, sse_one

    pos, rss = np.array(_NARROW_POS, dtype=float), np.array(_NARROW_RSS, dtype=float)
    n, c, p0 = rss.size, log_range_coefficient(2.0), 3.0
    grid = np.linspace(-500.0, 500.0, 51)
    region = np.array([-500.0, 500.0, -500.0, 500.0])

    def cost(x: float, y: float) -> float:
        d2 = np.maximum((pos[:, 0] - x) ** 2 + (pos[:, 1] - y) ** 2, 1.0)
        return float(((rss - (p0 - c * np.log(d2))) ** 2).sum())

    sse = np.array([[cost(x, y) for x in grid] for y in grid])
    prev = np.array([-88.3, -201.5])  # the wrong basin's minimum, 65 m from the target
    iy, ix = np.unravel_index(int(sse.argmin()), sse.shape)
    cell = np.array([grid[ix], grid[iy]])
    # the old rule keeps prev as the only start: it fits better than the best cell's centre
    assert cost(*prev) <= sse.min() and np.hypot(*(cell - prev)) > 40.0
    a = rss - p0 - c * np.log(1.0)
    S, T, W = np.empty((4, n)), np.empty((2, n)), np.empty((2, n), dtype=np.int64)
    alone = refine_one(*prev, sse_one(*prev, pos, a, n, c, 1.0, 0.0, S, T, W), pos, a, n, c,
                       1.0, 0.0, False, 8, region, 1e-2, S)  # fmt: skip
    assert np.hypot(alone[0] - _NARROW_TARGET[0], alone[1] - _NARROW_TARGET[1]) > 50.0
    out = np.empty(2)
    estimate_one(sse, grid, grid, pos, rss, n, prev, True, True, 8, region, p0, c, 1.0, 0.0, False,
                 out)  # fmt: skip
    assert cost(*out) < cost(*alone) - 40.0  # the lower minimum: 2156 against 2205
    assert np.hypot(out[0] - _NARROW_TARGET[0], out[1] - _NARROW_TARGET[1]) < 15.0
    # with prev next to the best cell (one basin) the estimate is LM from prev alone, as before
    near = out.copy()
    assert cost(*near) <= sse.min() and np.hypot(*(cell - near)) < 40.0
    estimate_one(sse, grid, grid, pos, rss, n, near, True, True, 8, region, p0, c, 1.0, 0.0, False,
                 out)  # fmt: skip
    one = refine_one(*near, sse_one(*near, pos, a, n, c, 1.0, 0.0, S, T, W), pos, a, n, c, 1.0,
                     0.0, False, 8, region, 1e-2, S)  # fmt: skip
    assert tuple(out) == one


def test_add_refuses_wrong_shapes_and_non_finite_values_naming_the_parameter() -> None:
    est = GridEstimator(ScenarioConfig(), EstimatorConfig(), batch=3)
    pos, rss = np.zeros((3, 2, 2)) + 10.0, np.zeros((3, 2)) - 40.0
    before = est.sse.copy()
    with pytest.raises(ValueError, match=r"rss must have shape \(b, I\) = \(2, I\)"):
        est.add(np.array([0, 2]), pos, rss)  # 3 episodes of data for the 2 of idx
    with pytest.raises(ValueError, match=r"positions must have shape \(b, I, 2\) = \(3, 2, 2\)"):
        est.add(slice(None), pos[:, :, :1], rss)
    with pytest.raises(ValueError, match="rss must be finite"):
        est.add(slice(None), pos, np.where(np.eye(3, 2) > 0, np.nan, rss))
    np.testing.assert_array_equal(est.sse, before)  # nothing was added
    assert (est.count == 0).all()
    est.add(slice(None), pos, rss)  # the right shapes still add
    assert (est.count == 2).all() and (est.sse > 0).all()
