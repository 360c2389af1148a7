"""The paper's evaluation figures as PNG files (matplotlib, Agg backend, imported lazily).

Each function takes plain arrays per policy label, so the figures can be redrawn from
``records.csv.gz`` without running anything:

* :func:`plot_success_rate`: success rate over time with the 80 % line (paper Fig. 3a);
* :func:`plot_rmse`: RMSE of the estimate over time (paper Fig. 3b);
* :func:`plot_decision_time`: mean decision wall time against the number of measurements,
  log scale (paper Fig. 2, "mean code execution time");
* :func:`plot_search_times`: distribution of the episode search times (empirical CDF; the
  episodes that never succeed keep the curve below 1).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = [
    "draw_all",
    "plot_decision_time",
    "plot_rmse",
    "plot_search_times",
    "plot_success_rate",
]


_INSIDE_LEGEND_MAX = 8
"""Up to this many curves the legend sits inside the axes; beyond it, outside on the right
(a suite's leaderboard has 20 policies, whose legend would cover the curves)."""
_WIDE = 10.0
"""Width [in] of a figure whose legend sits outside (it marks the figure for :func:`_legend`)."""


def _figure(title: str, series: int = 1) -> tuple[Any, Any]:
    """A figure for ``series`` curves: wider, with a 20-colour cycle, when there are many.

    Beyond ten curves matplotlib's default cycle repeats its colours; ``tab20`` with a dashed
    second pass keeps every curve distinct up to 40.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from cycler import cycler

    outside = series > _INSIDE_LEGEND_MAX
    fig, ax = plt.subplots(
        figsize=(_WIDE if outside else 7.0, 4.5 + (0.12 * max(series - 24, 0) if outside else 0)),
        dpi=120,
        layout="constrained",
    )
    if series > 10:
        tab20 = plt.get_cmap("tab20")
        colours = [tab20(i) for i in range(20)]
        ax.set_prop_cycle(cycler(linestyle=["-", "--"]) * cycler(color=colours))
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    return fig, ax


def _legend(fig: Any, ax: Any, loc: str, title: str, fontsize: str | None = None) -> None:
    """The legend inside the axes at ``loc``, or outside on the right when :func:`_figure` made
    the figure wide for many curves (one decision, from the number of curves)."""
    if fig.get_figwidth() == _WIDE:
        fig.legend(loc="outside right upper", title=title, fontsize="small")
    else:
        ax.legend(loc=loc, title=title, fontsize=fontsize)


def _save(fig: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_success_rate(
    path: str | Path,
    time_s: npt.ArrayLike,
    rates: Mapping[str, npt.ArrayLike],
    *,
    bands: Mapping[str, tuple[npt.ArrayLike, npt.ArrayLike]] | None = None,
    level: float = 0.8,
    radius_m: float = 50.0,
    episodes: int | None = None,
) -> Path:
    """Success rate (fraction of episodes with error <= ``radius_m``) against time."""
    n = f", {episodes} episodes per policy" if episodes else ""
    fig, ax = _figure(f"Success rate over time (error <= {radius_m:g} m{n})", len(rates))
    t = np.asarray(time_s)
    for label, r in rates.items():
        (line,) = ax.plot(t, 100 * np.asarray(r), label=label)
        if bands and label in bands:
            lo, hi = bands[label]
            ax.fill_between(
                t, 100 * np.asarray(lo), 100 * np.asarray(hi), color=line.get_color(), alpha=0.15
            )
    ax.axhline(100 * level, color="k", ls="--", lw=1, label=f"{100 * level:g} % (FCC E911)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("success rate [%]")
    ax.set_ylim(-2, 102)
    _legend(fig, ax, "lower right", "policy (band: 95 % Wilson)" if bands else "policy")
    return _save(fig, Path(path))


def plot_rmse(
    path: str | Path,
    time_s: npt.ArrayLike,
    rmse_m: Mapping[str, npt.ArrayLike],
    *,
    radius_m: float = 50.0,
    episodes: int | None = None,
) -> Path:
    """Root mean squared error of the target estimate against time (log scale)."""
    n = f" ({episodes} episodes per policy)" if episodes else ""
    fig, ax = _figure(f"Localization RMSE over time{n}", len(rmse_m))
    for label, r in rmse_m.items():
        ax.plot(np.asarray(time_s), np.asarray(r), label=label)
    ax.axhline(radius_m, color="k", ls="--", lw=1, label=f"{radius_m:g} m")
    ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("RMSE of the estimate [m]")
    _legend(fig, ax, "upper right", "policy")
    return _save(fig, Path(path))


def plot_decision_time(
    path: str | Path,
    measurements: Mapping[str, npt.ArrayLike],
    mean_s: Mapping[str, npt.ArrayLike],
    *,
    episodes: int | None = None,
) -> Path:
    """Mean wall time of one planning decision against the number of measurements so far."""
    n = f", mean of {episodes} episodes" if episodes else ""
    fig, ax = _figure(f"Decision time per epoch (literal solvers{n})", len(measurements))
    for label, x in measurements.items():
        y = np.asarray(mean_s[label], dtype=np.float64)
        ax.plot(np.asarray(x), np.where(y > 0, y, np.nan), label=label)
    ax.set_yscale("log")
    ax.set_xlabel("number of measurements")
    ax.set_ylabel("mean decision wall time [s] (all UAVs, excl. estimator)")
    _legend(fig, ax, "best", "policy")
    return _save(fig, Path(path))


def plot_search_times(
    path: str | Path,
    search_time_s: Mapping[str, npt.ArrayLike],
    *,
    horizon_s: float,
    radius_m: float = 50.0,
) -> Path:
    """Empirical distribution (CDF) of the episode search times per policy.

    An episode's search time is its first time with error <= ``radius_m``; the episodes that
    never get there (censored at the horizon) are counted in the legend.
    """
    fig, ax = _figure(
        f"Distribution of episode search times (first error <= {radius_m:g} m)",
        len(search_time_s),
    )
    for label, st in search_time_s.items():
        s = np.asarray(st, dtype=np.float64)
        n = s.size
        fin = np.sort(s[np.isfinite(s)])
        x = np.concatenate(([0.0], fin, [horizon_s]))
        y = np.concatenate(([0.0], np.arange(1, fin.size + 1) / max(n, 1), [fin.size / max(n, 1)]))
        never = n - fin.size
        med = np.median(fin) if fin.size else np.nan
        ax.step(
            x,
            100 * y,
            where="post",
            label=f"{label} (never: {never}/{n}, median of successful {med:.0f} s)",
        )
    ax.set_xlim(0, horizon_s)
    ax.set_ylim(-2, 102)
    ax.set_xlabel("search time [s]")
    ax.set_ylabel("episodes located by this time [%]")
    _legend(fig, ax, "lower right", "policy", fontsize="small")
    return _save(fig, Path(path))


def draw_all(
    folder: str | Path,
    curves: Mapping[str, Mapping[str, np.ndarray]],
    *,
    success_level: float = 0.8,
    radius_m: float = 50.0,
    horizon_s: float,
    episodes: int | None = None,
    timing_episodes: int | None = None,
) -> list[Path]:
    """Draw every figure the curves allow into ``folder``; return the files written.

    ``curves[label]`` holds ``time_s``, ``success_rate``, ``success_lo``, ``success_hi``,
    ``rmse_m``, ``search_time_s`` (Monte Carlo) and ``timing_measurements``,
    ``timing_mean_s`` (timing episodes), each optional.
    """
    folder = Path(folder)
    written: list[Path] = []
    mc = {k: c for k, c in curves.items() if "success_rate" in c}
    if mc:
        t = next(iter(mc.values()))["time_s"]
        written.append(
            plot_success_rate(
                folder / "success_rate.png",
                t,
                {k: c["success_rate"] for k, c in mc.items()},
                bands={k: (c["success_lo"], c["success_hi"]) for k, c in mc.items()},
                level=success_level,
                radius_m=radius_m,
                episodes=episodes,
            )
        )
        written.append(
            plot_rmse(
                folder / "rmse.png",
                t,
                {k: c["rmse_m"] for k, c in mc.items()},
                radius_m=radius_m,
                episodes=episodes,
            )
        )
        written.append(
            plot_search_times(
                folder / "search_time.png",
                {k: c["search_time_s"] for k, c in mc.items()},
                horizon_s=horizon_s,
                radius_m=radius_m,
            )
        )
    tm = {k: c for k, c in curves.items() if "timing_mean_s" in c}
    if tm:
        written.append(
            plot_decision_time(
                folder / "decision_time.png",
                {k: c["timing_measurements"] for k, c in tm.items()},
                {k: c["timing_mean_s"] for k, c in tm.items()},
                episodes=timing_episodes,
            )
        )
    return written
