"""Kernels of the ML target estimator: likelihood grid, best cell, Levenberg-Marquardt, CRLB.

One episode per call (``*_one``), serial; :mod:`rigid_env.core.kernels.epoch` runs them over a
batch with ``numba.prange``. The residual of measurement ``k`` at a point ``x`` is

``r_k(x) = a_k + c ln(max(||x - p_k||^2, s0^2))``,  ``a_k = P_k - P0 - c ln s0^2``

with ``c = 5 beta / ln 10`` (:func:`rigid_env.core.channel.log_range_coefficient`), so that the
maximum-likelihood estimate minimises ``sum_k r_k^2`` (method.md section 2). The model's range
is three-dimensional: ``||x - p_k||^2`` stands for ``(x - p_k)^2 + (y - q_k)^2 + dz^2`` with the
known height ``dz`` of the UAVs above the target (the argument ``dz2 = dz^2``; 0 gives the
paper's 2-D range, bit for bit).

Unknown transmit power (``profiled=True``): ``P0`` enters the residuals as a common offset, so
its ML value at any point is the mean residual and the cost at the best power is the centred
sum ``sum_k (r_k - r_bar)^2`` (``P0`` profiled out in closed form). The grid keeps the sums of
``r_k`` and ``r_k^2`` per cell (``moments``), Levenberg-Marquardt runs on the profiled cost
(its Newton matrix is the Schur complement of the three-parameter one), and the Cramer-Rao
bound is the position block of the inverse 3x3 Fisher information (method.md section 2). The
known-power path calls the functions it called before; the branch is taken once per call,
outside the loops over cells and measurements. The numpy implementation these replace is kept
in ``tests/oracle_estimator.py`` as their oracle, with the three-parameter fit as a slow
oracle.

Unknown path-loss exponent (``profiled=PROFILE_EXPONENT``): ``c`` (that is ``beta``) enters
the residuals linearly, ``r_k(c') = r_k + (c' - c) l_k`` with ``l_k = ln(max(s_k^2, s0^2) /
s0^2)`` (0 inside the clamp), so at any point the cost is the quadratic ``S_rr + 2 u S_rl +
u^2 S_ll`` in ``u = c' - c``, minimised in closed form at ``u = -S_rl / S_ll`` and clamped to
``[C_MIN, C_MAX]`` (:data:`EXPONENT_MIN`, :data:`EXPONENT_MAX`); with ``S_ll = 0`` (every
measurement inside the clamp: ``beta`` not identifiable) ``c'`` is the nominal ``c`` (clamped).
The grid keeps ``S_rr``, ``S_rl``, ``S_ll`` per cell (``moments`` (3, ny, nx)), LM runs on the
profiled cost (its Newton matrix the Schur complement of the exponent in the 3x3 one, while
the fitted exponent is inside its interval), and the Cramer-Rao bound is the position block of
the inverse 3x3 Fisher information of ``(x, y, beta)`` at the fitted exponent. The known-model
and power paths compute what they did before.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from rigid_env.core.kernels._cache import cached_njit

__all__ = [
    "C_MAX",
    "C_MIN",
    "C_PER_EXPONENT",
    "EXPONENT_MAX",
    "EXPONENT_MIN",
    "PROFILE_EXPONENT",
    "PROFILE_NONE",
    "PROFILE_POWER",
    "crlb_batch",
    "crlb_exponent_batch",
    "crlb_one",
    "estimate_batch",
    "estimate_one",
    "exponent_batch",
    "exponent_one",
    "grid_add_batch",
    "grid_add_exponent_batch",
    "grid_add_exponent_one",
    "grid_add_one",
    "grid_add_profiled_batch",
    "grid_add_profiled_one",
    "log_positive",
    "power_batch",
    "refine_batch",
    "refine_one",
    "sse_batch",
    "sse_exponent_one",
    "sse_one",
    "sse_profiled_one",
]

PROFILE_NONE, PROFILE_POWER, PROFILE_EXPONENT = 0, 1, 2
"""The kernels' ``profiled`` argument: which parameter of the channel model is estimated with
the position (profiled out in closed form): none (the model known; ``False`` also means it),
the transmit power (``True`` also means it), the path-loss exponent."""
EXPONENT_MIN, EXPONENT_MAX = 1.0, 6.0
"""The interval the fitted path-loss exponent is clamped to: below 1 no physical channel (free
space is 2, guided propagation in corridors 1.6-1.8), above 6 none measured (obstructed
buildings 4-6; Rappaport, Wireless Communications, table 4.2). The clamp keeps the fit
finite where ``beta`` is barely identifiable (few measurements, all at similar ranges)."""
C_PER_EXPONENT = 5.0 / math.log(10.0)
"""``c / beta`` (:func:`rigid_env.core.channel.log_range_coefficient`)."""
C_MIN, C_MAX = C_PER_EXPONENT * EXPONENT_MIN, C_PER_EXPONENT * EXPONENT_MAX
"""The clamp in units of ``c``."""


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


@cached_njit(error_model="numpy")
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


@cached_njit(error_model="numpy")
def grid_add_one(
    sse: np.ndarray,
    grid_x: np.ndarray,
    grid_y: np.ndarray,
    pos: np.ndarray,
    rss: np.ndarray,
    p0: float,
    c: float,
    s0: float,
    dz2: float,
) -> None:
    """Add the squared residuals of the measurements ``pos`` (I, 2), ``rss`` (I,) to ``sse``.

    ``sse`` has shape (ny, nx) (cell ``(iy, ix)`` at ``(grid_x[ix], grid_y[iy])``) and is
    updated in place; one epoch's ``I`` terms are summed in UAV order, then added. ``dz2``:
    the squared height of the UAVs above the target [m^2].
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
        _cell_logs(grid_x, grid_y, pos[i, 0], pos[i, 1], s02, dz2, d2, work, lg)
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


