"""Numpy oracles of the exact sigma_k kernels (rigid_env/core/kernels/rigidity.py).

Imported by the tests as ``oracle_rigidity`` (tests/ is on sys.path, as for oracle_estimator).

The numpy solvers the numba kernels replaced, kept verbatim as test oracles:

* ``sigma_k_exact_np`` / ``exact_triplet_np``: complete edges with raw rows beyond 32 vertices,
  ``R^T R = blockdiag(D_i) - U C U^T`` with a rank-8 coupling and bisection on Haynsworth
  inertia counts (+ safeguarded Newton); else a dense deflated ``eigvalsh``.
* ``sigma_k_batch_np``: the former env reward (``rigid_env/rigidity_batch.py``), Laguerre's
  iteration certified by inertia counts (the method the kernels implement), polished dense for
  small batches.
* ``sigma_k_sparse_batch_np``: dense per framework on the sparse edge set.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import lru_cache

import numpy as np

from rigid_env._types import BoolArray, FloatArray, IntArray
from rigid_env.core.rigidity import (
    gram,
    gram_complete,
    num_trivial_and_k,
    sparse_edges,
    trivial_dof,
    trivial_motions,
)

# (the interlacing bracket of the secular solver also needs n >= t + 1 + n_-(C) eigenvalues of
# D, 9 in 2-D). Measured crossover on the 2-core dev machine: about 35 vertices for a batch of
# 41 candidates, about 80 for a single framework; the pruned frameworks (K = 20) stay dense.
_DENSE_MAX_VERTICES = 32
# Relative width of the final bisection bracket: a few ulps of lambda, below which the
# eigenvalue count itself is no longer reliable.
_BISECT_RTOL = 4e-15
_BISECT_MAXITER = 200
# A centred point cloud whose scatter has a relative eigenvalue below this spans fewer than d
# dimensions (collinear in 2-D): its complete framework is flexible and sigma_k = 0.
_FLAT_RTOL = 1e-14
_EPS = float(np.finfo(np.float64).eps)

# ---------------------------------------------------------------------------------------------
# Exact fast solver: complete edges, raw rows
# ---------------------------------------------------------------------------------------------


@lru_cache(maxsize=8)
def _coupling(d: int) -> tuple[FloatArray, FloatArray, int, int]:
    """``C``, ``C^-1`` and the inertia ``(n_+, n_-)`` of the rank-``2d + d^2`` coupling.

    With the linear functionals of a displacement field ``x`` (``x_i`` at vertex ``i``)
    ``S = sum_i x_i``, ``w = sum_i p_i (p_i . x_i)``, ``W = sum_i p_i x_i^T`` (ordered
    ``[S_a, w_a, W_ab]``) the off-diagonal part of the complete Gram matrix is
    ``x^T F x = -(2 S.w - tr(W)^2 - tr(W^2))`` (expand ``(p_i - p_j)(p_i - p_j)^T`` over all
    pairs ``i, j``), i.e. ``F = -U C U^T`` with the constant symmetric ``C`` built here.
    """
    r = 2 * d + d * d
    C = np.zeros((r, r))
    for a in range(d):
        C[a, d + a] = C[d + a, a] = 1.0  # 2 S.w
    w = 2 * d
    for a in range(d):
        for b in range(d):
            C[w + a * d + a, w + b * d + b] -= 1.0  # -tr(W)^2
            C[w + a * d + b, w + b * d + a] -= 1.0  # -tr(W^2) = -sum_ab W_ab W_ba
    ev = np.linalg.eigvalsh(C)
    Cinv = np.linalg.inv(C)
    Cinv = 0.5 * (Cinv + Cinv.T)
    C.setflags(write=False)
    Cinv.setflags(write=False)
    return C, Cinv, int((ev > 0).sum()), int((ev < 0).sum())


@dataclass(frozen=True)
class ComplexGramFactors:
    """``R^T R = blockdiag(D_i) - U C U^T`` of a complete framework in ``D``'s eigenbasis.

    Coordinates are centred and divided by ``scale`` (``sigma_k`` of raw rows scales linearly).

    Attributes
    ----------
    points : ndarray of shape (B, V, d)
        Centred, scaled points in principal axes.
    scale : ndarray of shape (B,)
        The length unit (RMS distance from the centroid).
    dvals : ndarray of shape (B, V, d)
        Eigenvalues of each block ``D_i`` (ascending).
    dvecs : ndarray of shape (B, V, d, d)
        Their eigenvectors (columns).
    Ut : ndarray of shape (B, V, d, r)
        ``Q_i^T U_i``: row ``a`` of vertex ``i`` is the weight vector of eigenvalue
        ``dvals[:, i, a]`` in the secular matrix.
    flat : ndarray of shape (B,)
        The points span fewer than ``d`` dimensions (sigma_k = 0).
    axes : ndarray of shape (B, d, d)
        Principal axes (columns): original coordinates are ``points @ axes.T * scale`` plus
        the centroid.
    """

    points: FloatArray
    scale: FloatArray
    dvals: FloatArray
    dvecs: FloatArray
    Ut: FloatArray
    flat: BoolArray
    axes: FloatArray


def complete_gram_factors(points: FloatArray) -> ComplexGramFactors:
    """Factor ``R^T R`` of the complete framework (raw rows), batched, in ``O(|V|)`` each.

    With centred points (``sum_i p_i = 0``) and ``T = sum_j p_j p_j^T``,

    ``D_i = sum_j (p_i - p_j)(p_i - p_j)^T = |V| p_i p_i^T + T``,

    ``U`` (``n x (2d + d^2)``) holds the functionals ``S``, ``w``, ``W`` of :func:`_coupling`:
    vertex ``i``'s ``d x r`` block is ``[I_d, p_i p_i^T, (p_i[a] e_b)_{ab}]``.

    Parameters
    ----------
    points : ndarray of shape (B, V, d)
    """
    p = np.asarray(points, dtype=np.float64)
    bsz, v, d = p.shape
    p = p - p.mean(axis=1, keepdims=True)
    scale = np.sqrt(np.einsum("bvk,bvk->b", p, p) / v)
    p = p / np.where(scale > 0.0, scale, 1.0)[:, None, None]
    T = np.einsum("bva,bvc->bac", p, p)
    tev, tvec = np.linalg.eigh(T)
    flat = tev[:, 0] <= _FLAT_RTOL * np.maximum(tev[:, -1], 1e-300)
    # Rotate to principal axes (sigma_k is rotation invariant): T becomes diagonal, and for an
    # elongated framework the small scale sits in one coordinate, so the grading of the secular
    # matrix is diagonal and the equilibration in _secular_lambda can remove it.
    p = np.einsum("bvc,bca->bva", p, tvec)
    T = np.zeros_like(T)
    T[:, np.arange(d), np.arange(d)] = tev
    D = v * p[..., :, None] * p[..., None, :] + T[:, None]
    if d == 2:
        # closed-form eigen-decomposition of the symmetric 2 x 2 blocks
        a, b, c = D[..., 0, 0], D[..., 0, 1], D[..., 1, 1]
        mean = 0.5 * (a + c)
        rad = np.hypot(0.5 * (a - c), b)
        dvals = np.stack((mean - rad, mean + rad), axis=-1)
        th = 0.5 * np.arctan2(2.0 * b, a - c)
        cs, sn = np.cos(th), np.sin(th)
        # columns: eigenvector of the smaller eigenvalue, then of the larger
        dvecs = np.stack((np.stack((-sn, cs), axis=-1), np.stack((cs, sn), axis=-1)), axis=-1)
    else:
        dvals, dvecs = np.linalg.eigh(D)
    r = 2 * d + d * d
    Ublk = np.zeros((bsz, v, d, r))
    Ublk[..., :, :d] = np.eye(d)
    Ublk[..., :, d : 2 * d] = p[..., :, None] * p[..., None, :]  # column a: p_i[a] p_i
    for a in range(d):
        for bb in range(d):
            Ublk[..., bb, 2 * d + a * d + bb] = p[..., a]  # W_ab: p_i[a] e_b
    Ut = np.einsum("bvca,bvcr->bvar", dvecs, Ublk)
    return ComplexGramFactors(p, scale, dvals, dvecs, Ut, flat, tvec)


def _secular_matrix(
    lam: FloatArray, dflat: FloatArray, UtT: FloatArray, Cinv: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``M(lam) = C^-1 - U^T (D - lam I)^-1 U`` in D's eigenbasis, and ``w = 1 / (d - lam)``."""
    w = 1.0 / (dflat - lam[:, None])  # (B, n)
    return Cinv - (UtT * w[:, None, :]) @ np.swapaxes(UtT, 1, 2), w


