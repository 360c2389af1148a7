"""Maximum-likelihood target estimator: incremental likelihood grid plus local refinement.

The shadowing is Gaussian in dB, so the ML estimate is the nonlinear least-squares fit

``x_hat = argmin_x sum_k (P_k - P0 + 10 beta log10(max(||x - p_k||, s0) / s0))^2``

(method.md section 2). The global step keeps the sum of squared residuals on a grid over the
search region and adds each new measurement's term to every cell, so both basins of a mirror
ambiguity stay visible; the local step runs damped Newton / Gauss-Newton (Levenberg-Marquardt)
from the better of the best cell and the previous estimate, so the grid spacing does not limit
the accuracy. The uncertainty is the Cramer-Rao bound at the estimate, ``C = (J(x_hat) + I /
sigma_p^2)^-1``, with a weak prior ``sigma_p`` that keeps ``C`` finite while the measurements
cannot yet fix both coordinates.

The arithmetic is in :mod:`rigid_env.core.kernels.estimator` (numba); this module holds the grid
and the configuration and adapts padded, masked batches to the kernels' per-episode counts.
Everything is batched over a leading episode axis ``B`` (``B = 1`` for a single env); each
episode's result is its own (no operation mixes episodes).
"""

from __future__ import annotations

import numpy as np

from rigid_env._types import BoolArray, FloatArray, IntArray
from rigid_env.core.channel import log_range_coefficient
from rigid_env.core.config import EstimatorConfig, ScenarioConfig
from rigid_env.core.fim import fisher_coefficient
from rigid_env.core.kernels import estimator as K

__all__ = ["GridEstimator", "covariance_crlb", "refine_gauss_newton", "sse_at"]

# The CRLB needs sigma > 0; a noise-free scenario gets the bound of a nearly noise-free one.
MIN_SIGMA_DB = 1e-6


def _counted(
    positions: FloatArray, values: FloatArray | None, mask: BoolArray | None
) -> tuple[FloatArray, FloatArray | None, IntArray]:
    """Padded batch + mask -> arrays whose real entries come first in each row, and counts."""
    B, N = positions.shape[:2]
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    val = None if values is None else np.ascontiguousarray(values, dtype=np.float64)
    if mask is None:
        return pos, val, np.full(B, N, dtype=np.int64)
    m = np.asarray(mask, dtype=bool)
    n = m.sum(axis=1).astype(np.int64)
    if not bool((m == (np.arange(N) < n[:, None])).all()):  # not a prefix: move reals first
        order = np.argsort(~m, axis=1, kind="stable")
        pos = np.ascontiguousarray(np.take_along_axis(pos, order[..., None], axis=1))
        if val is not None:
            val = np.ascontiguousarray(np.take_along_axis(val, order, axis=1))
    return pos, val, n


def _region(region: tuple[float, float, float, float]) -> FloatArray:
    return np.asarray(region, dtype=np.float64)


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
    pos, val, n = _counted(positions, rss, mask)
    assert val is not None
    return np.asarray(
        K.sse_batch(np.ascontiguousarray(x, dtype=np.float64), pos, val, n, p0, c, s0)
    )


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
        ``P0``, :func:`~rigid_env.core.channel.log_range_coefficient`, ``s0``.
    iterations : int
        Most LM iterations. A step is kept only where it lowers the cost, else the damping
        grows; an episode whose step is shorter than ``tol_m`` stops there.
    region : (x_min, x_max, y_min, y_max)
        The estimate is kept inside the search region.
    tol_m : float
        Convergence tolerance on the step [m].

    Returns
    -------
    x : ndarray of shape (B, 2)
    """
    pos, val, n = _counted(positions, rss, mask)
    assert val is not None
    out = np.empty((pos.shape[0], 2))
    K.refine_batch(
        np.ascontiguousarray(x0, dtype=np.float64),
        pos,
        val,
        n,
        p0,
        c,
        s0,
        int(iterations),
        _region(region),
        float(tol_m),
        out,
    )
    return out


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
    pos, _, n = _counted(positions, None, mask)
    B = pos.shape[0]
    C, J = np.empty((B, 2, 2)), np.empty((B, 2, 2))
    K.crlb_batch(np.ascontiguousarray(x, dtype=np.float64), pos, n, b, s0, prior_std, C, J)
    return C, J


def _rows(idx: slice | IntArray, batch: int) -> IntArray:
    return np.ascontiguousarray(np.arange(batch)[idx], dtype=np.int64)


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
        ny, nx = config.grid_shape
        # Centre the lattice in the region so that it is symmetric when the region is.
        self.grid_x = x0 + 0.5 * ((x1 - x0) - (nx - 1) * h) + h * np.arange(nx)
        self.grid_y = y0 + 0.5 * ((y1 - y0) - (ny - 1) * h) + h * np.arange(ny)
        self.sse = np.zeros((batch, ny, nx))
        self.c = log_range_coefficient(scenario.path_loss_exponent)
        self.b = fisher_coefficient(
            scenario.path_loss_exponent, max(scenario.shadowing_std_db, MIN_SIGMA_DB)
        )
        self.region = _region(config.region_m)
        self._kw = {"p0": scenario.tx_power_dbm, "c": self.c, "s0": scenario.reference_distance_m}

    def reset(self, idx: slice | IntArray) -> None:
        """Forget every measurement of the episodes ``idx``."""
        self.sse[idx] = 0.0

    def add(self, idx: slice | IntArray, positions: FloatArray, rss: FloatArray) -> None:
        """Add the terms of new measurements to every cell.

        ``positions`` has shape (b, I, 2) and ``rss`` shape (b, I) for the ``b`` episodes
        selected by ``idx``.
        """
        K.grid_add_batch(
            self.sse,
            _rows(idx, self.sse.shape[0]),
            self.grid_x,
            self.grid_y,
            np.ascontiguousarray(positions, dtype=np.float64),
            np.ascontiguousarray(rss, dtype=np.float64),
            self._kw["p0"],
            self.c,
            self._kw["s0"],
        )

    def estimate(
        self,
        idx: slice | IntArray,
        positions: FloatArray,
        rss: FloatArray,
        mask: BoolArray | None,
        previous: FloatArray | None = None,
    ) -> FloatArray:
        """The ML estimate of the episodes ``idx``, ``ndarray of shape (b, 2)``.

        ``positions`` (b, N, 2), ``rss`` (b, N) and ``mask`` (b, N) hold every measurement so
        far (padded); ``previous`` (b, 2), the last estimate, is used as a second start point.
        """
        pos, val, n = _counted(positions, rss, mask)
        assert val is not None
        nb = pos.shape[0]
        out = np.empty((nb, 2))
        prev = np.zeros((nb, 2)) if previous is None else np.ascontiguousarray(previous, float)
        K.estimate_batch(
            self.sse,
            _rows(idx, self.sse.shape[0]),
            self.grid_x,
            self.grid_y,
            pos,
            val,
            n,
            prev,
            np.full(nb, previous is not None),
            self.config.refine != "none",
            int(self.config.refine_iterations),
            self.region,
            self._kw["p0"],
            self.c,
            self._kw["s0"],
            out,
        )
        return out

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
        sigma = max(self.scenario.shadowing_std_db, MIN_SIGMA_DB)
        return np.asarray(-self.sse[b] / (2.0 * sigma * sigma))
