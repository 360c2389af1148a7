"""Maximum-likelihood target estimator: incremental likelihood grid plus local refinement.

The shadowing is Gaussian in dB, so the ML estimate is the nonlinear least-squares fit

``x_hat = argmin_x sum_k (P_k - P0 + 10 beta log10(max(||x - p_k||, s0) / s0))^2``

(method.md section 2). The global step keeps the sum of squared residuals on a grid over the
search region and adds each new measurement's term to every cell, so both basins of a mirror
ambiguity stay visible; the local step runs damped Gauss-Newton (Levenberg-Marquardt) from the
better of the best cell and the previous estimate, so the grid spacing does not limit the
accuracy. The uncertainty is the Cramer-Rao bound at the estimate, ``C = (J(x_hat) + I /
sigma_p^2)^-1``, with a weak prior ``sigma_p`` that keeps ``C`` finite while the measurements
cannot yet fix both coordinates.

Everything is batched over a leading episode axis ``B`` (``B = 1`` for a single env).
"""

from __future__ import annotations

import numpy as np

from rigid_env._types import BoolArray, FloatArray
from rigid_env.channel import log_range_coefficient
from rigid_env.config import EstimatorConfig, ScenarioConfig
from rigid_env.fim import fisher_coefficient, fisher_information

__all__ = ["GridEstimator", "covariance_crlb", "refine_gauss_newton", "sse_at"]

# The CRLB needs sigma > 0; a noise-free scenario gets the bound of a nearly noise-free one.
_MIN_SIGMA_DB = 1e-6


def sse_at(
    x: FloatArray,
    positions: FloatArray,
    rss: FloatArray,
    mask: BoolArray | None,
    *,
    p0: float,
    c: float,
    s0: float,
) -> FloatArray:
    """Sum of squared dB residuals at candidate targets ``x`` (B, 2); returns (B,).

    ``mask`` (B, N) marks the real measurements of a padded batch (None: all are real).
    """
    a = rss - p0 - c * np.log(s0 * s0)
    return _evaluate(x, positions, a, mask, c, s0 * s0)[0]


