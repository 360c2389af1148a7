"""A batched multi-agent TorchRL view of the search scenario (extra ``marl``).

:class:`RSSMultiAgentEnv` is a TorchRL ``EnvBase`` laid out as TorchRL's ``VmasEnv``: the batch
dimension first (``batch_size = [num_envs]``), one group ``"agents"`` with one entry per UAV, a
``"state"`` entry with the global (Gymnasium) observation for a centralised critic, and
``done`` / ``terminated`` / ``truncated`` both per env (root) and per agent (in the group).
Every step of every sub-env is one call of the shared
:class:`~rigid_env.core.simulation.Simulation` (the same numba kernel as the Gymnasium vector
env), and the observations reach TorchRL as tensors over the simulation's own arrays
(``torch.from_numpy``: no copy per agent, no Python loop over agents or envs).

Keys (``B = num_envs``, ``I`` UAVs, ``D`` per-agent features, ``Dc`` central features, ``l``
candidate headings):

==================================  =================  ======================================
key                                 shape              what
==================================  =================  ======================================
``("agents", "observation")``       ``(B, I, D)``      each UAV's view, own block first (the
                                                       PettingZoo env's observation)
``"state"``                         ``(B, Dc)``        the global observation (Gymnasium's)
``("agents", "action")``            ``(B, I)``         candidate heading index in ``[0, l)``
                                    ``(B, I, 1)``      turn fraction in [-1, 1] (continuous)
``("agents", "reward")``            ``(B, I, 1)``      the team reward, the same for each UAV
``done``, ``terminated``,           ``(B, 1)``         per env
``truncated``
``("agents", "done")`` etc.         ``(B, I, 1)``      per agent (the env's, broadcast)
``("info", key)``                   ``(B,)``           :data:`rigid_env.core.info.INFO_KEYS`
                                                       (``estimate``: ``(B, 2)``)
==================================  =================  ======================================

Sub-env ``b`` is the PettingZoo env (:func:`rigid_env.parallel_env`) with seed ``s + b`` after
``set_seed(s)``: the same observations, rewards and ends for the same actions, bit for bit.
Partial resets follow TorchRL: ``reset`` with a ``"_reset"`` mask (root ``(B, 1)`` or per agent
``("agents", "_reset")``) resets the masked sub-envs only, each continuing its own random
generator (as a PettingZoo ``reset()`` without a seed does); collectors do this for the
sub-envs that ended. Stepping a sub-env that ended without resetting it is an error.

Example::

    from rigid_env.torchrl import RSSMultiAgentEnv
    env = RSSMultiAgentEnv("rigid_env/RSSSearchTeam-v0", num_envs=1024)
    env.set_seed(0)
    td = env.rollout(10)          # batch [1024, 10]
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from gymnasium.utils import seeding
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from rigid_env.core.config import (
    AgentIdKind,
    EstimatorConfig,
    ObservationConfig,
    ObservationKind,
    RewardConfig,
    ScenarioConfig,
    resolve_env_configs,
)
from rigid_env.core.info import INFO_KEYS
from rigid_env.core.kernels import check_num_threads, kernel_threads
from rigid_env.core.observation import agent_obs_bounds, obs_bounds
from rigid_env.core.simulation import build_simulation
from rigid_env.envs.gym_env import check_flag, check_num_envs

__all__ = ["GROUP", "RSSMultiAgentEnv"]

GROUP = "agents"
"""The name of the UAVs' group (TorchRL's and BenchMARL's default for one kind of agent)."""


def _scenario_config(
    scenario: str | ScenarioConfig | Mapping[str, Any] | None,
    estimator: EstimatorConfig | Mapping[str, Any] | None,
) -> tuple[ScenarioConfig | Mapping[str, Any] | None, EstimatorConfig | Mapping[str, Any] | None]:
    """A registered id's config and (where ``estimator`` is None) its estimator fields, as
    Gymnasium's registry passes them; a config or a mapping as it is."""
    if not isinstance(scenario, str):
        return scenario, estimator
    from rigid_env.envs.scenarios import SCENARIOS

    if scenario not in SCENARIOS:
        raise ValueError(
            f"scenario must be a registered id, one of {sorted(SCENARIOS)}; got {scenario!r}"
        )
    sc = SCENARIOS[scenario]
    if estimator is None and sc.estimator:
        estimator = dict(sc.estimator)
    return sc.config(), estimator


