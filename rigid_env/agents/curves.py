"""Training curves of ``rigid-env train`` runs: the ``curves.csv`` file and its figure.

Every run folder holds ``curves.csv`` (:data:`CURVE_COLUMNS`, one row per PPO rollout, written
by :class:`rigid_env.agents.callbacks.EpisodeStatsCallback`). :func:`aggregate` puts the runs of one
label (the seeds of one configuration) on a common timestep grid; :func:`plot_curves` draws return,
success rate and mean search time against timesteps, the mean over seeds with the min-max band;
:func:`summarize_curves` gives the numbers behind the figure (``rigid-env curves --json``).

This module needs numpy and matplotlib only, not stable-baselines3, so the figures can be
redrawn from committed run folders on a machine without the ``rl`` extra.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rigid_env._types import FloatArray

__all__ = [
    "CURVE_COLUMNS",
    "aggregate",
    "append_curve_row",
    "check_same_configuration",
    "last_wall_time",
    "plot_curves",
    "read_curves",
    "summarize_curves",
    "timesteps_per_env_step",
    "truncate_curves",
]

CURVE_COLUMNS = (
    "timesteps",
    "wall_s",
    "episodes",
    "return",
    "task_return",
    "success_rate",
    "search_time_s",
    "length",
    "env_steps_per_s",
)
"""Columns of ``curves.csv``: SB3 timesteps; training wall time [s] summed over resumed runs;
episodes finished; mean episode return, mean task return (the return without the shaping
and accuracy terms: success and time terms only, :data:`rigid_env.core.info.TASK_TERMS`,
comparable across reward kinds and accuracy weights), success rate, search
time of the successful episodes [s] (empty while none succeeded) and length [epochs] over the
last ``window`` episodes; env steps per second of the rollout (collection and the update
before it)."""

PANELS = (
    ("task_return", "episode return without shaping"),
    ("success_rate", "success rate (training episodes)"),
    ("search_time_s", "mean search time [s]"),
)
"""The figure's panels: column and axis label."""


def append_curve_row(path: str | Path, row: Mapping[str, Any]) -> None:
    """Append one row (a value per :data:`CURVE_COLUMNS`) to ``path``, writing the header first."""
    path = Path(path)
    missing = set(CURVE_COLUMNS) - set(row)
    if missing:
        raise ValueError(f"row lacks the columns {sorted(missing)}")
    new = not path.exists()
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CURVE_COLUMNS, extrasaction="raise")
        if new:
            w.writeheader()
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})


def _rows(path: Path) -> list[dict[str, str]]:
    try:
        with path.open(newline="", encoding="utf-8") as f:
            return list(csv.DictReader(f))
    except (UnicodeDecodeError, csv.Error) as exc:  # a binary file, NUL bytes
        raise ValueError(
            f"{path} is not a text CSV file (a curves.csv of rigid-env train): {exc}"
        ) from None


def _run_config(folder: Path) -> dict[str, Any] | None:
    """A run folder's ``config.json`` as a dict (None when there is none); a file that does
    not parse is a ``ValueError`` naming it."""
    import json

    path = folder / "config.json"
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path} is not a JSON run config (rigid-env train): {exc}") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path} is not a JSON run config (rigid-env train): not an object")
    return doc


CONFIG_SECTIONS = ("scenario", "estimator", "reward")
"""The sections of ``config.json`` that the runs of one label must share: the task. The
``train`` section may differ (the seed; the timesteps of a resumed run)."""


def _with_defaults(section: str, values: Any) -> Any:
    """A section of ``config.json`` with the keys an older file lacks set to its config's
    defaults: loading the run fills them the same way (``load_run_config``), so a run written
    before a field existed trained with its default, not another configuration."""
    import dataclasses
    import json

    from rigid_env.core.config import EstimatorConfig, RewardConfig, ScenarioConfig

    if not isinstance(values, dict):
        return values
    classes = {"scenario": ScenarioConfig, "estimator": EstimatorConfig, "reward": RewardConfig}
    # the defaults as config.json writes them (tuples as lists)
    defaults = json.loads(json.dumps(dataclasses.asdict(classes[section]())))
    return {**defaults, **values}


