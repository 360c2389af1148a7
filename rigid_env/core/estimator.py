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

With the transmit power unknown (``EstimatorConfig(transmit_power="unknown")``) the fit is over
``(x, P0)``: ``P0`` is profiled out in closed form (the mean residual) in every grid cell and
at every LM iterate, and ``J`` is the Schur complement of the power in the three-parameter
Fisher information, so ``C`` is the position block of the inverse 3x3 bound. With the
path-loss exponent unknown (``EstimatorConfig(exponent="unknown")``) the fit is over ``(x,
beta)`` with ``P0`` known, the same way: the model is linear in ``beta``, whose ML value at any
position is closed-form (clamped to [:data:`EXPONENT_MIN`, :data:`EXPONENT_MAX`]), and ``C`` is
the position block of the inverse 3x3 bound of ``(x, y, beta)`` at the fitted exponent. The
two cannot be estimated together (``EstimatorConfig`` refuses it). The range is
``sqrt(|x - p_k|^2 + dz^2)`` with the known height ``dz`` of the UAVs above the target
(:func:`rigid_env.core.config.model_height_m`; 0 by default).

The arithmetic is in :mod:`rigid_env.core.kernels.estimator` (numba); this module holds the grid
and the configuration and adapts padded, masked batches to the kernels' per-episode counts.
Everything is batched over a leading episode axis ``B`` (``B = 1`` for a single env); each
episode's result is its own (no operation mixes episodes).
"""

from __future__ import annotations

import numpy as np

from rigid_env._types import BoolArray, FloatArray, IntArray
from rigid_env.core.channel import log_range_coefficient
from rigid_env.core.config import EstimatorConfig, ScenarioConfig, model_height_m
from rigid_env.core.fim import fisher_coefficient
from rigid_env.core.kernels import estimator as K

__all__ = [
    "EXPONENT_MAX",
    "EXPONENT_MIN",
    "GridEstimator",
    "covariance_crlb",
    "exponent_at",
    "power_at",
    "profile_code",
    "refine_gauss_newton",
    "sse_at",
]

# The CRLB needs sigma > 0; a noise-free scenario gets the bound of a nearly noise-free one.
MIN_SIGMA_DB = 1e-6
EXPONENT_MIN, EXPONENT_MAX = K.EXPONENT_MIN, K.EXPONENT_MAX
"""The interval [1, 6] the fitted path-loss exponent is clamped to (no physical channel lies
outside it; :data:`rigid_env.core.kernels.estimator.EXPONENT_MIN`)."""


def profile_code(*, power_unknown: bool, exponent_unknown: bool) -> int:
    """The kernels' ``profiled`` code: which channel parameter is fitted with the position.

    >>> profile_code(power_unknown=False, exponent_unknown=True) == K.PROFILE_EXPONENT
    True
    """
    if power_unknown and exponent_unknown:
        raise ValueError(
            "power_unknown and exponent_unknown cannot both be True (the estimator fits one of "
            "the transmit power and the path-loss exponent with the position), got "
            f"power_unknown={power_unknown!r}, exponent_unknown={exponent_unknown!r}"
        )
    if power_unknown:
        return K.PROFILE_POWER
    return K.PROFILE_EXPONENT if exponent_unknown else K.PROFILE_NONE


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
    dz: float = 0.0,
    power_unknown: bool = False,
    exponent_unknown: bool = False,
) -> FloatArray:
    """Sum of squared dB residuals at candidate targets ``x`` (B, 2); returns (B,).

    ``mask`` (B, N) marks the real measurements of a padded batch (None: all are real).
    ``dz``: the height of the UAVs above the target [m]; with ``power_unknown`` the residuals
    are taken at the ML transmit power of each point (:func:`power_at`), with
    ``exponent_unknown`` at its ML path-loss exponent (:func:`exponent_at`).
    """
    code = profile_code(power_unknown=power_unknown, exponent_unknown=exponent_unknown)
    pos, val, n = _counted(positions, rss, mask)
    assert val is not None
    x = np.ascontiguousarray(x, dtype=np.float64)
    return np.asarray(K.sse_batch(x, pos, val, n, p0, c, s0, dz * dz, code))


def power_at(
    x: FloatArray,
    positions: FloatArray,
    rss: FloatArray,
    mask: BoolArray | None,
    *,
    p0: float,
    c: float,
    s0: float,
    dz: float = 0.0,
) -> FloatArray:
    """The ML transmit power [dBm] of a target at ``x`` (B, 2): ``P0`` plus the mean residual.

    The model is linear in the power, so for a given position its ML value is closed-form;
    ``p0`` is only the nominal value the residuals are measured from. Returns (B,).
    """
    pos, val, n = _counted(positions, rss, mask)
    assert val is not None
    x = np.ascontiguousarray(x, dtype=np.float64)
    return np.asarray(K.power_batch(x, pos, val, n, p0, c, s0, dz * dz))


def exponent_at(
    x: FloatArray,
    positions: FloatArray,
    rss: FloatArray,
    mask: BoolArray | None,
    *,
    p0: float,
    c: float,
    s0: float,
    dz: float = 0.0,
) -> FloatArray:
    """The ML path-loss exponent of a target at ``x`` (B, 2) with the power ``p0`` known.

    The model is linear in ``beta`` (``P_k = P0 - beta L_k``, ``L_k = 10 log10(max(s_k, s0) /
    s0)``), so for a given position its ML value is closed-form, ``sum_k (P0 - P_k) L_k /
    sum_k L_k^2``, clamped to [:data:`EXPONENT_MIN`, :data:`EXPONENT_MAX`]; where no
    measurement lies beyond ``s0`` (``L_k = 0``: ``beta`` does not enter the model) it is the
    nominal exponent ``c``'s, clamped. ``c`` (the nominal
    :func:`~rigid_env.core.channel.log_range_coefficient`) only sets where the residuals are
    measured from. Returns (B,).
    """
    return _coefficient_at(x, positions, rss, mask, p0=p0, c=c, s0=s0, dz=dz) / K.C_PER_EXPONENT


def _coefficient_at(
    x: FloatArray,
    positions: FloatArray,
    rss: FloatArray,
    mask: BoolArray | None,
    *,
    p0: float,
    c: float,
    s0: float,
    dz: float,
) -> FloatArray:
    """The ML path-loss coefficient ``c' = 5 beta / ln 10`` at ``x`` (B, 2) (:func:`exponent_at`
    in units of ``c``)."""
    pos, val, n = _counted(positions, rss, mask)
    assert val is not None
    x = np.ascontiguousarray(x, dtype=np.float64)
    return np.asarray(K.exponent_batch(x, pos, val, n, p0, c, s0, dz * dz))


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
    dz: float = 0.0,
    power_unknown: bool = False,
    exponent_unknown: bool = False,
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
    dz : float
        Height of the UAVs above the target [m] (the model's range is 3-D).
    power_unknown : bool
        Fit ``(x, y, P0)``: ``P0`` profiled out at every iterate (``p0`` only the nominal).
    exponent_unknown : bool
        Fit ``(x, y, beta)``: ``beta`` profiled out (clamped) at every iterate (``c`` only the
        nominal). Not with ``power_unknown``.

    Returns
    -------
    x : ndarray of shape (B, 2)
    """
    code = profile_code(power_unknown=power_unknown, exponent_unknown=exponent_unknown)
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
        dz * dz,
        code,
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
    b: float | FloatArray,
    s0: float,
    prior_std: float,
    dz: float = 0.0,
    power_unknown: bool = False,
    exponent_unknown: bool = False,
) -> tuple[FloatArray, FloatArray]:
    """Cramer-Rao covariance at ``x`` with a weak isotropic prior.

    Returns ``(C, J)``, both ``ndarray of shape (B, 2, 2)``; ``J`` includes the prior's
    information ``I / prior_std^2``, so it is positive definite and ``C = J^-1`` finite. With
    ``power_unknown`` ``J`` is the position information left once the power is estimated too
    (the Schur complement in the 3x3 Fisher information of ``(x, y, P0)``), so ``C`` is the
    position block of the three-parameter bound; ``dz`` as :func:`refine_gauss_newton`. With
    ``exponent_unknown`` ``J`` is the Schur complement of ``beta`` in the 3x3 information of
    ``(x, y, beta)`` (``d mu_k / d beta = -L_k``), and ``b``, a float or ``ndarray of shape
    (B,)``, is the :func:`~rigid_env.core.fim.fisher_coefficient` at the exponent the bound is
    evaluated at (the fitted one, :func:`exponent_at`, for the estimator's bound).
    """
    code = profile_code(power_unknown=power_unknown, exponent_unknown=exponent_unknown)
    pos, _, n = _counted(positions, None, mask)
    B = pos.shape[0]
    C, J = np.empty((B, 2, 2)), np.empty((B, 2, 2))
    x = np.ascontiguousarray(x, dtype=np.float64)
    if code == K.PROFILE_EXPONENT:
        bb = np.ascontiguousarray(np.broadcast_to(np.asarray(b, dtype=np.float64), (B,)))
        K.crlb_exponent_batch(x, pos, n, bb, s0, dz * dz, prior_std, C, J)
    else:
        K.crlb_batch(x, pos, n, float(b), s0, dz * dz, code, prior_std, C, J)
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
        Grid region and spacing, refinement, prior, the model (transmit power and path-loss
        exponent known or not, the UAVs' height above the target).
    batch : int
        Number of episodes ``B``.

    Attributes
    ----------
    grid_x, grid_y : ndarray of shape (nx,), (ny,)
        Cell centres [m].
    sse : ndarray of shape (B, ny, nx)
        Sum of squared dB residuals of each cell over every measurement so far (with the
        power unknown: at the cell's ML power; with the exponent unknown: at its ML exponent).
    moments : ndarray of shape (B, 2, ny, nx) or (B, 3, ny, nx)
        With the power unknown, each cell's sums of the residuals (at the nominal ``P0``) and
        of their squares, from which ``sse`` is profiled; with the exponent unknown, (B, 3,
        ny, nx), each cell's sums ``S_rr``, ``S_rl``, ``S_ll`` of the squared residuals (at the
        nominal exponent), of the residuals times their derivatives in ``c``, and of those
        squared (:func:`rigid_env.core.kernels.estimator.grid_add_exponent_one`); shape
        (0, 2, 1, 1) otherwise.
    count : ndarray of shape (B,)
        Measurements added through :meth:`add` since each episode's :meth:`reset`.
    dz : float
        The model's height of the UAVs above the target [m]
        (:func:`~rigid_env.core.config.model_height_m`).
    power_unknown, exponent_unknown : bool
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
        self.power_unknown = config.power_unknown
        self.exponent_unknown = config.exponent_unknown
        self._profiled = profile_code(
            power_unknown=self.power_unknown, exponent_unknown=self.exponent_unknown
        )
        shape = (0, 2, 1, 1)
        if self.power_unknown:
            shape = (batch, 2, ny, nx)
        elif self.exponent_unknown:
            shape = (batch, 3, ny, nx)
        self.moments = np.zeros(shape)
        self.count = np.zeros(batch, dtype=np.int64)
        self.dz = model_height_m(scenario, config)
        self.c = log_range_coefficient(scenario.path_loss_exponent)
        self.b = fisher_coefficient(
            scenario.path_loss_exponent, max(scenario.shadowing_std_db, MIN_SIGMA_DB)
        )
        self.region = _region(config.region_m)
        self._kw = {"p0": scenario.tx_power_dbm, "c": self.c, "s0": scenario.reference_distance_m}

    def reset(self, idx: slice | IntArray) -> None:
        """Forget every measurement of the episodes ``idx``."""
        self.sse[idx] = 0.0
        self.count[idx] = 0
        if self.power_unknown or self.exponent_unknown:
            self.moments[idx] = 0.0

    def add(self, idx: slice | IntArray, positions: FloatArray, rss: FloatArray) -> None:
        """Add the terms of new measurements to every cell.

        ``positions`` has shape (b, I, 2) and ``rss`` shape (b, I) for the ``b`` episodes
        selected by ``idx``; other shapes, or a non-finite value, are refused (``ValueError``
        naming the parameter: a wrong shape would reach the kernels as a typing error, a NaN
        would silently spoil every cell's cost).
        """
        rows = _rows(idx, self.sse.shape[0])
        pos = np.ascontiguousarray(positions, dtype=np.float64)
        val = np.ascontiguousarray(rss, dtype=np.float64)
        b = rows.shape[0]
        if val.ndim != 2 or val.shape[0] != b:
            raise ValueError(
                f"rss must have shape (b, I) = ({b}, I) for the {b} episodes of idx, got "
                f"shape {val.shape}"
            )
        if pos.shape != (*val.shape, 2):
            raise ValueError(
                f"positions must have shape (b, I, 2) = {(*val.shape, 2)} (rss's (b, I)), got "
                f"shape {pos.shape}"
            )
        for name, arr in (("positions", pos), ("rss", val)):
            if not np.isfinite(arr).all():
                raise ValueError(f"{name} must be finite, got a NaN or an infinity in {name}")
        self.count[rows] += val.shape[1]
        p0, s0, dz2 = self._kw["p0"], self._kw["s0"], self.dz * self.dz
        if self.power_unknown:
            K.grid_add_profiled_batch(self.sse, self.moments, self.count, rows, self.grid_x,
                                      self.grid_y, pos, val, p0, self.c, s0, dz2)  # fmt: skip
        elif self.exponent_unknown:
            K.grid_add_exponent_batch(self.sse, self.moments, rows, self.grid_x, self.grid_y, pos,
                                      val, p0, self.c, s0, dz2)  # fmt: skip
        else:
            K.grid_add_batch(self.sse, rows, self.grid_x, self.grid_y, pos, val, p0, self.c, s0,
                             dz2)  # fmt: skip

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
            self.dz * self.dz,
            self._profiled,
            out,
        )
        return out

    def power(self, x: FloatArray, positions: FloatArray, rss: FloatArray, mask: BoolArray | None
              ) -> FloatArray:  # fmt: skip
        """The ML transmit power [dBm] at the estimates ``x`` (b, 2) (:func:`power_at`); with
        the power known it is what the model would fit, not what it uses."""
        return power_at(x, positions, rss, mask, **self._kw, dz=self.dz)

    def exponent(self, x: FloatArray, positions: FloatArray, rss: FloatArray,
                 mask: BoolArray | None) -> FloatArray:  # fmt: skip
        """The ML path-loss exponent at the estimates ``x`` (b, 2) (:func:`exponent_at`); with
        the exponent known it is what the model would fit, not what it uses."""
        return exponent_at(x, positions, rss, mask, **self._kw, dz=self.dz)

    def covariance(
        self,
        x: FloatArray,
        positions: FloatArray,
        mask: BoolArray | None,
        rss: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """``(C, J)`` at the estimates ``x`` (b, 2); see :func:`covariance_crlb`.

        With the exponent unknown the bound is evaluated at the exponent fitted at ``x``, so
        the measurements ``rss`` (b, N) are needed (ignored otherwise).
        """
        b: float | FloatArray = self.b
        if self.exponent_unknown:
            if rss is None:
                raise ValueError(
                    "rss must be given with EstimatorConfig.exponent='unknown' (the bound is "
                    "evaluated at the exponent fitted to the measurements), got rss=None"
                )
            q = _coefficient_at(x, positions, rss, mask, **self._kw, dz=self.dz) / self.c
            b = self.b * (q * q)  # b scales as beta^2, as the epoch kernel computes it
        return covariance_crlb(
            x,
            positions,
            mask,
            b=b,
            s0=self.scenario.reference_distance_m,
            prior_std=self.config.prior_std,
            dz=self.dz,
            power_unknown=self.power_unknown,
            exponent_unknown=self.exponent_unknown,
        )

    def log_likelihood(self, b: int) -> FloatArray:
        """Log-likelihood grid of episode ``b`` up to a constant, ``(ny, nx)``, for plots (with
        the power or the exponent unknown: the profile likelihood, each cell at its ML value)."""
        sigma = max(self.scenario.shadowing_std_db, MIN_SIGMA_DB)
        return np.asarray(-self.sse[b] / (2.0 * sigma * sigma))
