"""Frozen: the one-episode estimator and FIM kernels as they were before the power and height.

A verbatim copy of ``rigid_env/core/kernels/estimator.py`` (without its batch wrappers) and
``rigid_env/core/kernels/fim.py`` at commit 628bfec (main, before issue 23's model options), kept
so that the tests can check that the kernels with the power known and ``dz = 0`` compute what
these computed, bit for bit, on the same machine (stored numbers would not do: the reassociated
sums can round differently on CPUs of another vector width). Not to be edited.
"""

# ruff: noqa
# fmt: off
from __future__ import annotations

import math

import numpy as np
from numba import njit


# fdlibm's log (e_log.c): x = 2^k (1 + f) with sqrt(2)/2 <= 1 + f < sqrt(2), s = f / (2 + f),
# log(1 + f) = 2 s + s R(s^2) with a degree-14 minimax R; error below 1 ulp. Written with integer
# bit operations and no calls, so LLVM vectorises the loops (SIMD), which it cannot do with
# libm's scalar log: about 2.5x faster here. Only for positive, finite, normal x (distances
# clamped to s0 > 0).
_LG1 = 6.666666666666735130e-01
_LG2 = 3.999999999940941908e-01
_LG3 = 2.857142874366239149e-01
_LG4 = 2.222219843214978396e-01
_LG5 = 1.818357216161805012e-01
_LG6 = 1.531383769920937332e-01
_LG7 = 1.479819860511658591e-01
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_MANT = 0x000FFFFFFFFFFFFF
_SQRT2_MANT = 0x6A09E667F3BCD  # mantissa bits of sqrt(2)
_EXP_ONE = 1023 << 52  # exponent bits of [1, 2)
_EXP_HALF = 1022 << 52  # exponent bits of [1/2, 1)
_MAGIC = 0x4330000000000000  # 2^52: the integer e in the low bits of 2^52 + e
_TWO52 = 4503599627370496.0


@njit(cache=True, error_model="numpy")
def log_positive(x: np.ndarray, n: int, work: np.ndarray, out: np.ndarray) -> None:
    """``out[:n] = log(x[:n])`` for positive normal ``x`` (float64), within 1 ulp of libm.

    ``work`` is an int64 scratch array of shape (2, >= n); ``out`` may not alias ``x``.
    """
    xb = x.view(np.int64)
    mb = work[0]
    kb = work[1]
    for j in range(n):
        b = xb[j]
        mant = b & _MANT
        up = mant >= _SQRT2_MANT
        mb[j] = mant | (_EXP_HALF if up else _EXP_ONE)
        kb[j] = _MAGIC | ((b >> 52) + (1 if up else 0))
    m = mb.view(np.float64)
    kf = kb.view(np.float64)
    for j in range(n):
        f = m[j] - 1.0
        k = kf[j] - _TWO52 - 1023.0
        s = f / (2.0 + f)
        z = s * s
        w = z * z
        t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
        t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
        hfsq = 0.5 * f * f
        out[j] = k * _LN2_HI - ((hfsq - (s * (hfsq + (t2 + t1)) + k * _LN2_LO)) - f)


@njit(cache=True, error_model="numpy")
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
    m = ny * nx
    s02 = s0 * s0
    d2 = np.empty(m)
    lg = np.empty(m)
    acc = np.empty(m)
    work = np.empty((2, m), dtype=np.int64)
    for i in range(ni):
        ai = rss[i] - p0 - c * math.log(s02)
        px, py = pos[i, 0], pos[i, 1]
        for iy in range(ny):
            t = grid_y[iy] - py
            dy2 = t * t
            for ix in range(nx):
                u = grid_x[ix] - px
                v = u * u + dy2
                d2[iy * nx + ix] = v if v > s02 else s02  # the clamp s >= s0
        log_positive(d2, m, work, lg)
        if i == 0:
            for q in range(m):
                r = c * lg[q] + ai
                acc[q] = r * r
        else:
            for q in range(m):
                r = c * lg[q] + ai
                acc[q] += r * r
    flat = sse.reshape(m)
    for q in range(m):
        flat[q] += acc[q]


@njit(cache=True, error_model="numpy")
def sse_one(
    x: float,
    y: float,
    pos: np.ndarray,
    a: np.ndarray,
    n: int,
    c: float,
    s02: float,
    S: np.ndarray,
    T: np.ndarray,
    W: np.ndarray,
) -> float:
    """Sum of squared residuals at ``(x, y)`` over the first ``n`` measurements.

    ``a`` holds the offsets ``a_k``. Written for the Jacobian: ``S`` (4, >= n) gets the
    residuals, the offsets ``x - p_k`` (two rows) and the squared distances; ``T`` (2, >= n)
    float and ``W`` (2, >= n) int64 are scratch.
    """
    r, dx, dy, s2 = S[0], S[1], S[2], S[3]
    d2, lg = T[0], T[1]
    for k in range(n):
        ddx = x - pos[k, 0]
        ddy = y - pos[k, 1]
        v = ddx * ddx + ddy * ddy
        dx[k] = ddx
        dy[k] = ddy
        s2[k] = v
        d2[k] = v if v > s02 else s02
    log_positive(d2, n, W, lg)
    return _residuals(lg, a, n, c, r)


