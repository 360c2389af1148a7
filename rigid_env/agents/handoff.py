"""A learned policy that hands the episode to a planner once the estimate is confident.

Learned policies are trained to bring the estimate within the success radius quickly; after
that their reward says little about precision (docs/method.md section 8b: on the search task
their final errors are ~7 m median against the FIM planner's 0.5 m). A *handoff* keeps the
learned policy for the search and lets a planner (the FIM planner by default) fly the rest of
the episode, from the first epoch at which the estimate's Cramer-Rao radius (the square root of
the largest eigenvalue of ``PlannerState.covariance``, which every policy sees) is at most
``crlb_m``; it stays with the planner until the episode ends. The default radius is the FCC's
50 m: the learned policy searches until the estimator itself claims success-level accuracy,
and the planner, whose objective is the information the measurements add, refines. Picked on
200 validation episodes of the search task (base seed 2, none of the leaderboard's), MAPPO
(3M env steps) handing to FIM at a radius of 17 / 30 / 45 / 60 m: T80 47 / 47 / 47 / 45 s
(47 without a handoff) and final RMSE 7.8 / 2.5 / 1.4 / 1.1 m (11.3 without; FIM alone 58 s,
1.7 m).

In the harness: ``marl:path=<run>,handoff=fim`` or ``ppo:path=<model.zip>,handoff=fim``
(``handoff_crlb_m=`` to change the radius).
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from rigid_env.core.state import PlannerState

__all__ = ["DEFAULT_HANDOFF_CRLB_M", "Handoff", "crlb_radius_m"]

DEFAULT_HANDOFF_CRLB_M = 50.0
"""The default Cramer-Rao radius of the handoff [m]: the FCC's 50 m success radius."""


def crlb_radius_m(state: PlannerState) -> float:
    """The estimate's Cramer-Rao radius [m]: sqrt of the covariance's largest eigenvalue
    (``inf`` while the covariance is not finite)."""
    cov = np.asarray(state.covariance, dtype=np.float64)
    if not np.all(np.isfinite(cov)):
        return math.inf
    return float(math.sqrt(max(float(np.linalg.eigvalsh(cov)[-1]), 0.0)))


class Handoff:
    """The planner a learned policy hands over to, and when (see the module docstring).

    Parameters
    ----------
    planner : str or None
        A planner of :data:`rigid_env.baselines.PLANNERS` ("fim", "rsv", ...); None: no handoff.
    crlb_m : float
        The Cramer-Rao radius at or below which the planner takes over [m], in (0, 1e4].
    """

    def __init__(self, planner: str | None, crlb_m: float = DEFAULT_HANDOFF_CRLB_M) -> None:
        if (
            isinstance(crlb_m, bool)
            or not isinstance(crlb_m, numbers.Real)
            or not math.isfinite(crlb_m)
            or not 0.0 < crlb_m <= 1e4
        ):
            raise ValueError(f"handoff_crlb_m must be a number in (0, 1e4] m, got {crlb_m!r}")
        self.crlb_m: float = float(crlb_m)
        self.name = planner
        self.planner: Any = None
        if planner is not None:
            from rigid_env.baselines import available_policies, make_policy

            if not isinstance(planner, str) or planner not in available_policies():
                raise ValueError(
                    f"handoff must be one of the planners {sorted(available_policies())}, "
                    f"got {planner!r}"
                )
            self.planner = make_policy(planner)
        self.handed_at: int | None = None
        """the epoch of the handoff in this episode (None: not yet)"""

    def reset(self, seed: int | None) -> None:
        self.handed_at = None
        if self.planner is not None:
            self.planner.reset(seed)

    def check_scenario(self, scenario: Any) -> None:
        if self.planner is not None:
            self.planner.check_scenario(scenario)

    def take(self, state: PlannerState) -> bool:
        """Whether the planner decides this epoch (latched: once handed, for the episode)."""
        if self.planner is None:
            return False
        if self.handed_at is None and crlb_radius_m(state) <= self.crlb_m:
            self.handed_at = int(state.epoch)
        return self.handed_at is not None

    def decide(self, state: PlannerState) -> Any:
        """The planner's decision (untimed: the learned policy's :meth:`act` times it)."""
        return self.planner._decide(state)
