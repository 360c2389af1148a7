"""A numpy-batched Gymnasium vector env: many episodes of the search scenario per call.

``gym.make_vec("rigid_env/RSSLocalization-v0", num_envs=1024,
vectorization_mode="vector_entry_point")`` returns :class:`RSSLocalizationVectorEnv`, which
steps every episode in one call of the shared :class:`~rigid_env.core.simulation.Simulation` (the
same code behind the single envs, so sub-env ``i`` equals a single env with the same seed and
actions).

Autoreset (``autoreset_mode``, declared in ``metadata["autoreset_mode"]`` and as an attribute,
as Gymnasium's own vector envs do; Gymnasium 1.x semantics, https://farama.org/Vector-Autoreset-Mode):

``NEXT_STEP`` (default)
    The step that ends a sub-env returns its final observation and info; the *next* call of
    :meth:`step` ignores that sub-env's action, resets it (continuing its own random
    generator, as ``env.reset()`` without a seed does) and returns the reset observation with
    reward 0 and both flags False.
``SAME_STEP``
    The step that ends a sub-env resets it at once and returns the reset observation; the
    final observation is in ``info["final_obs"]`` (an object array, None for the others) and
    the final info in ``info["final_info"]``, each with its ``"_"`` mask.
``DISABLED``
    Nothing is reset by :meth:`step`; stepping an ended sub-env is an error. Reset the ended
    ones with ``reset(options={"reset_mask": mask})`` (the others keep their episode).

Infos follow the Gymnasium vector convention: a dict of arrays with one entry per sub-env and
a boolean mask under ``"_" + key``. Every key of :data:`rigid_env.core.info.INFO_KEYS` is there at
reset and at every step for every sub-env (masks all True), ``estimate`` of shape
``(num_envs, 2)``; a sub-env just autoreset reports its reset info (reward terms 0).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from rigid_env.core.config import (
    EstimatorConfig,
    ObservationConfig,
    ObservationKind,
    RewardConfig,
    ScenarioConfig,
    resolve_env_configs,
)
from rigid_env.core.info import REWARD_TERMS
from rigid_env.core.kernels import check_num_threads, kernel_threads
from rigid_env.core.observation import obs_bounds
from rigid_env.core.simulation import build_simulation
from rigid_env.core.state import PlannerState
from rigid_env.envs.gym_env import check_action, check_flag, check_num_envs, check_seed

__all__ = ["RSSLocalizationVectorEnv"]


class RSSLocalizationVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """``num_envs`` episodes of :class:`~rigid_env.envs.gym_env.RSSLocalizationEnv`, batched.

    Parameters
    ----------
    num_envs : int
        Number of sub-envs (episodes stepped together), >= 1.
    config, estimator, reward, continuous_actions, terminate_on_success, **overrides
        As :class:`~rigid_env.envs.gym_env.RSSLocalizationEnv`.
    observation, likelihood_cells
        As :class:`~rigid_env.envs.gym_env.RSSLocalizationEnv`: ``"vector"`` (default) or
        ``"likelihood"`` (the vector followed by a ``G x G`` likelihood image, ``G =
        likelihood_cells``; :mod:`rigid_env.core.observation`).
    render_mode : "rgb_array" or None
        ``render()`` returns one picture per sub-env.
    num_threads : int, optional
        Threads that the simulation kernels spread the sub-envs over (numba ``prange``;
        default: numba's, one per core). Each sub-env is computed on one thread, so the
        results do not depend on this number, only the speed.
    autoreset_mode : AutoresetMode or str
        ``"NextStep"`` (default), ``"SameStep"`` or ``"Disabled"`` (see the module docstring).
    max_episode_steps : int, optional
        What ``gym.make_vec`` passes from the registry (the scenario's horizon). The env
        truncates at ``horizon_epochs``; a larger value changes nothing, a smaller one is a
        ``ValueError`` (it would cut episodes short of the horizon their observation counts).
    """

    metadata: dict[str, Any] = {
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": ["rgb_array"],
        "render_fps": 10,
    }

    def __init__(
        self,
        num_envs: int = 1,
        config: ScenarioConfig | Mapping[str, Any] | None = None,
        *,
        estimator: EstimatorConfig | Mapping[str, Any] | None = None,
        reward: RewardConfig | Mapping[str, Any] | None = None,
        continuous_actions: bool = False,
        terminate_on_success: bool = False,
        render_mode: str | None = None,
        num_threads: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        observation: ObservationKind = "vector",
        likelihood_cells: int = 10,
        max_episode_steps: int | None = None,
        **overrides: Any,
    ) -> None:
        self.num_threads = check_num_threads(num_threads)
        check_num_envs(num_envs)
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            modes = [m.value for m in AutoresetMode]
            raise ValueError(
                f"autoreset_mode must be one of {modes}, got {autoreset_mode!r}"
            ) from None
        # per instance: the class's metadata is Gymnasium's default for every instance
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        scenario_cfg, estimator_cfg, reward_cfg = resolve_env_configs(
            "RSSLocalizationVectorEnv.__init__", config, estimator, reward, overrides
        )
        _check_episode_steps(max_episode_steps, scenario_cfg.horizon_epochs)
        obs_cfg = ObservationConfig(observation=observation, likelihood_cells=likelihood_cells)
        self.observation_config = obs_cfg
        self.sim = build_simulation(
            scenario_cfg,
            {},
            estimator=estimator_cfg,
            reward=reward_cfg,
            terminate_on_success=check_flag("terminate_on_success", terminate_on_success),
            render_mode=render_mode,
            render_modes=self.metadata["render_modes"],
            batch=int(num_envs),
            observation=obs_cfg,
        )
        self.config = scenario = self.sim.scenario
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.continuous_actions = check_flag("continuous_actions", continuous_actions)
        I = scenario.num_uavs
        lo, hi = obs_bounds(I, obs_cfg)
        self.single_observation_space = spaces.Box(lo, hi, dtype=np.float32)
        if self.continuous_actions:
            self.single_action_space: spaces.Space[Any] = spaces.Box(
                -1.0, 1.0, shape=(I,), dtype=np.float32
            )
        else:
            self.single_action_space = spaces.MultiDiscrete([scenario.num_headings] * I)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._last_terms = np.zeros((len(REWARD_TERMS), self.num_envs))
        self._renderer: Any = None

    # ------------------------------------------------------------------ API
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env, or those of ``options["reset_mask"]``.

        ``seed`` int ``s`` seeds sub-env ``i`` with ``s + i``; a list gives one seed (or None)
        per sub-env. Without a seed a sub-env continues its own generator (fresh entropy
        before its first episode), as a single env's ``reset()`` does. With
        ``options={"reset_mask": mask}`` (a bool array of shape ``(num_envs,)`` with at least
        one True, Gymnasium's partial reset) only the masked sub-envs are reset; the others
        keep their episode; the info has every key for every sub-env (the others' current
        values), its ``"_"`` masks True for the reset ones, as in Gymnasium's own vector envs.
        """
        self._check_open("reset")
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)):
            if isinstance(seed, bool):
                raise ValueError(f"seed must be an int, a list of seeds or None, got {seed!r}")
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = [check_seed(s) for s in seed]
            if len(seeds) != n:
                raise ValueError(f"seed must hold one seed per sub-env ({n}), got {len(seeds)}")
        mask = np.ones(n, dtype=bool) if options is None else options.get("reset_mask")
        if mask is None:
            mask = np.ones(n, dtype=bool)
        elif not isinstance(mask, np.ndarray) or mask.dtype != np.bool_:
            raise TypeError(f"options['reset_mask'] must be a numpy bool array, got {mask!r}")
        elif mask.shape != (n,) or not mask.any():
            raise ValueError(
                f"options['reset_mask'] must have shape ({n},) and hold a True, got {mask!r}"
            )
        idx = np.flatnonzero(mask)
        rngs = [
            self.sim.rngs[b]
            if seeds[b] is None and self.sim.started[b]
            else seeding.np_random(seeds[b])[0]
            for b in idx.tolist()
        ]
        with kernel_threads(self.num_threads):
            self.sim.reset(idx, rngs)
        self._autoreset[idx] = False
        terms = self._last_terms.copy()
        terms[:, idx] = 0.0
        self._last_terms = terms
        return self.sim.central_observations(), self._infos(terms, mask)

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        self._check_open("step")
        n, I, l = self.num_envs, self.config.num_uavs, self.config.num_headings
        if not self.sim.started.all():
            raise RuntimeError("step() called before reset(): call reset() first")
        a = check_action(
            actions, num_uavs=I, num_headings=l, continuous=self.continuous_actions, batch=n
        )
        mode = self.autoreset_mode
        reset_now = self._autoreset.copy()
        if mode == AutoresetMode.DISABLED and reset_now.any():
            raise RuntimeError(
                f"step() called on ended sub-envs {np.flatnonzero(reset_now).tolist()} with "
                "autoreset_mode=DISABLED: reset them with reset(options={'reset_mask': mask})"
            )
        if mode != AutoresetMode.NEXT_STEP:
            reset_now[:] = False
        run = np.flatnonzero(~reset_now)
        rewards = np.zeros(n)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        terms = np.zeros((len(REWARD_TERMS), n))
        with kernel_threads(self.num_threads):
            self._step_sim(a, reset_now, run, rewards, terminated, truncated, terms)
            ended = terminated | truncated
            info: dict[str, Any]
            if mode == AutoresetMode.SAME_STEP and ended.any():
                final_obs = np.full(n, None, dtype=object)
                pre = self.sim.central_observations()
                for b in np.flatnonzero(ended).tolist():
                    final_obs[b] = pre[b]
                final_info = _masked(self._infos(terms), ended)
                ridx = np.flatnonzero(ended)
                self.sim.reset(ridx, [self.sim.rngs[b] for b in ridx])
                terms[:, ridx] = 0.0
                self._autoreset[:] = False
                info = self._infos(terms)
                info.update(
                    final_obs=final_obs,
                    _final_obs=ended.copy(),
                    final_info=final_info,
                    _final_info=ended.copy(),
                )
            else:
                self._autoreset = ended
                info = self._infos(terms)
        self._last_terms = terms
        obs = self.sim.central_observations()
        return obs, rewards, terminated, truncated, info

    def _check_open(self, method: str) -> None:
        if self.closed:
            raise RuntimeError(
                f"{method}() called after close(): the env is closed; make a new one "
                "(gym.make_vec(...))"
            )

    def _step_sim(
        self,
        a: np.ndarray,
        reset_now: np.ndarray,
        run: np.ndarray,
        rewards: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        terms: np.ndarray,
    ) -> None:
        if reset_now.any():
            ridx = np.flatnonzero(reset_now)
            self.sim.reset(ridx, [self.sim.rngs[b] for b in ridx])
        if run.size:
            ar = a[run]
            if self.continuous_actions:
                headings = self.sim.headings_from_turns(ar, run)
            else:
                headings = self.sim.headings_from_actions(ar, run)
            res = self.sim.step(headings, run)
            rewards[run] = res.reward
            terminated[run] = res.terminated
            truncated[run] = res.truncated
            for j, t in enumerate(REWARD_TERMS):
                terms[j, run] = res.terms[t]

    def _infos(self, terms: np.ndarray, mask: np.ndarray | None = None) -> dict[str, Any]:
        """The vector info: every key of ``INFO_KEYS`` for every sub-env, masks ``mask``."""
        arrays = self.sim.info_arrays(dict(zip(REWARD_TERMS, terms, strict=True)))
        return _masked(arrays, np.ones(self.num_envs, dtype=bool) if mask is None else mask)

    def planner_state(self, i: int) -> PlannerState:
        """The planner-facing state of sub-env ``i``."""
        if not 0 <= i < self.num_envs:
            raise ValueError(f"i must lie in [0, {self.num_envs}), got {i}")
        return self.sim.planner_state(i)

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        from rigid_env.envs.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer()
        frames = []
        for b in range(self.num_envs):
            img = self._renderer.draw(self.sim, b)
            assert img is not None
            frames.append(img)
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        self._renderer = None


