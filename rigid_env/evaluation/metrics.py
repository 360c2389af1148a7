"""Localization metrics over Monte Carlo episodes (method.md section 5): numpy and scipy.stats.

Every function takes an error trace array ``errors`` of shape ``(E, T)``: the distance
``e_t = ||x_hat_t - r||`` [m] of episode ``e`` at epoch ``t = 0 .. T-1`` (epoch ``t`` is at time
``t * epoch_s``). An epoch is a success when ``e_t <= radius`` (50 m, FCC E911).

Censoring. An episode that never reaches the radius has search time ``+inf`` (right-censored at
the horizon). Quantiles of search times are empirical (``inverted_cdf``): the ``q`` quantile is
the smallest time by which at least a fraction ``q`` of the episodes had their first success,
and ``+inf`` when fewer than that ever succeed. This is exact under censoring, because every
episode is observed up to the same horizon.

>>> import numpy as np
>>> errors = np.array([[90.0, 40.0, 30.0], [90.0, 80.0, 20.0]])
>>> success_rate(errors, 50.0).tolist()
[0.0, 0.5, 1.0]
>>> search_times(errors, 50.0, epoch_s=1.0).tolist()
[1.0, 2.0]
>>> first_time_at_least(success_rate(errors, 50.0), 0.8, epoch_s=1.0)
2.0
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy import stats

from rigid_env._types import BoolArray, FloatArray

__all__ = [
    "bootstrap_ci",
    "censored_quantile",
    "first_time_at_least",
    "rmse",
    "search_times",
    "success_matrix",
    "success_rate",
    "summarize",
    "wilson_interval",
]


def success_matrix(errors: npt.ArrayLike, radius: float) -> BoolArray:
    """``e_t <= radius`` for every episode and epoch, ``ndarray of shape (E, T)`` of bool."""
    e = np.asarray(errors, dtype=np.float64)
    if e.ndim != 2:
        raise ValueError(f"errors must have shape (E, T), got shape {e.shape}")
    return np.asarray(e <= radius)


def success_rate(errors: npt.ArrayLike, radius: float) -> FloatArray:
    """Fraction of episodes whose estimate is within ``radius`` at each epoch, shape ``(T,)``."""
    return np.asarray(success_matrix(errors, radius).mean(axis=0), dtype=np.float64)


def rmse(errors: npt.ArrayLike, axis: int = 0) -> FloatArray:
    """Root mean squared error over episodes: ``sqrt(mean_e e_t^2)`` [m], shape ``(T,)``."""
    e = np.asarray(errors, dtype=np.float64)
    return np.asarray(np.sqrt(np.mean(e * e, axis=axis)))


def search_times(errors: npt.ArrayLike, radius: float, *, epoch_s: float) -> FloatArray:
    """Episode search time: first epoch with ``e_t <= radius``, times ``epoch_s`` [s].

    Returns ``ndarray of shape (E,)``; ``+inf`` for an episode that never succeeds.
    """
    ok = success_matrix(errors, radius)
    first = np.argmax(ok, axis=1).astype(np.float64)
    return np.where(ok.any(axis=1), first * float(epoch_s), np.inf)


def first_time_at_least(rate: npt.ArrayLike, level: float, *, epoch_s: float) -> float:
    """First time [s] at which ``rate`` (one value per epoch) reaches ``level``; inf if never.

    With ``level=0.8`` and the success rate this is the method search time ``T80``.
    """
    r = np.asarray(rate, dtype=np.float64)
    # a small tolerance so that 4/5 counts as reaching 0.8 despite rounding
    hit = np.flatnonzero(r >= level - 1e-12)
    return float(hit[0]) * float(epoch_s) if hit.size else math.inf


def censored_quantile(values: npt.ArrayLike, q: float) -> float:
    """Empirical ``q`` quantile (``inverted_cdf``) of values that may be ``+inf`` (censored).

    The smallest ``v`` with ``#{x <= v} >= q n``; ``+inf`` when that needs a censored value.
    ``nan`` for an empty input.
    """
    x = np.sort(np.asarray(values, dtype=np.float64).ravel())
    if x.size == 0:
        return math.nan
    if not 0.0 < q <= 1.0:
        raise ValueError(f"q must lie in (0, 1], got {q!r}")
    k = max(math.ceil(q * x.size - 1e-9), 1)  # 1-based rank; tolerance for q * n integral
    return float(x[k - 1])


def wilson_interval(successes: int, n: int, *, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default), by scipy.stats.

    ``scipy.stats.binomtest(successes, n).proportion_ci(method="wilson")``; it agrees with the
    closed form this module used before to 1e-15 (``tests/test_metrics.py`` keeps that form as
    its oracle). ``(nan, nan)`` for ``n == 0``.

    References
    ----------
    E. B. Wilson, "Probable inference, the law of succession, and statistical inference",
    J. Amer. Statist. Assoc. 22 (1927) 209-212.
    """
    if n <= 0:
        return (math.nan, math.nan)
    if not 0 <= successes <= n:
        raise ValueError(f"successes must lie in [0, n={n}], got {successes!r}")
    ci = stats.binomtest(int(successes), int(n)).proportion_ci(
        confidence_level=level, method="wilson"
    )
    return (float(ci.low), float(ci.high))


