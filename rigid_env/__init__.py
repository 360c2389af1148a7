"""rigid-env: UAV teams locating a radio target from RSS, as Gymnasium and PettingZoo envs.

Importing the package registers ``rigid_env/RSSLocalization-v0`` (the paper's scenario) and the
other scenarios of the suite (``rigid_env.SCENARIOS``) with Gymnasium::

    import gymnasium as gym
    import rigid_env
    env = gym.make("rigid_env/RSSLocalization-v0", num_uavs=3)
    penv = rigid_env.parallel_env()      # PettingZoo ParallelEnv
    aenv = rigid_env.env()               # PettingZoo AEC env
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from rigid_env.config import EstimatorConfig, RewardConfig, ScenarioConfig
from rigid_env.gym_env import RSSLocalizationEnv
from rigid_env.pettingzoo_env import RSSLocalizationParallelEnv, env, parallel_env, raw_env
from rigid_env.scenarios import SCENARIOS, Scenario
from rigid_env.state import PlannerState

__version__ = "0.1.0"

__all__ = [
    "ENV_ID",
    "SCENARIOS",
    "EstimatorConfig",
    "PlannerState",
    "RSSLocalizationEnv",
    "RSSLocalizationParallelEnv",
    "RewardConfig",
    "Scenario",
    "ScenarioConfig",
    "env",
    "parallel_env",
    "raw_env",
]

ENV_ID = "rigid_env/RSSLocalization-v0"

# Every scenario of the suite (rigid_env.scenarios), the paper's first. The env truncates at its
# own horizon (horizon_epochs), so no TimeLimit wrapper is added.
for _id, _scenario in SCENARIOS.items():
    if _id not in registry:
        register(
            id=_id,
            entry_point="rigid_env.gym_env:RSSLocalizationEnv",
            vector_entry_point="rigid_env.vector_env:RSSLocalizationVectorEnv",
            kwargs=dict(_scenario.kwargs),
        )
