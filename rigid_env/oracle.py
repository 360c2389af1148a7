"""The oracle: a cheating reference that reads the true target and flies every UAV to it.

**Not a baseline.** It is the suite's upper reference for the normalised score
``(T80_random - T80) / (T80_random - T80_oracle)`` (1 = the oracle, 0 = random flight). It
reads the target from the simulation itself, which no policy may do; so it lives here, outside
:func:`baselines.make_policy` and its planner-state contract (a
:class:`~rigid_env.state.PlannerState` has no target field), and the harness runs it through
its own entry point (:meth:`OraclePolicy.act_privileged`), never through ``act(state)``.

Each epoch every UAV takes the candidate heading (within its turn limit) closest to the
bearing of the target; ties go to the lower index. Near the target it circles it at the turn
limit, which keeps it within a few steps of it. A learned policy can beat it: locating the
target from afar with well-spread bearings can be faster than flying there.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rigid_env._types import IntArray
from rigid_env.kinematics import wrap_angle

__all__ = ["OraclePolicy"]


class OraclePolicy:
    """Flies every UAV straight to the true target (a cheating reference; see the module)."""

    name = "oracle"
    privileged = True
    """the harness calls :meth:`act_privileged` with the env, not ``act`` with a state"""

    def __init__(self) -> None:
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
        return self.actions(sim.positions[0], sim.headings[0], sim.target[0], sim.offsets)

    @staticmethod
    def actions(
        positions: np.ndarray, headings: np.ndarray, target: np.ndarray, offsets: np.ndarray
    ) -> IntArray:
        """The candidate of each UAV whose new heading is closest to the target's bearing.

        ``positions`` (I, 2), ``headings`` (I,), ``target`` (2,), ``offsets`` (l,) the turn
        offsets of the candidates [rad].
        """
        d = np.asarray(target)[None, :] - np.asarray(positions)
        bearing = np.arctan2(d[:, 1], d[:, 0])
        turn = wrap_angle(bearing - np.asarray(headings))  # (I,) the turn wanted
        return np.asarray(np.argmin(np.abs(offsets[None, :] - turn[:, None]), axis=1))

    def pop_records(self) -> list[Any]:
        """No decision records (its decisions cost nothing worth timing)."""
        return []
