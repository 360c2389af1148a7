"""The benchmark suite: every reference policy on every scenario, and a leaderboard.

``rigid-env suite --out results/suite`` runs one :func:`~rigid_env.evaluation.run_evaluation` per
scenario of :data:`rigid_env.SCENARIOS` (into ``<out>/<scenario>/``, with its records, summary
and figures; resumable and parallel like ``rigid-env evaluate``), then writes the leaderboard:

* ``leaderboard.json``: per scenario and policy, T80, the success rate at 60 s, the final RMSE,
  the mean decision time (each with its 95 % interval) and the normalised score
  ``(T80_random - T80) / (T80_random - T80_oracle)`` (1 = the oracle, 0 = random flight);
* ``README.md``: the same as tables, with the commands;
* ``scores.png``: the normalised scores, one group of bars per scenario.

The policies are the references (:data:`REFERENCE_POLICIES`: the cheating ``oracle``, ``random``,
``straight``, ``fim``, ``rsv`` and its unit-row and sparse-edge variants) and every trained model
found under ``<models>/<scenario>/<run>/model.zip`` (as ``ppo-<run>``).

Score intervals: a paired percentile bootstrap over episodes (the episodes are common random
numbers: episode ``e`` has the same target and noise for every policy), resampling the same
episodes for the policy, random and the oracle. For the score, a T80 that is not reached within
the horizon counts as the horizon plus one epoch (the score stays finite and ordered); the
tables print such a T80 as ``> horizon``.
"""

from __future__ import annotations

import csv
import gzip
import json
import math
import numbers
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from rigid_env.envs.scenarios import SCENARIOS, scenario_slug
from rigid_env.evaluation.config import EvaluationConfig
from rigid_env.evaluation.metrics import censored_quantile, first_time_at_least
from rigid_env.evaluation.orchestrate import run_evaluation
from rigid_env.evaluation.policies import PolicySpec
from rigid_env.fileio import FolderLock, atomic_write

__all__ = [
    "REFERENCE_POLICIES",
    "SuiteConfig",
    "best_learned_vs_planner",
    "build_leaderboard",
    "run_suite",
]

REFERENCE_POLICIES: tuple[str, ...] = (
    "oracle",
    "random",
    "straight",
    "fim",
    "rsv=rsv:solver=exact",
    "rsv-unit-rows=rsv:unit_rows=true,solver=exact",
    "rsv-sparse-edges=rsv:edges=sparse,solver=exact",
)
"""The reference policies of every scenario (``--policy`` forms). ``rsv`` runs the exact
reference solver: the same decisions as the literal randomized SVD (tests/test_baselines.py)."""

_LOCK_NAME = ".suite.lock"


@dataclass(frozen=True)
class SuiteConfig:
    """What the suite runs."""

    scenarios: tuple[str, ...] = tuple(SCENARIOS)
    """scenario ids (default: all of :data:`rigid_env.SCENARIOS`)"""
    policies: tuple[str, ...] = REFERENCE_POLICIES
    """the reference policies (``--policy`` forms), run on every scenario"""
    models: str | None = None
    """folder of trained models ``<models>/<scenario slug>/<run>/model.zip`` (None: none)"""
    episodes: int = 250
    """episodes per policy and scenario"""
    base_seed: int = 0
    """episode e of every scenario uses episode_seed(base_seed, e)"""
    bootstrap_samples: int = 2000
    """resamples of the score intervals"""
    extra: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """further policies per scenario id (``--policy`` forms)"""

    def __post_init__(self) -> None:
        unknown = [s for s in self.scenarios if s not in SCENARIOS]
        if unknown:
            raise ValueError(f"scenarios must be ids of rigid_env.SCENARIOS, got {unknown}")
        if not self.scenarios:
            raise ValueError("scenarios must name at least one scenario")
        for must in ("oracle", "random"):
            if must not in [PolicySpec.parse(p).label for p in self.policies]:
                raise ValueError(
                    f"policies must include {must!r} (the normalised score needs it), got "
                    f"{list(self.policies)}"
                )
        if (
            isinstance(self.episodes, (bool, np.bool_))
            or not isinstance(self.episodes, numbers.Integral)
            or (self.episodes < 1)
        ):
            raise ValueError(f"episodes must be an integer >= 1, got {self.episodes!r}")
        object.__setattr__(self, "episodes", int(self.episodes))  # numpy integers too

    def scenario_policies(self, scenario_id: str) -> tuple[PolicySpec, ...]:
        """The policies of one scenario: the references, its extra ones, its trained models."""
        specs = [PolicySpec.parse(p) for p in self.policies]
        specs += [PolicySpec.parse(p) for p in self.extra.get(scenario_id, ())]
        if self.models is not None:
            folder = Path(self.models) / scenario_slug(scenario_id)
            for model in sorted(folder.glob("*/model.zip")):
                specs.append(PolicySpec.parse(f"ppo-{model.parent.name}=ppo:{model}"))
        return tuple(specs)


