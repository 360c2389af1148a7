"""The estimator's option ``EstimatorConfig(exponent="unknown")``: the path-loss exponent fitted
with the position.

The profiled grid, the Levenberg-Marquardt fit and the Cramer-Rao bound against slow exact
numpy/scipy oracles written here in the design note's units (``P_k = P0 - beta L_k``, ``L_k = 10
log10(max(s_k, s0) / s0)``), a noise-free case whose answer is known by hand, the degenerate
inputs (beta not identifiable), the epoch kernel against the estimator class, and the
exponent-known path against the frozen copy of the old kernels, bit for bit.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import least_squares, minimize_scalar

from rigid_env.core.config import EstimatorConfig, RewardConfig, ScenarioConfig, coerce_config
from rigid_env.core.estimator import (
    EXPONENT_MAX,
    EXPONENT_MIN,
    GridEstimator,
    covariance_crlb,
    exponent_at,
    sse_at,
)
from rigid_env.core.fim import fisher_coefficient

FIT = EstimatorConfig(exponent="unknown")
MISMATCH = "rigid_env/RSSSearchMismatch-v0"


# ------------------------------------------------------------------ oracles (numpy / scipy)


def _L(positions: np.ndarray, x: np.ndarray, s0: float = 1.0, dz: float = 0.0) -> np.ndarray:
    """``L_k = 10 log10(max(s_k, s0) / s0)`` with ``s_k^2 = |x - p_k|^2 + dz^2``, (..., N)."""
    s = np.sqrt(((x[..., None, :] - positions) ** 2).sum(axis=-1) + dz * dz)
    return 10.0 * np.log10(np.maximum(s, s0) / s0)


def _rss(positions: np.ndarray, x: np.ndarray, beta: float, p0: float = 3.0, dz: float = 0.0
         ) -> np.ndarray:  # fmt: skip
    return p0 - beta * _L(positions, x, dz=dz)


def _profile(L: np.ndarray, y: np.ndarray, nominal: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """``(beta, sse)``: the clamped least-squares exponent of ``y = P0 - P ~ beta L`` and its
    cost, summed directly (not from running sums)."""
    sll, syl = (L * L).sum(axis=-1), (y * L).sum(axis=-1)
    beta = np.where(sll > 0, syl / np.where(sll > 0, sll, 1.0), nominal)
    beta = np.clip(beta, EXPONENT_MIN, EXPONENT_MAX)
    return beta, ((y - beta[..., None] * L) ** 2).sum(axis=-1)


def _crlb_3x3(x: np.ndarray, pos: np.ndarray, *, beta: float, sigma: float, prior: float,
              s0: float = 1.0, dz: float = 0.0) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Position block of the inverse 3x3 Fisher information of ``(x, y, beta)`` (prior on the
    position), and the inverse of that block: the mean ``P0 - beta L_k(x)`` has the gradient
    ``-(10 beta / ln 10) v_k`` (``v_k = d_k / (s_k max(s_k, s0))``, the clamp convention of
    ``rigid_env.core.fim.fisher_information_full``) in the position and ``-L_k`` in beta."""
    d = x - pos
    s2 = (d * d).sum(axis=1) + dz * dz
    s = np.sqrt(s2)
    ok = s2 > 1e-100
    v = np.where(ok[:, None], d / np.where(ok, s * np.maximum(s, s0), 1.0)[:, None], 0.0)
    g = np.concatenate((-(10 * beta / np.log(10)) * v, -_L(pos, x, s0, dz)[:, None]), axis=1)
    J3 = g.T @ g / sigma**2
    J3[:2, :2] += np.eye(2) / prior**2
    C = np.linalg.inv(J3)[:2, :2]
    return C, np.linalg.inv(C)


