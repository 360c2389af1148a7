"""Target motion models: the target's trajectory of an episode, drawn at reset.

A motion model is a function ``(rng, start, scenario) -> path``: ``path`` is an ``ndarray of
shape (H + 1, 2)`` [m], the target's position at every epoch ``0..H`` of the episode
(``path[0] == start``), drawn from the episode's own generator ``rng`` (after the target, the
shadowing and the channel: :mod:`rigid_env.core.stages`). The epoch kernel reads the target
from the path each epoch (:func:`rigid_env.core.kernels.stages.move_target`), so a new model
needs no kernel change, and every view (Gymnasium, PettingZoo, the batched env) that resets an
episode with the same generator gets the same trajectory. ``ScenarioConfig.target_motion``
names one of :data:`TARGET_MOTIONS`; ``"static"`` draws nothing (no path at all).

=================  ==============================================================
name               the target
=================  ==============================================================
``static``         stands still (the paper's)
``random_walk``    walks at ``target_speed_mps``, its heading turning by a normal
                   ``target_turn_std_deg`` per epoch (a correlated random walk),
                   reflected at the edges of ``target_region_m``
``waypoints``      walks at ``target_speed_mps`` from its start through
                   ``target_waypoints_m`` in turn and stops at the last
=================  ==============================================================

>>> [name for name in TARGET_MOTIONS][:3]
['static', 'random_walk', 'waypoints']
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np

from rigid_env._types import FloatArray

if TYPE_CHECKING:
    from rigid_env.core.config import ScenarioConfig

__all__ = [
    "TARGET_MOTIONS",
    "MotionModel",
    "random_walk_path",
    "register_target_motion",
    "static_path",
    "waypoints_path",
]

MotionModel = Callable[[np.random.Generator, FloatArray, "ScenarioConfig"], FloatArray]
"""``(rng, start (2,), scenario) -> path (horizon_epochs + 1, 2)``."""


def static_path(
    rng: np.random.Generator, start: FloatArray, scenario: ScenarioConfig
) -> FloatArray:
    """The target stays at ``start`` (draws nothing)."""
    return np.broadcast_to(np.asarray(start, dtype=np.float64), (scenario.horizon_epochs + 1, 2))


def _fold(x: FloatArray, lo: float, hi: float) -> FloatArray:
    """``x`` reflected into ``[lo, hi]`` at both edges (a path folded into the interval)."""
    w = hi - lo
    u = np.mod(x - lo, 2.0 * w)
    return np.asarray(lo + np.where(u > w, 2.0 * w - u, u))


def random_walk_path(
    rng: np.random.Generator, start: FloatArray, scenario: ScenarioConfig
) -> FloatArray:
    """A correlated random walk at ``target_speed_mps``, reflected in ``target_region_m``.

    Draws the initial heading (one uniform in [-pi, pi)), then ``H`` standard normals, the
    heading changes (times ``target_turn_std_deg``) of epochs ``1..H``. The free walk is
    folded into the region at its edges (a reflection off each edge).
    """
    H = scenario.horizon_epochs
    step = scenario.target_speed_mps * scenario.epoch_s
    h0 = rng.uniform(-np.pi, np.pi)
    turns = np.radians(scenario.target_turn_std_deg) * rng.standard_normal(H)
    heading = h0 + np.cumsum(turns)
    free = np.empty((H + 1, 2))
    free[0] = start
    free[1:, 0] = start[0] + np.cumsum(step * np.cos(heading))
    free[1:, 1] = start[1] + np.cumsum(step * np.sin(heading))
    x0, x1, y0, y1 = scenario.target_region_m
    return np.stack((_fold(free[:, 0], x0, x1), _fold(free[:, 1], y0, y1)), axis=1)


def waypoints_path(
    rng: np.random.Generator, start: FloatArray, scenario: ScenarioConfig
) -> FloatArray:
    """From ``start`` through ``target_waypoints_m`` at ``target_speed_mps``; then it stops.

    Deterministic (draws nothing).
    """
    H = scenario.horizon_epochs
    pts = np.vstack((np.asarray(start, dtype=np.float64)[None], scenario.target_waypoints_m))
    seg = np.hypot(*np.diff(pts, axis=0).T)
    arc = np.concatenate(([0.0], np.cumsum(seg)))
    s = np.minimum(np.arange(H + 1) * scenario.target_speed_mps * scenario.epoch_s, arc[-1])
    return np.stack((np.interp(s, arc, pts[:, 0]), np.interp(s, arc, pts[:, 1])), axis=1)


_MOTIONS: dict[str, MotionModel] = {
    "static": static_path,
    "random_walk": random_walk_path,
    "waypoints": waypoints_path,
}
TARGET_MOTIONS: Mapping[str, MotionModel] = MappingProxyType(_MOTIONS)
"""The motion models by name (read-only; :func:`register_target_motion` adds one)."""


def register_target_motion(name: str, model: MotionModel) -> None:
    """Add a motion model under ``name`` (``ScenarioConfig(target_motion=name)``).

    A name already taken is a ``ValueError`` (one registry, loud on a clash).
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    if name in _MOTIONS:
        raise ValueError(f"target motion {name!r} is already registered")
    if not callable(model):
        raise ValueError(f"model must be callable (rng, start, scenario) -> path, got {model!r}")
    _MOTIONS[name] = model
