"""The observation: one definition for the envs, the batched env and trained policies.

Two layouts (:class:`~rigid_env.core.config.ObservationConfig`, the envs' ``observation``
keyword): ``"vector"`` (the default) and ``"likelihood"``, the same vector followed by a
likelihood image. The central vector (``D = 6 I + 7``), each value clipped to its bound
(:func:`obs_bounds`); ``L`` is the half-width of the estimator's search region (500 m; 250 m
where the target is drawn in the 500 m square):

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

likelihood image (``observation="likelihood"`` only: ``G x G`` values after the global block,
``G = likelihood_cells``, 10 by default, so ``D = 6 I + 7 + G^2``):
  the estimator's normalised likelihood ``exp(-(sse - min sse) / (2 sigma^2))`` (``sse``: each
  grid cell's sum of squared dB residuals, :attr:`~rigid_env.core.estimator.GridEstimator.sse`;
  ``sigma``: the scenario's shadowing std in dB, floored at 1e-6 dB), max-pooled over blocks of
  grid cells: a value in [0, 1], 1 in the block of the grid's best cell; a grid without
  measurements would be all ones, but at reset each UAV has measured once, so the first image
  already shows the ring of ranges around the base. Block ``j`` of an axis of ``n`` cells
  holds the cells ``floor(j n / G)`` to ``floor((j + 1) n / G) - 1`` (``floor(n / G)`` or
  ``ceil(n / G)`` of them: the default 51 x 51 grid gives nine blocks of 5 cells and a last
  one of 6 along each axis); ``G`` may not exceed the grid's cells per axis. Row-major: value
  ``j G + i`` is y-block ``j`` (from the south, the smallest y first), x-block ``i`` (from the
  west). The image shows every basin of the posterior (a mirror ambiguity as two bright
  blocks), which the point estimate and its CRLB ellipse above cannot.

The per-UAV view of UAV ``i`` (PettingZoo) lists its own block first, then the other UAVs in
cyclic order ``i + 1, ..., i - 1``, then the global block (and the image, which is global), then
the agent identity (``ObservationConfig.agent_id``; none by default): ``"onehot"``, ``I`` values
with a 1 at ``i``; ``"index"``, the one value ``i / (I - 1)`` in [0, 1] (0 for ``I = 1``). The
per-agent length is :func:`agent_obs_size`, its bounds :func:`agent_obs_bounds`; the central
observation has no identity (it already lists every UAV in a fixed order).

Everything here is computable from a :class:`~rigid_env.core.state.PlannerState` plus the
estimator's config (:meth:`ObservationBuilder.from_state`; the image from
``PlannerState.grid_sse``), which is how a trained policy rebuilds its observation inside the
evaluation harness.
"""

from __future__ import annotations

import numpy as np

from rigid_env._types import FloatArray, IntArray
from rigid_env.core.config import (
    EstimatorConfig,
    ObservationConfig,
    ScenarioConfig,
    check_observation,
)
from rigid_env.core.estimator import MIN_SIGMA_DB
from rigid_env.core.kernels.epoch import observe_batch
from rigid_env.core.state import PlannerState

__all__ = [
    "OBS_GLOBAL",
    "OBS_PER_UAV",
    "ObservationBuilder",
    "agent_id_features",
    "agent_obs_bounds",
    "agent_obs_size",
    "likelihood_image",
    "obs_bounds",
    "obs_size",
    "pool_starts",
]

OBS_PER_UAV = 6
"""Features per UAV in an observation."""
OBS_GLOBAL = 7
"""Features shared by all UAVs in an observation."""

# Observation bounds (the Box of the envs); values are clipped into them.
OBS_REL_POS_MAX = 4.0
OBS_LOG_RANGE_MIN, OBS_LOG_RANGE_MAX = -1.0, 3.0
OBS_LOG_STD_MAX = 2.0


def obs_size(num_uavs: int, observation: ObservationConfig | None = None) -> int:
    """Length of one observation: ``6 I + 7``, plus ``G^2`` with the likelihood image."""
    extra = 0 if observation is None else observation.image_cells
    return OBS_PER_UAV * num_uavs + OBS_GLOBAL + extra


