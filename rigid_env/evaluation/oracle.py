"""The oracle: a cheating reference that reads the true target and flies every UAV to it.

**Not a baseline.** It is the suite's upper reference for the normalised score
``(T80_random - T80) / (T80_random - T80_oracle)`` (1 = the oracle, 0 = random flight). It
reads the target from the simulation itself, which no policy may do; so it lives here, outside
:func:`rigid_env.baselines.make_policy` and its planner-state contract (a
:class:`~rigid_env.core.state.PlannerState` has no target field), and the harness runs it through
its own entry point (:meth:`OraclePolicy.act_privileged`), never through ``act(state)``.

Each epoch every UAV takes the candidate heading (within its turn limit) closest to the
bearing of its aim point; ties go to the lower index. The aim point is the target itself for a
team of one or two; a larger team splits up and approaches from evenly spread directions, UAV
``i`` aiming at ``spread_m`` (100 m) from the target at the angle ``45 deg + 360 deg i / I``:
four UAVs that all fly at the target bunch up, and their bearings then cross at small angles
(on 60 episodes of the team scenario, T80 fell from 63 s to 51 s with the spread; with two
UAVs the spread made it later, 37 s against 42 s on the search task). Near its aim point a
UAV circles at the turn limit. A learned policy can beat the oracle: locating the target from
afar with well-spread bearings can be faster than flying there.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rigid_env._types import IntArray
from rigid_env.core.kinematics import aim_points, checked_spread_m, headings_toward

__all__ = ["OraclePolicy"]


class OraclePolicy:
    """Flies every UAV straight to the true target (a cheating reference; see the module)."""

    name = "oracle"
    privileged = True
    """the harness calls :meth:`act_privileged` with the env, not ``act`` with a state"""

    def __init__(self, *, spread_m: float | None = None) -> None:
        self.spread_m = checked_spread_m(spread_m)
        """distance of the aim points from the target [m] (None: 0 for I <= 2, else 100)"""
        self.decision_records: list[Any] = []

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset (the oracle is deterministic)."""

    def act(self, state: Any) -> IntArray:
        raise TypeError(
            "the oracle reads the true target, which a PlannerState does not hold: run it "
            "with act_privileged(env) (rigid-env evaluate/suite do), it is not a planner"
        )

    def act_privileged(self, env: Any) -> IntArray:
        """Candidate indices ``(I,)`` for a Gymnasium env of rigid-env (wrapped or not)."""
        sim = env.unwrapped.sim
        return self.actions(
            sim.positions[0], sim.headings[0], sim.target[0], sim.offsets, spread_m=self.spread_m
        )

    @staticmethod
    def actions(
        positions: np.ndarray,
        headings: np.ndarray,
        target: np.ndarray,
        offsets: np.ndarray,
        *,
        spread_m: float | None = None,
    ) -> IntArray:
        """The candidate of each UAV whose new heading is closest to its aim point's bearing.

        ``positions`` (I, 2), ``headings`` (I,), ``target`` (2,), ``offsets`` (l,) the turn
        offsets of the candidates [rad]; ``spread_m`` as :class:`OraclePolicy`.
        """
        pos = np.asarray(positions)
        aim = aim_points(np.asarray(target), pos.shape[0], spread_m)
        return headings_toward(pos, np.asarray(headings), aim, np.asarray(offsets))

    def pop_records(self) -> list[Any]:
        """No decision records (its decisions cost nothing worth timing)."""
        return []
