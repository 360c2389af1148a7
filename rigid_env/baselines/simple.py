"""Reference planners without an information objective: uniform random headings, flying
straight, and homing on the current estimate."""

from __future__ import annotations

import numpy as np

from rigid_env._types import IntArray
from rigid_env.baselines.base import BasePolicy
from rigid_env.core.kinematics import aim_points, checked_spread_m, headings_toward
from rigid_env.core.state import PlannerState

__all__ = ["HomingPolicy", "RandomPolicy", "StraightPolicy"]


class RandomPolicy(BasePolicy):
    """Every UAV picks a candidate uniformly at random (from the policy's seeded Generator)."""

    name = "random"

    def _decide(self, state: PlannerState) -> IntArray:
        return self.rng.integers(0, state.config.num_headings, size=state.num_uavs)


class StraightPolicy(BasePolicy):
    """Every UAV keeps its heading (the middle candidate index)."""

    name = "straight"

    def _decide(self, state: PlannerState) -> IntArray:
        return np.full(state.num_uavs, state.config.num_headings // 2, dtype=np.int64)


class HomingPolicy(BasePolicy):
    """Every UAV flies to the current estimate: the oracle's rule on ``x_hat`` (certainty
    equivalence).

    The cheating oracle (:mod:`rigid_env.evaluation.oracle`) flies to the true target; this
    planner applies the same rule to what a policy may see, the estimate of
    :class:`~rigid_env.core.state.PlannerState`, re-aimed every epoch: each UAV takes the
    candidate heading closest to the bearing of its aim point, which for a team of one or two
    is the estimate itself, and for a larger team a point ``spread_m`` from it
    (:func:`rigid_env.core.kinematics.aim_points`: evenly spread directions, 100 m by default).
    A baseline of RSS source seeking (fly to where the target is believed to be: closer
    measurements have the same dB error over a shorter range), and a handoff planner
    (``handoff=homing``, :mod:`rigid_env.agents.handoff`).

    Parameters
    ----------
    spread_m : float or None
        Distance of the aim points from the estimate [m], finite and >= 0 (None: 0 for a team
        of one or two, else 100).
    """

    name = "homing"

    def __init__(self, spread_m: float | None = None) -> None:
        super().__init__()
        self.spread_m = checked_spread_m(spread_m)

    def _decide(self, state: PlannerState) -> IntArray:
        aim = aim_points(state.estimate, state.num_uavs, self.spread_m)
        return headings_toward(state.positions, state.headings, aim, state.turn_offsets())
