"""Exact ``sigma_k`` of 2-D frameworks and the rigidity planners' candidate scoring (numba).

One exact method for the env's reward and the planners. ``sigma_k`` is the smallest
non-trivial singular value of the rigidity matrix ``R`` (``k = 2 |V| - 3``), and
``sigma_k^2 = lambda_4(R^T R)``.

Method
------
*Complete edges, raw rows, at least* ``_FAST_MIN_VERTICES`` *vertices* (the reward's pruned
framework, every planner candidate): on the complement of the trivial motions (translations,
rotation) the Gram matrix is ``A = blockdiag(D_i) + U K U^T`` with ``2 x 2`` blocks
``D_i = |V| p_i p_i^T + T`` (centred points, scatter ``T``) and a positive rank-3 term, and
``lambda_4`` is its smallest eigenvalue. Laguerre's iteration on the (real-rooted)
characteristic polynomial of that constrained problem, started at the smallest block
eigenvalue (a lower bound), climbs monotonically and cubically to ``lambda_4``; every
evaluation is a secular elimination onto a ``6 x 6`` and an ``nj x nj`` (``nj = 3``, else 6)
positive definite matrix, ``O(|V|)``, whose inertia (Sylvester) certifies that the iterate is
still below ``lambda_4``, so the iteration cannot settle on another eigenvalue
(:func:`_laguerre_eval`). The right singular vector ``v_k`` comes from the same elimination
at the root (the null vector of ``Phi``), checked by its residual in ``O(|V|)``.

*Everything else* (fewer vertices, unit rows, any edge list, frameworks the certificate
rejects: a coincident pair can put ``lambda_4`` exactly on a block eigenvalue): a dense
``eigh`` of ``R^T R`` with the trivial motions deflated; for complete raw rows polished by one
step of inverse iteration with the Rayleigh quotient in edge form, which keeps the rows'
relative accuracy. Collinear frameworks give exactly 0.

Every kernel computes one framework serially (``fastmath`` off but for ``reassoc`` on the
secular sums, see :mod:`rigid_env.core.kernels`; ``error_model="numpy"``: a division by zero gives
inf/NaN, which the certificate rejects, instead of raising), so a framework's result is
bit-identical alone, in any batch and for any number of threads; batch kernels spread
frameworks over threads with ``numba.prange``.

References
----------
.. [1] H. Lee and J. Seo, arXiv 2502.11278 (the objective, the smooth update).
.. [2] E. N. Laguerre; see B. Parlett, "Laguerre's method applied to the matrix eigenvalue
   problem", Math. Comp. 18, 1964 (global, monotone convergence for real roots).
.. [3] E. V. Haynsworth, "Determination of the inertia of a partitioned Hermitian matrix",
   Linear Algebra Appl. 1, 1968.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from rigid_env.core.kernels._cache import cached_njit

__all__ = [
    "PRUNE_NONE",
    "PRUNE_RECENT",
    "PRUNE_RSS",
    "decide_sequential",
    "decide_sequential_running",
    "fast_sigma_triplet",
    "left_rows_incident",
    "queue_push",
    "score_candidates",
    "sigma_k_batch_kernel",
    "sigma_k_dense",
    "sigma_k_one",
    "sigma_k_sizes",
    "sigma_triplet",
]

# Complete raw-row frameworks with at least this many vertices take the Laguerre route; below,
# the 6 x 6 secular matrix N, built from only 2 |V| - 6 poles, is too poorly conditioned for
# full accuracy (and the dense eigh is cheap).
_FAST_MIN_VERTICES = 11
# Minor/major principal scatter at or below this: not iterated (the dense route and its
# flatness test decide); above, the Laguerre route stays accurate (1e-10 relative at 1e-12).
_LAGUERRE_FLAT_RTOL = 1e-13
_LAGUERRE_MAXITER = 16
# A centred point set whose scatter has a relative eigenvalue below this spans one dimension:
# its framework is flexible for every edge set, sigma_k = 0.
_FLAT_RTOL = 1e-14
_EPS = 2.220446049250313e-16
# Residual of the structured eigenvector, relative to the largest block eigenvalue (>= ||A||/3)
_VEC_RTOL = 1e-8

# Constants of the bordered secular system (see _laguerre_eval): Gamma in the affine basis
# b_r . x = sum_i a_i[alpha] x_i[c], r = 2 alpha + c, a_i = (1, x_i, y_i).
_PAIR3 = np.array([[0, 1, 2], [1, 3, 4], [2, 4, 5]], dtype=np.int64)
_PAIR2 = np.array([[0, 1], [1, 2]], dtype=np.int64)


def _gamma() -> np.ndarray:
    # On the complement of the trivial motions (S = 0, W_12 = W_21) the coupling reduces to
    # the positive form (W_11 + W_22)^2 + W_11^2 + W_22^2 + 2 W_12^2 (matrix K). With
    # [U | E] = A T (U: W_11, W_22, W_12; E: translations and the rotation W_12 - W_21),
    # Gamma = T^-T blockdiag(-K^-1, 0) T^-1.
    K = np.array([[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 2.0]])
    T = np.zeros((6, 6))
    for j, entries in enumerate(
        ([(2, 1.0)], [(5, 1.0)], [(3, 1.0)], [(0, 1.0)], [(1, 1.0)], [(3, 1.0), (4, -1.0)])
    ):
        for i, val in entries:
            T[i, j] = val
    core = np.zeros((6, 6))
    core[:3, :3] = -np.linalg.inv(K)
    Ti = np.linalg.inv(T)
    g = Ti.T @ core @ Ti
    return np.ascontiguousarray(0.5 * (g + g.T))


_GAMMA = _gamma()


# ---------------------------------------------------------------------------------------------
# Small dense helpers
# ---------------------------------------------------------------------------------------------


@cached_njit(error_model="numpy")
def _moments(p: np.ndarray) -> tuple[float, float, float, float, float]:
    """Centroid and centred second moments of ``(V, 2)`` points: ``mx, my, sxx, syy, sxy``."""
    v = p.shape[0]
    mx = 0.0
    my = 0.0
    for i in range(v):
        mx += p[i, 0]
        my += p[i, 1]
    mx /= v
    my /= v
    sxx = 0.0
    syy = 0.0
    sxy = 0.0
    for i in range(v):
        dx = p[i, 0] - mx
        dy = p[i, 1] - my
        sxx += dx * dx
        syy += dy * dy
        sxy += dx * dy
    return mx, my, sxx, syy, sxy


@cached_njit(error_model="numpy")
def _is_flat(p: np.ndarray) -> bool:
    """Whether ``(V, 2)`` points span at most one dimension (to relative rounding)."""
    _, _, sxx, syy, sxy = _moments(p)
    half = 0.5 * (sxx - syy)
    h = math.hypot(half, sxy)
    hi = 0.5 * (sxx + syy) + h
    if not hi > 0.0:
        return True
    lo = (sxx * syy - sxy * sxy) / hi
    return lo <= _FLAT_RTOL * hi


# ---------------------------------------------------------------------------------------------
# Dense route: any edge list, raw or unit rows
# ---------------------------------------------------------------------------------------------


@cached_njit(error_model="numpy")
def _gram(p: np.ndarray, edges: np.ndarray, complete: bool, unit_rows: bool) -> np.ndarray:
    """``R^T R`` assembled edge by edge, ``(2V, 2V)``; ``complete`` ignores ``edges``."""
    v = p.shape[0]
    n = 2 * v
    G = np.zeros((n, n))
    m = v * (v - 1) // 2 if complete else edges.shape[0]
    a = 0
    b = 1
    for e in range(m):
        if complete:
            i, j = a, b
            b += 1
            if b == v:
                a += 1
                b = a + 1
        else:
            i, j = edges[e, 0], edges[e, 1]
        rx = p[i, 0] - p[j, 0]
        ry = p[i, 1] - p[j, 1]
        if unit_rows:
            s = math.sqrt(rx * rx + ry * ry)
            if s > 0.0:
                rx /= s
                ry /= s
        xx, xy, yy = rx * rx, rx * ry, ry * ry
        for u, w, sg in ((i, j, -1.0), (j, i, -1.0), (i, i, 1.0), (j, j, 1.0)):
            G[2 * u, 2 * w] += sg * xx
            G[2 * u, 2 * w + 1] += sg * xy
            G[2 * u + 1, 2 * w] += sg * xy
            G[2 * u + 1, 2 * w + 1] += sg * yy
    return G


@cached_njit(error_model="numpy")
def _deflated(c: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, int]:
    """``G + tr(G) Z Z^T`` for the orthonormal trivial motions ``Z`` of centred ``c``.

    Moves the trivial zeros above the spectrum (``tr G >= lambda_max``). Returns the matrix and
    the number of independent trivial motions (2 when every point coincides, else 3).
    """
    v = c.shape[0]
    n = 2 * v
    mu = 0.0
    for i in range(n):
        mu += G[i, i]
    H = G.copy()
    inv_v = 1.0 / v
    for i in range(v):
        for j in range(v):
            # translations: (1/V) (I_2 per vertex pair)
            H[2 * i, 2 * j] += mu * inv_v
            H[2 * i + 1, 2 * j + 1] += mu * inv_v
    rr = 0.0
    for i in range(v):
        rr += c[i, 0] * c[i, 0] + c[i, 1] * c[i, 1]
    rz = 2
    if rr > 0.0:
        rz = 3
        zs = np.empty(n)
        s = 1.0 / math.sqrt(rr)
        for i in range(v):
            zs[2 * i] = -c[i, 1] * s
            zs[2 * i + 1] = c[i, 0] * s
        for i in range(n):
            for j in range(n):
                H[i, j] += mu * zs[i] * zs[j]
    return H, rz


@cached_njit(error_model="numpy")
def _centred(p: np.ndarray) -> np.ndarray:
    v = p.shape[0]
    c = np.empty((v, 2))
    mx = 0.0
    my = 0.0
    for i in range(v):
        mx += p[i, 0]
        my += p[i, 1]
    mx /= v
    my /= v
    for i in range(v):
        c[i, 0] = p[i, 0] - mx
        c[i, 1] = p[i, 1] - my
    return c


@cached_njit(error_model="numpy")
def _dense_index(v: int, rz: int) -> int:
    """Ascending index of ``sigma_k^2`` in the deflated spectrum (``n - k - rz``)."""
    n = 2 * v
    k = 2 * v - 3 if v > 2 else v * (v - 1) // 2
    idx = n - k - rz
    return min(max(idx, 0), n - 1)


@cached_njit(error_model="numpy")
def _rayleigh_complete(p: np.ndarray, z: np.ndarray) -> float:
    """``||R z||^2 / ||z||^2`` of the complete raw-row framework in edge form (accurate)."""
    v = p.shape[0]
    num = 0.0
    den = 0.0
    for i in range(v):
        den += z[2 * i] * z[2 * i] + z[2 * i + 1] * z[2 * i + 1]
        for j in range(i + 1, v):
            t = (p[i, 0] - p[j, 0]) * (z[2 * i] - z[2 * j]) + (p[i, 1] - p[j, 1]) * (
                z[2 * i + 1] - z[2 * j + 1]
            )
            num += t * t
    return num / den


@cached_njit(error_model="numpy")
def sigma_k_dense(p: np.ndarray, edges: np.ndarray, complete: bool, unit_rows: bool) -> float:
    """``sigma_k`` of one framework by the dense route (deflated ``eigvalsh`` of ``R^T R``).

    Parameters
    ----------
    p : ndarray of shape (V, 2)
    edges : ndarray of shape (m, 2), int64
        Ignored when ``complete``.
    complete : bool
        Every pair is an edge.
    unit_rows : bool

    Returns
    -------
    sigma_k : float
        For complete raw rows polished by one inverse-iteration step (Rayleigh quotient in edge
        form) where the dense eigenvalue is within ``1e-10``; exactly 0 for collinear points.
    """
    v = p.shape[0]
    if v < 2:
        return 0.0
    if v > 2 and _is_flat(p):
        return 0.0
    c = _centred(p)
    G = _gram(c, edges, complete, unit_rows)
    H, rz = _deflated(c, G)
    lam = np.linalg.eigvalsh(H)
    idx = _dense_index(v, rz)
    lk = lam[idx]
    if complete and not unit_rows and v > 2 and lk > 0.0:
        n = 2 * v
        # the deflated spectrum's top holds the trivial motions at ~tr G: lambda_max of G is
        # the largest below them
        lmax = lam[n - 1 - rz]
        # eigvalsh of R^T R is off by ~ n eps lambda_max (relative eps lambda_max / lambda_k:
        # 1e-7 for near-collinear frameworks). Two steps of Rayleigh quotient iteration from a
        # fixed generic vector, the quotient in edge form (the rows' relative accuracy), recover
        # lambda_k to rounding; a quotient further than that error bound is not trusted.
        bound = 1e3 * n * _EPS * lmax + 1e-8 * lk
        b = np.empty(n)
        for i in range(n):
            b[i] = math.sin(1.0 + 0.7 * i)
        shift = lk
        for _ in range(2):
            A = H.copy()
            for i in range(n):
                A[i, i] -= shift
            try:
                z = np.linalg.solve(A, b)
            except Exception:  # an exactly singular shift: keep what we have
                break
            fin = True
            for i in range(n):
                if not np.isfinite(z[i]):
                    fin = False
            if not fin:
                break
            rho = _rayleigh_complete(c, z)
            if not abs(rho - lk) <= bound:
                break
            shift = rho
            nz = math.sqrt(np.sum(z * z))
            b = z / nz
        lk = shift
    return math.sqrt(max(lk, 0.0))


@cached_njit(error_model="numpy")
def _dense_triplet(
    p: np.ndarray, edges: np.ndarray, complete: bool, unit_rows: bool
) -> tuple[float, np.ndarray]:
    """``(sigma_k, v_k)`` by a dense deflated ``eigh``; ``v_k`` unit norm (zeros if flat)."""
    v = p.shape[0]
    n = 2 * v
    if v < 2 or (v > 2 and _is_flat(p)):
        return 0.0, np.zeros(n)
    c = _centred(p)
    G = _gram(c, edges, complete, unit_rows)
    H, rz = _deflated(c, G)
    lam, Q = np.linalg.eigh(H)
    idx = _dense_index(v, rz)
    return math.sqrt(max(lam[idx], 0.0)), Q[:, idx].copy()


# ---------------------------------------------------------------------------------------------
# Laguerre route: complete edges, raw rows
# ---------------------------------------------------------------------------------------------


@cached_njit(error_model="numpy")
def _laguerre_setup(p: np.ndarray, nj: int):
    """Scaled, centred points in principal axes and the poles of the blocks ``D_i``.

    The blocks ``D_i = |V| p_i p_i^T + T`` (``T`` the scatter, diagonal up to rounding) in
    closed form: ``d_hi = tr / 2 + hypot(...)`` and ``d_lo = det D_i / d_hi`` with
    ``det D_i = det T + |V| p_i^T adj(T) p_i``, a sum of positive terms, so that both poles keep
    full relative accuracy however elongated the framework.

    Returns
    -------
    scale, flatness : float
        RMS distance from the centroid; minor over major principal scatter.
    poles : ndarray (2V,)
        Low poles of every vertex, then the high ones; those in ``J`` set to inf.
    qq : ndarray (3, 2V)
        ``(qx^2, qx qy, qy^2)`` of each pole's eigenvector ``q`` (one row a product: the
        secular sums run along contiguous rows).
    aff : ndarray (6, V)
        ``(1, x, y, x^2, x y, y^2)`` of every vertex, one row each.
    poles_j : ndarray (nj,)
        The ``nj`` smallest poles, ``J``.
    vecs_j : ndarray (nj, 6)
        Their affine weight vectors ``a_i (x) q``.
    pole_next : float
        The smallest pole outside ``J``.
    xy : ndarray (V, 2)
        The scaled principal coordinates.
    rot : ndarray (2,)
        ``(cos, sin)`` of the principal-axis angle.
    """
    v = p.shape[0]
    mx, my, sxx, syy, sxy = _moments(p)
    scale = math.sqrt((sxx + syy) / v)
    inv = 1.0 / scale if scale > 0.0 else 1.0
    inv2 = inv * inv
    th = 0.5 * math.atan2(2.0 * sxy * inv2, (sxx - syy) * inv2)
    c0 = math.cos(th)
    s0 = math.sin(th)
    cs = c0 * inv
    sn = s0 * inv
    xy = np.empty((v, 2))
    ax = 0.0
    ay = 0.0
    for i in range(v):
        q0 = p[i, 0] - mx
        q1 = p[i, 1] - my
        xy[i, 0] = cs * q0 + sn * q1
        xy[i, 1] = cs * q1 - sn * q0
        ax += xy[i, 0]
        ay += xy[i, 1]
    ax /= v
    ay /= v
    t00 = 0.0
    t11 = 0.0
    t01 = 0.0
    for i in range(v):
        xy[i, 0] -= ax  # re-centred after the rotation: the minor sums vanish to own rounding
        xy[i, 1] -= ay
        t00 += xy[i, 0] * xy[i, 0]
        t11 += xy[i, 1] * xy[i, 1]
        t01 += xy[i, 0] * xy[i, 1]
    flatness = t11 / t00 if t00 > 0.0 else 0.0
    poles = np.empty(2 * v)
    qq = np.empty((3, 2 * v))
    aff = np.empty((6, v))
    dett = t00 * t11 - t01 * t01
    for i in range(v):
        x = xy[i, 0]
        y = xy[i, 1]
        vx = v * x
        vy = v * y
        a = t00 + vx * x
        b = t01 + vx * y
        c = t11 + vy * y
        half = 0.5 * (a - c)
        # scaled units (RMS radius 1): no overflow, and sqrt is much cheaper than hypot
        h = math.sqrt(half * half + b * b)
        dhi = 0.5 * (a + c) + h
        det = dett + vx * (t11 * x - t01 * y) + vy * (t00 * y - t01 * x)
        dlo = det / dhi if dhi > 0.0 else det
        # eigenvector of d_hi: (cos phi, sin phi), cos 2 phi = half / h, sin 2 phi = b / h; the
        # smaller of cos^2, sin^2 from cos sin = b / 2h keeps its relative accuracy
        ih = 1.0 / h if h > 0.0 else 1.0
        c2 = half * ih if h > 0.0 else 1.0
        csn = 0.5 * b * ih
        big = 0.5 * (1.0 + abs(c2))
        small = csn * csn / big
        if c2 >= 0.0:
            cc, ss = big, small
        else:
            cc, ss = small, big
        poles[i] = dlo
        poles[v + i] = dhi
        qq[0, i] = ss
        qq[1, i] = -csn
        qq[2, i] = cc
        qq[0, v + i] = cc
        qq[1, v + i] = csn
        qq[2, v + i] = ss
        aff[0, i] = 1.0
        aff[1, i] = x
        aff[2, i] = y
        aff[3, i] = x * x
        aff[4, i] = x * y
        aff[5, i] = y * y
    # J: the nj smallest poles, then the next one (one pass keeping the nj + 1 smallest in
    # order; ties to the lower index, deterministic)
    sel = np.full(nj + 1, -1, dtype=np.int64)
    selv = np.full(nj + 1, np.inf)
    for k in range(2 * v):
        d = poles[k]
        if d < selv[nj]:
            t = nj
            while t > 0 and d < selv[t - 1]:
                selv[t] = selv[t - 1]
                sel[t] = sel[t - 1]
                t -= 1
            selv[t] = d
            sel[t] = k
    pole_next = selv[nj]
    jidx = sel[:nj].copy()
    poles_j = selv[:nj].copy()
    vecs_j = np.empty((nj, 6))
    for t in range(nj):
        best = jidx[t]
        poles[best] = np.inf
        i = best % v
        qx, qy = _pole_vector(qq, best)
        x = xy[i, 0]
        y = xy[i, 1]
        vecs_j[t, 0] = qx
        vecs_j[t, 1] = qy
        vecs_j[t, 2] = x * qx
        vecs_j[t, 3] = x * qy
        vecs_j[t, 4] = y * qx
        vecs_j[t, 5] = y * qy
    rot = np.empty(2)
    rot[0] = c0
    rot[1] = s0
    return scale, flatness, poles, qq, aff, poles_j, vecs_j, pole_next, xy, rot, jidx


@cached_njit(error_model="numpy")
def _pole_vector(qq: np.ndarray, k: int) -> tuple[float, float]:
    """Eigenvector ``q`` of pole ``k`` from the products ``qq`` of :func:`_laguerre_setup`.

    The high pole of vertex ``i`` (``k = v + i``) has ``(cos phi, sin phi)``, the low one
    ``(-sin phi, cos phi)``; ``cos^2, cos sin, sin^2`` are stored with full relative accuracy.
    """
    v = qq.shape[1] // 2
    i = k % v
    cphi = math.sqrt(qq[0, v + i])
    sphi = math.copysign(math.sqrt(qq[2, v + i]), qq[1, v + i])
    if k < v:
        return -sphi, cphi
    return cphi, sphi


@cached_njit(error_model="numpy")
def _pole_vectors(qq: np.ndarray) -> np.ndarray:
    """Every pole's eigenvector ``(2V, 2)`` (:func:`_pole_vector`)."""
    q = np.empty((qq.shape[1], 2))
    for k in range(qq.shape[1]):
        q[k, 0], q[k, 1] = _pole_vector(qq, k)
    return q


