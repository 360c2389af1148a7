"""The policies of an experiment: :class:`PolicySpec` (a name, options and a label) and the
paper's list, :data:`PAPER_POLICIES`.

A spec is what ``--policy`` parses and what ``config.json`` stores; :meth:`PolicySpec.make`
builds the policy itself (a baseline of :func:`rigid_env.baselines.make_policy`, a trained PPO
model, the suite's oracle, or any factory named by its dotted path).
"""

from __future__ import annotations

import importlib
import json
import os
import re
from dataclasses import dataclass
from typing import Any

__all__ = ["LEARNED_POLICIES", "PAPER_POLICIES", "PolicySpec", "dotted_factories"]

LEARNED_POLICIES: tuple[str, ...] = ("ppo", "marl")
"""The names of trained models: ``ppo:<model.zip>`` (SB3) and ``marl:<run folder>`` (MAPPO,
IPPO); the text after the colon is their ``path``."""

PAPER_POLICIES: tuple[str, ...] = (
    "fim",
    "full_svd=full_svd:solver=exact",
    "r=r:solver=exact",
    "rs=rs:solver=exact",
    "rsv",
)
"""The paper's experiment: FIM and the four rigidity cases. ``full_svd``, ``r`` and ``rs`` run
their Monte Carlo episodes with the exact fast solver, which makes the literal solvers'
decisions (tested in tests/test_baselines.py; for ``r`` because its sketch ``p = min(2k, n)``
is ``n``, so the randomized SVD is exact up to rounding) at a small fraction of their cost;
their timing episodes use the literal solvers (``numpy.linalg.svd``, randomized SVD)."""

_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_.]*$")


def _parse_value(text: str) -> Any:
    if text.lower() in ("none", "null"):
        return None
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _format_value(v: Any) -> str:
    return "none" if v is None else v if isinstance(v, str) else json.dumps(v)


@dataclass(frozen=True)
class PolicySpec:
    """One policy of an experiment: a planner name, its options and a unique label.

    The text form (``--policy``) is ``[LABEL=]NAME[:KEY=VALUE[,KEY=VALUE...]]``, e.g. ``rsv``,
    ``rsv:prune_k=40``, ``K40=rsv:prune_k=40,priority=fisher``. ``NAME`` is a name of
    :func:`rigid_env.baselines.available_policies` or the dotted path of a factory
    (``package.module.callable``) that takes the options as keywords and returns a policy.
    Values are JSON (``40``, ``0.5``, ``true``), ``none``, or else a string. The label defaults
    to the canonical text without a label (``rsv:prune_k=40``).

    >>> PolicySpec.parse("K40=rsv:prune_k=40").label, PolicySpec.parse("rsv:prune_k=40").label
    ('K40', 'rsv:prune_k=40')
    """

    name: str
    options: tuple[tuple[str, Any], ...] = ()
    label: str = ""

    def __post_init__(self) -> None:
        if not _NAME_RE.match(self.name):
            raise ValueError(f"policy name must be a name or dotted path, got {self.name!r}")
        object.__setattr__(self, "options", tuple((str(k), v) for k, v in self.options))
        keys = [k for k, _ in self.options]
        if len(set(keys)) != len(keys):
            raise ValueError(f"policy {self.name!r} got an option twice: {keys}")
        if not self.label:
            object.__setattr__(self, "label", self.canonical())

    @classmethod
    def parse(cls, text: str) -> PolicySpec:
        """Parse ``[LABEL=]NAME[:KEY=VALUE,...]``; ``ValueError`` naming the text if malformed."""
        head, _, opts = text.strip().partition(":")
        label, eq, name = head.partition("=")
        if not eq:
            label, name = "", head
        elif not label.strip():  # "=rsv": a forgotten label, not a request for the default one
            raise ValueError(
                f"--policy {text!r}: empty LABEL before '=' (give one, or drop the '=': the "
                "label then is the spec itself)"
            )
        if name.strip() in LEARNED_POLICIES and opts and ("=" not in opts or os.path.exists(opts)):
            # ppo:<model.zip> is short for ppo:path=<model.zip> (marl:<run folder> likewise); an
            # existing file or folder is a path whatever it holds (run folders named lr=3e-4,
            # a,b or v1:final)
            return cls(name=name.strip(), options=(("path", opts),), label=label.strip())
        options: list[tuple[str, Any]] = []
        for item in filter(None, (s.strip() for s in opts.split(","))):
            key, eq, value = item.partition("=")
            if not eq or not key.strip():
                raise ValueError(
                    f"--policy {text!r}: options must be KEY=VALUE, got {item!r} "
                    "(form: [LABEL=]NAME[:KEY=VALUE,...])"
                )
            options.append((key.strip(), _parse_value(value.strip())))
        if not name.strip():
            raise ValueError(f"--policy {text!r}: no policy name")
        return cls(name=name.strip(), options=tuple(options), label=label.strip())

    def canonical(self) -> str:
        """``NAME[:KEY=VALUE,...]``, the text form without the label."""
        opts = ",".join(f"{k}={_format_value(v)}" for k, v in self.options)
        return f"{self.name}:{opts}" if opts else self.name

    def literal_options(self) -> dict[str, Any]:
        """The options of the timing phase: these without ``solver`` (the preset's own)."""
        return {k: v for k, v in self.options if k != "solver"}

    def make(self, *, literal: bool = False) -> Any:
        """Build the policy (``literal``: with the preset's literal solver)."""
        opts = self.literal_options() if literal else dict(self.options)
        if self.name == "ppo":  # a trained PPO model (extra "rl"); see rigid_env.agents.ppo_policy
            return importlib.import_module("rigid_env.agents.ppo_policy").PPOPolicy(**opts)
        if self.name == "marl":  # a MAPPO/IPPO run (extra "marl"); see rigid_env.agents.marl_policy
            return importlib.import_module("rigid_env.agents.marl_policy").MarlPolicy(**opts)
        if self.name == "oracle":  # the suite's cheating reference, never a planner
            from rigid_env.evaluation.oracle import OraclePolicy

            return OraclePolicy(**opts)
        if "." in self.name:
            module, _, attr = self.name.rpartition(".")
            return getattr(importlib.import_module(module), attr)(**opts)
        from rigid_env.baselines import make_policy

        return make_policy(self.name, **opts)

    @property
    def dotted(self) -> bool:
        """Whether the name is a dotted path: :meth:`make` imports and calls that factory."""
        return "." in self.name

    def to_json(self) -> dict[str, Any]:
        return {
            "label": self.label,
            "name": self.name,
            "options": dict(self.options),
            "timing_options": self.literal_options(),
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> PolicySpec:
        return cls(name=d["name"], options=tuple(d["options"].items()), label=d["label"])


def dotted_factories(specs: Any) -> list[PolicySpec]:
    """The specs whose :meth:`PolicySpec.make` would import and call a dotted-path factory.

    A stored ``config.json`` or ``suite.json`` is data, not code: ``--resume`` rebuilds these
    only when the user names them again on the command line (a shared folder whose file
    names ``os.system`` must not run a command).
    """
    return [s for s in specs if s.dotted]