def _secular_lambda(f: ComplexGramFactors, j: int) -> FloatArray:
    """``lambda_j`` (1-based) of the scaled complete Gram matrix ``G = D - U C U^T``.

    The count of eigenvalues of ``G`` below ``lam`` follows from Haynsworth's inertia
    additivity applied to ``[[D - lam I, U], [U^T, C^-1]]``:
    ``n_-(G - lam I) = n_-(D - lam I) + n_-(M(lam)) - n_-(C)``,
    ``M(lam) = C^-1 - U^T (D - lam I)^-1 U`` (``r x r``, ``O(|V| r^2)`` to form). Bisection on
    the count starts from the interlacing bracket; once the bracket holds no pole and exactly
    one eigenvalue, safeguarded Newton steps on the eigenvalue of ``M`` that crosses zero
    (decreasing between poles, since ``M' = -U^T (D - lam I)^-2 U <= 0``; derivative by
    Hellmann-Feynman) finish in a few iterations.
    """
    bsz, v, d = f.points.shape
    _, Cinv, pos_c, neg_c = _coupling(d)
    r = Cinv.shape[0]
    n = v * d
    dflat = f.dvals.reshape(bsz, n)
    UtT = np.ascontiguousarray(np.swapaxes(f.Ut.reshape(bsz, n, r), 1, 2))  # (B, r, n)
    ds = np.sort(dflat, axis=1)
    # Interlacing (Weyl): G = D + U(-C)U^T adds n_-(C) positive and n_+(C) negative directions,
    # so lambda_{j - n_+(C)}(D) <= lambda_j(G) <= lambda_{j + n_-(C)}(D).
    lo = ds[:, j - pos_c - 1] * (1.0 - 1e-13) if j - pos_c >= 1 else np.zeros(bsz)
    hi = (ds[:, j + neg_c - 1] if j + neg_c <= n else ds.sum(axis=1)) * (1.0 + 1e-13) + 1e-300
    unknown = np.full(bsz, -1, dtype=np.int64)
    cnt_lo, cnt_hi, nd_lo, nd_hi = unknown.copy(), unknown.copy(), unknown.copy(), unknown.copy()
    prop = np.full(bsz, np.nan)
    result = np.full(bsz, np.nan)
    active = ~f.flat & (hi > lo)
    x = np.zeros(0)
    for _ in range(_BISECT_MAXITER):
        width_ok = (hi - lo) <= _BISECT_RTOL * hi
        done_now = active & width_ok
        result[done_now] = 0.5 * (lo[done_now] + hi[done_now])
        active &= ~width_ok
        if not active.any():
            break
        ia = np.flatnonzero(active)
        full = ia.size == bsz
        lo_a, hi_a = lo[ia], hi[ia]
        mid = 0.5 * (lo_a + hi_a)
        isolated = (cnt_lo[ia] == j - 1) & (cnt_hi[ia] == j) & (nd_lo[ia] == nd_hi[ia])
        pa = prop[ia]
        use_newton = isolated & (pa > lo_a) & (pa < hi_a)
        x = np.where(use_newton, pa, mid)
        dA = dflat if full else dflat[ia]
        # Stay clear of the poles (eigenvalues of D): the count is exact anywhere in (lo, hi),
        # so move the probe off a pole when it lands within a few ulps of one.
        gap = np.abs(dA - x[:, None]).min(axis=1)
        near = gap < 1e-11 * x
        if near.any():
            x = np.where(near, lo_a + 0.381966 * (hi_a - lo_a), x)
        UA = UtT if full else UtT[ia]
        M, w = _secular_matrix(x, dA, UA, Cinv)
        # Inertia is invariant under congruence: equilibrate M by its diagonal so that a huge
        # pole term does not swamp the small eigenvalues whose signs make the count.
        dm = np.sqrt(np.abs(np.einsum("bii->bi", M)))
        dm = np.where(dm > 0.0, 1.0 / np.where(dm > 0.0, dm, 1.0), 1.0)
        mu, Y = np.linalg.eigh(M * dm[:, :, None] * dm[:, None, :])
        Y = Y * dm[:, :, None]  # eigenvectors of the congruent pencil, for the Newton slope
        nd = (dA < x[:, None]).sum(axis=1)
        nm = (mu < 0.0).sum(axis=1)
        cnt = nd + nm - neg_c
        up = cnt >= j
        hi[ia] = np.where(up, x, hi_a)
        lo[ia] = np.where(up, lo_a, x)
        cnt_hi[ia] = np.where(up, cnt, cnt_hi[ia])
        cnt_lo[ia] = np.where(up, cnt_lo[ia], cnt)
        nd_hi[ia] = np.where(up, nd, nd_hi[ia])
        nd_lo[ia] = np.where(up, nd_lo[ia], nd)
        # Newton proposal on the order statistic mu_(c) that crosses zero, c = j-1-nD+n_-(C)
        c = j - 1 - nd + neg_c
        okc = (c >= 0) & (c < r)
        cc = np.clip(c, 0, r - 1)
        rows = np.arange(ia.size)
        mu_c = mu[rows, cc]
        y = Y[rows, :, cc]  # (b, r)
        z = np.einsum("brn,br->bn", UA, y) * w
        # mu_c of the equilibrated matrix and its slope: y^T M' y with y scaled back
        dmu = -np.einsum("bn,bn->b", z, z)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(okc & (dmu < 0.0), -mu_c / dmu, np.nan)
        # A Newton iterate converges from one side; once its step is small against the bracket,
        # overshoot by one more step so that the next probe lands across the root and closes
        # the bracket (termination is by bracket width only, so the count certifies the root).
        small = np.abs(step) < 1e-3 * (hi[ia] - lo[ia])
        prop[ia] = x + np.where(small, 2.0, 1.0) * step
    left = np.isnan(result)
    result[left] = 0.5 * (lo[left] + hi[left])
    return np.asarray(np.where(f.flat, 0.0, result))


