"""Fisher information of RSS measurements about the target position (numpy only).

For the log-distance path-loss model ``P = P0 - 10 beta log10(s / s0) + N(0, sigma^2)`` the
Fisher information that measurements at positions ``p_k`` carry about a target at ``x`` is

``J(x) = b sum_k u_k u_k^T / s_k^2``,  ``u_k = (x - p_k) / s_k``,  ``s_k = ||x - p_k||``,
``b = (10 beta / (sigma ln 10))^2``

(method.md section 4; Lee & Seo, arXiv 2502.11278, refs. Uluskan 2020, Wang 2018). ``P0`` and
``s0`` do not enter ``J``. Distances are clamped to ``s >= s0`` as in the channel model, so a
measurement taken on top of the target contributes finite information.
"""

from __future__ import annotations

import math

import numpy as np

from rigid_env._types import BoolArray, FloatArray

__all__ = [
    "fim_det",
    "fim_det_with_candidates",
    "fim_logdet",
    "fisher_coefficient",
    "fisher_information",
    "fisher_weights",
    "planner_fisher_coefficient",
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
    positions: FloatArray, x: FloatArray, b: float, *, s0: float = 1.0
) -> FloatArray:
    """Per-measurement Fisher weight ``b / s_k^2`` at ``x``, ``ndarray of shape (..., N)``."""
    d = np.asarray(x)[..., None, :] - positions
    s2 = np.maximum(np.einsum("...i,...i->...", d, d), s0 * s0)
    return np.asarray(b / s2)


def fisher_information(
    positions: FloatArray,
    x: FloatArray,
    b: float,
    *,
    s0: float = 1.0,
    mask: BoolArray | None = None,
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

    Returns
    -------
    J : ndarray of shape (..., 2, 2)
    """
    d = np.asarray(x)[..., None, :] - positions  # (..., N, 2): x - p_k
    s2 = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]
    # J = b sum_k d_k d_k^T / (s_k^2 max(s_k, s0)^2): u_k u_k^T / s_k^2 with u_k = d_k / s_k.
    # A measurement at x (closer than 1e-50 m) has no direction; its term is taken as 0.
    w = b / (np.maximum(s2, s0 * s0) * np.where(s2 > 1e-100, s2, np.inf))
    if mask is not None:
        w = w * mask
    return np.asarray(np.matmul(np.swapaxes(d * w[..., None], -1, -2), d))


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
