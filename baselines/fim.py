"""FIM-determinant planner (method.md section 4; Uluskan 2020, Wang 2018 via Lee & Seo).

Each UAV heads where ``det J(x_hat)`` is largest, ``J`` accumulated over every past measurement
position plus the candidate new positions, evaluated at the current estimate ``x_hat``.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING, Literal

import numpy as np

from baselines.base import BasePolicy
from rigid_env._types import FloatArray, IntArray
from rigid_env.fim import fim_det_with_candidates, fisher_information, planner_fisher_coefficient
from rigid_env.state import PlannerState

if TYPE_CHECKING:
    from rigid_env.config import ScenarioConfig

__all__ = ["MAX_JOINT_COMBINATIONS", "FIMPolicy", "all_candidates", "joint_combinations"]

MAX_JOINT_COMBINATIONS = 100_000
"""Most joint actions ``l^I`` a joint search enumerates. The scorers hold arrays of
``l^I x (vertices) x 2`` floats: 41^3 = 68,921 combinations (3 UAVs, the paper's 41 headings)
fit, 41^4 = 2.8 million need gigabytes (and 41^5 ran out of memory)."""


def check_joint_size(num_uavs: int, num_headings: int) -> int:
    """``l^I``, or ``ValueError`` when it exceeds :data:`MAX_JOINT_COMBINATIONS`."""
    n = int(num_headings) ** int(num_uavs)  # Python ints: no overflow
    if n > MAX_JOINT_COMBINATIONS:
        raise ValueError(
            f"search='joint' would enumerate num_headings**num_uavs = {num_headings}**{num_uavs}"
            f" = {n:,} joint actions, more than the limit of {MAX_JOINT_COMBINATIONS:,} (memory"
            " and time grow as l^I); use search='sequential', fewer UAVs or fewer num_headings"
        )
    return n


def all_candidates(state: PlannerState) -> FloatArray:
    """Candidate positions of every UAV, ``ndarray of shape (I, l, 2)``."""
    return np.stack([state.candidate_positions(i) for i in range(state.num_uavs)])


def joint_combinations(num_uavs: int, num_headings: int) -> IntArray:
    """Every joint action, ``ndarray of shape (l^I, I)``, lexicographic (UAV 0 slowest).

    Raises ``ValueError`` beyond :data:`MAX_JOINT_COMBINATIONS` (:func:`check_joint_size`).
    """
    check_joint_size(num_uavs, num_headings)
    grid = itertools.product(range(num_headings), repeat=num_uavs)
    return np.array(list(grid), dtype=np.int64).reshape(-1, num_uavs)


class FIMPolicy(BasePolicy):
    """Greedy maximiser of the Fisher-information determinant.

    Parameters
    ----------
    search : {"sequential", "joint"}
        "sequential" (default): UAVs decide in order, UAV ``i`` with the chosen new positions
        of UAVs ``< i`` already added; "joint": every one of the ``l^I`` combinations.

    Notes
    -----
    Ties go to the lowest candidate index (``numpy.argmax``). A noise-free channel uses
    ``b = 1`` (ranking is unchanged by ``b``).
    """

    name = "fim"

    def __init__(self, *, search: Literal["sequential", "joint"] = "sequential") -> None:
        super().__init__()
        if search not in ("sequential", "joint"):
            raise ValueError(f"search must be 'sequential' or 'joint', got {search!r}")
        self.search = search

    def check_scenario(self, scenario: ScenarioConfig) -> None:
        if self.search == "joint":
            check_joint_size(scenario.num_uavs, scenario.num_headings)

    def _decide(self, state: PlannerState) -> IntArray:
        cfg = state.config
        b = planner_fisher_coefficient(cfg.path_loss_exponent, cfg.shadowing_std_db)
        s0 = cfg.reference_distance_m
        x = state.estimate
        J = fisher_information(state.measurement_positions, x, b, s0=s0)
        self._last_framework = state.num_measurements
        cand = all_candidates(state)  # (I, l, 2)
        I, l = cand.shape[:2]
        if self.search == "joint":
            combos = joint_combinations(I, l)
            pts = cand[np.arange(I), combos]  # (l^I, I, 2)
            det = fim_det_with_candidates(J, pts, x, b, s0=s0)
            return combos[int(np.argmax(det))]
        out = np.empty(I, dtype=np.int64)
        for i in range(I):
            det = fim_det_with_candidates(J, cand[i][:, None, :], x, b, s0=s0)
            out[i] = int(np.argmax(det))
            J = J + fisher_information(cand[i, out[i]][None], x, b, s0=s0)
        return out