# The secular sums are the one place in this module with reassociation allowed: LLVM then
# vectorises their reductions over the vertices (4x faster than the ordered scalar sums, as
# timed at 202 vertices; the estimator's sums are the others). The order it picks is
# fixed in the compiled code, the same for every framework, batch and thread count; it can
# differ in the last bits between CPUs of other vector widths (AVX2 against AVX-512).
@cached_njit(error_model="numpy", fastmath={"reassoc"})
def _secular_sums(
    poles: np.ndarray,
    qq: np.ndarray,
    aff: np.ndarray,
    x: float,
    powers: int,
    Rs: np.ndarray,
    w: np.ndarray,
    wm: np.ndarray,
) -> None:
    """``Rs[(p 3 + m) 6 + e] = sum_i F_i^(m)[p] aff_i[e]``, ``F_i^(m) = sum w^(m+1) q q^T``.

    ``w = 1 / (d - x)`` over the poles outside ``J`` (inf in ``poles``: weight 0); the sum runs
    over both poles of every vertex. ``O(|V|)``: 18 products per vertex and power. ``w``,
    ``wm``: scratch of ``2 |V|`` (the weights and their powers).
    """
    v = aff.shape[1]
    for k in range(2 * v):
        w[k] = 1.0 / (poles[k] - x)
        wm[k] = w[k]
    for m in range(powers):
        if m > 0:
            for k in range(2 * v):
                wm[k] *= w[k]
        for pp in range(3):
            r0 = r1 = r2 = r3 = r4 = r5 = 0.0
            for i in range(v):
                f = qq[pp, i] * wm[i] + qq[pp, v + i] * wm[v + i]
                r0 += f
                r1 += f * aff[1, i]
                r2 += f * aff[2, i]
                r3 += f * aff[3, i]
                r4 += f * aff[4, i]
                r5 += f * aff[5, i]
            o = (pp * 3 + m) * 6
            Rs[o], Rs[o + 1], Rs[o + 2], Rs[o + 3], Rs[o + 4], Rs[o + 5] = r0, r1, r2, r3, r4, r5