def run_suite(
    config: SuiteConfig,
    out: str | Path,
    *,
    workers: int | None = None,
    backend: str = "process",
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    command: Sequence[str] | None = None,
    stream: TextIO | None = None,
) -> dict[str, Any]:
    """Evaluate every policy on every scenario into ``out``, then write the leaderboard.

    ``resume`` continues each scenario's evaluation from its episode files (a scenario not yet
    started starts); ``force`` replaces earlier evaluations (only their own files). Returns the
    leaderboard (as written to ``leaderboard.json``).
    """
    out = Path(out)
    err = stream if stream is not None else sys.stderr
    if resume and force:
        raise ValueError("--resume and --force exclude each other")
    if not resume and not force and out.exists() and (out / "suite.json").exists():
        raise FileExistsError(
            f"{out} holds a suite run: continue it with --resume or replace it with --force"
        )
    out.mkdir(parents=True, exist_ok=True)
    with FolderLock(out, _LOCK_NAME, what="rigid-env suite"):
        meta = {
            "scenarios": list(config.scenarios),
            "policies": list(config.policies),
            "models": config.models,
            "episodes": config.episodes,
            "base_seed": config.base_seed,
            "command": list(command) if command is not None else None,
        }
        _write_json(out / "suite.json", meta)
        for sid in config.scenarios:
            sub = out / scenario_slug(sid)
            cfg = EvaluationConfig(
                policies=config.scenario_policies(sid),
                episodes=config.episodes,
                base_seed=config.base_seed,
                timing_episodes=0,
                scenario=SCENARIOS[sid].config(),
            )
            started = (sub / "config.json").exists()
            print(f"suite: {sid} -> {sub}", file=err)
            run_evaluation(
                cfg,
                sub,
                workers=workers,
                backend=backend,  # type: ignore[arg-type]
                resume=resume and started,
                force=force or (resume and not started and sub.exists()),
                progress=progress,
                command=command,
                stream=stream,
            )
        board = build_leaderboard(out, config.scenarios, samples=config.bootstrap_samples)
    return board


# --------------------------------------------------------------------------- the leaderboard


def _success_curves(records: Path) -> tuple[dict[str, np.ndarray], float]:
    """Per policy, ``success`` as an (episodes, epochs) bool array; and the epoch length [s]."""
    rows: dict[str, dict[int, list[tuple[int, int]]]] = {}
    epoch_s = 1.0
    with gzip.open(records, "rt", newline="") as f:
        reader = csv.DictReader(f)
        for r in reader:
            ep, t = int(r["episode"]), int(r["epoch"])
            rows.setdefault(r["policy"], {}).setdefault(ep, []).append((t, int(r["success"])))
            if t == 1:
                epoch_s = float(r["time_s"])
    out = {}
    for pol, eps in rows.items():
        mat = []
        for ep in sorted(eps):
            trace = sorted(eps[ep])
            mat.append([s for _, s in trace])
        out[pol] = np.asarray(mat, dtype=bool)
    return out, epoch_s


def _t80(ok: np.ndarray, epoch_s: float, cap: float) -> float:
    t = first_time_at_least(ok.mean(axis=0), 0.8, epoch_s=epoch_s)
    return min(t, cap)


def _score(t: float, t_random: float, t_oracle: float) -> float:
    span = t_random - t_oracle
    return (t_random - t) / span if span > 0 else math.nan


