"""Oracle: the numpy estimator that the numba kernels of rigid_env.core.kernels.estimator replaced.

Kept verbatim (as it was in rigid_env/estimator.py) for the tests to compare the kernels
against. Maximum-likelihood target estimator: incremental likelihood grid plus local
refinement.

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
from rigid_env.core.channel import log_range_coefficient
from rigid_env.core.config import EstimatorConfig, ScenarioConfig
from rigid_env.core.fim import fisher_coefficient, fisher_information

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


# Episodes per chunk: the batch is processed in slices whose arrays stay in the CPU cache
# (a pass over a 1,024-episode grid or history is memory-bound otherwise). Every operation acts
# on each episode's own rows, so the results do not depend on the chunking.
_CHUNK_VALUES = 1 << 16


def _chunk_size(values_per_episode: int) -> int:
    """Episodes per cache-sized chunk when each episode holds ``values_per_episode`` values."""
    return max(1, _CHUNK_VALUES // max(1, values_per_episode))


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
        ``P0``, :func:`~rigid_env.core.channel.log_range_coefficient`, ``s0``.
    iterations : int
        Most LM iterations. A step is kept only where it lowers the cost, else the damping
        grows; an episode whose Gauss-Newton step is shorter than ``tol_m`` stops there.
    region : (x_min, x_max, y_min, y_max)
        The estimate is kept inside the search region.
    tol_m : float
        Convergence tolerance on the step [m].
    initial : tuple, optional
        :func:`_evaluate` at ``x0`` when the caller has it already.

    Returns
    -------
    x : ndarray of shape (B, 2)

    Notes
    -----
    Each episode's iterates are its own (no operation mixes episodes), so an episode gives the
    same estimate alone or in a batch. The batch runs in cache-sized chunks, and an episode
    leaves its chunk's working set once it has converged, so the work follows the episodes
    still iterating rather than the slowest one.
    """
    x = np.array(x0, dtype=np.float64)
    s02 = s0 * s0
    a = rss - p0 - c * np.log(s02)
    lo = np.array([region[0], region[2]])
    hi = np.array([region[1], region[3]])
    step = _chunk_size(3 * positions.shape[1])
    for s in range(0, x.shape[0], step):
        sl = slice(s, s + step)
        ev = (
            None
            if initial is None
            else (initial[0][sl], initial[1][sl], initial[2][sl], initial[3][sl])
        )
        x[sl] = _refine_chunk(
            x[sl],
            positions[sl],
            a[sl],
            None if mask is None else mask[sl],
            c=c,
            s02=s02,
            iterations=iterations,
            lo=lo,
            hi=hi,
            tol_m=tol_m,
            initial=ev,
        )
    return x


_EYE2 = np.eye(2)
_EYE2.setflags(write=False)


def _refine_chunk(
    x: FloatArray,
    positions: FloatArray,
    a: FloatArray,
    mask: BoolArray | None,
    *,
    c: float,
    s02: float,
    iterations: int,
    lo: FloatArray,
    hi: FloatArray,
    tol_m: float,
    initial: tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None,
) -> FloatArray:
    """:func:`refine_gauss_newton` on one chunk; ``a`` is the residual offset of _evaluate."""
    out = np.array(x, dtype=np.float64)
    cost, r, d, s2 = _evaluate(out, positions, a, mask, c, s02) if initial is None else initial
    live = np.arange(out.shape[0])  # episodes still iterating (rows of the working arrays)
    x = out
    mu = np.full(out.shape[0], 1e-6)
    eye = _EYE2
    tol2 = tol_m * tol_m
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
        stp = np.linalg.solve(H, -grad[..., None])[..., 0]
        small = stp[:, 0] * stp[:, 0] + stp[:, 1] * stp[:, 1] < tol2
        x_new = np.minimum(np.maximum(x + stp, lo), hi)
        if small.any():
            # converged: take the last (negligible) step without another evaluation, and
            # drop the episode from the working set
            out[live[small]] = x_new[small]
            if small.all():
                return out
            keep = ~small
            live, x, x_new, mu = live[keep], x[keep], x_new[keep], mu[keep]
            cost, r, d, s2 = cost[keep], r[keep], d[keep], s2[keep]
            positions, a = positions[keep], a[keep]
            if mask is not None:
                mask = mask[keep]
        cost_n, r_n, d_n, s2_n = _evaluate(x_new, positions, a, mask, c, s02)
        better = cost_n < cost
        if better.all():
            x, cost, r, d, s2 = x_new, cost_n, r_n, d_n, s2_n
        elif better.any():
            x = np.where(better[:, None], x_new, x)
            cost = np.where(better, cost_n, cost)
            r = np.where(better[:, None], r_n, r)
            d = np.where(better[:, None, None], d_n, d)
            s2 = np.where(better[:, None], s2_n, s2)
        mu = np.where(better, mu * 0.3, mu * 10.0)
    out[live] = x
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
    J = fisher_information(positions, x, b, s0=s0, mask=mask)
    J = J + np.eye(2) / (prior_std * prior_std)
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    C = np.empty_like(J)
    C[:, 0, 0] = J[:, 1, 1] / det
    C[:, 1, 1] = J[:, 0, 0] / det
    C[:, 0, 1] = C[:, 1, 0] = -J[:, 0, 1] / det
    return C, J