def _geometry(rng: np.random.Generator, n: int) -> np.ndarray:
    """Two noisy tracks crossing the search area (a bearing spread that fixes the target)."""
    t = np.linspace(0.0, 1.0, n // 2)
    a = np.stack((-250 + 400 * t, -200 + 120 * np.sin(3 * t)), axis=1)
    b = np.stack((-220 + 60 * np.cos(4 * t), -150 + 380 * t), axis=1)
    return np.concatenate((a, b)) + rng.normal(0, 2.0, (2 * (n // 2), 2))


def _feed(est: GridEstimator, pos: np.ndarray, rss: np.ndarray, per_epoch: int = 2) -> None:
    for k in range(0, pos.shape[1], per_epoch):
        est.add(slice(None), pos[:, k : k + per_epoch], rss[:, k : k + per_epoch])


# ------------------------------------------------------------------------ configuration


def test_the_option_is_validated_and_round_trips() -> None:
    assert FIT.exponent_unknown and not FIT.power_unknown
    assert not EstimatorConfig().exponent_unknown
    assert EstimatorConfig(exponent="known") == EstimatorConfig()
    with pytest.raises(ValueError, match=r"exponent must be one of .*got 'maybe'"):
        EstimatorConfig(exponent="maybe")  # type: ignore[arg-type]
    # both nuisance parameters at once is refused, naming both
    with pytest.raises(ValueError, match=r"exponent cannot be 'unknown' together with "
                                         r"transmit_power='unknown'.*got 'unknown'"):  # fmt: skip
        EstimatorConfig(exponent="unknown", transmit_power="unknown")
    with pytest.raises(ValueError, match="power_unknown and exponent_unknown"):
        sse_at(np.zeros((1, 2)), np.ones((1, 3, 2)), np.zeros((1, 3)), None, p0=3.0, c=1.0,
               s0=1.0, power_unknown=True, exponent_unknown=True)  # fmt: skip
    # a dict of the fields (JSON, the env's estimator keyword) and the evaluation config's JSON
    assert coerce_config(EstimatorConfig, dataclasses.asdict(FIT), "estimator") == FIT
    with pytest.raises(ValueError, match="exponent"):
        coerce_config(EstimatorConfig, {"exponent": "Unknown"}, "estimator")
    from rigid_env.evaluation.config import EvaluationConfig

    cfg = EvaluationConfig(estimator=FIT)
    back = EvaluationConfig.from_json(cfg.to_json())
    assert back.estimator == FIT and back.to_json()["estimator"]["exponent"] == "unknown"


def test_a_bad_cli_value_names_the_option(capsys: pytest.CaptureFixture[str]) -> None:
    from rigid_env.cli import build_parser

    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["evaluate", "--scenario", MISMATCH, "--estimator-exponent",
                                   "maybe"])  # fmt: skip
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--estimator-exponent" in err and "'maybe'" in err


# ------------------------------------------------------------------------ the grid


@pytest.mark.parametrize("dz", [0.0, 60.0], ids=["dz0", "dz60"])
def test_profiled_grid_is_the_brute_force_minimum_over_the_exponent(dz: float) -> None:
    """Every cell's cost is the minimum over beta in [1, 6] of the cell's sum of squares: the
    closed form summed directly, itself checked against scipy's bounded scalar minimisation at
    a few cells. Random measurements put the exponent inside the interval at some cells and on
    either bound at others; a measurement on a cell centre puts the clamp s0 to work."""
    cfg = ScenarioConfig()
    B, N = 3, 24
    rng = np.random.default_rng(21)
    est = GridEstimator(cfg, dataclasses.replace(FIT, height_difference_m=dz), B)
    pos = rng.uniform(-400, 400, (B, N, 2))
    pos[1, 4] = (est.grid_x[10], est.grid_y[31])
    target = rng.uniform(-200, 200, (B, 2))
    beta = np.array([3.0, 0.5, 8.0])[:, None]  # inside the interval, below it, above it
    rss = 3.0 - beta * _L(pos, target, dz=dz) + rng.normal(0, 6, (B, N))
    _feed(est, pos, rss, per_epoch=3)
    cells = np.stack(np.meshgrid(est.grid_x, est.grid_y), axis=-1)  # (ny, nx, 2)
    seen = set()
    for e in range(B):
        L = _L(pos[e], cells, dz=dz)  # (ny, nx, N)
        y = cfg.tx_power_dbm - rss[e]
        beta, want = _profile(L, y)
        seen |= {"low" if b == EXPONENT_MIN else "high" if b == EXPONENT_MAX else "in"
                 for b in beta.ravel()}  # fmt: skip
        np.testing.assert_allclose(est.sse[e], want, rtol=1e-9, atol=1e-10 * want.max())
        for iy, ix in rng.integers(0, 51, (4, 2)):
            res = minimize_scalar(lambda b, ls=L[iy, ix], ys=y: ((ys - b * ls) ** 2).sum(),
                                  bounds=(1.0, 6.0), method="bounded",
                                  options={"xatol": 1e-10})  # fmt: skip
            # Brent's bounded search stops short of an active bound: the closed form is no
            # worse, and equal to its tolerance
            assert want[iy, ix] <= res.fun * (1 + 1e-12)
            assert want[iy, ix] == pytest.approx(res.fun, rel=1e-6)
    assert seen == {"low", "in", "high"}  # the test covers the clamp on both sides
    est.reset(np.array([1]))
    assert est.count[1] == 0 and not est.sse[1].any() and not est.moments[1].any()


# ------------------------------------------------------------------------ the fit


@pytest.mark.parametrize("dz", [0.0, 40.0], ids=["dz0", "dz40"])
def test_estimate_is_the_three_parameter_least_squares_fit(dz: float) -> None:
    """The kernel's estimate (best profiled cell, then LM with beta profiled) is scipy's
    least-squares fit over (x, y, beta), beta bounded to [1, 6], started near the truth; its
    exponent is that fit's. One episode's true exponent (7) lies beyond the interval: the fit
    then holds beta at 6 and is biased (the minimum lies far from the truth, and scipy started
    near the truth stops at a worse local minimum), so there scipy starts from the kernel's
    estimate and must find it a minimum of the bounded problem."""
    cfg = ScenarioConfig()
    B, N = 6, 60
    rng = np.random.default_rng(5)
    target = rng.uniform(-120, 120, (B, 2))
    pos = np.stack([_geometry(rng, N) for _ in range(B)])
    beta = rng.uniform(1.6, 4.0, B)
    beta[3] = 7.0
    rss = np.stack([_rss(pos[e], target[e], beta[e], dz=dz) for e in range(B)])
    rss += rng.normal(0, 3, (B, N))
    est = GridEstimator(cfg, dataclasses.replace(FIT, height_difference_m=dz,
                                                 refine_iterations=40), B)  # fmt: skip
    _feed(est, pos, rss)
    x = est.estimate(slice(None), pos, rss, None)
    b_hat = est.exponent(x, pos, rss, None)
    for e in range(B):

        def resid(th: np.ndarray, e: int = e) -> np.ndarray:
            return rss[e] - _rss(pos[e], th[:2], th[2], dz=dz)

        start = np.array([*(target[e] + 3.0), beta[e]] if e != 3 else [*x[e], 5.9])
        fit = least_squares(resid, start, bounds=([-np.inf, -np.inf, 1.0], [np.inf, np.inf, 6.0]),
                            xtol=1e-14, ftol=1e-14, gtol=1e-14)  # fmt: skip
        assert np.abs(x[e] - fit.x[:2]).max() < 1e-2, (e, x[e], fit.x)
        assert b_hat[e] == pytest.approx(fit.x[2], abs=1e-4), e
    assert b_hat[3] == EXPONENT_MAX
    # the profiled cost is the cost at the fitted exponent, below the nominal model's
    kw = {"p0": cfg.tx_power_dbm, "c": est.c, "s0": 1.0, "dz": dz}
    profiled = sse_at(x, pos, rss, None, **kw, exponent_unknown=True)
    direct = (rss - np.stack([_rss(pos[e], x[e], b_hat[e], dz=dz) for e in range(B)])) ** 2
    np.testing.assert_allclose(profiled, direct.sum(axis=1), rtol=1e-9)
    assert (sse_at(x, pos, rss, None, **kw) > profiled).all()
    np.testing.assert_array_equal(exponent_at(x, pos, rss, None, **kw), b_hat)


def test_noise_free_data_with_beta_3_give_the_target_and_beta_3() -> None:
    """Measurements generated with beta = 3 and no noise: the fit recovers the target and
    beta = 3 (at the target ``P0 - P_k = 3 L_k`` exactly, so the closed form is 3); the nominal
    model (beta = 2) explains the steeper fall-off with a wrong range and misses the target."""
    cfg = ScenarioConfig(shadowing_std_db=0.0)
    rng = np.random.default_rng(3)
    pos = _geometry(rng, 40)[None]
    target = np.array([35.0, -60.0])
    rss = _rss(pos, target, 3.0)
    fit = GridEstimator(cfg, FIT, 1)
    _feed(fit, pos, rss)
    x = fit.estimate(slice(None), pos, rss, None)
    assert np.hypot(*(x[0] - target)) < 1e-2
    assert fit.exponent(x, pos, rss, None)[0] == pytest.approx(3.0, abs=1e-5)
    assert fit.exponent(target[None], pos, rss, None)[0] == pytest.approx(3.0, rel=1e-12)
    known = GridEstimator(cfg, EstimatorConfig(exponent="known"), 1)
    _feed(known, pos, rss)
    x_known = known.estimate(slice(None), pos, rss, None)
    assert np.hypot(*(x_known[0] - target)) > 10.0


# ------------------------------------------------------------------------ the bound


@pytest.mark.parametrize("dz", [0.0, 60.0], ids=["dz0", "dz60"])
def test_crlb_is_the_inverse_3x3_and_at_least_the_known_exponent_bound(dz: float) -> None:
    rng = np.random.default_rng(13)
    B, N = 6, 25
    pos = rng.uniform(-300, 300, (B, N, 2))
    x = rng.uniform(-100, 100, (B, 2))
    pos[2, 3] = x[2]  # a measurement on the estimate: no direction, inside the clamp
    pos[2, 4] = x[2] + 0.4  # inside the clamp s0 = 1 m (with dz = 0)
    mask = np.ones((B, N), dtype=bool)
    mask[4, 10:] = False
    beta, sigma, prior = 2.7, 4.0, 500.0
    b = fisher_coefficient(beta, sigma)
    kw = {"b": b, "s0": 1.0, "prior_std": prior, "dz": dz}
    C, J = covariance_crlb(x, pos, mask, **kw, exponent_unknown=True)
    C_known, _ = covariance_crlb(x, pos, mask, **kw)
    for e in range(B):
        m = mask[e]
        Cw, Jw = _crlb_3x3(x[e], pos[e, m], beta=beta, sigma=sigma, prior=prior, dz=dz)
        np.testing.assert_allclose(C[e], Cw, rtol=1e-9)
        np.testing.assert_allclose(J[e], Jw, rtol=1e-9, atol=1e-12 * np.abs(Jw).max())
        # Loewner order: estimating beta too can only cost information
        assert np.linalg.eigvalsh(C[e] - C_known[e]).min() > -1e-9 * np.trace(C[e])
        assert np.trace(C[e]) > 1.01 * np.trace(C_known[e])
    # the estimator's bound is evaluated at the exponent fitted at the estimate
    cfg = ScenarioConfig(shadowing_std_db=sigma)
    est = GridEstimator(cfg, dataclasses.replace(FIT, prior_std_m=prior, height_difference_m=dz),
                        B)  # fmt: skip
    rss = _rss(pos, x, beta, dz=dz) + rng.normal(0, sigma, (B, N))
    b_hat = est.exponent(x, pos, rss, mask)
    C_est, _ = est.covariance(x, pos, mask, rss)
    want, _ = covariance_crlb(x, pos, mask, **{**kw, "b": fisher_coefficient(b_hat, sigma)},
                              exponent_unknown=True)  # fmt: skip
    np.testing.assert_allclose(C_est, want, rtol=1e-12)
    with pytest.raises(ValueError, match="rss must be given"):
        est.covariance(x, pos, mask)


def test_degenerate_measurements_give_finite_estimates_and_bounds() -> None:
    """beta is not identifiable with every measurement inside the clamp s0 (``L_k = 0``): the
    fitted exponent is the nominal one, and the bound is the known-exponent one, finite
    through the prior; one measurement, or none, gives finite estimates and bounds too."""
    cfg = ScenarioConfig()
    kw = {"p0": cfg.tx_power_dbm, "c": 5 * 2.0 / np.log(10), "s0": 1.0}
    x = np.array([[10.0, 20.0]])
    near = x[:, None] + np.array([[0.3, 0.0], [0.0, -0.5], [0.2, 0.2]])[None]  # all s < s0
    rss = np.array([[3.0, 2.0, 4.0]])
    assert exponent_at(x, near, rss, None, **kw)[0] == 2.0
    assert np.isfinite(sse_at(x, near, rss, None, **kw, exponent_unknown=True)).all()
    ckw = {"b": 3.0, "s0": 1.0, "prior_std": 354.0}
    C, _ = covariance_crlb(x, near, None, **ckw, exponent_unknown=True)
    np.testing.assert_array_equal(C, covariance_crlb(x, near, None, **ckw)[0])
    empty = np.zeros((1, 3), dtype=bool)
    C0, _ = covariance_crlb(x, near, empty, **ckw, exponent_unknown=True)
    np.testing.assert_allclose(C0[0], 354.0**2 * np.eye(2))
    for n in (1, 2):  # one epoch of one or two UAVs: a single range, beta and range confounded
        est = GridEstimator(cfg, FIT, 1)
        pos = np.array([[[-100.0, 40.0], [120.0, -30.0]]])[:, :n]
        r = np.array([[-45.0, -60.0]])[:, :n]
        est.add(slice(None), pos, r)
        xe = est.estimate(slice(None), pos, r, None)
        C, _ = est.covariance(xe, pos, None, r)
        beta = est.exponent(xe, pos, r, None)
        assert np.isfinite(est.sse).all() and np.isfinite(xe).all() and np.isfinite(C).all()
        assert EXPONENT_MIN <= beta[0] <= EXPONENT_MAX
        assert np.linalg.eigvalsh(C[0]).min() > 0.0


# ------------------------------------------------------------------------ exponent known


def test_exponent_known_is_the_old_kernels_bit_for_bit() -> None:
    """``exponent="known"`` through the estimator class (the kernels' integer model code) is
    the frozen copy of the kernels before the model options, every grid cell, estimate,
    covariance and information equal, epoch by epoch."""
    import frozen_kernels_main as old

    cfg = ScenarioConfig()
    est = GridEstimator(cfg, EstimatorConfig(exponent="known"), 1)
    grid = est.grid_x
    assert np.array_equal(grid, est.grid_y) and np.array_equal(grid, np.linspace(-500, 500, 51))
    region = np.array(est.config.region_m)
    rng = np.random.default_rng(8)
    pos = _geometry(rng, 60)
    target = np.array([80.0, -40.0])
    rss = _rss(pos, target, 2.6) + rng.normal(0, 5, 60)
    sse_old, e_old, e_new = np.zeros((51, 51)), np.zeros(2), None
    C_old, J_old = np.empty((2, 2)), np.empty((2, 2))
    for ep in range(30):
        sl = slice(2 * ep, 2 * ep + 2)
        n = 2 * ep + 2
        est.add(slice(None), pos[None, sl], rss[None, sl])
        old.grid_add_one(sse_old, grid, grid, pos[sl], rss[sl], 3.0, est.c, 1.0)
        np.testing.assert_array_equal(est.sse[0], sse_old)
        e_new = est.estimate(slice(None), pos[None, :n], rss[None, :n], None,
                             previous=None if e_new is None else e_new)  # fmt: skip
        old.estimate_one(sse_old, grid, grid, pos, rss, n, e_old, ep > 0, True, 8, region, 3.0,
                         est.c, 1.0, e_old)  # fmt: skip
        np.testing.assert_array_equal(e_new[0], e_old)
        C, J = est.covariance(e_new, pos[None, :n], None)
        old.crlb_one(e_old, pos, n, est.b, 1.0, est.config.prior_std, C_old, J_old)
        np.testing.assert_array_equal(C[0], C_old)
        np.testing.assert_array_equal(J[0], J_old)


# ------------------------------------------------------------------------ the simulation


def test_simulation_with_the_exponent_unknown_runs_the_estimator_kernels() -> None:
    """On the mismatched-channel scenario the epoch kernel's exponent path gives what the
    estimator class gives on the same measurements (grid, estimate and bound, bit for bit),
    and the planners' model takes the exponent as its nuisance (``exponent_unknown``)."""
    from rigid_env.core.fim import planner_model
    from rigid_env.core.simulation import Simulation
    from rigid_env.envs.scenarios import SCENARIOS

    sc = SCENARIOS[MISMATCH]
    scen = dataclasses.replace(sc.config(), horizon_epochs=20)
    estc = dataclasses.replace(sc.estimator_config(), exponent="unknown")
    B, I = 3, scen.num_uavs
    sim = Simulation(scen, estc, RewardConfig(kind="fim"), batch=B)
    sim.reset(np.arange(B), [np.random.default_rng([4, b]) for b in range(B)])
    acts = np.random.default_rng(1).integers(0, scen.num_headings, (20, B, I))
    est = []
    for t in range(20):
        sim.step(sim.headings_from_actions(acts[t]))
        est.append(sim.estimate.copy())
    assert sim.estimator.moments.shape == (B, 3, *estc.grid_shape)
    g = GridEstimator(scen, estc, B)
    n = 21 * I
    pos, rss = sim.hist_pos[:, :n], sim.hist_rss[:, :n]
    _feed(g, pos, rss, per_epoch=I)
    np.testing.assert_array_equal(g.sse, sim.estimator.sse)
    x = g.estimate(slice(None), pos, rss, None, previous=est[-2])
    np.testing.assert_array_equal(x, sim.estimate)
    C, J = g.covariance(x, pos, None, rss)
    np.testing.assert_array_equal(C, sim.covariance)
    np.testing.assert_array_equal(J, sim.information)
    assert np.isfinite(sim.covariance).all()
    model = planner_model(sim.planner_state(0))
    assert model.exponent_unknown and not model.power_unknown
    assert sim.planner_state(0).estimator is estc
    # and the FIM planner decides on the exponent's Schur complement: as the numpy oracle
    from rigid_env.baselines.fim import FIMPolicy, all_candidates
    from rigid_env.core.fim import fim_det, fisher_information

    for b in range(B):
        st = sim.planner_state(b)
        act = FIMPolicy().act(st)
        placed = st.measurement_positions
        for i, cands in enumerate(all_candidates(st)):
            d = [fim_det(fisher_information(np.vstack((placed, c[None])), st.estimate, model.b,
                                            dz=model.dz, exponent_unknown=True))
                 for c in cands]  # fmt: skip
            assert d[act[i]] == pytest.approx(max(d), rel=1e-9)
            placed = np.vstack((placed, cands[act[i]][None]))