def _scenario_board(folder: Path, samples: int, seed: int = 0) -> dict[str, Any]:
    summary = json.loads((folder / "summary.json").read_text())
    curves, epoch_s = _success_curves(folder / "records.csv.gz")
    horizon = float(summary["horizon_s"])
    cap = horizon + epoch_s  # T80 beyond the horizon, for the score
    t = {p: _t80(ok, epoch_s, cap) for p, ok in curves.items()}
    rng = np.random.default_rng(seed)
    n = min(ok.shape[0] for ok in curves.values())
    idx = rng.integers(0, n, size=(samples, n))
    # every policy's T80 on each resample of the same episodes (the score's and the paired
    # comparison's bootstrap)
    boot_t80 = {p: np.array([_t80(ok[i], epoch_s, cap) for i in idx]) for p, ok in curves.items()}
    boot = {
        p: [_score(*v) for v in zip(b, boot_t80["random"], boot_t80["oracle"], strict=True)]
        for p, b in boot_t80.items()
    }
    board: dict[str, Any] = {}
    for label, s in summary["policies"].items():
        scores = np.asarray(boot.get(label, [math.nan]), dtype=np.float64)
        finite = scores[np.isfinite(scores)]
        at60 = (s.get("success_rate_at") or {}).get("60")
        board[label] = {
            "t80_s": s["t80_s"],
            "t80_ci_s": s["t80_ci_s"],
            "success_rate_60s": None if at60 is None else at60["rate"],
            "success_rate_60s_ci": None if at60 is None else at60["ci"],
            "final_rmse_m": s["final_rmse_m"],
            "final_rmse_ci_m": s["final_rmse_ci_m"],
            "mean_decision_time_s": s["mean_decision_time_s"],
            "mean_decision_time_ci_s": s["mean_decision_time_ci_s"],
            "score": _finite(_score(t[label], t["random"], t["oracle"])) if label in t else None,
            "score_ci": (
                [
                    _finite(censored_quantile(finite, 0.025)),
                    _finite(censored_quantile(finite, 0.975)),
                ]
                if finite.size
                else [None, None]
            ),
        }
    learned = {label for label, s in summary["policies"].items() if s.get("name") == "ppo"}
    at60 = {label: (row["success_rate_60s"] or 0.0) for label, row in board.items()}
    return {
        "horizon_s": horizon,
        "episodes": summary["episodes_per_policy"],
        "t80_oracle_s": t["oracle"],
        "t80_random_s": t["random"],
        "policies": board,
        "best_learned_vs_planner": best_learned_vs_planner(t, boot_t80, learned, at60),
    }


def best_learned_vs_planner(
    t80: dict[str, float],
    boot_t80: dict[str, np.ndarray],
    learned: set[str],
    success_60s: dict[str, float],
) -> dict[str, Any] | None:
    """The best learned policy against the best planner, on the same episodes.

    "Best": the lowest T80, ties broken by the higher success rate at 60 s, then the label.
    Planners: every policy that is neither learned nor the oracle (the baselines, random and
    straight among them). The difference is the planner's T80 minus the learned one's (> 0:
    the learned policy is faster), with the 95 % percentile interval of that difference over
    the paired bootstrap resamples ``boot_t80`` (each resample draws the same episodes for
    every policy). Picking the best of several learned runs on the same episodes favours it,
    so ``learned_runs`` says how many it was picked from. None without a learned policy or a
    planner.

    >>> b = {"ppo-a": np.array([40.0, 44.0]), "fim": np.array([50.0, 52.0])}
    >>> r = best_learned_vs_planner({"ppo-a": 42.0, "fim": 51.0}, b, {"ppo-a"}, {})
    >>> r["difference_s"], r["difference_ci_s"]
    (9.0, [8.05, 9.95])
    """
    planners = [p for p in t80 if p not in learned and p != "oracle"]
    runs = [p for p in t80 if p in learned]
    if not planners or not runs:
        return None

    def best(labels: list[str]) -> str:
        return min(labels, key=lambda p: (t80[p], -success_60s.get(p, 0.0), p))

    lp, pp = best(runs), best(planners)
    diff = np.asarray(boot_t80[pp], dtype=np.float64) - np.asarray(boot_t80[lp], dtype=np.float64)
    return {
        "learned": lp,
        "planner": pp,
        "learned_runs": len(runs),
        "t80_learned_s": t80[lp],
        "t80_planner_s": t80[pp],
        "difference_s": float(t80[pp] - t80[lp]),
        "difference_ci_s": [float(np.quantile(diff, 0.025)), float(np.quantile(diff, 0.975))],
    }


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def build_leaderboard(
    out: str | Path, scenarios: Sequence[str], *, samples: int = 2000
) -> dict[str, Any]:
    """Read each scenario's evaluation in ``out``; write leaderboard.json, README.md, scores.png."""
    out = Path(out)
    board: dict[str, Any] = {
        "score": "(T80_random - T80) / (T80_random - T80_oracle): 1 = the oracle, 0 = random",
        "intervals": "95 %: Wilson (rates), percentile bootstrap over episodes (the rest; the "
        "score's pairs the episodes of the policy, random and the oracle)",
        "scenarios": {},
    }
    for sid in scenarios:
        entry = _scenario_board(out / scenario_slug(sid), samples)
        entry["title"] = SCENARIOS[sid].title
        entry["tests"] = SCENARIOS[sid].tests
        board["scenarios"][sid] = entry
    _write_json(out / "leaderboard.json", board)
    atomic_write(out / "README.md", _markdown(board, out).encode())
    _plot(board, out / "scores.png")
    return board


