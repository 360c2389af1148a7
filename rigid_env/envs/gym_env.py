"""Gymnasium view of the search scenario: one agent steers every UAV."""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rigid_env.core.config import (
    EstimatorConfig,
    ObservationConfig,
    ObservationKind,
    RewardConfig,
    ScenarioConfig,
    resolve_env_configs,
)
from rigid_env.core.observation import obs_bounds
from rigid_env.core.simulation import build_simulation
from rigid_env.core.state import PlannerState

__all__ = ["RSSLocalizationEnv", "check_action", "check_flag"]


def check_action(
    action: Any,
    *,
    num_uavs: int,
    num_headings: int,
    continuous: bool,
    batch: int | None = None,
) -> np.ndarray:
    """Validate a joint action (or ``batch`` of them); return it as an array, or raise.

    Discrete: ``num_uavs`` integers in ``[0, num_headings)``. Continuous: ``num_uavs`` finite
    floats in ``[-1, 1]``. With ``batch``, the expected shape is ``(batch, num_uavs)``.

    A value of the wrong type (strings, booleans, floats for a discrete action, complex
    numbers) is a ``TypeError``; the wrong shape or a value out of range a ``ValueError``.
    """
    if isinstance(action, (list, tuple)) and any(isinstance(x, (bool, np.bool_)) for x in action):
        raise TypeError(f"action must not hold booleans, got {action!r}")  # [True, 3] -> [1, 3]
    a = np.asarray(action)
    # dtype kinds: i/u signed/unsigned integers, f floats; b (bool), U/S/O (text, objects) and
    # c (complex) are never actions, so "0.5" or True is not silently taken as 0.5 or index 1
    if a.dtype.kind not in ("iuf" if continuous else "iu"):
        want = "finite numbers" if continuous else "integer candidate indices"
        raise TypeError(f"action must hold {want}, got {action!r} (dtype {a.dtype})")
    shape = (num_uavs,) if batch is None else (batch, num_uavs)
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape}, got shape {a.shape}: {action!r}")
    if continuous:
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must hold finite numbers, got {action!r}")
        if np.any(np.abs(a) > 1.0):
            raise ValueError(f"action (turn fractions) must lie in [-1, 1], got {action!r}")
        return a.astype(np.float64)
    if a.size <= 64:  # one joint action: Python's min/max beat two numpy reductions
        flat = a.ravel().tolist()
        bad = bool(flat) and (min(flat) < 0 or max(flat) >= num_headings)
    else:
        bad = bool(np.any(a < 0) or np.any(a >= num_headings))
    if bad:
        raise ValueError(f"action indices must lie in [0, {num_headings}), got {action!r}")
    return a.astype(np.int64)


