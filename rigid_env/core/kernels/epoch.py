"""One epoch of the simulation for a batch of episodes, fused: fly, measure, estimate, queue.

:func:`epoch_batch` runs, for each selected episode and in one pass over its own arrays: the
turn and flight of every UAV, the RSS measurement (path loss plus pre-drawn shadowing), the
history write, the likelihood-grid update, the estimate (best cell + Levenberg-Marquardt),
the Cramer-Rao covariance, the error and first-success epoch, the reward's pruning queue and
the gather of the reward's framework. Episodes run in parallel over ``numba.prange``; each is
computed serially, so its result does not depend on the batch or the thread count.

:func:`observe_batch` writes the normalised float32 observations (the table in
:mod:`rigid_env.core.observation`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from rigid_env.core.kernels._cache import cached_njit
from rigid_env.core.kernels.estimator import crlb_one, estimate_one, grid_add_one
from rigid_env.core.kernels.rigidity import queue_push, sigma_k_one

__all__ = [
    "QUEUE_NONE",
    "QUEUE_RECENT",
    "QUEUE_RSS",
    "REWARD_ERROR",
    "REWARD_FIM",
    "REWARD_OUTSIDE",
    "REWARD_RIGIDITY",
    "REWARD_SPARSE",
    "STATE_FIELDS",
    "epoch_batch",
    "epoch_serial",
    "observe_batch",
    "queue_push",
]

QUEUE_NONE, QUEUE_RSS, QUEUE_RECENT = 0, 1, 2
"""``queue`` of :func:`epoch_batch`: no queue, RSS priorities, most-recent priorities."""
REWARD_SPARSE, REWARD_FIM, REWARD_RIGIDITY, REWARD_OUTSIDE, REWARD_ERROR = 0, 1, 2, 3, 4
"""``rew[0]`` of :func:`epoch_batch`: which potential the kernel computes."""


@cached_njit(error_model="numpy")
def _epoch_one(
    e: int,
    fly: bool,
    new_headings: np.ndarray,
    step_m: float,
    queue: int,
    state: tuple[np.ndarray, ...],
    const: tuple[np.ndarray, ...],
    j: int,
    out: np.ndarray,
) -> None:
    (noise, target, positions, headings, epoch, hist_pos, hist_rss, last_rss, sse, estimate,
     covariance, information, error, search_epoch, kept_idx, kept_pri, kept_n, frame, frame_n,
     potential, sigma_k, done) = state  # fmt: skip
    grid_x, grid_y, chan, est, region, rew = const
    p0, c, s0, sigma, b, prior_std, radius = (
        chan[0],
        chan[1],
        chan[2],
        chan[3],
        chan[4],
        chan[5],
        chan[6],
    )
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
    s02 = s0 * s0
    base = ep * ni
    for i in range(ni):
        ddx = positions[e, i, 0] - target[e, 0]
        ddy = positions[e, i, 1] - target[e, 1]
        s2 = ddx * ddx + ddy * ddy
        if s2 < s02:
            s2 = s02
        rss = p0 - c * math.log(s2 / s02) + sigma * noise[e, ep, i]
        hist_pos[e, base + i, 0] = positions[e, i, 0]
        hist_pos[e, base + i, 1] = positions[e, i, 1]
        hist_rss[e, base + i] = rss
        last_rss[e, i] = rss
    n = base + ni
    grid_add_one(sse[e], grid_x, grid_y, positions[e], last_rss[e], p0, c, s0)
    estimate_one(
        sse[e],
        grid_x,
        grid_y,
        hist_pos[e],
        hist_rss[e],
        n,
        estimate[e],
        ep > 0,
        est[0] > 0.0,
        int(est[1]),
        region,
        p0,
        c,
        s0,
        estimate[e],
    )
    crlb_one(estimate[e], hist_pos[e], n, b, s0, prior_std, covariance[e], information[e])
    err = math.hypot(estimate[e, 0] - target[e, 0], estimate[e, 1] - target[e, 1])
    error[e] = err
    if search_epoch[e] < 0 and err <= radius:
        search_epoch[e] = ep
    if queue != QUEUE_NONE:
        _push_and_gather(e, ni, base, queue, hist_pos, hist_rss, estimate, kept_idx, kept_pri,
                         kept_n, frame, frame_n)  # fmt: skip
    _reward(e, fly, err, radius, ep, information, frame, frame_n, rew, potential, sigma_k,
            done, j, out)  # fmt: skip


@cached_njit(error_model="numpy")
def _push_and_gather(
    e: int,
    ni: int,
    base: int,
    queue: int,
    hist_pos: np.ndarray,
    hist_rss: np.ndarray,
    estimate: np.ndarray,
    kept_idx: np.ndarray,
    kept_pri: np.ndarray,
    kept_n: np.ndarray,
    frame: np.ndarray,
    frame_n: np.ndarray,
) -> None:
    """Push this epoch's measurements into the reward's queue; gather the reward's framework."""
    count = kept_n[e]
    for i in range(ni):
        pri = hist_rss[e, base + i] if queue == QUEUE_RSS else float(base + i)
        count = queue_push(kept_idx[e], kept_pri[e], count, base + i, pri)
    kept_n[e] = count
    # the reward's framework: the kept UAV vertices, then the target vertex at the estimate
    for j in range(count):
        s = kept_idx[e, j]
        frame[e, j, 0] = hist_pos[e, s, 0]
        frame[e, j, 1] = hist_pos[e, s, 1]
    frame[e, count, 0] = estimate[e, 0]
    frame[e, count, 1] = estimate[e, 1]
    frame_n[e] = count + 1