def _fmt(v: Any, digits: int = 0, scale: float = 1.0, horizon: float | None = None) -> str:
    if v is None:
        return "-" if horizon is None else f"> {horizon:g}"
    return f"{v * scale:.{digits}f}"


def _fmt_ci(
    v: Any, ci: Any, digits: int = 0, scale: float = 1.0, horizon: float | None = None
) -> str:
    lo, hi = (ci or [None, None])[:2]
    inner = f"{_fmt(lo, digits, scale, horizon)}, {_fmt(hi, digits, scale, horizon)}"
    return f"{_fmt(v, digits, scale, horizon)} [{inner}]"


def leaderboard_tables(board: dict[str, Any]) -> str:
    """The leaderboard as Markdown tables, one per scenario, best score first."""
    lines: list[str] = []
    for sid, sc in board["scenarios"].items():
        h = sc["horizon_s"]
        lines += [
            f"### {sc['title']}: `{sid}`",
            "",
            sc["tests"],
            "",
            "| policy | T80 [s] | SR@60s [%] | final RMSE [m] | decision [ms] | score |",
            "|---|---|---|---|---|---|",
        ]
        pols = sorted(
            sc["policies"].items(),
            key=lambda kv: -(kv[1]["score"] if kv[1]["score"] is not None else -math.inf),
        )
        for label, p in pols:
            name = f"{label} (cheating reference)" if label == "oracle" else label
            lines.append(
                "| "
                + " | ".join(
                    [
                        name,
                        _fmt_ci(p["t80_s"], p["t80_ci_s"], horizon=h),
                        _fmt_ci(p["success_rate_60s"], p["success_rate_60s_ci"], scale=100),
                        _fmt_ci(p["final_rmse_m"], p["final_rmse_ci_m"], digits=1),
                        _fmt_ci(
                            p["mean_decision_time_s"],
                            p["mean_decision_time_ci_s"],
                            digits=3,
                            scale=1e3,
                        ),
                        _fmt_ci(p["score"], p["score_ci"], digits=2),
                    ]
                )
                + " |"
            )
        cmp = sc.get("best_learned_vs_planner")
        if cmp is not None:
            lo, hi = cmp["difference_ci_s"]
            picked = (
                f" It is the best of {cmp['learned_runs']} learned runs, picked on these "
                "episodes, which favours it."
                if cmp["learned_runs"] > 1
                else ""
            )
            lines += [
                "",
                f"Best learned run against the best planner, on the same episodes: "
                f"`{cmp['learned']}` {_fmt(cmp['t80_learned_s'], horizon=h)} s against "
                f"`{cmp['planner']}` {_fmt(cmp['t80_planner_s'], horizon=h)} s; the planner's "
                f"T80 minus the learned one's {cmp['difference_s']:.0f} s [{lo:.0f}, {hi:.0f}] "
                "(paired bootstrap over the episodes; > 0: the learned policy is faster)." + picked,
            ]
        lines.append("")
    return "\n".join(lines)