@cached_njit(error_model="numpy")
def _cell_logs(
    grid_x: np.ndarray,
    grid_y: np.ndarray,
    px: float,
    py: float,
    s02: float,
    dz2: float,
    d2: np.ndarray,
    work: np.ndarray,
    lg: np.ndarray,
) -> None:
    """``lg = ln(max(s^2, s0^2))`` of every cell (row-major) for a measurement at ``(px, py)``.

    ``s^2 = dx^2 + (dy^2 + dz^2)``: the height enters with the row's ``dy^2``, outside the
    loop over the cells (with ``dz2 = 0`` the sum is the 2-D one, bit for bit).
    """
    ny, nx = grid_y.shape[0], grid_x.shape[0]
    for iy in range(ny):
        t = grid_y[iy] - py
        dy2 = t * t + dz2
        for ix in range(nx):
            u = grid_x[ix] - px
            v = u * u + dy2
            d2[iy * nx + ix] = v if v > s02 else s02  # the clamp s >= s0
    log_positive(d2, ny * nx, work, lg)


@cached_njit(error_model="numpy")
def grid_add_profiled_one(
    sse: np.ndarray,
    moments: np.ndarray,
    n: int,
    grid_x: np.ndarray,
    grid_y: np.ndarray,
    pos: np.ndarray,
    rss: np.ndarray,
    p0: float,
    c: float,
    s0: float,
    dz2: float,
) -> None:
    """:func:`grid_add_one` with the transmit power profiled out of every cell.

    ``moments`` (2, ny, nx) holds each cell's sums of the residuals ``r_k`` (at the nominal
    ``p0``) and of ``r_k^2``; the measurements ``pos`` (I, 2), ``rss`` (I,) are added to both,
    and ``sse`` (ny, nx) is overwritten with the cost at the cell's ML power, ``sum_k r_k^2 -
    (sum_k r_k)^2 / n``, where ``n`` counts every measurement added so far, these included.
    """
    ni = pos.shape[0]
    ny, nx = sse.shape
    m = ny * nx
    s02 = s0 * s0
    d2 = np.empty(m)
    lg = np.empty(m)
    acc1 = np.zeros(m)
    acc2 = np.zeros(m)
    work = np.empty((2, m), dtype=np.int64)
    for i in range(ni):
        ai = rss[i] - p0 - c * math.log(s02)
        _cell_logs(grid_x, grid_y, pos[i, 0], pos[i, 1], s02, dz2, d2, work, lg)
        for q in range(m):
            r = c * lg[q] + ai
            acc1[q] += r
            acc2[q] += r * r
    m1 = moments[0].reshape(m)
    m2 = moments[1].reshape(m)
    flat = sse.reshape(m)
    inv_n = 1.0 / n
    for q in range(m):
        s1 = m1[q] + acc1[q]
        s2 = m2[q] + acc2[q]
        m1[q] = s1
        m2[q] = s2
        v = s2 - s1 * s1 * inv_n
        flat[q] = v if v > 0.0 else 0.0  # >= 0 up to rounding; the clamp keeps it a cost


@cached_njit(error_model="numpy")
def grid_add_exponent_one(
    sse: np.ndarray,
    moments: np.ndarray,
    grid_x: np.ndarray,
    grid_y: np.ndarray,
    pos: np.ndarray,
    rss: np.ndarray,
    p0: float,
    c: float,
    s0: float,
    dz2: float,
) -> None:
    """:func:`grid_add_one` with the path-loss exponent profiled out of every cell.

    ``moments`` (3, ny, nx) holds each cell's sums ``S_rr``, ``S_rl``, ``S_ll`` of ``r_k^2``,
    ``r_k l_k`` and ``l_k^2`` (``r_k`` the residual at the nominal ``c``, ``l_k = ln(max(s_k^2,
    s0^2) / s0^2)``, ``dr_k / dc``); the measurements ``pos`` (I, 2), ``rss`` (I,) are added to
    the three, and ``sse`` (ny, nx) is overwritten with the cost at the cell's ML exponent
    (clamped, :func:`_exponent_shift`): ``S_rr + u (2 S_rl + u S_ll)``.
    """
    ni = pos.shape[0]
    ny, nx = sse.shape
    m = ny * nx
    s02 = s0 * s0
    ls0 = math.log(s02)
    d2 = np.empty(m)
    lg = np.empty(m)
    acc0 = np.zeros(m)
    acc1 = np.zeros(m)
    acc2 = np.zeros(m)
    work = np.empty((2, m), dtype=np.int64)
    for i in range(ni):
        ai = rss[i] - p0 - c * ls0
        _cell_logs(grid_x, grid_y, pos[i, 0], pos[i, 1], s02, dz2, d2, work, lg)
        for q in range(m):
            r = c * lg[q] + ai
            ell = lg[q] - ls0 if d2[q] > s02 else 0.0  # exactly 0 inside the clamp
            acc0[q] += r * r
            acc1[q] += r * ell
            acc2[q] += ell * ell
    m0 = moments[0].reshape(m)
    m1 = moments[1].reshape(m)
    m2 = moments[2].reshape(m)
    flat = sse.reshape(m)
    for q in range(m):
        s_rr = m0[q] + acc0[q]
        s_rl = m1[q] + acc1[q]
        s_ll = m2[q] + acc2[q]
        m0[q] = s_rr
        m1[q] = s_rl
        m2[q] = s_ll
        u = _exponent_shift(s_rl, s_ll, c)
        v = s_rr + u * (2.0 * s_rl + u * s_ll)
        flat[q] = v if v > 0.0 else 0.0  # >= 0 up to rounding; the clamp keeps it a cost


