"""The FIM-determinant planner's candidate scoring (numba).

``J(x) = b sum_k d_k d_k^T / (s_k^2 max(s_k, s0)^2)``, ``d_k = x - p_k``, ``s_k^2 = |d_k|^2 +
dz2`` (``dz2``: the squared height of the UAVs above the target, 0 for the paper's 2-D range)
(as :func:`rigid_env.core.fim.fisher_information`, its numpy oracle); a measurement closer than
1e-50 m to ``x`` has no direction and contributes 0. Plain arrays in and out, serial (one
decision).

With the transmit power unknown (``profiled``) the information about ``x`` is the Schur
complement ``S - m m^T / n`` of the power in the 3x3 information, which is not a sum over the
measurements; it is kept as the moments ``M = (S00, S01, S11, m0, m1, n)``: ``S = sum_k g_k
g_k^T`` (the known-power ``J``), ``m = sum_k g_k``, ``g_k = sqrt(w_k) d_k``, and ``n`` the
count, each a sum, so a candidate still adds in ``O(1)``. With the path-loss exponent unknown
(``exponent``) the same moments hold the Schur complement of ``beta`` in the 3x3 information of
``(x, y, beta)``: the mean RSS's derivative in ``beta`` is ``-10 log10(max(s_k, s0) / s0)``,
proportional to ``l_k = ln(max(s_k^2, s0^2) / s0^2)``, so ``m = sum_k l_k g_k`` and ``n = sum_k
l_k^2`` (the factors cancel in ``S - m m^T / n``; the power's is the case ``l_k = 1``), as the
estimator's bound (:func:`rigid_env.core.kernels.estimator._fisher_sums_exponent`). ``n = 0``
(no measurement beyond ``s0``) leaves ``m = 0``: the known-exponent ``J``.
"""

from __future__ import annotations

import math

import numpy as np

from rigid_env.core.kernels._cache import cached_njit

__all__ = [
    "fim_add",
    "fim_decide_sequential",
    "fim_det_candidates",
    "moments_add",
    "moments_decide_sequential",
    "moments_det",
    "moments_det_candidates",
]


@cached_njit(error_model="numpy")
def fim_add(J: np.ndarray, pos: np.ndarray, x: np.ndarray, b: float, s0: float, dz2: float) -> None:
    """Add the information of the measurement positions ``pos`` (N, 2) to ``J`` (2, 2) at ``x``."""
    for k in range(pos.shape[0]):
        dx = x[0] - pos[k, 0]
        dy = x[1] - pos[k, 1]
        s2 = dx * dx + dy * dy + dz2
        if s2 > 1e-100:
            w = b / (max(s2, s0 * s0) * s2)
            J[0, 0] += w * dx * dx
            J[0, 1] += w * dx * dy
            J[1, 0] += w * dx * dy
            J[1, 1] += w * dy * dy


@cached_njit(error_model="numpy")
def fim_det_candidates(
    J0: np.ndarray, cand: np.ndarray, x: np.ndarray, b: float, s0: float, dz2: float
) -> np.ndarray:
    """``det(J0 + J_c)`` for every candidate set, ``cand`` (C, M, 2) -> (C,)."""
    out = np.empty(cand.shape[0])
    J = np.empty((2, 2))
    for c in range(cand.shape[0]):
        J[:] = J0
        fim_add(J, cand[c], x, b, s0, dz2)
        out[c] = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
    return out


@cached_njit(error_model="numpy")
def fim_decide_sequential(
    measurements: np.ndarray, cand: np.ndarray, x: np.ndarray, b: float, s0: float, dz2: float
) -> np.ndarray:
    """One greedy decision: UAV ``i`` maximises ``det J`` with UAVs ``< i`` placed.

    Parameters
    ----------
    measurements : ndarray of shape (N, 2)
    cand : ndarray of shape (I, l, 2)
    x : ndarray of shape (2,)
        The estimate.

    Returns
    -------
    action : ndarray of shape (I,), int64
        Ties to the lowest index.
    """
    J = np.zeros((2, 2))
    fim_add(J, measurements, x, b, s0, dz2)
    n_uav = cand.shape[0]
    out = np.empty(n_uav, dtype=np.int64)
    for i in range(n_uav):
        best = 0
        best_det = -np.inf
        for c in range(cand.shape[1]):
            Jc = J.copy()
            fim_add(Jc, cand[i, c : c + 1], x, b, s0, dz2)
            det = Jc[0, 0] * Jc[1, 1] - Jc[0, 1] * Jc[1, 0]
            if det > best_det:  # strict: ties to the lowest index
                best = c
                best_det = det
        out[i] = best
        fim_add(J, cand[i, best : best + 1], x, b, s0, dz2)
    return out


