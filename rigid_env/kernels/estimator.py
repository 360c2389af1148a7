"""Kernels of the ML target estimator: likelihood grid, best cell, Levenberg-Marquardt, CRLB.

One episode per call (``*_one``), serial; :mod:`rigid_env.kernels.epoch` runs them over a
batch with ``numba.prange``. The residual of measurement ``k`` at a point ``x`` is

``r_k(x) = a_k + c ln(max(||x - p_k||^2, s0^2))``,  ``a_k = P_k - P0 - c ln s0^2``

with ``c = 5 beta / ln 10`` (:func:`rigid_env.channel.log_range_coefficient`), so that the
maximum-likelihood estimate minimises ``sum_k r_k^2`` (method.md section 2). The numpy
implementation these replace is kept in ``tests/oracle_estimator.py`` as their oracle.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

__all__ = [
    "crlb_batch",
    "crlb_one",
    "estimate_batch",
    "estimate_one",
    "grid_add_batch",
    "grid_add_one",
    "refine_batch",
    "refine_one",
    "sse_batch",
    "sse_one",
]


@njit(cache=True)
def grid_add_one(
    sse: np.ndarray,
    grid_x: np.ndarray,
    grid_y: np.ndarray,
    pos: np.ndarray,
    rss: np.ndarray,
    p0: float,
    c: float,
    s0: float,
) -> None:
    """Add the squared residuals of the measurements ``pos`` (I, 2), ``rss`` (I,) to ``sse``.

    ``sse`` has shape (ny, nx) (cell ``(iy, ix)`` at ``(grid_x[ix], grid_y[iy])``) and is
    updated in place; one epoch's ``I`` terms are summed in UAV order, then added.
    """
    ni = pos.shape[0]
    ny, nx = sse.shape
    s02 = s0 * s0
    a = np.empty(ni)
    dx2 = np.empty((ni, nx))
    for i in range(ni):
        a[i] = rss[i] - p0 - c * math.log(s02)
        for ix in range(nx):
            t = grid_x[ix] - pos[i, 0]
            dx2[i, ix] = t * t
    acc = np.empty(nx)
    for iy in range(ny):
        for i in range(ni):
            t = grid_y[iy] - pos[i, 1]
            dy2 = t * t
            ai = a[i]
            for ix in range(nx):
                d2 = dx2[i, ix] + dy2
                if d2 < s02:  # the clamp s >= s0
                    d2 = s02
                r = c * math.log(d2) + ai
                if i == 0:
                    acc[ix] = r * r
                else:
                    acc[ix] += r * r
        for ix in range(nx):
            sse[iy, ix] += acc[ix]


@njit(cache=True)
def sse_one(
    x: float,
    y: float,
    pos: np.ndarray,
    a: np.ndarray,
    n: int,
    c: float,
    s02: float,
    r: np.ndarray,
    dx: np.ndarray,
    dy: np.ndarray,
    s2: np.ndarray,
) -> float:
    """Sum of squared residuals at ``(x, y)`` over the first ``n`` measurements.

    ``a`` holds the offsets ``a_k``; the residuals, offsets ``x - p_k`` and squared distances
    are written to ``r``, ``dx``, ``dy``, ``s2`` (each of length >= ``n``) for the Jacobian.
    """
    cost = 0.0
    for k in range(n):
        ddx = x - pos[k, 0]
        ddy = y - pos[k, 1]
        d2 = ddx * ddx + ddy * ddy
        dx[k] = ddx
        dy[k] = ddy
        s2[k] = d2
        rk = c * math.log(d2 if d2 > s02 else s02) + a[k]
        r[k] = rk
        cost += rk * rk
    return cost


@njit(cache=True)
def refine_one(
    x: float,
    y: float,
    cost: float,
    pos: np.ndarray,
    a: np.ndarray,
    n: int,
    c: float,
    s02: float,
    iterations: int,
    region: np.ndarray,
    tol_m: float,
    r: np.ndarray,
    dx: np.ndarray,
    dy: np.ndarray,
    s2: np.ndarray,
) -> tuple[float, float]:
    """Levenberg-Marquardt from ``(x, y)``, whose cost and residual arrays are already set.

    Newton's matrix (Gauss-Newton plus ``sum_k r_k Hess(r_k)``) where it is positive
    definite, else Gauss-Newton's; scale-aware damping ``mu tr(H)``; a step is kept only
    where it lowers the cost (then ``mu *= 0.3``, else ``mu *= 10``); the iterate stays in
    ``region`` = (x_min, x_max, y_min, y_max); a step shorter than ``tol_m`` ends the loop
    (and is taken without another evaluation).
    """
    mu = 1e-6
    tol2 = tol_m * tol_m
    rn = np.empty(n)
    dxn = np.empty(n)
    dyn = np.empty(n)
    s2n = np.empty(n)
    for _ in range(iterations):
        h00 = h01 = h11 = 0.0  # J^T J
        g0 = g1 = 0.0  # J^T r
        sg = 0.0  # sum_k r_k g_k
        q00 = q01 = q11 = 0.0  # sum_k q_k d_k d_k^T
        for k in range(n):
            s2k = s2[k]
            if s2k > s02:  # dr/dx = 2 c (x - p) / s^2 outside the clamp, 0 inside it
                gk = 2.0 * c / s2k
                jx = dx[k] * gk
                jy = dy[k] * gk
                h00 += jx * jx
                h01 += jx * jy
                h11 += jy * jy
                rk = r[k]
                g0 += rk * jx
                g1 += rk * jy
                sg += rk * gk
                qk = rk * gk / s2k
                q00 += qk * dx[k] * dx[k]
                q01 += qk * dx[k] * dy[k]
                q11 += qk * dy[k] * dy[k]
        # Newton: add sum_k r_k Hess(r_k), Hess(r_k) = g_k (I - 2 d_k d_k^T / s_k^2); with
        # 5 dB residuals Gauss-Newton alone converges only linearly.
        n00 = h00 + sg - 2.0 * q00
        n01 = h01 - 2.0 * q01
        n11 = h11 + sg - 2.0 * q11
        if n00 > 0.0 and n00 * n11 - n01 * n01 > 0.0:
            h00, h01, h11 = n00, n01, n11
        damp = mu * (h00 + h11 + 1e-12)
        h00 += damp
        h11 += damp
        det = h00 * h11 - h01 * h01
        sx = -(h11 * g0 - h01 * g1) / det
        sy = -(h00 * g1 - h01 * g0) / det
        xn = min(max(x + sx, region[0]), region[1])
        yn = min(max(y + sy, region[2]), region[3])
        if sx * sx + sy * sy < tol2:
            return xn, yn
        cn = sse_one(xn, yn, pos, a, n, c, s02, rn, dxn, dyn, s2n)
        if cn < cost:
            x, y, cost = xn, yn, cn
            r, rn = rn, r
            dx, dxn = dxn, dx
            dy, dyn = dyn, dy
            s2, s2n = s2n, s2
            mu *= 0.3
        else:
            mu *= 10.0
    return x, y


@njit(cache=True)
def estimate_one(
    sse: np.ndarray,
    grid_x: np.ndarray,
    grid_y: np.ndarray,
    pos: np.ndarray,
    rss: np.ndarray,
    n: int,
    prev: np.ndarray,
    use_prev: bool,
    refine: bool,
    iterations: int,
    region: np.ndarray,
    p0: float,
    c: float,
    s0: float,
    out: np.ndarray,
) -> None:
    """The ML estimate of one episode into ``out`` (2,).

    The best cell of ``sse`` (ny, nx) (the first one on ties, row-major), then, with
    ``refine``, Levenberg-Marquardt from the better of that cell and ``prev`` (used when
    ``use_prev``: the grid holds the exact cost at its cell centres, so the previous estimate
    is kept as the start unless the best cell fits better, a jump to another basin).
    ``pos`` (>= n, 2) and ``rss`` (>= n,) hold the episode's measurements so far.
    """
    ny, nx = sse.shape
    best = sse[0, 0]
    biy = bix = 0
    for iy in range(ny):
        for ix in range(nx):
            v = sse[iy, ix]
            if v < best:
                best, biy, bix = v, iy, ix
    x, y = grid_x[bix], grid_y[biy]
    if not refine:
        out[0], out[1] = x, y
        return
    s02 = s0 * s0
    a = np.empty(n)
    la = p0 + c * math.log(s02)
    for k in range(n):
        a[k] = rss[k] - la
    r = np.empty(n)
    dx = np.empty(n)
    dy = np.empty(n)
    s2 = np.empty(n)
    cost = -1.0
    if use_prev:
        cost = sse_one(prev[0], prev[1], pos, a, n, c, s02, r, dx, dy, s2)
        if cost <= best:
            x, y = prev[0], prev[1]
        else:
            cost = -1.0
    if cost < 0.0:
        cost = sse_one(x, y, pos, a, n, c, s02, r, dx, dy, s2)
    out[0], out[1] = refine_one(
        x, y, cost, pos, a, n, c, s02, iterations, region, 1e-2, r, dx, dy, s2
    )


@njit(cache=True)
def crlb_one(
    x: np.ndarray,
    pos: np.ndarray,
    n: int,
    b: float,
    s0: float,
    prior_std: float,
    C: np.ndarray,
    J: np.ndarray,
) -> None:
    """Cramer-Rao covariance ``C`` and information ``J`` (2, 2) at ``x`` (2,), in place.

    ``J = b sum_k d_k d_k^T / (s_k^2 max(s_k, s0)^2) + I / prior_std^2`` with ``d_k = x - p_k``
    (a measurement closer than 1e-50 m to ``x`` has no direction and adds nothing), and
    ``C = J^-1`` in closed form.
    """
    s02 = s0 * s0
    j00 = j01 = j11 = 0.0
    for k in range(n):
        ddx = x[0] - pos[k, 0]
        ddy = x[1] - pos[k, 1]
        s2 = ddx * ddx + ddy * ddy
        if s2 > 1e-100:
            w = b / ((s2 if s2 > s02 else s02) * s2)
            j00 += w * ddx * ddx
            j01 += w * ddx * ddy
            j11 += w * ddy * ddy
    pr = 1.0 / (prior_std * prior_std)
    j00 += pr
    j11 += pr
    J[0, 0], J[0, 1], J[1, 0], J[1, 1] = j00, j01, j01, j11
    det = j00 * j11 - j01 * j01
    C[0, 0] = j11 / det
    C[1, 1] = j00 / det
    C[0, 1] = C[1, 0] = -j01 / det


# ---------------------------------------------------------------- batches (one episode a row)


@njit(cache=True, parallel=True)
def grid_add_batch(
    sse: np.ndarray,
    rows: np.ndarray,
    grid_x: np.ndarray,
    grid_y: np.ndarray,
    pos: np.ndarray,
    rss: np.ndarray,
    p0: float,
    c: float,
    s0: float,
) -> None:
    """:func:`grid_add_one` for episodes ``rows`` (b,) of ``sse`` (B, ny, nx); pos (b, I, 2)."""
    for j in prange(rows.shape[0]):
        grid_add_one(sse[rows[j]], grid_x, grid_y, pos[j], rss[j], p0, c, s0)


@njit(cache=True, parallel=True)
def estimate_batch(
    sse: np.ndarray,
    rows: np.ndarray,
    grid_x: np.ndarray,
    grid_y: np.ndarray,
    pos: np.ndarray,
    rss: np.ndarray,
    n: np.ndarray,
    prev: np.ndarray,
    use_prev: np.ndarray,
    refine: bool,
    iterations: int,
    region: np.ndarray,
    p0: float,
    c: float,
    s0: float,
    out: np.ndarray,
) -> None:
    """:func:`estimate_one` for episodes ``rows`` (b,); pos (b, N, 2), rss (b, N), n (b,)."""
    for j in prange(rows.shape[0]):
        estimate_one(
            sse[rows[j]],
            grid_x,
            grid_y,
            pos[j],
            rss[j],
            n[j],
            prev[j],
            use_prev[j],
            refine,
            iterations,
            region,
            p0,
            c,
            s0,
            out[j],
        )


@njit(cache=True, parallel=True)
def refine_batch(
    x0: np.ndarray,
    pos: np.ndarray,
    rss: np.ndarray,
    n: np.ndarray,
    p0: float,
    c: float,
    s0: float,
    iterations: int,
    region: np.ndarray,
    tol_m: float,
    out: np.ndarray,
) -> None:
    """:func:`refine_one` from the starts ``x0`` (b, 2); pos (b, N, 2), rss (b, N), n (b,)."""
    s02 = s0 * s0
    la = p0 + c * math.log(s02)
    for j in prange(x0.shape[0]):
        m = n[j]
        a = np.empty(m)
        for k in range(m):
            a[k] = rss[j, k] - la
        r, dx, dy, s2 = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
        cost = sse_one(x0[j, 0], x0[j, 1], pos[j], a, m, c, s02, r, dx, dy, s2)
        out[j, 0], out[j, 1] = refine_one(
            x0[j, 0], x0[j, 1], cost, pos[j], a, m, c, s02, iterations, region, tol_m, r, dx, dy, s2
        )


@njit(cache=True, parallel=True)
def sse_batch(
    x: np.ndarray, pos: np.ndarray, rss: np.ndarray, n: np.ndarray, p0: float, c: float, s0: float
) -> np.ndarray:
    """Sum of squared residuals at ``x`` (b, 2); pos (b, N, 2), rss (b, N), n (b,)."""
    s02 = s0 * s0
    la = p0 + c * math.log(s02)
    out = np.empty(x.shape[0])
    for j in prange(x.shape[0]):
        m = n[j]
        a = np.empty(m)
        for k in range(m):
            a[k] = rss[j, k] - la
        r, dx, dy, s2 = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
        out[j] = sse_one(x[j, 0], x[j, 1], pos[j], a, m, c, s02, r, dx, dy, s2)
    return out


@njit(cache=True, parallel=True)
def crlb_batch(
    x: np.ndarray,
    pos: np.ndarray,
    n: np.ndarray,
    b: float,
    s0: float,
    prior_std: float,
    C: np.ndarray,
    J: np.ndarray,
) -> None:
    """:func:`crlb_one` at ``x`` (b, 2) into ``C``, ``J`` (b, 2, 2); pos (b, N, 2), n (b,)."""
    for j in prange(x.shape[0]):
        crlb_one(x[j], pos[j], n[j], b, s0, prior_std, C[j], J[j])
