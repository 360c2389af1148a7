"""The observation vector: one definition for the envs, the batched env and trained policies.

Layout of the central vector (``D = 6 I + 7``), each value clipped to its bound
(:func:`obs_bounds`); ``L`` is the half-width of the estimator's search region (500 m):

per UAV ``i`` (6 values, UAV-major):
  0, 1: ``(p_i - x_hat) / L`` in [-4, 4];
  2, 3: ``cos h_i, sin h_i``;
  4: latest RSS as a normalised log-range ``(P0 - P_i) / (10 beta log10(L / s0))`` in
     [-1, 3] (0 at s0, 1 at L);
  5: distance flown from the start ``|p_i - start_i| / L`` in [0, 4];
global (7 values):
  ``(x_hat - centre) / half-width`` (2, in [-1, 1]), ``log10(1 + sigma) / log10(1 + L)`` for
  the major and minor axis std of the CRLB covariance (2, in [0, 2]), ``cos 2 theta,
  sin 2 theta`` of the major axis (2), elapsed fraction ``t / horizon`` (1, in [0, 1]).

The per-UAV view of UAV ``i`` (PettingZoo) lists its own block first, then the other UAVs in
cyclic order ``i + 1, ..., i - 1``, then the global block.

Everything here is computable from a :class:`~rigid_env.core.state.PlannerState` plus the
estimator's region (:meth:`ObservationBuilder.from_state`), which is how a trained policy
rebuilds its observation inside the evaluation harness.
"""

from __future__ import annotations

import numpy as np

from rigid_env._types import FloatArray, IntArray
from rigid_env.core.config import EstimatorConfig, ScenarioConfig
from rigid_env.core.kernels.epoch import observe_batch
from rigid_env.core.state import PlannerState

__all__ = ["OBS_GLOBAL", "OBS_PER_UAV", "ObservationBuilder", "obs_bounds", "obs_size"]

OBS_PER_UAV = 6
"""Features per UAV in an observation."""
OBS_GLOBAL = 7
"""Features shared by all UAVs in an observation."""

# Observation bounds (the Box of the envs); values are clipped into them.
OBS_REL_POS_MAX = 4.0
OBS_LOG_RANGE_MIN, OBS_LOG_RANGE_MAX = -1.0, 3.0
OBS_LOG_STD_MAX = 2.0


def obs_size(num_uavs: int) -> int:
    """Length of one observation vector: ``6 I + 7``."""
    return OBS_PER_UAV * num_uavs + OBS_GLOBAL


def obs_bounds(num_uavs: int) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of an observation vector (float32 Box)."""
    lo_u = [-OBS_REL_POS_MAX, -OBS_REL_POS_MAX, -1.0, -1.0, OBS_LOG_RANGE_MIN, 0.0]
    hi_u = [OBS_REL_POS_MAX, OBS_REL_POS_MAX, 1.0, 1.0, OBS_LOG_RANGE_MAX, OBS_REL_POS_MAX]
    lo_g = [-1.0, -1.0, 0.0, 0.0, -1.0, -1.0, 0.0]
    hi_g = [1.0, 1.0, OBS_LOG_STD_MAX, OBS_LOG_STD_MAX, 1.0, 1.0, 1.0]
    lo = np.array(lo_u * num_uavs + lo_g, dtype=np.float32)
    hi = np.array(hi_u * num_uavs + hi_g, dtype=np.float32)
    return lo, hi


class ObservationBuilder:
    """Builds observations for a scenario and estimator region (batched over episodes)."""

    def __init__(self, scenario: ScenarioConfig, estimator: EstimatorConfig) -> None:
        I = scenario.num_uavs
        self.scenario = scenario
        r = estimator.region_m
        self.centre = np.array([0.5 * (r[0] + r[1]), 0.5 * (r[2] + r[3])])
        self.half = np.array([0.5 * (r[1] - r[0]), 0.5 * (r[3] - r[2])])
        self.scale = float(self.half.max())  # L, the length scale [m]
        s0 = scenario.reference_distance_m
        self.log_range_scale = 10.0 * scenario.path_loss_exponent * np.log10(self.scale / s0)
        self.starts = np.array(scenario.starts(), dtype=np.float64)
        self.lo, self.hi = (b.astype(np.float64) for b in obs_bounds(I))
        self._geo = np.array(
            [self.scale, self.log_range_scale, scenario.tx_power_dbm, *self.centre, *self.half,
             float(scenario.horizon_epochs)]
        )  # fmt: skip
        self._cyclic = (np.arange(I)[:, None] + np.arange(I)[None, :]) % I  # row i: i, i+1, ...

    def central(
        self,
        positions: FloatArray,
        headings: FloatArray,
        estimate: FloatArray,
        covariance: FloatArray,
        last_rss: FloatArray,
        epoch: IntArray,
    ) -> FloatArray:
        """Central observations, ``ndarray of shape (B, 6 I + 7)``, float32.

        Inputs have shapes (B, I, 2), (B, I), (B, 2), (B, 2, 2), (B, I), (B,).
        """
        B, I = positions.shape[0], positions.shape[1]
        out = np.empty((B, I * OBS_PER_UAV + OBS_GLOBAL), dtype=np.float32)
        observe_batch(
            positions, headings, estimate, covariance, last_rss, epoch, self.starts, self._geo,
            self.lo, self.hi, out,
        )  # fmt: skip
        return out

    def per_agent(self, central: FloatArray) -> FloatArray:
        """Per-UAV observations ``(B, I, D)`` from central ones ``(B, D)``."""
        B, I = central.shape[0], self._cyclic.shape[0]
        blocks = central[:, : I * OBS_PER_UAV].reshape(B, I, OBS_PER_UAV)[:, self._cyclic]
        glob = np.broadcast_to(central[:, None, I * OBS_PER_UAV :], (B, I, OBS_GLOBAL))
        return np.concatenate((blocks.reshape(B, I, I * OBS_PER_UAV), glob), axis=2)

    def from_state(self, state: PlannerState) -> tuple[FloatArray, FloatArray]:
        """``(central (D,), per_agent (I, D))`` of the episode in ``state``.

        The latest RSS of each UAV is the last ``I`` measurements (they are epoch-major).
        """
        I = state.num_uavs
        central = self.central(
            np.asarray(state.positions, dtype=np.float64)[None],
            np.asarray(state.headings, dtype=np.float64)[None],
            np.asarray(state.estimate, dtype=np.float64)[None],
            np.asarray(state.covariance, dtype=np.float64)[None],
            np.asarray(state.measurement_rss_dbm, dtype=np.float64)[-I:][None],
            np.array([state.epoch], dtype=np.int64),
        )
        return central[0], self.per_agent(central)[0]
