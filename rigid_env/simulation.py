"""The world: UAVs, target, measurements, estimate, reward; one epoch of physics, no RL API.

:class:`Simulation` holds ``B`` episodes side by side (``B = 1`` behind the single Gymnasium and
PettingZoo envs), each with its own random generator, so that episode ``b`` of a batch evolves
exactly as a single episode with the same generator and actions. The Gymnasium view
(:mod:`rigid_env.gym_env`) and the PettingZoo view (:mod:`rigid_env.pettingzoo_env`) are thin
layers over it: there is one simulation, not two.

One epoch (:meth:`Simulation.step`): every UAV turns to its chosen heading and flies
``speed * epoch`` metres, measures the RSS, the estimator adds the measurements and refits, the
success and search time are updated, and the reward is computed (method.md sections 1, 2, 5, 6).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rigid_env._types import BoolArray, FloatArray, IntArray
from rigid_env.channel import mean_rss
from rigid_env.config import (
    EstimatorConfig,
    RewardConfig,
    ScenarioConfig,
    check_compatible,
    split_overrides,
)
from rigid_env.estimator import GridEstimator, _as_slice
from rigid_env.fim import fim_logdet, fisher_weights
from rigid_env.kinematics import advance, turn_offsets, wrap_angle
from rigid_env.observation import ObservationBuilder
from rigid_env.rigidity import sigma_k_sparse_batch
from rigid_env.rigidity_batch import sigma_k_batch
from rigid_env.state import PlannerState, _frozen

__all__ = ["Simulation", "StepResult", "build_simulation"]


@dataclass(frozen=True)
class StepResult:
    """What one epoch returns for the ``B`` episodes."""

    reward: FloatArray
    """``(B,)`` total reward"""
    terms: dict[str, FloatArray]
    """each weighted reward term, ``(B,)``"""
    terminated: BoolArray
    """``(B,)`` ended on success (only with ``terminate_on_success``)"""
    truncated: BoolArray
    """``(B,)`` reached the horizon"""


def build_simulation(
    config: ScenarioConfig | None,
    overrides: dict[str, Any],
    *,
    estimator: EstimatorConfig | None,
    reward: RewardConfig | None,
    terminate_on_success: bool,
    render_mode: str | None,
    render_modes: Sequence[str],
    batch: int = 1,
) -> Simulation:
    """The simulation behind an env view, from the view's constructor arguments.

    ``overrides`` are keyword arguments naming :class:`ScenarioConfig` fields (applied on top of
    ``config``); anything else is a ``TypeError``. A ``render_mode`` outside ``render_modes``
    is a ``ValueError``.
    """
    scenario, rest = split_overrides(config, overrides)
    if rest:
        raise TypeError(
            f"unknown keyword argument(s) {sorted(rest)}: not a ScenarioConfig field nor an "
            "env option"
        )
    if render_mode is not None and render_mode not in render_modes:
        raise ValueError(
            f"render_mode must be one of {list(render_modes)} or None, got {render_mode!r}"
        )
    return Simulation(
        scenario,
        estimator if estimator is not None else EstimatorConfig(),
        reward if reward is not None else RewardConfig(),
        batch=batch,
        terminate_on_success=terminate_on_success,
    )


class Simulation:
    """``B`` episodes of the search scenario, stepped together.

    Parameters
    ----------
    scenario, estimator, reward : the configs
    batch : int
        Number of episodes ``B``.
    terminate_on_success : bool
        End an episode at its first success (training); otherwise run the whole horizon.
    """

    def __init__(
        self,
        scenario: ScenarioConfig,
        estimator: EstimatorConfig,
        reward: RewardConfig,
        *,
        batch: int = 1,
        terminate_on_success: bool = False,
    ) -> None:
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise ValueError(f"batch must be an integer >= 1, got {batch!r}")
        check_compatible(scenario, estimator)
        self.scenario, self.estimator_config, self.reward_config = scenario, estimator, reward
        self.batch = B = int(batch)
        self.terminate_on_success = bool(terminate_on_success)
        I, H = scenario.num_uavs, scenario.horizon_epochs
        self.num_uavs = I
        self.offsets = turn_offsets(scenario.turn_limit_deg, scenario.num_headings)
        self.estimator = GridEstimator(scenario, estimator, B)
        self._starts = np.array(scenario.starts(), dtype=np.float64)
        self.obs = ObservationBuilder(scenario, estimator)

        self.rngs: list[np.random.Generator] = [np.random.default_rng(0) for _ in range(B)]
        self.target = np.zeros((B, 2))
        self.positions = np.zeros((B, I, 2))
        self.headings = np.zeros((B, I))
        self.epoch = np.zeros(B, dtype=np.int64)
        self.hist_pos = np.zeros((B, (H + 1) * I, 2))
        self.hist_rss = np.zeros((B, (H + 1) * I))
        self.estimate = np.zeros((B, 2))
        self.covariance = np.zeros((B, 2, 2))
        self.information = np.zeros((B, 2, 2))
        self.error = np.zeros(B)
        self.search_epoch = np.full(B, -1, dtype=np.int64)
        self.potential = np.zeros(B)
        self.sigma_k = np.zeros(B)
        self.done = np.ones(B, dtype=bool)
        self.started = np.zeros(B, dtype=bool)
        # The reward's pruned framework: the K highest-priority UAV vertices (a heap's content;
        # ties go to the more recent measurement, as in rigid_env.rigidity's queue).
        K = reward.rigidity_prune_k
        self.prune_k = (H + 1) * I if K is None else min(int(K), (H + 1) * I)
        self.kept_idx = np.zeros((B, self.prune_k), dtype=np.int64)
        self.kept_n = np.zeros(B, dtype=np.int64)
        self.kept_pri = np.zeros((B, self.prune_k))
        self._seq = np.arange((H + 1) * I)
        self.last_rss = np.zeros((B, I))

    # ------------------------------------------------------------------ episodes
    def reset(self, idx: Sequence[int] | IntArray, rngs: Sequence[np.random.Generator]) -> None:
        """Start new episodes ``idx``, each drawing from its generator in ``rngs``."""
        idx = np.asarray(idx, dtype=np.int64)
        cfg = self.scenario
        for j, b in enumerate(idx):
            self.rngs[b] = rngs[j]
            if cfg.target_sampling == "uniform":
                x0, x1, y0, y1 = cfg.target_region_m
                self.target[b] = rngs[j].uniform((x0, y0), (x1, y1))
            else:
                self.target[b] = cfg.target_position_m
        self.positions[idx] = self._starts
        self.headings[idx] = np.radians(cfg.initial_heading_deg)
        self.epoch[idx] = 0
        self.hist_pos[idx] = 0.0
        self.hist_rss[idx] = 0.0
        self.search_epoch[idx] = -1
        self.kept_n[idx] = 0
        self.done[idx] = False
        self.started[idx] = True
        self.estimator.reset(idx)
        self._measure(idx)
        self.potential[idx] = self._potential(idx)

    def step(self, headings: FloatArray, idx: IntArray | None = None) -> StepResult:
        """Advance episodes one epoch.

        Parameters
        ----------
        headings : ndarray of shape (b, I)
            The new headings [rad] of the stepped episodes.
        idx : ndarray of shape (b,), optional
            Which episodes to step (default: all, ``b = B``). Each must be running (reset and
            not yet ended). The result's arrays follow the order of ``idx``.
        """
        idx = np.arange(self.batch) if idx is None else np.asarray(idx, dtype=np.int64)
        if not self.started[idx].all():
            raise RuntimeError("step() called before reset(): reset every episode first")
        if self.done[idx].any():
            ended = idx[self.done[idx]].tolist()
            raise RuntimeError(f"step() called on ended episodes {ended}: reset them")
        cfg, rc = self.scenario, self.reward_config
        sel = _as_slice(idx, self.batch)
        ix: slice | IntArray = idx if sel is None else sel
        h = wrap_angle(headings)
        self.headings[ix] = h
        self.positions[ix] = advance(self.positions[ix], h, cfg.step_m)
        self.epoch[ix] += 1
        self._measure(idx)
        success = self.error[ix] <= cfg.success_radius_m
        terminated = success & self.terminate_on_success
        truncated = (self.epoch[ix] >= cfg.horizon_epochs) & ~terminated
        phi_new = self._potential(idx)
        phi_next = np.where(terminated, 0.0, phi_new)  # Phi(terminal) = 0 keeps shaping exact
        if rc.kind == "sparse":
            shaping = np.zeros(idx.size)
        else:
            shaping = rc.w_shaping * (rc.gamma * phi_next - self.potential[ix])
        terms = {
            "shaping": shaping,
            "success": rc.w_success * success.astype(np.float64),
            "time": np.full(idx.size, -rc.w_time),
        }
        self.potential[ix] = phi_new
        self.done[ix] = terminated | truncated
        reward = terms["shaping"] + terms["success"] + terms["time"]
        return StepResult(reward, terms, terminated, truncated)

    def headings_from_actions(self, actions: IntArray, idx: IntArray | None = None) -> FloatArray:
        """New headings (b, I) for candidate indices ``actions`` (b, I) of episodes ``idx``."""
        h = self.headings if idx is None else self.headings[idx]
        return np.asarray(h + self.offsets[actions])

    def headings_from_turns(self, turns: FloatArray, idx: IntArray | None = None) -> FloatArray:
        """New headings (b, I) for continuous turns in [-1, 1] (fractions of the turn limit)."""
        h = self.headings if idx is None else self.headings[idx]
        limit = np.radians(self.scenario.turn_limit_deg)
        return np.asarray(h + limit * np.clip(turns, -1.0, 1.0))

    # ------------------------------------------------------------------ internals
    def _measure(self, idx: IntArray) -> None:
        """Measure at the current positions of ``idx``; refit the estimate; update metrics."""
        I = self.num_uavs
        # contiguous episodes (every step of a batch without autoreset, and a single env) are
        # read through slices: views rather than gathered copies
        sel = _as_slice(idx, self.batch)
        ix: slice | IntArray = idx if sel is None else sel
        if idx.size == 1:
            b = int(idx[0])
            noise = self.rngs[b].standard_normal((1, I))
        else:
            noise = np.stack([self.rngs[b].standard_normal(I) for b in idx])
        cfg = self.scenario
        pos = self.positions[ix]
        rss = mean_rss(pos, self.target[ix][:, None, :], cfg) + cfg.shadowing_std_db * noise
        ep = self.epoch[ix]
        same_epoch = bool((ep == ep[0]).all())  # every episode at the same epoch: no padding
        if same_epoch:
            e0 = int(ep[0])
            slots = np.broadcast_to(np.arange(e0 * I, (e0 + 1) * I), (idx.size, I))
            self.hist_pos[ix, e0 * I : (e0 + 1) * I] = pos
            self.hist_rss[ix, e0 * I : (e0 + 1) * I] = rss
        else:
            slots = ep[:, None] * I + np.arange(I)  # (b, I) history slots, epoch-major
            self.hist_pos[idx[:, None], slots] = pos
            self.hist_rss[idx[:, None], slots] = rss
        self.last_rss[ix] = rss
        self.estimator.add(ix, pos, rss)
        n = int(ep.max() + 1) * I
        hp, hr = self.hist_pos[ix, :n], self.hist_rss[ix, :n]
        mask = None if same_epoch else self._seq[:n] < ((ep + 1) * I)[:, None]
        # warm start from the previous estimate (none yet right after reset, at epoch 0)
        prev = self.estimate[ix] if bool((ep > 0).all()) else None
        x = self.estimator.estimate(ix, hp, hr, mask, previous=prev)
        self.estimate[ix] = x
        self.covariance[ix], self.information[ix] = self.estimator.covariance(x, hp, mask)
        err = np.hypot(*(x - self.target[ix]).T)
        self.error[ix] = err
        first = (self.search_epoch[ix] < 0) & (err <= cfg.success_radius_m)
        if first.any():
            self.search_epoch[idx[first]] = ep[first]
        self._update_pruned(idx, slots, rss)

    def _update_pruned(self, idx: IntArray, slots: IntArray, rss: FloatArray) -> None:
        """Push this epoch's measurements into each episode's size-K queue.

        The queue keeps the K largest ``(priority, sequence)`` pairs, as a heap of size K would:
        a new measurement replaces the lowest kept one when its pair is larger (so among equal
        priorities the more recent measurement stays).
        """
        rc = self.reward_config
        if rc.kind != "rigidity" or rc.rigidity_priority == "fisher":
            return  # "fisher" priorities move with x_hat: recomputed in _kept_slots
        K = self.prune_k
        pri_all = rss if rc.rigidity_priority == "rss" else slots.astype(np.float64)
        if idx.size == 1:  # one episode (the single envs): the same rule on Python scalars
            b = int(idx[0])
            count = int(self.kept_n[b])
            kept, pri = self.kept_idx[b], self.kept_pri[b]
            for new, new_pri in zip(slots[0].tolist(), pri_all[0].tolist(), strict=True):
                if count < K:
                    kept[count], pri[count] = new, new_pri
                    count += 1
                    continue
                plist, klist = pri.tolist(), kept.tolist()
                low_pri = min(plist)
                low = min(
                    (k, j)
                    for j, (p, k) in enumerate(zip(plist, klist, strict=True))
                    if p == low_pri
                )[1]
                if new_pri > low_pri or (new_pri == low_pri and new > klist[low]):
                    kept[low], pri[low] = new, new_pri
            self.kept_n[b] = count
            return
        for j in range(slots.shape[1]):
            new, new_pri = slots[:, j], pri_all[:, j]
            n = self.kept_n[idx]
            room = n < K
            if room.all():
                self.kept_idx[idx, n] = new
                self.kept_pri[idx, n] = new_pri
                self.kept_n[idx] += 1
                continue
            a = idx[room]
            self.kept_idx[a, n[room]] = new[room]
            self.kept_pri[a, n[room]] = new_pri[room]
            self.kept_n[a] += 1
            full = idx[~room]
            pri, kept = self.kept_pri[full], self.kept_idx[full]
            rows = np.arange(full.size)
            low = pri.argmin(axis=1)
            low_pri = pri[rows, low]
            ties = (pri == low_pri[:, None]).sum(axis=1) > 1
            if ties.any():  # lowest (priority, sequence): among equal priorities the oldest
                low[ties] = np.lexsort((kept[ties], pri[ties]), axis=-1)[:, 0]
            low_seq = kept[rows, low]
            nf, npri = new[~room], new_pri[~room]
            wins = (npri > low_pri) | ((npri == low_pri) & (nf > low_seq))
            self.kept_idx[full[wins], low[wins]] = nf[wins]
            self.kept_pri[full[wins], low[wins]] = npri[wins]

    def _kept_slots(self, b: int) -> IntArray:
        """History slots of the UAV vertices in episode ``b``'s reward framework."""
        if self.reward_config.rigidity_priority == "fisher":
            n = int(self.epoch[b] + 1) * self.num_uavs
            pri = fisher_weights(self.hist_pos[b, :n], self.estimate[b], 1.0)
            # stable sort on the reversed sequence: ties go to the more recent measurement
            order = np.argsort(-pri[::-1], kind="stable")[: self.prune_k]
            return np.asarray(n - 1 - order)
        return np.asarray(self.kept_idx[b, : self.kept_n[b]])

    def _potential(self, idx: IntArray) -> FloatArray:
        rc = self.reward_config
        if rc.kind == "sparse":
            return np.zeros(idx.size)
        if rc.kind == "fim":
            return np.asarray(fim_logdet(self.information[idx]) / rc.fim_scale)
        # Framework: the kept UAV vertices plus a target vertex at the estimate. Episodes are
        # grouped by framework size so that each group is one batched solve.
        if rc.rigidity_priority == "fisher":
            slots = [self._kept_slots(int(b)) for b in idx]
            sizes = np.array([len(k) for k in slots])
            kept = np.zeros((idx.size, int(sizes.max())), dtype=np.int64)
            for j, k in enumerate(slots):
                kept[j, : len(k)] = k
        else:
            sizes = self.kept_n[idx]
            kept = self.kept_idx[idx]
        sig = np.empty(idx.size)
        I = self.num_uavs
        groups: list[tuple[int, IntArray | None]]
        if bool((sizes == sizes[0]).all()):
            groups = [(int(sizes[0]), None)]
        else:
            groups = [(int(size), np.flatnonzero(sizes == size)) for size in np.unique(sizes)]
        for size, sel in groups:
            eps = idx if sel is None else idx[sel]
            slot = kept[:, :size] if sel is None else kept[sel, :size]
            pts = np.empty((eps.size, size + 1, 2))
            pts[:, :size] = self.hist_pos[eps[:, None], slot]
            pts[:, size] = self.estimate[eps]
            if rc.rigidity_edges == "complete":
                out = sigma_k_batch(pts, unit_rows=rc.rigidity_unit_rows)
            else:
                meta = np.full((eps.size, size + 1, 2), -1, dtype=np.int64)
                meta[:, :size, 0] = slot % I
                meta[:, :size, 1] = slot // I
                out = sigma_k_sparse_batch(pts, meta, unit_rows=rc.rigidity_unit_rows)
            if sel is None:
                sig[:] = out
            else:
                sig[sel] = out
        self.sigma_k[idx] = sig
        return sig / rc.rigidity_scale

    # ------------------------------------------------------------------ views
    def central_observations(self) -> FloatArray:
        """Central observations, ``ndarray of shape (B, 6 I + 7)``, float32."""
        return self.obs.central(
            self.positions, self.headings, self.estimate, self.covariance, self.last_rss, self.epoch
        )

    def agent_observations(self, central: FloatArray | None = None) -> FloatArray:
        """Per-UAV observations, ``ndarray of shape (B, I, 6 I + 7)``, float32."""
        return self.obs.per_agent(self.central_observations() if central is None else central)

    def info(self, b: int, terms: dict[str, FloatArray] | None = None) -> dict[str, object]:
        """The info dict of episode ``b`` (plain Python floats, bools and small arrays)."""
        out: dict[str, object] = {
            "epoch": int(self.epoch[b]),
            "error_m": float(self.error[b]),
            "success": bool(self.error[b] <= self.scenario.success_radius_m),
            "estimate": self.estimate[b].copy(),
            "num_measurements": int(self.epoch[b] + 1) * self.num_uavs,
            "sigma_k": float(self.sigma_k[b]),
        }
        if self.search_epoch[b] >= 0:
            out["search_time_s"] = float(self.search_epoch[b]) * self.scenario.epoch_s
        if terms is not None:
            out["reward_terms"] = {k: float(v[b]) for k, v in terms.items()}
        return out

    def planner_state(self, b: int = 0) -> PlannerState:
        """The read-only :class:`~rigid_env.state.PlannerState` of episode ``b``."""
        if not self.started[b]:
            raise RuntimeError("no state before reset(): call reset() first")
        I = self.num_uavs
        n = int(self.epoch[b] + 1) * I
        seq = self._seq[:n]
        return PlannerState(
            epoch=int(self.epoch[b]),
            positions=_frozen(self.positions[b]),
            headings=_frozen(self.headings[b]),
            measurement_positions=_frozen(self.hist_pos[b, :n]),
            measurement_rss_dbm=_frozen(self.hist_rss[b, :n]),
            measurement_uav=_frozen(seq % I),
            measurement_epoch=_frozen(seq // I),
            estimate=_frozen(self.estimate[b]),
            covariance=_frozen(self.covariance[b]),
            config=self.scenario,
        )