def _evaluate(
    x: FloatArray,
    positions: FloatArray,
    a: FloatArray,
    mask: BoolArray | None,
    c: float,
    s02: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Cost ``(B,)``, residuals ``(B, N)``, offsets ``x - p`` ``(B, N, 2)``, ``s^2`` ``(B, N)``.

    ``r_k = a_k + c ln(max(s_k^2, s0^2))`` with ``a_k = P_k - P0 - c ln s0^2``.
    """
    # (matmul rather than einsum: on the small arrays of one episode it is several times faster)
    d = x[:, None, :] - positions
    s2 = d[..., 0] * d[..., 0]
    s2 += d[..., 1] * d[..., 1]
    r = np.log(np.maximum(s2, s02))
    r *= c
    r += a
    if mask is not None:
        r *= mask
    return np.matmul(r[:, None, :], r[:, :, None])[:, 0, 0], r, d, s2


def refine_gauss_newton(
    x0: FloatArray,
    positions: FloatArray,
    rss: FloatArray,
    mask: BoolArray | None,
    *,
    p0: float,
    c: float,
    s0: float,
    iterations: int,
    region: tuple[float, float, float, float],
    tol_m: float = 1e-2,
    initial: tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None = None,
) -> FloatArray:
    """Levenberg-Marquardt refinement of the least-squares target fit.

    Parameters
    ----------
    x0 : ndarray of shape (B, 2)
        Starting points.
    positions : ndarray of shape (B, N, 2)
        Measurement positions (padded).
    rss : ndarray of shape (B, N)
        Measured RSS [dBm] (padded).
    mask : ndarray of shape (B, N) or None
        Which entries are real measurements (None: all).
    p0, c, s0 : float
        ``P0``, :func:`~rigid_env.channel.log_range_coefficient`, ``s0``.
    iterations : int
        Most LM iterations. A step is kept only where it lowers the cost, else the damping
        grows; an episode whose Gauss-Newton step is shorter than ``tol_m`` stops there, so
        each episode's iterates do not depend on the other episodes of the batch.
    region : (x_min, x_max, y_min, y_max)
        The estimate is kept inside the search region.
    tol_m : float
        Convergence tolerance on the step [m].
    initial : tuple, optional
        :func:`_evaluate` at ``x0`` when the caller has it already.

    Returns
    -------
    x : ndarray of shape (B, 2)
    """
    x = np.array(x0, dtype=np.float64)
    lo = np.array([region[0], region[2]])
    hi = np.array([region[1], region[3]])
    s02 = s0 * s0
    a = rss - p0 - c * np.log(s02)
    cost, r, d, s2 = _evaluate(x, positions, a, mask, c, s02) if initial is None else initial
    mu = np.full(x.shape[0], 1e-6)
    active = np.ones(x.shape[0], dtype=bool)
    eye = np.eye(2)
    for _ in range(iterations):
        # dr/dx = 2 c (x - p) / s^2 outside the clamp, 0 inside it (the model is flat there)
        g = np.where(s2 > s02, 2.0 * c / np.maximum(s2, s02), 0.0)
        if mask is not None:
            g *= mask
        jac = d * g[..., None]  # (B, N, 2)
        H = np.matmul(jac.transpose(0, 2, 1), jac)  # J^T J, (B, 2, 2)
        grad = np.matmul(r[:, None, :], jac)[:, 0]  # J^T r, (B, 2)
        # Newton: add sum_k r_k Hess(r_k), Hess(r_k) = g_k (I - 2 d_k d_k^T / s_k^2). With
        # 5 dB residuals Gauss-Newton alone converges only linearly; where the full Hessian
        # is not positive definite (far from a minimum) keep the Gauss-Newton matrix.
        q = r * g / np.maximum(s2, s02)
        Hn = H + np.matmul(r[:, None, :], g[:, :, None]) * eye
        Hn -= 2.0 * np.matmul((d * q[..., None]).transpose(0, 2, 1), d)
        pd = (Hn[:, 0, 0] > 0.0) & (Hn[:, 0, 0] * Hn[:, 1, 1] - Hn[:, 0, 1] * Hn[:, 1, 0] > 0.0)
        H = np.where(pd[:, None, None], Hn, H)
        # scale-aware Levenberg-Marquardt damping; the floor keeps H + damp I invertible
        H += (mu * (np.trace(H, axis1=1, axis2=2) + 1e-12))[:, None, None] * eye
        step = np.linalg.solve(H, -grad[..., None])[..., 0]
        small = step[:, 0] * step[:, 0] + step[:, 1] * step[:, 1] < tol_m * tol_m
        x_new = np.minimum(np.maximum(x + step, lo), hi)
        # converged: take the last (negligible) step without another evaluation, then freeze,
        # so that each episode's iterates are the same alone or in a batch
        conv = small & active
        if conv.any():
            x = np.where(conv[:, None], x_new, x)
            active = active & ~small
        if not active.any():
            return x
        cost_n, r_n, d_n, s2_n = _evaluate(x_new, positions, a, mask, c, s02)
        better = (cost_n < cost) & active
        if better.all():
            x, cost, r, d, s2 = x_new, cost_n, r_n, d_n, s2_n
        elif better.any():
            x = np.where(better[:, None], x_new, x)
            cost = np.where(better, cost_n, cost)
            r = np.where(better[:, None], r_n, r)
            d = np.where(better[:, None, None], d_n, d)
            s2 = np.where(better[:, None], s2_n, s2)
        mu = np.where(better, mu * 0.3, mu * 10.0)
    return x


def covariance_crlb(
    x: FloatArray,
    positions: FloatArray,
    mask: BoolArray | None,
    *,
    b: float,
    s0: float,
    prior_std: float,
) -> tuple[FloatArray, FloatArray]:
    """Cramer-Rao covariance at ``x`` with a weak isotropic prior.

    Returns ``(C, J)``, both ``ndarray of shape (B, 2, 2)``; ``J`` includes the prior's
    information ``I / prior_std^2``, so it is positive definite and ``C = J^-1`` finite.
    """
    J = fisher_information(positions, x, b, s0=s0, mask=mask)
    J = J + np.eye(2) / (prior_std * prior_std)
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    C = np.empty_like(J)
    C[:, 0, 0] = J[:, 1, 1] / det
    C[:, 1, 1] = J[:, 0, 0] / det
    C[:, 0, 1] = C[:, 1, 0] = -J[:, 0, 1] / det
    return C, J


class GridEstimator:
    """Batched incremental ML estimator over ``batch`` episodes.

    Parameters
    ----------
    scenario : ScenarioConfig
        Supplies the channel parameters ``P0``, ``beta``, ``s0``, ``sigma``.
    config : EstimatorConfig
        Grid region and spacing, refinement, prior.
    batch : int
        Number of episodes ``B``.

    Attributes
    ----------
    grid_x, grid_y : ndarray of shape (nx,), (ny,)
        Cell centres [m].
    sse : ndarray of shape (B, ny, nx)
        Sum of squared dB residuals of each cell over every measurement so far.
    """

    def __init__(self, scenario: ScenarioConfig, config: EstimatorConfig, batch: int) -> None:
        self.scenario = scenario
        self.config = config
        x0, x1, y0, y1 = config.region_m
        h = config.grid_spacing_m
        nx = int(np.floor((x1 - x0) / h + 1e-9)) + 1
        ny = int(np.floor((y1 - y0) / h + 1e-9)) + 1
        # Centre the lattice in the region so that it is symmetric when the region is.
        self.grid_x = x0 + 0.5 * ((x1 - x0) - (nx - 1) * h) + h * np.arange(nx)
        self.grid_y = y0 + 0.5 * ((y1 - y0) - (ny - 1) * h) + h * np.arange(ny)
        self.sse = np.zeros((batch, ny, nx))
        self.c = log_range_coefficient(scenario.path_loss_exponent)
        self.b = fisher_coefficient(
            scenario.path_loss_exponent, max(scenario.shadowing_std_db, _MIN_SIGMA_DB)
        )
        self._kw = {"p0": scenario.tx_power_dbm, "c": self.c, "s0": scenario.reference_distance_m}

    def reset(self, idx: slice | np.ndarray) -> None:
        """Forget every measurement of the episodes ``idx``."""
        self.sse[idx] = 0.0

    def add(self, idx: slice | np.ndarray, positions: FloatArray, rss: FloatArray) -> None:
        """Add the terms of new measurements to every cell.

        ``positions`` has shape (b, I, 2) and ``rss`` shape (b, I) for the ``b`` episodes
        selected by ``idx``.
        """
        s0 = self.scenario.reference_distance_m
        dx = self.grid_x - positions[..., 0:1]  # (b, I, nx)
        dy = self.grid_y - positions[..., 1:2]  # (b, I, ny)
        d2 = np.square(dy)[..., :, None] + np.square(dx)[..., None, :]  # (b, I, ny, nx)
        np.maximum(d2, s0 * s0, out=d2)
        np.log(d2, out=d2)
        # r = P - P0 + c ln(d^2 / s0^2)
        offset = rss - self.scenario.tx_power_dbm - self.c * np.log(s0 * s0)
        d2 *= self.c
        d2 += offset[..., None, None]
        np.square(d2, out=d2)
        self.sse[idx] += d2.sum(axis=1)

    def estimate(
        self,
        idx: slice | np.ndarray,
        positions: FloatArray,
        rss: FloatArray,
        mask: BoolArray | None,
        previous: FloatArray | None = None,
    ) -> FloatArray:
        """The ML estimate of the episodes ``idx``, ``ndarray of shape (b, 2)``.

        ``positions`` (b, N, 2), ``rss`` (b, N) and ``mask`` (b, N) hold every measurement so
        far (padded); ``previous`` (b, 2), the last estimate, is used as a second start point.
        """
        sse = self.sse[idx]
        flat = sse.reshape(sse.shape[0], -1)
        k = flat.argmin(axis=1)
        iy, ix = np.divmod(k, self.grid_x.size)
        x = np.stack((self.grid_x[ix], self.grid_y[iy]), axis=-1)
        if self.config.refine == "none":
            return x
        initial = None
        if previous is not None:
            # The grid holds the exact cost at its cell centres: start from the previous
            # estimate unless the best cell fits better (a jump to another basin).
            c_cell = flat[np.arange(flat.shape[0]), k]
            s0 = self.scenario.reference_distance_m
            a = rss - self.scenario.tx_power_dbm - self.c * np.log(s0 * s0)
            ev = _evaluate(previous, positions, a, mask, self.c, s0 * s0)
            keep = ev[0] <= c_cell
            if keep.all():
                x, initial = previous, ev
            else:
                x = np.where(keep[:, None], previous, x)
        return refine_gauss_newton(
            x,
            positions,
            rss,
            mask,
            iterations=self.config.refine_iterations,
            region=self.config.region_m,
            initial=initial,
            **self._kw,
        )

    def covariance(
        self, x: FloatArray, positions: FloatArray, mask: BoolArray | None
    ) -> tuple[FloatArray, FloatArray]:
        """``(C, J)`` at the estimates ``x`` (b, 2); see :func:`covariance_crlb`."""
        return covariance_crlb(
            x,
            positions,
            mask,
            b=self.b,
            s0=self.scenario.reference_distance_m,
            prior_std=self.config.prior_std,
        )

    def log_likelihood(self, b: int) -> FloatArray:
        """Log-likelihood grid of episode ``b`` up to a constant, ``(ny, nx)``, for plots."""
        sigma = max(self.scenario.shadowing_std_db, _MIN_SIGMA_DB)
        return np.asarray(-self.sse[b] / (2.0 * sigma * sigma))
