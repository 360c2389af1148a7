"""Rigidity-based planner (Lee & Seo, arXiv 2502.11278; method.md section 3), composable.

Each UAV heads where the smallest non-trivial singular value ``sigma_k`` of the rigidity matrix
of the framework is largest. Framework: vertices = the retained UAV measurement positions (all,
or the ``K`` kept by the pruning queue), the candidate new positions of this epoch, and one
target vertex at the current estimate ``x_hat``; edges complete by default.

The paper's four cases are presets of :class:`RigidityPolicy` (see :data:`PRESETS`):

========== =========== ============ ==========
preset     ``solver``  ``scoring``  pruning
========== =========== ============ ==========
full_svd   svd         exact        none
r          randomized  exact        none
rs         randomized  smooth       none
rsv        randomized  smooth       K = 20, RSS
========== =========== ============ ==========

Any option can be overridden, e.g. ``make_policy("full_svd", solver="exact")`` decides as the
literal Full SVD does (same ``sigma_k`` up to rounding) at ``O(|V|)`` per candidate. With
``solver="exact"`` a sequential decision is one numba call for complete edges
(:func:`rigid_env.core.kernels.rigidity.decide_sequential`: every UAV's 41 candidates, exact or
smooth scoring), one per UAV for sparse edges; the literal solvers ("svd", "randomized") stay
numpy/LAPACK, since their cost is what the paper's decision-time figure measures. With
complete edges and no pruning or the "rss" / "recent" priority, the pruning queue's pushes, the
gathering of the kept vertices and the candidate positions are in that call too
(:func:`rigid_env.core.kernels.rigidity.decide_sequential_running`): only the candidate
headings' cosines and sines are numpy's, so the decisions are bit-identical to the generic
path's (tested).
"""

from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal

import numpy as np

from rigid_env._types import FloatArray, IntArray
from rigid_env.baselines.base import BasePolicy
from rigid_env.baselines.fim import all_candidates, check_joint_size, joint_combinations
from rigid_env.core.config import ScenarioConfig
from rigid_env.core.fim import fisher_weights, planner_model
from rigid_env.core.kernels import rigidity as kr
from rigid_env.core.rigidity import (
    PruningQueue,
    complete_edges,
    exact_triplet,
    incident_edges,
    left_vector_rows,
    num_trivial_and_k,
    randomized_svd,
    rigidity_matrix,
    sigma_k_exact,
    sigma_k_randomized,
    sigma_k_svd,
    smooth_update,
    sparse_edges,
    svd_triplet,
    top_k,
)
from rigid_env.core.state import PlannerState

__all__ = ["PRESETS", "RigidityConfig", "RigidityPolicy"]

Solver = Literal["svd", "randomized", "exact"]
Scoring = Literal["exact", "smooth"]
Priority = Literal["rss", "recent", "fisher"]

# A reference sigma_k below this fraction of the framework's size (RMS distance from the
# centroid) is a flexible framework: its singular vectors carry no first-order information, so
# the smooth update falls back to exact scoring for that UAV.
_SMOOTH_MIN_REL_SIGMA = 1e-9
# Frameworks per batch of the exact solver in joint search (memory: ~100 floats per vertex).
_EXACT_CHUNK = 256
# The queue arguments of decide_sequential_running when nothing is pruned (not read).
_NO_QUEUE = (np.zeros(1, dtype=np.int64), np.zeros(1), np.zeros(1, dtype=np.int64))


def _check_choice(name: str, value: object, options: tuple[str, ...]) -> None:
    if value not in options:
        raise ValueError(f"{name} must be one of {options}, got {value!r}")


