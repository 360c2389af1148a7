"""Heuristic planners: FIM determinant, rigidity (Full SVD, R, R+S, R+S+V), homing, random,
straight.

>>> from rigid_env.baselines import make_policy, available_policies
>>> available_policies()
('fim', 'full_svd', 'homing', 'r', 'random', 'rigidity', 'rs', 'rsv', 'straight')
>>> policy = make_policy("rsv", prune_k=20)
>>> policy.reset(seed=0)
"""

from __future__ import annotations

from typing import Any

from rigid_env.baselines import registry
from rigid_env.baselines.base import BasePolicy, DecisionRecord, Policy, agent_names
from rigid_env.baselines.fim import FIMPolicy
from rigid_env.baselines.registry import PLANNERS, Planner, available_policies, planners_markdown
from rigid_env.baselines.rigidity import RigidityConfig, RigidityPolicy
from rigid_env.baselines.simple import HomingPolicy, RandomPolicy, StraightPolicy

__all__ = [
    "PLANNERS",
    "BasePolicy",
    "DecisionRecord",
    "FIMPolicy",
    "HomingPolicy",
    "Planner",
    "Policy",
    "RandomPolicy",
    "RigidityConfig",
    "RigidityPolicy",
    "StraightPolicy",
    "agent_names",
    "available_policies",
    "make_policy",
    "planners_markdown",
]


def make_policy(name: str, **options: Any) -> BasePolicy:
    """Build a planner by name: an entry of the one registry, :data:`PLANNERS`.

    Parameters
    ----------
    name : str
        One of :func:`available_policies`: "full_svd", "r", "rs", "rsv" (the paper's cases,
        presets of :class:`RigidityPolicy`), "rigidity" (bare :class:`RigidityConfig`
        defaults), "fim", "homing", "random", "straight".
    **options
        Overrides: any :class:`RigidityConfig` field for the rigidity planners (e.g.
        ``solver="exact"``, ``prune_k=40``, ``priority="fisher"``), ``search`` for "fim".

    Raises
    ------
    ValueError
        Unknown name (the message lists the known ones) or a bad option value (naming the
        parameter and the value).
    TypeError
        An option the policy does not take (naming the option and the policy).

    Examples
    --------
    >>> make_policy("full_svd", solver="exact").config.solver
    'exact'
    """
    return registry.make_policy(name, **options)
