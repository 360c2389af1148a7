"""A trained MAPPO/IPPO actor as a planner of the evaluation harness (``marl:<run>``).

:class:`MarlPolicy` reads the run folder's ``config.json``
(:func:`rigid_env.agents.marl.load_marl_run_config`), builds the shared actor from it, loads the
weights without unpickling anything (``torch.load(weights_only=True)``; tensors of another shape
are refused), rebuilds each UAV's observation from the
:class:`~rigid_env.core.state.PlannerState` exactly as the env computes it
(:func:`rigid_env.agents.observation.observation_from_state`, with the run's estimator region,
observation layout and agent identity) and gives every UAV the most probable heading (or a
sample, with ``deterministic=False``)::

    rigid-env evaluate --scenario rigid_env/RSSSearchTeam-v0 --policy marl:out/team-mappo-s0
"""

from __future__ import annotations

import functools
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from rigid_env._types import IntArray
from rigid_env.agents.handoff import DEFAULT_HANDOFF_CRLB_M, Handoff
from rigid_env.agents.marl import MarlConfig, load_marl_actor, load_marl_run_config
from rigid_env.agents.observation import check_training_scenario, observation_from_state
from rigid_env.baselines.base import BasePolicy
from rigid_env.core.config import EstimatorConfig, ScenarioConfig
from rigid_env.core.state import PlannerState

__all__ = ["MarlPolicy"]


@functools.lru_cache(maxsize=8)
def _load(folder: str, model: str, mtime_ns: int) -> tuple[Any, MarlConfig]:
    # one load per process and file version: the harness builds a policy for every episode
    return load_marl_actor(folder, model)


class MarlPolicy(BasePolicy):
    """A MAPPO/IPPO run's shared actor acting on the planner state.

    Parameters
    ----------
    path : str or Path
        The run folder of ``rigid-env train --algo mappo|ippo`` (its ``model.pt``), or a
        ``.pt`` file in it or in its ``checkpoints/``.
    deterministic : bool
        True (default): each UAV's most probable heading; False: a sample from the policy with
        the policy's own generator (seeded by :meth:`reset`).
    torch_threads : int or None
        torch's intra-op threads in this process (None: leave them).
    handoff : str or None
        A planner ("fim", ...) that flies the rest of the episode from the first epoch at which
        the estimate's Cramer-Rao radius is at most ``handoff_crlb_m`` (default 50 m): the
        learned policy searches, the planner refines (:mod:`rigid_env.agents.handoff`). None
        (default): the learned policy flies the whole episode.
    handoff_crlb_m : float
        The Cramer-Rao radius of the handoff [m].

    Raises
    ------
    FileNotFoundError
        No run there (no ``config.json``, no ``model.pt``).
    ValueError
        A damaged or foreign file; in :meth:`check_scenario` (before the first episode) a
        scenario with another number of UAVs or candidate headings than the training one.
    """

    name = "marl"

    def __init__(
        self,
        path: str | Path,
        *,
        deterministic: bool = True,
        torch_threads: int | None = 1,
        handoff: str | None = None,
        handoff_crlb_m: float = DEFAULT_HANDOFF_CRLB_M,
    ) -> None:
        super().__init__()
        self.handoff = Handoff(handoff, handoff_crlb_m)
        p = Path(path)
        if p.is_dir():
            folder, model = p, p / "model.pt"
        else:
            folder = p.parent.parent if p.parent.name == "checkpoints" else p.parent
            model = p
        if not (folder / "config.json").is_file():
            raise FileNotFoundError(f"no MAPPO/IPPO run at {path} (no config.json in {folder})")
        if not model.is_file():
            raise FileNotFoundError(
                f"no model at {model}: the run has not finished (evaluate a checkpoint, "
                "marl:<run>/checkpoints/marl_<steps>_steps.pt, or resume it)"
            )
        self.path, self.folder = model, folder
        cfg, scenario, estimator, _ = load_marl_run_config(folder)
        self.train_config: MarlConfig = cfg
        self.scenario: ScenarioConfig = scenario
        self.estimator: EstimatorConfig = estimator
        self.deterministic = bool(deterministic)
        if torch_threads is not None:
            import torch

            torch.set_num_threads(int(torch_threads))
        resolved = model.resolve()
        self.net, _ = _load(str(folder.resolve()), str(resolved), resolved.stat().st_mtime_ns)

    def check_scenario(self, scenario: ScenarioConfig) -> None:
        """``ValueError`` when ``scenario`` does not fit the actor's observation or action; a
        warning when it is another scenario of the same sizes
        (:func:`~rigid_env.agents.observation.check_training_scenario`)."""
        check_training_scenario(f"the MAPPO/IPPO run at {self.folder}", self.scenario, scenario)
        self.handoff.check_scenario(scenario)

    def check_estimator(self, estimator: EstimatorConfig) -> None:
        """As :meth:`rigid_env.agents.ppo_policy.PPOPolicy.check_estimator`: the likelihood image
        needs the training grid's shape; another region only warns (off the training
        distribution)."""
        if self.train_config.observation == "likelihood":
            want, got = self.estimator.grid_shape, estimator.grid_shape
            if got != want:
                raise ValueError(
                    f"the MAPPO/IPPO run at {self.folder} reads the likelihood image of a "
                    f"{want[0]} x {want[1]} estimator grid; the evaluation's is {got[0]} x "
                    f"{got[1]}: evaluate it with the training estimator"
                )
        if estimator.region_m != self.estimator.region_m:
            warnings.warn(
                f"the MAPPO/IPPO run at {self.folder} was trained with the estimator's region_m="
                f"{self.estimator.region_m!r}, the evaluation's is {estimator.region_m!r}: it "
                "runs off its training distribution",
                UserWarning,
                stacklevel=2,
            )

    def observation(self, state: PlannerState) -> np.ndarray:
        """Each UAV's observation ``(I, D')``, as the multi-agent env gives it."""
        self.check_scenario(state.config)
        _, per_agent = observation_from_state(
            state, self.estimator, self.train_config.observation_config
        )
        return per_agent

    def reset(self, seed: int | None = None) -> None:
        """Start an episode (and the handoff planner's, with the same seed)."""
        super().reset(seed)
        self.handoff.reset(seed)

    def _decide(self, state: PlannerState) -> IntArray:
        if self.handoff.take(state):  # the estimate is confident: the planner flies on
            return np.asarray(self.handoff.decide(state), dtype=np.int64)
        import torch

        obs = self.observation(state)
        with torch.no_grad():
            logits = self.net(torch.from_numpy(np.ascontiguousarray(obs))).double().numpy()
        if self.deterministic:
            return np.argmax(logits, axis=1).astype(np.int64)
        p = np.exp(logits - logits.max(axis=1, keepdims=True))
        p /= p.sum(axis=1, keepdims=True)
        u = np.asarray(self.rng.random(p.shape[0]))[:, None]
        idx = (np.cumsum(p, axis=1) < u).sum(axis=1)
        return np.minimum(idx, p.shape[1] - 1).astype(np.int64)

    def __repr__(self) -> str:
        return f"MarlPolicy(path={str(self.folder)!r}, algo={self.train_config.algo!r})"
