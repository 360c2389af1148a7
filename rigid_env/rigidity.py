"""Rigidity of a framework: rigidity matrix, its smallest non-trivial singular value, pruning.

Numpy only; nothing here knows about environments (method.md section 3).

A *framework* is a set of vertices ``p_i`` in ``R^d`` joined by edges ``(i, j)``. Its rigidity
matrix ``R`` (``m x n``, ``m = |E|``, ``n = d |V|``) holds, in the row of edge ``(i, j)``, the
row vector ``r_ij = (p_i - p_j)^T`` in vertex ``i``'s columns and ``-r_ij`` in vertex ``j``'s
(``r_ij / ||r_ij||`` with unit rows). The objective of the planners is

``sigma_k(R)``,  ``k = d |V| - d (d + 1) / 2``  (``2 |V| - 3`` in 2-D),

the smallest non-trivial singular value: zero exactly when the framework is not infinitesimally
rigid, and ``sigma_k^2 = lambda_{t + 1}(R^T R)`` with ``t = d (d + 1) / 2`` trivial motions.

Solvers
-------
* :func:`sigma_k_svd` - ``numpy.linalg.svd`` of the dense ``R`` (the paper's "Full SVD"; the
  honest reference, deliberately not sped up).
* :func:`randomized_svd` / :func:`sigma_k_randomized` - Halko, Martinsson & Tropp (2011),
  Algorithm 4.1 (+ 4.4 power iterations) and 5.1, sketch size ``p = min(2k, n)``.
* :func:`sigma_k_exact` - exact and fast: for the complete edge set with raw rows the Gram matrix
  is ``R^T R = blockdiag(D_i) - U C U^T`` with ``2 x 2`` blocks ``D_i`` and a rank-8 term
  (:func:`complete_gram_factors`), and ``lambda_{t+1}`` is found by bisection on an eigenvalue
  count from Sylvester's law of inertia (Haynsworth), ``O(|V|)`` per framework and iteration;
  other edge sets and unit rows use a dense ``eigvalsh`` of ``R^T R`` with the trivial motions
  deflated.
* :func:`rigid_env.rigidity_batch.sigma_k_batch` - the env's reward (its own module): complete
  edges, many frameworks at once.
* :func:`smooth_update` - the first-order (smooth SVD) update of Dieci & Eirola (1999),
  ``sigma_k(alpha) ~ sigma_k(alpha_0) + u_k^T (R(alpha) - R(alpha_0)) v_k``, touching only the
  rows of edges at the moved vertices.

Pruning
-------
:class:`PruningQueue` keeps the ``K`` highest-priority vertices in a heap; :func:`top_k` is a
vectorised selection that keeps exactly the same set (same total order: priority first, ties to
the more recent measurement, i.e. the larger index).

References
----------
.. [1] H. Lee and J. Seo, "Reducing Computational Complexity of Rigidity-Based UAV Trajectory
   Optimization for Real-Time Cooperative Target Localization", arXiv 2502.11278.
.. [2] N. Halko, P. G. Martinsson and J. A. Tropp, "Finding structure with randomness:
   probabilistic algorithms for constructing approximate matrix decompositions", SIAM Review
   53(2), 2011.
.. [3] L. Dieci and T. Eirola, "On smooth decompositions of matrices", SIAM J. Matrix Anal.
   Appl. 20(3), 1999.
.. [4] E. V. Haynsworth, "Determination of the inertia of a partitioned Hermitian matrix",
   Linear Algebra Appl. 1, 1968.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from rigid_env._types import BoolArray, FloatArray, IntArray

__all__ = [
    "ComplexGramFactors",
    "PruningQueue",
    "complete_edges",
    "complete_gram_factors",
    "edge_rows",
    "exact_triplet",
    "gram",
    "gram_complete",
    "incident_edges",
    "left_vector_rows",
    "num_trivial_and_k",
    "randomized_svd",
    "rigidity_matrix",
    "sigma_k_exact",
    "sigma_k_randomized",
    "sigma_k_sparse_batch",
    "sigma_k_svd",
    "smooth_update",
    "sparse_edges",
    "svd_triplet",
    "top_k",
    "trivial_dof",
    "trivial_motions",
]

# Frameworks with at most this many vertices go to the dense eigvalsh route of sigma_k_exact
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
# Basics: dimensions, edges, rows, matrices
# ---------------------------------------------------------------------------------------------


def trivial_dof(d: int) -> int:
    """Number of trivial motions of a framework in ``d`` dimensions: ``d (d + 1) / 2``."""
    return d * (d + 1) // 2


def num_trivial_and_k(num_vertices: int, d: int) -> tuple[int, int]:
    """``(t, k)``: trivial motions and the index of the objective singular value.

    ``k = d |V| - t`` for ``|V| >= d``; for smaller frameworks (a single edge in 2-D, say) the
    number of non-trivial motions is smaller and ``k`` is the rank a generic framework has,
    ``|V| (|V| - 1) / 2`` edges' worth.

    >>> num_trivial_and_k(3, 2)
    (3, 3)
    >>> num_trivial_and_k(2, 2)
    (3, 1)
    """
    t = trivial_dof(d)
    if num_vertices < 1:
        raise ValueError(f"num_vertices must be >= 1, got {num_vertices}")
    # A generic framework on |V| <= d vertices spans a (|V|-1)-simplex: its rank is the number
    # of edges of the complete graph, |V|(|V|-1)/2 = d|V| - (trivial motions of that simplex).
    k = d * num_vertices - t if num_vertices > d else num_vertices * (num_vertices - 1) // 2
    return t, k


@lru_cache(maxsize=256)
def _complete_edges_cached(n: int) -> IntArray:
    i, j = np.triu_indices(n, 1)
    e = np.stack((i, j), axis=1).astype(np.int64)
    e.setflags(write=False)
    return e


def complete_edges(num_vertices: int) -> IntArray:
    """Every pair ``(i, j)``, ``i < j``, in row-major order, ``ndarray of shape (m, 2)``.

    The result is cached and read-only.

    >>> complete_edges(3).tolist()
    [[0, 1], [0, 2], [1, 2]]
    """
    if num_vertices < 0:
        raise ValueError(f"num_vertices must be >= 0, got {num_vertices}")
    return _complete_edges_cached(int(num_vertices))


def sparse_edges(uav: IntArray, epoch: IntArray) -> IntArray:
    """The sparse edge set of method.md section 3, ``ndarray of shape (m, 2)`` with ``i < j``.

    Edges: the target to every UAV vertex; consecutive vertices of each UAV (consecutive among
    the vertices given, ordered by epoch, so that a pruned framework stays connected); every
    pair of vertices of different UAVs in the same epoch.

    Parameters
    ----------
    uav : ndarray of shape (V,)
        UAV of each vertex; ``-1`` marks target vertices.
    epoch : ndarray of shape (V,)
        Epoch of each vertex (ignored for target vertices).

    Examples
    --------
    >>> sparse_edges(np.array([0, 1, 0, 1, -1]), np.array([0, 0, 1, 1, 0])).tolist()
    [[0, 1], [0, 2], [0, 4], [1, 3], [1, 4], [2, 3], [2, 4], [3, 4]]
    """
    uav = np.asarray(uav, dtype=np.int64)
    epoch = np.asarray(epoch, dtype=np.int64)
    if uav.shape != epoch.shape or uav.ndim != 1:
        raise ValueError(
            f"uav and epoch must be 1-D of the same length, got shapes {uav.shape} and "
            f"{epoch.shape}"
        )
    idx = np.arange(uav.shape[0])
    targets = idx[uav < 0]
    uavs = idx[uav >= 0]
    parts = []
    # target to every UAV vertex
    if targets.size and uavs.size:
        t, u = np.meshgrid(targets, uavs, indexing="ij")
        parts.append(np.stack((t.ravel(), u.ravel()), axis=1))
    # consecutive positions of each UAV
    order = uavs[np.lexsort((epoch[uavs], uav[uavs]))]
    same = uav[order[1:]] == uav[order[:-1]]
    parts.append(np.stack((order[:-1][same], order[1:][same]), axis=1))
    # same-epoch pairs of different UAVs
    ui, uj = np.triu_indices(uavs.size, 1)
    a, b = uavs[ui], uavs[uj]
    keep = (epoch[a] == epoch[b]) & (uav[a] != uav[b])
    parts.append(np.stack((a[keep], b[keep]), axis=1))
    e = np.concatenate(parts, axis=0) if parts else np.zeros((0, 2), np.int64)
    e = np.sort(e, axis=1)
    return np.unique(e, axis=0).astype(np.int64).reshape(-1, 2)


def incident_edges(edges: IntArray, vertices: IntArray | list[int]) -> IntArray:
    """Ids of the edges with an endpoint in ``vertices``, ``ndarray of shape (E,)``."""
    e = np.asarray(edges)
    mask = np.isin(e, np.asarray(vertices)).any(axis=1)
    return np.flatnonzero(mask).astype(np.int64)


def edge_rows(points: FloatArray, edges: IntArray, *, unit_rows: bool = False) -> FloatArray:
    """The row vector ``r_ij`` of every edge, ``ndarray of shape (..., m, d)``.

    ``r_ij = p_i - p_j`` (raw rows) or ``(p_i - p_j) / ||p_i - p_j||`` (unit rows; a zero-length
    edge gives a zero row). ``points`` has shape ``(..., V, d)``.
    """
    p = np.asarray(points, dtype=np.float64)
    e = np.asarray(edges)
    r = p[..., e[:, 0], :] - p[..., e[:, 1], :]
    if unit_rows:
        s = np.sqrt(np.einsum("...k,...k->...", r, r))
        r = r / np.where(s > 0.0, s, 1.0)[..., None]
    return np.asarray(r)


def rigidity_matrix(
    points: FloatArray, edges: IntArray | None = None, *, unit_rows: bool = False
) -> FloatArray:
    """The dense rigidity matrix ``R``.

    Parameters
    ----------
    points : ndarray of shape (V, d)
    edges : ndarray of shape (m, 2), optional
        Vertex pairs; default every pair (:func:`complete_edges`).
    unit_rows : bool
        Normalise each row to unit length.

    Returns
    -------
    R : ndarray of shape (m, V d)
        Row ``e = (i, j)`` holds ``r_ij`` in columns ``d i : d i + d`` and ``-r_ij`` in columns
        ``d j : d j + d``.

    Examples
    --------
    >>> rigidity_matrix(np.array([[0.0, 0.0], [3.0, 4.0]])).tolist()
    [[-3.0, -4.0, 3.0, 4.0]]
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2:
        raise ValueError(f"points must have shape (V, d), got {p.shape}")
    v, d = p.shape
    e = complete_edges(v) if edges is None else np.asarray(edges)
    r = edge_rows(p, e, unit_rows=unit_rows)
    m = e.shape[0]
    R = np.zeros((m, v, d))
    rows = np.arange(m)
    R[rows, e[:, 0]] = r
    R[rows, e[:, 1]] = -r
    return R.reshape(m, v * d)


