"""A trained PPO model as a planner of the evaluation harness (a :class:`BasePolicy`).

The harness hands a policy a :class:`~rigid_env.core.state.PlannerState`, not an observation:
:class:`PPOPolicy` rebuilds the observation the model was trained on
(:func:`rigid_env.agents.observation.observation_from_state`, with the run's estimator region and
observation option, ``TrainConfig.observation``) and maps it to one heading index per UAV. The
mode (``central`` or ``shared``), the observation and the configs are read from the
``config.json`` of the run folder that holds the model (``model.zip`` in it, or a
checkpoint in its ``checkpoints/``). Usage::

    policy = PPOPolicy("results/ppo/central-rigidity-s0/model.zip")
    policy.reset(seed=0)
    action = policy.act(env.state)          # ndarray of shape (I,), int64

and in ``rigid-env evaluate``: ``--policy ppo:<model.zip>`` (or the dotted form,
``--policy PPO=rigid_env.agents.ppo_policy.PPOPolicy:path=<model.zip>``).
"""

from __future__ import annotations

import functools
import numbers
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from rigid_env._types import IntArray
from rigid_env.agents.handoff import DEFAULT_HANDOFF_CRLB_M, Handoff
from rigid_env.agents.observation import check_training_scenario, observation_from_state
from rigid_env.agents.ppo import TrainConfig, check_device, load_run_config
from rigid_env.agents.train_bounds import available_cores
from rigid_env.baselines.base import BasePolicy
from rigid_env.core.config import EstimatorConfig, RewardConfig, ScenarioConfig
from rigid_env.core.state import PlannerState

__all__ = ["PPOPolicy", "find_run_folder"]


def find_run_folder(model_path: str | Path) -> Path:
    """The run folder of a model: the nearest of its folder and that folder's parent with a
    ``config.json`` (``model.zip`` lies in the run folder, checkpoints one level below)."""
    p = Path(model_path).resolve()
    for folder in (p.parent, p.parent.parent):
        if (folder / "config.json").is_file():
            return folder
    raise FileNotFoundError(
        f"no config.json next to {model_path} or one folder up: not a rigid-env train model"
    )


@functools.lru_cache(maxsize=8)
def _load_model(path: str, mtime_ns: int, device: str, folder: str) -> Any:
    # One load per process and file version: the harness builds a policy for every episode.
    # load_ppo unpickles nothing from the archive (see its docstring: security).
    from rigid_env.agents.ppo import load_ppo

    cfg, scenario, _, reward = load_run_config(folder)
    return load_ppo(path, cfg, scenario, gamma=reward.gamma, device=device)


