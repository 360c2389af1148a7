"""Learning agents (PPO with stable-baselines3) for the rigid-env scenario.

Requires the ``rl`` extra (``pip install -e ".[rl]"``); the environments and the heuristic
planners never import this package.
"""
