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