def bootstrap_ci(
    data: npt.ArrayLike,
    statistic: Callable[[np.ndarray], float],
    rng: np.random.Generator,
    *,
    samples: int = 2000,
    level: float = 0.95,
) -> tuple[float, float]:
    """Percentile bootstrap interval of ``statistic`` over the rows (episodes) of ``data``.

    ``data`` is resampled along its first axis with replacement ``samples`` times. The
    statistic may return ``+inf`` (a censored quantile); the bounds are then empirical
    quantiles, which can be ``+inf`` too. ``(nan, nan)`` for empty data.

    Why not ``scipy.stats.bootstrap(method="percentile")``: it draws the same resamples from
    the same generator, but takes the bounds with ``np.percentile``'s linear interpolation
    between bootstrap statistics, where this function takes the empirical (``inverted_cdf``)
    quantile that the censored statistics need (the committed results' intervals), so its
    bounds differ by a fraction of a bootstrap step; and with ``+inf`` statistics (censored
    quantiles) it computes a standard error of infinities (``RuntimeWarning: invalid value``,
    an error under this project's test settings).
    """
    d = np.asarray(data)
    n = d.shape[0] if d.ndim else 0
    if n == 0:
        return (math.nan, math.nan)
    idx = rng.integers(0, n, size=(samples, n))
    stats = np.array([statistic(d[i]) for i in idx], dtype=np.float64)
    alpha = 0.5 * (1.0 - level)
    return (censored_quantile(stats, alpha), censored_quantile(stats, 1.0 - alpha))


def _finite_or_none(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def summarize(
    errors: npt.ArrayLike,
    *,
    radius: float,
    epoch_s: float,
    report_times_s: tuple[float, ...] = (30.0, 60.0, 120.0),
    decision_times_s: npt.ArrayLike | None = None,
    rng: np.random.Generator,
    bootstrap_samples: int = 2000,
    level: float = 0.8,
) -> dict[str, Any]:
    """The summary of one policy's episodes (a JSON-ready dict; ``None`` is +inf / undefined).

    Parameters
    ----------
    errors : array_like of shape (E, T)
        Error trace of every episode [m].
    radius : float
        Success radius [m].
    epoch_s : float
        Time between epochs [s].
    report_times_s : tuple of float
        Times [s] at which the success rate is reported (rounded down to an epoch); the
        horizon is always reported as ``success_rate_horizon``.
    decision_times_s : array_like of shape (E,), optional
        Mean decision wall time of each episode [s], for ``mean_decision_time_s``.
    rng : numpy.random.Generator
        Drives the bootstrap.
    bootstrap_samples : int
        Bootstrap resamples for the medians, quantiles, T80 and RMSE intervals.
    level : float
        Success-rate level of the method search time (0.8: ``T80``).

    Returns
    -------
    dict
        ``episodes``; ``t80_s`` and ``t80_ci_s``; ``search_time_median_s``,
        ``search_time_p90_s`` with ``_ci_s``; ``success_ever`` (fraction of episodes with any
        success); ``success_rate_at`` (``{"30": {"rate", "ci"}, ...}``), ``success_rate_horizon``;
        ``final_rmse_m`` with ``final_rmse_ci_m``; ``mean_decision_time_s`` with ``_ci_s``.
        Rates carry 95 % Wilson intervals, the rest 95 % percentile-bootstrap intervals over
        episodes.
    """
    e = np.asarray(errors, dtype=np.float64)
    ok = success_matrix(e, radius)
    E, T = ok.shape
    st = search_times(e, radius, epoch_s=epoch_s)

    def t_level(rows: np.ndarray) -> float:
        return first_time_at_least(rows.mean(axis=0), level, epoch_s=epoch_s)

    def ci(v: tuple[float, float]) -> list[float | None]:
        return [_finite_or_none(v[0]), _finite_or_none(v[1])]

    def rate_at(t_index: int) -> dict[str, object]:
        k = int(ok[:, t_index].sum())
        return {"time_s": t_index * epoch_s, "rate": k / E, "ci": list(wilson_interval(k, E))}

    at: dict[str, object] = {}
    for t in report_times_s:
        j = math.floor(t / epoch_s + 1e-9)
        at[f"{t:g}"] = rate_at(j) if j < T else None
    ever = int(ok.any(axis=1).sum())
    fin = e[:, -1]
    out: dict[str, Any] = {
        "episodes": E,
        "t80_s": _finite_or_none(t_level(ok)),
        "t80_ci_s": ci(bootstrap_ci(ok, t_level, rng, samples=bootstrap_samples)),
        "search_time_median_s": _finite_or_none(censored_quantile(st, 0.5)),
        "search_time_median_ci_s": ci(
            bootstrap_ci(st, lambda x: censored_quantile(x, 0.5), rng, samples=bootstrap_samples)
        ),
        "search_time_p90_s": _finite_or_none(censored_quantile(st, 0.9)),
        "search_time_p90_ci_s": ci(
            bootstrap_ci(st, lambda x: censored_quantile(x, 0.9), rng, samples=bootstrap_samples)
        ),
        "success_ever": ever / E,
        "success_ever_ci": list(wilson_interval(ever, E)),
        "success_rate_at": at,
        "success_rate_horizon": rate_at(T - 1),
        "final_rmse_m": float(rmse(fin)),
        "final_rmse_ci_m": ci(
            bootstrap_ci(fin, lambda x: float(rmse(x)), rng, samples=bootstrap_samples)
        ),
    }
    if decision_times_s is not None:
        d = np.asarray(decision_times_s, dtype=np.float64)
        out["mean_decision_time_s"] = float(d.mean()) if d.size else None
        out["mean_decision_time_ci_s"] = ci(
            bootstrap_ci(d, lambda x: float(x.mean()), rng, samples=bootstrap_samples)
        )
    return out