@cached_njit(error_model="numpy")
def _exponent_shift(s_rl: float, s_ll: float, c: float) -> float:
    """``u = c' - c`` of the ML coefficient ``c'``: ``c - S_rl / S_ll`` clamped to
    ``[C_MIN, C_MAX]``; the nominal ``c`` (clamped) where ``S_ll = 0`` (no measurement outside
    the clamp ``s0``: the exponent does not enter the model)."""
    cs = c - s_rl / s_ll if s_ll > 0.0 else c
    cs = min(max(cs, C_MIN), C_MAX)  # a NaN cannot arise: s_ll > 0 is checked
    return cs - c


@cached_njit(error_model="numpy")
def sse_one(
    x: float,
    y: float,
    pos: np.ndarray,
    a: np.ndarray,
    n: int,
    c: float,
    s02: float,
    dz2: float,
    S: np.ndarray,
    T: np.ndarray,
    W: np.ndarray,
) -> float:
    """Sum of squared residuals at ``(x, y)`` over the first ``n`` measurements.

    ``a`` holds the offsets ``a_k``. Written for the Jacobian: ``S`` (4, >= n) gets the
    residuals, the offsets ``x - p_k`` (two rows) and the squared ranges (``dz2`` included);
    ``T`` (2, >= n) float and ``W`` (2, >= n) int64 are scratch.
    """
    _ranges(x, y, pos, n, s02, dz2, S, T, W)
    return _residuals(T[1], a, n, c, S[0])


@cached_njit(error_model="numpy")
def sse_profiled_one(
    x: float,
    y: float,
    pos: np.ndarray,
    a: np.ndarray,
    n: int,
    c: float,
    s02: float,
    dz2: float,
    S: np.ndarray,
    T: np.ndarray,
    W: np.ndarray,
) -> float:
    """:func:`sse_one` at the ML transmit power: ``sum_k (r_k - r_bar)^2``.

    ``S[0]`` gets the centred residuals ``r_k - r_bar``; ``r_bar`` (the ML power's offset
    from the nominal ``P0``) is :func:`_power_offset`.
    """
    _ranges(x, y, pos, n, s02, dz2, S, T, W)
    return _residuals_profiled(T[1], a, n, c, S[0])


@cached_njit(error_model="numpy")
def sse_exponent_one(
    x: float,
    y: float,
    pos: np.ndarray,
    a: np.ndarray,
    n: int,
    c: float,
    s02: float,
    dz2: float,
    S: np.ndarray,
    T: np.ndarray,
    W: np.ndarray,
) -> float:
    """:func:`sse_one` at the ML path-loss exponent (clamped): ``sum_k (r_k + u l_k)^2``.

    ``S`` (6, >= n): rows 1-3 as :func:`sse_one`; ``S[4]`` gets ``l_k``, ``S[5]`` the residuals
    at the nominal ``c``, ``S[0]`` those at the fitted ``c + u`` (``u``: :func:`_exponent_fit`
    of ``S[5]``, ``S[4]``).
    """
    _ranges(x, y, pos, n, s02, dz2, S, T, W)
    _exponent_terms(T[1], S[3], a, n, c, s02, math.log(s02), S[5], S[4])
    u = _exponent_fit(S[5], S[4], n, c)[0]
    return _shifted_residuals(S[5], S[4], n, u, S[0])


@cached_njit(error_model="numpy")
def _exponent_terms(
    lg: np.ndarray,
    s2: np.ndarray,
    a: np.ndarray,
    n: int,
    c: float,
    s02: float,
    ls0: float,
    r: np.ndarray,
    ell: np.ndarray,
) -> None:
    """``r_k = c lg_k + a_k`` (nominal ``c``) and ``l_k = lg_k - ln s0^2`` (0 where the squared
    range ``s2_k`` is inside the clamp) of the first ``n`` measurements."""
    for k in range(n):
        lk = lg[k]
        r[k] = c * lk + a[k]
        ell[k] = lk - ls0 if s2[k] > s02 else 0.0


@cached_njit(error_model="numpy", fastmath={"reassoc"})
def _exponent_fit(r: np.ndarray, ell: np.ndarray, n: int, c: float) -> tuple[float, float, bool]:
    """``(u, S_ll, inside)``: the ML shift ``u`` of ``c`` (:func:`_exponent_shift`) from the
    nominal residuals ``r`` and ``l_k``; ``inside``: the fitted exponent lies strictly inside
    its interval (the profile then varies the exponent with the position)."""
    s_rl = s_ll = 0.0
    for k in range(n):
        s_rl += r[k] * ell[k]
        s_ll += ell[k] * ell[k]
    u = _exponent_shift(s_rl, s_ll, c)
    cs = c + u
    return u, s_ll, s_ll > 0.0 and C_MIN < cs < C_MAX


@cached_njit(error_model="numpy", fastmath={"reassoc"})
def _shifted_residuals(r0: np.ndarray, ell: np.ndarray, n: int, u: float, r: np.ndarray
                       ) -> float:  # fmt: skip
    """``r_k = r0_k + u l_k`` into ``r`` and ``sum_k r_k^2`` (the first ``n``)."""
    cost = 0.0
    for k in range(n):
        rk = r0[k] + u * ell[k]
        r[k] = rk
        cost += rk * rk
    return cost


