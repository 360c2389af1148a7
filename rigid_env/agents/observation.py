"""The environments' observation, computed from a :class:`~rigid_env.core.state.PlannerState`.

The evaluation harness hands a policy only the planner-facing state, never an observation, so a
trained policy rebuilds the observation it was trained on from that state.
:func:`observation_from_state` uses the envs' own :class:`rigid_env.core.observation.
ObservationBuilder` on batch-of-one arrays, so it equals their observations bit for bit;
``tests/test_observation.py`` checks it against both env APIs at every step of an episode.

Everything the observation uses is in the state (positions, headings, estimate, covariance, the
latest RSS of each UAV = the last ``I`` measurements, the epoch, the scenario's starts and
horizon; for the ``"likelihood"`` observation the estimator's grid ``PlannerState.grid_sse``
and the scenario's shadowing std) except the estimator's search region, which sets the length
scale ``L``: hence the ``estimator`` argument; and the option itself: the ``observation``
argument.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from rigid_env.core.config import (
    EstimatorConfig,
    ObservationConfig,
    ObservationKind,
    ScenarioConfig,
    estimator_for,
)
from rigid_env.core.observation import ObservationBuilder
from rigid_env.core.state import PlannerState

__all__ = ["check_training_scenario", "observation_from_state"]


def observation_from_state(
    state: PlannerState,
    estimator: EstimatorConfig | None = None,
    observation: ObservationConfig | ObservationKind | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The central and the per-UAV observation of the episode in ``state``.

    Parameters
    ----------
    state : PlannerState
        The planner-facing state after an epoch's measurements (``env.state``).
    estimator : EstimatorConfig, optional
        The estimator configuration of the env that produced ``state`` (its region sets the
        normalisation); default: ``estimator_for(state.config)``, the envs' own default.
    observation : ObservationConfig or "vector" or "likelihood", optional
        The env's observation option (a string: that layout with the default
        ``likelihood_cells``); default the vector.

    Returns
    -------
    central : ndarray of shape (D,), float32
        The Gymnasium env's observation, ``D = 6 I + 7`` (``+ G^2`` with the likelihood image;
        layout: :mod:`rigid_env.core.observation`).
    per_agent : ndarray of shape (I, D'), float32
        Row ``i`` is the PettingZoo observation of ``uav_i``: its own block first, then the
        other UAVs in cyclic order ``i + 1, ..., i - 1``, then the global block (and image),
        then its identity when ``observation.agent_id`` asks for one (``D' = D + I`` one-hot,
        ``D + 1`` index, else ``D``).

    Raises
    ------
    ValueError
        For the likelihood image, when ``state.grid_sse`` is missing or not of the
        estimator's grid shape.

    Examples
    --------
    >>> from rigid_env.envs.gym_env import RSSLocalizationEnv
    >>> env = RSSLocalizationEnv(horizon_epochs=3)
    >>> obs, _ = env.reset(seed=0)
    >>> central, per_agent = observation_from_state(env.state)
    >>> bool((central == obs).all()), per_agent.shape
    (True, (2, 19))
    """
    est = estimator_for(state.config, estimator)
    if isinstance(observation, str):
        observation = ObservationConfig(observation=observation)
    return ObservationBuilder(state.config, est, observation).from_state(state)


def check_training_scenario(what: str, trained: ScenarioConfig, scenario: ScenarioConfig) -> None:
    """A trained policy (``what``: "the PPO model at <path>", ...) against the scenario it is
    asked to run: ``ValueError`` when the observation or action sizes differ (``num_uavs``,
    ``num_headings``), naming both; a ``UserWarning`` naming the fields when the scenario differs
    otherwise (it runs, off its training distribution: a model of the paper's fixed target on
    uniform targets is one such experiment). ``horizon_epochs`` is left out of the warning: the
    harness's timing episodes are shorter by design."""
    if scenario.num_uavs != trained.num_uavs or scenario.num_headings != trained.num_headings:
        raise ValueError(
            f"{what} was trained with num_uavs={trained.num_uavs}, "
            f"num_headings={trained.num_headings}; the scenario has num_uavs={scenario.num_uavs}, "
            f"num_headings={scenario.num_headings} (the observation and the action sizes depend "
            "on both): evaluate it on its training scenario"
        )
    a, b = dataclasses.asdict(trained), dataclasses.asdict(scenario)
    differ = [k for k in a if k != "horizon_epochs" and a[k] != b.get(k)]
    if differ:
        fields = ", ".join(f"{k}={b.get(k)!r} (trained: {a[k]!r})" for k in differ)
        warnings.warn(
            f"{what} runs on a scenario it was not trained on: {fields}; its numbers are "
            "off its training distribution",
            UserWarning,
            stacklevel=3,
        )
