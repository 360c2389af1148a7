"""The environments' observation, computed from a :class:`~rigid_env.core.state.PlannerState`.

The evaluation harness hands a policy only the planner-facing state, never an observation, so a
trained policy rebuilds the observation it was trained on from that state.
:func:`observation_from_state` uses the envs' own :class:`rigid_env.core.observation.
ObservationBuilder` on batch-of-one arrays, so it equals their observations bit for bit;
``tests/test_observation.py`` checks it against both env APIs at every step of an episode.

Everything the observation uses is in the state (positions, headings, estimate, covariance, the
latest RSS of each UAV = the last ``I`` measurements, the epoch, the scenario's starts and
horizon) except the estimator's search region, which sets the length scale ``L``: hence the
``estimator`` argument.
"""

from __future__ import annotations

import numpy as np

from rigid_env.core.config import EstimatorConfig
from rigid_env.core.observation import ObservationBuilder
from rigid_env.core.state import PlannerState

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
        The Gymnasium env's observation (layout: :meth:`rigid_env.core.simulation.Simulation.
        central_observations`).
    per_agent : ndarray of shape (I, 6 I + 7), float32
        Row ``i`` is the PettingZoo observation of ``uav_i``: its own block first, then the
        other UAVs in cyclic order ``i + 1, ..., i - 1``, then the global block.

    Examples
    --------
    >>> from rigid_env.envs.gym_env import RSSLocalizationEnv
    >>> env = RSSLocalizationEnv(horizon_epochs=3)
    >>> obs, _ = env.reset(seed=0)
    >>> central, per_agent = observation_from_state(env.state)
    >>> bool((central == obs).all()), per_agent.shape
    (True, (2, 19))
    """
    est = estimator if estimator is not None else EstimatorConfig()
    return ObservationBuilder(state.config, est).from_state(state)