@cached_njit(error_model="numpy")
def _ranges(
    x: float,
    y: float,
    pos: np.ndarray,
    n: int,
    s02: float,
    dz2: float,
    S: np.ndarray,
    T: np.ndarray,
    W: np.ndarray,
) -> None:
    """``S[1:4]`` = ``x - p_k`` (two rows) and ``s_k^2``; ``T[1] = ln(max(s_k^2, s0^2))``."""
    dx, dy, s2 = S[1], S[2], S[3]
    d2, lg = T[0], T[1]
    for k in range(n):
        ddx = x - pos[k, 0]
        ddy = y - pos[k, 1]
        v = ddx * ddx + ddy * ddy + dz2
        dx[k] = ddx
        dy[k] = ddy
        s2[k] = v
        d2[k] = v if v > s02 else s02
    log_positive(d2, n, W, lg)


# The estimator's sums over measurements (the cost, Newton's matrix, the Fisher information)
# are reassociated (fastmath={"reassoc"} on these kernels only) so that LLVM vectorises
# them; every term is computed as written, only the order of the additions is LLVM's. That
# order is fixed in the compiled code, the same for every episode, batch and thread count; it
# can differ in the last bits between CPUs of other vector widths (AVX2 against AVX-512).
@cached_njit(error_model="numpy", fastmath={"reassoc"})
def _residuals(lg: np.ndarray, a: np.ndarray, n: int, c: float, r: np.ndarray) -> float:
    """``r_k = c lg_k + a_k`` into ``r`` and ``sum_k r_k^2`` (the first ``n``)."""
    cost = 0.0
    for k in range(n):
        rk = c * lg[k] + a[k]
        r[k] = rk
        cost += rk * rk
    return cost


@cached_njit(error_model="numpy", fastmath={"reassoc"})
def _residuals_profiled(lg: np.ndarray, a: np.ndarray, n: int, c: float, r: np.ndarray) -> float:
    """``r_k = c lg_k + a_k - r_bar`` into ``r`` and ``sum_k r_k^2``: the cost at the ML power.

    Two passes (the mean, then the centred squares), which keeps the cost accurate however
    far the true power lies from the nominal one.
    """
    tot = 0.0
    for k in range(n):
        rk = c * lg[k] + a[k]
        r[k] = rk
        tot += rk
    mean = tot / n
    cost = 0.0
    for k in range(n):
        rk = r[k] - mean
        r[k] = rk
        cost += rk * rk
    return cost


@cached_njit(error_model="numpy", fastmath={"reassoc"})
def _power_offset(lg: np.ndarray, a: np.ndarray, n: int, c: float) -> float:
    """``r_bar = mean_k (c lg_k + a_k)``: the ML power minus the nominal ``P0`` [dB]."""
    tot = 0.0
    for k in range(n):
        tot += c * lg[k] + a[k]
    return tot / n


@cached_njit(error_model="numpy", fastmath={"reassoc"})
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


@cached_njit(error_model="numpy", fastmath={"reassoc"})
def _jacobian_sums(S: np.ndarray, n: int, c: float, s02: float) -> tuple[float, float]:
    """``sum_k dr_k/dx`` (2): the position block's coupling to the power, from ``S``."""
    dx, dy, s2 = S[1], S[2], S[3]
    j0 = j1 = 0.0
    for k in range(n):
        s2k = s2[k]
        gk = 2.0 * c / s2k if s2k > s02 else 0.0
        j0 += dx[k] * gk
        j1 += dy[k] * gk
    return j0, j1


@cached_njit(error_model="numpy", fastmath={"reassoc"})
def _exponent_coupling(S: np.ndarray, n: int, c: float, s02: float) -> tuple[float, float]:
    """``sum_k l_k dr_k/dx`` (2) at the coefficient ``c``: Gauss-Newton's coupling of the
    position to ``c``, from ``S`` (:func:`sse_exponent_one`)."""
    dx, dy, s2, ell = S[1], S[2], S[3], S[4]
    j0 = j1 = 0.0
    for k in range(n):
        s2k = s2[k]
        gk = 2.0 * c / s2k if s2k > s02 else 0.0
        w = gk * ell[k]
        j0 += dx[k] * w
        j1 += dy[k] * w
    return j0, j1


@cached_njit(error_model="numpy")
def _exponent_newton(S: np.ndarray, n: int, c: float, s02: float):
    """Gauss-Newton's and Newton's 2x2 matrices (3 entries each) and the gradient (2) of the
    cost with the exponent profiled out, at the iterate whose ``S`` :func:`sse_exponent_one`
    set; ``c`` the nominal coefficient.

    At the fitted ``c' = c + u`` the residuals are ``r_k = r0_k + u l_k`` (``S[0]``); their
    position derivatives are :func:`_newton_sums`' at ``c'``. While ``c'`` is inside its
    interval it moves with the position, and the profiled matrices are the Schur complements of
    ``c'`` in the 3x3 ones: ``H - j j^T / S_ll`` with Gauss-Newton's coupling ``j = sum_k l_k
    dr_k/dx`` (:func:`_exponent_coupling`), and for Newton's ``j + sum_k r_k d^2 r_k / dx dc'
    = j + grad / c'`` (``d^2 r_k / dx dc' = dl_k/dx = (dr_k/dx) / c'``; the model is linear in
    ``c'``, ``d^2 r_k / dc'^2 = 0``). At a bound of the interval the exponent stays there, and
    the matrices are those of the model at that exponent.
    """
    u, s_ll, inside = _exponent_fit(S[5], S[4], n, c)
    ce = c + u
    h00, h01, h11, g0, g1, sg, q00, q01, q11 = _newton_sums(S, n, ce, s02)
    n00 = h00 + sg - 2.0 * q00
    n01 = h01 - 2.0 * q01
    n11 = h11 + sg - 2.0 * q11
    if inside:
        j0, j1 = _exponent_coupling(S, n, ce, s02)
        h00 -= j0 * j0 / s_ll
        h01 -= j0 * j1 / s_ll
        h11 -= j1 * j1 / s_ll
        k0 = j0 + g0 / ce
        k1 = j1 + g1 / ce
        n00 -= k0 * k0 / s_ll
        n01 -= k0 * k1 / s_ll
        n11 -= k1 * k1 / s_ll
    return h00, h01, h11, n00, n01, n11, g0, g1


