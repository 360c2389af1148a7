"""The task's stages, composed once per env: their named parameters and per-episode draws.

The epoch kernel (:mod:`rigid_env.core.kernels.epoch`) runs the stages of
:mod:`rigid_env.core.kernels.stages` (target motion, channel, estimator model, reward,
termination); :func:`stage_params` builds their one parameter record from the configs, when a
:class:`~rigid_env.core.simulation.Simulation` is built. What a stage draws per episode is
drawn at reset from the episode's own generator, after the target and the shadowing (so that a
scenario without the draw keeps the same random stream): :func:`draw_channel` (the true
path-loss exponent, shadowing std and transmit power, when drawn from a range), then the
target's trajectory
(:mod:`rigid_env.core.motion`, when it moves).
"""

from __future__ import annotations

import math

import numpy as np

from rigid_env.core.channel import log_range_coefficient
from rigid_env.core.config import EstimatorConfig, RewardConfig, ScenarioConfig, model_height_m
from rigid_env.core.estimator import MIN_SIGMA_DB, profile_code
from rigid_env.core.fim import fisher_coefficient
from rigid_env.core.kernels import stages as ks

__all__ = ["REWARD_KIND_CODES", "draw_channel", "stage_params"]

REWARD_KIND_CODES: dict[str, int] = {
    "sparse": ks.REWARD_SPARSE,
    "fim": ks.REWARD_FIM,
    "rigidity": ks.REWARD_RIGIDITY,
    "error": ks.REWARD_ERROR,
}
""":data:`rigid_env.core.config.REWARD_KINDS` -> the reward stage's ``kind`` code."""

_PRIORITY_CODES = {
    "rss": ks.PRIORITY_RSS,
    "recent": ks.PRIORITY_RECENT,
    "fisher": ks.PRIORITY_FISHER,
}


def stage_params(
    scenario: ScenarioConfig,
    estimator: EstimatorConfig,
    reward: RewardConfig,
    *,
    terminate_on_success: bool,
) -> np.ndarray:
    """The stages' parameter record, ``ndarray of shape (1,)`` of dtype ``PARAMS_DTYPE``.

    The estimator model is the nominal channel of ``scenario`` (its ``tx_power_dbm``,
    ``path_loss_exponent`` and ``shadowing_std_db``), whatever the episode's true channel, with
    the transmit power or the path-loss exponent known or not (fitted with the position) and
    the height ``dz`` of ``estimator``
    (:func:`~rigid_env.core.config.model_height_m`).
    """
    p = np.zeros(1, dtype=ks.PARAMS_DTYPE)
    r = p[0]
    r["motion"]["moving"] = scenario.target_motion != "static"
    ch = r["channel"]
    ch["s0"] = scenario.reference_distance_m
    dz = scenario.uav_altitude_m - scenario.target_altitude_m
    ch["dz2"] = dz * dz
    es = r["estimator"]
    es["p0"] = scenario.tx_power_dbm
    es["c"] = log_range_coefficient(scenario.path_loss_exponent)
    es["s0"] = scenario.reference_distance_m
    es["b"] = fisher_coefficient(
        scenario.path_loss_exponent, max(scenario.shadowing_std_db, MIN_SIGMA_DB)
    )
    es["prior_std"] = estimator.prior_std
    es["refine"] = estimator.refine != "none"
    es["refine_iterations"] = estimator.refine_iterations
    es["profiled"] = profile_code(
        power_unknown=estimator.power_unknown, exponent_unknown=estimator.exponent_unknown
    )
    es["dz2"] = model_height_m(scenario, estimator) ** 2
    rw = r["reward"]
    rw["kind"] = REWARD_KIND_CODES[reward.kind]
    rw["priority"] = (
        _PRIORITY_CODES[reward.rigidity_priority] if reward.kind == "rigidity" else ks.PRIORITY_NONE
    )
    rw["sparse_edges"] = reward.rigidity_edges == "sparse"
    rw["unit_rows"] = reward.rigidity_unit_rows
    for name in (
        "w_shaping",
        "gamma",
        "w_success",
        "w_time",
        "rigidity_scale",
        "fim_scale",
        "error_scale",
        "w_accuracy",
        "accuracy_scale_m",
    ):
        rw[name] = getattr(reward, name)
    tm = r["termination"]
    tm["success_radius_m"] = scenario.success_radius_m
    tm["on_success"] = bool(terminate_on_success)
    tm["horizon_epochs"] = scenario.horizon_epochs
    return p


def draw_channel(rng: np.random.Generator, scenario: ScenarioConfig) -> tuple[float, float, float]:
    """The episode's true channel: ``(P0, c, sigma)``, the transmit power [dBm], the path-loss
    coefficient ``5 beta / ln 10`` and the shadowing std [dB].

    ``beta`` is drawn uniformly from ``path_loss_exponent_range``, then ``sigma`` from
    ``shadowing_std_range_db``, then ``P0`` from ``tx_power_range_dbm``, each where it is set
    (one uniform each, in that order); else the nominal value, and nothing is drawn.
    """
    beta = scenario.path_loss_exponent
    if scenario.path_loss_exponent_range is not None:
        beta = float(rng.uniform(*scenario.path_loss_exponent_range))
    sigma = scenario.shadowing_std_db
    if scenario.shadowing_std_range_db is not None:
        sigma = float(rng.uniform(*scenario.shadowing_std_range_db))
    p0 = scenario.tx_power_dbm
    if scenario.tx_power_range_dbm is not None:
        p0 = float(rng.uniform(*scenario.tx_power_range_dbm))
    assert math.isfinite(beta) and math.isfinite(sigma) and math.isfinite(p0)
    return p0, log_range_coefficient(beta), sigma