def _as_slice(idx: slice | np.ndarray, n: int) -> slice | None:
    """``idx`` as a unit-stride slice of ``range(n)`` when it is one (cheaper than a gather)."""
    if isinstance(idx, slice):
        start, stop, stride = idx.indices(n)
        return slice(start, stop) if stride == 1 else None
    arr = np.asarray(idx)
    if arr.ndim == 1 and arr.size and arr.dtype.kind in "iu":
        first = int(arr[0])
        if int(arr[-1]) - first == arr.size - 1 and (
            arr.size < 3 or bool((np.diff(arr) == 1).all())
        ):
            return slice(first, first + arr.size)
    return None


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
        nb, ni = rss.shape
        ny, nx = self.sse.shape[1:]
        sel = _as_slice(idx, self.sse.shape[0])
        rows = np.arange(self.sse.shape[0])[idx] if sel is None else None
        # r = P - P0 + c ln(d^2 / s0^2)
        offset = rss - self.scenario.tx_power_dbm - self.c * np.log(s0 * s0)
        step = _chunk_size(ni * ny * nx)
        for s in range(0, nb, step):
            e = min(s + step, nb)
            pos = positions[s:e]
            dx = self.grid_x - pos[..., 0:1]  # (c, I, nx)
            dy = self.grid_y - pos[..., 1:2]  # (c, I, ny)
            dy2, dx2 = np.square(dy), np.square(dx)
            d2 = np.empty((e - s, ni, ny, nx))
            np.copyto(d2, dx2[..., None, :])
            d2 += dy2[..., :, None]  # (c, I, ny, nx): dx^2 + dy^2 (cheaper than a broadcast sum)
            # The clamp s >= s0 matters only near a UAV; rounding is monotonic, so the
            # smallest cell value is the sum of the smallest squared offsets on each axis.
            if (dy2.min(axis=-1) + dx2.min(axis=-1)).min() < s0 * s0:
                np.maximum(d2, s0 * s0, out=d2)
            np.log(d2, out=d2)
            d2 *= self.c
            d2 += offset[s:e, :, None, None]
            np.square(d2, out=d2)
            # sum over the UAVs in their order (as d2.sum(axis=1)), then into the grid
            acc = d2[:, 0]
            for i in range(1, ni):
                acc += d2[:, i]
            if sel is not None:
                self.sse[sel.start + s : sel.start + e] += acc
            else:
                assert rows is not None
                self.sse[rows[s:e]] += acc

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
        sel = _as_slice(idx, self.sse.shape[0])
        rows = np.arange(self.sse.shape[0])[idx] if sel is None else None
        nb = positions.shape[0]
        out = np.empty((nb, 2))
        step = _chunk_size(3 * positions.shape[1])
        for s in range(0, nb, step):
            e = min(s + step, nb)
            if sel is not None:
                sse = self.sse[sel.start + s : sel.start + e]
            else:
                assert rows is not None
                sse = self.sse[rows[s:e]]
            out[s:e] = self._estimate_chunk(
                sse,
                positions[s:e],
                rss[s:e],
                None if mask is None else mask[s:e],
                None if previous is None else previous[s:e],
            )
        return out

    def _estimate_chunk(
        self,
        sse: FloatArray,
        positions: FloatArray,
        rss: FloatArray,
        mask: BoolArray | None,
        previous: FloatArray | None,
    ) -> FloatArray:
        flat = sse.reshape(sse.shape[0], -1)
        k = flat.argmin(axis=1)
        iy, ix = np.divmod(k, self.grid_x.size)
        x = np.stack((self.grid_x[ix], self.grid_y[iy]), axis=-1)
        if self.config.refine == "none":
            return x
        initial = None
        cell = x
        keep = np.zeros(x.shape[0], dtype=bool)
        s0 = self.scenario.reference_distance_m
        a = rss - self.scenario.tx_power_dbm - self.c * np.log(s0 * s0)
        if previous is not None:
            # The grid holds the exact cost at its cell centres: start from the previous
            # estimate unless the best cell fits better (a jump to another basin).
            c_cell = flat[np.arange(flat.shape[0]), k]
            ev = _evaluate(previous, positions, a, mask, self.c, s0 * s0)
            keep = ev[0] <= c_cell
            if keep.all():
                x, initial = previous, ev
            else:
                x = np.where(keep[:, None], previous, x)
        lm = {"iterations": self.config.refine_iterations, "region": self.config.region_m}
        out = refine_gauss_newton(x, positions, rss, mask, initial=initial, **lm, **self._kw)
        # a kept previous estimate with the best cell beyond two grid spacings: the cell may
        # mark a narrower basin with a lower minimum; refine from it too, keep the lower cost
        sx = self.grid_x[1] - self.grid_x[0] if self.grid_x.size > 1 else 0.0
        sy = self.grid_y[1] - self.grid_y[0] if self.grid_y.size > 1 else 0.0
        far = 2.0 * max(sx, sy)
        if far > 0.0:
            two = keep & (((cell - previous) ** 2).sum(axis=1) > far * far) if keep.any() else keep
            if two.any():
                m = None if mask is None else mask[two]
                alt = refine_gauss_newton(cell[two], positions[two], rss[two], m, **lm, **self._kw)
                c_out = _evaluate(out[two], positions[two], a[two], m, self.c, s0 * s0)[0]
                c_alt = _evaluate(alt, positions[two], a[two], m, self.c, s0 * s0)[0]
                sub = out[two]
                sub[c_alt < c_out] = alt[c_alt < c_out]
                out[two] = sub
        return out

    def covariance(
        self, x: FloatArray, positions: FloatArray, mask: BoolArray | None
    ) -> tuple[FloatArray, FloatArray]:
        """``(C, J)`` at the estimates ``x`` (b, 2); see :func:`covariance_crlb`."""
        nb = x.shape[0]
        C, J = np.empty((nb, 2, 2)), np.empty((nb, 2, 2))
        step = _chunk_size(3 * positions.shape[1])
        for s in range(0, nb, step):
            e = min(s + step, nb)
            C[s:e], J[s:e] = covariance_crlb(
                x[s:e],
                positions[s:e],
                None if mask is None else mask[s:e],
                b=self.b,
                s0=self.scenario.reference_distance_m,
                prior_std=self.config.prior_std,
            )
        return C, J

    def log_likelihood(self, b: int) -> FloatArray:
        """Log-likelihood grid of episode ``b`` up to a constant, ``(ny, nx)``, for plots."""
        sigma = max(self.scenario.shadowing_std_db, _MIN_SIGMA_DB)
        return np.asarray(-self.sse[b] / (2.0 * sigma * sigma))


