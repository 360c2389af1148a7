"""The env views of the simulation: Gymnasium, batched vector and PettingZoo, and their scenarios.

:mod:`~rigid_env.envs.gym_env` (``RSSLocalizationEnv``, the team as one agent),
:mod:`~rigid_env.envs.vector_env` (``RSSLocalizationVectorEnv``, sub-envs stepped in one
call), :mod:`~rigid_env.envs.pettingzoo_env` (one agent per UAV), :mod:`~rigid_env.envs.render`
(the figure of an episode) and :mod:`~rigid_env.envs.scenarios` (the suite's registered
scenarios). Each is a thin view of :class:`rigid_env.core.simulation.Simulation`.
"""
