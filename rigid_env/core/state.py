"""The planner-facing state: what a heuristic planner may see (never the true target)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rigid_env._types import FloatArray, IntArray
from rigid_env.core.config import EstimatorConfig, ScenarioConfig
from rigid_env.core.kinematics import candidate_positions, turn_offsets

__all__ = ["PlannerState"]


@dataclass(frozen=True, eq=False)
class PlannerState:
    """A read-only snapshot of one episode after an epoch's measurements and estimate.

    Every array is a read-only copy, so a planner can neither change the episode nor see it
    change under it. Measurements are in chronological order, epoch-major: epoch 0 UAV 0,
    epoch 0 UAV 1, ..., epoch 1 UAV 0, ...

    Attributes
    ----------
    epoch : int
        Epochs flown so far (0 right after reset, when each UAV has measured at its start).
    positions : ndarray of shape (I, 2)
        Current UAV positions [m].
    headings : ndarray of shape (I,)
        Current UAV headings [rad], 0 = east, counter-clockwise.
    measurement_positions : ndarray of shape (N, 2)
        Where every RSS measurement so far was taken [m], ``N = I (epoch + 1)``.
    measurement_rss_dbm : ndarray of shape (N,)
        The measured RSS [dBm].
    measurement_uav : ndarray of shape (N,)
        Which UAV took each measurement.
    measurement_epoch : ndarray of shape (N,)
        The epoch of each measurement.
    estimate : ndarray of shape (2,)
        The maximum-likelihood target estimate ``x_hat`` [m].
    covariance : ndarray of shape (2, 2)
        Its Cramer-Rao covariance ``J(x_hat)^-1`` (with the estimator's weak prior) [m^2].
    config : ScenarioConfig
        The scenario (speed, epoch, turn limit, channel parameters).
    grid_sse : ndarray of shape (ny, nx) or None
        The estimator's likelihood grid: each cell's sum of squared dB residuals over every
        measurement so far (:attr:`rigid_env.core.estimator.GridEstimator.sse`; row ``iy`` at
        the ``iy``-th cell centre from the south, column ``ix`` from the west;
        ``sse / (2 sigma^2)`` is the negative log-likelihood up to a constant). A function of
        the measurements only, kept so that the ``"likelihood"`` observation can be rebuilt
        from the state (:mod:`rigid_env.core.observation`); no planner reads it. None in states
        not made by a :class:`~rigid_env.core.simulation.Simulation`.
    estimator : EstimatorConfig or None
        The estimator that made ``estimate`` and ``covariance``: its model (transmit power
        known or unknown, the UAVs' height above the target), which the FIM and rigidity
        planners use for their Fisher information (:func:`rigid_env.core.fim.planner_model`).
        None: the default model (power known, 2-D range).
    """

    epoch: int
    positions: FloatArray
    headings: FloatArray
    measurement_positions: FloatArray
    measurement_rss_dbm: FloatArray
    measurement_uav: IntArray
    measurement_epoch: IntArray
    estimate: FloatArray
    covariance: FloatArray
    config: ScenarioConfig
    grid_sse: FloatArray | None = None
    estimator: EstimatorConfig | None = None

    @property
    def num_uavs(self) -> int:
        return int(self.positions.shape[0])

    @property
    def num_measurements(self) -> int:
        return int(self.measurement_rss_dbm.shape[0])

    def turn_offsets(self) -> FloatArray:
        """Heading change of each candidate action [rad], ``ndarray of shape (l,)``."""
        return turn_offsets(self.config.turn_limit_deg, self.config.num_headings)

    def candidate_headings(self, uav: int) -> FloatArray:
        """Heading of each candidate action of UAV ``uav`` [rad], ``ndarray of shape (l,)``."""
        return np.asarray(self.headings[uav] + self.turn_offsets())

    def candidate_positions(self, uav: int) -> FloatArray:
        """Position each candidate action of UAV ``uav`` reaches, ``ndarray of shape (l, 2)``."""
        return candidate_positions(
            self.positions[uav], self.headings[uav], self.turn_offsets(), self.config.step_m
        )


def _frozen(a: np.ndarray) -> np.ndarray:
    b = np.array(a, copy=True)
    b.setflags(write=False)
    return b
