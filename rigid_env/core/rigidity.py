"""Rigidity of a framework: rigidity matrix, its smallest non-trivial singular value, pruning.

Numpy, plus the numba kernels of :mod:`rigid_env.core.kernels.rigidity` for the exact solver;
nothing here knows about environments (method.md section 3).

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
* :func:`sigma_k_exact`, :func:`sigma_k_batch` (the env's reward), :func:`sigma_k_sizes`,
  :func:`sigma_k_sparse_batch`, :func:`exact_triplet` - thin wrappers over the one exact solver,
  the numba kernels of :mod:`rigid_env.core.kernels.rigidity`: complete edges with raw rows by
  Laguerre's iteration on the constrained Gram matrix, certified by inertia counts
  (``O(|V|)`` per evaluation); other edge sets, unit rows and small frameworks by a dense
  deflated ``eigh`` of ``R^T R``.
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
from functools import lru_cache

import numpy as np

from rigid_env._types import FloatArray, IntArray
from rigid_env.core.kernels import rigidity as _kr

__all__ = [
    "PruningQueue",
    "complete_edges",
    "edge_rows",
    "exact_triplet",
    "gram",
    "gram_complete",
    "incident_edges",
    "left_vector_rows",
    "num_trivial_and_k",
    "randomized_svd",
    "rigidity_matrix",
    "sigma_k_batch",
    "sigma_k_exact",
    "sigma_k_randomized",
    "sigma_k_sizes",
    "sigma_k_sparse_batch",
    "sigma_k_svd",
    "smooth_update",
    "sparse_edges",
    "svd_triplet",
    "top_k",
    "trivial_dof",
    "trivial_motions",
]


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
# The exact solver (numba kernels, rigid_env/core/kernels/rigidity.py)
# ---------------------------------------------------------------------------------------------

_NO_EDGES = np.zeros((0, 2), dtype=np.int64)


def _points_2d(points: FloatArray) -> tuple[FloatArray, list[int], int]:
    p = np.ascontiguousarray(points, dtype=np.float64)
    *batch, v, d = p.shape
    if d != 2:
        raise ValueError(f"the exact solver is 2-D: points must be (..., V, 2), got {p.shape}")
    return p.reshape(-1, v, 2), batch, v


def sigma_k_exact(
    points: FloatArray, edges: IntArray | None = None, *, unit_rows: bool = False
) -> FloatArray:
    """Exact ``sigma_k`` of 2-D frameworks, batched over the leading axes.

    The one exact solver (:mod:`rigid_env.core.kernels.rigidity`): complete edges (``edges=None``)
    with raw rows and at least 11 vertices by Laguerre's iteration certified by inertia counts
    (``O(|V|)`` per iteration), everything else by a dense deflated ``eigvalsh`` of ``R^T R``.

    Parameters
    ----------
    points : ndarray of shape (..., V, 2)
    edges : ndarray of shape (m, 2), optional
        Default: every pair.
    unit_rows : bool

    Returns
    -------
    sigma_k : ndarray of shape (...)
    """
    if edges is None:
        return sigma_k_batch(points, unit_rows=unit_rows)
    flatp, batch, _ = _points_2d(points)
    e = np.ascontiguousarray(edges, dtype=np.int64).reshape(-1, 2)
    out = np.array([_kr.sigma_k_dense(q, e, False, bool(unit_rows)) for q in flatp])
    return np.asarray(out.reshape(batch))


def sigma_k_batch(points: FloatArray, *, unit_rows: bool = False) -> FloatArray:
    """Exact ``sigma_k`` of the complete framework on ``points``, batched over leading axes.

    ``k = 2N - 3``; zero when the framework is not infinitesimally rigid (collinear points)
    and for fewer than two vertices. The env's reward (:func:`sigma_k_exact` with complete
    edges). Threads over frameworks (``numba.prange``); every framework's value is bit-identical
    alone, in any batch and for any thread count.

    Parameters
    ----------
    points : ndarray of shape (..., N, 2)
    unit_rows : bool

    Returns
    -------
    sigma_k : ndarray of shape (...)

    Examples
    --------
    >>> tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    >>> bool(sigma_k_batch(tri) > 0), float(sigma_k_batch(tri[:, :1] * [[1.0, 0.0]]))
    (True, 0.0)
    """
    flatp, batch, _ = _points_2d(points)
    if flatp.shape[0] == 1:  # one framework: skip the thread pool
        out = np.array([_kr.sigma_k_one(flatp[0], bool(unit_rows))])
    else:
        out = _kr.sigma_k_batch_kernel(flatp, bool(unit_rows))
    return np.asarray(out.reshape(batch))


def sigma_k_sizes(points: FloatArray, sizes: IntArray, *, unit_rows: bool = False) -> FloatArray:
    """Exact ``sigma_k`` of complete frameworks of different sizes in one call.

    Parameters
    ----------
    points : ndarray of shape (B, Vmax, 2)
        Framework ``b`` is ``points[b, :sizes[b]]``.
    sizes : ndarray of shape (B,)
        Valid vertices of each framework.
    unit_rows : bool

    Returns
    -------
    sigma_k : ndarray of shape (B,)
        Bit-identical to :func:`sigma_k_batch` of each framework alone.
    """
    p = np.ascontiguousarray(points, dtype=np.float64)
    s = np.ascontiguousarray(sizes, dtype=np.int64)
    if p.ndim != 3 or p.shape[2] != 2 or s.shape != (p.shape[0],):
        raise ValueError(f"need points (B, Vmax, 2) and sizes (B,), got {p.shape}, {s.shape}")
    if s.size and (s.min() < 0 or s.max() > p.shape[1]):
        raise ValueError(f"sizes must lie in [0, {p.shape[1]}]")
    return np.asarray(_kr.sigma_k_sizes(p, s, bool(unit_rows)))


def exact_triplet(
    points: FloatArray, edges: IntArray | None = None, *, unit_rows: bool = False
) -> tuple[float, FloatArray]:
    """``(sigma_k, v_k)``: the exact objective and its right singular vector.

    ``v_k`` is the eigenvector of ``R^T R`` for ``sigma_k^2`` (orthogonal to the trivial
    motions). Complete edges with raw rows: from the Laguerre route's secular elimination at
    the root, checked by its residual (``O(|V|)``); otherwise, or if the residual is poor, a
    dense ``eigh`` (:func:`rigid_env.core.kernels.rigidity.sigma_triplet`).

    Parameters
    ----------
    points : ndarray of shape (V, 2)

    Returns
    -------
    sigma : float
    v : ndarray of shape (2V,)
        Unit norm; the matching left vector is ``u = R v / sigma`` (:func:`left_vector_rows`).
    """
    p = np.ascontiguousarray(points, dtype=np.float64)
    e = _NO_EDGES if edges is None else np.ascontiguousarray(edges, dtype=np.int64)
    sigma, vec = _kr.sigma_triplet(p, e, edges is None, bool(unit_rows))
    return float(sigma), vec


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
    points : ndarray of shape (..., V, 2)
    meta : ndarray of shape (..., V, 2)
        ``(uav, epoch)`` of every vertex; ``uav = -1`` marks the target vertex.

    Returns
    -------
    sigma_k : ndarray of shape (...)
        The dense route of the exact solver per framework (the edge set differs between
        frameworks).
    """
    p = np.asarray(points, dtype=np.float64)
    mt = np.asarray(meta, dtype=np.int64)
    *batch, v, _ = p.shape
    if mt.shape != (*batch, v, 2):
        raise ValueError(f"meta must have shape {(*batch, v, 2)}, got {mt.shape}")
    fp, fm = _points_2d(p)[0], mt.reshape(-1, v, 2)
    out = np.array(
        [
            _kr.sigma_k_dense(fp[b], sparse_edges(fm[b, :, 0], fm[b, :, 1]), False, bool(unit_rows))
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