def _dense_sigma_k(
    points: FloatArray, edges: IntArray | None, unit_rows: bool, chunk: int = 64
) -> FloatArray:
    """``sigma_k`` from ``eigvalsh`` of ``R^T R`` with the trivial motions deflated (batched)."""
    p = np.asarray(points, dtype=np.float64)
    bsz, v, d = p.shape
    k = num_trivial_and_k(v, d)[1]
    n = v * d
    out = np.zeros(bsz)
    if v < 2:
        return out
    p = p - p.mean(axis=1, keepdims=True)
    for s in range(0, bsz, chunk):
        pc = p[s : s + chunk]
        G = gram(pc, edges, unit_rows=unit_rows)
        Z = trivial_motions(pc)
        rz = (np.abs(Z).sum(axis=1) > 0).sum(axis=1)  # independent trivial motions
        # Deflation: move the trivial eigenvalues above the spectrum (shift = trace >= lambda_max)
        # so that sigma_k^2 is the smallest eigenvalue of what is left.
        mu = np.trace(G, axis1=1, axis2=2)[:, None, None]
        lam = np.linalg.eigvalsh(G + mu * (Z @ np.swapaxes(Z, 1, 2)))
        # sigma_k^2 is the k-th largest eigenvalue of G, ascending index n - k; the rz zero
        # eigenvalues moved to the top lower it to n - k - rz (0 for a generic framework).
        idx = np.clip(n - k - rz, 0, n - 1)
        out[s : s + chunk] = np.sqrt(np.maximum(np.take_along_axis(lam, idx[:, None], 1)[:, 0], 0))
    # Points in a hyperplane (collinear in 2-D) with more than d vertices are flexible for every
    # edge set; return the exact 0 rather than sqrt of rounding (~ sqrt(eps) sigma_1).
    if v > d:
        out[_is_flat(p)] = 0.0
    return out


def _is_flat(p: FloatArray) -> BoolArray:
    """Centred point sets ``(B, V, d)`` whose scatter has rank < d (to relative rounding)."""
    ev = np.linalg.eigvalsh(np.einsum("bva,bvc->bac", p, p))
    return np.asarray(ev[:, 0] <= _FLAT_RTOL * np.maximum(ev[:, -1], 1e-300))


def sigma_k_exact_np(
    points: FloatArray, edges: IntArray | None = None, *, unit_rows: bool = False
) -> FloatArray:
    """Exact ``sigma_k``, batched over the leading axes; the fast route where it applies.

    Complete edges (``edges=None``) with raw rows and more than 32 vertices use the
    ``O(|V|)``-per-iteration secular bisection of :func:`complete_gram_factors`; everything else
    a dense ``eigvalsh`` of ``R^T R`` with the trivial motions deflated (``O(|V|^3)``).

    Parameters
    ----------
    points : ndarray of shape (..., V, d)
    edges : ndarray of shape (m, 2), optional
        Default: every pair.
    unit_rows : bool

    Returns
    -------
    sigma_k : ndarray of shape (...)
    """
    p = np.asarray(points, dtype=np.float64)
    *batch, v, d = p.shape
    flatp = p.reshape(-1, v, d)
    if edges is None and not unit_rows and v > _DENSE_MAX_VERTICES:
        f = complete_gram_factors(flatp)
        lam = _secular_lambda(f, trivial_dof(d) + 1)
        out = f.scale * np.sqrt(np.maximum(lam, 0.0))
    else:
        out = _dense_sigma_k(flatp, edges, unit_rows)
    return np.asarray(out.reshape(batch))


def _structured_gram_apply(f: ComplexGramFactors, x: FloatArray) -> FloatArray:
    """``G x`` for the scaled complete Gram matrix in ``O(|V|)``; ``x`` of shape (B, V, d)."""
    d = f.points.shape[2]
    C = _coupling(d)[0]
    xe = np.einsum("bvca,bvc->bva", f.dvecs, x)  # x in D's eigenbasis
    Dx_e = f.dvals * xe
    Utx = np.einsum("bvar,bva->br", f.Ut, xe)  # U^T x
    y = Dx_e - np.einsum("bvar,rs,bs->bva", f.Ut, C, Utx)
    return np.asarray(np.einsum("bvca,bva->bvc", f.dvecs, y))


def exact_triplet_np(
    points: FloatArray, edges: IntArray | None = None, *, unit_rows: bool = False
) -> tuple[float, FloatArray]:
    """``(sigma_k, v_k)``: the exact objective and its right singular vector.

    ``v_k`` is the eigenvector of ``R^T R`` for ``sigma_k^2`` (orthogonal to the trivial
    motions). For complete edges with raw rows it comes from the secular equation,
    ``v = (D - lambda I)^-1 U y`` with ``y`` spanning the null space of
    ``C^-1 - U^T (D - lambda I)^-1 U``, checked by its residual (``O(|V|)``); otherwise, or if
    the residual is poor (an eigenvalue of ``G`` on a pole), from a dense ``eigh``.

    Parameters
    ----------
    points : ndarray of shape (V, d)

    Returns
    -------
    sigma : float
    v : ndarray of shape (V d,)
        Unit norm; the matching left vector is ``u = R v / sigma`` (:func:`left_vector_rows`).
    """
    p = np.asarray(points, dtype=np.float64)
    v, d = p.shape
    if edges is None and not unit_rows and v > _DENSE_MAX_VERTICES:
        f = complete_gram_factors(p[None])
        if not f.flat[0]:
            lam = float(_secular_lambda(f, trivial_dof(d) + 1)[0])
            _, Cinv, _, _ = _coupling(d)
            r = Cinv.shape[0]
            Ut = f.Ut[0].reshape(v * d, r)
            dflat = f.dvals[0].reshape(v * d)
            Msec = Cinv - (Ut.T / (dflat - lam)) @ Ut
            w, Y = np.linalg.eigh(Msec)
            y = Y[:, np.argmin(np.abs(w))]
            xe = (Ut @ y) / (dflat - lam)
            x = np.einsum("vca,va->vc", f.dvecs[0], xe.reshape(v, d))
            nx = np.linalg.norm(x)
            if nx > 0.0 and np.isfinite(nx):
                x = x / nx
                res = _structured_gram_apply(f, x[None])[0] - lam * x
                # residual relative to ||G|| <= trace(D) / ... ; sum of D eigenvalues bounds it
                if np.linalg.norm(res) <= 1e-8 * float(dflat.max()):
                    x = x @ f.axes[0].T  # back from principal axes
                    return float(f.scale[0] * np.sqrt(max(lam, 0.0))), x.reshape(v * d)
    # dense route
    c = p - p.mean(axis=0)
    if v > d and bool(_is_flat(c[None])[0]):
        return 0.0, np.zeros(v * d)
    k = num_trivial_and_k(v, d)[1]
    n = v * d
    G = gram(c, edges, unit_rows=unit_rows)
    Z = trivial_motions(c)
    rz = int((np.abs(Z).sum(axis=0) > 0).sum())
    mu = float(np.trace(G))
    lam_all, V = np.linalg.eigh(G + mu * (Z @ Z.T))
    idx = int(np.clip(n - k - rz, 0, n - 1))  # as in _dense_sigma_k
    return float(np.sqrt(max(lam_all[idx], 0.0))), V[:, idx].copy()


def sigma_k_sparse_batch_np(
    points: FloatArray, meta: IntArray, *, unit_rows: bool = False
) -> FloatArray:
    """Exact ``sigma_k`` of the sparse framework (:func:`sparse_edges`), batched.

    Parameters
    ----------
    points : ndarray of shape (..., V, d)
    meta : ndarray of shape (..., V, 2)
        ``(uav, epoch)`` of every vertex; ``uav = -1`` marks the target vertex.

    Returns
    -------
    sigma_k : ndarray of shape (...)
        Dense deflated ``eigvalsh`` per framework (the edge set differs between frameworks).
    """
    p = np.asarray(points, dtype=np.float64)
    mt = np.asarray(meta, dtype=np.int64)
    *batch, v, d = p.shape
    if mt.shape != (*batch, v, 2):
        raise ValueError(f"meta must have shape {(*batch, v, 2)}, got {mt.shape}")
    fp, fm = p.reshape(-1, v, d), mt.reshape(-1, v, 2)
    out = np.array(
        [
            _dense_sigma_k(fp[b : b + 1], sparse_edges(fm[b, :, 0], fm[b, :, 1]), unit_rows)[0]
            for b in range(fp.shape[0])
        ]
    )
    return np.asarray(out.reshape(batch))


