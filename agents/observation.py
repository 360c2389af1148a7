"""The environments' observation, computed from a :class:`~rigid_env.state.PlannerState`.

The evaluation harness hands a policy only the planner-facing state, never an observation, so a
trained policy rebuilds the observation it was trained on from that state.
:func:`observation_from_state` reproduces :meth:`rigid_env.simulation.Simulation.
central_observations` and :meth:`~rigid_env.simulation.Simulation.agent_observations` exactly
(bit for bit: the same operations on arrays of the same layout); ``tests/test_observation.py``
checks it against both env APIs at every step of an episode.

Everything the observation uses is in the state (positions, headings, estimate, covariance, the
latest RSS of each UAV = the last ``I`` measurements, the epoch, the scenario's starts and
horizon) except the estimator's search region, which sets the length scale ``L``: hence the
``estimator`` argument.
"""

from __future__ import annotations

import numpy as np

from rigid_env.config import EstimatorConfig
from rigid_env.simulation import OBS_GLOBAL, OBS_PER_UAV, obs_bounds
from rigid_env.state import PlannerState

__all__ = ["observation_from_state"]


def observation_from_state(
    state: PlannerState, estimator: EstimatorConfig | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The central and the per-UAV observation of the episode in ``state``.

    Parameters
    ----------
    state : PlannerState
        The planner-facing state after an epoch's measurements (``env.state``).
    estimator : EstimatorConfig, optional
        The estimator configuration of the env that produced ``state`` (its region sets the
        normalisation); default ``EstimatorConfig()``.

    Returns
    -------
    central : ndarray of shape (6 I + 7,), float32
        The Gymnasium env's observation (layout: :meth:`rigid_env.simulation.Simulation.
        central_observations`).
    per_agent : ndarray of shape (I, 6 I + 7), float32
        Row ``i`` is the PettingZoo observation of ``uav_i``: its own block first, then the
        other UAVs in cyclic order ``i + 1, ..., i - 1``, then the global block.

    Examples
    --------
    >>> from rigid_env.gym_env import RSSLocalizationEnv
    >>> env = RSSLocalizationEnv(horizon_epochs=3)
    >>> obs, _ = env.reset(seed=0)
    >>> central, per_agent = observation_from_state(env.state)
    >>> bool((central == obs).all()), per_agent.shape
    (True, (2, 19))
    """
    est = estimator if estimator is not None else EstimatorConfig()
    cfg = state.config
    I = state.num_uavs
    # Constants as Simulation.__init__ computes them (same expressions: same floats).
    r = est.region_m
    centre = np.array([0.5 * (r[0] + r[1]), 0.5 * (r[2] + r[3])])
    half_w = np.array([0.5 * (r[1] - r[0]), 0.5 * (r[3] - r[2])])
    scale = float(half_w.max())
    log_range_scale = 10.0 * cfg.path_loss_exponent * np.log10(scale / cfg.reference_distance_m)
    starts = np.array(cfg.starts(), dtype=np.float64)
    lo, hi = (b.astype(np.float64) for b in obs_bounds(I))
    pm = np.array([1.0, -1.0])

    # Batch-of-one arrays with the simulation's layout, so that every ufunc sees the same
    # shapes and strides as in Simulation.central_observations (and picks the same loop).
    positions = np.asarray(state.positions, dtype=np.float64)[None]
    headings = np.asarray(state.headings, dtype=np.float64)[None]
    estimate = np.asarray(state.estimate, dtype=np.float64)[None]
    C = np.asarray(state.covariance, dtype=np.float64)[None]
    # measurements are epoch-major: the last I are this epoch's, in UAV order
    last_rss = np.asarray(state.measurement_rss_dbm, dtype=np.float64)[-I:][None]
    epoch = np.array([state.epoch], dtype=np.int64)

    out = np.empty((1, I * OBS_PER_UAV + OBS_GLOBAL))
    per = out[:, : I * OBS_PER_UAV].reshape(1, I, OBS_PER_UAV)
    np.subtract(positions, estimate[:, None, :], out=per[..., 0:2])
    per[..., 0:2] /= scale
    np.cos(headings, out=per[..., 2])
    np.sin(headings, out=per[..., 3])
    np.multiply(last_rss, -1.0 / log_range_scale, out=per[..., 4])
    per[..., 4] += cfg.tx_power_dbm / log_range_scale
    off = positions - starts
    np.hypot(off[..., 0], off[..., 1], out=per[..., 5])
    per[..., 5] /= scale
    glob = out[:, I * OBS_PER_UAV :]
    np.subtract(estimate, centre, out=glob[:, 0:2])
    glob[:, 0:2] /= half_w
    a, c, d = C[:, 0, 0], C[:, 0, 1], C[:, 1, 1]
    half = 0.5 * (a - d)
    rad = np.hypot(half, c)
    lam = (0.5 * (a + d))[:, None] + rad[:, None] * pm  # major, minor axis variance
    glob[:, 2:4] = np.log10(1.0 + np.sqrt(np.maximum(lam, 0.0))) / np.log10(1.0 + scale)
    two_theta = np.arctan2(c, half)
    np.cos(two_theta, out=glob[:, 4])
    np.sin(two_theta, out=glob[:, 5])
    np.divide(epoch, cfg.horizon_epochs, out=glob[:, 6])
    np.clip(out, lo, hi, out=out)
    central = out.astype(np.float32)

    cyclic = (np.arange(I)[:, None] + np.arange(I)[None, :]) % I  # row i: i, i+1, ...
    blocks = central[:, : I * OBS_PER_UAV].reshape(1, I, OBS_PER_UAV)[:, cyclic]
    g = np.broadcast_to(central[:, None, I * OBS_PER_UAV :], (1, I, OBS_GLOBAL))
    per_agent = np.concatenate((blocks.reshape(1, I, I * OBS_PER_UAV), g), axis=2)
    return central[0], per_agent[0]