def check_flag(name: str, value: Any) -> bool:
    """``value`` as a bool, or ``TypeError``: ``bool("no")`` would be True."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be a bool, got {value!r}")
    return bool(value)


def check_num_envs(num_envs: Any) -> int:
    """``num_envs`` of a batched env as an int >= 1, or ``ValueError`` naming it."""
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    return int(num_envs)


def check_seed(seed: Any) -> Any:
    """A numpy integer seed as a Python int (Gymnasium's seeding takes only ``int``); any other
    value unchanged, for Gymnasium's own check (None, a negative or a non-integer seed)."""
    if isinstance(seed, numbers.Integral) and not isinstance(seed, (bool, np.bool_)):
        return int(seed)
    return seed


class RSSLocalizationEnv(gym.Env[np.ndarray, np.ndarray]):
    """UAV team locating a radio target from received signal strength.

    ## Description
    ``I`` UAVs fly at constant speed from a single base and measure the RSS of an emergency
    caller's phone once per epoch; a maximum-likelihood estimator fits the target position
    from all measurements so far. The agent chooses every UAV's next heading; an episode is a
    success from the first epoch at which the estimate lies within 50 m of the target (FCC
    E911). The scenario, defaults and baselines follow Lee & Seo, "Reducing Computational
    Complexity of Rigidity-Based UAV Trajectory Optimization for Real-Time Cooperative Target
    Localization" (arXiv 2502.11278); ``docs/method.md`` fixes what the paper leaves open.

    ## Action Space
    ``MultiDiscrete([l] * I)``: for each UAV the index of one of ``l = num_headings`` (41)
    candidate headings, evenly spaced over ``[-turn_limit, +turn_limit]`` (+-20 deg) around the
    current heading; index ``l // 2`` (20) keeps the heading. With ``continuous_actions=True``:
    ``Box(-1, 1, (I,))``, the turn as a fraction of the turn limit.

    ## Observation Space
    ``Box(low, high, (6 I + 7,), float32)``, normalised, each value clipped to its bound.
    ``L`` is the half-width of the estimator's search region (500 m; 250 m where the target is
    drawn in the 500 m square), ``x_hat`` the estimate.

    | Num | Observation | Min | Max |
    |---|---|---|---|
    | 6i+0, 6i+1 | UAV i position minus the estimate, / L [m / m] | -4 | 4 |
    | 6i+2, 6i+3 | cos, sin of UAV i heading | -1 | 1 |
    | 6i+4 | UAV i latest RSS as log-range ``(P0 - P) / (10 beta log10(L / s0))`` | -1 | 3 |
    | 6i+5 | UAV i distance from its start, / L | 0 | 4 |
    | 6I+0, 6I+1 | estimate minus region centre, / region half-width | -1 | 1 |
    | 6I+2 | ``log10(1 + sigma_major) / log10(1 + L)``, CRLB major-axis std [m] | 0 | 2 |
    | 6I+3 | the same for the minor axis | 0 | 2 |
    | 6I+4, 6I+5 | cos 2θ, sin 2θ of the major axis | -1 | 1 |
    | 6I+6 | elapsed fraction of the horizon ``t / T`` | 0 | 1 |

    With ``observation="likelihood"`` the vector is followed by a ``G x G`` image
    (``G = likelihood_cells``, 10): ``Box(low, high, (6 I + 7 + G^2,), float32)``.

    | Num | Observation | Min | Max |
    |---|---|---|---|
    | 6I+7+jG+i | max of ``exp(-(sse - min sse) / (2 sigma^2))`` over y-block j, x-block i | 0 | 1 |

    ``sse``: a cell's sum of squared dB residuals on the estimator's grid, ``sigma`` the
    shadowing std [dB]; blocks from the south-west corner (:mod:`rigid_env.core.observation`:
    the block rule and the layout).

    ## Rewards
    ``r_t = w_shaping (gamma Phi(s_{t+1}) - Phi(s_t)) + w_success [e_t <= 50 m] - w_time
    - w_accuracy log(1 + e_t / accuracy_scale_m)`` (:class:`~rigid_env.core.config.RewardConfig`;
    the accuracy term, privileged like the "error" potential, is off by default).
    ``Phi = sigma_k / rigidity_scale`` of the pruned rigidity framework (the
    ``rigidity_prune_k`` highest-RSS measurement positions plus a target vertex at the
    estimate), ``log det J / fim_scale`` for ``kind="fim"``,
    ``-log(1 + e_t / error_scale)`` for ``kind="error"`` (privileged: the estimate's error
    against the true target, which the simulator knows and the observation does not show), or
    0 for ``kind="sparse"``; ``Phi`` of a terminal state is 0. Each weighted term is in the info as
    ``reward_shaping``, ``reward_success``, ``reward_time`` and ``reward_accuracy``.

    ## Starting State
    UAV ``i`` at ``start_positions_m[i]`` (default (-125, -125 + 2.5 i)) with heading
    ``initial_heading_deg`` (0, east); each UAV measures once at its start; the target at
    ``target_position_m`` (0, 0), or drawn uniformly in ``target_region_m``.

    ## Episode End
    Termination: the estimate is within ``success_radius_m`` of the target, only with
    ``terminate_on_success=True`` (for training). Truncation: ``horizon_epochs`` (200) epochs.

    ## Arguments
    ``config`` (:class:`~rigid_env.core.config.ScenarioConfig`), any of its fields by keyword
    (applied on top of ``config``), ``estimator`` (:class:`~rigid_env.core.config.EstimatorConfig`),
    ``reward`` (:class:`~rigid_env.core.config.RewardConfig`), ``continuous_actions``,
    ``terminate_on_success``, ``observation`` ("vector", the default, or "likelihood": the
    vector followed by the likelihood image), ``likelihood_cells`` (``G``, 10; at most the
    estimator grid's cells per axis), ``render_mode`` ("rgb_array" or "human") and
    ``render_likelihood`` (draw the likelihood surface).

    ``config``, ``estimator`` and ``reward`` also accept a dict of the dataclass's fields
    (validated alike), so that ``gym.make(EnvSpec.from_json(env.spec.to_json()))`` rebuilds the
    env. Any other keyword is a ``TypeError`` ("got an unexpected keyword argument").

    ## Info
    The same flat keys at ``reset`` and at every ``step`` (:data:`rigid_env.core.info.INFO_KEYS`),
    each a number or a fixed-shape array:

    | Key | Type | Meaning |
    |---|---|---|
    | ``epoch`` | int | epochs elapsed, ``t`` |
    | ``error_m`` | float | distance of the estimate from the target [m] |
    | ``success`` | bool | the estimate is within ``success_radius_m`` now |
    | ``is_success`` | bool | the search has succeeded at some epoch so far (SB3 reads it) |
    | ``estimate`` | float64 (2,) | the estimate [m] |
    | ``num_measurements`` | int | measurements so far, ``(t + 1) I`` |
    | ``sigma_k`` | float | ``sigma_k`` of the reward's framework [m] |
    | ``search_time_s`` | float | time of the first success [s]; +inf until reached |
    | ``reward_shaping`` | float | the step's weighted shaping term (0 at reset) |
    | ``reward_success`` | float | the step's weighted success term (0 at reset) |
    | ``reward_time`` | float | the step's time cost ``-w_time`` (0 at reset) |
    | ``reward_accuracy`` | float | the step's accuracy term (0 at reset); the four sum to r |

    Heuristic planners read :attr:`state` (a :class:`~rigid_env.core.state.PlannerState`), which
    never holds the true target.

    ## Version History
    * v0: initial release. Later, without changing any result: flat, fixed info keys
      (``reward_<term>`` for the former nested ``reward_terms``, ``search_time_s`` +inf until
      reached, ``is_success``); configs accepted as dicts; the ``observation`` option
      (default "vector", the observation unchanged).
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        config: ScenarioConfig | Mapping[str, Any] | None = None,
        *,
        estimator: EstimatorConfig | Mapping[str, Any] | None = None,
        reward: RewardConfig | Mapping[str, Any] | None = None,
        continuous_actions: bool = False,
        terminate_on_success: bool = False,
        render_mode: str | None = None,
        render_likelihood: bool = False,
        observation: ObservationKind = "vector",
        likelihood_cells: int = 10,
        **overrides: Any,
    ) -> None:
        scenario_cfg, estimator_cfg, reward_cfg = resolve_env_configs(
            "RSSLocalizationEnv.__init__", config, estimator, reward, overrides
        )
        obs_cfg = ObservationConfig(observation=observation, likelihood_cells=likelihood_cells)
        self.sim = build_simulation(
            scenario_cfg,
            {},
            estimator=estimator_cfg,
            reward=reward_cfg,
            terminate_on_success=check_flag("terminate_on_success", terminate_on_success),
            render_mode=render_mode,
            render_modes=self.metadata["render_modes"],
            observation=obs_cfg,
        )
        self.observation_config = obs_cfg
        self.config = scenario = self.sim.scenario
        self.continuous_actions = check_flag("continuous_actions", continuous_actions)
        self.render_mode = render_mode
        self.render_likelihood = check_flag("render_likelihood", render_likelihood)
        I = scenario.num_uavs
        lo, hi = obs_bounds(I, obs_cfg)
        self.observation_space = spaces.Box(lo, hi, dtype=np.float32)
        if self.continuous_actions:
            self.action_space: spaces.Space[np.ndarray] = spaces.Box(
                -1.0, 1.0, shape=(I,), dtype=np.float32
            )
        else:
            self.action_space = spaces.MultiDiscrete([scenario.num_headings] * I)
        self._renderer: Any = None

    @property
    def state(self) -> PlannerState:
        """The planner-facing state of the running episode (read-only snapshot)."""
        return self.sim.planner_state(0)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=check_seed(seed))
        self.sim.reset([0], [self.np_random])
        obs = self.sim.central_observations()
        if self.render_mode == "human":
            self.render()
        return obs[0], self.sim.info(0)

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        if not self.sim.started[0]:
            raise RuntimeError("step() called before reset(): call env.reset() first")
        if self.sim.done[0]:
            raise RuntimeError("step() called after the episode ended: call env.reset() first")
        I, l = self.config.num_uavs, self.config.num_headings
        a = check_action(action, num_uavs=I, num_headings=l, continuous=self.continuous_actions)
        if self.continuous_actions:
            headings = self.sim.headings_from_turns(a[None])
        else:
            headings = self.sim.headings_from_actions(a[None])
        res = self.sim.step(headings)
        obs = self.sim.central_observations()
        if self.render_mode == "human":
            self.render()
        return (
            obs[0],
            float(res.reward[0]),
            bool(res.terminated[0]),
            bool(res.truncated[0]),
            self.sim.info(0, res.terms),
        )

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or 'human'"
            )
            return None
        if not self.sim.started[0]:
            raise RuntimeError("render() called before reset(): call env.reset() first")
        from rigid_env.envs.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(human=self.render_mode == "human")
        return self._renderer.draw(self.sim, 0, likelihood=self.render_likelihood)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
