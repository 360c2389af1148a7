"""BenchMARL tasks of rigid-env (extra ``marl``): every registered scenario as a task.

``RigidEnvTask`` is a BenchMARL :class:`~benchmarl.environments.Task` enum with one member per
scenario of :data:`rigid_env.SCENARIOS` (``rigid_env/RSSSearchTeam-v0`` is
``RigidEnvTask.RSS_SEARCH_TEAM_V0``; :func:`task_name` gives the name of an id), built from that
registry so the two never disagree. Its :class:`RigidEnvClass` makes the batched multi-agent env
:class:`rigid_env.envs.torchrl_env.RSSMultiAgentEnv` (one numba call per step for all of
BenchMARL's ``n_envs_per_worker`` envs; a group ``"agents"``; the global observation as the
``"state"`` a centralised critic reads)::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from rigid_env.benchmarl import RigidEnvTask

    task = RigidEnvTask.RSS_SEARCH_TEAM_V0.get_task(config={"agent_id": "onehot"})
    mlp = MlpConfig.get_from_yaml()
    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=mlp,
               critic_model_config=mlp, seed=0, config=ExperimentConfig.get_from_yaml()).run()

A task's ``config`` holds keywords of :class:`~rigid_env.envs.torchrl_env.RSSMultiAgentEnv`
(``agent_id``, ``reward``, ``estimator``, ``terminate_on_success``, ``observation``) and
:class:`~rigid_env.core.config.ScenarioConfig` fields set on top of the scenario's; there is no
YAML file to load (``get_task()`` without a config gives the scenario as registered).
"""

from __future__ import annotations

import copy
import re
from collections.abc import Callable
from enum import EnumMeta
from typing import Any

from benchmarl.environments.common import Task, TaskClass
from torchrl.data import Composite
from torchrl.envs import EnvBase

from rigid_env.envs.scenarios import SCENARIOS, scenario_slug
from rigid_env.envs.torchrl_env import GROUP, RSSMultiAgentEnv

__all__ = ["RigidEnvClass", "RigidEnvTask", "task_name"]


def task_name(scenario_id: str) -> str:
    """The enum member name of a scenario id: ``rigid_env/RSSSearchTeam-v0`` ->
    ``RSS_SEARCH_TEAM_V0``.

    >>> task_name("rigid_env/RSSSearchTeam-v0")
    'RSS_SEARCH_TEAM_V0'
    """
    slug = scenario_slug(scenario_id).replace("-", "_")
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z])|(?<=[A-Z])(?=[A-Z][a-z])", "_", slug).upper()


class RigidEnvClass(TaskClass):
    """A rigid-env scenario as a BenchMARL task (``name``: the enum member's name)."""

    @property
    def scenario_id(self) -> str:
        return _IDS[self.name]

    def get_env_fun(
        self,
        num_envs: int,
        continuous_actions: bool,
        seed: int | None,
        device: Any,
    ) -> Callable[[], EnvBase]:
        config = copy.deepcopy(dict(self.config))
        scenario_id = self.scenario_id

        def make() -> EnvBase:
            env = RSSMultiAgentEnv(
                scenario_id,
                num_envs=num_envs,
                device=device,
                continuous_actions=continuous_actions,
                **config,
            )
            if seed is not None:
                env.set_seed(seed)
            return env

        return make

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return True

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return int(env.config.horizon_epochs)

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return {GROUP: [f"uav_{i}" for i in range(env.n_agents)]}

    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        for key in ("state", "info"):
            del spec[key]
        return spec

    def info_spec(self, env: EnvBase) -> Composite | None:
        return None

    def state_spec(self, env: EnvBase) -> Composite | None:
        return Composite(state=env.full_observation_spec_unbatched["state"].clone())

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    @staticmethod
    def env_name() -> str:
        return "rigid_env"

    @staticmethod
    def log_info(batch: Any) -> dict[str, float]:
        """Success rate and mean search time of the episodes that ended in ``batch``."""
        done = batch.get(("next", "done"), None)
        info = batch.get(("next", "info"), None)
        if done is None or info is None:
            return {}
        ended = done.squeeze(-1)
        if not bool(ended.any()):
            return {}
        ok = info["is_success"][ended]
        out = {"rigid_env/success_rate": float(ok.float().mean())}
        if bool(ok.any()):
            out["rigid_env/search_time_s"] = float(info["search_time_s"][ended][ok].mean())
        return out


_IDS: dict[str, str] = {task_name(sid): sid for sid in SCENARIOS}
"""Enum member name -> scenario id."""


def _make_enum() -> Any:
    # an Enum built from the registry (one member per scenario), with BenchMARL's Task methods
    ns = EnumMeta.__prepare__("RigidEnvTask", (Task,))
    for name in _IDS:
        ns[name] = None
    ns["associated_class"] = staticmethod(lambda: RigidEnvClass)
    ns["get_from_yaml"] = lambda self, path=None: RigidEnvClass(name=self.name, config={})
    ns["__doc__"] = "The rigid-env scenarios as BenchMARL tasks (one member per scenario)."
    ns["__module__"] = __name__
    return EnumMeta("RigidEnvTask", (Task,), ns)


RigidEnvTask: Any = _make_enum()
"""The BenchMARL ``Task`` enum of the registered scenarios."""