@cached_njit(error_model="numpy")
def _n_matrix(Rs: np.ndarray, m: int, N: np.ndarray) -> None:
    """Entry ``(2 a + c, 2 b + e)`` of ``sum_k w_k^(m+1) v_k v_k^T`` from the sums ``Rs``."""
    for a in range(3):
        for c in range(2):
            for b in range(3):
                for e in range(2):
                    N[2 * a + c, 2 * b + e] = Rs[(_PAIR2[c, e] * 3 + m) * 6 + _PAIR3[a, b]]


@cached_njit(error_model="numpy")
def _spd_inverse_into(A: np.ndarray, M: np.ndarray) -> bool:
    """``M = A^-1`` of a symmetric ``(n, n)`` matrix by the sweep; whether ``A`` is definite.

    Gauss-Jordan without pivoting on ``-A``: its pivots are those of ``L D L^T``, all negative
    exactly when ``A`` is positive definite (Sylvester), and the sweep is stable there.
    """
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            M[i, j] = -A[i, j]
    definite = True
    for k in range(n):
        piv = M[k, k]
        if not piv < 0.0:
            definite = False
        r = 1.0 / piv
        for i in range(n):
            if i != k:
                mik = M[i, k] * r
                for j in range(n):
                    if j != k:
                        M[i, j] -= mik * M[k, j]
        for j in range(n):
            M[k, j] *= r
        for j in range(n):
            M[j, k] = M[k, j]
        M[k, k] = -r
    return definite


