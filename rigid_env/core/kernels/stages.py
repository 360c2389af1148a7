"""The task's stages: target motion, channel, estimator model, reward, termination.

A VMAS scenario states its ``reward``, ``observation`` and ``done`` as methods of one class; a
numba kernel cannot take Python objects, so here each stage is a small ``@njit`` function of
its own, reading its own named parameters from one structured record (:data:`PARAMS_DTYPE`,
one nested record per stage: ``params.channel.tx_power_dbm``, ``params.reward.fim_scale``, not
slots of a numeric array), and :func:`rigid_env.core.kernels.epoch.epoch_batch` composes them
in this order for every epoch:

1. :func:`move_target` (target motion): the target's position at this epoch, read from its
   trajectory, which :mod:`rigid_env.core.motion` draws at reset.
2. :func:`measure` (channel): the RSS of one UAV: the true channel of the episode (its own
   transmit power, path-loss coefficient and shadowing std, drawn at reset: the state array
   ``chan`` of :data:`TRUTH_DTYPE`) over the 3-D range.
3. :func:`update_estimate` (estimator model): add the epoch's measurements to the likelihood
   grid, refit, and the Cramer-Rao covariance, under the model the estimator assumes.
4. :func:`update_framework`, :func:`potential` and :func:`shaped_reward` (reward): the
   reward's rigidity framework (its pruning queue), the potential ``Phi`` and the step's reward
   (with its accuracy term).
5. :func:`terminate` (termination): success, terminated and truncated.

The record is built once per env by :func:`rigid_env.core.stages.stage_params` from the
configs; a stage with more than one model has a ``kind`` field (the ``*_`` constants below)
and branches on it. ``docs/contributing.md`` has the recipe for adding one.
"""

from __future__ import annotations

import math

import numpy as np

from rigid_env.core.kernels._cache import cached_njit
from rigid_env.core.kernels.estimator import (
    PROFILE_EXPONENT,
    PROFILE_POWER,
    crlb_one,
    estimate_one,
    exponent_one,
    grid_add_exponent_one,
    grid_add_one,
    grid_add_profiled_one,
)
from rigid_env.core.kernels.rigidity import queue_push, sigma_k_dense, sigma_k_one

__all__ = [
    "CHANNEL_DTYPE",
    "ESTIMATOR_DTYPE",
    "MOTION_DTYPE",
    "PARAMS_DTYPE",
    "PRIORITY_FISHER",
    "PRIORITY_NONE",
    "PRIORITY_RECENT",
    "PRIORITY_RSS",
    "REWARD_DTYPE",
    "REWARD_ERROR",
    "REWARD_FIM",
    "REWARD_RIGIDITY",
    "REWARD_SPARSE",
    "TERMINATION_DTYPE",
    "TRUTH_DTYPE",
    "measure",
    "move_target",
    "potential",
    "shaped_reward",
    "sparse_edges_of",
    "terminate",
    "update_estimate",
    "update_framework",
]

REWARD_SPARSE, REWARD_FIM, REWARD_RIGIDITY, REWARD_ERROR = 0, 1, 2, 3
"""``params.reward.kind``: which potential ``Phi`` (:func:`potential`)."""
PRIORITY_NONE, PRIORITY_RSS, PRIORITY_RECENT, PRIORITY_FISHER = 0, 1, 2, 3
"""``params.reward.priority``: no framework (a reward other than rigidity), or the priority of
the framework's pruning queue: measured RSS, most recent, Fisher weight at the estimate."""