def _check_int(name: str, value: object, lo: int, optional: bool = False) -> int:
    """``value`` as a Python int >= ``lo`` (any ``numbers.Integral``, numpy's too; not a bool)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < lo:
        none = "None or " if optional else ""
        raise ValueError(f"{name} must be {none}an integer >= {lo}, got {value!r}")
    return int(value)


@dataclass(frozen=True, kw_only=True)
class RigidityConfig:
    """Options of :class:`RigidityPolicy` (every one selectable on its own)."""

    solver: Solver = "exact"
    """how ``sigma_k`` is computed: "svd" (numpy.linalg.svd of R), "randomized" (Halko et al.
    2011), "exact" (the numba solver of rigid_env.core.kernels.rigidity: certified Laguerre for
    complete raw rows, deflated eigvalsh otherwise; all candidates of a UAV in one call)"""
    scoring: Scoring = "exact"
    """"exact": ``sigma_k`` of every candidate by ``solver``; "smooth": one decomposition at the
    reference candidate (keep heading) by ``solver``, first-order update for the others"""
    prune_k: int | None = None
    """UAV measurement vertices kept (highest priority); None keeps all"""
    priority: Priority = "rss"
    """pruning priority: measured RSS, most recent, Fisher weight b / s_hat^2 at the estimate
    (in the estimator's model: rigid_env.core.fim.fisher_weights)"""
    edges: Literal["complete", "sparse"] = "complete"
    """edge set of the framework (method.md section 3)"""
    unit_rows: bool = False
    """normalise every rigidity-matrix row to unit length"""
    search: Literal["sequential", "joint"] = "sequential"
    """"sequential": UAV i scores its candidates with the new vertices of UAVs < i placed;
    "joint": all l^I combinations"""
    sketch_size: int | None = None
    """randomized SVD sketch ``p``; None: ``min(2k, n)`` as in the paper"""
    power_iterations: int = 0
    """randomized SVD power iterations ``q``"""

    def __post_init__(self) -> None:
        _check_choice("solver", self.solver, ("svd", "randomized", "exact"))
        _check_choice("scoring", self.scoring, ("exact", "smooth"))
        if self.prune_k is not None:
            object.__setattr__(self, "prune_k", _check_int("prune_k", self.prune_k, 1, True))
        _check_choice("priority", self.priority, ("rss", "recent", "fisher"))
        _check_choice("edges", self.edges, ("complete", "sparse"))
        if not isinstance(self.unit_rows, bool):
            raise ValueError(f"unit_rows must be a bool, got {self.unit_rows!r}")
        _check_choice("search", self.search, ("sequential", "joint"))
        if self.sketch_size is not None:
            object.__setattr__(
                self, "sketch_size", _check_int("sketch_size", self.sketch_size, 1, True)
            )
        object.__setattr__(
            self, "power_iterations", _check_int("power_iterations", self.power_iterations, 0)
        )


PRESETS: dict[str, dict[str, Any]] = {
    "full_svd": {"solver": "svd", "scoring": "exact", "prune_k": None},
    "r": {"solver": "randomized", "scoring": "exact", "prune_k": None},
    "rs": {"solver": "randomized", "scoring": "smooth", "prune_k": None},
    "rsv": {"solver": "randomized", "scoring": "smooth", "prune_k": 20, "priority": "rss"},
    "rigidity": {},
}
"""The paper's four cases (Fig. "mean code execution time"), plus "rigidity": the bare
:class:`RigidityConfig` defaults (exact solver, exact scoring, no pruning)."""


@lru_cache(maxsize=512)
def _complete_incident(num_vertices: int, vertices: tuple[int, ...]) -> IntArray:
    ids = incident_edges(complete_edges(num_vertices), list(vertices))
    ids.setflags(write=False)
    return ids


def _sequential_framework(
    P: FloatArray,
    m_uav: IntArray,
    m_epoch: IntArray,
    cand: FloatArray,
    chosen: IntArray,
    i: int,
    state: PlannerState,
) -> tuple[FloatArray, IntArray, IntArray]:
    """UAV ``i``'s reference framework of the sequential search, with its vertices' UAV and
    epoch: the retained measurements ``P``, the candidates ``chosen`` for UAVs ``< i``, UAV
    ``i`` keeping its heading (the middle candidate), the target vertex at the estimate."""
    nr, mid = P.shape[0], cand.shape[1] // 2
    base = np.empty((nr + i + 2, 2))
    base[:nr] = P
    base[nr : nr + i] = cand[np.arange(i), chosen[:i]]
    base[nr + i] = cand[i, mid]
    base[-1] = state.estimate
    new_epoch = state.epoch + 1
    uav = np.concatenate((m_uav, np.arange(i + 1), [-1]))
    epoch = np.concatenate((m_epoch, np.full(i + 1, new_epoch), [new_epoch]))
    return base, uav, epoch


class RigidityPolicy(BasePolicy):
    """Greedy rigidity maximiser; see the module docstring and :class:`RigidityConfig`.

    Parameters
    ----------
    config : RigidityConfig, optional
    name : str
        Reported name (the preset's).
    **options
        :class:`RigidityConfig` fields, applied on top of ``config``.

    Notes
    -----
    * Vertex order of a framework: retained measurements (chronological), the new vertices
      already placed this epoch, the free vertex (or vertices, joint search), the target.
    * The reference candidate of the smooth update is the middle one (keep heading).
    * Pruning with "rss" or "recent" priorities is incremental: the policy keeps a
      :class:`~rigid_env.core.rigidity.PruningQueue` across the decisions of an episode and pushes
      only the new measurements (``O(I log K)`` per decision). It notices a new episode (or a
      state that does not continue the previous one) and rebuilds. With the exact solver,
      sequential search and complete edges the queue is the kernel's arrays instead (the same
      set; :meth:`_decide_running`). The "fisher" priority moves
      with the estimate, so it is recomputed from every measurement each decision
      (:func:`~rigid_env.core.rigidity.top_k`, ``O(N)``).
    * Ties between candidates go to the lowest index (``numpy.argmax``).
    * ``decision_records[i].framework_measurements`` is the number of retained measurement
      vertices (``K`` once pruning is active).
    """

    def __init__(
        self, config: RigidityConfig | None = None, *, name: str = "rigidity", **options: Any
    ) -> None:
        super().__init__()
        base = config if config is not None else RigidityConfig()
        self.config = dataclasses.replace(base, **options) if options else base
        self.name = name
        self._queue: PruningQueue | None = None
        self._seen = 0
        self._last_key: tuple[float, float, float] | None = None
        # the one-call path's queue (decide_sequential_running), built on its first decision
        self._kept: tuple[IntArray, FloatArray, IntArray] | None = None
        self._last_scores: FloatArray | None = None
        self._running: tuple[RigidityConfig | None, int | None] = (None, None)

    def check_scenario(self, scenario: ScenarioConfig) -> None:
        if self.config.search == "joint":
            check_joint_size(scenario.num_uavs, scenario.num_headings)

    def _on_reset(self) -> None:
        self._queue = None
        self._seen = 0
        self._last_key = None
        self._kept = None

    # -- pruning ------------------------------------------------------------------------------

    def _retained(self, state: PlannerState) -> IntArray:
        cfg = self.config
        n = state.num_measurements
        if cfg.prune_k is None or (cfg.prune_k >= n and cfg.priority == "fisher"):
            return np.arange(n, dtype=np.int64)
        if cfg.priority == "fisher":
            # the estimator's model: 3-D range; with the power or the exponent unknown, each
            # measurement's share of the Schur complement's trace (core.fim.fisher_weights)
            model = planner_model(state)
            w = fisher_weights(
                state.measurement_positions,
                state.estimate,
                model.b,
                s0=model.s0,
                dz=model.dz,
                power_unknown=model.power_unknown,
                exponent_unknown=model.exponent_unknown,
            )
            return top_k(w, cfg.prune_k)
        prio = state.measurement_rss_dbm if cfg.priority == "rss" else None
        continues = (
            self._queue is not None
            and 0 < self._seen <= n
            and self._last_key == self._key(state, self._seen - 1)
        )
        if not continues:
            self._queue = PruningQueue(cfg.prune_k)
            self._seen = 0
        q = self._queue
        assert q is not None
        for i in range(self._seen, n):
            q.push(float(prio[i]) if prio is not None else float(i), i)
        self._seen = n
        self._last_key = self._key(state, n - 1)
        return q.indices()

    @staticmethod
    def _key(state: PlannerState, i: int) -> tuple[float, float, float]:
        p = state.measurement_positions[i]
        return (float(p[0]), float(p[1]), float(state.measurement_rss_dbm[i]))

    # -- scoring ------------------------------------------------------------------------------

    def _edges(
        self, uav: IntArray, epoch: IntArray, num_vertices: int
    ) -> tuple[IntArray, IntArray | None]:
        """(explicit edges, edges for sigma_k_exact: None means complete)."""
        if self.config.edges == "complete":
            return complete_edges(num_vertices), None
        e = sparse_edges(uav, epoch)
        return e, e

    def _exact_scores(
        self, pts: FloatArray, edges: IntArray, exact_edges: IntArray | None, k: int
    ) -> FloatArray:
        cfg = self.config
        if cfg.solver == "exact":
            out = [
                sigma_k_exact(pts[s : s + _EXACT_CHUNK], exact_edges, unit_rows=cfg.unit_rows)
                for s in range(0, pts.shape[0], _EXACT_CHUNK)
            ]
            return np.concatenate(out)
        scores = np.empty(pts.shape[0])
        for c in range(pts.shape[0]):
            R = rigidity_matrix(pts[c], edges, unit_rows=cfg.unit_rows)
            if cfg.solver == "svd":
                scores[c] = sigma_k_svd(R, k)
            else:
                scores[c] = sigma_k_randomized(
                    R,
                    k,
                    rng=self.rng,
                    sketch_size=cfg.sketch_size,
                    power_iterations=cfg.power_iterations,
                )
        return scores

    def _reference(
        self,
        ref: FloatArray,
        edges: IntArray,
        exact_edges: IntArray | None,
        inc: IntArray,
        k: int,
    ) -> tuple[float, FloatArray, FloatArray]:
        """(sigma_k, u_k on the incident edges, v_k) of the reference framework."""
        cfg = self.config
        if cfg.solver == "exact":
            sigma, v = exact_triplet(ref, exact_edges, unit_rows=cfg.unit_rows)
            u = left_vector_rows(ref, edges[inc], v, sigma, unit_rows=cfg.unit_rows)
            return sigma, u, v
        R = rigidity_matrix(ref, edges, unit_rows=cfg.unit_rows)
        if cfg.solver == "svd":
            sigma, uf, v = svd_triplet(R, k)
            return sigma, uf[inc], v
        U, s, Vt = randomized_svd(
            R,
            k,
            rng=self.rng,
            sketch_size=cfg.sketch_size,
            power_iterations=cfg.power_iterations,
        )
        if s.shape[0] < k:
            return 0.0, np.zeros(inc.shape[0]), np.zeros(R.shape[1])
        return float(s[k - 1]), U[inc, k - 1], Vt[k - 1]

    def _score(
        self,
        pts: FloatArray,
        ref_index: int,
        free: list[int],
        uav: IntArray,
        epoch: IntArray,
    ) -> FloatArray:
        """Objective of every candidate framework ``pts`` (C, V, 2)."""
        cfg = self.config
        V = pts.shape[1]
        edges, exact_edges = self._edges(uav, epoch, V)
        k = num_trivial_and_k(V, 2)[1]
        if cfg.scoring == "exact":
            return self._exact_scores(pts, edges, exact_edges, k)
        if exact_edges is None:
            inc = _complete_incident(V, tuple(free))
        else:
            inc = incident_edges(edges, free)
        ref = pts[ref_index]
        sigma, u, v = self._reference(ref, edges, exact_edges, inc, k)
        size = float(np.sqrt(((ref - ref.mean(axis=0)) ** 2).sum(axis=1).mean()))
        if not sigma > _SMOOTH_MIN_REL_SIGMA * size:
            return self._exact_scores(pts, edges, exact_edges, k)
        return smooth_update(sigma, u, v, edges[inc], ref, pts, unit_rows=cfg.unit_rows)

    def _running_prune(self) -> int | None:
        """``prune`` of :func:`~rigid_env.core.kernels.rigidity.decide_sequential_running`
        when this configuration decides in that one call; None: the generic path."""
        cfg = self.config
        if not (cfg.solver == "exact" and cfg.search == "sequential" and cfg.edges == "complete"):
            return None
        if cfg.prune_k is None:
            return kr.PRUNE_NONE
        return {"rss": kr.PRUNE_RSS, "recent": kr.PRUNE_RECENT}.get(cfg.priority)

    def _decide_running(self, state: PlannerState, prune: int) -> IntArray:
        """The whole decision in one numba call (queue, kept vertices, candidates, scores).

        The same continuation test as :meth:`_retained`; the queue is the kernel's arrays.
        """
        cfg = self.config
        n = state.num_measurements
        start = 0
        if prune != kr.PRUNE_NONE:
            k = cfg.prune_k
            assert k is not None
            continues = (
                self._kept is not None
                and 0 < self._seen <= n
                and self._last_key == self._key(state, self._seen - 1)
            )
            if not continues:
                if self._kept is None or self._kept[0].shape[0] != k:
                    self._kept = (
                        np.zeros(k, dtype=np.int64),
                        np.zeros(k),
                        np.zeros(1, dtype=np.int64),
                    )
                self._kept[2][0] = 0
                self._seen = 0
            start = self._seen
            self._seen = n
            self._last_key = self._key(state, n - 1)
            self._last_framework = min(k, n)
        else:
            self._last_framework = n
        kept_idx, kept_pri, kept_n = self._kept if self._kept is not None else _NO_QUEUE
        f64 = np.float64
        h = np.asarray(state.headings, dtype=f64)[:, None] + state.turn_offsets()
        action, self._last_scores = kr.decide_sequential_running(
            np.ascontiguousarray(state.measurement_positions, dtype=f64),
            np.ascontiguousarray(state.measurement_rss_dbm, dtype=f64),
            prune,
            start,
            kept_idx,
            kept_pri,
            kept_n,
            np.ascontiguousarray(state.positions, dtype=f64),
            np.cos(h),
            np.sin(h),
            float(state.config.step_m),
            np.ascontiguousarray(state.estimate, dtype=f64),
            cfg.unit_rows,
            cfg.scoring == "smooth",
            _SMOOTH_MIN_REL_SIGMA,
        )
        return action

    def _decide(self, state: PlannerState) -> IntArray:
        if self._running[0] is not self.config:
            self._running = (self.config, self._running_prune())
        prune = self._running[1]
        if prune is not None:
            return self._decide_running(state, prune)
        return self._decide_generic(state)

    def _decide_generic(self, state: PlannerState) -> IntArray:
        """Every configuration: numpy bookkeeping, then the solver's scoring."""
        keep = self._retained(state)
        self._last_framework = int(keep.shape[0])
        P = state.measurement_positions[keep]
        m_uav = state.measurement_uav[keep]
        m_epoch = state.measurement_epoch[keep]
        cand = all_candidates(state)  # (I, l, 2)
        I, l = cand.shape[:2]
        mid = l // 2
        nr = P.shape[0]
        new_epoch = state.epoch + 1
        if self.config.search == "joint":
            V = nr + I + 1
            combos = joint_combinations(I, l)
            pts = np.empty((combos.shape[0], V, 2))
            pts[:, :nr] = P
            pts[:, nr : nr + I] = cand[np.arange(I), combos]
            pts[:, -1] = state.estimate
            uav = np.concatenate((m_uav, np.arange(I), [-1]))
            epoch = np.concatenate((m_epoch, np.full(I, new_epoch), [new_epoch]))
            ref_index = int(np.ravel_multi_index((mid,) * I, (l,) * I))
            scores = self._score(pts, ref_index, list(range(nr, nr + I)), uav, epoch)
            return combos[int(np.argmax(scores))]
        if self.config.solver == "exact":
            return self._decide_exact_sequential(P, m_uav, m_epoch, cand, state)
        out = np.empty(I, dtype=np.int64)
        for i in range(I):
            base, uav, epoch = _sequential_framework(P, m_uav, m_epoch, cand, out, i, state)
            pts = np.repeat(base[None], l, axis=0)
            pts[:, nr + i] = cand[i]
            scores = self._score(pts, mid, [nr + i], uav, epoch)
            out[i] = int(np.argmax(scores))
        return out

    def _decide_exact_sequential(
        self,
        P: FloatArray,
        m_uav: IntArray,
        m_epoch: IntArray,
        cand: FloatArray,
        state: PlannerState,
    ) -> IntArray:
        """Sequential search with the exact solver: one numba call per UAV (or per decision).

        Complete edges: :func:`~rigid_env.core.kernels.rigidity.decide_sequential` scores every
        UAV's candidates in one call; sparse edges: one
        :func:`~rigid_env.core.kernels.rigidity.score_candidates` call per UAV on its edge list.
        Same objective and ties (lowest index) as the generic path.
        """
        cfg = self.config
        smooth = cfg.scoring == "smooth"
        est = np.ascontiguousarray(state.estimate, dtype=np.float64)
        P = np.ascontiguousarray(P, dtype=np.float64)
        cand = np.ascontiguousarray(cand, dtype=np.float64)
        if cfg.edges == "complete":
            return np.asarray(
                kr.decide_sequential(P, cand, est, cfg.unit_rows, smooth, _SMOOTH_MIN_REL_SIGMA)
            )
        I, l = cand.shape[:2]
        mid = l // 2
        nr = P.shape[0]
        out = np.empty(I, dtype=np.int64)
        for i in range(I):
            base, uav, epoch = _sequential_framework(P, m_uav, m_epoch, cand, out, i, state)
            edges = np.ascontiguousarray(sparse_edges(uav, epoch), dtype=np.int64)
            scores = kr.score_candidates(
                base,
                nr + i,
                cand[i],
                mid,
                edges,
                False,
                cfg.unit_rows,
                smooth,
                _SMOOTH_MIN_REL_SIGMA,
            )
            out[i] = int(np.argmax(scores))
        return out