@cached_njit(error_model="numpy")
def _reward(
    e: int,
    fly: bool,
    err: float,
    radius: float,
    ep: int,
    information: np.ndarray,
    frame: np.ndarray,
    frame_n: np.ndarray,
    rew: np.ndarray,
    potential: np.ndarray,
    sigma_k: np.ndarray,
    done: np.ndarray,
    j: int,
    out: np.ndarray,
) -> None:
    """The potential ``Phi`` of episode ``e`` and, after a step, its reward into ``out[:, j]``.

    ``rew`` = (kind, w_shaping, gamma, w_success, w_time, scale, unit_rows,
    terminate_on_success, horizon); kind: :data:`REWARD_SPARSE`, :data:`REWARD_FIM`,
    :data:`REWARD_RIGIDITY` (``sigma_k`` of ``frame`` here), :data:`REWARD_ERROR`
    (``-log(1 + err / scale)``, ``err`` the estimate's error against the true target) or
    :data:`REWARD_OUTSIDE` (the caller computes ``Phi``, here only the flags). A success is
    ``err <= radius``. ``out`` rows: reward, shaping, success,
    terminated, truncated (1.0 / 0.0). Terminal states have ``Phi = 0``, so the shaping stays
    potential-based (method.md section 6).
    """
    kind = int(rew[0])
    if kind == REWARD_FIM:
        J = information[e]
        det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
        phi = math.log(det if det > 1e-300 else 1e-300) / rew[5]
    elif kind == REWARD_RIGIDITY:
        sk = sigma_k_one(frame[e, : frame_n[e]], rew[6] > 0.0)
        sigma_k[e] = sk
        phi = sk / rew[5]
    elif kind == REWARD_ERROR:
        phi = -math.log1p(err / rew[5])
    else:
        phi = 0.0
    if not fly:
        if kind != REWARD_OUTSIDE:
            potential[e] = phi
        return
    success = err <= radius
    terminated = success and rew[7] > 0.0
    truncated = ep >= rew[8] and not terminated
    done[e] = terminated or truncated
    out[2, j] = 1.0 if success else 0.0
    out[3, j] = 1.0 if terminated else 0.0
    out[4, j] = 1.0 if truncated else 0.0
    if kind == REWARD_OUTSIDE:
        return
    shaping = 0.0
    if kind != REWARD_SPARSE:
        shaping = rew[1] * (rew[2] * (0.0 if terminated else phi) - potential[e])
    potential[e] = phi
    out[1, j] = shaping
    out[0, j] = shaping + rew[3] * out[2, j] - rew[4]


STATE_FIELDS = (
    "noise",
    "target",
    "positions",
    "headings",
    "epoch",
    "hist_pos",
    "hist_rss",
    "last_rss",
    "sse",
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
"""The order of the ``state`` tuple of :func:`epoch_batch` (the simulation's batch arrays)."""


@cached_njit(parallel=True, error_model="numpy")
def epoch_batch(
    idx: np.ndarray,
    fly: bool,
    new_headings: np.ndarray,
    step_m: float,
    queue: int,
    state: tuple[np.ndarray, ...],
    const: tuple[np.ndarray, ...],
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
    queue : int
        :data:`QUEUE_NONE`, :data:`QUEUE_RSS` or :data:`QUEUE_RECENT`.
    state : tuple of ndarray, in the order of :data:`STATE_FIELDS`
        ``noise`` (B, H + 1, I): the standard-normal shadowing of every epoch, drawn at reset;
        ``target`` (B, 2), ``positions`` (B, I, 2), ``headings`` (B, I), ``epoch`` (B,),
        ``hist_pos`` (B, N, 2), ``hist_rss`` (B, N), ``last_rss`` (B, I), ``sse``
        (B, ny, nx), ``estimate`` (B, 2), ``covariance`` and ``information`` (B, 2, 2),
        ``error`` (B,), ``search_epoch`` (B,); the reward's pruning queue ``kept_idx``,
        ``kept_pri`` (B, K), ``kept_n`` (B,); written: the reward's framework ``frame``
        (B, K + 1, 2) (kept vertices, then the estimate) and ``frame_n`` (B,); the potential
        ``potential`` (B,), the framework's ``sigma_k`` (B,) (with :data:`REWARD_RIGIDITY`)
        and ``done`` (B,) (after a step).
    const : tuple of ndarray
        ``grid_x`` (nx,), ``grid_y`` (ny,); ``chan`` (7,) = ``P0, c, s0, sigma, b, prior_std,
        success_radius``; ``est`` (2,) = ``refine (1 or 0), refine_iterations``; ``region``
        (4,), the estimator's (x_min, x_max, y_min, y_max); ``rew`` (9,), the reward's
        parameters (see :func:`_reward`).
    out : ndarray of shape (5, b)
        Written after a step: reward, shaping term, success, terminated, truncated.
    """
    for j in prange(idx.shape[0]):
        _epoch_one(idx[j], fly, new_headings[j], step_m, queue, state, const, j, out)


@cached_njit(error_model="numpy")
def epoch_serial(
    idx: np.ndarray,
    fly: bool,
    new_headings: np.ndarray,
    step_m: float,
    queue: int,
    state: tuple[np.ndarray, ...],
    const: tuple[np.ndarray, ...],
    out: np.ndarray,
) -> None:
    """:func:`epoch_batch` on the calling thread (small batches: no thread start-up)."""
    for j in range(idx.shape[0]):
        _epoch_one(idx[j], fly, new_headings[j], step_m, queue, state, const, j, out)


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
