"""Fisher information of RSS measurements about the target position (numpy only).

For the log-distance path-loss model ``P = P0 - 10 beta log10(s / s0) + N(0, sigma^2)`` the
Fisher information that measurements at positions ``p_k`` carry about a target at ``x`` is

``J(x) = b sum_k u_k u_k^T / s_k^2``,  ``u_k = (x - p_k) / s_k``,  ``s_k = ||x - p_k||``,
``b = (10 beta / (sigma ln 10))^2``

(method.md section 4; Lee & Seo, arXiv 2502.11278, refs. Uluskan 2020, Wang 2018). ``P0`` and
``s0`` do not enter ``J``. Distances are clamped to ``s >= s0`` as in the channel model, so a
measurement taken on top of the target contributes finite information.

The estimator's model generalises this in two ways (method.md sections 2 and 4): the range is
``s_k = sqrt(|x - p_k|^2 + dz^2)`` with the known height ``dz`` of the UAVs above the target
(``d_k = x - p_k`` stays horizontal: ``J = b sum_k d_k d_k^T / s_k^4``), and with the transmit
power unknown the information about ``x`` is what is left once ``P0`` is estimated too, the
Schur complement ``J - j j^T / J_PP`` of the 3x3 information of ``(x, y, P0)``
(:func:`fisher_information_full`): ``b (sum_k v_k v_k^T - n v_bar v_bar^T)``, the scatter of
``v_k = d_k / s_k^2`` about its mean. A common change of every ``v_k`` is what a change of
``P0`` could also explain, so only the spread of the ``v_k`` informs the position. With the
path-loss exponent unknown the nuisance's regressor is ``l_k = ln(max(s_k, s0)^2 / s0^2)``
(proportional to the mean RSS's derivative in ``beta``) instead of 1: ``b (sum_k v_k v_k^T - m
m^T / sum_k l_k^2)``, ``m = sum_k l_k v_k``, the scatter of the ``v_k`` about their fit by ``l_k``
(a change of the ``v_k`` in proportion to the log ranges is what a change of ``beta`` could also
explain). It does not depend on ``beta``, which only scales ``b``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rigid_env._types import BoolArray, FloatArray
from rigid_env.core.config import model_height_m

if TYPE_CHECKING:
    from rigid_env.core.state import PlannerState

__all__ = [
    "PlannerModel",
    "fim_det",
    "fim_det_with_candidates",
    "fim_logdet",
    "fisher_coefficient",
    "fisher_information",
    "fisher_information_full",
    "fisher_weights",
    "planner_fisher_coefficient",
    "planner_model",
]


def fisher_coefficient(path_loss_exponent: float, shadowing_std_db: float) -> float:
    """``b = (10 beta / (sigma ln 10))^2`` [1/dB^2 * dB^2 = dimensionless].

    >>> round(fisher_coefficient(2.0, 5.0), 3)
    3.018
    """
    if shadowing_std_db <= 0.0:
        raise ValueError(
            f"shadowing_std_db must be > 0 for a finite Fisher information, got {shadowing_std_db}"
        )
    return (10.0 * path_loss_exponent / (shadowing_std_db * math.log(10.0))) ** 2


def fisher_weights(
    positions: FloatArray,
    x: FloatArray,
    b: float,
    *,
    s0: float = 1.0,
    dz: float = 0.0,
    power_unknown: bool = False,
    exponent_unknown: bool = False,
) -> FloatArray:
    """Per-measurement Fisher weight at ``x``: the trace of its term of ``J``, ``(..., N)``.

    ``b / max(s_k, s0)^2`` for the 2-D range (as before; with ``dz`` the horizontal share
    ``|d_k|^2 / s_k^2`` of it). With ``power_unknown`` the term of measurement ``k`` in the
    Schur complement is ``b (v_k - v_bar)(v_k - v_bar)^T`` (:func:`fisher_information`), whose
    trace ``b |v_k - v_bar|^2`` is the weight: a measurement counts by how far its ``v_k``
    lies from the others', and the weights sum to ``tr J``. With ``exponent_unknown`` the term
    is ``b (v_k - l_k mu)(v_k - l_k mu)^T``, ``mu = sum_k l_k v_k / sum_k l_k^2`` (the
    residual of ``v_k`` about its fit by the log range ``l_k``; the power's is ``l_k = 1``).
    """
    _check_nuisance(power_unknown, exponent_unknown)
    d = np.asarray(x)[..., None, :] - positions
    h2 = np.einsum("...i,...i->...", d, d)
    if power_unknown or exponent_unknown:
        s2 = h2 + dz * dz
        g = d * _root_weights(s2, b, s0)[..., None]  # sqrt(b) v_k
        r = _regressor(s2, s0, exponent_unknown)
        g = g - r[..., None] * _fit(g, r)[..., None, :]
        return np.asarray(np.einsum("...i,...i->...", g, g))
    if dz == 0.0:
        return np.asarray(b / np.maximum(h2, s0 * s0))
    s2 = h2 + dz * dz
    return np.asarray(b / np.maximum(s2, s0 * s0) * (h2 / s2))


def _check_nuisance(power_unknown: bool, exponent_unknown: bool) -> None:
    if power_unknown and exponent_unknown:
        raise ValueError(
            "power_unknown and exponent_unknown cannot both be True (one nuisance parameter: "
            f"the estimator fits one of them), got power_unknown={power_unknown!r}, "
            f"exponent_unknown={exponent_unknown!r}"
        )


def _regressor(s2: FloatArray, s0: float, exponent: bool) -> FloatArray:
    """The nuisance's regressor per measurement: ``l_k = ln(max(s_k^2, s0^2) / s0^2)`` for the
    exponent (0 inside the clamp), 1 for the power."""
    if not exponent:
        return np.ones_like(s2)
    return np.asarray(np.log(np.maximum(s2, s0 * s0) / (s0 * s0)))


def _fit(g: FloatArray, r: FloatArray) -> FloatArray:
    """``sum_k r_k g_k / sum_k r_k^2`` ``(..., 2)`` (0 where every ``r_k`` is 0)."""
    rr = np.sum(r * r, axis=-1)
    m = np.sum(g * r[..., None], axis=-2)
    return np.asarray(m / np.where(rr > 0.0, rr, 1.0)[..., None])


def _weights(s2: FloatArray, b: float, s0: float) -> FloatArray:
    """``b / (s_k^2 max(s_k, s0)^2)``, 0 for a measurement closer than 1e-50 m (no direction)."""
    return np.asarray(b / (np.maximum(s2, s0 * s0) * np.where(s2 > 1e-100, s2, np.inf)))


def _root_weights(s2: FloatArray, b: float, s0: float) -> FloatArray:
    """``sqrt`` of :func:`_weights`: ``sqrt(b) v_k = d_k`` times this."""
    return np.asarray(np.sqrt(_weights(s2, b, s0)))


def fisher_information(
    positions: FloatArray,
    x: FloatArray,
    b: float,
    *,
    s0: float = 1.0,
    mask: BoolArray | None = None,
    dz: float = 0.0,
    power_unknown: bool = False,
    exponent_unknown: bool = False,
) -> FloatArray:
    """The Fisher information matrix ``J(x)``.

    Parameters
    ----------
    positions : ndarray of shape (..., N, 2)
        Measurement positions ``p_k`` [m].
    x : ndarray of shape (..., 2)
        Point at which ``J`` is evaluated (the estimate) [m].
    b : float
        :func:`fisher_coefficient`.
    s0 : float
        Reference distance: distances are clamped to at least ``s0``.
    mask : ndarray of shape (..., N), optional
        Which measurements count (for padded, batched histories).
    dz : float
        Height of the UAVs above the target [m]: ``s_k^2 = |x - p_k|^2 + dz^2``.
    power_unknown : bool
        The position information with ``P0`` estimated too: the Schur complement of the power
        in :func:`fisher_information_full` (``b (sum_k v_k v_k^T - (sum_k v_k)(sum_k v_k)^T /
        n)``, ``n`` the measurements that count).
    exponent_unknown : bool
        The position information with the path-loss exponent estimated too: the Schur
        complement of ``beta`` in the 3x3 information of ``(x, y, beta)`` (``b (sum_k v_k
        v_k^T - m m^T / sum_k l_k^2)``, ``m = sum_k l_k v_k``, ``l_k = ln(max(s_k, s0)^2 /
        s0^2)``; the known-exponent ``J`` where no measurement lies beyond ``s0``). ``b`` at the
        exponent it is evaluated at. Not with ``power_unknown``.

    Returns
    -------
    J : ndarray of shape (..., 2, 2)
    """
    _check_nuisance(power_unknown, exponent_unknown)
    d = np.asarray(x)[..., None, :] - positions  # (..., N, 2): x - p_k
    s2 = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]
    if dz != 0.0:
        s2 = s2 + dz * dz
    # J = b sum_k d_k d_k^T / (s_k^2 max(s_k, s0)^2): u_k u_k^T / s_k^2 with u_k = d_k / s_k.
    # A measurement at x (closer than 1e-50 m) has no direction; its term is taken as 0.
    w = _weights(s2, b, s0)
    if mask is not None:
        w = w * mask
    J = np.matmul(np.swapaxes(d * w[..., None], -1, -2), d)
    if not (power_unknown or exponent_unknown):
        return np.asarray(J)
    r = _regressor(s2, s0, exponent_unknown)
    if mask is not None:
        r = r * mask
    m = np.sum(d * (np.sqrt(w) * r)[..., None], axis=-2)  # sum_k r_k sqrt(b) v_k, (..., 2)
    n = np.sum(r * r, axis=-1)  # the power: the measurements that count
    n = np.where(n > 0.0, n, 1.0)[..., None, None]  # n = 0: m = 0 too
    return np.asarray(J - m[..., :, None] * m[..., None, :] / n)


def fisher_information_full(
    positions: FloatArray,
    x: FloatArray,
    *,
    path_loss_exponent: float,
    shadowing_std_db: float,
    s0: float = 1.0,
    dz: float = 0.0,
) -> FloatArray:
    """The 3x3 Fisher information of ``(x, y, P0)``, ``ndarray of shape (..., 3, 3)``.

    ``J = sum_k g_k g_k^T / sigma^2`` with ``g_k`` the gradient of the mean RSS
    ``P0 - 10 beta log10(max(s_k, s0) / s0)``: ``-(10 beta / ln 10) v_k`` in the position and
    1 in ``P0`` (``v_k = d_k / (s_k max(s_k, s0))``, the clamp as :func:`fisher_information`,
    ``s_k^2 = |d_k|^2 + dz^2``). The position block of ``J^-1`` is the bound on the position
    with the power unknown; its inverse is :func:`fisher_information` with ``power_unknown``.
    """
    d = np.asarray(x)[..., None, :] - positions
    s2 = np.einsum("...i,...i->...", d, d) + dz * dz
    sig = float(shadowing_std_db)
    gx = -(10.0 * path_loss_exponent / math.log(10.0)) * d * _root_weights(s2, 1.0, s0)[..., None]
    g = np.concatenate((gx, np.ones((*gx.shape[:-1], 1))), axis=-1) / sig  # (..., N, 3)
    return np.asarray(np.matmul(np.swapaxes(g, -1, -2), g))


def fim_det(J: FloatArray) -> FloatArray:
    """``det J`` of ``ndarray of shape (..., 2, 2)`` in closed form."""
    return np.asarray(J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0])


def fim_logdet(J: FloatArray, *, floor: float = 1e-300) -> FloatArray:
    """``log det J``, with ``det J`` floored at ``floor`` so that a singular ``J`` stays finite."""
    return np.asarray(np.log(np.maximum(fim_det(J), floor)))


def planner_fisher_coefficient(path_loss_exponent: float, shadowing_std_db: float) -> float:
    """``b`` for planners: :func:`fisher_coefficient`, or 1 for a noise-free channel.

    With ``sigma = 0`` the information is infinite, but ``det J`` scales as ``b^2`` and every
    planner ranks candidates by it, so any positive ``b`` gives the same decisions.
    """
    if shadowing_std_db <= 0.0:
        return 1.0
    return fisher_coefficient(path_loss_exponent, shadowing_std_db)


def fim_det_with_candidates(
    J0: FloatArray, candidates: FloatArray, x: FloatArray, b: float, *, s0: float = 1.0
) -> FloatArray:
    """``det(J0 + J_c)`` for every candidate set ``c``, ``ndarray of shape (...)``.

    Parameters
    ----------
    J0 : ndarray of shape (2, 2)
        Information accumulated so far (at ``x``).
    candidates : ndarray of shape (..., M, 2)
        ``M`` new measurement positions per candidate (one per UAV moving).
    x : ndarray of shape (2,)
        The estimate at which ``J`` is evaluated [m].
    b : float
    s0 : float

    Returns
    -------
    det : ndarray of shape (...)
        ``O(M)`` per candidate: each new measurement adds ``b u u^T / s^2``.
    """
    J = np.asarray(J0) + fisher_information(np.asarray(candidates), np.asarray(x), b, s0=s0)
    return fim_det(J)


@dataclass(frozen=True)
class PlannerModel:
    """The estimator's model as the planners' Fisher information needs it.

    ``b`` (:func:`planner_fisher_coefficient`), ``s0`` [m], ``dz`` [m] (the UAVs' height above
    the target, :func:`~rigid_env.core.config.model_height_m`), and whether the transmit power
    or the path-loss exponent is estimated (the Schur complements of
    :func:`fisher_information`). ``b`` is the nominal exponent's: with the exponent unknown it
    would be the fitted one's, which scales every candidate's ``det`` alike and so ranks them
    the same.
    """

    b: float
    s0: float
    dz: float
    power_unknown: bool
    exponent_unknown: bool = False


def planner_model(state: PlannerState) -> PlannerModel:
    """The model of the estimator behind ``state`` (its ``estimator``; None: the default)."""
    sc, est = state.config, state.estimator
    return PlannerModel(
        b=planner_fisher_coefficient(sc.path_loss_exponent, sc.shadowing_std_db),
        s0=sc.reference_distance_m,
        dz=model_height_m(sc, est),
        power_unknown=est is not None and est.power_unknown,
        exponent_unknown=est is not None and est.exponent_unknown,
    )