# -------------------------------------- the power or the exponent unknown: Schur complements


@cached_njit(error_model="numpy")
def moments_add(
    M: np.ndarray,
    pos: np.ndarray,
    x: np.ndarray,
    b: float,
    s0: float,
    dz2: float,
    exponent: bool,
) -> None:
    """Add the measurement positions ``pos`` (N, 2) to the moments ``M`` (6,) at ``x``.

    ``exponent``: the nuisance is the path-loss exponent (regressor ``l_k``), else the power
    (regressor 1).
    """
    s02 = s0 * s0
    for k in range(pos.shape[0]):
        dx = x[0] - pos[k, 0]
        dy = x[1] - pos[k, 1]
        s2 = dx * dx + dy * dy + dz2
        # every measurement informs the power, one without direction too; the exponent only
        # one beyond s0 (inside the clamp the mean does not depend on it)
        r = 1.0
        if exponent:
            r = math.log(s2 / s02) if s2 > s02 else 0.0
        if s2 > 1e-100:
            w = b / (max(s2, s02) * s2)
            M[0] += w * dx * dx
            M[1] += w * dx * dy
            M[2] += w * dy * dy
            sw = math.sqrt(w) * r
            M[3] += sw * dx
            M[4] += sw * dy
        M[5] += r * r


@cached_njit(error_model="numpy")
def moments_det(M: np.ndarray) -> float:
    """``det`` of the Schur complement ``S - m m^T / n`` of the moments ``M`` (6,) (``n = 0``:
    ``m = 0`` too, the known-nuisance ``det S``)."""
    n = M[5] if M[5] > 0.0 else 1.0
    j00 = M[0] - M[3] * M[3] / n
    j01 = M[1] - M[3] * M[4] / n
    j11 = M[2] - M[4] * M[4] / n
    return j00 * j11 - j01 * j01


@cached_njit(error_model="numpy")
def moments_det_candidates(
    M0: np.ndarray,
    cand: np.ndarray,
    x: np.ndarray,
    b: float,
    s0: float,
    dz2: float,
    exponent: bool,
) -> np.ndarray:
    """:func:`fim_det_candidates` with the power (or, ``exponent``, the path-loss exponent)
    unknown: from the moments ``M0`` (6,)."""
    out = np.empty(cand.shape[0])
    M = np.empty(6)
    for c in range(cand.shape[0]):
        M[:] = M0
        moments_add(M, cand[c], x, b, s0, dz2, exponent)
        out[c] = moments_det(M)
    return out


@cached_njit(error_model="numpy")
def moments_decide_sequential(
    measurements: np.ndarray,
    cand: np.ndarray,
    x: np.ndarray,
    b: float,
    s0: float,
    dz2: float,
    exponent: bool,
) -> np.ndarray:
    """:func:`fim_decide_sequential` with the power (or, ``exponent``, the path-loss exponent)
    unknown (the Schur complement's ``det``)."""
    M = np.zeros(6)
    moments_add(M, measurements, x, b, s0, dz2, exponent)
    n_uav = cand.shape[0]
    out = np.empty(n_uav, dtype=np.int64)
    Mc = np.empty(6)
    for i in range(n_uav):
        best = 0
        best_det = -np.inf
        for c in range(cand.shape[1]):
            Mc[:] = M
            moments_add(Mc, cand[i, c : c + 1], x, b, s0, dz2, exponent)
            det = moments_det(Mc)
            if det > best_det:  # strict: ties to the lowest index
                best = c
                best_det = det
        out[i] = best
        moments_add(M, cand[i, best : best + 1], x, b, s0, dz2, exponent)
    return out