class RSSMultiAgentEnv(EnvBase):
    """``num_envs`` episodes of the search scenario as one batched multi-agent TorchRL env.

    Parameters
    ----------
    scenario : str, ScenarioConfig, mapping or None
        A registered id (``rigid_env.SCENARIOS``, e.g. ``"rigid_env/RSSSearchTeam-v0"``: its
        config, and its estimator fields unless ``estimator`` is given), a
        :class:`~rigid_env.core.config.ScenarioConfig` or its fields; None: the paper's.
    num_envs : int
        Sub-envs stepped together (the batch dimension), >= 1.
    device : str or torch.device
        Where the tensors are put (the simulation runs on the CPU).
    estimator, reward, continuous_actions, terminate_on_success, observation, likelihood_cells
        As :class:`~rigid_env.envs.pettingzoo_env.RSSLocalizationParallelEnv`.
    agent_id : "none", "onehot" or "index"
        The agent identity appended to each UAV's observation
        (:class:`~rigid_env.core.config.ObservationConfig`; none by default). A policy shared by
        UAVs that start together needs it to tell them apart (docs/method.md section 6).
    num_threads : int, optional
        Threads the kernels spread the sub-envs over (the results do not depend on it).
    **overrides
        :class:`~rigid_env.core.config.ScenarioConfig` fields set on top of ``scenario``.
    """

    batch_locked = True

    def __init__(
        self,
        scenario: str | ScenarioConfig | Mapping[str, Any] | None = None,
        num_envs: int = 1,
        device: str | torch.device = "cpu",
        *,
        estimator: EstimatorConfig | Mapping[str, Any] | None = None,
        reward: RewardConfig | Mapping[str, Any] | None = None,
        continuous_actions: bool = False,
        terminate_on_success: bool = False,
        observation: ObservationKind = "vector",
        likelihood_cells: int = 10,
        agent_id: AgentIdKind = "none",
        num_threads: int | None = None,
        **overrides: Any,
    ) -> None:
        check_num_envs(num_envs)
        self.num_threads = check_num_threads(num_threads)
        scenario_base, estimator = _scenario_config(scenario, estimator)
        scenario_cfg, estimator_cfg, reward_cfg = resolve_env_configs(
            "RSSMultiAgentEnv.__init__", scenario_base, estimator, reward, overrides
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
            render_mode=None,
            render_modes=(),
            batch=int(num_envs),
            observation=obs_cfg,
        )
        self.config = cfg = self.sim.scenario
        self.continuous_actions = check_flag("continuous_actions", continuous_actions)
        self.num_envs = B = int(num_envs)
        self.n_agents = I = cfg.num_uavs
        super().__init__(device=device, batch_size=torch.Size([B]))
        self._make_specs(B, I, obs_cfg)
        self._seeds: list[int | None] | None = None
        self._ended = np.zeros(B, dtype=bool)

    # ------------------------------------------------------------------ specs
    def _make_specs(self, B: int, I: int, obs_cfg: ObservationConfig) -> None:
        dev = self.device
        lo, hi = agent_obs_bounds(I, obs_cfg)
        clo, chi = obs_bounds(I, obs_cfg)

        def box(low: np.ndarray, high: np.ndarray, shape: tuple[int, ...]) -> Bounded:
            return Bounded(
                low=torch.as_tensor(np.broadcast_to(low, shape).copy()),
                high=torch.as_tensor(np.broadcast_to(high, shape).copy()),
                shape=shape,
                dtype=torch.float32,
                device=dev,
            )

        self.observation_spec = Composite(
            {
                GROUP: Composite(
                    observation=box(lo, hi, (B, I, lo.size)), shape=(B, I), device=dev
                ),
                "state": box(clo, chi, (B, clo.size)),
                "info": Composite(
                    {
                        key: Unbounded(shape=(B, 2) if key == "estimate" else (B,),
                                       dtype=_INFO_DTYPES.get(key, torch.float64), device=dev)
                        for key in INFO_KEYS
                    },
                    shape=(B,),
                    device=dev,
                ),
            },
            shape=(B,),
            device=dev,
        )  # fmt: skip
        if self.continuous_actions:
            act: Any = Bounded(-1.0, 1.0, shape=(B, I, 1), dtype=torch.float32, device=dev)
        else:
            act = Categorical(self.config.num_headings, shape=(B, I), dtype=torch.int64, device=dev)
        self.full_action_spec = Composite(
            {GROUP: Composite(action=act, shape=(B, I), device=dev)}, shape=(B,), device=dev
        )
        self.full_reward_spec = Composite(
            {
                GROUP: Composite(
                    reward=Unbounded(shape=(B, I, 1), dtype=torch.float32, device=dev),
                    shape=(B, I),
                    device=dev,
                )
            },
            shape=(B,),
            device=dev,
        )

        def flags(shape: tuple[int, ...]) -> dict[str, Categorical]:
            return {
                k: Categorical(2, shape=shape, dtype=torch.bool, device=dev)
                for k in ("done", "terminated", "truncated")
            }

        self.full_done_spec = Composite(
            {**flags((B, 1)), GROUP: Composite(flags((B, I, 1)), shape=(B, I), device=dev)},
            shape=(B,),
            device=dev,
        )

    # ------------------------------------------------------------------ TorchRL API
    def _set_seed(self, seed: int | None) -> None:
        """Seed the next reset: sub-env ``b`` gets ``seed + b`` (as the Gymnasium vector env)."""
        self._seeds = (
            [None] * self.num_envs
            if seed is None
            else [int(seed) + b for b in range(self.num_envs)]
        )

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = self._reset_mask(tensordict)
        idx = np.flatnonzero(mask)
        seeds = self._seeds
        sim = self.sim
        rngs = []
        for b in idx.tolist():
            seed = None if seeds is None else seeds[b]
            if seed is None and sim.started[b]:
                rngs.append(sim.rngs[b])
            else:
                rngs.append(seeding.np_random(seed)[0])
        if seeds is not None:
            for b in idx.tolist():
                seeds[b] = None
        with kernel_threads(self.num_threads):
            sim.reset(idx, rngs)
        self._ended[idx] = False
        zeros = np.zeros(self.num_envs, dtype=bool)
        return self._output(None, zeros, zeros, reward=None)

    def _reset_mask(self, tensordict: TensorDictBase | None) -> np.ndarray:
        """The sub-envs to reset: all, or those of the ``_reset`` entries."""
        B = self.num_envs
        if tensordict is None:
            return np.ones(B, dtype=bool)
        mask = np.zeros(B, dtype=bool)
        found = False
        root = tensordict.get("_reset", None)
        if root is not None:
            mask |= root.reshape(B, -1).any(-1).cpu().numpy()
            found = True
        group = tensordict.get((GROUP, "_reset"), None)
        if group is not None:
            mask |= group.reshape(B, -1).any(-1).cpu().numpy()
            found = True
        return mask if found else np.ones(B, dtype=bool)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self._ended.any():
            raise RuntimeError(
                f"step() on sub-envs {np.flatnonzero(self._ended).tolist()} that ended: reset "
                "them first (reset with a '_reset' mask; TorchRL's collectors and rollout do)"
            )
        action = tensordict.get((GROUP, "action"))
        a = action.detach().cpu().numpy()
        sim, I, l = self.sim, self.n_agents, self.config.num_headings
        if self.continuous_actions:
            a = a.reshape(self.num_envs, I).astype(np.float64)
            if not np.isfinite(a).all() or np.abs(a).max() > 1.0:
                raise ValueError(f"actions (turn fractions) must be finite, in [-1, 1], got {a}")
            headings = sim.headings_from_turns(a)
        else:
            if a.dtype.kind not in "iu":
                raise TypeError(f"actions must be integer heading indices, got dtype {a.dtype}")
            a = a.reshape(self.num_envs, I)
            if a.min() < 0 or a.max() >= l:
                raise ValueError(f"action indices must lie in [0, {l}), got {a.min()}..{a.max()}")
            headings = sim.headings_from_actions(a)
        with kernel_threads(self.num_threads):
            res = sim.step(headings)
        self._ended = res.terminated | res.truncated
        return self._output(res.terms, res.terminated, res.truncated, reward=res.reward)

    def _output(
        self,
        terms: dict[str, np.ndarray] | None,
        terminated: np.ndarray,
        truncated: np.ndarray,
        *,
        reward: np.ndarray | None,
    ) -> TensorDictBase:
        """The step's (or reset's) tensordict, tensors over the simulation's arrays."""
        B, I = self.num_envs, self.n_agents
        central = self.sim.central_observations()
        per = self.sim.agent_observations(central)
        term = torch.from_numpy(terminated).reshape(B, 1)
        trunc = torch.from_numpy(truncated).reshape(B, 1)
        done = term | trunc
        group: dict[str, torch.Tensor] = {
            "observation": torch.from_numpy(per),
            "done": done.unsqueeze(1).expand(B, I, 1),
            "terminated": term.unsqueeze(1).expand(B, I, 1),
            "truncated": trunc.unsqueeze(1).expand(B, I, 1),
        }
        if reward is not None:
            r = torch.from_numpy(reward.astype(np.float32)).reshape(B, 1, 1)
            group["reward"] = r.expand(B, I, 1)
        info = {
            k: torch.from_numpy(np.ascontiguousarray(v))
            for k, v in self.sim.info_arrays(terms).items()
        }
        out = TensorDict(
            {
                GROUP: TensorDict(group, batch_size=(B, I)),
                "state": torch.from_numpy(central),
                "done": done,
                "terminated": term,
                "truncated": trunc,
                "info": TensorDict(info, batch_size=(B,)),
            },
            batch_size=(B,),
        )
        return out if self.device == torch.device("cpu") else out.to(self.device)


_INFO_DTYPES: dict[str, torch.dtype] = {
    "epoch": torch.int64,
    "num_measurements": torch.int64,
    "success": torch.bool,
    "is_success": torch.bool,
}
"""dtypes of the info entries that are not float64 (:meth:`Simulation.info_arrays`)."""