@cached_njit(error_model="numpy")
def _cost(
    x: float,
    y: float,
    pos: np.ndarray,
    a: np.ndarray,
    n: int,
    c: float,
    s02: float,
    dz2: float,
    profiled: int,
    S: np.ndarray,
    T: np.ndarray,
    W: np.ndarray,
) -> float:
    """:func:`sse_profiled_one`, :func:`sse_exponent_one` or :func:`sse_one` by ``profiled``
    (:data:`PROFILE_POWER`, :data:`PROFILE_EXPONENT`, else; one branch per call)."""
    if profiled == PROFILE_POWER:
        return sse_profiled_one(x, y, pos, a, n, c, s02, dz2, S, T, W)
    if profiled == PROFILE_EXPONENT:
        return sse_exponent_one(x, y, pos, a, n, c, s02, dz2, S, T, W)
    return sse_one(x, y, pos, a, n, c, s02, dz2, S, T, W)


@cached_njit(error_model="numpy")
def refine_one(
    x: float,
    y: float,
    cost: float,
    pos: np.ndarray,
    a: np.ndarray,
    n: int,
    c: float,
    s02: float,
    dz2: float,
    profiled: int,
    iterations: int,
    region: np.ndarray,
    tol_m: float,
    S: np.ndarray,
) -> tuple[float, float]:
    """Levenberg-Marquardt from ``(x, y)``, whose cost and ``S`` (:func:`_cost`) are set.

    Newton's matrix (Gauss-Newton plus ``sum_k r_k Hess(r_k)``) where it is positive
    definite, else Gauss-Newton's; scale-aware damping ``mu tr(H)``; a step is kept only
    where it lowers the cost (then ``mu *= 0.3``, else ``mu *= 10``); the iterate stays in
    ``region`` = (x_min, x_max, y_min, y_max); a step shorter than ``tol_m`` ends the loop
    (and is taken without another evaluation).

    With ``profiled`` the parameters are ``(x, y, P0)`` and ``P0`` sits at its closed-form
    optimum at every iterate (its gradient is 0 there), so the three-parameter Newton step's
    position part is the 2x2 step with the Schur complement ``H - j j^T / n`` of the 3x3
    matrix (``j = sum_k dr_k/dx``, ``n = d^2 cost / dP0^2 / 2``); ``sum_k r_k Hess(r_k)`` has
    no power terms (the model is linear in ``P0``). Only the position block is damped.
    With ``profiled == PROFILE_EXPONENT`` the parameters are ``(x, y, beta)``, ``beta`` at its
    clamped closed-form optimum at every iterate (:func:`_exponent_newton`); ``S`` then has the
    six rows of :func:`sse_exponent_one`.
    """
    mu = 1e-6
    tol2 = tol_m * tol_m
    Sn = np.empty_like(S)
    T = np.empty((2, n))
    W = np.empty((2, n), dtype=np.int64)
    for _ in range(iterations):
        if profiled == PROFILE_EXPONENT:  # eliminate beta: Schur complements of the 3x3
            h00, h01, h11, n00, n01, n11, g0, g1 = _exponent_newton(S, n, c, s02)
        else:
            # J^T J, J^T r, sum_k r_k g_k, sum_k q_k d_k d_k^T
            h00, h01, h11, g0, g1, sg, q00, q01, q11 = _newton_sums(S, n, c, s02)
            if profiled == PROFILE_POWER:  # eliminate P0: the Schur complement of the 3x3
                j0, j1 = _jacobian_sums(S, n, c, s02)
                h00 -= j0 * j0 / n
                h01 -= j0 * j1 / n
                h11 -= j1 * j1 / n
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
        cn = _cost(xn, yn, pos, a, n, c, s02, dz2, profiled, Sn, T, W)
        if cn < cost:
            x, y, cost = xn, yn, cn
            S, Sn = Sn, S
            mu *= 0.3
        else:
            mu *= 10.0
    return x, y