def gram(
    points: FloatArray, edges: IntArray | None = None, *, unit_rows: bool = False
) -> FloatArray:
    """``R^T R`` assembled edge by edge without forming ``R``, ``ndarray (..., V d, V d)``.

    Block ``(i, j)`` of an edge is ``-r_ij r_ij^T``; block ``(i, i)`` sums ``r_ij r_ij^T`` over
    the edges at ``i``. ``points`` has shape ``(..., V, d)``; ``edges`` defaults to every pair.
    """
    p = np.asarray(points, dtype=np.float64)
    *batch, v, d = p.shape
    if edges is None:
        return gram_complete(p, unit_rows=unit_rows)
    e = np.asarray(edges)
    r = edge_rows(p, e, unit_rows=unit_rows)
    rr = r[..., :, None] * r[..., None, :]  # (..., m, d, d)
    blocks = np.zeros((v, v, *batch, d, d))
    rr0 = np.moveaxis(rr, -3, 0)  # (m, ..., d, d)
    blocks[e[:, 0], e[:, 1]] = -rr0
    blocks[e[:, 1], e[:, 0]] = -rr0
    diag = np.zeros((v, *batch, d, d))
    np.add.at(diag, e[:, 0], rr0)
    np.add.at(diag, e[:, 1], rr0)
    idx = np.arange(v)
    blocks[idx, idx] = diag
    blocks = np.moveaxis(blocks, (0, 1), (-4, -3))  # (..., V, V, d, d)
    return np.asarray(np.swapaxes(blocks, -3, -2).reshape(*batch, v * d, v * d))