# ---------------------------------------------------------------------------------------------
# sigma_k_batch's fast route: complete edges, raw rows, 2-D (Laguerre on the secular equation)
# ---------------------------------------------------------------------------------------------

# Frameworks with at least this many vertices take the routes below (sigma_k_batch); smaller
# ones keep the plain dense eigvalsh, cheap there, and where the 6 x 6 matrix N of
# _laguerre_eval, built from only 2 |V| - 6 poles, is too poorly conditioned for full accuracy.
_LAGUERRE_MIN_VERTICES = 11
# Frameworks whose minor/major principal scatter is at most this are not iterated (they keep
# the dense value, with its flatness test: _is_flat's 1e-14 threshold lies below); above it the
# Laguerre route stays accurate (about 1e-10 relative at 1e-12, 1e-13 at 1e-6).
_LAGUERRE_FLAT_RTOL = 1e-13
_LAGUERRE_MAXITER = 16
# Smaller batches take the polished dense route (_sigma_k_complete_polished): fewer numpy calls
# (measured crossover about 12-16 frameworks at 21 vertices).
_LAGUERRE_MIN_BATCH = 12
# Block of frameworks iterated together (the few slow ones of a block share their last, small
# evaluations), and chunk of the evaluations (working arrays of a few MiB; measured: 512 to 1024
# about equal at 21 vertices, smaller slower).
_LAGUERRE_BLOCK = 1024
_LAGUERRE_CHUNK = 1024


@lru_cache(maxsize=1)
def _laguerre_constants() -> tuple[FloatArray, IntArray]:
    """``Gamma`` of the bordered secular system in the affine basis, and the Kronecker gather.

    The affine functionals of a displacement field ``x`` are ``b_r . x = sum_i a_i[alpha]
    x_i[c]``, ``r = 2 alpha + c``, with ``a_i = (1, x_i, y_i)``: translations (``r = 0, 1``),
    ``W_ab = sum_i p_i[a] x_i[b]`` (``r = 2 + 2a + b``). On the complement of the trivial
    motions (``S = 0`` and ``W_12 = W_21``) the coupling of :func:`_coupling` reduces to the
    positive form ``2 W_11^2 + 2 W_22^2 + 2 W_11 W_22 + 2 W_12^2`` (matrix ``K``). With
    ``[U | E] = A T`` (``U``: ``W_11, W_22, W_12``; ``E``: the two translations and the rotation
    ``W_12 - W_21``), ``Gamma = T^-T blockdiag(-K^-1, 0) T^-1``.

    Returns
    -------
    gamma : ndarray of shape (6, 6)
    gather : ndarray of shape (3, 6, 6)
        Entry ``(2 alpha + c, 2 beta + e)`` of the Kronecker sum ``sum_i (a_i a_i^T) (x) F^m_i``
        is entry ``(3 pair(c, e) + m - 1) 6 + pair(alpha, beta)`` of the 54 distinct sums
        (``m = 1, 2, 3``).
    """
    K = np.array([[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 2.0]])
    cols = ([(2, 1.0)], [(5, 1.0)], [(3, 1.0)], [(0, 1.0)], [(1, 1.0)], [(3, 1.0), (4, -1.0)])
    T = np.zeros((6, 6))
    for j, entries in enumerate(cols):
        for i, val in entries:
            T[i, j] = val
    core = np.zeros((6, 6))
    core[:3, :3] = -np.linalg.inv(K)
    Ti = np.linalg.inv(T)
    gamma = Ti.T @ core @ Ti
    gamma = 0.5 * (gamma + gamma.T)
    pair3 = ((0, 1, 2), (1, 3, 4), (2, 4, 5))
    pair2 = ((0, 1), (1, 2))
    gather = np.empty((3, 6, 6), dtype=np.int64)
    for m in range(3):
        for a in range(3):
            for c in range(2):
                for b in range(3):
                    for e in range(2):
                        gather[m, 2 * a + c, 2 * b + e] = (3 * pair2[c][e] + m) * 6 + pair3[a][b]
    gamma.setflags(write=False)
    gather.setflags(write=False)
    return gamma, gather


@dataclass(frozen=True)
class _LaguerreSetup:
    """Per-framework data of the Laguerre route (scaled, centred points in principal axes).

    Attributes
    ----------
    scale : ndarray of shape (B,)
        RMS distance from the centroid (``sigma_k`` of raw rows scales linearly).
    flatness : ndarray of shape (B,)
        Minor over major principal scatter.
    poles_jc : ndarray of shape (B, 2, V)
        Eigenvalues (poles) of the blocks ``D_i``, low and high of every vertex, with those in
        ``J`` set to inf.
    affine_t : ndarray of shape (B, V, 6)
        Distinct entries of ``a_i a_i^T``, ``a_i = (1, x_i, y_i)``.
    qq : ndarray of shape (B, 2, 3, V)
        Distinct entries ``(cc, cs, ss)`` of ``q q^T`` for the eigenvector ``q`` of each pole
        (low, high) of every vertex.
    poles_j : ndarray of shape (B, nj)
        The ``nj`` smallest poles, ``J``.
    vecs_j : ndarray of shape (B, nj, 6)
        Their affine weight vectors ``a_i (x) q`` (rows).
    vecs_jt : ndarray of shape (B, 6, nj)
        The same, transposed (contiguous).
    pole_next : ndarray of shape (B,)
        The smallest pole outside ``J``, the bound of the iterates (with ``nj = 6`` an upper
        bound of ``lambda_4``, by interlacing).
    """

    scale: FloatArray
    flatness: FloatArray
    poles_jc: FloatArray
    affine_t: FloatArray
    qq: FloatArray
    poles_j: FloatArray
    vecs_j: FloatArray
    vecs_jt: FloatArray
    pole_next: FloatArray

    def take(self, idx: IntArray | slice) -> _LaguerreSetup:
        """The frameworks ``idx`` (views for a slice, copies for an index array)."""
        return _LaguerreSetup(*(getattr(self, f.name)[idx] for f in fields(self)))


