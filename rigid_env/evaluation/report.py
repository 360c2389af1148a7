"""The report: the episode files merged into tables, a summary with intervals, and figures.

:func:`_finish` writes ``records.csv.gz`` (per episode and epoch), ``timing.csv.gz``,
``episodes.csv`` (per episode), ``summary.json`` / ``summary.md`` and the figures under
``figures/``; :func:`format_table` prints the summary.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rigid_env.evaluation import metrics, store
from rigid_env.evaluation.config import EvaluationConfig, Phase
from rigid_env.evaluation.runner import COLUMNS, EPISODE_COLUMNS, Failure, _tasks
from rigid_env.evaluation.store import _episode_path, _read_episode, _write_csv

__all__ = ["format_table"]


def _load(out: Path, config: EvaluationConfig, phase: Phase) -> dict[str, list[dict[str, Any]]]:
    """The completed episodes of ``phase`` per policy label, in episode order."""
    by_policy: dict[str, list[dict[str, Any]]] = {p.label: [] for p in config.policies}
    for task in _tasks(config, phase):
        rec = _read_episode(_episode_path(out, task), task)
        if rec is not None:
            by_policy[task.spec.label].append(rec)
    return by_policy


def _finish(
    out: Path, config: EvaluationConfig, failures: list[Failure]
) -> tuple[dict[str, Any], str]:
    from rigid_env.evaluation import figures

    mc = _load(out, config, "mc")
    timing = _load(out, config, "timing")
    _write_csv(
        out / "records.csv.gz", COLUMNS, (r for eps in mc.values() for e in eps for r in e["rows"])
    )
    _write_csv(
        out / "timing.csv.gz",
        COLUMNS,
        (r for eps in timing.values() for e in eps for r in e["rows"]),
    )
    _write_csv(
        out / "episodes.csv",
        EPISODE_COLUMNS,
        (e["episode_row"] for eps in mc.values() for e in eps),
    )
    sc = config.scenario
    rng = np.random.default_rng(config.bootstrap_seed)
    per_policy: dict[str, Any] = {}
    curves: dict[str, dict[str, np.ndarray]] = {}
    ci_col = COLUMNS.index("decision_time_s")
    nm_col = COLUMNS.index("num_measurements")
    err_col = COLUMNS.index("error_m")
    for spec in config.policies:
        eps = mc[spec.label]
        n_failed = sum(1 for f in failures if f.policy == spec.label and f.phase == "mc")
        entry: dict[str, Any] = {"name": spec.name, "options": dict(spec.options)}
        if eps:
            errors = np.array([[r[err_col] for r in e["rows"]] for e in eps], dtype=np.float64)
            dec = np.array(
                [e["episode_row"][EPISODE_COLUMNS.index("mean_decision_time_s")] for e in eps],
                dtype=np.float64,
            )
            s = metrics.summarize(
                errors,
                radius=sc.success_radius_m,
                epoch_s=sc.epoch_s,
                report_times_s=config.report_times_s,
                decision_times_s=dec,
                rng=rng,
                bootstrap_samples=config.bootstrap_samples,
            )
            entry.update(s)
            ok = metrics.success_matrix(errors, sc.success_radius_m)
            k = ok.sum(axis=0)
            lo_hi = np.array([metrics.wilson_interval(int(x), len(eps)) for x in k])
            curves[spec.label] = {
                "time_s": np.arange(errors.shape[1]) * sc.epoch_s,
                "success_rate": ok.mean(axis=0),
                "success_lo": lo_hi[:, 0],
                "success_hi": lo_hi[:, 1],
                "rmse_m": metrics.rmse(errors),
                "search_time_s": metrics.search_times(
                    errors, sc.success_radius_m, epoch_s=sc.epoch_s
                ),
            }
        else:
            entry["episodes"] = 0
        entry["failed_episodes"] = n_failed
        teps = timing[spec.label]
        if teps:
            # mean over timing episodes of each decision, grouped by measurements so far
            nm = np.array([[r[nm_col] for r in e["rows"][:-1]] for e in teps], dtype=np.float64)
            dt = np.array([[r[ci_col] for r in e["rows"][:-1]] for e in teps], dtype=np.float64)
            entry["literal_mean_decision_time_s"] = float(dt.mean())
            entry["literal_timing_episodes"] = len(teps)
            entry["literal_timing_options"] = spec.literal_options()
            curves.setdefault(spec.label, {})
            curves[spec.label]["timing_measurements"] = nm[0]
            curves[spec.label]["timing_mean_s"] = dt.mean(axis=0)
        per_policy[spec.label] = entry
    summary = {
        "columns_note": "times in s, errors in m; null: infinite (never reached) or undefined",
        "success_radius_m": sc.success_radius_m,
        "horizon_s": sc.horizon_epochs * sc.epoch_s,
        "episodes_per_policy": config.episodes,
        "failed_episodes": [dataclasses.asdict(f) for f in failures],
        "policies": per_policy,
    }
    store._atomic_write(out / "summary.json", (json.dumps(summary, indent=2) + "\n").encode())
    table = format_table(summary, config.report_times_s)
    md = format_table(summary, config.report_times_s, markdown=True)
    store._atomic_write(
        out / "summary.md",
        (
            f"# Evaluation summary\n\n{config.episodes} episodes per policy, horizon "
            f"{summary['horizon_s']:g} s, success: error <= {sc.success_radius_m:g} m. "
            "95 % intervals in brackets (Wilson for rates, percentile bootstrap over episodes "
            "otherwise). Search times of never-successful episodes count as infinite (inf). "
            "Decision time: mean wall time of one decision with the literal solver "
            "(timing episodes).\n\n" + md + "\n"
        ).encode(),
    )
    figures.draw_all(
        out / "figures",
        curves,
        success_level=0.8,
        radius_m=sc.success_radius_m,
        horizon_s=sc.horizon_epochs * sc.epoch_s,
        episodes=config.episodes,
        timing_episodes=min(config.timing_episodes, config.episodes),
    )
    return summary, table


def _fmt(v: Any, scale: float = 1.0, digits: int = 0) -> str:
    if v is None:
        return "inf"
    return f"{v * scale:.{digits}f}"


def _fmt_ci(v: Any, ci: Any, scale: float = 1.0, digits: int = 0) -> str:
    if not ci or (ci[0] is None and ci[1] is None and v is None):
        return _fmt(v, scale, digits)
    return f"{_fmt(v, scale, digits)} [{_fmt(ci[0], scale, digits)}, {_fmt(ci[1], scale, digits)}]"


def format_table(
    summary: dict[str, Any], report_times_s: Sequence[float], *, markdown: bool = False
) -> str:
    """The per-policy summary as a text (or markdown) table."""
    head = [
        "policy",
        "n",
        "T80 [s]",
        "median search [s]",
        "p90 search [s]",
        *[f"SR@{t:g}s [%]" for t in report_times_s],
        "SR@horizon [%]",
        "final RMSE [m]",
        "decision [ms]",
    ]
    rows: list[list[str]] = []
    for label, s in summary["policies"].items():
        if not s.get("episodes"):
            rows.append([label, "0", *["-"] * (len(head) - 2)])
            continue
        sr = []
        for t in report_times_s:
            a = s["success_rate_at"].get(f"{t:g}")
            sr.append("-" if a is None else _fmt_ci(a["rate"], a["ci"], 100))
        h = s["success_rate_horizon"]
        dec = s.get("literal_mean_decision_time_s", s.get("mean_decision_time_s"))
        rows.append(
            [
                label,
                str(s["episodes"])
                + (f" ({s['failed_episodes']} failed)" if s["failed_episodes"] else ""),
                _fmt_ci(s["t80_s"], s["t80_ci_s"]),
                _fmt_ci(s["search_time_median_s"], s["search_time_median_ci_s"]),
                _fmt_ci(s["search_time_p90_s"], s["search_time_p90_ci_s"]),
                *sr,
                _fmt_ci(h["rate"], h["ci"], 100),
                _fmt_ci(s["final_rmse_m"], s["final_rmse_ci_m"], 1, 1),
                "-" if dec is None else f"{1e3 * dec:.2f}",
            ]
        )
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    widths = [max(len(x) for x in col) for col in zip(head, *rows, strict=True)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join(
        [fmt.format(*head), fmt.format(*["-" * w for w in widths])] + [fmt.format(*r) for r in rows]
    )