def gram_complete(points: FloatArray, *, unit_rows: bool = False) -> FloatArray:
    """``R^T R`` of the complete framework on ``points``, assembled without forming ``R``.

    Parameters
    ----------
    points : ndarray of shape (..., N, d)
    unit_rows : bool
        Normalise each row of ``R`` to unit length (a zero-length edge gives a zero row).

    Returns
    -------
    G : ndarray of shape (..., N d, N d)
        Block ``(i, j)``, ``i != j``, is ``-e_ij e_ij^T`` with ``e_ij = p_i - p_j``; block
        ``(i, i)`` is ``sum_j e_ij e_ij^T``.
    """
    p = np.asarray(points, dtype=np.float64)
    *batch, n, d = p.shape
    e = p[..., :, None, :] - p[..., None, :, :]  # (..., N, N, d)
    outer = e[..., :, None] * e[..., None, :]  # (..., N, N, d, d)
    if unit_rows:
        s2 = np.einsum("...k,...k->...", e, e)
        outer = outer / np.where(s2 > 0.0, s2, 1.0)[..., None, None]
    blocks = -outer
    idx = np.arange(n)
    blocks[..., idx, idx, :, :] = outer.sum(axis=-3)
    return np.asarray(np.swapaxes(blocks, -3, -2).reshape(*batch, n * d, n * d))


