"""One epoch of the simulation for a batch of episodes: the task's stages, composed.

:func:`epoch_batch` runs, for each selected episode and in one pass over its own arrays, the
stages of :mod:`rigid_env.core.kernels.stages` in turn: the turn and flight of every UAV, the
target's motion, the channel (each UAV's RSS), the history write, the estimator model (grid,
estimate, Cramer-Rao covariance), the error, termination (success, terminated, truncated) and
the reward (its framework, the potential and the shaped reward). Every stage reads its named
parameters from the one record ``params`` (:data:`~rigid_env.core.kernels.stages.PARAMS_DTYPE`),
built once per env. Episodes run in parallel over ``numba.prange``; each is computed serially,
so its result does not depend on the batch or the thread count.

:func:`observe_batch` writes the normalised float32 observations (the table in
:mod:`rigid_env.core.observation`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from rigid_env.core.kernels._cache import cached_njit
from rigid_env.core.kernels.rigidity import queue_push
from rigid_env.core.kernels.stages import (
    measure,
    move_target,
    potential,
    shaped_reward,
    terminate,
    update_estimate,
    update_framework,
)

__all__ = [
    "STATE_FIELDS",
    "epoch_batch",
    "epoch_serial",
    "observe_batch",
    "queue_push",
]

STATE_FIELDS = (
    "noise",
    "chan",
    "target_path",
    "target",
    "positions",
    "headings",
    "epoch",
    "hist_pos",
    "hist_rss",
    "last_rss",
    "sse",
    "moments",
    "estimate",
    "covariance",
    "information",
    "error",
    "search_epoch",
    "kept_idx",
    "kept_pri",
    "kept_n",
    "frame",
    "frame_n",
    "potential",
    "sigma_k",
    "done",
)
"""The order of the ``state`` tuple of :func:`epoch_batch` (the simulation's batch arrays; a
plain tuple, unpacked by these names in the kernel: numba's dispatch of a namedtuple costs
microseconds more per call)."""


@cached_njit(error_model="numpy")
def _epoch_one(
    e: int,
    fly: bool,
    new_headings: np.ndarray,
    step_m: float,
    state: tuple[np.ndarray, ...],
    const: tuple[np.ndarray, ...],
    params: np.ndarray,
    j: int,
    out: np.ndarray,
) -> None:
    (noise, chan, target_path, target, positions, headings, epoch, hist_pos, hist_rss,
     last_rss, sse, moments, estimate, covariance, information, error, search_epoch, kept_idx,
     kept_pri, kept_n, frame, frame_n, phi_prev, sigma_k, done) = state  # fmt: skip
    grid_x, grid_y, region = const
    p = params[0]
    ni = positions.shape[1]
    two_pi = 2.0 * math.pi
    if fly:
        for i in range(ni):
            h = (new_headings[i] + math.pi) % two_pi - math.pi
            headings[e, i] = h
            positions[e, i, 0] += step_m * math.cos(h)
            positions[e, i, 1] += step_m * math.sin(h)
        epoch[e] += 1
    ep = epoch[e]
    move_target(p.motion, e, ep, target_path, target)
    base = ep * ni
    for i in range(ni):
        rss = measure(p.channel, e, i, ep, positions, target, chan, noise)
        hist_pos[e, base + i, 0] = positions[e, i, 0]
        hist_pos[e, base + i, 1] = positions[e, i, 1]
        hist_rss[e, base + i] = rss
        last_rss[e, i] = rss
    n = base + ni
    update_estimate(p.estimator, e, ep, n, grid_x, grid_y, region, positions, last_rss,
                    hist_pos, hist_rss, sse, moments, estimate, covariance,
                    information)  # fmt: skip
    err = math.hypot(estimate[e, 0] - target[e, 0], estimate[e, 1] - target[e, 1])
    error[e] = err
    success, terminated, truncated = terminate(p.termination, err, ep)
    if search_epoch[e] < 0 and success:
        search_epoch[e] = ep
    rw = p.reward
    update_framework(rw, e, ni, base, hist_pos, hist_rss, estimate, kept_idx, kept_pri, kept_n,
                     frame, frame_n)  # fmt: skip
    phi = potential(rw, e, ni, err, information, kept_idx, frame, frame_n, sigma_k)
    if fly:
        done[e] = terminated or truncated
        out[2, j] = 1.0 if success else 0.0
        out[3, j] = 1.0 if terminated else 0.0
        out[4, j] = 1.0 if truncated else 0.0
        reward, shaping, accuracy = shaped_reward(rw, phi, phi_prev[e], success, terminated, err)
        out[0, j] = reward
        out[1, j] = shaping
        out[5, j] = accuracy
    phi_prev[e] = phi


@cached_njit(parallel=True, error_model="numpy")
def epoch_batch(
    idx: np.ndarray,
    fly: bool,
    new_headings: np.ndarray,
    step_m: float,
    state: tuple[np.ndarray, ...],
    const: tuple[np.ndarray, ...],
    params: np.ndarray,
    out: np.ndarray,
) -> None:
    """One epoch of the episodes ``idx`` (b,), in place on the batch arrays of ``state``.

    Parameters
    ----------
    idx : ndarray of shape (b,), int64
        The episodes to advance.
    fly : bool
        Turn to ``new_headings`` (b, I) [rad] and fly ``step_m`` first (a step), or measure
        where the UAVs are (a reset).
    state : tuple of ndarray, in the order of :data:`STATE_FIELDS`
        ``noise`` (B, H + 1, I): the standard-normal shadowing of every epoch, drawn at reset;
        ``chan`` (B,): the episode's true channel (``TRUTH_DTYPE`` of
        :mod:`~rigid_env.core.kernels.stages`: transmit power, path-loss coefficient, shadowing
        std); ``target_path`` (B, H + 1, 2): the target's trajectory (read only for a moving
        target); ``target`` (B, 2), ``positions`` (B, I, 2), ``headings`` (B, I), ``epoch``
        (B,), ``hist_pos`` (B, N, 2), ``hist_rss`` (B, N), ``last_rss`` (B, I), ``sse``
        (B, ny, nx), ``moments`` (B, 2, ny, nx) (the grid's residual sums with the power
        unknown; (B, 3, ny, nx) with the path-loss exponent unknown; not read otherwise),
        ``estimate`` (B, 2), ``covariance`` and ``information`` (B, 2, 2), ``error`` (B,),
        ``search_epoch`` (B,); the reward's pruning queue
        ``kept_idx``, ``kept_pri`` (B, K), ``kept_n`` (B,); written: the reward's framework
        ``frame`` (B, K + 1, 2) (kept vertices, then the estimate) and ``frame_n`` (B,); the
        potential ``potential`` (B,), the framework's ``sigma_k`` (B,) (rigidity reward) and
        ``done`` (B,) (after a step).
    const : tuple of ndarray
        ``grid_x`` (nx,), ``grid_y`` (ny,): the estimator's cell centres; ``region`` (4,): its
        search region (x_min, x_max, y_min, y_max).
    params : ndarray of shape (1,), dtype :data:`~rigid_env.core.kernels.stages.PARAMS_DTYPE`
        Every stage's named parameters.
    out : ndarray of shape (6, b)
        Written after a step: reward, shaping term, success, terminated, truncated, accuracy
        term.
    """
    for j in prange(idx.shape[0]):
        _epoch_one(idx[j], fly, new_headings[j], step_m, state, const, params, j, out)


@cached_njit(error_model="numpy")
def epoch_serial(
    idx: np.ndarray,
    fly: bool,
    new_headings: np.ndarray,
    step_m: float,
    state: tuple[np.ndarray, ...],
    const: tuple[np.ndarray, ...],
    params: np.ndarray,
    out: np.ndarray,
) -> None:
    """:func:`epoch_batch` on the calling thread (small batches: no thread start-up)."""
    for j in range(idx.shape[0]):
        _epoch_one(idx[j], fly, new_headings[j], step_m, state, const, params, j, out)


@cached_njit(error_model="numpy")
def observe_batch(
    positions: np.ndarray,
    headings: np.ndarray,
    estimate: np.ndarray,
    covariance: np.ndarray,
    last_rss: np.ndarray,
    epoch: np.ndarray,
    starts: np.ndarray,
    geo: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    out: np.ndarray,
) -> None:
    """Central observations into ``out`` (B, 6 I + 7), float32.

    ``geo`` = ``(L, log_range_scale, P0, centre_x, centre_y, half_x, half_y, horizon)``;
    ``lo``/``hi`` (6 I + 7,) are the observation bounds.
    """
    B, ni = positions.shape[0], positions.shape[1]
    L, lrs, p0 = geo[0], geo[1], geo[2]
    cx, cy, hx, hy, horizon = geo[3], geo[4], geo[5], geo[6], geo[7]
    log_l = math.log10(1.0 + L)
    g = 6 * ni
    row = np.empty(out.shape[1])
    for e in range(B):
        for i in range(ni):
            row[6 * i] = (positions[e, i, 0] - estimate[e, 0]) / L
            row[6 * i + 1] = (positions[e, i, 1] - estimate[e, 1]) / L
            row[6 * i + 2] = math.cos(headings[e, i])
            row[6 * i + 3] = math.sin(headings[e, i])
            row[6 * i + 4] = last_rss[e, i] * (-1.0 / lrs) + p0 / lrs
            ox = positions[e, i, 0] - starts[i, 0]
            oy = positions[e, i, 1] - starts[i, 1]
            row[6 * i + 5] = math.hypot(ox, oy) / L
        row[g] = (estimate[e, 0] - cx) / hx
        row[g + 1] = (estimate[e, 1] - cy) / hy
        # axes of the 2 x 2 covariance [[a, c], [c, d]] in closed form
        a, cc, d = covariance[e, 0, 0], covariance[e, 0, 1], covariance[e, 1, 1]
        half = 0.5 * (a - d)
        rad = math.hypot(half, cc)
        mid = 0.5 * (a + d)
        major, minor = max(mid + rad, 0.0), max(mid - rad, 0.0)
        row[g + 2] = math.log10(1.0 + math.sqrt(major)) / log_l
        row[g + 3] = math.log10(1.0 + math.sqrt(minor)) / log_l
        two_theta = math.atan2(cc, half)  # (0, 0) -> 0: an isotropic ellipse reads as angle 0
        row[g + 4] = math.cos(two_theta)
        row[g + 5] = math.sin(two_theta)
        row[g + 6] = epoch[e] / horizon
        for k in range(row.shape[0]):
            v = row[k]
            if v < lo[k]:
                v = lo[k]
            elif v > hi[k]:
                v = hi[k]
            out[e, k] = v
