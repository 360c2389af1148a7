"""UAV kinematics: constant speed, heading change limited to the turn limit (numpy only).

Headings are in radians, 0 = east, counter-clockwise. Each epoch a UAV picks one of ``l``
candidate headings evenly spaced over ``[h - turn_limit, h + turn_limit]`` (``l = 41`` and a
20 deg limit give the paper's 1 deg grid; the middle index keeps the heading), then flies
``speed * epoch`` metres along it.
"""

from __future__ import annotations

import functools

import numpy as np

from rigid_env._types import FloatArray

__all__ = ["advance", "candidate_positions", "turn_offsets", "wrap_angle"]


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