def check_same_configuration(runs: Mapping[str, Sequence[str | Path]]) -> None:
    """Raise ``ValueError`` when the runs of one label differ in the task they trained on.

    The runs of a label are averaged as seeds of one configuration; runs of different
    scenarios (or estimators, rewards, or modes) under one label would be averaged silently
    into a curve of no configuration. Runs without a ``config.json`` are not compared.
    """
    for label, paths in runs.items():
        first: tuple[Path, dict[str, Any]] | None = None
        for p in paths:
            folder = Path(p) if Path(p).is_dir() else Path(p).parent
            doc = _run_config(folder)
            if doc is None:
                continue
            task = {k: _with_defaults(k, doc.get(k)) for k in CONFIG_SECTIONS}
            task["train.mode"] = (doc.get("train") or {}).get("mode")
            if first is None:
                first = (Path(p), task)
                continue
            diff = _differences(first[1], task)
            if diff:
                raise ValueError(
                    f"the runs of label {label!r} differ in {', '.join(diff)} ({first[0]} vs "
                    f"{p}); a label averages seeds of one configuration: give the runs "
                    "different labels"
                )


def _differences(a: Mapping[str, Any], b: Mapping[str, Any], prefix: str = "") -> list[str]:
    out: list[str] = []
    for key in sorted(set(a) | set(b)):
        x, y = a.get(key), b.get(key)
        if isinstance(x, Mapping) and isinstance(y, Mapping):
            out += _differences(x, y, f"{prefix}{key}.")
        elif x != y:
            out.append(prefix + key)
    return out


def last_wall_time(path: str | Path | None) -> float:
    """The ``wall_s`` of the last row of a curves file (0 when there is none)."""
    if path is None or not Path(path).exists():
        return 0.0
    rows = _rows(Path(path))
    return float(rows[-1]["wall_s"]) if rows else 0.0


def truncate_curves(path: str | Path, timesteps: int) -> None:
    """Drop the rows beyond ``timesteps`` (rows of a run killed after its last checkpoint),
    and any row that does not parse (one cut short by the kill)."""
    path = Path(path)
    if not path.exists():
        return
    import io

    from rigid_env.fileio import atomic_write

    rows = []
    for r in _rows(path):
        try:  # a row cut short by a kill mid-write does not parse: drop it too
            if None not in r.values() and int(r["timesteps"]) <= timesteps:
                rows.append({k: r[k] for k in CURVE_COLUMNS})
        except (KeyError, TypeError, ValueError):
            continue
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CURVE_COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    atomic_write(path, buf.getvalue().encode())


def timesteps_per_env_step(folder: str | Path) -> int:
    """SB3 timesteps per env step of a run: ``I`` in the shared mode, 1 in the central mode.

    Read from the run's ``config.json``; 1 when there is none.
    """
    doc = _run_config(Path(folder))
    if doc is None:
        return 1
    if (doc.get("train") or {}).get("mode") == "shared":
        try:
            return int(doc["scenario"]["num_uavs"])
        except (KeyError, TypeError, ValueError):
            raise ValueError(
                f"{Path(folder) / 'config.json'} has no integer scenario.num_uavs"
            ) from None
    return 1


def read_curves(path: str | Path) -> dict[str, FloatArray]:
    """A ``curves.csv`` (or the run folder holding it) as one float array per column.

    Empty cells (no successful episode yet) are NaN. The array ``env_steps`` is added: the
    timesteps in env steps (epochs of one episode; shared-mode timesteps count UAV steps).
    """
    path = Path(path)
    if path.is_dir():
        path = path / "curves.csv"
    if not path.is_file():
        raise FileNotFoundError(f"no curves file {path} (a folder of rigid-env train?)")
    rows = _rows(path)
    if not rows:
        raise ValueError(f"{path} holds no rows")
    if set(rows[0]) != set(CURVE_COLUMNS):
        raise ValueError(f"{path} has the columns {list(rows[0])}, expected {list(CURVE_COLUMNS)}")
    try:
        out = {
            c: np.array([float(r[c]) if r[c] != "" else math.nan for r in rows])
            for c in CURVE_COLUMNS
        }
    except (TypeError, ValueError) as exc:  # a short row (None) or a cell that is no number
        raise ValueError(f"{path} holds a row that does not parse: {exc}") from None
    out["env_steps"] = out["timesteps"] / timesteps_per_env_step(path.parent)
    return out


