"""The planner interface shared by every heuristic policy, and its decision-time records.

A policy sees only the :class:`~rigid_env.core.state.PlannerState` (never the true target) and
returns one candidate index per UAV. Usage::

    policy = make_policy("rsv", prune_k=20)
    policy.reset(seed=0)                      # at episode start: re-seeds its own Generator
    action = policy.act(env.unwrapped.state)  # ndarray of shape (I,), int64, in [0, l)

Every call of :meth:`BasePolicy.act` appends a :class:`DecisionRecord` to
``policy.decision_records``; :meth:`BasePolicy.pop_records` returns them and clears the list.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from rigid_env._types import IntArray
from rigid_env.core.state import PlannerState

if TYPE_CHECKING:
    from rigid_env.core.config import ScenarioConfig

__all__ = ["BasePolicy", "DecisionRecord", "Policy", "agent_names"]


def agent_names(num_uavs: int) -> list[str]:
    """The PettingZoo agent names ``uav_0 ... uav_{I-1}``."""
    return [f"uav_{i}" for i in range(num_uavs)]


@dataclass(frozen=True)
class DecisionRecord:
    """Wall time and framework size of one planning decision.

    Attributes
    ----------
    epoch : int
        ``state.epoch`` at the decision.
    num_measurements : int
        Measurements taken so far (``state.num_measurements``).
    framework_measurements : int
        Measurements the planner's framework held: after pruning for pruned rigidity planners,
        all of them otherwise (0 for planners without a framework: random, straight).
    wall_time_s : float
        ``time.perf_counter`` time of the whole decision (every UAV, every candidate; the
        estimator is not part of it) [s].
    """

    epoch: int
    num_measurements: int
    framework_measurements: int
    wall_time_s: float


@runtime_checkable
class Policy(Protocol):
    """What the evaluation and the environments expect of a planner."""

    name: str
    decision_records: list[DecisionRecord]

    def reset(self, seed: int | None = None) -> None: ...

    def act(self, state: PlannerState) -> IntArray: ...

    def act_parallel(self, state: PlannerState) -> dict[str, int]: ...

    def pop_records(self) -> list[DecisionRecord]: ...


class BasePolicy(ABC):
    """Base class: seeding, timing, records and the PettingZoo view of :meth:`act`.

    Subclasses implement :meth:`_decide` and may override :meth:`_framework_measurements` and
    :meth:`_on_reset`.
    """

    name: str = "base"

    def __init__(self) -> None:
        self.rng = np.random.default_rng()
        self.decision_records: list[DecisionRecord] = []
        self._last_framework = 0

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: re-seed the policy's own Generator and drop per-episode caches."""
        self.rng = np.random.default_rng(seed)
        self._on_reset()

    def _on_reset(self) -> None:  # noqa: B027 - an optional hook, empty by design
        """Hook for per-episode state (the pruning queue)."""

    def check_scenario(self, scenario: ScenarioConfig) -> None:  # noqa: B027 - optional hook
        """Raise ``ValueError`` (with the reason) when this policy cannot run ``scenario``.

        The evaluation calls it before its first episode, so that a policy that cannot work
        (a joint search too large to hold, a model trained for another team size) is refused
        at once instead of failing every episode. The default accepts every scenario.
        """

    @abstractmethod
    def _decide(self, state: PlannerState) -> IntArray:
        """Candidate index of every UAV, ``ndarray of shape (I,)``."""

    def act(self, state: PlannerState) -> IntArray:
        """Candidate index of every UAV, ``ndarray of shape (I,)`` of int64 in ``[0, l)``.

        Valid for the Gymnasium env's ``MultiDiscrete([l] * I)`` action; the middle index
        keeps the heading. The call is timed and recorded in ``decision_records``.
        """
        t0 = time.perf_counter()
        a = np.asarray(self._decide(state), dtype=np.int64).reshape(state.num_uavs)
        dt = time.perf_counter() - t0
        self.decision_records.append(
            DecisionRecord(
                epoch=int(state.epoch),
                num_measurements=state.num_measurements,
                framework_measurements=self._last_framework,
                wall_time_s=dt,
            )
        )
        return a

    def act_parallel(self, state: PlannerState) -> dict[str, int]:
        """The same decision as a PettingZoo action dict ``{"uav_0": idx, ...}``."""
        a = self.act(state)
        names = agent_names(state.num_uavs)
        return {name: int(x) for name, x in zip(names, a.tolist(), strict=True)}

    def pop_records(self) -> list[DecisionRecord]:
        """Return the decision records so far and clear them."""
        out, self.decision_records = self.decision_records, []
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"