MOTION_DTYPE = np.dtype([("moving", "?")])
"""Target motion: ``moving``: read the target from its trajectory each epoch (False: it stays
where reset put it; no trajectory is drawn)."""
CHANNEL_DTYPE = np.dtype([("s0", "f8"), ("dz2", "f8")])
"""The true channel's fixed parameters: the reference distance ``s0`` [m] and the squared
height difference UAV - target ``dz^2`` [m^2]. The transmit power, path-loss coefficient and
shadowing std are the episode's own (the state array ``chan``, :data:`TRUTH_DTYPE`)."""
TRUTH_DTYPE = np.dtype([("tx_power_dbm", "f8"), ("c", "f8"), ("sigma", "f8")])
"""One episode's true channel (state ``chan`` (B,)): ``P0`` [dBm], ``c = 5 beta / ln 10``, the
shadowing std [dB]; the nominal values unless the scenario draws them at reset."""
ESTIMATOR_DTYPE = np.dtype(
    [
        ("p0", "f8"),
        ("c", "f8"),
        ("s0", "f8"),
        ("b", "f8"),
        ("prior_std", "f8"),
        ("refine", "?"),
        ("refine_iterations", "i8"),
        ("profiled", "i8"),
        ("dz2", "f8"),
    ]
)
"""The model the estimator assumes (the nominal channel): ``P0``, ``c = 5 beta / ln 10``,
``s0``, the Fisher coefficient ``b``, the prior's std [m]; Levenberg-Marquardt on/off and its
most iterations; ``profiled``: which channel parameter is estimated with the position
(profiled out per grid cell): none, the transmit power or the path-loss exponent
(:data:`~rigid_env.core.kernels.estimator.PROFILE_NONE`, ``PROFILE_POWER``,
``PROFILE_EXPONENT``); ``dz2``: the squared height of the UAVs above the target it
assumes [m^2]."""
REWARD_DTYPE = np.dtype(
    [
        ("kind", "i8"),
        ("priority", "i8"),
        ("sparse_edges", "?"),
        ("unit_rows", "?"),
        ("w_shaping", "f8"),
        ("gamma", "f8"),
        ("w_success", "f8"),
        ("w_time", "f8"),
        ("rigidity_scale", "f8"),
        ("fim_scale", "f8"),
        ("error_scale", "f8"),
        ("w_accuracy", "f8"),
        ("accuracy_scale_m", "f8"),
    ]
)
"""The reward (:class:`rigid_env.core.config.RewardConfig`'s fields of the same names)."""
TERMINATION_DTYPE = np.dtype(
    [("success_radius_m", "f8"), ("on_success", "?"), ("horizon_epochs", "i8")]
)
"""When an episode ends: a success is ``error <= success_radius_m``; terminated on success
when ``on_success``; truncated after ``horizon_epochs`` steps."""
PARAMS_DTYPE = np.dtype(
    [
        ("motion", MOTION_DTYPE),
        ("channel", CHANNEL_DTYPE),
        ("estimator", ESTIMATOR_DTYPE),
        ("reward", REWARD_DTYPE),
        ("termination", TERMINATION_DTYPE),
    ]
)
"""Every stage's parameters, one nested record per stage (one array of shape (1,) is passed)."""


@cached_njit(error_model="numpy")
def move_target(m, e: int, ep: int, path: np.ndarray, target: np.ndarray) -> None:
    """Target motion: episode ``e``'s target at epoch ``ep`` from its trajectory ``path``.

    ``path`` (B, H + 1, 2) holds the positions drawn at reset (:mod:`rigid_env.core.motion`).
    """
    if m.moving:
        target[e, 0] = path[e, ep, 0]
        target[e, 1] = path[e, ep, 1]


@cached_njit(error_model="numpy")
def measure(
    ch,
    e: int,
    i: int,
    ep: int,
    positions: np.ndarray,
    target: np.ndarray,
    chan: np.ndarray,
    noise: np.ndarray,
) -> float:
    """Channel: the RSS [dBm] UAV ``i`` of episode ``e`` measures at epoch ``ep``.

    ``P0_e - c_e ln(max(s^2, s0^2) / s0^2) + sigma_e n`` with the 3-D range
    ``s^2 = dx^2 + dy^2 + dz^2``, the episode's true ``P0_e``, ``c_e`` and ``sigma_e``
    (``chan[e]``), and its pre-drawn standard normal ``n = noise[e, ep, i]``.
    """
    ddx = positions[e, i, 0] - target[e, 0]
    ddy = positions[e, i, 1] - target[e, 1]
    s2 = ddx * ddx + ddy * ddy + ch.dz2
    s02 = ch.s0 * ch.s0
    if s2 < s02:
        s2 = s02
    t = chan[e]
    return t.tx_power_dbm - t.c * math.log(s2 / s02) + t.sigma * noise[e, ep, i]