def trivial_motions(points: FloatArray) -> FloatArray:
    """Orthonormal basis of the trivial (rigid-body) motions, ``ndarray (..., V d, t')``.

    Translations along each axis and infinitesimal rotations in each coordinate plane about
    the centroid; they lie in the null space of ``R`` for every edge set and row scaling.
    ``t' = d (d + 1) / 2`` unless the points are degenerate (all coincident: translations only),
    in which case the dependent directions come back as zero columns.
    """
    p = np.asarray(points, dtype=np.float64)
    *batch, v, d = p.shape
    c = p - p.mean(axis=-2, keepdims=True)
    cols = []
    for a in range(d):
        t = np.zeros((*batch, v, d))
        t[..., a] = 1.0
        cols.append(t.reshape(*batch, v * d))
    for a in range(d):
        for b in range(a + 1, d):
            rot = np.zeros((*batch, v, d))
            rot[..., a] = -c[..., b]
            rot[..., b] = c[..., a]
            cols.append(rot.reshape(*batch, v * d))
    Z = np.stack(cols, axis=-1)
    # Orthonormalise by SVD so that a vanishing rotation (coincident points) gives a zero column
    # instead of an arbitrary one.
    Uz, sz, _ = np.linalg.svd(Z, full_matrices=False)
    keep = sz > 1e-12 * np.maximum(sz[..., :1], 1e-300)
    return np.asarray(Uz * keep[..., None, :])


# ---------------------------------------------------------------------------------------------
# Full and randomized SVD
# ---------------------------------------------------------------------------------------------


def sigma_k_svd(R: FloatArray, k: int) -> float:
    """``sigma_k`` (the ``k``-th largest singular value) by ``numpy.linalg.svd`` of ``R``.

    The paper's "Full SVD" reference: ``O(max(m, n) min(m, n)^2)``. Zero when ``R`` has fewer
    than ``k`` singular values.
    """
    s = np.linalg.svd(np.asarray(R, dtype=np.float64), compute_uv=False)
    return float(s[k - 1]) if s.shape[0] >= k else 0.0


def svd_triplet(R: FloatArray, k: int) -> tuple[float, FloatArray, FloatArray]:
    """``(sigma_k, u_k, v_k)`` by the thin ``numpy.linalg.svd`` of ``R``.

    Returns
    -------
    sigma : float
    u : ndarray of shape (m,)
    v : ndarray of shape (n,)
    """
    U, s, Vt = np.linalg.svd(np.asarray(R, dtype=np.float64), full_matrices=False)
    if s.shape[0] < k:
        m, n = R.shape
        return 0.0, np.zeros(m), np.zeros(n)
    return float(s[k - 1]), U[:, k - 1].copy(), Vt[k - 1].copy()