@cached_njit(error_model="numpy")
def _workspace(nj: int, v: int):
    """Scratch arrays of :func:`_laguerre_eval` (allocated once per solve, ``v`` vertices)."""
    return (
        np.empty(54),
        np.empty((6, 6)),
        np.empty((6, 6)),
        np.empty((6, 6)),
        np.empty((6, 6)),
        np.empty((nj, 6)),
        np.empty((nj, nj)),
        np.empty((nj, nj)),
        np.empty((nj, 6)),
        np.empty((6, 6)),
        np.empty((6, 6)),
        np.empty((nj, 6)),
        np.empty(2 * v),
        np.empty(2 * v),
    )


@cached_njit(error_model="numpy")
def _laguerre_eval(
    poles: np.ndarray,
    qq: np.ndarray,
    aff: np.ndarray,
    poles_j: np.ndarray,
    vecs_j: np.ndarray,
    pole_next: float,
    x: float,
    ws: tuple,
) -> tuple[float, float, bool]:
    """``G1 = tr R(x)``, ``G2 = tr R(x)^2`` of the constrained resolvent, and ``x < lambda_4``.

    ``R(x) = Z (Z^T (A - x) Z)^-1 Z^T`` for ``A`` restricted to the complement ``Z`` of the
    trivial motions, whose eigenvalues are ``lambda_4 <= lambda_5 <= ...`` of ``R^T R``. In
    the affine basis (``a_i (x) q`` for every pole ``d``, eigenvector ``q``) the problem is the
    bordered matrix ``[[D - x, A_6], [A_6^T, Gamma]]``; eliminating the poles outside ``J``
    leaves ``N = sum_(k not in J) a_k a_k^T / (d_k - x) - Gamma`` (``6 x 6``, positive
    definite) and the Schur complement ``Phi = diag(d_J - x) + V_J N^-1 V_J^T``. By Sylvester's
    law of inertia ``#{j : lambda_j < x} = n_-(Phi)``, so ``x < lambda_4`` exactly when ``Phi``
    is positive definite (with ``N`` definite and ``x`` below the poles outside ``J``);
    ``G1, G2`` are the first two derivatives of ``-log det`` of the bordered matrix, from the
    blocks of its inverse, with no pole near ``lambda_4`` (those of ``J`` sit in ``Phi``).
    ``ws``: :func:`_workspace`.
    """
    Rs, N, N1, N2, Ni, Yt, Phi, Phii, S21, S11, A1, B1, wbuf, wmbuf = ws
    nj = poles_j.shape[0]
    _secular_sums(poles, qq, aff, x, 3, Rs, wbuf, wmbuf)
    # sum_k w_k^m = sum_i tr F_i^m (tr q q^T = 1): entries (qx^2, m, 1) + (qy^2, m, 1)
    wsum1 = Rs[0] + Rs[36]
    wsum2 = Rs[6] + Rs[42]
    _n_matrix(Rs, 0, N)
    for r in range(6):
        for s in range(6):
            N[r, s] -= _GAMMA[r, s]
    _n_matrix(Rs, 1, N1)
    _n_matrix(Rs, 2, N2)
    ok_n = _spd_inverse_into(N, Ni)
    for t in range(nj):  # Yt: rows v_j^T N^-1
        for s in range(6):
            acc = 0.0
            for r in range(6):
                acc += vecs_j[t, r] * Ni[r, s]
            Yt[t, s] = acc
    for t in range(nj):
        for u in range(nj):
            acc = 0.0
            for r in range(6):
                acc += Yt[t, r] * vecs_j[u, r]
            Phi[t, u] = acc
        Phi[t, t] += poles_j[t] - x
    ok_p = _spd_inverse_into(Phi, Phii)
    # blocks of the inverse bordered matrix: S21 = Phi^-1 V_J N^-1, S11 = -N^-1 + S21^T V_J N^-1
    for t in range(nj):
        for s in range(6):
            acc = 0.0
            for u in range(nj):
                acc += Phii[t, u] * Yt[u, s]
            S21[t, s] = acc
    for r in range(6):
        for s in range(6):
            acc = -Ni[r, s]
            for t in range(nj):
                acc += S21[t, r] * Yt[t, s]
            S11[r, s] = acc
    for r in range(6):
        for s in range(6):
            acc = 0.0
            for u in range(6):
                acc += S11[r, u] * N1[u, s]
            A1[r, s] = acc
    for t in range(nj):
        for s in range(6):
            acc = 0.0
            for u in range(6):
                acc += S21[t, u] * N1[u, s]
            B1[t, s] = acc
    g1 = wsum1
    g2 = wsum2
    for r in range(6):
        g1 += A1[r, r]
        for s in range(6):
            g2 += 2.0 * S11[r, s] * N2[r, s] + A1[r, s] * A1[s, r]
    for t in range(nj):
        g1 += Phii[t, t]
        for s in range(6):
            g2 += 2.0 * B1[t, s] * S21[t, s]
        for s in range(nj):
            g2 += Phii[t, s] * Phii[t, s]
    # a pole outside J within 1e-6 of x makes N (and G1, G2) ill-conditioned: not certified
    ok = ok_n and ok_p and x < pole_next * (1.0 - 1e-6)
    return g1, g2, ok


