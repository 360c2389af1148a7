"""The simulation and its numerical layers, below the env views.

:mod:`~rigid_env.core.config` (the scenario, estimator and reward dataclasses, the one home of
the defaults), the RSS channel (:mod:`~rigid_env.core.channel`), the UAVs' motion
(:mod:`~rigid_env.core.kinematics`), the target estimator (:mod:`~rigid_env.core.estimator`),
Fisher information (:mod:`~rigid_env.core.fim`), the rigidity value with its literal solvers
(:mod:`~rigid_env.core.rigidity`), the observation vector (:mod:`~rigid_env.core.observation`),
the info keys (:mod:`~rigid_env.core.info`), the planner-facing state
(:mod:`~rigid_env.core.state`) and the batched episode state that steps them all
(:mod:`~rigid_env.core.simulation`). They call the numba kernels of :mod:`rigid_env.core.kernels`
and never import gymnasium or pettingzoo.
"""
