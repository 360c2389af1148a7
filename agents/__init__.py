"""Learning agents (PPO with stable-baselines3) for the rigid-env scenario.

Requires the ``rl`` extra (``pip install -e ".[rl]"``); the environments and the heuristic
planners never import this package.

Modules: :mod:`agents.ppo` (``TrainConfig``, ``train``: the ``rigid-env train`` entry point),
:mod:`agents.sb3_adapters` (SB3 ``VecEnv`` adapters of the PettingZoo env and of the batched
vector env), :mod:`agents.callbacks` (TensorBoard episode statistics, checkpoints, progress),
:mod:`agents.observation` (the env observation from a ``PlannerState``) and
:mod:`agents.ppo_policy` (``PPOPolicy``: a trained model as a planner of the evaluation).
Only :mod:`agents.observation` and the config half of :mod:`agents.ppo` import without
stable-baselines3.
"""
