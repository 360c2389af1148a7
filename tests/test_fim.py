"""Fisher information: closed form against a numerical Jacobian, singular cases, candidates."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rigid_env.core.fim import (
    fim_det,
    fim_det_with_candidates,
    fisher_coefficient,
    fisher_information,
    planner_fisher_coefficient,
)

P0, BETA, SIGMA, S0 = 3.0, 2.0, 5.0, 1.0


def mean_rss(x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Mean of the path-loss model, ``P0 - 10 beta log10(s / s0)``, at target ``x``."""
    s = np.maximum(np.linalg.norm(x - p, axis=-1), S0)
    return P0 - 10.0 * BETA * np.log10(s / S0)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 12))
def test_closed_form_matches_numerical_jacobian(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    p = rng.uniform(-300.0, 300.0, (n, 2))
    x = rng.uniform(-100.0, 100.0, 2)
    p = p[np.linalg.norm(p - x, axis=1) > 5.0]  # away from the s >= s0 clamp
    if p.shape[0] == 0:
        return
    # J = H^T H / sigma^2 with H the Jacobian of the mean RSS w.r.t. the target (Gaussian noise)
    h = 1e-5
    H = np.stack(
        [(mean_rss(x + h * e, p) - mean_rss(x - h * e, p)) / (2 * h) for e in np.eye(2)], axis=1
    )
    J_num = H.T @ H / SIGMA**2
    b = fisher_coefficient(BETA, SIGMA)
    J = fisher_information(p, x, b, s0=S0)
    # The tolerance is the central difference's own error bound, not a constant tuned to a
    # seed. Per entry of H: truncation h^2 / 6 |f'''| with |f'''| <= 2 c / s^3 for
    # f = P0 - c ln s, c = 10 beta / ln 10; rounding eps |f| / h of the two evaluations; and
    # the step itself, (x + h) - (x - h) = 2 h only to eps |x| / h relative. A J entry sums
    # H_ka H_kb, so its error is at most sum |H_ka| d_kb + d_ka |H_kb| + d_ka d_kb: a relative
    # tolerance per entry fails where that sum cancels (the off-diagonal entry near 0, 1.6e-6
    # relative error in about 1 of 5 draws).
    eps = np.finfo(np.float64).eps
    s = np.linalg.norm(p - x, axis=1)
    c = 10.0 * BETA / math.log(10.0)
    d_f = (h**2 / 6.0) * 2.0 * c / s**3 + 2.0 * eps * np.abs(mean_rss(x, p)) / h
    d = d_f[:, None] + np.abs(H) * eps * (np.abs(x).max() + h) / h  # (n, 2): bound on |dH|
    bound = (np.abs(H).T @ d + d.T @ np.abs(H) + d.T @ d) / SIGMA**2
    err = np.abs(J - J_num)
    # factor 4: slack for the rounding of the closed form and of H^T H themselves
    assert np.all(err <= 4.0 * bound + 4.0 * eps * np.abs(J)), (err, bound)


def test_coefficient_default() -> None:
    assert fisher_coefficient(2.0, 5.0) == pytest.approx((20.0 / (5.0 * math.log(10.0))) ** 2)
    assert planner_fisher_coefficient(2.0, 0.0) == 1.0
    with pytest.raises(ValueError, match="shadowing_std_db"):
        fisher_coefficient(2.0, 0.0)


def test_det_zero_when_collinear_with_estimate() -> None:
    x = np.array([10.0, -5.0])
    direction = np.array([0.6, 0.8])
    p = x + np.array([-200.0, -50.0, 30.0, 400.0])[:, None] * direction
    J = fisher_information(p, x, fisher_coefficient(BETA, SIGMA))
    assert float(fim_det(J)) == pytest.approx(0.0, abs=1e-12 * np.abs(J).max() ** 2)
    # a measurement off the line makes it regular
    J2 = fisher_information(np.vstack((p, [[50.0, 50.0]])), x, 1.0)
    assert float(fim_det(J2)) > 0.0


def test_det_with_candidates_equals_accumulated() -> None:
    rng = np.random.default_rng(1)
    past = rng.uniform(-200.0, 200.0, (7, 2))
    cands = rng.uniform(-200.0, 200.0, (5, 2, 2))  # 5 candidates, 2 new positions each
    x = np.array([3.0, 4.0])
    b = fisher_coefficient(BETA, SIGMA)
    J0 = fisher_information(past, x, b)
    got = fim_det_with_candidates(J0, cands, x, b)
    want = [fim_det(fisher_information(np.vstack((past, c)), x, b)) for c in cands]
    np.testing.assert_allclose(got, want, rtol=1e-12)


# --------------------------------------------- the estimator's model: power unknown, height


def _mean3(theta: np.ndarray, p: np.ndarray, dz: float) -> np.ndarray:
    """Mean RSS of the model with ``theta = (x, y, P0)`` and the 3-D range."""
    s = np.maximum(np.sqrt(((theta[:2] - p) ** 2).sum(axis=-1) + dz * dz), S0)
    return theta[2] - 10.0 * BETA * np.log10(s / S0)


@pytest.mark.parametrize("dz", [0.0, 40.0], ids=["dz0", "dz40"])
def test_three_parameter_information_and_its_schur_complement(dz: float) -> None:
    from rigid_env.core.fim import fisher_information_full

    rng = np.random.default_rng(21)
    p = rng.uniform(-300.0, 300.0, (15, 2))
    x = np.array([20.0, -35.0])
    theta = np.array([x[0], x[1], P0])
    # the 3x3 against the numerical Jacobian of the mean in (x, y, P0)
    h = 1e-5
    H = np.stack([(_mean3(theta + h * e, p, dz) - _mean3(theta - h * e, p, dz)) / (2 * h)
                  for e in np.eye(3)], axis=1)  # fmt: skip
    J3 = fisher_information_full(p, x, path_loss_exponent=BETA, shadowing_std_db=SIGMA, dz=dz)
    np.testing.assert_allclose(J3, H.T @ H / SIGMA**2, rtol=1e-6, atol=1e-9)
    assert J3[2, 2] == pytest.approx(15 / SIGMA**2)
    # its position block is the known-power information; the bound's position block with the
    # power unknown is the inverse of the Schur complement
    b = fisher_coefficient(BETA, SIGMA)
    np.testing.assert_allclose(J3[:2, :2], fisher_information(p, x, b, dz=dz), rtol=1e-12)
    schur = fisher_information(p, x, b, dz=dz, power_unknown=True)
    np.testing.assert_allclose(np.linalg.inv(np.linalg.inv(J3)[:2, :2]), schur, rtol=1e-9)
    # a mask counts only its measurements, the count n included
    mask = np.arange(15) < 9
    np.testing.assert_allclose(
        fisher_information(p, x, b, dz=dz, power_unknown=True, mask=mask),
        fisher_information(p[:9], x, b, dz=dz, power_unknown=True),
        rtol=1e-12,
    )


def _mean_beta(theta: np.ndarray, p: np.ndarray, dz: float) -> np.ndarray:
    """Mean RSS at target ``theta[:2]`` with the exponent ``theta[2]``, the power known."""
    s = np.maximum(np.sqrt(((theta[:2] - p) ** 2).sum(axis=-1) + dz * dz), S0)
    return P0 - 10.0 * theta[2] * np.log10(s / S0)


@pytest.mark.parametrize("dz", [0.0, 40.0], ids=["dz0", "dz40"])
def test_the_exponents_schur_complement_is_the_inverse_bounds_position_block(dz: float) -> None:
    # the 3x3 information of (x, y, beta) from the numerical Jacobian of the mean; the position
    # block of its inverse is the inverse of fisher_information(exponent_unknown=True)
    rng = np.random.default_rng(22)
    p = rng.uniform(-300.0, 300.0, (15, 2))
    x = np.array([20.0, -35.0])
    for beta in (BETA, 3.3):  # b at the exponent it is evaluated at; the rest is geometry
        theta = np.array([x[0], x[1], beta])
        h = 1e-6
        H = np.stack([(_mean_beta(theta + h * e, p, dz) - _mean_beta(theta - h * e, p, dz))
                      / (2 * h) for e in np.eye(3)], axis=1)  # fmt: skip
        J3 = H.T @ H / SIGMA**2
        b = fisher_coefficient(beta, SIGMA)
        schur = fisher_information(p, x, b, dz=dz, exponent_unknown=True)
        np.testing.assert_allclose(np.linalg.inv(np.linalg.inv(J3)[:2, :2]), schur, rtol=1e-6)
        # estimating beta costs information (Loewner order), never more than there was
        gap = fisher_information(p, x, b, dz=dz) - schur
        assert np.linalg.eigvalsh(gap).min() > -1e-12 * np.abs(gap).max()
    # a mask counts only its measurements in every sum
    mask = np.arange(15) < 9
    b = fisher_coefficient(BETA, SIGMA)
    np.testing.assert_allclose(
        fisher_information(p, x, b, dz=dz, exponent_unknown=True, mask=mask),
        fisher_information(p[:9], x, b, dz=dz, exponent_unknown=True),
        rtol=1e-12,
    )
    # every measurement inside the clamp: beta does not enter, the known-exponent information
    near = x + rng.uniform(-0.5, 0.5, (5, 2))
    np.testing.assert_array_equal(
        fisher_information(near, x, b, exponent_unknown=True), fisher_information(near, x, b)
    )


def test_both_nuisances_at_once_are_refused() -> None:
    from rigid_env.core.fim import fisher_weights

    p, x = np.full((3, 2), 10.0), np.zeros(2)
    for f in (fisher_information, fisher_weights):
        with pytest.raises(ValueError, match="power_unknown=True, exponent_unknown=True"):
            f(p, x, 1.0, power_unknown=True, exponent_unknown=True)


def test_ranges_in_one_direction_carry_the_exponent_not_the_range() -> None:
    # measurements on one ray from the target: the log ranges explain much of the changes of
    # the RSS along the ray that the range does (1/s_k against ln s_k over 50-400 m), so with
    # beta unknown about half the radial information goes with it (0.48 of it here); a ring
    # centred on the target (all l_k alike, sum v_k = 0) loses nothing
    x = np.array([0.0, 0.0])
    ray = np.stack((np.linspace(50.0, 400.0, 12), np.zeros(12)), axis=1)
    known = fisher_information(ray, x, 2.0)
    unknown = fisher_information(ray, x, 2.0, exponent_unknown=True)
    assert 0.3 * known[0, 0] < unknown[0, 0] < 0.6 * known[0, 0]
    t = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    ring = np.stack((200 * np.cos(t), 200 * np.sin(t)), axis=1)
    np.testing.assert_allclose(
        fisher_information(ring, x, 2.0, exponent_unknown=True),
        fisher_information(ring, x, 2.0),
        rtol=1e-9,
        atol=1e-15,
    )


def test_a_ring_around_the_target_carries_no_power_coupling() -> None:
    # sum_k d_k / s_k^2 over a ring of evenly spaced points vanishes inside it (the 2-D field
    # of a uniform ring), so estimating the power costs nothing there
    t = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    p = np.stack((200 * np.cos(t), 200 * np.sin(t)), axis=1)
    x = np.array([30.0, -50.0])
    known = fisher_information(p, x, 2.0)
    np.testing.assert_allclose(fisher_information(p, x, 2.0, power_unknown=True), known, rtol=1e-9)
    # while on one side of the target most of the information about the range goes with P0
    side = p[:8] + np.array([300.0, 0.0])
    unknown = fisher_information(side, x, 2.0, power_unknown=True)
    assert fim_det(unknown) < 0.5 * fim_det(fisher_information(side, x, 2.0))


@pytest.mark.parametrize(
    "power_unknown, exponent_unknown",
    [(False, False), (True, False), (False, True)],
    ids=["known", "power", "exponent"],
)
def test_weights_are_the_traces_of_each_measurements_term(
    power_unknown: bool, exponent_unknown: bool
) -> None:
    from rigid_env.core.fim import fisher_weights

    rng = np.random.default_rng(4)
    p = rng.uniform(-200.0, 200.0, (12, 2))
    x = np.array([5.0, 9.0])
    for dz in (0.0, 25.0):
        kw = {"power_unknown": power_unknown, "exponent_unknown": exponent_unknown}
        w = fisher_weights(p, x, 3.0, dz=dz, **kw)
        J = fisher_information(p, x, 3.0, dz=dz, **kw)
        assert w.sum() == pytest.approx(np.trace(J), rel=1e-12)
    if not (power_unknown or exponent_unknown):  # 2-D: the weight b / max(s, s0)^2 it always was
        d2 = ((x - p) ** 2).sum(axis=1)
        np.testing.assert_array_equal(fisher_weights(p, x, 3.0), 3.0 / np.maximum(d2, 1.0))


@pytest.mark.parametrize("exponent", [False, True], ids=["power", "exponent"])
def test_schur_kernels_match_numpy(exponent: bool) -> None:
    from rigid_env.core.kernels import fim as kfim

    rng = np.random.default_rng(806)
    meas = rng.uniform(-200, 200, (30, 2))
    x = rng.uniform(-20, 20, 2)
    meas[3] = x  # no direction, but counted for the power
    meas[5] = x + 0.4  # inside the clamp: no information about the exponent
    b, dz = 3.0, 30.0
    nuisance = {"exponent_unknown": True} if exponent else {"power_unknown": True}
    for dz2 in (0.0, dz * dz):
        h = float(np.sqrt(dz2))
        J = np.zeros((2, 2))
        kfim.fim_add(J, meas, x, b, 1.0, dz2)
        np.testing.assert_allclose(J, fisher_information(meas, x, b, dz=h), rtol=1e-13)
        M = np.zeros(6)
        kfim.moments_add(M, meas, x, b, 1.0, dz2, exponent)
        want = fisher_information(meas, x, b, dz=h, **nuisance)
        assert kfim.moments_det(M) == pytest.approx(float(fim_det(want)), rel=1e-10)
        cand = rng.uniform(-200, 200, (41, 2, 2))
        dets = [fim_det(fisher_information(np.vstack((meas, c)), x, b, dz=h, **nuisance))
                for c in cand]  # fmt: skip
        np.testing.assert_allclose(
            kfim.moments_det_candidates(M, cand, x, b, 1.0, dz2, exponent), dets, rtol=1e-10
        )
        # the greedy decision, UAV by UAV, against numpy's argmax of the Schur determinant
        per_uav = rng.uniform(-200, 200, (3, 41, 2))
        placed = meas
        acts = kfim.moments_decide_sequential(meas, per_uav, x, b, 1.0, dz2, exponent)
        for i, a in enumerate(acts):
            d = [fim_det(fisher_information(np.vstack((placed, c[None])), x, b, dz=h,
                                            **nuisance)) for c in per_uav[i]]  # fmt: skip
            assert d[a] == pytest.approx(max(d), rel=1e-12)
            placed = np.vstack((placed, per_uav[i, a][None]))
