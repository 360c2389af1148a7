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
``P0`` could also explain, so only the spread of the ``v_k`` informs the position.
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
) -> FloatArray:
    """Per-measurement Fisher weight at ``x``: the trace of its term of ``J``, ``(..., N)``.

    ``b / max(s_k, s0)^2`` for the 2-D range (as before; with ``dz`` the horizontal share
    ``|d_k|^2 / s_k^2`` of it). With ``power_unknown`` the term of measurement ``k`` in the
    Schur complement is ``b (v_k - v_bar)(v_k - v_bar)^T`` (:func:`fisher_information`), whose
    trace ``b |v_k - v_bar|^2`` is the weight: a measurement counts by how far its ``v_k``
    lies from the others', and the weights sum to ``tr J``.
    """
    d = np.asarray(x)[..., None, :] - positions
    h2 = np.einsum("...i,...i->...", d, d)
    if power_unknown:
        g = d * _root_weights(h2 + dz * dz, b, s0)[..., None]  # sqrt(b) v_k
        g = g - g.mean(axis=-2, keepdims=True)
        return np.asarray(np.einsum("...i,...i->...", g, g))
    if dz == 0.0:
        return np.asarray(b / np.maximum(h2, s0 * s0))
    s2 = h2 + dz * dz
    return np.asarray(b / np.maximum(s2, s0 * s0) * (h2 / s2))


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

    Returns
    -------
    J : ndarray of shape (..., 2, 2)
    """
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
    if not power_unknown:
        return np.asarray(J)
    m = np.sum(d * np.sqrt(w)[..., None], axis=-2)  # sum_k sqrt(b) v_k, (..., 2)
    n = np.asarray(d.shape[-2] if mask is None else np.sum(mask, axis=-1), dtype=np.float64)
    n = np.maximum(n, 1.0)[..., None, None]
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
    is estimated (the Schur complement of :func:`fisher_information`).
    """

    b: float
    s0: float
    dz: float
    power_unknown: bool


def planner_model(state: PlannerState) -> PlannerModel:
    """The model of the estimator behind ``state`` (its ``estimator``; None: the default)."""
    sc, est = state.config, state.estimator
    return PlannerModel(
        b=planner_fisher_coefficient(sc.path_loss_exponent, sc.shadowing_std_db),
        s0=sc.reference_distance_m,
        dz=model_height_m(sc, est),
        power_unknown=est is not None and est.power_unknown,
    )