@cached_njit(error_model="numpy")
def _laguerre_lambda4(
    poles: np.ndarray,
    qq: np.ndarray,
    aff: np.ndarray,
    poles_j: np.ndarray,
    vecs_j: np.ndarray,
    pole_next: float,
    x0: float,
    ws: tuple,
) -> float:
    """``lambda_4`` of the scaled complete Gram matrix by Laguerre's method from below.

    The eigenvalues on the complement are the roots of a real-rooted polynomial of degree
    ``n = 2 |V| - 3`` with ``p'/p = -G1`` and ``(p'/p)^2 - p''/p = G2``. Started at ``x0`` below
    the smallest root (the smallest pole is such a start: ``U K U^T`` is positive and the
    constraints only raise the eigenvalues), ``x += n / (G1 + sqrt((n - 1)(n G2 - G1^2)))``
    increases monotonically and cubically to it, never past it. Every iterate is certified
    below ``lambda_4`` by the inertia of ``Phi`` and checked against Newton's step ``1 / G1``,
    never longer below the root. Stop when the step is at rounding level or the cubic model
    predicts the next one to be (``step^4 / previous^3 <= 1e-14``, relative). An iterate that
    fails the certificate (the root passed by rounding, or met) is accepted when the bracket
    from the last certified iterate, ``[x + 1 / G1, x + step]``, is within ``1e-14``; else the
    iteration goes back to ``x + 1 / G1`` once. A start ``x0`` not certified below
    ``lambda_4`` gives NaN. ``ws``: :func:`_workspace`.

    Returns
    -------
    lam : float
        NaN where it did not converge (a pole outside ``J`` within ``1e-6`` of the root, say).
    """
    v = aff.shape[1]
    n = 2 * v - 3
    x = x0
    x_lo = np.nan
    prev = np.inf
    for _ in range(_LAGUERRE_MAXITER):
        g1, g2, ok = _laguerre_eval(poles, qq, aff, poles_j, vecs_j, pole_next, x, ws)
        step = n / (g1 + math.sqrt(max((n - 1) * (n * g2 - g1 * g1), 0.0)))
        newton = 1.0 / g1
        rel = step / x
        good = ok and np.isfinite(rel) and newton > 0.0 and step >= newton * (1.0 - 1e-8)
        if good:
            if rel <= 4.0 * _EPS or (
                prev <= 1e-2 and rel <= 1e-3 * prev and rel**4 <= 1e-14 * prev**3
            ):
                return x + step
            x_lo = x + newton
            x = x + step
            prev = rel
            continue
        # not certified: the step overshot by rounding (or landed on the root)
        if x_lo <= x and x - x_lo <= 1e-14 * x:
            return x
        if x_lo < x:
            x = x_lo
            x_lo = np.nan
            prev = np.inf
            continue
        return np.nan
    return np.nan


@cached_njit(error_model="numpy")
def _fast_lambda(p: np.ndarray, nj: int, warm: float, ws: tuple):
    """Setup and ``lambda_4`` (scaled units; NaN where unresolved) with ``nj`` poles in ``J``.

    ``warm > 0``: a guess of ``sigma_k`` from below; where ``warm^2`` (scaled) is above the
    smallest pole it is the start: its first evaluation certifies it below ``lambda_4`` (else
    the iteration restarts at the smallest pole), and a close guess saves evaluations (2
    instead of 3 to 5). ``ws``: :func:`_workspace` of ``nj`` and ``|V|``.
    """
    setup = _laguerre_setup(p, nj)
    scale, flatness, poles, qq, aff, poles_j, vecs_j, pole_next = setup[:8]
    if not (scale > 0.0 and flatness > _LAGUERRE_FLAT_RTOL and np.isfinite(scale)):
        return np.nan, setup
    x0 = poles_j[0]
    lam = np.nan
    if warm > 0.0:
        xw = (warm / scale) ** 2
        if xw > x0:
            lam = _laguerre_lambda4(poles, qq, aff, poles_j, vecs_j, pole_next, xw, ws)
    if not np.isfinite(lam):
        lam = _laguerre_lambda4(poles, qq, aff, poles_j, vecs_j, pole_next, x0, ws)
    return lam, setup


@cached_njit(error_model="numpy")
def _fast_sigma(p: np.ndarray, warm: float):
    """``(sigma_k, lambda, setup)`` by the Laguerre route; NaN sigma where it does not resolve.

    3 poles in ``J`` suffice unless ``lambda_4`` lies above the fourth smallest pole or a pole
    cluster straddles ``J`` (symmetric frameworks): those fail the certificate at that pole and
    are redone with 6, always enough by interlacing (``lambda_4 <= d_(7)``).
    """
    v = p.shape[0]
    lam, setup = _fast_lambda(p, 3, warm, _workspace(3, v))
    if not np.isfinite(lam) and setup[0] > 0.0 and setup[1] > _LAGUERRE_FLAT_RTOL:
        lam, setup = _fast_lambda(p, 6, warm, _workspace(6, v))
    if np.isfinite(lam):
        return setup[0] * math.sqrt(max(lam, 0.0)), lam, setup
    return np.nan, lam, setup


@cached_njit(error_model="numpy")
def _fast_sigma_ws(p: np.ndarray, warm: float, ws3: tuple, ws6: tuple) -> float:
    """``sigma_k`` of :func:`_fast_sigma` with caller-held workspaces (3 and 6 poles in ``J``)."""
    lam, setup = _fast_lambda(p, 3, warm, ws3)
    if not np.isfinite(lam) and setup[0] > 0.0 and setup[1] > _LAGUERRE_FLAT_RTOL:
        lam, setup = _fast_lambda(p, 6, warm, ws6)
    if np.isfinite(lam):
        return setup[0] * math.sqrt(max(lam, 0.0))
    return np.nan


@cached_njit(error_model="numpy")
def sigma_k_one(p: np.ndarray, unit_rows: bool) -> float:
    """``sigma_k`` of one complete framework ``(V, 2)``: Laguerre where it applies, else dense."""
    v = p.shape[0]
    if v < 2:
        return 0.0
    noedges = np.zeros((0, 2), dtype=np.int64)
    if unit_rows or v < _FAST_MIN_VERTICES:
        return sigma_k_dense(p, noedges, True, unit_rows)
    finite = True
    for i in range(v):
        if not (np.isfinite(p[i, 0]) and np.isfinite(p[i, 1])):
            finite = False
    if finite:
        s = _fast_sigma(p, 0.0)[0]
        if np.isfinite(s):
            return s
    return sigma_k_dense(p, noedges, True, unit_rows)


