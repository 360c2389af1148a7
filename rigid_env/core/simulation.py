"""The world: UAVs, target, measurements, estimate, reward; one epoch of physics, no RL API.

:class:`Simulation` holds ``B`` episodes side by side (``B = 1`` behind the single Gymnasium and
PettingZoo envs), each with its own random generator, so that episode ``b`` of a batch evolves
exactly as a single episode with the same generator and actions. The Gymnasium view
(:mod:`rigid_env.envs.gym_env`) and the PettingZoo view (:mod:`rigid_env.envs.pettingzoo_env`)
are thin layers over it: there is one simulation, not two.

One epoch (:meth:`Simulation.step`): every UAV turns to its chosen heading and flies
``speed * epoch`` metres, the target moves (when it does), every UAV measures the RSS, the
estimator adds the measurements and refits, the success and search time are updated, the
episode's end is decided and the reward is computed (method.md sections 1, 2, 5, 6): the
stages of :mod:`rigid_env.core.kernels.stages`, run by one kernel call with the parameters
:func:`rigid_env.core.stages.stage_params` built once here. Nothing of the reward is computed
in Python.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rigid_env._types import BoolArray, FloatArray, IntArray
from rigid_env.core.config import (
    EstimatorConfig,
    ObservationConfig,
    RewardConfig,
    ScenarioConfig,
    check_compatible,
    estimator_for,
    split_overrides,
)
from rigid_env.core.estimator import GridEstimator
from rigid_env.core.info import REWARD_TERMS
from rigid_env.core.kernels import epoch as kernels
from rigid_env.core.kernels.stages import TRUTH_DTYPE
from rigid_env.core.kinematics import turn_offsets
from rigid_env.core.motion import TARGET_MOTIONS
from rigid_env.core.observation import ObservationBuilder
from rigid_env.core.stages import draw_channel, stage_params
from rigid_env.core.state import PlannerState, _frozen

__all__ = ["Simulation", "StepResult", "build_simulation"]

_PARALLEL_MIN = 4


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
    observation: ObservationConfig | None = None,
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
        estimator_for(scenario, estimator),
        reward if reward is not None else RewardConfig(),
        batch=batch,
        terminate_on_success=terminate_on_success,
        observation=observation,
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
    observation : ObservationConfig, optional
        The observation layout of :meth:`central_observations` (default: the vector).
    """

    def __init__(
        self,
        scenario: ScenarioConfig,
        estimator: EstimatorConfig,
        reward: RewardConfig,
        *,
        batch: int = 1,
        terminate_on_success: bool = False,
        observation: ObservationConfig | None = None,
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
        self.obs = ObservationBuilder(scenario, estimator, observation)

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
        # ties go to the more recent measurement, as in rigid_env.core.rigidity's queue).
        K = reward.rigidity_prune_k
        self.prune_k = (H + 1) * I if K is None else min(int(K), (H + 1) * I)
        self.kept_idx = np.zeros((B, self.prune_k), dtype=np.int64)
        self.kept_n = np.zeros(B, dtype=np.int64)
        self.kept_pri = np.zeros((B, self.prune_k))
        self._seq = np.arange((H + 1) * I)
        self.last_rss = np.zeros((B, I))
        self.noise = np.zeros((B, H + 1, I))  # standard-normal shadowing, drawn at reset
        self.frame = np.zeros((B, self.prune_k + 1, 2))  # the reward's framework (kernel)
        self.frame_n = np.zeros(B, dtype=np.int64)
        self._all = np.arange(B, dtype=np.int64)
        self._no_headings = np.zeros((B, I))
        # the episode's true channel: the nominal one unless drawn at reset from a range
        self.chan = np.zeros(B, dtype=TRUTH_DTYPE)
        self.chan["tx_power_dbm"] = scenario.tx_power_dbm
        self.chan["c"] = self.estimator.c
        self.chan["sigma"] = scenario.shadowing_std_db
        self._channel_drawn = (
            scenario.path_loss_exponent_range is not None
            or scenario.shadowing_std_range_db is not None
            or scenario.tx_power_range_dbm is not None
        )
        # the target's trajectory (drawn at reset; none for a static target)
        self._motion = (
            None if scenario.target_motion == "static" else TARGET_MOTIONS[scenario.target_motion]
        )
        self.target_path = np.zeros((B, H + 1, 2) if self._motion is not None else (1, 1, 2))
        est = self.estimator
        self._const = (est.grid_x, est.grid_y, est.region)
        self._params = stage_params(
            scenario, estimator, reward, terminate_on_success=self.terminate_on_success
        )
        self._state_arrays = (
            self.noise, self.chan, self.target_path, self.target, self.positions,
            self.headings, self.epoch, self.hist_pos, self.hist_rss, self.last_rss, est.sse,
            est.moments, self.estimate, self.covariance, self.information,
            self.error, self.search_epoch, self.kept_idx, self.kept_pri, self.kept_n,
            self.frame, self.frame_n, self.potential, self.sigma_k, self.done,
        )  # fmt: skip
        self._no_out = np.zeros((6, B))

    # ------------------------------------------------------------------ episodes
    def reset(self, idx: Sequence[int] | IntArray, rngs: Sequence[np.random.Generator]) -> None:
        """Start new episodes ``idx``, each drawing from its generator in ``rngs``.

        The generator gives the target (when drawn) and then, at once, the shadowing of every
        epoch of the episode (one standard normal per UAV and epoch, epoch-major: the same
        values as drawing each epoch's ``I`` in turn); then, only where the scenario has them,
        the true channel (:func:`~rigid_env.core.stages.draw_channel`) and the target's
        trajectory (:mod:`rigid_env.core.motion`).
        """
        idx = np.ascontiguousarray(idx, dtype=np.int64)
        cfg = self.scenario
        shape = self.noise.shape[1:]
        for j, b in enumerate(idx.tolist()):
            self.rngs[b] = rng = rngs[j]
            if cfg.target_sampling == "uniform":
                x0, x1, y0, y1 = cfg.target_region_m
                self.target[b] = rng.uniform((x0, y0), (x1, y1))
            else:
                self.target[b] = cfg.target_position_m
            self.noise[b] = rng.standard_normal(shape)
            if self._channel_drawn:
                self.chan[b] = draw_channel(rng, cfg)
            if self._motion is not None:
                path = np.asarray(self._motion(rng, self.target[b].copy(), cfg), dtype=np.float64)
                if path.shape != self.target_path.shape[1:]:
                    raise ValueError(
                        f"target motion {cfg.target_motion!r} must return a path of shape "
                        f"{self.target_path.shape[1:]}, got {path.shape}"
                    )
                self.target_path[b] = path
        self.positions[idx] = self._starts
        self.headings[idx] = np.radians(cfg.initial_heading_deg)
        self.epoch[idx] = 0
        self.search_epoch[idx] = -1
        self.kept_n[idx] = 0
        self.done[idx] = False
        self.started[idx] = True
        self.estimator.reset(idx)
        self._epoch(idx, None, self._no_out)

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
        idx = self._all if idx is None else np.ascontiguousarray(idx, dtype=np.int64)
        if idx.size == 1:  # one episode (the single envs): scalar checks
            b = int(idx[0])
            started, ended = bool(self.started[b]), [b] if self.done[b] else []
        else:
            started, ended = bool(self.started[idx].all()), idx[self.done[idx]].tolist()
        if not started:
            raise RuntimeError("step() called before reset(): reset every episode first")
        if ended:
            raise RuntimeError(f"step() called on ended episodes {ended}: reset them")
        rc = self.reward_config
        out = np.zeros((6, idx.size))
        self._epoch(idx, np.ascontiguousarray(headings, dtype=np.float64), out)
        terminated, truncated = out[3] > 0.0, out[4] > 0.0
        terms = {
            "shaping": out[1],
            "success": rc.w_success * out[2],
            "time": np.full(idx.size, -rc.w_time),
            "accuracy": out[5],
        }
        return StepResult(out[0], terms, terminated, truncated)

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
    def _epoch(self, idx: IntArray, headings: FloatArray | None, out: FloatArray) -> None:
        """One epoch of ``idx`` in the kernel: fly (unless a reset), measure, estimate, reward.

        ``out`` (6, b) receives the reward, shaping, success, terminated, truncated and the
        accuracy term.
        """
        fly = headings is not None
        new = self._no_headings if headings is None else headings
        # one thread below a few episodes: starting the thread pool costs more than it saves
        run = kernels.epoch_batch if idx.size >= _PARALLEL_MIN else kernels.epoch_serial
        run(idx, fly, new, self.scenario.step_m, self._state_arrays, self._const, self._params,
            out)  # fmt: skip

    def _state(self) -> tuple[np.ndarray, ...]:
        """The batch arrays the epoch kernel updates, in the order of its ``STATE_FIELDS``."""
        return self._state_arrays

    # ------------------------------------------------------------------ views
    def central_observations(self) -> FloatArray:
        """Central observations, ``ndarray of shape (B, D)``, float32 (``D = 6 I + 7``, plus
        ``G^2`` with the likelihood image; :mod:`rigid_env.core.observation`)."""
        return self.obs.central(
            self.positions, self.headings, self.estimate, self.covariance, self.last_rss,
            self.epoch, self.estimator.sse,
        )  # fmt: skip

    def agent_observations(self, central: FloatArray | None = None) -> FloatArray:
        """Per-UAV observations, ``ndarray of shape (B, I, D')``, float32: row ``i`` of an
        episode is UAV ``i``'s view (own block first), followed by its identity when the
        observation option asks for one (``D' = D + I``, ``D + 1`` or ``D``;
        :func:`~rigid_env.core.observation.agent_obs_size`). Every multi-agent view reads
        this one computation."""
        return self.obs.per_agent(self.central_observations() if central is None else central)

    def info(self, b: int, terms: dict[str, FloatArray] | None = None) -> dict[str, object]:
        """The info dict of episode ``b``: the keys of :data:`rigid_env.core.info.INFO_KEYS`.

        numpy scalars (``int64``, ``float64``, ``bool_``: they carry a dtype, which TorchRL's
        info reader needs) and a ``(2,)`` estimate; the same keys at reset and after a step
        (``terms``: the step's weighted reward terms, ``(B,)`` each; None at reset, when every
        term is 0). ``search_time_s`` is +inf until the search succeeds.
        """
        # the same keys, order and types as info_arrays(...)[k][0], from scalars (a single
        # env's step pays for this dict every call)
        ep, err, st = self.epoch[b], self.error[b], self.search_epoch[b]
        out: dict[str, object] = {
            "epoch": ep,
            "error_m": err,
            "success": err <= self.scenario.success_radius_m,
            "is_success": st >= 0,
            "estimate": self.estimate[b].copy(),
            "num_measurements": (ep + 1) * self.num_uavs,
            "sigma_k": self.sigma_k[b],
            "search_time_s": st * self.scenario.epoch_s if st >= 0 else np.float64(np.inf),
        }
        for t in REWARD_TERMS:
            out[f"reward_{t}"] = np.float64(0.0) if terms is None else np.float64(terms[t][b])
        return out

    def info_arrays(
        self, terms: dict[str, FloatArray] | None = None, idx: IntArray | None = None
    ) -> dict[str, np.ndarray]:
        """:meth:`info` of episodes ``idx`` (default all) as arrays with a leading episode axis.

        ``terms`` as in :meth:`info`, one entry per episode of ``idx``; None gives zeros.
        """
        sel = self._all if idx is None else np.asarray(idx, dtype=np.int64)
        st = self.search_epoch[sel]
        out: dict[str, np.ndarray] = {
            "epoch": self.epoch[sel].copy(),
            "error_m": self.error[sel].copy(),
            "success": self.error[sel] <= self.scenario.success_radius_m,
            "is_success": st >= 0,
            "estimate": self.estimate[sel].copy(),
            "num_measurements": (self.epoch[sel] + 1) * self.num_uavs,
            "sigma_k": self.sigma_k[sel].copy(),
            "search_time_s": np.where(st >= 0, st * self.scenario.epoch_s, np.inf),
        }
        for t in REWARD_TERMS:
            out[f"reward_{t}"] = (
                np.zeros(sel.size) if terms is None else np.asarray(terms[t], dtype=np.float64)
            )
        return out

    def planner_state(self, b: int = 0) -> PlannerState:
        """The read-only :class:`~rigid_env.core.state.PlannerState` of episode ``b``."""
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
            grid_sse=_frozen(self.estimator.sse[b]),
            estimator=self.estimator_config,
        )