def _markdown(board: dict[str, Any], out: Path) -> str:
    first = next(iter(board["scenarios"].values()))
    head = [
        "# Benchmark suite: leaderboard",
        "",
        f"Made by `rigid-env suite --out {out}` (the command and its options are in "
        "`suite.json`; each scenario's evaluation, with its own `config.json`, summary and "
        "figures, is in its folder). "
        f"{first['episodes']} episodes per policy and scenario, the same episode seeds for "
        "every policy (common random numbers).",
        "",
        "Normalised score: `(T80_random - T80) / (T80_random - T80_oracle)`, 1 = the oracle "
        "(a cheating reference that reads the true target and flies to it; not a baseline), "
        "0 = random flight; a policy may exceed 1. T80: the first time at which 80 % of the "
        "episodes have their estimate within 50 m (for the score, a T80 not reached within the "
        "horizon counts as the horizon plus one epoch). 95 % intervals in brackets: Wilson for "
        "rates, percentile bootstrap over episodes otherwise (the score's pairs the episodes of "
        "the policy, random and the oracle). Decision time: mean wall time of one decision "
        "(exact solvers for the rigidity planners; PPO: one forward pass).",
        "",
        "![normalised scores](scores.png)",
        "",
    ]
    return "\n".join(head) + leaderboard_tables(board) + "\n"


def _plot(board: dict[str, Any], path: Path) -> None:
    """Grouped bars of the normalised score: every reference policy, and the best PPO run of
    each scenario (the tables list every run); the axis is cut at -1.5, lower scores are
    printed at the cut."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    scen = list(board["scenarios"].items())
    refs = sorted(
        {p for _, sc in scen for p in sc["policies"] if not p.startswith("ppo-")},
        key=lambda p: (p != "oracle", p != "random", p),
    )
    series = [*refs, "PPO (best run)"]
    fig = Figure(figsize=(max(7.5, 1.9 * len(scen) + 2.5), 5.2), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    width = 0.84 / len(series)
    floor = -1.5
    colors = [f"C{j % 10}" for j in range(len(series))]
    for j, label in enumerate(series):
        xs, ys, lo, hi = [], [], [], []
        for i, (_, sc) in enumerate(scen):
            pols = sc["policies"]
            if label == "PPO (best run)":
                runs = [
                    v for k, v in pols.items() if k.startswith("ppo-") and v["score"] is not None
                ]
                p = max(runs, key=lambda v: v["score"]) if runs else None
            else:
                p = pols.get(label)
            if p is None or p["score"] is None:
                continue
            x = i - 0.42 + (j + 0.5) * width
            v = p["score"]
            ci = [c if c is not None else v for c in p["score_ci"]]
            shown = max(v, floor)
            xs.append(x)
            ys.append(shown)
            lo.append(max(0.0, shown - max(ci[0], floor)))
            hi.append(max(0.0, max(ci[1], floor) - shown))
            if v < floor:
                ax.text(x, floor, f"{v:.1f}", rotation=90, ha="center", va="bottom", fontsize=6)
        ax.bar(xs, ys, width, yerr=[lo, hi], capsize=2, label=label, color=colors[j])
    ax.axhline(1.0, ls="--", c="k", lw=0.8)
    ax.axhline(0.0, c="k", lw=0.8)
    ax.set_ylim(floor, 1.35)
    ax.set_xticks(range(len(scen)), [sc["title"] for _, sc in scen], fontsize=8)
    ax.set_ylabel("normalised score (1 = oracle, 0 = random)")
    ax.set_title("rigid-env suite: normalised T80 score (95 % intervals; cut at -1.5)")
    ax.legend(fontsize=7, ncol=len(series), loc="upper center", bbox_to_anchor=(0.5, -0.07))
    ax.grid(True, axis="y", lw=0.3, alpha=0.5)
    fig.tight_layout()
    fig.savefig(path)


def _write_json(path: Path, data: Any) -> None:
    atomic_write(path, (json.dumps(data, indent=2) + "\n").encode())
