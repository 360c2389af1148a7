"""FIM-determinant planner (method.md section 4; Uluskan 2020, Wang 2018 via Lee & Seo).

Each UAV heads where ``det J(x_hat)`` is largest, ``J`` accumulated over every past measurement
position plus the candidate new positions, evaluated at the current estimate ``x_hat``. ``J``
is the estimator's model's (:func:`rigid_env.core.fim.planner_model`): the 3-D range with the
UAVs' height above the target, and with the transmit power (or the path-loss exponent) unknown
the position information left once it is estimated too (the Schur complement in the 3x3
information).
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING, Literal

import numpy as np

from rigid_env._types import FloatArray, IntArray
from rigid_env.baselines.base import BasePolicy
from rigid_env.core.fim import planner_model
from rigid_env.core.kernels import fim as kfim
from rigid_env.core.state import PlannerState

if TYPE_CHECKING:
    from rigid_env.core.config import ScenarioConfig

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
    ``b = 1`` (ranking is unchanged by ``b``). The model (power or exponent known or not,
    height) is the state's estimator's. Scoring is the numba kernel
    :mod:`rigid_env.core.kernels.fim` (its oracle:
    :func:`rigid_env.core.fim.fim_det_with_candidates`).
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
        model = planner_model(state)
        b, s0, dz2 = model.b, model.s0, model.dz * model.dz
        # the power or the path-loss exponent estimated too: the Schur complement's det
        nuisance, expo = model.power_unknown or model.exponent_unknown, model.exponent_unknown
        x = np.ascontiguousarray(state.estimate, dtype=np.float64)
        meas = np.ascontiguousarray(state.measurement_positions, dtype=np.float64)
        self._last_framework = state.num_measurements
        cand = np.ascontiguousarray(all_candidates(state), dtype=np.float64)  # (I, l, 2)
        I, l = cand.shape[:2]
        if self.search == "joint":
            combos = joint_combinations(I, l)
            pts = np.ascontiguousarray(cand[np.arange(I), combos])  # (l^I, I, 2)
            if nuisance:
                M = np.zeros(6)
                kfim.moments_add(M, meas, x, b, s0, dz2, expo)
                det = kfim.moments_det_candidates(M, pts, x, b, s0, dz2, expo)
            else:
                J = np.zeros((2, 2))
                kfim.fim_add(J, meas, x, b, s0, dz2)
                det = kfim.fim_det_candidates(J, pts, x, b, s0, dz2)
            return combos[int(np.argmax(det))]
        # one numba call: J accumulated once, then O(1) per candidate, UAVs in order
        if nuisance:
            return np.asarray(kfim.moments_decide_sequential(meas, cand, x, b, s0, dz2, expo))
        return np.asarray(kfim.fim_decide_sequential(meas, cand, x, b, s0, dz2))