@cached_njit(parallel=True, error_model="numpy")
def sigma_k_batch_kernel(points: np.ndarray, unit_rows: bool) -> np.ndarray:
    """``sigma_k`` of complete frameworks ``(B, V, 2)`` -> ``(B,)``, threads over ``B``."""
    bsz = points.shape[0]
    out = np.empty(bsz)
    for b in numba.prange(bsz):
        out[b] = sigma_k_one(points[b], unit_rows)
    return out


@cached_njit(parallel=True, error_model="numpy")
def sigma_k_sizes(points: np.ndarray, sizes: np.ndarray, unit_rows: bool) -> np.ndarray:
    """``sigma_k`` of complete frameworks of different sizes, threads over ``B``.

    Parameters
    ----------
    points : ndarray of shape (B, Vmax, 2), float64
        Framework ``b`` is ``points[b, :sizes[b]]`` (the rest is ignored).
    sizes : ndarray of shape (B,), int64
        Number of valid vertices, ``0 <= sizes[b] <= Vmax``.
    unit_rows : bool

    Returns
    -------
    sigma_k : ndarray of shape (B,)
        Bit-identical to :func:`sigma_k_batch_kernel` of each framework alone.
    """
    bsz = points.shape[0]
    out = np.empty(bsz)
    for b in numba.prange(bsz):
        out[b] = sigma_k_one(points[b, : sizes[b]], unit_rows)
    return out


# ---------------------------------------------------------------------------------------------
# Singular vectors and the planners' candidate scoring
# ---------------------------------------------------------------------------------------------