@cached_njit(error_model="numpy")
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
    dz2: float,
    profiled: int,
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
    ``pos`` (>= n, 2) and ``rss`` (>= n,) hold the episode's measurements so far. With
    ``profiled`` (unknown power) ``sse`` is the profiled grid of :func:`grid_add_profiled_one`
    and every cost is at the ML power; with ``profiled == PROFILE_EXPONENT`` the grid of
    :func:`grid_add_exponent_one` and every cost at the ML path-loss exponent.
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
    pr = profiled
    if use_prev:
        cost = _cost(prev[0], prev[1], pos, a, n, c, s02, dz2, pr, S, T, W)
        if cost <= best:
            px, py = refine_one(prev[0], prev[1], cost, pos, a, n, c, s02, dz2, pr,
                                iterations, region, tol, S)  # fmt: skip
            sx = grid_x[1] - grid_x[0] if nx > 1 else 0.0
            sy = grid_y[1] - grid_y[0] if ny > 1 else 0.0
            far = 2.0 * max(sx, sy)
            dx, dy = x - prev[0], y - prev[1]
            if far > 0.0 and dx * dx + dy * dy > far * far:
                cost_p = _cost(px, py, pos, a, n, c, s02, dz2, pr, S, T, W)
                cost = _cost(x, y, pos, a, n, c, s02, dz2, pr, S, T, W)
                qx, qy = refine_one(x, y, cost, pos, a, n, c, s02, dz2, pr, iterations,
                                    region, tol, S)  # fmt: skip
                if _cost(qx, qy, pos, a, n, c, s02, dz2, pr, S, T, W) < cost_p:
                    px, py = qx, qy
            out[0], out[1] = px, py
            return
    cost = _cost(x, y, pos, a, n, c, s02, dz2, pr, S, T, W)
    out[0], out[1] = refine_one(x, y, cost, pos, a, n, c, s02, dz2, pr, iterations, region,
                                tol, S)  # fmt: skip


