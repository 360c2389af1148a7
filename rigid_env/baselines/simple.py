"""Reference planners without an objective: uniform random headings, and flying straight."""

from __future__ import annotations

import numpy as np

from rigid_env._types import IntArray
from rigid_env.baselines.base import BasePolicy
from rigid_env.core.state import PlannerState

__all__ = ["RandomPolicy", "StraightPolicy"]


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
