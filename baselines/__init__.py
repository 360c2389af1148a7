"""Heuristic planners: FIM determinant, rigidity (Full SVD, R, R+S, R+S+V), random, straight.

>>> from baselines import make_policy, available_policies
>>> available_policies()
('fim', 'full_svd', 'r', 'random', 'rigidity', 'rs', 'rsv', 'straight')
>>> policy = make_policy("rsv", prune_k=20)
>>> policy.reset(seed=0)
"""

from __future__ import annotations

import dataclasses
from typing import Any

from baselines.base import BasePolicy, DecisionRecord, Policy, agent_names
from baselines.fim import FIMPolicy
from baselines.rigidity import PRESETS, RigidityConfig, RigidityPolicy
from baselines.simple import RandomPolicy, StraightPolicy

__all__ = [
    "BasePolicy",
    "DecisionRecord",
    "FIMPolicy",
    "Policy",
    "RandomPolicy",
    "RigidityConfig",
    "RigidityPolicy",
    "StraightPolicy",
    "agent_names",
    "available_policies",
    "make_policy",
]

_RIGIDITY_OPTIONS = tuple(f.name for f in dataclasses.fields(RigidityConfig))
_OPTIONS: dict[str, tuple[str, ...]] = {
    **{name: _RIGIDITY_OPTIONS for name in PRESETS},
    "fim": ("search",),
    "random": (),
    "straight": (),
}


def available_policies() -> tuple[str, ...]:
    """Names accepted by :func:`make_policy`, sorted."""
    return tuple(sorted(_OPTIONS))


def make_policy(name: str, **options: Any) -> BasePolicy:
    """Build a planner by name: the one registry.

    Parameters
    ----------
    name : str
        One of :func:`available_policies`: "full_svd", "r", "rs", "rsv" (the paper's cases,
        presets of :class:`RigidityPolicy`), "rigidity" (bare :class:`RigidityConfig`
        defaults), "fim", "random", "straight".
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
    if name not in _OPTIONS:
        known = ", ".join(available_policies())
        raise ValueError(f"unknown policy {name!r}; known policies: {known}")
    allowed = _OPTIONS[name]
    for key in options:
        if key not in allowed:
            hint = f"it takes: {', '.join(allowed)}" if allowed else "it takes no options"
            raise TypeError(f"policy {name!r} got an unknown option {key!r}; {hint}")
    if name in PRESETS:
        return RigidityPolicy(RigidityConfig(**{**PRESETS[name], **options}), name=name)
    if name == "fim":
        return FIMPolicy(**options)
    if name == "random":
        return RandomPolicy()
    return StraightPolicy()
