"""rigid-env: UAV teams locating a radio target from RSS, as Gymnasium and PettingZoo envs.

Importing the package registers ``rigid_env/RSSLocalization-v0`` (the paper's scenario) and the
other scenarios of the suite (``rigid_env.SCENARIOS``) with Gymnasium::

    import gymnasium as gym
    import rigid_env
    env = gym.make("rigid_env/RSSLocalization-v0", num_uavs=3)
    penv = rigid_env.parallel_env()      # PettingZoo ParallelEnv
    aenv = rigid_env.env()               # PettingZoo AEC env

The package is grouped by layer, each importing only those above it::

    core/        the simulation: config, channel, kinematics, estimator, fim, rigidity (the
                 literal solvers), observation, info, state, simulation
      kernels/   the numba kernels that core/ calls (plain arrays in and out; numpy, math and
                 numba only)
    envs/        the views of the simulation: Gymnasium, batched vector, PettingZoo, render,
                 and the scenarios of the suite
    evaluation/  the Monte Carlo harness (one module per concern), metrics, figures, the
                 oracle and the benchmark suite
    bench/       the benchmarks behind ``rigid-env bench ...``
    baselines/   the planners (``make_policy``, the registry ``PLANNERS``)
    agents/      PPO, MAPPO/IPPO (extras ``rl``, ``marl``)

The module paths of the flat layout (``rigid_env.gym_env``, ``rigid_env.evaluate``, ...) and
the old top-level packages ``baselines`` and ``agents`` (where no other package has those
names) still import, with a DeprecationWarning (:mod:`rigid_env._compat`).
"""

from __future__ import annotations

from typing import Any

from gymnasium.envs.registration import register, registry

from rigid_env import _compat
from rigid_env.core.config import EstimatorConfig, RewardConfig, ScenarioConfig
from rigid_env.core.state import PlannerState
from rigid_env.envs.gym_env import RSSLocalizationEnv
from rigid_env.envs.pettingzoo_env import RSSLocalizationParallelEnv, env, parallel_env, raw_env
from rigid_env.envs.scenarios import SCENARIOS, Scenario

# the old module paths (rigid_env.gym_env, ...) as aliases of the new modules
_compat.install()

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

# Every scenario of the suite (rigid_env.envs.scenarios), the paper's first, with its horizon as
# max_episode_steps: the spec states the episode length (TimeAwareObservation, SB3 and other
# clients read it). The env truncates itself at horizon_epochs; the TimeLimit that gym.make adds
# cuts at the same epoch, so nothing is cut twice (docs/method.md, "Registration").
for _id, _scenario in SCENARIOS.items():
    if _id not in registry:
        register(
            id=_id,
            entry_point="rigid_env.envs.gym_env:RSSLocalizationEnv",
            vector_entry_point="rigid_env.envs.vector_env:RSSLocalizationVectorEnv",
            max_episode_steps=_scenario.config().horizon_epochs,
            kwargs=_scenario.registry_kwargs(),
        )


def __getattr__(name: str) -> Any:
    """An old module name as an attribute (``rigid_env.config``): the moved module, with a
    DeprecationWarning; any other missing name is an AttributeError."""
    return _compat.package_getattr(name)
