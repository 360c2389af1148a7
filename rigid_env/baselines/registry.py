"""The one registry of the planners: name, factory, options and help text, in one table.

:func:`rigid_env.baselines.make_policy`, :func:`rigid_env.baselines.available_policies`, the planner
list of ``rigid-env demo --help`` and ``rigid-env evaluate --help``, and the planner table of the
README (:func:`planners_markdown`; ``tests/test_planner_registry.py`` checks the README against it)
all read :data:`PLANNERS`. A planner is added by one :class:`Planner` entry in :data:`_TABLE`; the
table is checked when the module is imported, so a half-registered entry (no factory, options
that are not a tuple of names, a rigidity preset without an entry) fails at import, not by
building some other planner.

>>> PLANNERS["rsv"].options[:3]
('solver', 'scoring', 'prune_k')
>>> make_policy("straight").name
'straight'
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from rigid_env.baselines.base import BasePolicy
from rigid_env.baselines.fim import FIMPolicy
from rigid_env.baselines.rigidity import PRESETS, RigidityConfig, RigidityPolicy
from rigid_env.baselines.simple import HomingPolicy, RandomPolicy, StraightPolicy

__all__ = ["PLANNERS", "Planner", "available_policies", "make_policy", "planners_markdown"]


@dataclass(frozen=True)
class Planner:
    """One registered planner."""

    name: str
    """the name of :func:`make_policy` and the CLI"""
    factory: Callable[..., BasePolicy]
    """builds the policy from the options given (each one of ``options``)"""
    options: tuple[str, ...]
    """the keyword options the factory takes (empty: none)"""
    help: str
    """one line for the CLI help and the README"""


def _rigidity(name: str) -> Callable[..., BasePolicy]:
    def build(**options: Any) -> BasePolicy:
        return RigidityPolicy(RigidityConfig(**{**PRESETS[name], **options}), name=name)

    build.__name__ = f"build_{name}"
    return build


_RIGIDITY_OPTIONS = tuple(f.name for f in dataclasses.fields(RigidityConfig))
_RIGIDITY_HELP = {
    "full_svd": "the paper's Full SVD: rigidity value sigma_k of the whole framework by "
    "numpy's SVD (solver=exact: the same decisions, fast)",
    "r": "the paper's R: randomized SVD of the whole framework",
    "rs": "the paper's R+S: randomized SVD with smooth scoring",
    "rsv": "the paper's R+S+V: randomized SVD, smooth scoring, the framework pruned to the "
    "20 highest-RSS vertices",
    "rigidity": "RigidityConfig's own defaults: exact solver, exact scoring, no pruning",
}

_TABLE: tuple[Planner, ...] = (
    Planner(
        "fim",
        FIMPolicy,
        ("search",),
        "greedy maximiser of the Fisher-information determinant (search=sequential|joint)",
    ),
    *(Planner(n, _rigidity(n), _RIGIDITY_OPTIONS, _RIGIDITY_HELP[n]) for n in _RIGIDITY_HELP),
    Planner(
        "homing",
        HomingPolicy,
        ("spread_m",),
        "every UAV flies to the current estimate, a team of 3+ to points spread_m (100 m) "
        "around it (the oracle's rule on the estimate)",
    ),
    Planner("random", RandomPolicy, (), "every UAV picks a candidate heading at random"),
    Planner("straight", StraightPolicy, (), "every UAV keeps its heading"),
)


def _checked(table: tuple[Planner, ...]) -> Mapping[str, Planner]:
    """The table as a read-only name -> entry map, or ``RuntimeError`` naming the bad entry."""
    out: dict[str, Planner] = {}
    for p in table:
        bad = (
            "no name"
            if not isinstance(p.name, str) or not p.name
            else "a duplicate name"
            if p.name in out
            else "no factory"
            if not callable(p.factory)
            else "options that are not a tuple of names"
            if not isinstance(p.options, tuple) or not all(isinstance(o, str) for o in p.options)
            else "no help text"
            if not isinstance(p.help, str) or not p.help.strip()
            else None
        )
        if bad:
            raise RuntimeError(f"planner registry entry {p.name!r} has {bad}: {p!r}")
        out[p.name] = p
    missing = sorted(set(PRESETS) - set(out))
    if missing:
        raise RuntimeError(f"rigidity presets without a planner registry entry: {missing}")
    return MappingProxyType(dict(sorted(out.items())))


PLANNERS: Mapping[str, Planner] = _checked(_TABLE)
"""Every planner: name -> :class:`Planner` (read-only, sorted by name)."""


def available_policies() -> tuple[str, ...]:
    """Names accepted by :func:`make_policy`, sorted."""
    return tuple(PLANNERS)


def make_policy(name: str, **options: Any) -> BasePolicy:
    """Build a planner by name (see :func:`rigid_env.baselines.make_policy`)."""
    entry = PLANNERS.get(name) if isinstance(name, str) else None
    if entry is None:
        known = ", ".join(available_policies())
        raise ValueError(f"unknown policy {name!r}; known policies: {known}")
    for key in options:
        if key not in entry.options:
            allowed = entry.options
            hint = f"it takes: {', '.join(allowed)}" if allowed else "it takes no options"
            raise TypeError(f"policy {name!r} got an unknown option {key!r}; {hint}")
    policy = entry.factory(**options)
    if not isinstance(policy, BasePolicy):
        raise TypeError(
            f"the factory of policy {name!r} returned {type(policy).__name__}, not a BasePolicy"
        )
    return policy


def planners_markdown() -> str:
    """The README's planner table (``| name | options | what it does |``)."""
    lines = ["| name | options | what it does |", "|---|---|---|"]
    for p in PLANNERS.values():
        opts = (
            "any `RigidityConfig` field"
            if p.options == _RIGIDITY_OPTIONS
            else (", ".join(f"`{o}`" for o in p.options) or "none")
        )
        lines.append(f"| `{p.name}` | {opts} | {p.help} |")
    return "\n".join(lines) + "\n"