@cached_njit(error_model="numpy")
def update_estimate(
    es,
    e: int,
    ep: int,
    n: int,
    grid_x: np.ndarray,
    grid_y: np.ndarray,
    region: np.ndarray,
    positions: np.ndarray,
    last_rss: np.ndarray,
    hist_pos: np.ndarray,
    hist_rss: np.ndarray,
    sse: np.ndarray,
    moments: np.ndarray,
    estimate: np.ndarray,
    covariance: np.ndarray,
    information: np.ndarray,
) -> None:
    """Estimator model: add epoch ``ep``'s measurements, refit, and the CRLB (episode ``e``).

    The grid (``grid_x``, ``grid_y``, ``sse``) gets the ``I`` new terms, the estimate is the
    best cell refined by Levenberg-Marquardt over the ``n`` measurements (from the previous
    estimate after epoch 0), kept in ``region``; ``covariance`` and ``information`` are the
    Cramer-Rao bound's at the estimate. With ``es.profiled`` the power unknown
    (``PROFILE_POWER``) the grid holds each cell's cost at its ML power, from the residual sums
    ``moments`` (B, 2, ny, nx), and the fit and the bound are the three-parameter ones; with
    the path-loss exponent unknown (``PROFILE_EXPONENT``) likewise at each cell's ML exponent,
    from the sums ``moments`` (B, 3, ny, nx), and the bound at the fitted exponent.
    """
    if es.profiled == PROFILE_POWER:
        grid_add_profiled_one(sse[e], moments[e], n, grid_x, grid_y, positions[e], last_rss[e],
                              es.p0, es.c, es.s0, es.dz2)  # fmt: skip
    elif es.profiled == PROFILE_EXPONENT:
        grid_add_exponent_one(sse[e], moments[e], grid_x, grid_y, positions[e], last_rss[e],
                              es.p0, es.c, es.s0, es.dz2)  # fmt: skip
    else:
        grid_add_one(sse[e], grid_x, grid_y, positions[e], last_rss[e], es.p0, es.c, es.s0,
                     es.dz2)  # fmt: skip
    estimate_one(
        sse[e],
        grid_x,
        grid_y,
        hist_pos[e],
        hist_rss[e],
        n,
        estimate[e],
        ep > 0,
        es.refine,
        es.refine_iterations,
        region,
        es.p0,
        es.c,
        es.s0,
        es.dz2,
        es.profiled,
        estimate[e],
    )
    b = es.b
    if es.profiled == PROFILE_EXPONENT:  # the bound at the fitted exponent: b scales as beta^2
        q = exponent_one(estimate[e, 0], estimate[e, 1], hist_pos[e], hist_rss[e], n, es.p0,
                         es.c, es.s0, es.dz2) / es.c  # fmt: skip
        b = es.b * (q * q)
    crlb_one(estimate[e], hist_pos[e], n, b, es.s0, es.dz2, es.profiled, es.prior_std,
             covariance[e], information[e])  # fmt: skip


@cached_njit(error_model="numpy")
def update_framework(
    rw,
    e: int,
    ni: int,
    base: int,
    hist_pos: np.ndarray,
    hist_rss: np.ndarray,
    estimate: np.ndarray,
    kept_idx: np.ndarray,
    kept_pri: np.ndarray,
    kept_n: np.ndarray,
    frame: np.ndarray,
    frame_n: np.ndarray,
) -> None:
    """Reward: the rigidity framework of episode ``e`` after epoch ``base / ni``.

    With the RSS or most-recent priority the epoch's ``ni`` measurements are pushed into the
    pruning queue (``kept_idx``, ``kept_pri``, ``kept_n``: the K highest-priority history
    slots, a heap's content); with the Fisher priority the K slots of largest ``1 / max(s^2,
    1)`` at the current estimate are chosen afresh, largest first, ties to the more recent
    slot. ``frame`` gets the kept UAV vertices, then the target vertex at the estimate;
    ``frame_n`` their number. Nothing with :data:`PRIORITY_NONE`.
    """
    if rw.priority == PRIORITY_NONE:
        return
    n = base + ni
    if rw.priority == PRIORITY_FISHER:
        K = kept_idx.shape[1]
        # the Fisher weight b / max(s^2, 1) with b = 1 (a common factor does not change the order)
        rev = np.empty(n)
        for k in range(n):
            dx = estimate[e, 0] - hist_pos[e, k, 0]
            dy = estimate[e, 1] - hist_pos[e, k, 1]
            s2 = dx * dx + dy * dy
            rev[n - 1 - k] = -(1.0 / (s2 if s2 > 1.0 else 1.0))
        order = np.argsort(rev, kind="mergesort")  # stable: ties keep the later slot first
        count = min(K, n)
        for j in range(count):
            kept_idx[e, j] = n - 1 - order[j]
    else:
        count = kept_n[e]
        for i in range(ni):
            pri = hist_rss[e, base + i] if rw.priority == PRIORITY_RSS else float(base + i)
            count = queue_push(kept_idx[e], kept_pri[e], count, base + i, pri)
    kept_n[e] = count
    for j in range(count):
        s = kept_idx[e, j]
        frame[e, j, 0] = hist_pos[e, s, 0]
        frame[e, j, 1] = hist_pos[e, s, 1]
    frame[e, count, 0] = estimate[e, 0]
    frame[e, count, 1] = estimate[e, 1]
    frame_n[e] = count + 1