def aggregate(
    runs: Sequence[Mapping[str, FloatArray]], column: str, *, x: str = "env_steps"
) -> dict[str, FloatArray]:
    """Mean, min and max of ``column`` over runs, on the ``x`` values of the first run.

    The other runs are interpolated linearly onto that grid; the grid stops where the shortest
    run stops, so every point is a mean over all runs. NaN cells (no success yet) are skipped
    by the interpolation.
    """
    if not runs:
        raise ValueError("aggregate needs at least one run")
    if column not in CURVE_COLUMNS:
        raise ValueError(f"column must be one of {CURVE_COLUMNS}, got {column!r}")
    end = min(float(r[x][-1]) for r in runs)
    grid = runs[0][x][runs[0][x] <= end]
    ys = []
    for r in runs:
        ok = np.isfinite(r[column])
        ys.append(
            np.interp(grid, r[x][ok], r[column][ok]) if ok.any() else np.full(grid.shape, np.nan)
        )
    y = np.stack(ys)
    return {
        x: grid,
        "mean": y.mean(axis=0),
        "min": y.min(axis=0),
        "max": y.max(axis=0),
    }


def summarize_curves(runs: Mapping[str, Sequence[str | Path]]) -> dict[str, Any]:
    """Per label: the runs, their final values (mean of the last 10 % of rollouts) and speed."""
    check_same_configuration(runs)
    out: dict[str, Any] = {}
    for label, paths in runs.items():
        per_run: list[dict[str, Any]] = []
        for p in paths:
            c = read_curves(p)
            tail = max(1, len(c["timesteps"]) // 10)
            per_run.append(
                {
                    "run": str(p),
                    "timesteps": int(c["timesteps"][-1]),
                    "env_steps": int(c["env_steps"][-1]),
                    "wall_s": float(c["wall_s"][-1]),
                    "episodes": int(c["episodes"][-1]),
                    **{
                        f"final_{k}": float(np.nanmean(c[k][-tail:]))
                        for k in (
                            "return",
                            "task_return",
                            "success_rate",
                            "search_time_s",
                            "length",
                        )
                    },
                    "env_steps_per_s_median": float(np.median(c["env_steps_per_s"])),
                }
            )
        finals = {
            k: [r[k] for r in per_run]
            for k in ("final_task_return", "final_success_rate", "final_search_time_s")
        }
        out[label] = {
            "runs": per_run,
            **{f"{k}_mean": float(np.mean(v)) for k, v in finals.items()},
            **{f"{k}_std": _std(v) for k, v in finals.items()},
        }
    return out


def _std(values: Sequence[float]) -> float:
    return float(np.std(values, ddof=1)) if len(values) > 1 else 0.0


def plot_curves(
    path: str | Path, runs: Mapping[str, Sequence[str | Path]], *, title: str | None = None
) -> Path:
    """Task return, success rate, search time against env steps: seed mean, min-max band.

    The return drawn is the task return (success and time terms), the same scale for every
    reward kind; the shaping term is a potential difference that would shift the curves.

    The x axis counts env steps (epochs of one episode copy), so central and shared runs
    (whose SB3 timesteps count UAV steps) share one axis.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    if not runs:
        raise ValueError("plot_curves needs at least one label")
    check_same_configuration(runs)
    fig, axes = plt.subplots(1, len(PANELS), figsize=(13.0, 4.0), dpi=120, layout="constrained")
    for i, (label, paths) in enumerate(runs.items()):
        if not paths:
            raise ValueError(f"label {label!r} has no runs")
        data = [read_curves(p) for p in paths]
        color = f"C{i}"
        for ax, (col, _) in zip(axes, PANELS, strict=True):
            a = aggregate(data, col)
            n = len(paths)
            name = f"{label} ({n} seed{'s' * (n > 1)})"
            ax.plot(a["env_steps"], a["mean"], color=color, label=name)
            if n > 1:
                ax.fill_between(a["env_steps"], a["min"], a["max"], color=color, alpha=0.2, lw=0)
    for ax, (col, ylabel) in zip(axes, PANELS, strict=True):
        ax.set_xlabel("env steps")
        ax.xaxis.set_major_formatter(EngFormatter())
        if col == "success_rate":
            ax.set_ylim(0.0, 1.02)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(title or "PPO training: mean over seeds, band = min to max")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