def _check_episode_steps(max_episode_steps: object, horizon: int) -> None:
    """Refuse a ``max_episode_steps`` that would cut episodes before the env's own horizon.

    ``gym.make_vec(..., vectorization_mode="vector_entry_point")`` passes the registered
    ``max_episode_steps`` (the scenario's horizon). The batched env truncates at
    ``horizon_epochs`` alone, so a limit above it changes nothing; a limit below it would cut
    episodes whose observation counts time to ``horizon_epochs``: refused, naming both.
    """
    if max_episode_steps is None:
        return
    if (
        isinstance(max_episode_steps, (bool, np.bool_))
        or not isinstance(max_episode_steps, (int, np.integer))
        or max_episode_steps < 1
    ):
        raise ValueError(
            f"max_episode_steps must be None or an integer >= 1, got {max_episode_steps!r}"
        )
    if max_episode_steps < horizon:
        raise ValueError(
            f"max_episode_steps={max_episode_steps} (gym.make_vec passes the registered one) is "
            f"below horizon_epochs={horizon}: the batched env truncates at horizon_epochs; "
            f"pass max_episode_steps={horizon} too, or a horizon_epochs of {max_episode_steps}"
        )


def _masked(arrays: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, Any]:
    """``arrays`` with Gymnasium's ``"_" + key`` mask (a copy of ``mask``) beside each key."""
    out: dict[str, Any] = {}
    for key, value in arrays.items():
        out[key] = value
        out["_" + key] = mask.copy()
    return out
