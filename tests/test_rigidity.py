"""Rigidity kernels: hand cases, invariances, and every fast path against numpy.linalg.svd."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from oracle_rigidity import (
    _coupling,
    _laguerre_sigma,
    _sigma_k_complete_polished,
    complete_gram_factors,
    exact_triplet_np,
    sigma_k_batch_np,
    sigma_k_exact_np,
)

from rigid_env.core.rigidity import (
    PruningQueue,
    complete_edges,
    exact_triplet,
    gram,
    gram_complete,
    incident_edges,
    left_vector_rows,
    num_trivial_and_k,
    randomized_svd,
    rigidity_matrix,
    sigma_k_batch,
    sigma_k_exact,
    sigma_k_randomized,
    sigma_k_sizes,
    sigma_k_sparse_batch,
    sigma_k_svd,
    smooth_update,
    sparse_edges,
    svd_triplet,
    top_k,
    trivial_motions,
)

pytestmark = pytest.mark.usefixtures("one_blas_thread")


# Tolerance of the exact solvers against numpy.linalg.svd: both are backward stable, so their
# sigma_k agree to a few ulps of sigma_1; relative to sigma_k that is eps * sigma_1 / sigma_k.
REL = 1e-9


def svd_ref(points: np.ndarray, edges: np.ndarray | None = None, unit_rows: bool = False) -> float:
    v, d = points.shape
    return sigma_k_svd(
        rigidity_matrix(points, edges, unit_rows=unit_rows), num_trivial_and_k(v, d)[1]
    )


def random_points(rng: np.random.Generator, v: int, *, flat: float = 1.0) -> np.ndarray:
    p = rng.standard_normal((v, 2)) * rng.uniform(1.0, 300.0) + rng.uniform(-500.0, 500.0, 2)
    p[:, 1] *= flat
    return p


points_strategy = st.builds(
    lambda seed, v, flat: random_points(np.random.default_rng(seed), v, flat=flat),
    st.integers(0, 2**32 - 1),
    st.integers(3, 40),
    st.sampled_from([1.0, 0.3, 1e-3]),
)


# --------------------------------------------------------------------------------- hand cases


def test_triangle_rank_2v_minus_3() -> None:
    tri = np.array([[0.0, 0.0], [4.0, 0.0], [1.0, 3.0]])
    R = rigidity_matrix(tri)
    assert R.shape == (3, 6)
    assert np.linalg.matrix_rank(R) == 2 * 3 - 3
    assert svd_ref(tri) > 0.0
    assert float(sigma_k_exact(tri)) == pytest.approx(svd_ref(tri), rel=REL)


def test_rigidity_matrix_rows() -> None:
    p = np.array([[0.0, 0.0], [3.0, 4.0], [1.0, 1.0]])
    R = rigidity_matrix(p, np.array([[0, 1]]))
    np.testing.assert_allclose(R, [[-3.0, -4.0, 3.0, 4.0, 0.0, 0.0]])
    Ru = rigidity_matrix(p, np.array([[0, 1]]), unit_rows=True)
    np.testing.assert_allclose(Ru, [[-0.6, -0.8, 0.6, 0.8, 0.0, 0.0]])


@pytest.mark.parametrize("v", [3, 5, 20, 40], ids=lambda v: f"V{v}")
@pytest.mark.parametrize("unit_rows", [False, True], ids=["raw", "unit"])
def test_collinear_sigma_k_zero(v: int, unit_rows: bool) -> None:
    t = np.linspace(-40.0, 70.0, v)
    p = np.stack((t, 0.5 * t + 3.0), axis=1)
    scale = np.abs(p).max()
    atol = 1e-9 * (scale if not unit_rows else 1.0)
    assert svd_ref(p, unit_rows=unit_rows) == pytest.approx(0.0, abs=atol)
    assert float(sigma_k_exact(p, unit_rows=unit_rows)) == pytest.approx(0.0, abs=atol)
    assert float(sigma_k_batch(p, unit_rows=unit_rows)) == pytest.approx(0.0, abs=atol)
    # and on the sparse edge set
    e = sparse_edges(np.r_[np.arange(v - 1) % 2, -1], np.r_[np.arange(v - 1) // 2, 0])
    assert float(sigma_k_exact(p, e, unit_rows=unit_rows)) == pytest.approx(0.0, abs=atol)


def test_two_vertices_single_edge() -> None:
    p = np.array([[0.0, 0.0], [3.0, 4.0]])
    # k = 1: the one singular value of a single row (r, -r) is sqrt(2) |r|
    assert svd_ref(p) == pytest.approx(np.sqrt(2.0) * 5.0)
    assert float(sigma_k_batch(p)) == pytest.approx(np.sqrt(2.0) * 5.0)


@settings(max_examples=25, deadline=None)
@given(points_strategy, st.floats(-np.pi, np.pi), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3))
def test_invariant_under_rotation_translation(p: np.ndarray, th: float, tx: float, ty: float):
    Rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    q = p @ Rot.T + [tx, ty]
    for unit_rows in (False, True):
        a, b = sigma_k_exact(p, unit_rows=unit_rows), sigma_k_exact(q, unit_rows=unit_rows)
        assert float(b) == pytest.approx(float(a), rel=1e-7, abs=1e-9 * np.abs(p).max())
    assert svd_ref(q) == pytest.approx(svd_ref(p), rel=1e-7, abs=1e-9 * np.abs(p).max())


@settings(max_examples=20, deadline=None)
@given(points_strategy, st.floats(1e-3, 1e3))
def test_linear_scaling_raw_rows_and_invariance_unit_rows(p: np.ndarray, c: float) -> None:
    base = float(sigma_k_exact(p))
    atol = 1e-9 * np.abs(p).max()
    assert float(sigma_k_exact(c * p)) == pytest.approx(c * base, rel=1e-8, abs=c * atol)
    assert svd_ref(c * p) == pytest.approx(c * svd_ref(p), rel=1e-8, abs=c * atol)
    u = float(sigma_k_exact(p, unit_rows=True))
    assert float(sigma_k_exact(c * p, unit_rows=True)) == pytest.approx(u, rel=1e-8, abs=1e-9)


# --------------------------------------------------------------------------- fast vs reference


def test_gram_assembly_matches_rtr() -> None:
    rng = np.random.default_rng(3)
    p = random_points(rng, 9)
    uav = np.r_[np.arange(8) % 2, -1]
    ep = np.r_[np.arange(8) // 2, 0]
    for edges in (None, sparse_edges(uav, ep)):
        for unit_rows in (False, True):
            R = rigidity_matrix(p, edges, unit_rows=unit_rows)
            np.testing.assert_allclose(gram(p, edges, unit_rows=unit_rows), R.T @ R, atol=1e-8)
    np.testing.assert_allclose(gram_complete(p), gram(p, complete_edges(9)), atol=1e-9)


def test_complete_gram_is_block_diagonal_minus_rank_8() -> None:
    rng = np.random.default_rng(4)
    f = complete_gram_factors(random_points(rng, 15)[None])
    C = _coupling(2)[0]
    Q, dv = f.dvecs[0], f.dvals[0]
    D = np.einsum("vca,va,vea->vce", Q, dv, Q)
    Ublk = np.einsum("vca,var->vcr", Q, f.Ut[0]).reshape(30, 8)
    G = -Ublk @ C @ Ublk.T
    for i in range(15):
        G[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] += D[i]
    np.testing.assert_allclose(G, gram_complete(f.points[0]), atol=1e-12 * np.abs(G).max())
    assert np.linalg.matrix_rank(Ublk @ C @ Ublk.T) == 8
    # trivial motions lie in the null space
    Z = trivial_motions(f.points[0])
    np.testing.assert_allclose(G @ Z, 0.0, atol=1e-10 * np.abs(G).max())


def gram_tolerance(p: np.ndarray, unit_rows: bool) -> float:
    """Absolute error allowed for sigma_k from eigenvalues of R^T R.

    The Gram route computes lambda_k = sigma_k^2 with absolute error ~ eps lambda_1, hence
    sigma_k with relative error ~ eps (sigma_1 / sigma_k)^2 / 2: that is what we allow (with a
    factor 1e3 for the dimension), on top of REL.
    """
    s = np.linalg.svd(rigidity_matrix(p, unit_rows=unit_rows), compute_uv=False)
    s1, sk = s[0], max(s[2 * p.shape[0] - 4], 1e-300)
    return 1e3 * np.finfo(float).eps * s1**2 / sk


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(points_strategy)
def test_exact_solver_matches_svd(p: np.ndarray) -> None:
    for unit_rows in (False, True):
        ref = svd_ref(p, unit_rows=unit_rows)
        got = float(sigma_k_exact(p, unit_rows=unit_rows))
        assert got == pytest.approx(ref, rel=REL, abs=gram_tolerance(p, unit_rows))


def test_exact_solver_batched_large_frameworks() -> None:
    rng = np.random.default_rng(5)
    for v in (13, 40, 80):
        pts = np.stack([random_points(rng, v, flat=f) for f in (1.0, 0.05, 1.0)])
        pts[2, 7] = pts[2, 3]  # a coincident pair: zero-length edge, repeated eigenvalues of D
        got = sigma_k_exact(pts)
        want = [svd_ref(q) for q in pts]
        np.testing.assert_allclose(got, want, rtol=REL)


def test_sparse_edges_structure_and_solver() -> None:
    uav = np.array([0, 1, 0, 1, 0, 1, -1])
    ep = np.array([0, 0, 1, 1, 2, 2, 0])
    e = sparse_edges(uav, ep)
    s = {tuple(x) for x in e.tolist()}
    assert {(i, 6) for i in range(6)} <= s  # target to every UAV vertex
    assert {(0, 2), (2, 4), (1, 3), (3, 5)} <= s  # consecutive positions
    assert {(0, 1), (2, 3), (4, 5)} <= s  # same-epoch pairs
    assert len(s) == 6 + 4 + 3
    rng = np.random.default_rng(6)
    p = random_points(rng, 7)
    for unit_rows in (False, True):
        want = svd_ref(p, e, unit_rows)
        assert float(sigma_k_exact(p, e, unit_rows=unit_rows)) == pytest.approx(want, rel=REL)
        meta = np.stack((uav, ep), axis=1)
        got = sigma_k_sparse_batch(np.stack([p, p]), np.stack([meta, meta]), unit_rows=unit_rows)
        np.testing.assert_allclose(got, [want, want], rtol=REL)


def test_randomized_exact_when_sketch_spans_the_range() -> None:
    rng = np.random.default_rng(7)
    for v in (5, 12, 30):
        p = random_points(rng, v)
        R = rigidity_matrix(p)
        k = 2 * v - 3
        ref = sigma_k_svd(R, k)
        # default p = min(2k, n) = n: the whole column space, exact up to rounding
        got = sigma_k_randomized(R, k, rng=np.random.default_rng(v))
        assert got == pytest.approx(ref, rel=1e-8)
        # p = k < n: still exact in exact arithmetic since rank(R) = k, but the range finder now
        # needs every direction of Y = R Omega, so rounding enters as eps * cond(Y) with
        # cond(Y) ~ (sigma_1 / sigma_k) cond(Omega); with sigma_1 / sigma_k < 1e3 and
        # cond(Omega) < 1e4 that is < 1e-6 relative.
        got_k = sigma_k_randomized(R, k, rng=np.random.default_rng(v), sketch_size=k)
        assert got_k == pytest.approx(ref, rel=1e-6)
        # one power iteration changes nothing when the sketch already spans the range
        got_q = sigma_k_randomized(R, k, rng=np.random.default_rng(v), power_iterations=1)
        assert got_q == pytest.approx(ref, rel=1e-8)
    # p < k: sigma_k is not in the sketch
    assert sigma_k_randomized(R, k, rng=rng, sketch_size=k - 1) == 0.0


def test_randomized_svd_low_rank_and_validation() -> None:
    rng = np.random.default_rng(8)
    A = rng.standard_normal((40, 5)) @ rng.standard_normal((5, 30))
    U, s, Vt = randomized_svd(A, 5, rng=rng)
    np.testing.assert_allclose((U * s) @ Vt, A, atol=1e-9)
    with pytest.raises(ValueError, match="sketch_size"):
        randomized_svd(A, 5, rng=rng, sketch_size=31)
    with pytest.raises(ValueError, match="power_iterations"):
        randomized_svd(A, 5, rng=rng, power_iterations=-1)
    with pytest.raises(ValueError, match="rank"):
        randomized_svd(A, 0, rng=rng)


@pytest.mark.parametrize("v", [8, 40], ids=["dense", "secular"])
def test_exact_triplet_matches_svd(v: int) -> None:
    rng = np.random.default_rng(9)
    p = random_points(rng, v)
    R = rigidity_matrix(p)
    k = 2 * v - 3
    s_ref, u_ref, v_ref = svd_triplet(R, k)
    sigma, vec = exact_triplet(p)
    assert sigma == pytest.approx(s_ref, rel=REL)
    assert abs(float(vec @ v_ref)) == pytest.approx(1.0, abs=1e-7)
    e = complete_edges(v)
    u = left_vector_rows(p, e, vec, sigma)
    assert abs(float(u @ u_ref)) == pytest.approx(1.0, abs=1e-7)


# ------------------------------------------------------- sigma_k_batch: the Laguerre route

# The new route against the plain dense eigvalsh of R^T R (the previous sigma_k_batch) and
# np.linalg.svd of R. The dense oracle itself is off by about eps lambda_max / lambda_k
# (relative, in lambda): below 1e-12 for the random, UAV-like and scaled frameworks here, so
# 1e-10 holds against it; near-collinear frameworks are compared with svd (relative error
# eps sigma_1 / sigma_k) and with the oracle within its own error bound (gram_tolerance).
REL_FAST = 1e-10
# A framework's sigma_k alone (B = 1: the polished dense route) and in a batch (Laguerre).
REL_BATCH = 1e-12


def dense_oracle(points: np.ndarray) -> np.ndarray:
    c = points - points.mean(axis=-2, keepdims=True)
    lam = np.linalg.eigvalsh(gram_complete(c))
    return np.sqrt(np.maximum(lam[..., 3], 0.0))


def svd_refs(points: np.ndarray) -> np.ndarray:
    return np.array([svd_ref(q) for q in points])


def uav_frameworks(rng: np.random.Generator, b: int, v: int) -> np.ndarray:
    """The env's reward framework: two nearly coincident random walks of 5 m steps from
    (-125, -125) (the kept measurement positions) plus a target vertex near the origin."""
    k = v - 1
    n1 = (k + 1) // 2
    steps = rng.standard_normal((b, n1, 2))
    steps *= 5.0 / np.linalg.norm(steps, axis=2, keepdims=True)
    walk = np.array([-125.0, -125.0]) + rng.normal(0.0, 1.0, (b, 1, 2)) + np.cumsum(steps, 1)
    other = walk + rng.normal(0.0, 0.5, walk.shape)
    target = rng.normal(0.0, 3.0, (b, 1, 2))
    return np.concatenate((walk, other[:, : k - n1], target), axis=1)


def framework_family(name: str, rng: np.random.Generator, b: int, v: int) -> np.ndarray:
    if name == "uav":
        return uav_frameworks(rng, b, v)
    if name == "random":
        return np.stack([random_points(rng, v) for _ in range(b)])
    if name == "huge":
        return rng.standard_normal((b, v, 2)) * 1e4 + rng.uniform(-1e5, 1e5, (b, 1, 2))
    if name == "tiny":
        return rng.standard_normal((b, v, 2)) * 1e-3 + rng.uniform(-1.0, 1.0, (b, 1, 2))
    if name == "duplicated":  # a coincident triple and a coincident pair
        p = rng.standard_normal((b, v, 2)) * rng.uniform(1.0, 100.0, (b, 1, 1))
        p[:, 5] = p[:, 3]
        p[:, 7] = p[:, 3]
        p[:, 9] = p[:, 10]
        return p
    if name.startswith("flat"):  # near-collinear: minor/major extent 10^-flat
        p = rng.standard_normal((b, v, 2)) * [1.0, 10.0 ** -int(name[4:])] * 50.0
        th = rng.uniform(-np.pi, np.pi)
        return p @ np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]) + 7.0
    raise ValueError(name)


@pytest.mark.parametrize("v", range(3, 22), ids=lambda v: f"V{v}")
def test_sigma_k_batch_random_sizes_match_dense_oracle(v: int) -> None:
    rng = np.random.default_rng(100 + v)
    p = framework_family("random", rng, 300, v)
    got = sigma_k_batch(p)
    np.testing.assert_allclose(got, dense_oracle(p), rtol=REL_FAST)
    np.testing.assert_allclose(got[:3], svd_refs(p[:3]), rtol=REL_FAST)
    if v >= 11:  # the Laguerre route resolved every framework (no dense fallback)
        assert _laguerre_sigma(p)[1].all()


@pytest.mark.parametrize("v", [11, 16, 21], ids=lambda v: f"V{v}")
@pytest.mark.parametrize("family", ["uav", "huge", "tiny", "duplicated"])
def test_sigma_k_batch_families_match_dense_oracle_and_svd(family: str, v: int) -> None:
    rng = np.random.default_rng(200 + v)
    p = framework_family(family, rng, 300, v)
    got = sigma_k_batch(p)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got, dense_oracle(p), rtol=REL_FAST)
    np.testing.assert_allclose(got[:5], svd_refs(p[:5]), rtol=REL_FAST)
    ok = _laguerre_sigma(p)[1]
    if family == "duplicated":
        # a coincident pair puts an eigenvalue exactly on a pole, possibly lambda_4 on the
        # starting one: those fall back to the polished dense route
        assert ok.mean() > 0.4
    else:
        assert ok.all()


@pytest.mark.parametrize("v", [11, 21], ids=lambda v: f"V{v}")
@pytest.mark.parametrize("flat", [3, 4])
def test_sigma_k_batch_near_collinear(flat: int, v: int) -> None:
    rng = np.random.default_rng(300 + 10 * flat + v)
    p = framework_family(f"flat{flat}", rng, 200, v)
    got = sigma_k_batch(p)
    np.testing.assert_allclose(got, svd_refs(p), rtol=REL_FAST)
    # the dense oracle only within its own error (1e-9 relative at 1e-3, 1e-7 at 1e-4)
    want = dense_oracle(p)
    for q, g, w in zip(p[:20], got[:20], want[:20], strict=True):
        assert g == pytest.approx(w, rel=REL_FAST, abs=gram_tolerance(q, False))


@pytest.mark.parametrize("v", [11, 16, 21], ids=lambda v: f"V{v}")
def test_sigma_k_batch_exactly_collinear_is_zero(v: int) -> None:
    rng = np.random.default_rng(400 + v)
    t = rng.uniform(-50.0, 80.0, (30, v))
    direction = rng.standard_normal((30, 1, 2))
    line = t[..., None] * direction + rng.uniform(-100.0, 100.0, (30, 1, 2))
    line[::3, :, 1] = 3.0  # exactly horizontal ones too
    # a mixed batch: collinear frameworks among ordinary ones
    order = rng.permutation(60)
    p = np.concatenate((line, framework_family("uav", rng, 30, v)))[order]
    collinear = order < 30
    got = sigma_k_batch(p)
    assert np.all(got[collinear] == 0.0)
    assert np.all(got[~collinear] > 0.0)
    np.testing.assert_allclose(got[~collinear], dense_oracle(p[~collinear]), rtol=REL_FAST)
    alone = np.array([float(sigma_k_batch(q)) for q in p[collinear][:5]])
    assert np.all(alone == 0.0)


@pytest.mark.parametrize("family", ["uav", "random", "flat3", "duplicated"])
def test_sigma_k_batch_single_framework_matches_svd(family: str) -> None:
    rng = np.random.default_rng(500)
    for q in framework_family(family, rng, 8, 21):
        got = sigma_k_batch(q)
        assert got.shape == ()
        assert float(got) == pytest.approx(svd_ref(q), rel=REL_FAST)


@pytest.mark.parametrize("family", ["uav", "random", "flat3", "flat4", "duplicated", "huge"])
def test_sigma_k_batch_same_alone_or_in_any_batch(family: str) -> None:
    rng = np.random.default_rng(600)
    p = framework_family(family, rng, 120, 21)
    batch = sigma_k_batch(p)
    alone = np.array([float(sigma_k_batch(q)) for q in p])
    np.testing.assert_allclose(alone, batch, rtol=REL_BATCH)
    # other batch sizes and orders (chunking, compaction, the small-batch route)
    order = rng.permutation(120)
    np.testing.assert_allclose(sigma_k_batch(p[order]), batch[order], rtol=REL_BATCH)
    for b in (5, 13, 40):
        np.testing.assert_allclose(sigma_k_batch(p[:b]), batch[:b], rtol=REL_BATCH)
    # leading batch axes
    np.testing.assert_allclose(sigma_k_batch(p.reshape(4, 30, 21, 2)), batch.reshape(4, 30))


def test_polished_and_laguerre_routes_agree() -> None:
    rng = np.random.default_rng(700)
    for v in (11, 21):
        p = np.concatenate([framework_family(f, rng, 100, v) for f in ("uav", "random")])
        lag, ok = _laguerre_sigma(p)
        pol, reliable = _sigma_k_complete_polished(p)
        # the polished route applies where the dense eigenvalue is within 1e-10 (about all)
        assert ok.all() and reliable.mean() > 0.9
        np.testing.assert_allclose(pol[reliable], lag[reliable], rtol=REL_BATCH)
        np.testing.assert_allclose(lag[::40], svd_refs(p[::40]), rtol=REL_FAST)


# ----------------------------------------------------------------------------------- smooth


@pytest.mark.parametrize("unit_rows", [False, True], ids=["raw", "unit"])
def test_smooth_update_error_is_quadratic(unit_rows: bool) -> None:
    rng = np.random.default_rng(10)
    p = random_points(rng, 25)
    moved = 24
    e = complete_edges(25)
    inc = incident_edges(e, [moved])
    sigma, u, v = svd_triplet(rigidity_matrix(p, unit_rows=unit_rows), 2 * 25 - 3)
    direction = np.array([0.6, -0.8]) * np.abs(p).max() * 0.05
    errs = []
    for h in (1.0, 0.5, 0.25, 0.125):
        q = p.copy()
        q[moved] += h * direction
        approx = float(smooth_update(sigma, u[inc], v, e[inc], p, q, unit_rows=unit_rows))
        errs.append(abs(approx - svd_ref(q, unit_rows=unit_rows)))
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 3.0) & (ratios < 5.0)), ratios  # halving h quarters the error


def test_smooth_update_exact_reference_equals_svd_reference() -> None:
    rng = np.random.default_rng(11)
    p = random_points(rng, 30)
    e = complete_edges(30)
    inc = incident_edges(e, [29])
    q = np.repeat(p[None], 5, axis=0)
    q[:, 29] += rng.standard_normal((5, 2)) * 3.0
    s1, u1, v1 = svd_triplet(rigidity_matrix(p), 57)
    s2, v2 = exact_triplet(p)
    u2 = left_vector_rows(p, e[inc], v2, s2)
    a = smooth_update(s1, u1[inc], v1, e[inc], p, q)
    b = smooth_update(s2, u2, v2, e[inc], p, q)
    np.testing.assert_allclose(a, b, rtol=1e-8)


# ---------------------------------------------------------------------------------- pruning


@settings(max_examples=80, deadline=None)
@given(
    st.lists(st.integers(-5, 5), min_size=1, max_size=60),
    st.integers(1, 70),
    st.randoms(use_true_random=False),
)
def test_queue_keeps_k_highest_and_matches_top_k(prios: list[int], k: int, rnd) -> None:
    pr = np.asarray(prios, dtype=np.float64)
    n = pr.size
    order = list(range(n))
    rnd.shuffle(order)
    q = PruningQueue(k)
    for i in order:  # any push order gives the same set
        q.push(pr[i], i)
    kept = q.indices()
    np.testing.assert_array_equal(kept, top_k(pr, k))
    assert kept.size == min(k, n)
    # exactly the K highest (priority, index) keys: ties go to the more recent measurement
    want = sorted(range(n), key=lambda i: (pr[i], i), reverse=True)[: min(k, n)]
    np.testing.assert_array_equal(kept, sorted(want))


def test_top_k_batched_and_validation() -> None:
    pr = np.array([[1.0, 3.0, 3.0, 0.0], [5.0, 5.0, 5.0, 5.0]])
    np.testing.assert_array_equal(top_k(pr, 2), [[1, 2], [2, 3]])
    with pytest.raises(ValueError, match="k must be"):
        top_k(pr, 0)
    with pytest.raises(ValueError, match="k must be"):
        PruningQueue(0)


def test_edge_builders_validation() -> None:
    with pytest.raises(ValueError, match="uav and epoch"):
        sparse_edges(np.zeros(3, np.int64), np.zeros(4, np.int64))
    with pytest.raises(ValueError, match="points must have shape"):
        rigidity_matrix(np.zeros(4))
    assert complete_edges(4).shape == (6, 2)


# ------------------------------------------- the numba kernel: oracles, batches, thread counts

FAMILIES = ["random", "uav", "flat3", "flat4", "duplicated", "tiny", "huge"]


def kernel_tolerance(q: np.ndarray) -> tuple[float, float]:
    """(rtol, atol) of the kernel against np.linalg.svd of R: 1e-10 relative to sigma_k, plus
    1e-13 sigma_1 for values near zero (both are backward stable to a few eps sigma_1)."""
    s1 = np.linalg.svd(rigidity_matrix(q), compute_uv=False)[0]
    return 1e-10, 1e-13 * s1


@pytest.mark.parametrize("v", [6, 11, 23, 60], ids=lambda v: f"V{v}")
@pytest.mark.parametrize("family", FAMILIES)
def test_kernel_matches_svd_and_numpy_oracles(family: str, v: int) -> None:
    if family == "duplicated" and v < 11:
        pytest.skip("the duplicated family needs 11 vertices")
    rng = np.random.default_rng(800 + v)
    p = framework_family(family, rng, 12, v)
    got = sigma_k_exact(p)
    np.testing.assert_array_equal(got, sigma_k_batch(p))
    for q, g in zip(p, got, strict=True):
        rtol, atol = kernel_tolerance(q)
        assert g == pytest.approx(svd_ref(q), rel=rtol, abs=atol)
    # the two numpy solvers it replaced, each within its own accuracy (the Gram route loses
    # eps lambda_max / lambda_k: gram_tolerance)
    for q, g, a, b in zip(p, got, sigma_k_exact_np(p), sigma_k_batch_np(p), strict=True):
        tol = gram_tolerance(q, False) + kernel_tolerance(q)[1]
        assert g == pytest.approx(a, rel=1e-10, abs=tol)
        assert g == pytest.approx(b, rel=1e-10, abs=tol)


def test_kernel_triplet_against_svd_and_oracle() -> None:
    rng = np.random.default_rng(801)
    for family in ("uav", "random", "flat3"):
        for q in framework_family(family, rng, 4, 23):
            k = 2 * 23 - 3
            s_ref, _, v_ref = svd_triplet(rigidity_matrix(q), k)
            sigma, vec = exact_triplet(q)
            assert sigma == pytest.approx(s_ref, rel=1e-10)
            assert abs(float(vec @ v_ref)) == pytest.approx(1.0, abs=1e-7)
            _, v_np = exact_triplet_np(q)
            assert abs(float(vec @ v_np)) == pytest.approx(1.0, abs=1e-7)


@pytest.mark.parametrize("family", ["uav", "random", "flat4", "duplicated"])
def test_kernel_bit_identical_alone_in_batch_and_threads(family: str) -> None:
    import numba

    rng = np.random.default_rng(802)
    p = framework_family(family, rng, 64, 21)
    batch = sigma_k_batch(p)
    alone = np.array([float(sigma_k_batch(q)) for q in p])
    np.testing.assert_array_equal(alone, batch)
    order = rng.permutation(64)
    np.testing.assert_array_equal(sigma_k_batch(p[order]), batch[order])
    np.testing.assert_array_equal(sigma_k_batch(p[:7]), batch[:7])
    old = numba.get_num_threads()
    most = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
    try:
        for n in (1, min(2, most)):
            numba.set_num_threads(n)
            np.testing.assert_array_equal(sigma_k_batch(p), batch)
    finally:
        numba.set_num_threads(old)


def test_variable_size_entry_equals_fixed_size() -> None:
    rng = np.random.default_rng(803)
    sizes = rng.integers(0, 24, 40)
    sizes[:4] = [0, 1, 2, 23]
    pts = np.full((40, 23, 2), np.nan)  # padding must not matter
    for b, s in enumerate(sizes):
        pts[b, :s] = framework_family("uav" if s > 1 else "random", rng, 1, max(s, 1))[0, :s]
    got = sigma_k_sizes(pts, sizes)
    want = np.array([float(sigma_k_batch(pts[b, :s])) if s else 0.0 for b, s in enumerate(sizes)])
    np.testing.assert_array_equal(got, want)
    for unit_rows in (False, True):
        q = pts[sizes == 23]
        np.testing.assert_array_equal(
            sigma_k_sizes(q, np.full(len(q), 23), unit_rows=unit_rows),
            sigma_k_batch(q, unit_rows=unit_rows),
        )
    with pytest.raises(ValueError, match="sizes"):
        sigma_k_sizes(pts, np.full(40, 24))


@pytest.mark.parametrize("family", ["random", "uav", "flat3"])
def test_randomized_svd_exact_from_sketch_k(family: str) -> None:
    """rank(R) = k = 2|V| - 3: a Gaussian sketch of p >= k columns spans the range of R, so the
    randomized SVD is exact up to rounding (eps cond(Y) with Y = R Omega); p < k misses
    sigma_k, and sigma_k_randomized then returns 0 (documented)."""
    rng = np.random.default_rng(804)
    for v in (6, 15, 23):
        q = framework_family(family, rng, 1, v)[0]
        R = rigidity_matrix(q)
        k = 2 * v - 3
        ref = sigma_k_svd(R, k)
        s = np.linalg.svd(R, compute_uv=False)
        # rounding enters through cond(Y) ~ (sigma_1 / sigma_k) cond(Omega)
        tol = 1e-9 * (s[0] / ref) ** 2
        for p in (k, k + 1, k + 2):
            got = sigma_k_randomized(R, k, rng=np.random.default_rng(v + p), sketch_size=p)
            assert got == pytest.approx(ref, rel=max(tol, 1e-9)), (v, p)
        assert sigma_k_randomized(R, k, rng=rng, sketch_size=k - 1) == 0.0


def test_fim_kernel_matches_numpy() -> None:
    from rigid_env.core.fim import fim_det_with_candidates, fisher_information
    from rigid_env.core.kernels import fim as kfim

    rng = np.random.default_rng(805)
    meas = rng.uniform(-200, 200, (50, 2))
    x = rng.uniform(-20, 20, 2)
    meas[3] = x  # a measurement on the estimate contributes 0
    J = np.zeros((2, 2))
    kfim.fim_add(J, meas, x, 3.0, 1.0, 0.0)
    np.testing.assert_allclose(J, fisher_information(meas, x, 3.0), rtol=1e-13)
    cand = rng.uniform(-200, 200, (41, 2, 2))
    np.testing.assert_allclose(
        kfim.fim_det_candidates(J, cand, x, 3.0, 1.0, 0.0),
        fim_det_with_candidates(J, cand, x, 3.0),
        rtol=1e-12,
    )