def randomized_svd(
    A: FloatArray,
    rank: int,
    *,
    rng: np.random.Generator,
    sketch_size: int | None = None,
    power_iterations: int = 0,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Randomized SVD of Halko, Martinsson & Tropp (2011).

    Stage A (range finder, Algorithm 4.1; Algorithm 4.4 with power iterations): ``Omega``
    Gaussian ``n x p``, ``Y = A Omega``, ``Q = qr(Y)`` (re-orthonormalised after every product
    with ``A^T`` and ``A``). Stage B (direct SVD, Algorithm 5.1): ``B = Q^T A``,
    ``B = U_tilde S V^T``, ``U = Q U_tilde``.

    Parameters
    ----------
    A : ndarray of shape (m, n)
    rank : int
        The target rank ``k`` (the paper: ``k = 2 |V| - 3``); the default sketch is
        ``p = min(2 k, n)``.
    rng : numpy.random.Generator
        Source of ``Omega``.
    sketch_size : int, optional
        ``p``; default ``min(2 rank, n)``.
    power_iterations : int
        ``q`` of Algorithm 4.4 (``Y = (A A^T)^q A Omega``), default 0 as in the paper.

    Returns
    -------
    U : ndarray of shape (m, r)
    s : ndarray of shape (r,)
        Descending; ``r = min(p, m, n)``.
    Vt : ndarray of shape (r, n)

    Notes
    -----
    When ``rank(A) <= p`` the sketch spans the whole range of ``A`` and the result is exact up
    to rounding. For rigidity matrices ``rank(R) = k``, so the paper's ``p = min(2k, n)``
    (``= n`` once ``|V| >= 3``) is exact: the method then costs as much as a full SVD.

    Examples
    --------
    >>> A = np.arange(12.0).reshape(4, 3)
    >>> s = randomized_svd(A, 2, rng=np.random.default_rng(0))[1]
    >>> np.allclose(s, np.linalg.svd(A, compute_uv=False))
    True
    """
    A = np.asarray(A, dtype=np.float64)
    if A.ndim != 2:
        raise ValueError(f"A must be a 2-D matrix, got shape {A.shape}")
    n = A.shape[1]
    if rank < 1:
        raise ValueError(f"rank must be >= 1, got {rank}")
    p = min(2 * rank, n) if sketch_size is None else int(sketch_size)
    if not 1 <= p <= n:
        raise ValueError(f"sketch_size must lie in [1, n={n}], got {sketch_size}")
    if power_iterations < 0:
        raise ValueError(f"power_iterations must be >= 0, got {power_iterations}")
    Omega = rng.standard_normal((n, p))
    Q, _ = np.linalg.qr(A @ Omega)
    for _ in range(power_iterations):
        W, _ = np.linalg.qr(A.T @ Q)
        Q, _ = np.linalg.qr(A @ W)
    B = Q.T @ A
    Ub, s, Vt = np.linalg.svd(B, full_matrices=False)
    return Q @ Ub, s, Vt


def sigma_k_randomized(
    R: FloatArray,
    k: int,
    *,
    rng: np.random.Generator,
    sketch_size: int | None = None,
    power_iterations: int = 0,
) -> float:
    """``sigma_k`` from :func:`randomized_svd` with target rank ``k``; 0 if ``p < k``."""
    s = randomized_svd(R, k, rng=rng, sketch_size=sketch_size, power_iterations=power_iterations)[1]
    return float(s[k - 1]) if s.shape[0] >= k else 0.0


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


def sigma_k_exact(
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


def exact_triplet(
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


def left_vector_rows(
    points: FloatArray,
    edges: IntArray,
    v: FloatArray,
    sigma: float,
    *,
    unit_rows: bool = False,
) -> FloatArray:
    """Entries of ``u_k = R v_k / sigma_k`` on the given edges only, ``ndarray (E,)``.

    ``(R v)_e = r_e . (v_i - v_j)`` for edge ``e = (i, j)``: ``O(E)`` without forming ``R``.
    """
    p = np.asarray(points, dtype=np.float64)
    vv = np.asarray(v).reshape(p.shape)
    e = np.asarray(edges)
    r = edge_rows(p, e, unit_rows=unit_rows)
    Rv = np.einsum("ek,ek->e", r, vv[e[:, 0]] - vv[e[:, 1]])
    return np.asarray(Rv / sigma) if sigma > 0.0 else np.zeros(e.shape[0])


def sigma_k_sparse_batch(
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
# Smooth SVD update
# ---------------------------------------------------------------------------------------------


def smooth_update(
    sigma0: float,
    u: FloatArray,
    v: FloatArray,
    edges: IntArray,
    points0: FloatArray,
    points: FloatArray,
    *,
    unit_rows: bool = False,
) -> FloatArray:
    """First-order (smooth SVD) estimate of ``sigma_k`` after moving some vertices.

    ``sigma_k(alpha) ~ sigma_k(alpha_0) + u_k^T (R(alpha) - R(alpha_0)) v_k`` (Dieci & Eirola
    1999; the paper's eq. for ``sigma_dot_j``), with ``R(alpha) - R(alpha_0)`` non-zero only in
    the rows of edges at a moved vertex: pass exactly those edges (:func:`incident_edges`) and
    their entries of ``u_k``. Row ``e = (i, j)`` contributes
    ``u_e (r_e(alpha) - r_e(alpha_0)) . (v_i - v_j)``, so the cost is ``O(E d)`` per candidate,
    ``O(|V|)`` for the complete edge set.

    Parameters
    ----------
    sigma0 : float
        ``sigma_k`` at the reference framework.
    u : ndarray of shape (E,)
        Entries of the left singular vector ``u_k`` on ``edges``.
    v : ndarray of shape (V d,)
        The right singular vector ``v_k``.
    edges : ndarray of shape (E, 2)
        The edges whose rows change.
    points0 : ndarray of shape (V, d)
        Reference framework.
    points : ndarray of shape (..., V, d)
        Candidate frameworks (only the moved vertices need differ).
    unit_rows : bool

    Returns
    -------
    sigma : ndarray of shape (...)
    """
    p0 = np.asarray(points0, dtype=np.float64)
    vv = np.asarray(v, dtype=np.float64).reshape(p0.shape)
    e = np.asarray(edges)
    dv = vv[e[:, 0]] - vv[e[:, 1]]  # (E, d)
    r0 = edge_rows(p0, e, unit_rows=unit_rows)
    r = edge_rows(points, e, unit_rows=unit_rows)
    delta = np.einsum("...ek,ek,e->...", r - r0, dv, np.asarray(u, dtype=np.float64))
    return np.asarray(sigma0 + delta)


# ---------------------------------------------------------------------------------------------
# Vertex pruning
# ---------------------------------------------------------------------------------------------


class PruningQueue:
    """Keep the ``K`` highest-priority items (vertex pruning, method.md section 3).

    A min-heap of ``(priority, index)`` of size at most ``K``: a new item replaces the root
    (the lowest priority kept) when its key is larger, so a push costs ``O(log K)``. Keys are
    compared lexicographically, so among equal priorities the **larger index wins**: with
    chronological indices, ties go to the more recent measurement. Indices must be distinct.

    Parameters
    ----------
    k : int
        Capacity ``K >= 1``.

    Examples
    --------
    >>> q = PruningQueue(2)
    >>> for i, prio in enumerate([-60.0, -50.0, -70.0, -50.0]):
    ...     q.push(prio, i)
    >>> q.indices().tolist()
    [1, 3]
    """

    __slots__ = ("_heap", "k")

    def __init__(self, k: int) -> None:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ValueError(f"k must be an integer >= 1, got {k!r}")
        self.k = int(k)
        self._heap: list[tuple[float, int]] = []

    def __len__(self) -> int:
        return len(self._heap)

    def clear(self) -> None:
        """Remove every item."""
        self._heap.clear()

    def push(self, priority: float, index: int) -> None:
        """Offer one item; it is kept if it is among the ``K`` highest keys so far."""
        key = (float(priority), int(index))
        if len(self._heap) < self.k:
            heapq.heappush(self._heap, key)
        elif key > self._heap[0]:
            heapq.heapreplace(self._heap, key)

    def push_many(self, priorities: FloatArray, indices: IntArray) -> None:
        """Offer several items, in order."""
        pairs = zip(np.asarray(priorities).tolist(), np.asarray(indices).tolist(), strict=True)
        for pr, ix in pairs:
            self.push(pr, ix)

    def indices(self) -> IntArray:
        """Indices kept, ascending (chronological), ``ndarray of shape (min(K, pushed),)``."""
        return np.sort(np.fromiter((i for _, i in self._heap), np.int64, len(self._heap)))


def top_k(priorities: FloatArray, k: int) -> IntArray:
    """Indices of the ``k`` highest priorities along the last axis, ascending.

    The same total order as :class:`PruningQueue` (priority, then index: ties go to the larger
    index, the more recent measurement), so it keeps exactly the set the heap keeps after
    pushing ``0, 1, ..., N - 1`` in any order. Batched over leading axes.

    Parameters
    ----------
    priorities : ndarray of shape (..., N)
    k : int
        ``K >= 1``; with ``K >= N`` every index is kept.

    Returns
    -------
    idx : ndarray of shape (..., min(K, N))

    Examples
    --------
    >>> top_k(np.array([-60.0, -50.0, -70.0, -50.0]), 2).tolist()
    [1, 3]
    """
    pr = np.asarray(priorities, dtype=np.float64)
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"k must be an integer >= 1, got {k!r}")
    n = pr.shape[-1]
    if k >= n:
        return np.broadcast_to(np.arange(n, dtype=np.int64), pr.shape).copy()
    # Reverse the axis so that a stable sort on -priority puts, among equal priorities, the
    # larger original index first.
    rev = np.argsort(-pr[..., ::-1], axis=-1, kind="stable")[..., :k]
    return np.sort(n - 1 - rev, axis=-1).astype(np.int64)