def _principal_frame(
    p: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Scaled, centred coordinates of ``(B, V, 2)`` points along their principal axes.

    Returns
    -------
    scale : ndarray of shape (B,)
        RMS distance from the centroid.
    x, y : ndarray of shape (B, V)
        Major and minor coordinates over ``scale``, re-centred after the rotation (so that the
        minor ones sum to zero to their own rounding).
    t00, t11, t01 : ndarray of shape (B,)
        Their scatter ``sum x^2``, ``sum y^2`` (``t00 >= t11``, ``t00 + t11 = V``) and
        ``sum x y`` (rounding).
    """
    v = p.shape[1]
    p0, p1 = p[..., 0], p[..., 1]
    q0 = p0 - p0.mean(axis=1, keepdims=True)
    q1 = p1 - p1.mean(axis=1, keepdims=True)
    sxx = np.einsum("bv,bv->b", q0, q0)
    syy = np.einsum("bv,bv->b", q1, q1)
    scale = np.sqrt((sxx + syy) / v)
    inv = 1.0 / np.where(scale > 0.0, scale, 1.0)
    inv2 = inv * inv
    sxy = np.einsum("bv,bv->b", q0, q1)
    th = 0.5 * np.arctan2(2.0 * sxy * inv2, (sxx - syy) * inv2)
    cs, sn = (np.cos(th) * inv)[:, None], (np.sin(th) * inv)[:, None]
    x = cs * q0 + sn * q1
    y = cs * q1 - sn * q0
    x -= x.mean(axis=1, keepdims=True)
    y -= y.mean(axis=1, keepdims=True)
    t00 = np.einsum("bv,bv->b", x, x)
    t11 = np.einsum("bv,bv->b", y, y)
    t01 = np.einsum("bv,bv->b", x, y)
    return scale, x, y, t00, t11, t01


def _laguerre_setup(points: FloatArray, nj: int) -> _LaguerreSetup:
    """The data of :func:`_laguerre_eval` for frameworks ``(B, V, 2)``, ``nj`` poles in ``J``.

    Points centred, scaled and in principal axes (:func:`_principal_frame`). The blocks
    ``D_i = |V| p_i p_i^T + T`` (``T`` the scatter, diagonal up to rounding) in closed form:
    ``d_hi = tr / 2 + hypot(...)`` and ``d_lo = det D_i / d_hi`` with
    ``det D_i = det T + |V| p_i^T adj(T) p_i``, a sum of positive terms, so that both poles keep
    full relative accuracy however elongated the framework.
    """
    p = np.asarray(points, dtype=np.float64)
    bsz, v, _ = p.shape
    scale, x, y, t00, t11, t01 = _principal_frame(p)
    flatness = t11 / np.where(t00 > 0.0, t00, 1.0)
    t00c, t11c, t01c = t00[:, None], t11[:, None], t01[:, None]
    vx, vy = v * x, v * y
    a = t00c + vx * x
    b = t01c + vx * y
    c = t11c + vy * y
    half = 0.5 * (a - c)
    h = np.hypot(half, b)
    dhi = 0.5 * (a + c) + h
    det = (t00c * t11c - t01c * t01c) + vx * (t11c * x - t01c * y) + vy * (t00c * y - t01c * x)
    dlo = det / np.where(dhi > 0.0, dhi, 1.0)
    # eigenvector of d_hi: (cos phi, sin phi) with cos 2 phi = half / h, sin 2 phi = b / h; the
    # smaller of cos^2, sin^2 from cos sin = b / 2h keeps its relative accuracy
    hs = np.where(h > 0.0, h, 1.0)
    c2 = np.where(h > 0.0, half / hs, 1.0)
    csn = 0.5 * b / hs
    big = 0.5 * (1.0 + np.abs(c2))
    small = csn * csn / big
    pos = c2 >= 0.0
    cc = np.where(pos, big, small)
    ss = np.where(pos, small, big)
    cphi = np.sqrt(cc)
    sphi = np.copysign(np.sqrt(ss), csn)
    # poles: the low ones of every vertex, then the high ones; eigenvectors low (-sin, cos),
    # high (cos, sin)
    poles = np.concatenate((dlo, dhi), axis=1)
    qx = np.concatenate((-sphi, cphi), axis=1)
    qy = np.concatenate((cphi, sphi), axis=1)
    # distinct entries of a a^T, a = (1, x, y), and of q q^T (cc, cs, ss) of every pole
    affine_t = np.empty((bsz, v, 6))
    affine_t[..., 0] = 1.0
    affine_t[..., 1], affine_t[..., 2] = x, y
    np.multiply(x, x, out=affine_t[..., 3])
    np.multiply(x, y, out=affine_t[..., 4])
    np.multiply(y, y, out=affine_t[..., 5])
    qq = np.empty((bsz, 2, 3, v))
    qq[:, 0, 0], qq[:, 0, 2], qq[:, 1, 0], qq[:, 1, 2] = ss, cc, cc, ss
    qq[:, 1, 1] = csn
    np.negative(csn, out=qq[:, 0, 1])
    part = np.argpartition(poles, nj, axis=1)[:, : nj + 1]
    jdx = part[:, :nj]
    poles_j = np.take_along_axis(poles, jdx, axis=1)
    pole_next = np.take_along_axis(poles, part[:, nj:], axis=1)[:, 0]
    poles_jc = poles.copy()
    np.put_along_axis(poles_jc, jdx, np.inf, axis=1)
    poles_jc = poles_jc.reshape(bsz, 2, v)
    vtx = jdx % v
    xj = np.take_along_axis(x, vtx, axis=1)
    yj = np.take_along_axis(y, vtx, axis=1)
    qxj = np.take_along_axis(qx, jdx, axis=1)
    qyj = np.take_along_axis(qy, jdx, axis=1)
    vecs_j = np.empty((bsz, nj, 6))
    vecs_j[..., 0], vecs_j[..., 1] = qxj, qyj
    vecs_j[..., 2], vecs_j[..., 3] = xj * qxj, xj * qyj
    vecs_j[..., 4], vecs_j[..., 5] = yj * qxj, yj * qyj
    vecs_jt = np.ascontiguousarray(np.swapaxes(vecs_j, 1, 2))
    return _LaguerreSetup(
        scale, flatness, poles_jc, affine_t, qq, poles_j, vecs_j, vecs_jt, pole_next
    )


def _spd_inverse(A: FloatArray) -> tuple[FloatArray, BoolArray]:
    """Inverse of symmetric ``(B, n, n)`` matrices and whether each is positive definite.

    The sweep (Gauss-Jordan without pivoting), vectorised over the batch: its pivots are those
    of ``L D L^T``, all of one sign exactly when the matrix is definite (Sylvester), and it is
    stable for definite matrices; the others are only flagged. Elementwise over the batch, so a
    matrix gets the same inverse alone or in any batch. Singular matrices give non-finite
    entries.

    Returns
    -------
    inverse : ndarray of shape (B, n, n)
    definite : ndarray of shape (B,)
    """
    bsz, n, _ = A.shape
    # the sweep of -A, (n, n, B), leaves A^-1; its pivots are negative where A is definite
    M = np.empty((n, n, bsz))
    np.negative(np.moveaxis(A, 0, -1), out=M)
    piv = np.empty((n, bsz))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for k in range(n):
            piv[k] = M[k, k]
            r = 1.0 / piv[k]
            colr = M[k] * r  # row k = column k (symmetric)
            M -= M[k][:, None, :] * colr[None, :, :]
            M[k] = colr
            M[:, k] = colr
            M[k, k] = -r
    return np.moveaxis(M, -1, 0), np.asarray((piv < 0.0).all(axis=0))


def _laguerre_eval(s: _LaguerreSetup, x: FloatArray) -> tuple[FloatArray, FloatArray, BoolArray]:
    """``G1 = tr R(x)``, ``G2 = tr R(x)^2`` of the constrained resolvent, and ``x < lambda_4``.

    ``R(x) = Z (Z^T (A - x) Z)^-1 Z^T`` for ``A = blockdiag(D_i) + U K U^T`` restricted to the
    complement ``Z`` of the trivial motions (:func:`_laguerre_constants`), whose eigenvalues
    are ``lambda_4 <= lambda_5 <= ...`` of ``R^T R``: ``G1 = sum_j 1 / (lambda_j - x)``,
    ``G2 = sum_j 1 / (lambda_j - x)^2``. In the affine basis ``A_6`` (``a_i (x) q`` for every
    pole ``d`` of the blocks, eigenvector ``q``) the problem is the bordered matrix
    ``[[D - x, A_6], [A_6^T, Gamma]]``. Eliminating the poles outside ``J`` (all above ``x``)
    leaves ``[[-N, V_J^T], [V_J, diag(d_J - x)]]`` with
    ``N = sum_(k not in J) a_k a_k^T / (d_k - x) - Gamma`` (``6 x 6``, positive definite) and
    the Schur complement ``Phi = diag(d_J - x) + V_J N^-1 V_J^T`` (``nj x nj``). Sylvester's
    law of inertia gives ``#{j : lambda_j < x} = n_-(Phi)``, so ``x < lambda_4`` exactly when
    ``Phi`` is positive definite (``ok``, with ``N`` positive definite and ``x`` below the poles
    outside ``J``). And ``log det(Z^T (A - x) Z)`` is, up to a constant,
    ``sum_(k not in J) log(d_k - x) + log det N + log det Phi``: ``G1`` and ``G2``, its first
    two derivatives, come from the blocks of the inverse bordered matrix, with no pole near
    ``lambda_4`` (those of ``J`` sit in ``Phi``'s diagonal).

    Returns
    -------
    g1, g2 : ndarray of shape (B,)
    ok : ndarray of shape (B,)
    """
    gamma, gather = _laguerre_constants()
    bsz, v = s.affine_t.shape[:2]
    # powers m = 1, 2, 3 of the weights 1 / (d - x) of the (low, high) pole of every vertex,
    # 0 in J
    W = np.empty((bsz, 2, 3, v))
    w = W[:, :, 0]
    np.subtract(s.poles_jc, x[:, None, None], out=w)
    np.divide(1.0, w, out=w)
    np.multiply(w, w, out=W[:, :, 1])
    np.multiply(W[:, :, 1], w, out=W[:, :, 2])
    # sum_k w_k^m v_k v_k^T = sum_i (a a^T)_i (x) F_i^m, F_i^m = sum_(poles of i) w^m q q^T
    F = np.einsum("bkpv,bkmv->bpmv", s.qq, W)
    R = (F.reshape(bsz, 9, v) @ s.affine_t).reshape(bsz, 54)  # (q q^T entry, m, a a^T entry)
    # sum_k w_k^m = sum_i tr F_i^m (tr q q^T = 1): the entries (cc, m, 1) + (ss, m, 1) of R
    wsum1, wsum2 = R[:, 0] + R[:, 36], R[:, 6] + R[:, 42]
    N = R[:, gather[0]] - gamma
    N1, N2 = R[:, gather[1]], R[:, gather[2]]
    Ni, ok_n = _spd_inverse(N)
    Yt = s.vecs_j @ Ni  # rows v_j^T N^-1
    Phi = Yt @ s.vecs_jt
    nj = Phi.shape[1]
    Phi.reshape(bsz, nj * nj)[:, :: nj + 1] += s.poles_j - x[:, None]
    Phii, ok_p = _spd_inverse(Phi)
    # blocks of the inverse bordered matrix: S21 = Phi^-1 V_J N^-1, S11 = -N^-1 + S21^T V_J N^-1
    S21 = Phii @ Yt
    S11 = np.swapaxes(S21, 1, 2) @ Yt - Ni
    A1 = S11 @ N1
    B1 = S21 @ N1
    g1 = wsum1 + np.einsum("bii->b", A1) + np.einsum("bii->b", Phii)
    g2 = (
        wsum2
        + 2.0 * np.einsum("bij,bij->b", S11, N2)
        + np.einsum("bij,bji->b", A1, A1)
        + 2.0 * np.einsum("bij,bij->b", B1, S21)
        + np.einsum("bij,bij->b", Phii, Phii)
    )
    # a pole outside J within 1e-6 of x makes N (and G1, G2) ill-conditioned: not certified
    return g1, g2, ok_n & ok_p & (x < s.pole_next * (1.0 - 1e-6))


def _laguerre_eval_chunked(
    s: _LaguerreSetup, x: FloatArray
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """:func:`_laguerre_eval` in chunks of ``_LAGUERRE_CHUNK`` (working arrays in cache)."""
    bsz = x.shape[0]
    if bsz <= _LAGUERRE_CHUNK:
        return _laguerre_eval(s, x)
    g1, g2, ok = np.empty(bsz), np.empty(bsz), np.empty(bsz, dtype=bool)
    for c0 in range(0, bsz, _LAGUERRE_CHUNK):
        sl = slice(c0, c0 + _LAGUERRE_CHUNK)
        g1[sl], g2[sl], ok[sl] = _laguerre_eval(s.take(sl), x[sl])
    return g1, g2, ok


def _laguerre_lambda4(s: _LaguerreSetup, v: int) -> tuple[FloatArray, BoolArray]:
    """``lambda_4`` of the scaled complete Gram matrix by Laguerre's method from below.

    The eigenvalues ``lambda_4 <= ... <= lambda_{2|V|}`` of the complement of the trivial
    motions are the roots of a real-rooted polynomial of degree ``n = 2 |V| - 3`` with
    ``p'/p = -G1`` and ``(p'/p)^2 - p''/p = G2`` (:func:`_laguerre_eval`). Started below its
    smallest root, Laguerre's iteration ``x += n / (G1 + sqrt((n - 1)(n G2 - G1^2)))`` increases
    monotonically to it, cubically, never past it; the smallest pole is such a start
    (``lambda_4 >= lambda_1(A) >= d_min``: ``U K U^T`` is positive and the constraints only
    raise the eigenvalues). Every iterate is certified below ``lambda_4`` by the inertia of
    ``Phi``, and checked against Newton's step ``1 / G1``, which is never longer below the root.
    The iteration stops when the step is at rounding level, or when the cubic model predicts the
    next one to be (``step^4 / previous^3 <= 1e-14``, relative). An iterate that fails the
    certificate (the root passed by rounding, or met) is accepted when the bracket from the last
    certified iterate, ``[x + 1 / G1, x + step]``, is within ``1e-14``; else the iteration goes
    back to ``x + 1 / G1`` once. Frameworks that do not converge in ``_LAGUERRE_MAXITER`` steps
    or fail twice (a pole outside ``J`` within ``1e-6`` of the root, say) are left out.

    Returns
    -------
    lam : ndarray of shape (B,)
    ok : ndarray of shape (B,)
        Converged; ``lam`` is NaN elsewhere.
    """
    bsz = s.scale.shape[0]
    n = 2 * v - 3
    x = s.poles_j.min(axis=1)
    x_lo = np.full(bsz, np.nan)  # Newton iterate x + 1 / G1 of the last certified x
    prev = np.full(bsz, np.inf)  # previous relative step
    lam = np.full(bsz, np.nan)
    act = np.arange(bsz)  # frameworks evaluated, those of sub
    live = np.ones(bsz, dtype=bool)  # of act, still iterating
    sub = s
    for _ in range(_LAGUERRE_MAXITER):
        xa = x[act]
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            g1, g2, ok = _laguerre_eval_chunked(sub, xa)
            step = n / (g1 + np.sqrt(np.maximum((n - 1) * (n * g2 - g1 * g1), 0.0)))
            newton = 1.0 / g1
            rel = step / xa
            pa = prev[act]
            # certified, and consistent: below the root Laguerre's step is at least Newton's
            # (G1^2 >= G2); rounding in G1, G2 (a pole outside J too close) breaks that
            good = live & ok & np.isfinite(rel) & (newton > 0.0) & (step >= newton * (1.0 - 1e-8))
            conv = good & (
                (rel <= 4.0 * _EPS)
                | ((pa <= 1e-2) & (rel <= 1e-3 * pa) & (rel**4 <= 1e-14 * pa**3))
            )
            bad = live & ~good
            lo = x_lo[act]
            # Not certified: the step overshot by rounding (or landed on the root). Accept when
            # the bracket [Newton iterate, x] from the last certified iterate is tight, else go
            # back to that Newton iterate (once).
            landed = bad & (lo <= xa) & (xa - lo <= 1e-14 * xa)
            back = bad & ~landed & (lo < xa)
        lam[act[conv]] = xa[conv] + step[conv]
        lam[act[landed]] = xa[landed]
        fwd = good & ~conv
        live = fwd | back
        x_lo[act[fwd]] = xa[fwd] + newton[fwd]
        x[act[fwd]] = xa[fwd] + step[fwd]
        x[act[back]] = lo[back]
        x_lo[act[back]] = np.nan
        prev[act] = np.where(back, np.inf, rel)
        nlive = int(live.sum())
        if nlive == 0:
            break
        if nlive < 0.6 * act.size:  # compact when enough has converged to pay for the copy
            act = act[live]
            live = np.ones(nlive, dtype=bool)
            sub = s.take(act)
    return lam, np.isfinite(lam)


def _sigma_k_complete_dense(flatp: FloatArray, unit_rows: bool) -> FloatArray:
    """``sigma_k`` of complete frameworks ``(B, V, d)`` by a plain ``eigvalsh`` of ``R^T R``.

    Without deflation the ``d (d + 1) / 2`` trivial zeros are the smallest eigenvalues, so
    ``sigma_k^2`` sits at ascending index ``t``; this is exact for every complete framework
    (coincident points only add zeros), per framework independent of the batch.
    """
    v, d = flatp.shape[1:]
    flatp = flatp - flatp.mean(axis=1, keepdims=True)
    lam = np.linalg.eigvalsh(gram_complete(flatp, unit_rows=unit_rows))
    out = np.sqrt(np.maximum(lam[:, min(trivial_dof(d), v * d - 1)], 0.0))
    # Collinear points give sqrt of rounding (~ sqrt(eps) sigma_1) instead of 0; test flatness
    # only where sigma_k is that small (the test costs as much as the rest).
    suspect = out <= 1e-6 * np.sqrt(np.maximum(lam[:, -1], 0.0))
    if v > d and suspect.any():
        out[suspect & _is_flat(flatp)] = 0.0
    return np.asarray(out)


@lru_cache(maxsize=64)
def _probe_vector(n: int) -> FloatArray:
    """A fixed generic unit vector, shape ``(1, n, 1)``: the start of the inverse iteration."""
    b = np.random.default_rng(0x5EED).standard_normal((1, n, 1))
    b /= np.linalg.norm(b)
    b.setflags(write=False)
    return b


def _rayleigh_complete(dx: FloatArray, dy: FloatArray, z: FloatArray) -> FloatArray:
    """``||R z||^2 / ||z||^2`` of complete 2-D frameworks; ``dx, dy`` (B, V, V): ``p_i - p_j``.

    The edge form ``sum_(i<j) ((p_i - p_j) . (z_i - z_j))^2`` keeps the relative accuracy of
    the rows, where ``z^T (R^T R) z`` would lose ``eps lambda_max``.
    """
    # t_ij = (p_i - p_j) . (z_i - z_j) = a_ij + a_ji with a_ij = (p_i - p_j) . z_i
    a = dx * z[:, 0::2, None]
    a += dy * z[:, 1::2, None]
    a += np.swapaxes(a, 1, 2).copy()
    return np.asarray(np.einsum("bij,bij->b", a, a) / (2.0 * np.einsum("bn,bn->b", z, z)))


def _gram_complete_2d(p: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`gram_complete` of 2-D frameworks ``(B, V, 2)``, raw rows, in fewer numpy calls.

    Also returns the coordinate differences ``dx, dy`` (``B, V, V``) of every pair.
    """
    bsz, v, _ = p.shape
    n = 2 * v
    x, y = p[..., 0], p[..., 1]
    dx = x[:, :, None] - x[:, None, :]
    dy = y[:, :, None] - y[:, None, :]
    xx, xy, yy = dx * dx, dx * dy, dy * dy
    G = np.empty((bsz, v, 2, v, 2))
    np.negative(xx, out=G[:, :, 0, :, 0])
    np.negative(xy, out=G[:, :, 0, :, 1])
    np.negative(xy, out=G[:, :, 1, :, 0])
    np.negative(yy, out=G[:, :, 1, :, 1])
    # diagonal blocks (the diagonal of xx, xy, yy is 0): entries (2i + a, 2i + c) of the
    # flattened matrix, strided
    flat = G.reshape(bsz, n * n)
    sxy = xy.sum(axis=2)
    flat[:, :: 2 * n + 2] = xx.sum(axis=2)
    flat[:, 1 :: 2 * n + 2] = sxy
    flat[:, n :: 2 * n + 2] = sxy
    flat[:, n + 1 :: 2 * n + 2] = yy.sum(axis=2)
    return G.reshape(bsz, n, n), dx, dy


def _solve_or_nan(a: FloatArray, b: FloatArray) -> FloatArray:
    try:
        return np.asarray(np.linalg.solve(a, b))
    except np.linalg.LinAlgError:
        return np.full_like(b, np.nan)


def _sigma_k_complete_polished(flatp: FloatArray) -> tuple[FloatArray, BoolArray]:
    """``sigma_k`` of complete 2-D frameworks with raw rows: dense, then polished to rounding.

    The dense ``eigvalsh`` of ``R^T R`` (as :func:`_sigma_k_complete_dense`) has an absolute
    error of a few ``eps lambda_max``: relative ``eps lambda_max / lambda_4``, ``1e-13`` for the
    env's elongated frameworks, ``1e-9`` for near-collinear ones. Where that bound is below
    ``1e-10`` (``reliable``), one step of inverse iteration from the dense eigenvalue,
    ``(R^T R - lambda I) z = b``, and the Rayleigh quotient of ``z`` in the edge form
    (:func:`_rayleigh_complete`) recover ``lambda_4`` to the rounding of the rows, as the
    Laguerre route does, so that a framework gets the same ``sigma_k`` (to about ``1e-13``)
    alone or in a batch. (The trivial motions in ``z`` are damped by that bound against
    ``lambda_4``'s eigenvector, so they do not bias the quotient.) A second step (Rayleigh
    quotient iteration) where the dense eigenvalue was off by more than ``1e-12``. Elsewhere
    the plain dense value, with the exact 0 of collinear frameworks.

    Returns
    -------
    sigma : ndarray of shape (B,)
    reliable : ndarray of shape (B,)
        Polished (else plain dense).
    """
    bsz, v, _ = flatp.shape
    n = 2 * v
    G, dx, dy = _gram_complete_2d(flatp)  # differences only: no centring needed
    lam = np.linalg.eigvalsh(G)
    lam4, lam_max = lam[:, 3], lam[:, -1]
    reliable = 4.0 * _EPS * lam_max <= 1e-10 * lam4
    if not reliable.all():
        out = np.sqrt(np.maximum(lam4, 0.0))
        # Collinear points give sqrt of rounding (~ sqrt(eps) sigma_1) instead of 0 (as the
        # dense route: the flatness test only where sigma_k is that small)
        suspect = out <= 1e-6 * np.sqrt(np.maximum(lam_max, 0.0))
        if suspect.any():
            c = flatp - flatp.mean(axis=1, keepdims=True)
            out[suspect & _is_flat(c)] = 0.0
        if reliable.any():
            idx = np.flatnonzero(reliable)
            out[idx], reliable[idx] = _sigma_k_complete_polished(flatp[idx])
        return out, reliable
    G.reshape(bsz, n * n)[:, :: n + 1] -= lam4[:, None]  # G - lambda I
    try:
        z = np.asarray(np.linalg.solve(G, _probe_vector(n))[:, :, 0], dtype=np.float64)
    except np.linalg.LinAlgError:  # an exactly singular shift: those keep the dense value
        if bsz == 1:
            return np.sqrt(np.maximum(lam4, 0.0)), np.zeros(1, dtype=bool)
        pieces = [_sigma_k_complete_polished(flatp[b : b + 1]) for b in range(bsz)]
        return np.concatenate([q[0] for q in pieces]), np.concatenate([q[1] for q in pieces])
    rho = _rayleigh_complete(dx, dy, z)
    if not (np.abs(rho - lam4) <= 1e-12 * rho).all():  # also catches NaN
        again = ~(np.abs(rho - lam4) <= 1e-12 * rho)
        reliable &= np.isfinite(rho)
        rho = np.where(reliable, rho, lam4)
        again &= reliable
        if again.any():
            # Rayleigh quotient iteration: shift to rho and solve again
            idx = np.flatnonzero(again)
            A = G[idx]
            A.reshape(idx.size, n * n)[:, :: n + 1] -= (rho[idx] - lam4[idx])[:, None]
            zi = z[idx] / np.linalg.norm(z[idx], axis=1)[:, None]
            try:
                zi = np.linalg.solve(A, zi[:, :, None])[:, :, 0]
            except np.linalg.LinAlgError:  # rho is an eigenvalue to rounding: keep those
                zi = np.stack([_solve_or_nan(A[b], zi[b]) for b in range(idx.size)])
            r2 = _rayleigh_complete(dx[idx], dy[idx], zi)
            fine = np.isfinite(r2)
            rho[idx[fine]] = r2[fine]
    return np.sqrt(np.maximum(rho, 0.0)), reliable


def _laguerre_sigma(flatp: FloatArray, nj: int = 3) -> tuple[FloatArray, BoolArray]:
    """``sigma_k`` of frameworks ``(B, V, 2)`` by :func:`_laguerre_lambda4`, in blocks.

    ``nj`` poles are kept in ``Phi``: 3 suffice unless ``lambda_4`` lies above the fourth
    smallest pole (about 1 framework in 2000 at 21 vertices) or a pole cluster straddles ``J``
    (symmetric frameworks); those fail the certificate at that pole and are redone with 6,
    always enough by interlacing (``lambda_4 <= d_(7)``).

    Returns
    -------
    sigma : ndarray of shape (B,)
    ok : ndarray of shape (B,)
        Converged; False (``sigma`` NaN) for (nearly) flat frameworks (minor/major scatter at
        most ``_LAGUERRE_FLAT_RTOL``), coincident points, and those that did not converge.
    """
    bsz, v, _ = flatp.shape
    out = np.full(bsz, np.nan)
    conv = np.zeros(bsz, dtype=bool)
    eligible = np.zeros(bsz, dtype=bool)
    for c0 in range(0, bsz, _LAGUERRE_BLOCK):
        blk = slice(c0, c0 + _LAGUERRE_BLOCK)
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            s = _laguerre_setup(flatp[blk], nj)
        ok = (s.scale > 0.0) & (s.flatness > _LAGUERRE_FLAT_RTOL)
        eligible[blk] = ok
        idx = c0 + np.flatnonzero(ok)
        if not ok.all():
            s = s.take(idx - c0)
        lam, conv[idx] = _laguerre_lambda4(s, v)
        out[idx] = s.scale * np.sqrt(np.maximum(lam, 0.0))
    redo = np.flatnonzero(eligible & ~conv)
    if nj < 6 and redo.size:
        out[redo], conv[redo] = _laguerre_sigma(flatp[redo], 6)
    return out, conv


def _sigma_k_complete_2d(flatp: FloatArray) -> FloatArray:
    """``sigma_k`` of complete 2-D frameworks ``(B, V, 2)``, raw rows, ``V >= 11``.

    Method: on the complement of the trivial motions (translations, rotation) the Gram matrix
    ``R^T R`` equals ``A = blockdiag(D_i) + U K U^T`` with ``2 x 2`` blocks
    ``D_i = |V| p_i p_i^T + T`` and a positive rank-3 term (:func:`_laguerre_constants`), and
    ``sigma_k^2 = lambda_4`` is the smallest eigenvalue of that constrained problem. Its
    characteristic polynomial is real-rooted; :func:`_laguerre_lambda4` runs Laguerre's
    iteration on it from the smallest pole ``d_min <= lambda_4``, which climbs monotonically
    and cubically to the smallest root (3 to 4 evaluations for 21 vertices). Each evaluation
    (:func:`_laguerre_eval`) gets ``tr R(x)``, ``tr R(x)^2`` of the resolvent from a secular
    elimination onto a ``6 x 6`` and a ``3 x 3`` positive definite matrix, ``O(|V|)`` a framework
    and vectorised over the batch, and certifies ``x < lambda_4`` by their inertia, so the
    iteration cannot settle on another eigenvalue. Batches below ``_LAGUERRE_MIN_BATCH`` take
    the polished dense route (:func:`_sigma_k_complete_polished`), fewer numpy calls, equal to
    rounding, and the Laguerre route where the dense eigenvalue is too inaccurate to polish.
    Frameworks neither resolves (nearly collinear, degenerate) keep the dense value, and those
    with non-finite points the plain dense route: the result of every framework is the same, to
    rounding, alone or in any batch.
    """
    bsz = flatp.shape[0]
    if not np.isfinite(flatp).all():
        finite = np.isfinite(flatp).all(axis=(1, 2))
        out = np.empty(bsz)
        out[~finite] = _sigma_k_complete_dense(flatp[~finite], False)
        if finite.any():
            out[finite] = _sigma_k_complete_2d(flatp[finite])
        return out
    if bsz < _LAGUERRE_MIN_BATCH:
        out, reliable = _sigma_k_complete_polished(flatp)
        if not reliable.all():
            redo = np.flatnonzero(~reliable)
            sig, conv = _laguerre_sigma(flatp[redo])
            out[redo[conv]] = sig[conv]
        return out
    out, conv = _laguerre_sigma(flatp)
    if not conv.all():
        bad = np.flatnonzero(~conv)
        out[bad] = _sigma_k_complete_polished(flatp[bad])[0]
    return out


def sigma_k_batch_np(points: FloatArray, *, unit_rows: bool = False) -> FloatArray:
    """Exact ``sigma_k`` of the complete framework on ``points``, batched over leading axes.

    ``k = d N - d (d + 1) / 2`` (``2N - 3`` in 2-D), the smallest non-trivial singular value
    of the rigidity matrix ``R``; ``sigma_k^2`` is the ``(d (d + 1) / 2 + 1)``-th smallest
    eigenvalue of ``R^T R``. Zero when the framework is not infinitesimally rigid (collinear
    points in 2-D) and for fewer than two vertices. Beyond 32 vertices :func:`sigma_k_exact_np`
    (the ``O(N)`` secular bisection for raw rows). Up to 32: in 2-D with raw rows and at least
    11 vertices the ``O(N)`` Laguerre route of :func:`_sigma_k_complete_2d` (polished dense for
    small batches), accurate to about ``1e-14`` relative where the dense ``eigvalsh`` of
    ``R^T R`` loses ``eps lambda_max / lambda_k`` (``1e-13`` for elongated frameworks, ``1e-9``
    for near-collinear ones); otherwise that plain ``eigvalsh``. Every framework gets the same
    result, to rounding, alone or in any batch.

    Parameters
    ----------
    points : ndarray of shape (..., N, d)

    Returns
    -------
    sigma_k : ndarray of shape (...)

    Examples
    --------
    >>> tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    >>> bool(sigma_k_batch_np(tri) > 0), float(sigma_k_batch_np(tri[:, :1] * [[1.0, 0.0]]))
    (True, 0.0)
    """
    p = np.asarray(points, dtype=np.float64)
    *batch, v, d = p.shape
    if v < 2:
        return np.zeros(batch)
    if v > _DENSE_MAX_VERTICES:
        return sigma_k_exact_np(p, None, unit_rows=unit_rows)
    flatp = p.reshape(-1, v, d)
    if d == 2 and not unit_rows and v >= _LAGUERRE_MIN_VERTICES:
        # the env's pruned reward framework (up to K = 20 measurements and the target)
        return np.asarray(_sigma_k_complete_2d(flatp).reshape(batch))
    return np.asarray(_sigma_k_complete_dense(flatp, unit_rows).reshape(batch))
