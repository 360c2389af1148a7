"""stable-baselines3 ``VecEnv`` adapters: a PettingZoo parallel env, and the batched kernel.

:class:`SharedBatchedVecEnv`
    ``N`` episodes of the multi-agent scenario stepped in one
    :class:`~rigid_env.core.simulation.Simulation` call, as ``N * I`` SB3 slots: slot ``k`` is
    UAV ``k % I`` of episode ``k // I``, on its own per-agent observation (with the agent
    identity option). One policy acting in every slot is a policy *shared* by all UAVs
    (parameter sharing). Used for ``rigid-env train --mode shared`` (``--vec auto``/``batched``).
:class:`ParallelEnvVecEnv`
    ``n`` copies of a PettingZoo ``ParallelEnv`` whose agents are homogeneous (one observation
    and one action space) as ``n * I`` SB3 slots, the same slot order: for any PettingZoo env
    (a user's own included; no SuperSuit), one ``env.step`` per copy and step. ``rigid-env
    train --mode shared --vec pettingzoo`` runs it on copies of
    :class:`~rigid_env.envs.pettingzoo_env.RSSLocalizationParallelEnv` (the path before the
    batched one; slot for slot the same trajectories).
:class:`BatchedVecEnv`
    :class:`rigid_env.envs.vector_env.RSSLocalizationVectorEnv` (``N`` episodes stepped in one
    numpy call) as an SB3 ``VecEnv`` with ``N`` slots, for ``--mode central --vec batched``.

Both follow SB3's ``VecEnv`` contract: ``reset()`` returns the observations only (the reset
infos go to ``reset_infos``); ``step()`` returns ``(obs, rewards, dones, infos)`` with ``dones =
terminated or truncated`` and a list of one info dict per slot; a slot that ended is reset in
the same call, its last observation is in ``infos[k]["terminal_observation"]``, and
``infos[k]["TimeLimit.truncated"]`` is True when it ended by truncation and not by termination
(SB3 then bootstraps the value of the terminal observation). ``seed(s)`` makes the next
``reset()`` seed copy ``c`` with ``s + c``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from rigid_env.core.config import (
    AgentIdKind,
    EstimatorConfig,
    ObservationConfig,
    ObservationKind,
    RewardConfig,
    ScenarioConfig,
    resolve_env_configs,
)
from rigid_env.core.kernels import check_num_threads, kernel_threads
from rigid_env.core.observation import agent_obs_bounds
from rigid_env.core.simulation import build_simulation
from rigid_env.envs.gym_env import check_action, check_flag, check_num_envs
from rigid_env.envs.vector_env import RSSLocalizationVectorEnv

__all__ = ["BatchedVecEnv", "ParallelEnvVecEnv", "SharedBatchedVecEnv"]


class ParallelEnvVecEnv(VecEnv):
    """``n`` copies of a PettingZoo parallel env as one SB3 ``VecEnv`` of ``n * I`` slots.

    Parameters
    ----------
    env_fns : sequence of callables
        Each returns a new PettingZoo ``ParallelEnv`` (one per copy). Every copy must have the
        same ``possible_agents``, all sharing one observation space and one action space, and
        every agent of a copy must end at the same step (a shared team episode, as in
        :class:`rigid_env.envs.pettingzoo_env.RSSLocalizationParallelEnv`).

    Notes
    -----
    Slot ``k`` is agent ``possible_agents[k % I]`` of copy ``k // I``. Its reward and done are
    that agent's; its info is that agent's info plus ``"TimeLimit.truncated"`` and, on the step
    that ends the copy's episode, ``"terminal_observation"``. ``num_timesteps`` of an SB3 model
    on this env counts agent steps: one epoch of a copy is ``I`` timesteps.
    ``get_attr`` / ``set_attr`` / ``env_method`` act on the copies; for slot indices they return
    one entry per slot (the slot's copy's).
    """

    def __init__(self, env_fns: Sequence[Callable[[], Any]]) -> None:
        if not env_fns:
            raise ValueError("env_fns must hold at least one env factory")
        self.envs = [fn() for fn in env_fns]
        if len({id(e) for e in self.envs}) != len(self.envs):
            raise ValueError("env_fns must return a new env on every call, got the same object")
        first = self.envs[0]
        self.agents: list[str] = list(first.possible_agents)
        for e in self.envs[1:]:
            if list(e.possible_agents) != self.agents:
                raise ValueError("every copy must have the same possible_agents")
        obs_space = first.observation_space(self.agents[0])
        act_space = first.action_space(self.agents[0])
        for a in self.agents:
            if first.observation_space(a) != obs_space or first.action_space(a) != act_space:
                raise ValueError(
                    f"agent {a!r} has another observation or action space than "
                    f"{self.agents[0]!r}: a shared policy needs homogeneous agents"
                )
        self.num_copies = len(self.envs)
        self.num_agents = len(self.agents)
        super().__init__(self.num_copies * self.num_agents, obs_space, act_space)
        self._copy_seeds: list[int | None] = [None] * self.num_copies
        self._actions: np.ndarray | None = None
        shape = (self.num_envs, *(obs_space.shape or ()))
        self._obs = np.zeros(shape, dtype=obs_space.dtype)

    # ------------------------------------------------------------------ SB3 VecEnv API
    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed copy ``c`` with ``seed + c`` at the next ``reset()``; return each slot's seed."""
        if seed is None:
            # as SB3's default: draw one, so that the copies get distinct seeds
            seed = int(np.random.default_rng().integers(0, np.iinfo(np.uint32).max))
        self._copy_seeds = [seed + c for c in range(self.num_copies)]
        return [self._copy_seeds[k // self.num_agents] for k in range(self.num_envs)]

    def reset(self) -> VecEnvObs:
        for c, env in enumerate(self.envs):
            opts = self._options[c * self.num_agents]
            obs, infos = env.reset(seed=self._copy_seeds[c], options=opts or None)
            self._store(c, obs, infos, reset=True)
        self._copy_seeds = [None] * self.num_copies  # seeds are used once, as in SB3
        self._reset_options()
        return self._obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        acts = self._actions.reshape(self.num_copies, self.num_agents, *self._actions.shape[1:])
        self._actions = None
        I = self.num_agents
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for c, env in enumerate(self.envs):
            joint = {a: acts[c, i] for i, a in enumerate(self.agents)}
            obs, rew, term, trunc, inf = env.step(joint)
            ended = [bool(term[a] or trunc[a]) for a in self.agents]
            if any(ended) and not all(ended):
                raise RuntimeError(
                    "an agent ended while others go on; this adapter needs a shared episode end"
                )
            for i, a in enumerate(self.agents):
                k = c * I + i
                rewards[k] = float(rew[a])
                dones[k] = ended[i]
                infos[k] = dict(inf[a])
                infos[k]["TimeLimit.truncated"] = bool(trunc[a]) and not bool(term[a])
            if all(ended):
                for i, a in enumerate(self.agents):
                    infos[c * I + i]["terminal_observation"] = np.asarray(obs[a]).copy()
                obs, reset_infos = env.reset(seed=None)  # continue the copy's own generator
                self._store(c, obs, reset_infos, reset=True)
            else:
                self._store(c, obs, inf, reset=False)
        return self._obs.copy(), rewards, dones, infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.envs[c], attr_name) for c in self._copies(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for c in dict.fromkeys(self._copies(indices)):
            setattr(self.envs[c], attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        return [
            getattr(self.envs[c], method_name)(*method_args, **method_kwargs)
            for c in self._copies(indices)
        ]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._copies(indices)]  # PettingZoo envs are not gym.Wrappers

    # ------------------------------------------------------------------ internals
    def _copies(self, indices: VecEnvIndices) -> list[int]:
        return [k // self.num_agents for k in _slots(indices, self.num_envs)]

    def _store(self, c: int, obs: dict[str, Any], infos: dict[str, Any], *, reset: bool) -> None:
        for i, a in enumerate(self.agents):
            k = c * self.num_agents + i
            self._obs[k] = obs[a]
            if reset:
                self.reset_infos[k] = dict(infos[a])


class BatchedVecEnv(VecEnv):
    """:class:`~rigid_env.envs.vector_env.RSSLocalizationVectorEnv` as an SB3 ``VecEnv``.

    Parameters
    ----------
    venv : RSSLocalizationVectorEnv
        The batched env (Gymnasium ``AutoresetMode.NEXT_STEP``).

    Notes
    -----
    The batched env resets an ended sub-env on the *next* ``step()`` (ignoring its action); SB3
    wants it reset in the same step, the last observation under ``"terminal_observation"``.
    This adapter resets the ended sub-envs right after the step that ends them, continuing each
    sub-env's own generator exactly as the batched env's own autoreset would, so sub-env ``i``
    runs the same sequence of episodes as sub-env ``i`` of the batched env (and as a single env
    with the same seed), without the batched env's zero-reward reset steps.
    """

    def __init__(self, venv: RSSLocalizationVectorEnv) -> None:
        if not isinstance(venv, RSSLocalizationVectorEnv):
            raise TypeError(f"venv must be an RSSLocalizationVectorEnv, got {type(venv).__name__}")
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._seed: int | None = None
        self._actions: np.ndarray | None = None

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed sub-env ``i`` with ``seed + i`` at the next ``reset()``."""
        if seed is None:
            seed = int(np.random.default_rng().integers(0, np.iinfo(np.uint32).max))
        self._seed = seed
        return [seed + i for i in range(self.num_envs)]

    def reset(self) -> VecEnvObs:
        obs, info = self.venv.reset(seed=self._seed)
        self._seed = None
        self.reset_infos = _split_infos(info, self.num_envs)
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        actions, self._actions = self._actions.reshape(self.num_envs, -1), None
        obs, rew, term, trunc, info = self.venv.step(actions)
        dones = term | trunc
        infos = _split_infos(info, self.num_envs)
        for i in range(self.num_envs):
            infos[i]["TimeLimit.truncated"] = bool(trunc[i]) and not bool(term[i])
        ended = np.flatnonzero(dones)
        if ended.size:
            for j in ended.tolist():
                infos[j]["terminal_observation"] = obs[j].copy()
            obs = self._reset_now(ended)
        return obs, rew.astype(np.float32), dones, infos

    def _reset_now(self, idx: np.ndarray) -> np.ndarray:
        # What RSSLocalizationVectorEnv.step does for an autoreset sub-env at its next call,
        # done now. It has no partial-reset API (Gymnasium's ``options={"reset_mask": ...}``),
        # so this reaches into it: the shared simulation (public) and the autoreset flags.
        sim = self.venv.sim
        sim.reset(idx, [sim.rngs[b] for b in idx])
        self.venv._autoreset[idx] = False
        for i in idx:
            self.reset_infos[i] = sim.info(int(i))
        return sim.central_observations()

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value for _ in _slots(indices, self.num_envs)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        if method_name == "planner_state":
            return [self.venv.planner_state(i) for i in _slots(indices, self.num_envs)]
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in _slots(indices, self.num_envs)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in _slots(indices, self.num_envs)]


class SharedBatchedVecEnv(VecEnv):
    """``N`` batched episodes x ``I`` UAVs as one SB3 ``VecEnv`` of ``N * I`` slots.

    Parameters
    ----------
    num_envs : int
        Episodes ``N`` stepped together (each holds ``I`` slots), >= 1.
    config, estimator, reward, terminate_on_success, **overrides
        As :class:`~rigid_env.envs.pettingzoo_env.RSSLocalizationParallelEnv` (discrete
        actions only: ``Discrete(num_headings)`` per slot).
    observation, likelihood_cells, agent_id
        The per-agent observation (:class:`~rigid_env.core.config.ObservationConfig`), as the
        PettingZoo env's keywords of the same names.
    num_threads : int, optional
        Threads of the simulation kernels (as
        :class:`~rigid_env.envs.vector_env.RSSLocalizationVectorEnv`; results do not depend
        on it).

    Notes
    -----
    Slot ``k`` is UAV ``k % I`` of episode ``k // I``; its observation is row ``k % I`` of
    :meth:`Simulation.agent_observations` (one vectorised computation for all slots), its
    reward the team reward, its done the episode's. Each step is one
    :meth:`Simulation.step` of all ``N`` episodes. Every slot's info holds the PettingZoo
    env's info (:data:`rigid_env.core.info.INFO_KEYS`) plus ``"TimeLimit.truncated"``; an
    episode that ends is reset in the same call (SB3's autoreset), continuing its own
    generator as ``env.reset()`` of the PettingZoo env does, each of its slots' last
    observations under ``"terminal_observation"``, and the reset infos in ``reset_infos``.
    ``seed(s)`` seeds episode ``c`` with ``s + c`` at the next ``reset()``, so slot ``k``
    follows, bit for bit, agent ``k % I`` of a PettingZoo env seeded ``s + k // I`` given the
    same actions. An SB3 model on this env counts ``N * I`` timesteps per step (one per
    slot): ``I`` per env step.
    """

    def __init__(
        self,
        num_envs: int = 1,
        config: ScenarioConfig | Mapping[str, Any] | None = None,
        *,
        estimator: EstimatorConfig | Mapping[str, Any] | None = None,
        reward: RewardConfig | Mapping[str, Any] | None = None,
        terminate_on_success: bool = False,
        observation: ObservationKind = "vector",
        likelihood_cells: int = 10,
        agent_id: AgentIdKind = "none",
        num_threads: int | None = None,
        **overrides: Any,
    ) -> None:
        check_num_envs(num_envs)
        self.num_threads = check_num_threads(num_threads)
        scenario, est, rew = resolve_env_configs(
            "SharedBatchedVecEnv.__init__", config, estimator, reward, overrides
        )
        self.observation_config = ObservationConfig(
            observation=observation, likelihood_cells=likelihood_cells, agent_id=agent_id
        )
        self.sim = build_simulation(
            scenario,
            {},
            estimator=est,
            reward=rew,
            terminate_on_success=check_flag("terminate_on_success", terminate_on_success),
            render_mode=None,
            render_modes=(),
            batch=int(num_envs),
            observation=self.observation_config,
        )
        self.config = self.sim.scenario
        self.num_copies = int(num_envs)
        self.num_agents = I = self.config.num_uavs
        self.render_mode = None
        lo, hi = agent_obs_bounds(I, self.observation_config)
        obs_space = spaces.Box(lo, hi, dtype=np.float32)
        act_space = spaces.Discrete(self.config.num_headings)
        super().__init__(self.num_copies * I, obs_space, act_space)
        self._copy_seeds: list[int | None] = [None] * self.num_copies
        self._actions: np.ndarray | None = None

    # ------------------------------------------------------------------ SB3 VecEnv API
    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed episode ``c`` with ``seed + c`` at the next ``reset()``; return each slot's."""
        if seed is None:
            seed = int(np.random.default_rng().integers(0, np.iinfo(np.uint32).max))
        self._copy_seeds = [seed + c for c in range(self.num_copies)]
        return [self._copy_seeds[k // self.num_agents] for k in range(self.num_envs)]

    def reset(self) -> VecEnvObs:
        sim = self.sim
        rngs = [
            sim.rngs[c]
            if s is None and sim.started[c]
            else seeding.np_random(s)[0]  # as the PettingZoo env's reset(seed=s)
            for c, s in enumerate(self._copy_seeds)
        ]
        idx = np.arange(self.num_copies)
        with kernel_threads(self.num_threads):
            sim.reset(idx, rngs)
        self._copy_seeds = [None] * self.num_copies  # seeds are used once, as in SB3
        self.reset_infos = self._slot_infos(sim.info_arrays())
        return self._flat_obs()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        N, I, sim = self.num_copies, self.num_agents, self.sim
        if not sim.started.all():
            raise RuntimeError("step() called before reset(): call reset() first")
        a = check_action(
            self._actions.reshape(N, -1),
            num_uavs=I,
            num_headings=self.config.num_headings,
            continuous=False,
            batch=N,
        )
        self._actions = None
        with kernel_threads(self.num_threads):
            res = sim.step(sim.headings_from_actions(a))
            ended = res.terminated | res.truncated
            infos = self._slot_infos(sim.info_arrays(res.terms))
            cut = (res.truncated & ~res.terminated).tolist()
            for k, info in enumerate(infos):
                info["TimeLimit.truncated"] = cut[k // I]
            obs = self._flat_obs()
            if ended.any():
                idx = np.flatnonzero(ended)
                for c in idx.tolist():
                    for k in range(c * I, (c + 1) * I):
                        infos[k]["terminal_observation"] = obs[k].copy()
                sim.reset(idx, [sim.rngs[c] for c in idx.tolist()])
                fresh = self._slot_infos(sim.info_arrays(idx=idx), idx)
                for j, c in enumerate(idx.tolist()):
                    self.reset_infos[c * I : (c + 1) * I] = fresh[j * I : (j + 1) * I]
                obs = self._flat_obs()
        rewards = np.repeat(res.reward.astype(np.float32), I)
        return obs, rewards, np.repeat(ended, I), infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self, attr_name)
        return [value for _ in _slots(indices, self.num_envs)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """``"planner_state"``: each slot's episode's; ``"state"``: each slot's episode's
        central observation (the PettingZoo env's ``state()``)."""
        slots = _slots(indices, self.num_envs)
        if method_name == "planner_state":
            return [self.sim.planner_state(k // self.num_agents) for k in slots]
        if method_name == "state":
            central = self.sim.central_observations()
            return [central[k // self.num_agents] for k in slots]
        raise AttributeError(f"SharedBatchedVecEnv has no env method {method_name!r}")

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in _slots(indices, self.num_envs)]

    # ------------------------------------------------------------------ internals
    def _flat_obs(self) -> np.ndarray:
        per = self.sim.agent_observations()  # (N, I, D'): one computation for every slot
        return per.reshape(self.num_envs, per.shape[2])

    def _slot_infos(
        self, arrays: dict[str, np.ndarray], idx: np.ndarray | None = None
    ) -> list[dict[str, Any]]:
        """One info dict per slot of episodes ``idx`` (default all), the PettingZoo env's
        values and types (numpy scalars, a ``(2,)`` estimate shared by a copy's slots, as the
        PettingZoo env's per-agent infos share it)."""
        n = self.num_copies if idx is None else len(idx)
        cols = [(key, list(value)) for key, value in arrays.items()]  # numpy scalars / rows
        per_copy = [{key: col[c] for key, col in cols} for c in range(n)]
        return [dict(d) for d in per_copy for _ in range(self.num_agents)]


def _slots(indices: VecEnvIndices, n: int) -> list[int]:
    if indices is None:
        return list(range(n))
    if isinstance(indices, (int, np.integer)):
        return [int(indices)]
    return [int(i) for i in indices]


def _split_infos(info: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """Gymnasium's vector info (a dict of arrays with ``"_key"`` masks) as ``n`` info dicts."""
    out: list[dict[str, Any]] = [{} for _ in range(n)]
    for key, value in info.items():
        if key.startswith("_"):
            continue
        mask = info.get("_" + key, np.ones(n, dtype=bool))
        for i in np.flatnonzero(mask):
            out[i][key] = _item(value, int(i))
    return out


def _item(value: Any, i: int) -> Any:
    if isinstance(value, dict):  # a nested vector info (SAME_STEP's final_info)
        return {k: _item(v, i) for k, v in value.items() if not k.startswith("_")}
    v = value[i]
    if isinstance(v, np.ndarray):
        return v.copy()
    return v.item() if isinstance(v, np.generic) else v
