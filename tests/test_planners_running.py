"""The rigidity planner's one-call path (decide_sequential_running) against the generic path.

With the exact solver, sequential search, complete edges and no pruning or the "rss" /
"recent" priority, :class:`rigid_env.baselines.rigidity.RigidityPolicy` does the whole decision (the
pruning queue's pushes, the kept vertices, the candidate positions, the scores) in one numba
call. It must choose the same headings from bit-identical scores as the generic path (numpy
bookkeeping, :class:`~rigid_env.core.rigidity.PruningQueue`, ``all_candidates``, per-UAV
frameworks), on many sequential decisions, across episode switches, and agree with the literal
Full SVD.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from rigid_env.baselines import make_policy
from rigid_env.baselines.fim import all_candidates
from rigid_env.baselines.rigidity import (
    _SMOOTH_MIN_REL_SIGMA,
    RigidityPolicy,
    _sequential_framework,
)
from rigid_env.bench.planners import synthetic_episode
from rigid_env.core.config import ScenarioConfig
from rigid_env.core.kernels import rigidity as kr
from rigid_env.core.rigidity import complete_edges, rigidity_matrix, sigma_k_svd

pytestmark = pytest.mark.usefixtures("one_blas_thread")

CASES: list[tuple[str, dict[str, Any]]] = [
    ("rsv", {"solver": "exact"}),  # K = 20, RSS: the benchmark's rsv_exact
    ("rsv", {"solver": "exact", "prune_k": 7, "priority": "recent"}),
    ("rsv", {"solver": "exact", "prune_k": 5, "unit_rows": True}),
    ("rsv", {"solver": "exact", "prune_k": 9, "scoring": "exact"}),
    ("rs", {"solver": "exact"}),  # no pruning, smooth
    ("full_svd", {"solver": "exact"}),  # no pruning, every candidate solved
]


def _generic(name: str, **opts: Any) -> RigidityPolicy:
    """The same policy forced onto the generic path (the reference)."""
    p = make_policy(name, **opts)
    assert isinstance(p, RigidityPolicy)
    p._running_prune = lambda: None  # type: ignore[method-assign]
    return p


def _generic_scores(policy: RigidityPolicy, state: Any) -> tuple[np.ndarray, np.ndarray]:
    """(action, scores (I, l)) of the generic path's frameworks, scored UAV by UAV."""
    cfg = policy.config
    keep = policy._retained(state)
    P = np.ascontiguousarray(state.measurement_positions[keep])
    cand = np.ascontiguousarray(all_candidates(state))
    I, l = cand.shape[:2]
    mid, nr = l // 2, P.shape[0]
    out = np.empty(I, dtype=np.int64)
    scores = np.empty((I, l))
    noedges = np.zeros((0, 2), dtype=np.int64)
    uav, ep = state.measurement_uav[keep], state.measurement_epoch[keep]
    for i in range(I):
        base, _, _ = _sequential_framework(P, uav, ep, cand, out, i, state)
        scores[i] = kr.score_candidates(
            base,
            nr + i,
            cand[i],
            mid,
            noedges,
            True,
            cfg.unit_rows,
            cfg.scoring == "smooth",
            _SMOOTH_MIN_REL_SIGMA,
        )
        out[i] = int(np.argmax(scores[i]))
    return out, scores


@pytest.fixture(scope="module")
def long_episodes() -> list[list]:
    return [synthetic_episode(np.random.default_rng(50 + s), 70) for s in range(2)]


@pytest.mark.parametrize(("name", "opts"), CASES, ids=[f"{n}-{o}" for n, o in CASES])
def test_running_path_bit_identical_to_generic(name: str, opts: dict, long_episodes) -> None:
    """Every decision of two 70-epoch episodes, run back to back without a reset (the second
    episode must be noticed), then the first again after a reset: same headings, bitwise
    equal scores, same framework sizes."""
    fast = make_policy(name, **opts)
    ref = _generic(name, **opts)
    scorer = _generic(name, **opts)  # its own queue, fed the same states
    assert isinstance(fast, RigidityPolicy) and fast._running_prune() is not None
    for p in (fast, ref, scorer):
        p.reset(seed=0)
    seq = [*long_episodes[0], *long_episodes[1], None, *long_episodes[0][:30]]
    n = 0
    for s in seq:
        if s is None:
            for p in (fast, ref, scorer):
                p.reset(seed=1)
            continue
        a = fast.act(s)
        np.testing.assert_array_equal(a, ref.act(s))
        b, scores = _generic_scores(scorer, s)
        np.testing.assert_array_equal(a, b)
        assert fast._last_scores is not None
        np.testing.assert_array_equal(fast._last_scores, scores)  # bitwise, NaN-free
        n += 1
    rf, rr = fast.pop_records(), ref.pop_records()
    assert [r.framework_measurements for r in rf] == [r.framework_measurements for r in rr]
    assert n == 170


def test_running_path_three_uavs_and_jumps() -> None:
    """Three UAVs; states fed out of order (a jump back, a repeat, a skip) rebuild or push
    exactly what the generic path's queue does."""
    cfg = ScenarioConfig(num_uavs=3)
    ep = synthetic_episode(np.random.default_rng(3), 40, config=cfg)
    order = [*range(0, 15), 15, 15, 30, 31, 5, 6, 39, 0, 1, 2]
    for priority in ("rss", "recent"):
        fast = make_policy("rsv", solver="exact", prune_k=8, priority=priority)
        ref = _generic("rsv", solver="exact", prune_k=8, priority=priority)
        for p in (fast, ref):
            p.reset(seed=0)
        for e in order:
            np.testing.assert_array_equal(fast.act(ep[e]), ref.act(ep[e]))


def test_running_path_matches_literal_full_svd() -> None:
    """Exact scoring by the one-call path: every candidate's sigma_k within 1e-9 relative of
    numpy's SVD of its rigidity matrix, and Full SVD's (literal) decisions."""
    states = synthetic_episode(np.random.default_rng(11), 16)[4::3]
    fast = make_policy("rigidity")
    lit = make_policy("full_svd")
    for p in (fast, lit):
        p.reset(seed=0)
    for s in states:
        a = fast.act(s)
        np.testing.assert_array_equal(a, lit.act(s))
        scores = fast._last_scores
        assert scores is not None
        cand = all_candidates(s)
        P = s.measurement_positions
        for i in range(s.num_uavs):
            placed = cand[np.arange(i), a[:i]]
            for c in (0, 7, 20, 33, 40):
                pts = np.concatenate((P, placed, cand[i, c][None], s.estimate[None]))
                R = rigidity_matrix(pts, complete_edges(pts.shape[0]))
                sv = sigma_k_svd(R, 2 * pts.shape[0] - 3)
                assert scores[i, c] == pytest.approx(sv, rel=1e-9)


@pytest.mark.parametrize(
    "opts",
    [
        {"solver": "svd"},
        {"solver": "exact", "edges": "sparse"},
        {"solver": "exact", "priority": "fisher"},
        {"solver": "exact", "search": "joint"},
    ],
)
def test_other_configurations_take_the_generic_path(opts: dict) -> None:
    p = make_policy("rsv", **opts)
    assert isinstance(p, RigidityPolicy) and p._running_prune() is None
    s = synthetic_episode(np.random.default_rng(0), 12)[-1]
    p.act(s)
    assert p._last_scores is None