# ------------------------------------------------------------------ the transmit power unknown
# The slow oracle of the three-parameter model (rigid_env.core.kernels.estimator with
# profiled=True): every cell's cost at its best power by brute force, a literal 3x3
# Levenberg-Marquardt over (x, y, P0), and the bound as the position block of the inverse 3x3
# Fisher information. Written for clarity, one episode at a time.


def profiled_grid(
    grid_x: FloatArray,
    grid_y: FloatArray,
    positions: FloatArray,
    rss: FloatArray,
    *,
    p0: float,
    c: float,
    s0: float,
    dz: float = 0.0,
) -> FloatArray:
    """Each cell's ``min_P0 sum_k (P_k - P0 + c ln(max(s_k^2, s0^2) / s0^2))^2``, (ny, nx).

    ``positions`` (N, 2), ``rss`` (N,) of one episode; ``s_k^2 = |x - p_k|^2 + dz^2``. The
    minimising ``P0`` is the mean of ``P_k + c ln(...)``; ``p0`` enters only as an offset.
    """
    gx, gy = np.meshgrid(grid_x, grid_y)  # (ny, nx)
    d2 = (gx[..., None] - positions[:, 0]) ** 2 + (gy[..., None] - positions[:, 1]) ** 2
    d2 = np.maximum(d2 + dz * dz, s0 * s0)
    e = rss - (p0 - c * np.log(d2 / (s0 * s0)))  # (ny, nx, N)
    e = e - e.mean(axis=-1, keepdims=True)
    return np.asarray((e * e).sum(axis=-1))