def obs_bounds(
    num_uavs: int, observation: ObservationConfig | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of an observation (float32 Box); the image's are 0 and 1."""
    lo_u = [-OBS_REL_POS_MAX, -OBS_REL_POS_MAX, -1.0, -1.0, OBS_LOG_RANGE_MIN, 0.0]
    hi_u = [OBS_REL_POS_MAX, OBS_REL_POS_MAX, 1.0, 1.0, OBS_LOG_RANGE_MAX, OBS_REL_POS_MAX]
    lo_g = [-1.0, -1.0, 0.0, 0.0, -1.0, -1.0, 0.0]
    hi_g = [1.0, 1.0, OBS_LOG_STD_MAX, OBS_LOG_STD_MAX, 1.0, 1.0, 1.0]
    extra = 0 if observation is None else observation.image_cells
    lo = np.array(lo_u * num_uavs + lo_g + [0.0] * extra, dtype=np.float32)
    hi = np.array(hi_u * num_uavs + hi_g + [1.0] * extra, dtype=np.float32)
    return lo, hi


def agent_id_features(num_uavs: int, observation: ObservationConfig | None = None) -> FloatArray:
    """The identity values of every agent, ``ndarray of shape (I, k)``, float32.

    ``k`` is 0 (``agent_id="none"``), ``I`` (``"onehot"``: row ``i`` is the ``i``-th unit
    vector) or 1 (``"index"``: ``i / (I - 1)``, 0 for one UAV).

    >>> agent_id_features(3, ObservationConfig(agent_id="index")).ravel().tolist()
    [0.0, 0.5, 1.0]
    """
    kind = "none" if observation is None else observation.agent_id
    if kind == "onehot":
        return np.eye(num_uavs, dtype=np.float32)
    if kind == "index":
        return (np.arange(num_uavs, dtype=np.float64) / max(num_uavs - 1, 1))[:, None].astype(
            np.float32
        )
    return np.zeros((num_uavs, 0), dtype=np.float32)


def agent_obs_size(num_uavs: int, observation: ObservationConfig | None = None) -> int:
    """Length of one per-agent observation: :func:`obs_size` plus the agent identity."""
    extra = 0 if observation is None else observation.agent_id_size(num_uavs)
    return obs_size(num_uavs, observation) + extra


def agent_obs_bounds(
    num_uavs: int, observation: ObservationConfig | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of a per-agent observation: :func:`obs_bounds`, then [0, 1] per identity value."""
    lo, hi = obs_bounds(num_uavs, observation)
    k = 0 if observation is None else observation.agent_id_size(num_uavs)
    zeros, ones = np.zeros(k, dtype=np.float32), np.ones(k, dtype=np.float32)
    return np.concatenate((lo, zeros)), np.concatenate((hi, ones))


_ROW_LOOP_MIN = 16
"""Episodes from which :func:`likelihood_image` pools the rows block by block."""


def pool_starts(n: int, cells: int) -> IntArray:
    """First grid cell of each of the ``cells`` blocks of an axis of ``n`` cells.

    Block ``j`` starts at ``floor(j n / cells)``, so the blocks hold ``floor(n / cells)`` or
    ``ceil(n / cells)`` cells each, none empty while ``cells <= n``.

    >>> pool_starts(50, 10).tolist()[:3], pool_starts(51, 10).tolist()[-2:]
    ([0, 5, 10], [40, 45])
    """
    if not 1 <= cells <= n:
        raise ValueError(f"likelihood_cells must lie in [1, {n}] (the grid's cells), got {cells}")
    return np.arange(cells, dtype=np.intp) * n // cells


def likelihood_image(sse: FloatArray, shadowing_std_db: float, cells: int) -> FloatArray:
    """The likelihood image of the module docstring, ``ndarray of shape (B, G, G)``, float32.

    Parameters
    ----------
    sse : ndarray of shape (B, ny, nx)
        Each grid cell's sum of squared dB residuals (row ``iy`` = the ``iy``-th y cell).
    shadowing_std_db : float
        ``sigma`` [dB] (floored at 1e-6 dB, as the estimator's CRLB is).
    cells : int
        ``G``, at most ``min(ny, nx)``.

    The block minimum of ``sse`` is taken first and the exponential after (it is decreasing,
    so this is the max-pool of the likelihood, with ``G^2`` exponentials instead of
    ``ny nx``). Every value is finite and in [0, 1].
    """
    sse = np.asarray(sse, dtype=np.float64)
    B, ny, nx = sse.shape
    rows = pool_starts(ny, cells)
    if B >= _ROW_LOOP_MIN:  # one reduction per row block: faster than reduceat on axis 1
        block = np.empty((B, cells, nx))
        ends = [*rows[1:].tolist(), ny]
        for j, (lo, hi) in enumerate(zip(rows.tolist(), ends, strict=True)):
            np.minimum.reduce(sse[:, lo:hi, :], axis=1, out=block[:, j, :])
    else:  # a few episodes: one call (the minimum is exact, so both give the same values)
        block = np.minimum.reduceat(sse, rows, axis=1)
    block = np.minimum.reduceat(block, pool_starts(nx, cells), axis=2)
    low = block.min(axis=(1, 2), keepdims=True)  # the grid's smallest sse
    sigma = max(float(shadowing_std_db), MIN_SIGMA_DB)
    with np.errstate(over="ignore", under="ignore"):  # a nearly noise-free sigma: exp(-inf) = 0
        img = np.exp((low - block) * (0.5 / (sigma * sigma)))
    return img.astype(np.float32)


class ObservationBuilder:
    """Builds observations for a scenario, estimator and observation option (batched).

    ``observation`` (default: the vector) selects the layout; a likelihood image that does not
    fit the estimator's grid is a ``ValueError`` (:func:`~rigid_env.core.config.
    check_observation`).
    """

    def __init__(
        self,
        scenario: ScenarioConfig,
        estimator: EstimatorConfig,
        observation: ObservationConfig | None = None,
    ) -> None:
        I = scenario.num_uavs
        self.scenario = scenario
        self.estimator = estimator
        self.observation = observation if observation is not None else ObservationConfig()
        check_observation(self.observation, estimator)
        self.cells = self.observation.likelihood_cells if self.observation.image_cells else 0
        self.size = obs_size(I, self.observation)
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
        self._ids = agent_id_features(I, self.observation)  # (I, k), appended per agent
        self.agent_size = self.size + self._ids.shape[1]

    def central(
        self,
        positions: FloatArray,
        headings: FloatArray,
        estimate: FloatArray,
        covariance: FloatArray,
        last_rss: FloatArray,
        epoch: IntArray,
        sse: FloatArray | None = None,
    ) -> FloatArray:
        """Central observations, ``ndarray of shape (B, D)``, float32.

        Inputs have shapes (B, I, 2), (B, I), (B, 2), (B, 2, 2), (B, I), (B,), and ``sse``
        (B, ny, nx), the estimator's grid (needed by the likelihood image only).
        """
        B, I = positions.shape[0], positions.shape[1]
        out = np.empty((B, I * OBS_PER_UAV + OBS_GLOBAL), dtype=np.float32)
        observe_batch(
            positions, headings, estimate, covariance, last_rss, epoch, self.starts, self._geo,
            self.lo, self.hi, out,
        )  # fmt: skip
        if not self.cells:
            return out
        if sse is None:
            raise ValueError("the likelihood observation needs the estimator's grid (sse)")
        img = likelihood_image(sse, self.scenario.shadowing_std_db, self.cells)
        return np.concatenate((out, img.reshape(B, self.cells * self.cells)), axis=1)

    def per_agent(self, central: FloatArray) -> FloatArray:
        """Per-UAV observations ``(B, I, D')`` from central ones ``(B, D)``, float32.

        ``D' = D`` plus the agent identity (:func:`agent_obs_size`); one vectorised gather and
        one concatenation for every episode and agent.
        """
        B, I = central.shape[0], self._cyclic.shape[0]
        blocks = central[:, : I * OBS_PER_UAV].reshape(B, I, OBS_PER_UAV)[:, self._cyclic]
        tail = central.shape[1] - I * OBS_PER_UAV  # the global block (and the image)
        glob = np.broadcast_to(central[:, None, I * OBS_PER_UAV :], (B, I, tail))
        parts = [blocks.reshape(B, I, I * OBS_PER_UAV), glob]
        if self._ids.shape[1]:
            parts.append(np.broadcast_to(self._ids[None], (B, I, self._ids.shape[1])))
        return np.concatenate(parts, axis=2)

    def from_state(self, state: PlannerState) -> tuple[FloatArray, FloatArray]:
        """``(central (D,), per_agent (I, D'))`` of the episode in ``state``.

        The latest RSS of each UAV is the last ``I`` measurements (they are epoch-major); the
        likelihood image comes from ``state.grid_sse``, which must have the estimator's
        :attr:`~rigid_env.core.config.EstimatorConfig.grid_shape` (``ValueError`` otherwise).
        """
        I = state.num_uavs
        sse = None
        if self.cells:
            shape = self.estimator.grid_shape
            if state.grid_sse is None or tuple(state.grid_sse.shape) != shape:
                got = None if state.grid_sse is None else tuple(state.grid_sse.shape)
                raise ValueError(
                    f"the likelihood observation needs PlannerState.grid_sse of the estimator's "
                    f"grid shape {shape} (ny, nx), got {got}: build the state with an env whose "
                    "estimator is the one passed here"
                )
            sse = np.asarray(state.grid_sse, dtype=np.float64)[None]
        central = self.central(
            np.asarray(state.positions, dtype=np.float64)[None],
            np.asarray(state.headings, dtype=np.float64)[None],
            np.asarray(state.estimate, dtype=np.float64)[None],
            np.asarray(state.covariance, dtype=np.float64)[None],
            np.asarray(state.measurement_rss_dbm, dtype=np.float64)[-I:][None],
            np.array([state.epoch], dtype=np.int64),
            sse,
        )
        return central[0], self.per_agent(central)[0]