# The estimator's sums over measurements (the cost, Newton's matrix, the Fisher information)
# are reassociated (fastmath={"reassoc"} on these three kernels only) so that LLVM vectorises
# them; every term is computed as written, only the order of the additions is LLVM's. That
# order is fixed in the compiled code, the same for every episode, batch and thread count; it
# can differ in the last bits between CPUs of other vector widths (AVX2 against AVX-512).
@njit(cache=True, error_model="numpy", fastmath={"reassoc"})
def _residuals(lg: np.ndarray, a: np.ndarray, n: int, c: float, r: np.ndarray) -> float:
    """``r_k = c lg_k + a_k`` into ``r`` and ``sum_k r_k^2`` (the first ``n``)."""
    cost = 0.0
    for k in range(n):
        rk = c * lg[k] + a[k]
        r[k] = rk
        cost += rk * rk
    return cost


@njit(cache=True, error_model="numpy", fastmath={"reassoc"})
def _newton_sums(S: np.ndarray, n: int, c: float, s02: float):
    """``J^T J`` (3), ``J^T r`` (2), ``sum r_k g_k`` and ``sum q_k d_k d_k^T`` (3) from ``S``.

    ``S`` as :func:`sse_one` leaves it. Outside the clamp ``dr_k/dx = g_k d_k`` with
    ``g_k = 2 c / s_k^2``; inside it the gradient is 0 (a term of 0, branch-free so that the
    loop vectorises). ``q_k = r_k g_k / s_k^2``.
    """
    r, dx, dy, s2 = S[0], S[1], S[2], S[3]
    h00 = h01 = h11 = 0.0
    g0 = g1 = 0.0
    sg = 0.0
    q00 = q01 = q11 = 0.0
    for k in range(n):
        s2k = s2[k]
        out = s2k > s02
        gk = 2.0 * c / s2k if out else 0.0
        jx = dx[k] * gk
        jy = dy[k] * gk
        h00 += jx * jx
        h01 += jx * jy
        h11 += jy * jy
        rk = r[k]
        g0 += rk * jx
        g1 += rk * jy
        sg += rk * gk
        qk = rk * gk / s2k if out else 0.0
        q00 += qk * dx[k] * dx[k]
        q01 += qk * dx[k] * dy[k]
        q11 += qk * dy[k] * dy[k]
    return h00, h01, h11, g0, g1, sg, q00, q01, q11


@njit(cache=True, error_model="numpy")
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
    S: np.ndarray,
) -> tuple[float, float]:
    """Levenberg-Marquardt from ``(x, y)``, whose cost and ``S`` (:func:`sse_one`) are set.

    Newton's matrix (Gauss-Newton plus ``sum_k r_k Hess(r_k)``) where it is positive
    definite, else Gauss-Newton's; scale-aware damping ``mu tr(H)``; a step is kept only
    where it lowers the cost (then ``mu *= 0.3``, else ``mu *= 10``); the iterate stays in
    ``region`` = (x_min, x_max, y_min, y_max); a step shorter than ``tol_m`` ends the loop
    (and is taken without another evaluation).
    """
    mu = 1e-6
    tol2 = tol_m * tol_m
    Sn = np.empty_like(S)
    T = np.empty((2, n))
    W = np.empty((2, n), dtype=np.int64)
    for _ in range(iterations):
        # J^T J, J^T r, sum_k r_k g_k, sum_k q_k d_k d_k^T
        h00, h01, h11, g0, g1, sg, q00, q01, q11 = _newton_sums(S, n, c, s02)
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
        cn = sse_one(xn, yn, pos, a, n, c, s02, Sn, T, W)
        if cn < cost:
            x, y, cost = xn, yn, cn
            S, Sn = Sn, S
            mu *= 0.3
        else:
            mu *= 10.0
    return x, y