def _three_residuals(
    theta: FloatArray, positions: FloatArray, rss: FloatArray, c: float, s0: float, dz: float
) -> tuple[float, FloatArray, FloatArray, FloatArray]:
    """Cost, residuals ``r`` (N,), Jacobian (N, 3) and offsets ``d`` (N, 2) at (x, y, P0)."""
    d = theta[:2] - positions
    s2 = d[:, 0] ** 2 + d[:, 1] ** 2 + dz * dz
    r = rss - theta[2] + c * np.log(np.maximum(s2, s0 * s0) / (s0 * s0))
    g = np.where(s2 > s0 * s0, 2.0 * c / np.maximum(s2, s0 * s0), 0.0)
    jac = np.concatenate((d * g[:, None], -np.ones((d.shape[0], 1))), axis=1)
    return float(r @ r), r, jac, d


def refine_three(
    x0: FloatArray,
    positions: FloatArray,
    rss: FloatArray,
    *,
    p0_start: float,
    c: float,
    s0: float,
    dz: float = 0.0,
    iterations: int = 50,
    tol: float = 1e-9,
) -> FloatArray:
    """Levenberg-Marquardt over ``theta = (x, y, P0)`` of one episode, from ``(x0, p0_start)``.

    The full 3x3 Newton matrix (Gauss-Newton plus ``sum_k r_k Hess(r_k)``, which has no power
    terms) where it is positive definite, else Gauss-Newton's; damping ``mu diag(H)``; a step is
    kept where it lowers the cost; stops once the step is below ``tol``. No region, no
    profiling: an independent route to the same minimum. Returns ``theta`` (3,).
    """
    theta = np.array([x0[0], x0[1], p0_start], dtype=np.float64)
    cost, r, jac, d = _three_residuals(theta, positions, rss, c, s0, dz)
    mu = 1e-6
    for _ in range(iterations):
        H = jac.T @ jac
        grad = jac.T @ r
        s2 = d[:, 0] ** 2 + d[:, 1] ** 2 + dz * dz
        out = s2 > s0 * s0
        gk = np.where(out, 2.0 * c / np.maximum(s2, s0 * s0), 0.0)
        qk = np.where(out, r * gk / np.maximum(s2, s0 * s0), 0.0)
        Hn = H.copy()
        Hn[:2, :2] += (r @ gk) * np.eye(2) - 2.0 * (d * qk[:, None]).T @ d
        if np.all(np.linalg.eigvalsh(Hn) > 0.0):
            H = Hn
        step = np.linalg.solve(H + mu * np.diag(np.diag(H)), -grad)
        cand = theta + step
        cost_n, r_n, jac_n, d_n = _three_residuals(cand, positions, rss, c, s0, dz)
        if cost_n < cost:
            theta, cost, r, jac, d = cand, cost_n, r_n, jac_n, d_n
            mu *= 0.3
        else:
            mu *= 10.0
        if float(step @ step) < tol * tol:
            break
    return theta


def crlb_three(
    x: FloatArray,
    positions: FloatArray,
    *,
    path_loss_exponent: float,
    shadowing_std_db: float,
    s0: float,
    prior_std: float,
    dz: float = 0.0,
) -> tuple[FloatArray, FloatArray]:
    """``(C, J)`` (2, 2) of one episode: the position block ``C`` of ``inv(J3 + prior)``.

    ``J3`` is the 3x3 Fisher information of ``(x, y, P0)``, written out here (no call into the
    package); the prior ``I / prior_std^2`` is on the position only; ``J = inv(C)``. ``b``'s
    factor ``sigma^2`` scales both, so ``C`` is in m^2 as the kernel's.
    """
    d = np.asarray(x) - positions
    s2 = d[:, 0] ** 2 + d[:, 1] ** 2 + dz * dz
    # d mu_k / d x = -(10 beta / ln 10) d_k / (s_k max(s_k, s0)); d mu_k / d P0 = 1
    far = s2 > 1e-100
    v = np.zeros_like(d)
    v[far] = d[far] / np.sqrt(s2[far] * np.maximum(s2[far], s0 * s0))[:, None]
    g = np.concatenate((-(10.0 * path_loss_exponent / np.log(10.0)) * v, np.ones((len(d), 1))), 1)
    J3 = g.T @ g / shadowing_std_db**2
    J3[:2, :2] += np.eye(2) / prior_std**2
    C = np.linalg.inv(J3)[:2, :2]
    return C, np.linalg.inv(C)