@cached_njit(error_model="numpy")
def _episode_arrays(
    rss: np.ndarray, n: int, p0: float, c: float, s02: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The offsets ``a_k = P_k - P0 - c ln s0^2`` of the first ``n`` measurements, and the
    scratch arrays ``S`` (6, n), ``T`` (2, n), ``W`` (2, n) of :func:`sse_one` (the last two
    rows of ``S`` for :func:`sse_exponent_one`)."""
    la = p0 + c * math.log(s02)
    a = np.empty(n)
    for k in range(n):
        a[k] = rss[k] - la
    S = np.empty((6, n))
    T = np.empty((2, n))
    W = np.empty((2, n), dtype=np.int64)
    return a, S, T, W


@cached_njit(error_model="numpy")
def crlb_one(
    x: np.ndarray,
    pos: np.ndarray,
    n: int,
    b: float,
    s0: float,
    dz2: float,
    profiled: int,
    prior_std: float,
    C: np.ndarray,
    J: np.ndarray,
) -> None:
    """Cramer-Rao covariance ``C`` and information ``J`` (2, 2) at ``x`` (2,), in place.

    ``J = b sum_k d_k d_k^T / (s_k^2 max(s_k, s0)^2) + I / prior_std^2`` with ``d_k = x - p_k``
    (horizontal; ``s_k^2 = |d_k|^2 + dz2``; a measurement closer than 1e-50 m to ``x`` has no
    direction and adds nothing), and ``C = J^-1`` in closed form. With ``profiled`` (unknown
    power) ``J`` is the Schur complement ``b (sum_k v_k v_k^T - (sum_k v_k)(sum_k v_k)^T / n)``,
    ``v_k = d_k / (s_k max(s_k, s0))``, of the 3x3 Fisher information of ``(x, y, P0)``: ``C``
    is the position block of its inverse (with the prior on the position). With ``profiled ==
    PROFILE_EXPONENT`` (unknown path-loss exponent) ``J`` is the Schur complement of ``beta``
    in the 3x3 information of ``(x, y, beta)`` (:func:`_fisher_sums_exponent`); ``b`` must then
    be the coefficient at the fitted exponent (:func:`exponent_one`; the bound is evaluated
    there).
    """
    if profiled == PROFILE_POWER:
        j00, j01, j11 = _fisher_sums_profiled(x[0], x[1], pos, n, b, s0 * s0, dz2)
    elif profiled == PROFILE_EXPONENT:
        j00, j01, j11 = _fisher_sums_exponent(x[0], x[1], pos, n, b, s0 * s0, dz2)
    else:
        j00, j01, j11 = _fisher_sums(x[0], x[1], pos, n, b, s0 * s0, dz2)
    pr = 1.0 / (prior_std * prior_std)
    j00 += pr
    j11 += pr
    J[0, 0], J[0, 1], J[1, 0], J[1, 1] = j00, j01, j01, j11
    det = j00 * j11 - j01 * j01
    C[0, 0] = j11 / det
    C[1, 1] = j00 / det
    C[0, 1] = C[1, 0] = -j01 / det


@cached_njit(error_model="numpy", fastmath={"reassoc"})
def _fisher_sums(x: float, y: float, pos: np.ndarray, n: int, b: float, s02: float, dz2: float):
    """``b sum_k d_k d_k^T / (s_k^2 max(s_k, s0)^2)`` (3 entries) at ``(x, y)``, branch-free."""
    j00 = j01 = j11 = 0.0
    for k in range(n):
        ddx = x - pos[k, 0]
        ddy = y - pos[k, 1]
        s2 = ddx * ddx + ddy * ddy + dz2
        w = b / ((s2 if s2 > s02 else s02) * s2) if s2 > 1e-100 else 0.0
        j00 += w * ddx * ddx
        j01 += w * ddx * ddy
        j11 += w * ddy * ddy
    return j00, j01, j11


@cached_njit(error_model="numpy", fastmath={"reassoc"})
def _fisher_sums_profiled(
    x: float, y: float, pos: np.ndarray, n: int, b: float, s02: float, dz2: float
):
    """The Schur complement of the power in the 3x3 information (3 entries), branch-free.

    Per measurement ``g_k = sqrt(w_k) d_k`` with ``w_k`` as :func:`_fisher_sums` (so
    ``sum_k g_k g_k^T`` is its ``J``); the coupling to the power is ``-sum_k g_k`` (up to
    the factor ``1 / sigma`` that cancels), and the power's own information is ``n``.
    """
    j00 = j01 = j11 = 0.0
    m0 = m1 = 0.0
    for k in range(n):
        ddx = x - pos[k, 0]
        ddy = y - pos[k, 1]
        s2 = ddx * ddx + ddy * ddy + dz2
        w = b / ((s2 if s2 > s02 else s02) * s2) if s2 > 1e-100 else 0.0
        j00 += w * ddx * ddx
        j01 += w * ddx * ddy
        j11 += w * ddy * ddy
        sw = math.sqrt(w)
        m0 += sw * ddx
        m1 += sw * ddy
    if n > 0:
        j00 -= m0 * m0 / n
        j01 -= m0 * m1 / n
        j11 -= m1 * m1 / n
    return j00, j01, j11


@cached_njit(error_model="numpy", fastmath={"reassoc"})
def _fisher_sums_exponent(
    x: float, y: float, pos: np.ndarray, n: int, b: float, s02: float, dz2: float
):
    """The Schur complement of the exponent in the 3x3 information (3 entries), branch-free.

    With ``g_k = sqrt(w_k) d_k`` as :func:`_fisher_sums_profiled` (``w_k`` with the ``b`` of the
    exponent it is evaluated at), the mean RSS's derivative in ``beta`` is ``-L_k``, ``L_k = 10
    log10(max(s_k, s0) / s0)``, proportional to ``l_k = ln(max(s_k^2, s0^2) / s0^2)``: the
    coupling is ``sum_k g_k l_k`` and the exponent's own information ``sum_k l_k^2`` up to
    factors that cancel in ``J - m m^T / S_ll``. With ``S_ll = 0`` (every measurement inside the
    clamp) the exponent does not enter the model and ``J`` is the known-exponent one.
    """
    j00 = j01 = j11 = 0.0
    m0 = m1 = 0.0
    s_ll = 0.0
    ls0 = math.log(s02)
    for k in range(n):
        ddx = x - pos[k, 0]
        ddy = y - pos[k, 1]
        s2 = ddx * ddx + ddy * ddy + dz2
        w = b / ((s2 if s2 > s02 else s02) * s2) if s2 > 1e-100 else 0.0
        j00 += w * ddx * ddx
        j01 += w * ddx * ddy
        j11 += w * ddy * ddy
        ell = math.log(s2) - ls0 if s2 > s02 else 0.0
        sw = math.sqrt(w) * ell
        m0 += sw * ddx
        m1 += sw * ddy
        s_ll += ell * ell
    if s_ll > 0.0:
        j00 -= m0 * m0 / s_ll
        j01 -= m0 * m1 / s_ll
        j11 -= m1 * m1 / s_ll
    return j00, j01, j11


@cached_njit(error_model="numpy")
def exponent_one(
    x: float,
    y: float,
    pos: np.ndarray,
    rss: np.ndarray,
    n: int,
    p0: float,
    c: float,
    s0: float,
    dz2: float,
) -> float:
    """The ML path-loss coefficient ``c' = 5 beta / ln 10`` at ``(x, y)`` (clamped to
    ``[C_MIN, C_MAX]``; the nominal ``c``, clamped, where no measurement lies outside the
    clamp ``s0``), from the first ``n`` measurements ``pos`` (>= n, 2), ``rss`` (>= n,)."""
    s02 = s0 * s0
    a, S, T, W = _episode_arrays(rss, n, p0, c, s02)
    _ranges(x, y, pos, n, s02, dz2, S, T, W)
    _exponent_terms(T[1], S[3], a, n, c, s02, math.log(s02), S[5], S[4])
    return c + _exponent_fit(S[5], S[4], n, c)[0]


# ---------------------------------------------------------------- batches (one episode a row)


@cached_njit(parallel=True, error_model="numpy")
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
    dz2: float,
) -> None:
    """:func:`grid_add_one` for episodes ``rows`` (b,) of ``sse`` (B, ny, nx); pos (b, I, 2)."""
    for j in prange(rows.shape[0]):
        grid_add_one(sse[rows[j]], grid_x, grid_y, pos[j], rss[j], p0, c, s0, dz2)


@cached_njit(parallel=True, error_model="numpy")
def grid_add_profiled_batch(
    sse: np.ndarray,
    moments: np.ndarray,
    count: np.ndarray,
    rows: np.ndarray,
    grid_x: np.ndarray,
    grid_y: np.ndarray,
    pos: np.ndarray,
    rss: np.ndarray,
    p0: float,
    c: float,
    s0: float,
    dz2: float,
) -> None:
    """:func:`grid_add_profiled_one` for episodes ``rows`` (b,); ``moments`` (B, 2, ny, nx),
    ``count`` (B,) the measurements of each episode with these included; pos (b, I, 2)."""
    for j in prange(rows.shape[0]):
        e = rows[j]
        grid_add_profiled_one(sse[e], moments[e], count[e], grid_x, grid_y, pos[j], rss[j], p0,
                              c, s0, dz2)  # fmt: skip


@cached_njit(parallel=True, error_model="numpy")
def grid_add_exponent_batch(
    sse: np.ndarray,
    moments: np.ndarray,
    rows: np.ndarray,
    grid_x: np.ndarray,
    grid_y: np.ndarray,
    pos: np.ndarray,
    rss: np.ndarray,
    p0: float,
    c: float,
    s0: float,
    dz2: float,
) -> None:
    """:func:`grid_add_exponent_one` for episodes ``rows`` (b,); ``moments`` (B, 3, ny, nx);
    pos (b, I, 2)."""
    for j in prange(rows.shape[0]):
        e = rows[j]
        grid_add_exponent_one(sse[e], moments[e], grid_x, grid_y, pos[j], rss[j], p0, c, s0,
                              dz2)  # fmt: skip


@cached_njit(parallel=True, error_model="numpy")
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
    dz2: float,
    profiled: int,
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
            dz2,
            profiled,
            out[j],
        )


@cached_njit(parallel=True, error_model="numpy")
def refine_batch(
    x0: np.ndarray,
    pos: np.ndarray,
    rss: np.ndarray,
    n: np.ndarray,
    p0: float,
    c: float,
    s0: float,
    dz2: float,
    profiled: int,
    iterations: int,
    region: np.ndarray,
    tol_m: float,
    out: np.ndarray,
) -> None:
    """:func:`refine_one` from the starts ``x0`` (b, 2); pos (b, N, 2), rss (b, N), n (b,)."""
    s02 = s0 * s0
    for j in prange(x0.shape[0]):
        m = n[j]
        a, S, T, W = _episode_arrays(rss[j], m, p0, c, s02)
        cost = _cost(x0[j, 0], x0[j, 1], pos[j], a, m, c, s02, dz2, profiled, S, T, W)
        out[j, 0], out[j, 1] = refine_one(x0[j, 0], x0[j, 1], cost, pos[j], a, m, c, s02, dz2,
                                          profiled, iterations, region, tol_m, S)  # fmt: skip


@cached_njit(parallel=True, error_model="numpy")
def sse_batch(
    x: np.ndarray,
    pos: np.ndarray,
    rss: np.ndarray,
    n: np.ndarray,
    p0: float,
    c: float,
    s0: float,
    dz2: float,
    profiled: int,
) -> np.ndarray:
    """Sum of squared residuals at ``x`` (b, 2) (at the ML power or exponent by ``profiled``);
    pos (b, N, 2), rss (b, N), n (b,)."""
    s02 = s0 * s0
    out = np.empty(x.shape[0])
    for j in prange(x.shape[0]):
        m = n[j]
        a, S, T, W = _episode_arrays(rss[j], m, p0, c, s02)
        out[j] = _cost(x[j, 0], x[j, 1], pos[j], a, m, c, s02, dz2, profiled, S, T, W)
    return out


@cached_njit(parallel=True, error_model="numpy")
def power_batch(
    x: np.ndarray,
    pos: np.ndarray,
    rss: np.ndarray,
    n: np.ndarray,
    p0: float,
    c: float,
    s0: float,
    dz2: float,
) -> np.ndarray:
    """The ML transmit power [dBm] at the positions ``x`` (b, 2): ``P0 + r_bar``; pos
    (b, N, 2), rss (b, N), n (b,)."""
    s02 = s0 * s0
    out = np.empty(x.shape[0])
    for j in prange(x.shape[0]):
        m = n[j]
        a, S, T, W = _episode_arrays(rss[j], m, p0, c, s02)
        _ranges(x[j, 0], x[j, 1], pos[j], m, s02, dz2, S, T, W)
        out[j] = p0 + _power_offset(T[1], a, m, c)
    return out


@cached_njit(parallel=True, error_model="numpy")
def exponent_batch(
    x: np.ndarray,
    pos: np.ndarray,
    rss: np.ndarray,
    n: np.ndarray,
    p0: float,
    c: float,
    s0: float,
    dz2: float,
) -> np.ndarray:
    """:func:`exponent_one` at the positions ``x`` (b, 2): the ML coefficient ``c'`` (b,); pos
    (b, N, 2), rss (b, N), n (b,)."""
    out = np.empty(x.shape[0])
    for j in prange(x.shape[0]):
        out[j] = exponent_one(x[j, 0], x[j, 1], pos[j], rss[j], n[j], p0, c, s0, dz2)
    return out


@cached_njit(parallel=True, error_model="numpy")
def crlb_batch(
    x: np.ndarray,
    pos: np.ndarray,
    n: np.ndarray,
    b: float,
    s0: float,
    dz2: float,
    profiled: int,
    prior_std: float,
    C: np.ndarray,
    J: np.ndarray,
) -> None:
    """:func:`crlb_one` at ``x`` (b, 2) into ``C``, ``J`` (b, 2, 2); pos (b, N, 2), n (b,)."""
    for j in prange(x.shape[0]):
        crlb_one(x[j], pos[j], n[j], b, s0, dz2, profiled, prior_std, C[j], J[j])


@cached_njit(parallel=True, error_model="numpy")
def crlb_exponent_batch(
    x: np.ndarray,
    pos: np.ndarray,
    n: np.ndarray,
    b: np.ndarray,
    s0: float,
    dz2: float,
    prior_std: float,
    C: np.ndarray,
    J: np.ndarray,
) -> None:
    """:func:`crlb_one` with the exponent unknown at ``x`` (b, 2), each episode with its own
    coefficient ``b`` (b,) (at its fitted exponent), into ``C``, ``J`` (b, 2, 2)."""
    for j in prange(x.shape[0]):
        crlb_one(x[j], pos[j], n[j], b[j], s0, dz2, PROFILE_EXPONENT, prior_std, C[j], J[j])