@cached_njit(error_model="numpy")
def _gram_apply_complete(xy: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``G z`` of the complete raw-row framework on centred ``xy`` (V, 2) in ``O(|V|)``.

    ``(G z)_i = D_i z_i - [p_i (p_i . S) - tau p_i - M p_i + w]`` with ``D_i = |V| p_i p_i^T + T``,
    ``S = sum z_j``, ``tau = sum p_j . z_j``, ``M = sum p_j z_j^T``, ``w = sum p_j (p_j . z_j)``.
    """
    v = xy.shape[0]
    s0 = s1 = tau = m00 = m01 = m10 = m11 = w0 = w1 = 0.0
    t00 = t01 = t11 = 0.0
    for j in range(v):
        x, y = xy[j, 0], xy[j, 1]
        a, b = z[2 * j], z[2 * j + 1]
        s0 += a
        s1 += b
        pz = x * a + y * b
        tau += pz
        m00 += x * a
        m01 += x * b
        m10 += y * a
        m11 += y * b
        w0 += x * pz
        w1 += y * pz
        t00 += x * x
        t01 += x * y
        t11 += y * y
    out = np.empty(2 * v)
    for i in range(v):
        x, y = xy[i, 0], xy[i, 1]
        a, b = z[2 * i], z[2 * i + 1]
        pz = x * a + y * b
        ps = x * s0 + y * s1
        out[2 * i] = v * x * pz + t00 * a + t01 * b - (x * ps - tau * x - (m00 * x + m10 * y) + w0)
        out[2 * i + 1] = (
            v * y * pz + t01 * a + t11 * b - (y * ps - tau * y - (m01 * x + m11 * y) + w1)
        )
    return out


@cached_njit(error_model="numpy")
def fast_sigma_triplet(p: np.ndarray) -> tuple[float, np.ndarray, bool]:
    """``(sigma_k, v_k, ok)`` of a complete raw-row framework by the Laguerre route.

    At the root ``lambda`` the Schur complement ``Phi`` (:func:`_laguerre_eval`) is singular:
    its null vector gives the coefficients ``xi_J`` of ``v_k`` on the poles of ``J``, then the
    multipliers ``z = N^-1 V_J^T xi_J`` and ``xi_k = -(a_k . z) / (d_k - lambda)`` on the other
    poles (the first block row of the bordered system). Accepted when
    ``||G v - lambda v|| <= 1e-8 d_max`` (``O(|V|)``, :func:`_gram_apply_complete`).

    Returns
    -------
    sigma : float
    v : ndarray of shape (2V,)
        Unit norm, original coordinates.
    ok : bool
        False (and NaN sigma) where the route does not resolve: use the dense one.
    """
    v = p.shape[0]
    sigma, lam, setup = _fast_sigma(p, 0.0)
    vec = np.zeros(2 * v)
    if not np.isfinite(sigma):
        return np.nan, vec, False
    _, _, poles, qq, aff, poles_j, vecs_j, _, xy, rot, jidx = setup
    q = _pole_vectors(qq)
    nj = poles_j.shape[0]
    Rs = np.empty(54)
    _secular_sums(poles, qq, aff, lam, 1, Rs, np.empty(2 * v), np.empty(2 * v))
    N = np.empty((6, 6))
    _n_matrix(Rs, 0, N)
    N -= _GAMMA
    Ni = np.empty((6, 6))
    _spd_inverse_into(N, Ni)
    Yt = vecs_j @ Ni
    Phi = Yt @ vecs_j.T
    for t in range(nj):
        Phi[t, t] += poles_j[t] - lam
    w, Y = np.linalg.eigh(Phi)
    best = 0
    for t in range(nj):
        if abs(w[t]) < abs(w[best]):
            best = t
    xi_j = Y[:, best].copy()
    z = Yt.T @ xi_j
    xi = np.empty(2 * v)
    for k in range(2 * v):
        i = k % v
        qx, qy = q[k, 0], q[k, 1]
        x, y = xy[i, 0], xy[i, 1]
        az = qx * z[0] + qy * z[1] + x * (qx * z[2] + qy * z[3]) + y * (qx * z[4] + qy * z[5])
        xi[k] = -az / (poles[k] - lam)  # J poles are inf in `poles`: 0, set below
    for t in range(nj):
        xi[jidx[t]] = xi_j[t]
    xp = np.empty(2 * v)
    nrm = 0.0
    for i in range(v):
        a = xi[i] * q[i, 0] + xi[v + i] * q[v + i, 0]
        b = xi[i] * q[i, 1] + xi[v + i] * q[v + i, 1]
        xp[2 * i] = a
        xp[2 * i + 1] = b
        nrm += a * a + b * b
    nrm = math.sqrt(nrm)
    if not (nrm > 0.0 and np.isfinite(nrm)):
        return np.nan, vec, False
    xp /= nrm
    res = _gram_apply_complete(xy, xp)
    r2 = 0.0
    dmax = 0.0
    for k in range(2 * v):
        r = res[k] - lam * xp[k]
        r2 += r * r
        if poles[k] < np.inf and poles[k] > dmax:
            dmax = poles[k]
    for t in range(nj):
        dmax = max(dmax, poles_j[t])
    if not math.sqrt(r2) <= _VEC_RTOL * dmax:
        return np.nan, vec, False
    c, s = rot[0], rot[1]
    for i in range(v):  # back from principal axes: orig = Rot^T principal
        a, b = xp[2 * i], xp[2 * i + 1]
        vec[2 * i] = c * a - s * b
        vec[2 * i + 1] = s * a + c * b
    return sigma, vec, True


@cached_njit(error_model="numpy")
def sigma_triplet(
    p: np.ndarray, edges: np.ndarray, complete: bool, unit_rows: bool
) -> tuple[float, np.ndarray]:
    """``(sigma_k, v_k)`` of one framework: :func:`fast_sigma_triplet` where it applies.

    Parameters
    ----------
    p : ndarray of shape (V, 2)
    edges : ndarray of shape (m, 2), int64
        Ignored when ``complete``.

    Returns
    -------
    sigma : float
    v : ndarray of shape (2V,)
        Unit norm (zeros for a flexible collinear framework); the left vector is
        ``u = R v / sigma`` (:func:`left_rows_incident`).
    """
    v = p.shape[0]
    if complete and not unit_rows and v >= _FAST_MIN_VERTICES:
        sigma, vec, ok = fast_sigma_triplet(p)
        if ok:
            return sigma, vec
    return _dense_triplet(p, edges, complete, unit_rows)


@cached_njit(error_model="numpy")
def _row(p: np.ndarray, i: int, j: int, unit_rows: bool) -> tuple[float, float]:
    rx = p[i, 0] - p[j, 0]
    ry = p[i, 1] - p[j, 1]
    if unit_rows:
        s = math.sqrt(rx * rx + ry * ry)
        if s > 0.0:
            rx /= s
            ry /= s
    return rx, ry


@cached_njit(error_model="numpy")
def left_rows_incident(
    p: np.ndarray,
    edges: np.ndarray,
    complete: bool,
    free: int,
    vec: np.ndarray,
    sigma: float,
    unit_rows: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """The edges at vertex ``free`` and their entries of ``u_k = R v_k / sigma_k``.

    ``(R v)_e = r_e . (v_i - v_j)`` for ``e = (i, j)``: ``O(|V|)``.

    Returns
    -------
    inc : ndarray of shape (E, 2), int64
        ``(free, other)`` of every incident edge (``u`` does not depend on the orientation).
    u : ndarray of shape (E,)
        Zeros where ``sigma = 0``.
    """
    v = p.shape[0]
    if complete:
        inc = np.empty((v - 1, 2), dtype=np.int64)
        t = 0
        for j in range(v):
            if j != free:
                inc[t, 0] = free
                inc[t, 1] = j
                t += 1
    else:
        cnt = 0
        for e in range(edges.shape[0]):
            if edges[e, 0] == free or edges[e, 1] == free:
                cnt += 1
        inc = np.empty((cnt, 2), dtype=np.int64)
        t = 0
        for e in range(edges.shape[0]):
            a, b = edges[e, 0], edges[e, 1]
            if a == free or b == free:
                inc[t, 0] = free
                inc[t, 1] = b if a == free else a
                t += 1
    u = np.zeros(inc.shape[0])
    if sigma > 0.0:
        for t in range(inc.shape[0]):
            i, j = inc[t, 0], inc[t, 1]
            rx, ry = _row(p, i, j, unit_rows)
            u[t] = (rx * (vec[2 * i] - vec[2 * j]) + ry * (vec[2 * i + 1] - vec[2 * j + 1])) / sigma
    return inc, u


@cached_njit(error_model="numpy")
def _exact_candidates(
    base: np.ndarray,
    free: int,
    cand: np.ndarray,
    edges: np.ndarray,
    complete: bool,
    unit_rows: bool,
) -> np.ndarray:
    """``sigma_k`` of every candidate framework (``base`` with vertex ``free`` at ``cand[c]``).

    Complete raw rows: Laguerre, each candidate warm-started just below a prediction from the
    previous candidates (:func:`_warm_guess`) when that start is certified below its
    ``lambda_4`` (else from its smallest pole): the same root to rounding, in fewer evaluations.
    """
    l = cand.shape[0]
    v = base.shape[0]
    out = np.empty(l)
    p = base.copy()
    fast = complete and not unit_rows and v >= _FAST_MIN_VERTICES
    ws3 = _workspace(3, v)
    ws6 = _workspace(6, v)
    for c in range(l):
        p[free, 0] = cand[c, 0]
        p[free, 1] = cand[c, 1]
        s = np.nan
        if fast:
            s = _fast_sigma_ws(p, _warm_guess(out, c), ws3, ws6)
        if not np.isfinite(s):
            s = sigma_k_dense(p, edges, complete, unit_rows)
        out[c] = s
    return out


@cached_njit(error_model="numpy")
def _warm_guess(prev: np.ndarray, c: int) -> float:
    """A start below ``sigma_k`` of candidate ``c`` from candidates ``< c`` (0: none).

    Neighbouring headings move one vertex a little, so ``sigma_k`` varies smoothly along the
    candidates: linear extrapolation from the last two, lowered by four times the last second
    difference (the extrapolation's error scale) and ``1e-9`` relative; with fewer than three
    predecessors the last value lowered by ``1e-5`` relative. Only the start depends on it: a
    guess above ``lambda_4`` fails the first certificate and the solve restarts at the pole.
    """
    if c == 0:
        return 0.0
    s1 = prev[c - 1]
    if not (s1 > 0.0 and np.isfinite(s1)):
        return 0.0
    if c < 3:
        return s1 * (1.0 - 1e-5)
    s2 = prev[c - 2]
    s3 = prev[c - 3]
    d1 = s1 - s2
    d2 = s2 - s3
    guess = s1 + d1 - 4.0 * abs(d1 - d2) - 1e-9 * s1
    if not (guess > 0.0 and np.isfinite(guess)):
        return s1 * (1.0 - 1e-5)
    return guess


@cached_njit(error_model="numpy")
def score_candidates(
    base: np.ndarray,
    free: int,
    cand: np.ndarray,
    ref: int,
    edges: np.ndarray,
    complete: bool,
    unit_rows: bool,
    smooth: bool,
    min_rel_sigma: float,
) -> np.ndarray:
    """Objective of the ``l`` candidate frameworks of one UAV, in one call.

    Parameters
    ----------
    base : ndarray of shape (V, 2)
        The framework; vertex ``free`` is replaced by each candidate.
    free : int
    cand : ndarray of shape (l, 2)
    ref : int
        Reference candidate of the smooth update (keep heading).
    edges : ndarray of shape (m, 2), int64
        Ignored when ``complete``.
    complete, unit_rows : bool
    smooth : bool
        False: exact ``sigma_k`` of every candidate. True: the exact triplet at ``ref`` and the
        first-order update ``sigma + sum_e u_e (r_e(c) - r_e(ref)) . (v_i - v_j)`` over the edges
        at ``free`` (Dieci & Eirola 1999; Lee & Seo), ``O(|V|)`` per candidate; exact scoring
        when the reference is flexible (``sigma <= min_rel_sigma`` times the RMS radius).

    Returns
    -------
    scores : ndarray of shape (l,)
    """
    if not smooth:
        return _exact_candidates(base, free, cand, edges, complete, unit_rows)
    l = cand.shape[0]
    p = base.copy()
    p[free, 0] = cand[ref, 0]
    p[free, 1] = cand[ref, 1]
    sigma, vec = sigma_triplet(p, edges, complete, unit_rows)
    c = _centred(p)
    size = 0.0
    for i in range(p.shape[0]):
        size += c[i, 0] * c[i, 0] + c[i, 1] * c[i, 1]
    size = math.sqrt(size / p.shape[0])
    if not sigma > min_rel_sigma * size:
        return _exact_candidates(base, free, cand, edges, complete, unit_rows)
    inc, u = left_rows_incident(p, edges, complete, free, vec, sigma, unit_rows)
    out = np.empty(l)
    q = p.copy()
    for cc in range(l):
        q[free, 0] = cand[cc, 0]
        q[free, 1] = cand[cc, 1]
        acc = 0.0
        for t in range(inc.shape[0]):
            i, j = inc[t, 0], inc[t, 1]
            r0x, r0y = _row(p, i, j, unit_rows)
            rx, ry = _row(q, i, j, unit_rows)
            dvx = vec[2 * i] - vec[2 * j]
            dvy = vec[2 * i + 1] - vec[2 * j + 1]
            acc += ((rx - r0x) * dvx + (ry - r0y) * dvy) * u[t]
        out[cc] = sigma + acc
    return out


@cached_njit(error_model="numpy")
def _decide_into(
    retained: np.ndarray,
    cand: np.ndarray,
    estimate: np.ndarray,
    unit_rows: bool,
    smooth: bool,
    min_rel_sigma: float,
    out: np.ndarray,
    scores: np.ndarray,
) -> None:
    """:func:`decide_sequential` into ``out`` (I,) and every UAV's ``scores`` (I, l)."""
    n_uav, l = cand.shape[0], cand.shape[1]
    nr = retained.shape[0]
    mid = l // 2
    noedges = np.zeros((0, 2), dtype=np.int64)
    for i in range(n_uav):
        v = nr + i + 2
        base = np.empty((v, 2))
        base[:nr] = retained
        for a in range(i):
            base[nr + a] = cand[a, out[a]]
        base[nr + i] = cand[i, mid]
        base[v - 1, 0] = estimate[0]
        base[v - 1, 1] = estimate[1]
        sc = score_candidates(
            base, nr + i, cand[i], mid, noedges, True, unit_rows, smooth, min_rel_sigma
        )
        scores[i] = sc
        out[i] = np.argmax(sc)


@cached_njit(error_model="numpy")
def decide_sequential(
    retained: np.ndarray,
    cand: np.ndarray,
    estimate: np.ndarray,
    unit_rows: bool,
    smooth: bool,
    min_rel_sigma: float,
) -> np.ndarray:
    """One decision of the rigidity planner, complete edges, UAVs in order (one call).

    UAV ``i`` scores its candidates on the framework: retained measurements, the chosen new
    positions of UAVs ``< i``, its free vertex, the target at ``estimate``
    (:func:`score_candidates`); ties go to the lowest index (as ``numpy.argmax``).

    Parameters
    ----------
    retained : ndarray of shape (nr, 2)
    cand : ndarray of shape (I, l, 2)
    estimate : ndarray of shape (2,)

    Returns
    -------
    action : ndarray of shape (I,), int64
    """
    out = np.empty(cand.shape[0], dtype=np.int64)
    scores = np.empty((cand.shape[0], cand.shape[1]))
    _decide_into(retained, cand, estimate, unit_rows, smooth, min_rel_sigma, out, scores)
    return out


PRUNE_NONE, PRUNE_RSS, PRUNE_RECENT = 0, 1, 2
"""``prune`` of :func:`decide_sequential_running`: every measurement is a vertex; the ``K``
highest RSS; the ``K`` most recent."""


@cached_njit(error_model="numpy")
def queue_push(kept: np.ndarray, pri: np.ndarray, count: int, new: int, new_pri: float) -> int:
    """Push ``(new_pri, new)`` into a size-``K`` queue of the K largest (priority, index).

    The pruning queue of the reward (:mod:`rigid_env.core.kernels.epoch`) and of the planners'
    one-call decision. The set a heap of size ``K`` keeps
    (``rigid_env.core.rigidity.PruningQueue``): a new pair replaces the lowest kept pair (lowest
    priority, among equal priorities the lowest index) when it is larger. Returns the count.
    """
    K = kept.shape[0]
    if count < K:
        kept[count] = new
        pri[count] = new_pri
        return count + 1
    low = 0
    for j in range(1, K):
        if pri[j] < pri[low] or (pri[j] == pri[low] and kept[j] < kept[low]):
            low = j
    if new_pri > pri[low] or (new_pri == pri[low] and new > kept[low]):
        kept[low] = new
        pri[low] = new_pri
    return count


@cached_njit(error_model="numpy")
def decide_sequential_running(
    meas_pos: np.ndarray,
    meas_pri: np.ndarray,
    prune: int,
    start: int,
    kept_idx: np.ndarray,
    kept_pri: np.ndarray,
    kept_n: np.ndarray,
    positions: np.ndarray,
    cos_h: np.ndarray,
    sin_h: np.ndarray,
    step_m: float,
    estimate: np.ndarray,
    unit_rows: bool,
    smooth: bool,
    min_rel_sigma: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One decision of a running rigidity planner, bookkeeping included (one call).

    Pushes measurements ``start .. N - 1`` into the pruning queue ``(kept_idx, kept_pri,
    kept_n[0])`` (:func:`queue_push`, priorities ``meas_pri`` or the index), gathers the kept
    vertices in chronological order (every measurement when ``prune`` is
    :data:`PRUNE_NONE`), builds each UAV's candidate positions ``positions[i] + step_m *
    (cos_h[i, c], sin_h[i, c])`` (the arithmetic of ``rigid_env.core.kinematics.advance``; the
    cosines and sines come from the caller, so that they are numpy's) and decides as
    :func:`decide_sequential`.

    Parameters
    ----------
    meas_pos : ndarray of shape (N, 2)
    meas_pri : ndarray of shape (N,)
        Priorities for :data:`PRUNE_RSS` (ignored otherwise).
    prune : int
        :data:`PRUNE_NONE`, :data:`PRUNE_RSS` or :data:`PRUNE_RECENT`.
    start : int
        Measurements already pushed into the queue.
    kept_idx, kept_pri : ndarray of shape (K,)
        The queue (int64, float64); updated in place.
    kept_n : ndarray of shape (1,), int64
        Its count; updated in place.
    positions : ndarray of shape (I, 2)
    cos_h, sin_h : ndarray of shape (I, l)
        Cosine and sine of every candidate heading.
    estimate : ndarray of shape (2,)

    Returns
    -------
    action : ndarray of shape (I,), int64
    scores : ndarray of shape (I, l)
        Every UAV's candidate objectives.
    """
    n = meas_pos.shape[0]
    if prune == PRUNE_NONE:
        P = np.empty((n, 2))
        for j in range(n):
            P[j, 0] = meas_pos[j, 0]
            P[j, 1] = meas_pos[j, 1]
    else:
        count = kept_n[0]
        for s in range(start, n):
            pr = meas_pri[s] if prune == PRUNE_RSS else float(s)
            count = queue_push(kept_idx, kept_pri, count, s, pr)
        kept_n[0] = count
        idx = np.sort(kept_idx[:count])
        P = np.empty((count, 2))
        for j in range(count):
            P[j, 0] = meas_pos[idx[j], 0]
            P[j, 1] = meas_pos[idx[j], 1]
    n_uav, l = cos_h.shape[0], cos_h.shape[1]
    cand = np.empty((n_uav, l, 2))
    for i in range(n_uav):
        for c in range(l):
            cand[i, c, 0] = positions[i, 0] + step_m * cos_h[i, c]
            cand[i, c, 1] = positions[i, 1] + step_m * sin_h[i, c]
    out = np.empty(n_uav, dtype=np.int64)
    scores = np.empty((n_uav, l))
    _decide_into(P, cand, estimate, unit_rows, smooth, min_rel_sigma, out, scores)
    return out, scores