@cached_njit(error_model="numpy")
def sparse_edges_of(slots: np.ndarray, ni: int) -> np.ndarray:
    """The sparse edge set of the framework on history ``slots`` plus a last target vertex.

    Vertex ``j < len(slots)`` is UAV ``slots[j] % ni``'s measurement of epoch
    ``slots[j] // ni``; vertex ``len(slots)`` is the target. Edges, as
    :func:`rigid_env.core.rigidity.sparse_edges` (the same rows in the same, sorted, order):
    the target to every UAV vertex, consecutive vertices of each UAV (by epoch), every pair of
    vertices of different UAVs in the same epoch.
    """
    cnt = slots.shape[0]
    v = cnt + 1
    adj = np.zeros((v, v), dtype=np.bool_)
    for j in range(cnt):
        adj[j, cnt] = True
    key = np.empty(cnt, dtype=np.int64)
    big = 0
    for j in range(cnt):
        big = max(big, slots[j] // ni + 1)
    for j in range(cnt):
        key[j] = (slots[j] % ni) * big + slots[j] // ni
    order = np.argsort(key)
    for q in range(cnt - 1):
        a, b = order[q], order[q + 1]
        if slots[a] % ni == slots[b] % ni:
            adj[min(a, b), max(a, b)] = True
    for a in range(cnt):
        for b in range(a + 1, cnt):
            if slots[a] // ni == slots[b] // ni and slots[a] % ni != slots[b] % ni:
                adj[a, b] = True
    m = 0
    for a in range(v):
        for b in range(a + 1, v):
            if adj[a, b]:
                m += 1
    edges = np.empty((m, 2), dtype=np.int64)
    m = 0
    for a in range(v):
        for b in range(a + 1, v):
            if adj[a, b]:
                edges[m, 0] = a
                edges[m, 1] = b
                m += 1
    return edges


@cached_njit(error_model="numpy")
def potential(
    rw,
    e: int,
    ni: int,
    err: float,
    information: np.ndarray,
    kept_idx: np.ndarray,
    frame: np.ndarray,
    frame_n: np.ndarray,
    sigma_k: np.ndarray,
) -> float:
    """Reward: the potential ``Phi`` of episode ``e``'s state.

    :data:`REWARD_FIM`: ``log det J / fim_scale``; :data:`REWARD_RIGIDITY`: ``sigma_k`` of the
    framework (complete or sparse edges; written to ``sigma_k[e]``) ``/ rigidity_scale``;
    :data:`REWARD_ERROR`: ``-log(1 + err / error_scale)`` (``err`` against the true target:
    privileged); :data:`REWARD_SPARSE`: 0.
    """
    kind = rw.kind
    if kind == REWARD_FIM:
        J = information[e]
        det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
        return math.log(det if det > 1e-300 else 1e-300) / rw.fim_scale
    if kind == REWARD_RIGIDITY:
        fn = frame_n[e]
        if rw.sparse_edges:
            edges = sparse_edges_of(kept_idx[e, : fn - 1], ni)
            sk = sigma_k_dense(frame[e, :fn], edges, False, rw.unit_rows)
        else:
            sk = sigma_k_one(frame[e, :fn], rw.unit_rows)
        sigma_k[e] = sk
        return sk / rw.rigidity_scale
    if kind == REWARD_ERROR:
        return -math.log1p(err / rw.error_scale)
    return 0.0


@cached_njit(error_model="numpy")
def shaped_reward(
    rw, phi: float, phi_prev: float, success: bool, terminated: bool, err: float
) -> tuple[float, float, float]:
    """Reward: ``(reward, shaping, accuracy)`` of a step from ``Phi`` before and after.

    ``shaping = w_shaping (gamma Phi' - Phi)`` with ``Phi' = 0`` at a terminal state (the
    shaping stays potential-based, method.md section 6; none with :data:`REWARD_SPARSE`);
    ``accuracy = -w_accuracy log(1 + err / accuracy_scale_m)`` (``err`` against the true target:
    privileged; every kind; not computed, 0, when ``w_accuracy`` is 0, so that the reward is
    then bit for bit the one without the term); ``reward = shaping + w_success [success] -
    w_time + accuracy``.
    """
    shaping = 0.0
    if rw.kind != REWARD_SPARSE:
        shaping = rw.w_shaping * (rw.gamma * (0.0 if terminated else phi) - phi_prev)
    reward = shaping + rw.w_success * (1.0 if success else 0.0) - rw.w_time
    accuracy = 0.0
    if rw.w_accuracy > 0.0:
        accuracy = -rw.w_accuracy * math.log1p(err / rw.accuracy_scale_m)
        reward += accuracy
    return reward, shaping, accuracy


@cached_njit(error_model="numpy")
def terminate(tm, err: float, ep: int) -> tuple[bool, bool, bool]:
    """Termination: ``(success, terminated, truncated)`` after epoch ``ep`` with error ``err``.

    A success is ``err <= success_radius_m``; terminated on a success when ``on_success``;
    truncated at ``ep >= horizon_epochs`` unless terminated.
    """
    success = err <= tm.success_radius_m
    terminated = success and tm.on_success
    truncated = ep >= tm.horizon_epochs and not terminated
    return success, terminated, truncated
