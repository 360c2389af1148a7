"""The info convention shared by every env view: the same flat keys at ``reset`` and ``step``.

Every view (Gymnasium, PettingZoo, the batched vector env) returns an info with exactly the
keys of :data:`INFO_KEYS`, at ``reset`` and at every ``step``, each a numpy scalar or a
fixed-shape array (the batched env: one array per key with a leading sub-env axis). Libraries
that turn infos into tensors or specs (TorchRL, BenchMARL, skrl) need that: a key that appears
later, or a nested dict, cannot be given a spec, and TorchRL's info reader reads ``.dtype``,
which Python's own ``int``/``float``/``bool`` lack.

| Key                  | Type          | Meaning                                                |
|----------------------|---------------|--------------------------------------------------------|
| ``epoch``            | int64         | epochs elapsed in the episode, ``t`` (0 at reset)      |
| ``error_m``          | float64       | distance of the estimate from the target [m]           |
| ``success``          | bool_         | the estimate is within ``success_radius_m`` now        |
| ``is_success``       | bool_         | succeeded at some epoch so far (SB3 reads it)          |
| ``estimate``         | float64 (2,)  | the estimate ``x_hat`` [m]                             |
| ``num_measurements`` | int64         | RSS measurements so far, ``(t + 1) I``                 |
| ``sigma_k``          | float64       | ``sigma_k`` of the reward's rigidity framework [m]     |
| ``search_time_s``    | float64       | time of the first success [s]; +inf until reached      |
| ``reward_shaping``   | float64       | weighted shaping term of the step's reward (0 at reset)|
| ``reward_success``   | float64       | weighted success term (0 at reset)                     |
| ``reward_time``      | float64       | weighted time cost ``-w_time`` (0 at reset)            |
| ``reward_accuracy``  | float64       | accuracy term ``-w_accuracy log1p(e / scale)`` (0 at   |
|                      |               | reset; 0 with the default ``w_accuracy = 0``)          |

The reward terms sum to the step's reward. The task return of the training curves
(``curves.csv``'s ``task_return``) sums :data:`TASK_TERMS` only: the return without the shaping
and accuracy terms, which are training options (docs/method.md section 6).

Earlier releases kept the terms in a nested ``info["reward_terms"]`` dict, present only after a
step, and ``search_time_s`` was absent until reached; neither fits the fixed-keys rule, so the
nested dict is gone (:func:`reward_terms` rebuilds it from an info) and ``search_time_s`` is
always there.

Why +inf and not NaN for "not reached": Gymnasium's ``check_env`` compares the infos of two
runs with the same seed with ``==`` / ``np.allclose``, for which NaN differs from itself, so a
NaN in the info fails Gymnasium's own checker; +inf equals itself and reads as "no finite
search time (yet)". :func:`search_time` gives None for it.

>>> reward_terms({"reward_shaping": 0.5, "reward_success": 1.0, "reward_time": -0.01,
...               "reward_accuracy": -0.2})
{'shaping': 0.5, 'success': 1.0, 'time': -0.01, 'accuracy': -0.2}
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

__all__ = ["INFO_KEYS", "REWARD_TERMS", "TASK_TERMS", "reward_terms", "search_time"]

REWARD_TERMS: tuple[str, ...] = ("shaping", "success", "time", "accuracy")
"""The reward terms, each in the info as ``reward_<term>``."""

TASK_TERMS: tuple[str, ...] = ("success", "time")
"""The terms of the task return (``curves.csv``'s ``task_return``): the success and time terms,
the same scale whatever the reward's shaping kind and accuracy weight (both training options;
docs/method.md section 6)."""

INFO_KEYS: tuple[str, ...] = (
    "epoch",
    "error_m",
    "success",
    "is_success",
    "estimate",
    "num_measurements",
    "sigma_k",
    "search_time_s",
    *(f"reward_{t}" for t in REWARD_TERMS),
)
"""The keys of every info dict, in this order (see the module docstring)."""


def reward_terms(info: Mapping[str, Any]) -> dict[str, Any]:
    """The reward terms of ``info`` as ``{term: value}`` (the former ``info["reward_terms"]``)."""
    return {t: info[f"reward_{t}"] for t in REWARD_TERMS}


def search_time(info: Mapping[str, Any]) -> float | None:
    """``info["search_time_s"]`` as a float, or None while the search has not succeeded."""
    st = float(info["search_time_s"])
    return st if math.isfinite(st) else None