@njit(cache=True, error_model="numpy")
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
    is kept as the start unless the best cell fits better, a jump to another basin). When
    ``prev`` is kept but the best cell lies more than two grid spacings from it, the best cell
    may mark another basin whose minimum is lower than ``prev``'s although its cell centre is
    not (a narrow basin, once a UAV has passed close to the target): then LM runs from both
    starts and the lower refined cost wins (``prev``'s on a tie).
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
    a, S, T, W = _episode_arrays(rss, n, p0, c, s02)
    tol = 1e-2
    if use_prev:
        cost = sse_one(prev[0], prev[1], pos, a, n, c, s02, S, T, W)
        if cost <= best:
            px, py = refine_one(prev[0], prev[1], cost, pos, a, n, c, s02, iterations, region,
                                tol, S)  # fmt: skip
            sx = grid_x[1] - grid_x[0] if nx > 1 else 0.0
            sy = grid_y[1] - grid_y[0] if ny > 1 else 0.0
            far = 2.0 * max(sx, sy)
            dx, dy = x - prev[0], y - prev[1]
            if far > 0.0 and dx * dx + dy * dy > far * far:
                cost_p = sse_one(px, py, pos, a, n, c, s02, S, T, W)
                cost = sse_one(x, y, pos, a, n, c, s02, S, T, W)
                qx, qy = refine_one(x, y, cost, pos, a, n, c, s02, iterations, region, tol, S)
                if sse_one(qx, qy, pos, a, n, c, s02, S, T, W) < cost_p:
                    px, py = qx, qy
            out[0], out[1] = px, py
            return
    cost = sse_one(x, y, pos, a, n, c, s02, S, T, W)
    out[0], out[1] = refine_one(x, y, cost, pos, a, n, c, s02, iterations, region, tol, S)


@njit(cache=True, error_model="numpy")
def _episode_arrays(
    rss: np.ndarray, n: int, p0: float, c: float, s02: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The offsets ``a_k = P_k - P0 - c ln s0^2`` of the first ``n`` measurements, and the
    scratch arrays ``S`` (4, n), ``T`` (2, n), ``W`` (2, n) of :func:`sse_one`."""
    la = p0 + c * math.log(s02)
    a = np.empty(n)
    for k in range(n):
        a[k] = rss[k] - la
    S = np.empty((4, n))
    T = np.empty((2, n))
    W = np.empty((2, n), dtype=np.int64)
    return a, S, T, W


@njit(cache=True, error_model="numpy")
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
    j00, j01, j11 = _fisher_sums(x[0], x[1], pos, n, b, s0 * s0)
    pr = 1.0 / (prior_std * prior_std)
    j00 += pr
    j11 += pr
    J[0, 0], J[0, 1], J[1, 0], J[1, 1] = j00, j01, j01, j11
    det = j00 * j11 - j01 * j01
    C[0, 0] = j11 / det
    C[1, 1] = j00 / det
    C[0, 1] = C[1, 0] = -j01 / det


@njit(cache=True, error_model="numpy", fastmath={"reassoc"})
def _fisher_sums(x: float, y: float, pos: np.ndarray, n: int, b: float, s02: float):
    """``b sum_k d_k d_k^T / (s_k^2 max(s_k, s0)^2)`` (3 entries) at ``(x, y)``, branch-free."""
    j00 = j01 = j11 = 0.0
    for k in range(n):
        ddx = x - pos[k, 0]
        ddy = y - pos[k, 1]
        s2 = ddx * ddx + ddy * ddy
        w = b / ((s2 if s2 > s02 else s02) * s2) if s2 > 1e-100 else 0.0
        j00 += w * ddx * ddx
        j01 += w * ddx * ddy
        j11 += w * ddy * ddy
    return j00, j01, j11



# ---------------------------------------------------------------- fim


@njit(cache=True, error_model="numpy")
def fim_add(J: np.ndarray, pos: np.ndarray, x: np.ndarray, b: float, s0: float) -> None:
    """Add the information of the measurement positions ``pos`` (N, 2) to ``J`` (2, 2) at ``x``."""
    for k in range(pos.shape[0]):
        dx = x[0] - pos[k, 0]
        dy = x[1] - pos[k, 1]
        s2 = dx * dx + dy * dy
        if s2 > 1e-100:
            w = b / (max(s2, s0 * s0) * s2)
            J[0, 0] += w * dx * dx
            J[0, 1] += w * dx * dy
            J[1, 0] += w * dx * dy
            J[1, 1] += w * dy * dy


@njit(cache=True, error_model="numpy")
def fim_det_candidates(
    J0: np.ndarray, cand: np.ndarray, x: np.ndarray, b: float, s0: float
) -> np.ndarray:
    """``det(J0 + J_c)`` for every candidate set, ``cand`` (C, M, 2) -> (C,)."""
    out = np.empty(cand.shape[0])
    J = np.empty((2, 2))
    for c in range(cand.shape[0]):
        J[:] = J0
        fim_add(J, cand[c], x, b, s0)
        out[c] = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
    return out


@njit(cache=True, error_model="numpy")
def fim_decide_sequential(
    measurements: np.ndarray, cand: np.ndarray, x: np.ndarray, b: float, s0: float
) -> np.ndarray:
    """One greedy decision: UAV ``i`` maximises ``det J`` with UAVs ``< i`` placed.

    Parameters
    ----------
    measurements : ndarray of shape (N, 2)
    cand : ndarray of shape (I, l, 2)
    x : ndarray of shape (2,)
        The estimate.

    Returns
    -------
    action : ndarray of shape (I,), int64
        Ties to the lowest index.
    """
    J = np.zeros((2, 2))
    fim_add(J, measurements, x, b, s0)
    n_uav = cand.shape[0]
    out = np.empty(n_uav, dtype=np.int64)
    for i in range(n_uav):
        best = 0
        best_det = -np.inf
        for c in range(cand.shape[1]):
            Jc = J.copy()
            fim_add(Jc, cand[i, c : c + 1], x, b, s0)
            det = Jc[0, 0] * Jc[1, 1] - Jc[0, 1] * Jc[1, 0]
            if det > best_det:  # strict: ties to the lowest index
                best = c
                best_det = det
        out[i] = best
        fim_add(J, cand[i, best : best + 1], x, b, s0)
    return out
