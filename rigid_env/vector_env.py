"""A numpy-batched Gymnasium vector env: many episodes of the search scenario per call.

``gym.make_vec("rigid_env/RSSLocalization-v0", num_envs=1024,
vectorization_mode="vector_entry_point")`` returns :class:`RSSLocalizationVectorEnv`, which
steps every episode in one call of the shared :class:`~rigid_env.simulation.Simulation` (the
same code behind the single envs, so sub-env ``i`` equals a single env with the same seed and
actions).

Autoreset: ``AutoresetMode.NEXT_STEP`` (Gymnasium's default). When a sub-env ends
(terminated or truncated), the step that reports it returns its final observation and info;
the *next* call of :meth:`step` ignores that sub-env's action, resets it (continuing its own
random generator, as ``env.reset()`` without a seed does) and returns the reset observation
with reward 0 and both flags False.

Infos follow the Gymnasium vector convention: a dict of arrays with one entry per sub-env, and
for keys that not every sub-env has a boolean mask under ``"_" + key`` (``search_time_s``;
``reward_terms``, absent for sub-envs that were just reset).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from rigid_env.config import EstimatorConfig, RewardConfig, ScenarioConfig
from rigid_env.gym_env import check_action
from rigid_env.kernels import check_num_threads, kernel_threads
from rigid_env.observation import obs_bounds
from rigid_env.simulation import build_simulation
from rigid_env.state import PlannerState

__all__ = ["RSSLocalizationVectorEnv"]


class RSSLocalizationVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """``num_envs`` episodes of :class:`~rigid_env.gym_env.RSSLocalizationEnv`, batched.

    Parameters
    ----------
    num_envs : int
        Number of sub-envs (episodes stepped together), >= 1.
    config, estimator, reward, continuous_actions, terminate_on_success, **overrides
        As :class:`~rigid_env.gym_env.RSSLocalizationEnv`.
    render_mode : "rgb_array" or None
        ``render()`` returns one picture per sub-env.
    num_threads : int, optional
        Threads that the simulation kernels spread the sub-envs over (numba ``prange``;
        default: numba's, one per core). Each sub-env is computed on one thread, so the
        results do not depend on this number, only the speed.
    """

    metadata: dict[str, Any] = {
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": ["rgb_array"],
    }

    def __init__(
        self,
        num_envs: int = 1,
        config: ScenarioConfig | None = None,
        *,
        estimator: EstimatorConfig | None = None,
        reward: RewardConfig | None = None,
        continuous_actions: bool = False,
        terminate_on_success: bool = False,
        render_mode: str | None = None,
        num_threads: int | None = None,
        **overrides: Any,
    ) -> None:
        self.num_threads = check_num_threads(num_threads)
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.sim = build_simulation(
            config,
            overrides,
            estimator=estimator,
            reward=reward,
            terminate_on_success=terminate_on_success,
            render_mode=render_mode,
            render_modes=self.metadata["render_modes"],
            batch=int(num_envs),
        )
        self.config = scenario = self.sim.scenario
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.continuous_actions = bool(continuous_actions)
        I = scenario.num_uavs
        lo, hi = obs_bounds(I)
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
        self._renderer: Any = None

    # ------------------------------------------------------------------ API
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env; ``seed`` int ``s`` seeds sub-env ``i`` with ``s + i``."""
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)):
            if isinstance(seed, bool):
                raise ValueError(f"seed must be an int, a list of seeds or None, got {seed!r}")
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed must hold one seed per sub-env ({n}), got {len(seeds)}")
        rngs = [seeding.np_random(s)[0] for s in seeds]
        with kernel_threads(self.num_threads):
            self.sim.reset(np.arange(n), rngs)
        self._autoreset[:] = False
        return self.sim.central_observations(), self._infos(np.zeros(n, dtype=bool), None)

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        n, I, l = self.num_envs, self.config.num_uavs, self.config.num_headings
        if not self.sim.started.all():
            raise RuntimeError("step() called before reset(): call reset() first")
        a = check_action(
            actions, num_uavs=I, num_headings=l, continuous=self.continuous_actions, batch=n
        )
        reset_now = self._autoreset.copy()
        run = np.flatnonzero(~reset_now)
        rewards = np.zeros(n)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        terms = {k: np.zeros(n) for k in ("shaping", "success", "time")}
        with kernel_threads(self.num_threads):
            self._step_sim(a, reset_now, run, rewards, terminated, truncated, terms)
        self._autoreset = terminated | truncated
        obs = self.sim.central_observations()
        return obs, rewards, terminated, truncated, self._infos(reset_now, terms)

    def _step_sim(
        self,
        a: np.ndarray,
        reset_now: np.ndarray,
        run: np.ndarray,
        rewards: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        terms: dict[str, np.ndarray],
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
            for k, v in res.terms.items():
                terms[k][run] = v

    def _infos(self, was_reset: np.ndarray, terms: dict[str, np.ndarray] | None) -> dict[str, Any]:
        sim = self.sim
        reached = sim.search_epoch >= 0
        info: dict[str, Any] = {
            "epoch": sim.epoch.copy(),
            "_epoch": np.ones(self.num_envs, dtype=bool),
            "error_m": sim.error.copy(),
            "_error_m": np.ones(self.num_envs, dtype=bool),
            "success": sim.error <= self.config.success_radius_m,
            "_success": np.ones(self.num_envs, dtype=bool),
            "estimate": sim.estimate.copy(),
            "_estimate": np.ones(self.num_envs, dtype=bool),
            "num_measurements": (sim.epoch + 1) * self.config.num_uavs,
            "_num_measurements": np.ones(self.num_envs, dtype=bool),
            "sigma_k": sim.sigma_k.copy(),
            "_sigma_k": np.ones(self.num_envs, dtype=bool),
            "search_time_s": np.where(reached, sim.search_epoch * self.config.epoch_s, 0.0),
            "_search_time_s": reached,
        }
        if terms is not None:
            info["reward_terms"] = terms
            info["_reward_terms"] = ~was_reset
        return info

    def planner_state(self, i: int) -> PlannerState:
        """The planner-facing state of sub-env ``i``."""
        if not 0 <= i < self.num_envs:
            raise ValueError(f"i must lie in [0, {self.num_envs}), got {i}")
        return self.sim.planner_state(i)

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        from rigid_env.render import Renderer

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
