"""UAV kinematics: constant speed, heading change limited to the turn limit (numpy only).

Headings are in radians, 0 = east, counter-clockwise. Each epoch a UAV picks one of ``l``
candidate headings evenly spaced over ``[h - turn_limit, h + turn_limit]`` (``l = 41`` and a
20 deg limit give the paper's 1 deg grid; the middle index keeps the heading), then flies
``speed * epoch`` metres along it.
"""

from __future__ import annotations

import functools
import math
import numbers

import numpy as np

from rigid_env._types import FloatArray

__all__ = [
    "advance",
    "aim_points",
    "candidate_positions",
    "checked_spread_m",
    "headings_toward",
    "turn_offsets",
    "wrap_angle",
]


def turn_offsets(turn_limit_deg: float, num_headings: int) -> FloatArray:
    """Heading changes of the candidates [rad], ``ndarray of shape (num_headings,)``, read-only.

    Cached: the planners ask for them at every decision.

    >>> np.degrees(turn_offsets(20.0, 41))[[0, 20, 40]].round(6).tolist()
    [-20.0, 0.0, 20.0]
    """
    return _turn_offsets(float(turn_limit_deg), int(num_headings))


@functools.lru_cache(maxsize=64)
def _turn_offsets(turn_limit_deg: float, num_headings: int) -> FloatArray:
    if num_headings == 1:
        out = np.zeros(1)
    else:
        out = np.radians(np.linspace(-turn_limit_deg, turn_limit_deg, num_headings))
    out.setflags(write=False)
    return out


def wrap_angle(a: FloatArray | float) -> FloatArray:
    """Wrap angles to ``[-pi, pi)``."""
    return np.asarray((np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)


def advance(positions: FloatArray, headings: FloatArray, step_m: float) -> FloatArray:
    """Fly every UAV ``step_m`` metres along its heading.

    Parameters
    ----------
    positions : ndarray of shape (..., 2)
    headings : ndarray of shape (...,)
        New headings [rad].
    step_m : float
    """
    return positions + step_m * np.stack((np.cos(headings), np.sin(headings)), axis=-1)


def candidate_positions(
    position: FloatArray, heading: FloatArray | float, offsets: FloatArray, step_m: float
) -> FloatArray:
    """Positions reached by each candidate heading, ``ndarray of shape (..., l, 2)``.

    ``position`` has shape ``(..., 2)`` and ``heading`` shape ``(...)``; ``offsets`` are the
    turn offsets of :func:`turn_offsets`.
    """
    h = np.asarray(heading, dtype=np.float64)[..., None] + offsets
    return advance(np.asarray(position, dtype=np.float64)[..., None, :], h, step_m)


TEAM_SPREAD_M = 100.0
"""The default distance of a team's aim points from the point it flies to [m] (teams of 3+)."""


def checked_spread_m(spread_m: float | None) -> float | None:
    """``spread_m`` of :func:`aim_points` as a float (None kept), or ``ValueError`` naming it."""
    if spread_m is None:
        return None
    if (
        isinstance(spread_m, bool)
        or not isinstance(spread_m, numbers.Real)
        or not 0 <= spread_m < math.inf
    ):
        raise ValueError(f"spread_m must be None or a finite number >= 0, got {spread_m!r}")
    return float(spread_m)


def aim_points(point: FloatArray, num_uavs: int, spread_m: float | None = None) -> FloatArray:
    """Where each UAV of a team aims when the team flies to ``point``, ``(num_uavs, 2)`` [m].

    A team of one or two aims at the point itself; a larger one splits up and approaches from
    evenly spread directions, UAV ``i`` at ``spread_m`` (:data:`TEAM_SPREAD_M` when None) from
    the point at the angle ``45 deg + 360 deg i / I``, so that their bearings to it cross at
    wide angles (the oracle's rule, :mod:`rigid_env.evaluation.oracle`; the homing planner's).

    >>> aim_points(np.array([10.0, 0.0]), 2).tolist()
    [[10.0, 0.0], [10.0, 0.0]]
    >>> aim_points(np.array([0.0, 0.0]), 4, spread_m=1.0).round(3).tolist()
    [[0.707, 0.707], [-0.707, 0.707], [-0.707, -0.707], [0.707, -0.707]]
    """
    spread = (0.0 if num_uavs <= 2 else TEAM_SPREAD_M) if spread_m is None else float(spread_m)
    angle = np.radians(45.0) + 2.0 * np.pi * np.arange(num_uavs) / num_uavs
    ring = np.stack((np.cos(angle), np.sin(angle)), axis=1)
    return np.asarray(np.asarray(point, dtype=np.float64)[None, :] + spread * ring)


def headings_toward(
    positions: FloatArray, headings: FloatArray, aims: FloatArray, offsets: FloatArray
) -> np.ndarray:
    """The candidate of each UAV whose new heading is closest to the bearing of its aim point.

    ``positions`` and ``aims`` ``(I, 2)`` [m], ``headings`` ``(I,)`` [rad], ``offsets`` ``(l,)``
    the candidates' turn offsets (:func:`turn_offsets`); returns ``(I,)`` int64 indices, ties
    to the lower index. A UAV whose aim is behind it turns at the turn limit (it circles near
    its aim point).

    >>> off = turn_offsets(20.0, 41)
    >>> headings_toward(np.zeros((1, 2)), np.zeros(1), np.array([[0.0, 100.0]]), off).tolist()
    [40]
    """
    d = np.asarray(aims, dtype=np.float64) - np.asarray(positions, dtype=np.float64)
    bearing = np.arctan2(d[:, 1], d[:, 0])
    turn = wrap_angle(bearing - np.asarray(headings, dtype=np.float64))  # (I,) the turn wanted
    return np.asarray(np.argmin(np.abs(offsets[None, :] - turn[:, None]), axis=1), dtype=np.int64)
