"""PettingZoo view of the search scenario: one agent per UAV, a shared team reward.

| Import             | `from rigid_env import parallel_env` (or `env` for AEC)              |
|--------------------|----------------------------------------------------------------------|
| Actions            | Discrete (Box with `continuous_actions=True`)                        |
| Parallel API       | Yes                                                                  |
| Manual Control     | No                                                                   |
| Agents             | `agents = ['uav_0', 'uav_1', ...]`                                   |
| Number of agents   | `num_uavs` (2)                                                       |
| Action shape       | `()` (`(1,)` continuous)                                             |
| Action values      | `Discrete(41)`: candidate heading, 20 keeps it (`[-1, 1]`)           |
| Observation shape  | `(6 I + 7 + G^2 + k,)`: `G^2` with `observation="likelihood"`, else 0 |
| Agent identity     | `agent_id`: `"none"` (k = 0), `"onehot"` (k = I), `"index"` (k = 1)  |
| Observation values | normalised, see :class:`rigid_env.envs.gym_env.RSSLocalizationEnv`   |
| State shape        | the Gymnasium env's observation (no identity)                        |

Each UAV observes the same features as the Gymnasium observation, with its own block first and
the other UAVs in cyclic order after it, so a policy shared by all UAVs sees "itself" in the
same place; with ``observation="likelihood"`` the ``G x G`` likelihood image (global, the same
for every UAV) follows each agent's vector. ``agent_id`` (``"none"`` by default, ``"onehot"``,
``"index"``) appends the agent's identity last (:mod:`rigid_env.core.observation`): the UAVs of
the default scenarios start 2.5 m apart from one base with one heading, so their views are
nearly identical, and one deterministic policy shared by all of them (parameter sharing, SB3's
``--mode shared``) then flies them together; the identity lets it send them apart. The state
(``state()``, ``state_space``) is the central observation, without identity. Every agent gets
the team reward (the Gymnasium env's reward), the same ``terminations`` / ``truncations``, and
the Gymnasium env's info: the same flat keys at ``reset`` and every ``step``
(:data:`rigid_env.core.info.INFO_KEYS`, each a number or a ``(2,)`` array), so TorchRL's and
BenchMARL's ``PettingZooWrapper`` can give them specs. ``observation_spaces`` /
``action_spaces`` dicts sit beside the methods. ``max_cycles`` is the horizon in epochs
(``horizon_epochs``). The simulation is the Gymnasium env's
(:class:`rigid_env.core.simulation.Simulation`): there is one implementation of the physics.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec, wrappers

from rigid_env.core.config import (
    AgentIdKind,
    EstimatorConfig,
    ObservationConfig,
    ObservationKind,
    RewardConfig,
    ScenarioConfig,
    resolve_env_configs,
)
from rigid_env.core.observation import agent_obs_bounds, obs_bounds
from rigid_env.core.simulation import build_simulation
from rigid_env.core.state import PlannerState
from rigid_env.envs.gym_env import check_action, check_flag, check_seed

__all__ = ["RSSLocalizationParallelEnv", "env", "parallel_env", "raw_env"]


def _agent_action(value: Any, agent: str, kinds: str) -> np.ndarray:
    """One agent's action as an array of one value whose dtype kind is in ``kinds``; else
    ``TypeError`` (the type) or ``ValueError`` (not one value), naming the agent.

    Booleans, strings and other objects are refused rather than converted: ``True`` is not
    index 1 and ``"0.5"`` is not 0.5.
    """
    v = np.asarray(value)
    if v.dtype.kind not in kinds:
        want = "an integer candidate index" if kinds == "iu" else "a number (turn fraction)"
        raise TypeError(f"the action of {agent} must be {want}, got {value!r} (dtype {v.dtype})")
    if v.size != 1:  # any one-value shape: (), (1,), (1, 1) as some libraries batch it
        want = "candidate index (shape () or (1,))" if kinds == "iu" else "turn fraction"
        raise ValueError(
            f"the action of {agent} must be one {want}{'' if kinds == 'iu' else ' (shape (1,))'}"
            f", got shape {v.shape}: {value!r}"
        )
    return v


class RSSLocalizationParallelEnv(ParallelEnv[str, np.ndarray, Any]):
    """PettingZoo ParallelEnv of the search scenario (see the module docstring)."""

    metadata: dict[str, Any] = {
        "name": "rss_localization_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        config: ScenarioConfig | Mapping[str, Any] | None = None,
        *,
        estimator: EstimatorConfig | Mapping[str, Any] | None = None,
        reward: RewardConfig | Mapping[str, Any] | None = None,
        continuous_actions: bool = False,
        terminate_on_success: bool = False,
        max_cycles: int | None = None,
        render_mode: str | None = None,
        render_likelihood: bool = False,
        observation: ObservationKind = "vector",
        likelihood_cells: int = 10,
        agent_id: AgentIdKind = "none",
        **overrides: Any,
    ) -> None:
        if max_cycles is not None:
            overrides = {**overrides, "horizon_epochs": max_cycles}
        scenario_cfg, estimator_cfg, reward_cfg = resolve_env_configs(
            "RSSLocalizationParallelEnv.__init__", config, estimator, reward, overrides
        )
        obs_cfg = ObservationConfig(
            observation=observation, likelihood_cells=likelihood_cells, agent_id=agent_id
        )
        self.observation_config = obs_cfg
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
        self.config = scenario = self.sim.scenario
        self.continuous_actions = check_flag("continuous_actions", continuous_actions)
        self.render_mode = render_mode
        self.render_likelihood = check_flag("render_likelihood", render_likelihood)
        self.possible_agents = [f"uav_{i}" for i in range(scenario.num_uavs)]
        self.agents: list[str] = []
        self.max_cycles = scenario.horizon_epochs
        lo, hi = agent_obs_bounds(scenario.num_uavs, obs_cfg)
        self._obs_space = spaces.Box(lo, hi, dtype=np.float32)
        self.state_space = spaces.Box(*obs_bounds(scenario.num_uavs, obs_cfg), dtype=np.float32)
        self._act_space: spaces.Space[Any] = (
            spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
            if self.continuous_actions
            else spaces.Discrete(scenario.num_headings)
        )
        # PettingZoo's convention: the dicts beside the methods (skrl and others read the
        # dicts); both give the same object on every call, as PettingZoo asks.
        self.observation_spaces: dict[str, spaces.Space[Any]] = {
            a: self._obs_space for a in self.possible_agents
        }
        self.action_spaces: dict[str, spaces.Space[Any]] = {
            a: self._act_space for a in self.possible_agents
        }
        self._np_random: np.random.Generator | None = None
        self._renderer: Any = None

    def observation_space(self, agent: str) -> spaces.Space[Any]:
        self._check_agent(agent)
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space[Any]:
        self._check_agent(agent)
        return self.action_spaces[agent]

    def _check_agent(self, agent: str) -> None:
        if agent not in self.possible_agents:
            raise ValueError(f"agent must be one of {self.possible_agents}, got {agent!r}")

    @property
    def planner_state(self) -> PlannerState:
        """The planner-facing state of the running episode (read-only snapshot)."""
        return self.sim.planner_state(0)

    def state(self) -> np.ndarray:
        """Global state: the Gymnasium env's (central) observation."""
        if not self.sim.started[0]:
            raise RuntimeError("state() called before reset(): call reset() first")
        return self.sim.central_observations()[0]

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(check_seed(seed))
        self.sim.reset([0], [self._np_random])
        self.agents = list(self.possible_agents)
        per = self.sim.agent_observations()
        info = self.sim.info(0)
        if self.render_mode == "human":
            self.render()
        return (
            {a: per[0, i] for i, a in enumerate(self.agents)},
            {a: dict(info) for a in self.agents},
        )

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        if not self.sim.started[0]:
            raise RuntimeError("step() called before reset(): call reset() first")
        if not self.agents:
            raise RuntimeError("step() called after the episode ended: call reset() first")
        missing = [a for a in self.agents if a not in actions]
        extra = [a for a in actions if a not in self.agents]
        if missing or extra:
            raise ValueError(
                f"actions must hold one action for each of {self.agents}; missing {missing}, "
                f"unknown {extra}"
            )
        I, l = self.config.num_uavs, self.config.num_headings
        if self.continuous_actions:
            joint = [_agent_action(actions[a], a, "fiu").reshape(1) for a in self.agents]
            a = check_action(np.concatenate(joint), num_uavs=I, num_headings=l, continuous=True)
            headings = self.sim.headings_from_turns(a[None])
        else:
            # one int per agent: np.array of mixed int64/uint64 scalars would be float64
            joint_d = np.array(
                [int(_agent_action(actions[a], a, "iu").reshape(())) for a in self.agents],
                dtype=np.int64,
            )
            a = check_action(joint_d, num_uavs=I, num_headings=l, continuous=False)
            headings = self.sim.headings_from_actions(a[None])
        res = self.sim.step(headings)
        per = self.sim.agent_observations()
        info = self.sim.info(0, res.terms)
        r, term, trunc = float(res.reward[0]), bool(res.terminated[0]), bool(res.truncated[0])
        agents = self.agents
        out = (
            {a: per[0, i] for i, a in enumerate(agents)},
            {a: r for a in agents},
            {a: term for a in agents},
            {a: trunc for a in agents},
            {a: dict(info) for a in agents},
        )
        if term or trunc:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return out

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        if not self.sim.started[0]:
            raise RuntimeError("render() called before reset(): call reset() first")
        from rigid_env.envs.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(human=self.render_mode == "human")
        return self._renderer.draw(self.sim, 0, likelihood=self.render_likelihood)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def parallel_env(**kwargs: Any) -> RSSLocalizationParallelEnv:
    """The PettingZoo ParallelEnv; keywords as :class:`RSSLocalizationParallelEnv`."""
    return RSSLocalizationParallelEnv(**kwargs)


def raw_env(**kwargs: Any) -> Any:
    """The AEC env without wrappers (``parallel_to_aec`` of :func:`parallel_env`)."""
    return parallel_to_aec(parallel_env(**kwargs))


def env(**kwargs: Any) -> Any:
    """The AEC env with PettingZoo's standard wrappers."""
    e = raw_env(**kwargs)
    if not kwargs.get("continuous_actions", False):
        e = wrappers.AssertOutOfBoundsWrapper(e)
    return wrappers.OrderEnforcingWrapper(e)