class PPOPolicy(BasePolicy):
    """A trained PPO model acting on the planner state.

    Parameters
    ----------
    path : str or Path
        The model (``model.zip`` or a checkpoint) of a ``rigid-env train`` run.
    deterministic : bool
        True (default): the most probable heading of each UAV (SB3's ``deterministic=True``).
        False: sample from the policy with the policy's own Generator (seeded by
        :meth:`reset`), so stochastic episodes are reproducible too.
    device : str
        torch device of the model.
    torch_threads : int or None
        Set torch's intra-op threads of this process (the harness runs one episode per
        process; 1 avoids oversubscribing the CPU); None leaves torch's setting alone.
    handoff : str or None
        A planner ("fim", ...) that flies the rest of the episode from the first epoch at which
        the estimate's Cramer-Rao radius is at most ``handoff_crlb_m`` (default 50 m): the
        learned policy searches, the planner refines (:mod:`rigid_env.agents.handoff`). None
        (default): the learned policy flies the whole episode.
    handoff_crlb_m : float
        The Cramer-Rao radius of the handoff [m].

    Raises
    ------
    ValueError
        At construction, one line naming the file: a ``config.json`` that is not a train run's
        (:func:`rigid_env.agents.ppo.load_run_config`), a model archive that is not this run's
        or holds pickled objects (:func:`rigid_env.agents.ppo.load_ppo`); a bad ``device`` or
        ``torch_threads``. In :meth:`check_scenario` (the evaluation calls it before its first
        episode) and at the first decision, when the scenario has another number of UAVs or of
        candidate headings than the training scenario (the observation or action would not fit).
        Other scenario differences (target sampling, horizon, channel) are allowed: the
        evaluation may test a policy off its training distribution. In :meth:`check_estimator`,
        for a model trained on the likelihood observation, when the estimator's grid has another
        shape than in training.

    Notes
    -----
    Security: a stable-baselines3 archive may carry pickled objects that run code when
    unpickled. The model is loaded with :func:`rigid_env.agents.ppo.load_ppo`, which unpickles
    nothing (weights through ``torch.load(weights_only=True)``, every pickled entry rebuilt from
    the run's ``config.json``) and builds the network with config.json's architecture, never the
    archive's; still, evaluate only models (and run folders) from people you trust.
    """

    name = "ppo"

    def __init__(
        self,
        path: str | Path,
        *,
        deterministic: bool = True,
        device: str = "cpu",
        torch_threads: int | None = 1,
        handoff: str | None = None,
        handoff_crlb_m: float = DEFAULT_HANDOFF_CRLB_M,
    ) -> None:
        super().__init__()
        self.handoff = Handoff(handoff, handoff_crlb_m)
        check_device("device", device)
        if torch_threads is not None:
            cores = available_cores()
            if (
                isinstance(torch_threads, bool)
                or not isinstance(torch_threads, numbers.Integral)
                or not 1 <= torch_threads <= cores
            ):
                raise ValueError(
                    f"torch_threads must be None or an integer in [1, {cores}] (the CPUs this "
                    f"process may use), got {torch_threads!r}"
                )
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"no PPO model at {path}")
        self.run_folder = find_run_folder(self.path)
        configs = load_run_config(self.run_folder)
        self.train_config: TrainConfig = configs[0]
        self.scenario: ScenarioConfig = configs[1]
        self.estimator: EstimatorConfig = configs[2]
        self.reward: RewardConfig = configs[3]
        self.mode = self.train_config.mode
        self.deterministic = bool(deterministic)
        if torch_threads is not None:
            import torch

            torch.set_num_threads(int(torch_threads))
        resolved = self.path.resolve()
        self.model = _load_model(
            str(resolved), resolved.stat().st_mtime_ns, device, str(self.run_folder)
        )

    def check_scenario(self, scenario: ScenarioConfig) -> None:
        """``ValueError`` when ``scenario`` does not fit the model's observation or action; a
        warning when it is another scenario of the same sizes
        (:func:`~rigid_env.agents.observation.check_training_scenario`)."""
        check_training_scenario(f"the PPO model at {self.path}", self.scenario, scenario)
        self.handoff.check_scenario(scenario)

    def check_estimator(self, estimator: EstimatorConfig) -> None:
        """``ValueError`` when the model reads the likelihood image and ``estimator``'s grid
        has another shape than the training grid (the evaluation calls it before its first
        episode; the image pools the evaluation env's grid, ``PlannerState.grid_sse``). A
        ``UserWarning`` when only the search region differs: the policy then runs, off its
        training distribution (a model trained before the grid of a uniform-target scenario
        came to cover the target region, evaluated on the new default, is one such case)."""
        if self.train_config.observation == "likelihood":
            want, got = self.estimator.grid_shape, estimator.grid_shape
            if got != want:
                raise ValueError(
                    f"the PPO model at {self.path} was trained on the likelihood observation "
                    f"of a {want[0]} x {want[1]} estimator grid (region_m="
                    f"{self.estimator.region_m!r}, grid_spacing_m="
                    f"{self.estimator.grid_spacing_m!r}); the evaluation's grid is {got[0]} x "
                    f"{got[1]}: evaluate it with the training estimator"
                )
        if estimator.region_m != self.estimator.region_m:
            warnings.warn(
                f"the PPO model at {self.path} was trained with the estimator's region_m="
                f"{self.estimator.region_m!r}, the evaluation's is {estimator.region_m!r}: "
                "its observation is normalised by the training region and its estimates come "
                "from another grid, so it runs off its training distribution (pass "
                "--estimator-region-m to evaluate it on its training grid)",
                UserWarning,
                stacklevel=2,
            )

    def observation(self, state: PlannerState) -> np.ndarray:
        """The model's input: ``(D,)`` (central) or ``(I, D)`` (shared), ``D = 6 I + 7``
        (``+ G^2`` for a model trained with ``observation="likelihood"``)."""
        self.check_scenario(state.config)
        central, per_agent = observation_from_state(
            state, self.estimator, self.train_config.observation_config
        )
        return central if self.mode == "central" else per_agent

    def reset(self, seed: int | None = None) -> None:
        """Start an episode (and the handoff planner's, with the same seed)."""
        super().reset(seed)
        self.handoff.reset(seed)

    def _decide(self, state: PlannerState) -> IntArray:
        if self.handoff.take(state):  # the estimate is confident: the planner flies on
            return np.asarray(self.handoff.decide(state), dtype=np.int64)
        obs = self.observation(state)
        if self.deterministic:
            action, _ = self.model.predict(obs, deterministic=True)
            return np.asarray(action, dtype=np.int64).reshape(state.num_uavs)
        return self._sample(obs, state.num_uavs)

    def _sample(self, obs: np.ndarray, num_uavs: int) -> IntArray:
        import torch

        policy = self.model.policy
        with torch.no_grad():
            obs_t, _ = policy.obs_to_tensor(obs)
            dist = policy.get_distribution(obs_t).distribution
        # central: MultiCategorical (a list of I Categoricals over a batch of 1);
        # shared: one Categorical over a batch of I observations
        parts = dist if isinstance(dist, list) else [dist]
        probs = np.concatenate([p.probs.cpu().numpy().astype(np.float64) for p in parts])
        probs /= probs.sum(axis=1, keepdims=True)
        u = np.asarray(self.rng.random(probs.shape[0]))[:, None]
        idx = (np.cumsum(probs, axis=1) < u).sum(axis=1)
        return np.minimum(idx, probs.shape[1] - 1).astype(np.int64).reshape(num_uavs)

    def __repr__(self) -> str:
        return f"PPOPolicy(path={str(self.path)!r}, mode={self.mode!r})"
