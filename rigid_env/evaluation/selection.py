"""Honest selection: each scenario's learned run picked on validation episodes.

``rigid-env select --models results/suite/models --out results/suite/selection`` evaluates
every trained run of each scenario (``<models>/<scenario slug>/<run>/model.zip`` as
``ppo-<run>``, ``<run>/model.pt`` as ``marl-<run>``: the suite's runs,
:func:`~rigid_env.evaluation.suite.model_policies`) on ``episodes`` validation episodes,
episode ``e`` with the seed ``episode_seed(VALIDATION_BASE_SEED, e)``: one
:func:`~rigid_env.evaluation.run_evaluation` per scenario into ``<out>/<scenario slug>/``,
resumable and parallel like the suite's. It then writes ``<out>/<scenario slug>/selection.json``
(:func:`selection_document`):

* per run, its validation T80 (a T80 not reached within the horizon counts as the horizon plus
  one epoch, as for the suite's score), success rate at 60 s and final RMSE;
* ``picked``: the run of the lowest validation T80, ties broken by the higher success rate at
  60 s, then the label (the rule of :func:`~rigid_env.evaluation.suite.best_learned_vs_planner`);
* per method (a run's label without its trailing ``-s<seed>``,
  :func:`~rigid_env.evaluation.suite.method_of`), its runs and the mean, sample standard
  deviation, minimum and maximum of their validation T80s.

``rigid-env suite --selection <out>`` then compares each scenario's picked run with the best
planner on the leaderboard's episodes. Why: the best of N runs picked on the leaderboard's own
episodes is favoured by the noise of those episodes (its T80 there is biased low, the more so
the more runs it was picked from); picked on other episodes, its leaderboard T80 is a fair
estimate of the picked run's. The three episode sets and their base seeds
(:mod:`rigid_env.evaluation.config`): the leaderboard's
(:data:`~rigid_env.evaluation.config.LEADERBOARD_BASE_SEED`, 0), the held-out check's
(:data:`~rigid_env.evaluation.config.HELDOUT_BASE_SEED`, 1) and the validation's
(:data:`VALIDATION_BASE_SEED`, 2). Selection refuses the first two; the suite refuses a
selection made on its own base seed or the held-out's, or whose episode seeds meet its own
(:func:`~rigid_env.evaluation.suite.read_selection`).

The folder: ``select.json`` (the options, ``"tool": "rigid-env select"``) marks it; selection
writes only into an empty folder or its own (:func:`rigid_env.fileio.check_owner`), checks
every option and model before it writes a file, and ``--resume`` continues with the stored
options (:func:`resume_selection_config`).
"""

from __future__ import annotations

import json
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from rigid_env.envs.scenarios import SCENARIOS, scenario_slug
from rigid_env.evaluation.config import (
    HELDOUT_BASE_SEED,
    LEADERBOARD_BASE_SEED,
    MAX_EPISODES,
    VALIDATION_BASE_SEED,
    EvaluationConfig,
)
from rigid_env.evaluation.orchestrate import check_policies, check_workers
from rigid_env.evaluation.policies import PolicySpec
from rigid_env.evaluation.suite import (
    HANDOFF_SEP,
    SELECTION_FILE,
    _best_by_t80,
    _evaluate_scenario,
    _open_folder,
    _scenario_plan,
    appended_scenarios,
    capped_t80s,
    handoff_variant,
    method_of,
    method_stats,
    model_policies,
    stored_labels,
    variants_of,
)
from rigid_env.evaluation.suite import _check_resumable as _suite_check_resumable
from rigid_env.fileio import TOOL_KEY, FolderLock, atomic_write

__all__ = [
    "SELECTION_FILE",
    "VALIDATION_BASE_SEED",
    "SelectionConfig",
    "resume_selection_config",
    "run_selection",
    "selection_document",
]

TOOL = "rigid-env select"
"""The ``"tool"`` entry of ``select.json`` (:func:`rigid_env.fileio.check_owner`)."""
MARKER = "select.json"
"""The file that marks a selection folder and holds its options."""
_LOCK_NAME = ".select.lock"
RULE = (
    "the lowest validation T80 (not reached: the horizon plus one epoch), ties broken by the "
    "higher success rate at 60 s, then the label"
)
HANDOFF_RULE = (
    "; with --handoff, the run so picked among the trained runs is also evaluated handing off "
    "to each planner, and the pick is made again among the runs and these variants"
)


@dataclass(frozen=True)
class SelectionConfig:
    """What ``rigid-env select`` runs."""

    models: str
    """folder of trained runs ``<models>/<scenario slug>/<run>/model.zip`` (or ``model.pt``)"""
    scenarios: tuple[str, ...] = ()
    """scenario ids (empty: every scenario with a run under ``models``)"""
    episodes: int = 100
    """validation episodes per run and scenario"""
    base_seed: int = VALIDATION_BASE_SEED
    """episode e uses episode_seed(base_seed, e); never the leaderboard's or the held-out's"""
    bootstrap_samples: int = 2000
    """bootstrap resamples of each evaluation summary's intervals"""
    handoff: tuple[str, ...] = ()
    """planners (:data:`rigid_env.baselines.PLANNERS` names, e.g. "fim") to which the run picked
    among the trained ones is also evaluated handing off (:mod:`rigid_env.agents.handoff`,
    labels ``<run>+<planner>``); the pick is then made among the runs and these variants"""

    def __post_init__(self) -> None:
        if not isinstance(self.models, (str, Path)) or not str(self.models):
            raise ValueError(f"models must be a folder, got {self.models!r}")
        object.__setattr__(self, "models", str(self.models))
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        unknown = [s for s in self.scenarios if s not in SCENARIOS]
        if unknown:
            raise ValueError(f"scenarios must be ids of rigid_env.SCENARIOS, got {unknown}")
        object.__setattr__(self, "handoff", _check_handoff(self.handoff))
        for name, lo, hi in (
            ("episodes", 1, MAX_EPISODES),
            ("base_seed", 0, None),
            ("bootstrap_samples", 1, None),
        ):
            v = getattr(self, name)
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral):
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
            if int(v) < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
            if hi is not None and int(v) > hi:
                raise ValueError(f"{name} must be <= {hi:,}, got {v!r}")
            object.__setattr__(self, name, int(v))  # numpy integers too, stored as int
        if self.base_seed in (LEADERBOARD_BASE_SEED, HELDOUT_BASE_SEED):
            raise ValueError(
                f"base_seed must be neither the leaderboard's ({LEADERBOARD_BASE_SEED}) nor the "
                f"held-out check's ({HELDOUT_BASE_SEED}) base seed, got {self.base_seed}: a run "
                "picked on the episodes that score it is favoured by them"
            )

    def to_json(self) -> dict[str, Any]:
        return {
            "models": self.models,
            "scenarios": list(self.scenarios),
            "episodes": self.episodes,
            "base_seed": self.base_seed,
            "bootstrap_samples": self.bootstrap_samples,
            "handoff": list(self.handoff),
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> SelectionConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown entries {unknown}")
        return cls(**d)


def _check_handoff(handoff: Any) -> tuple[str, ...]:
    """``handoff`` as a tuple of planner names, refused (naming the value) otherwise."""
    from rigid_env.baselines import available_policies

    planners = available_policies()
    if isinstance(handoff, str) or not isinstance(handoff, (tuple, list)):
        raise ValueError(f"handoff must be a list of planner names, got {handoff!r}")
    bad = [p for p in handoff if not isinstance(p, str) or p not in planners]
    if bad:
        raise ValueError(f"handoff must name planners of {sorted(planners)}, got {bad}")
    if len(set(handoff)) != len(handoff):
        raise ValueError(f"handoff names a planner twice: {list(handoff)}")
    return tuple(handoff)


def _resolved(config: SelectionConfig) -> SelectionConfig:
    """``config`` with its scenarios named: by default every one with a run under ``models``."""
    if config.scenarios:
        return config
    found = tuple(sid for sid in SCENARIOS if model_policies(config.models, sid))
    if not found:
        raise ValueError(
            f"--models {config.models!r} holds no trained run of any scenario "
            "(<scenario slug>/<run>/model.zip or model.pt, e.g. RSSSearch-v0/central-sparse-s0)"
        )
    return replace(config, scenarios=found)


def _read_config(out: Path) -> SelectionConfig:
    """The selection stored in ``out/select.json`` (``ValueError`` naming the file)."""
    path = out / MARKER
    try:
        doc = json.loads(path.read_bytes())
        return SelectionConfig.from_json(
            {k: v for k, v in doc.items() if k not in (TOOL_KEY, "command")}
        )
    except (ValueError, TypeError, AttributeError, UnicodeDecodeError) as exc:
        raise ValueError(
            f"--resume: {path} is not the {MARKER} of a selection ({type(exc).__name__}: "
            f"{exc}); use --force to start over in {str(out)!r}"
        ) from exc


def _check_resumable(out: Path) -> None:
    _suite_check_resumable(out, MARKER, "selection")


def resume_selection_config(out: str | Path, **given: Any) -> SelectionConfig:
    """``select --resume``: the stored selection, refused when ``given`` changes an option.

    ``given`` holds only the options the user gave (``SelectionConfig`` fields). ``handoff``
    may add planners (their variants run; no stored episode changes), not drop one;
    ``episodes`` may grow (the stored episodes are kept, the added ones run), not shrink;
    ``scenarios`` may add scenarios (:func:`~rigid_env.evaluation.suite.appended_scenarios`).
    """
    out = Path(out)
    _check_resumable(out)
    stored = _read_config(out)
    if "handoff" in given:
        stored = _with_handoff(stored, given.pop("handoff"), out)
    if "episodes" in given:
        stored = _with_episodes(stored, given.pop("episodes"), out)
    if "scenarios" in given:
        scenarios = appended_scenarios(stored.scenarios, given.pop("scenarios"), out, "selection")
        stored = replace(stored, scenarios=scenarios)
    changed = [k for k, v in given.items() if getattr(stored, k) != v]
    if changed:
        flag = {"scenarios": "--scenario", "base_seed": "--seed"}
        flags = ", ".join(flag.get(k, "--" + k) for k in changed)
        raise ValueError(
            f"--resume: {flags} differ from the selection stored in {str(out)!r} "
            f"({', '.join(f'{k}={getattr(stored, k)!r}' for k in changed)}); resume without "
            "them, or use a new --out"
        )
    return stored


def _with_handoff(stored: SelectionConfig, handoff: Any, out: Path) -> SelectionConfig:
    """The stored selection with ``handoff`` (which must keep every stored planner)."""
    handoff = _check_handoff(handoff)
    dropped = [p for p in stored.handoff if p not in handoff]
    if dropped:
        raise ValueError(
            f"--resume: the selection stored in {str(out)!r} hands off to {dropped} too; "
            f"--handoff may add planners on --resume, not drop them (got {list(handoff)})"
        )
    return replace(
        stored, handoff=(*stored.handoff, *(p for p in handoff if p not in stored.handoff))
    )


def _with_episodes(stored: SelectionConfig, episodes: Any, out: Path) -> SelectionConfig:
    """The stored selection on ``episodes`` validation episodes (no fewer than stored).

    Episode ``e`` has the seed ``episode_seed(base_seed, e)`` whatever their number, so the
    stored episodes are the first of a longer validation set: only the added ones run, and the
    picks are made again on all of them."""
    grown = replace(stored, episodes=episodes)  # checks the value (SelectionConfig)
    if grown.episodes < stored.episodes:
        raise ValueError(
            f"--resume: the selection stored in {str(out)!r} has {stored.episodes} validation "
            f"episodes; --episodes may add episodes on --resume, not drop them (got {episodes})"
        )
    return grown


def _variant_parts(
    label: str, runs: Sequence[str], handoff: Sequence[str]
) -> tuple[str, str] | None:
    """(run, planner) when ``label`` is the handoff variant of one of ``runs``, else None."""
    run, sep, planner = label.rpartition(HANDOFF_SEP)
    return (run, planner) if sep and run in runs and planner in handoff else None


def _stored_variants(
    sub: Path, specs: Sequence[PolicySpec], handoff: Sequence[str]
) -> tuple[PolicySpec, ...]:
    """The handoff variants of ``specs``' runs that the evaluation stored in ``sub`` holds (an
    earlier pick's): kept, so that a resumed evaluation has its stored policies."""
    runs = [s.label for s in specs]
    parts = (_variant_parts(label, runs, handoff) for label in stored_labels(sub) or ())
    return variants_of(specs, (p for p in parts if p is not None))


def selection_document(
    folder: str | Path,
    scenario_id: str,
    *,
    models: str | None = None,
    handoff: Sequence[str] = (),
) -> dict[str, Any]:
    """The pick of one scenario from its validation evaluation in ``folder``.

    Every policy of the evaluation is a run. Returns what ``selection.json`` holds: the
    scenario, the base seed and episodes of the evaluation, ``models``, the horizon and the
    T80 that stands for "not reached" (``t80_cap_s``), the rule, per run its ``method``, the
    episodes it completed and the seeds of those that failed, its validation ``t80_s`` (capped),
    whether it was reached, its success rate at 60 s and final RMSE, and for a handoff variant
    of a run (``<run>+<planner>``, ``planner`` one of ``handoff``) ``of`` (the run) and
    ``handoff`` (the planner); ``picked`` (None when no run completed an episode),
    ``picked_run`` (the pick among the trained runs alone, the run whose variants ``--handoff``
    evaluates) and per method :func:`~rigid_env.evaluation.suite.method_stats` of the
    validation T80s.
    """
    folder = Path(folder)
    summary = json.loads((folder / "summary.json").read_text())
    experiment = json.loads((folder / "config.json").read_bytes())["experiment"]
    horizon = float(summary["horizon_s"])
    labels = list(summary["policies"])
    traces, epoch_s, expected, t80 = capped_t80s(folder, labels, horizon)
    variants = {
        label: parts
        for label in labels
        if (parts := _variant_parts(label, labels, handoff)) is not None
    }
    cap = horizon + epoch_s
    runs: dict[str, Any] = {}
    for label in labels:
        s = summary["policies"][label]
        at60 = (s.get("success_rate_at") or {}).get("60")
        done = traces.get(label, {})
        runs[label] = {
            "method": method_of(label),
            "episodes": sum(k in done for k in expected),
            "failed_seeds": [sd for e, sd in expected if (e, sd) not in done],
            "t80_s": t80.get(label),
            "t80_reached": label in t80 and t80[label] < cap,
            "success_rate_60s": None if at60 is None else at60["rate"],
            "final_rmse_m": s.get("final_rmse_m"),
            "of": variants[label][0] if label in variants else None,
            "handoff": variants[label][1] if label in variants else None,
        }
    sr60 = {label: run["success_rate_60s"] or 0.0 for label, run in runs.items()}
    plain = {label: v for label, v in t80.items() if label not in variants}
    return {
        "scenario": scenario_id,
        "base_seed": int(experiment["base_seed"]),
        "episodes": int(experiment["episodes"]),
        "models": models,
        "horizon_s": horizon,
        "t80_cap_s": cap,
        "rule": RULE + (HANDOFF_RULE if handoff else ""),
        "picked": _best_by_t80(t80, t80, sr60) if t80 else None,
        "picked_run": _best_by_t80(plain, plain, sr60) if plain else None,
        "handoff": list(handoff),
        "runs": runs,
        "methods": method_stats(t80),
    }


def run_selection(
    config: SelectionConfig | None,
    out: str | Path,
    *,
    workers: int | None = None,
    backend: str = "process",
    ray_address: str | None = None,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    command: Sequence[str] | None = None,
    stream: TextIO | None = None,
) -> dict[str, dict[str, Any]]:
    """Evaluate every run of each scenario on validation episodes; write each scenario's pick.

    Per scenario, one :func:`~rigid_env.evaluation.run_evaluation` of its runs into
    ``out/<scenario slug>/`` (no reference policy, no timing episodes), then that folder's
    ``selection.json`` (:func:`selection_document`). ``resume`` continues each scenario's
    evaluation from its episode files with the stored options (``config`` None: as stored;
    else it must equal the stored one); ``force`` replaces an earlier selection (only its own
    files). Every option and model is checked before a file is written. Returns the
    documents, per scenario id; a run's ``failed_seeds`` lists its episodes that did not run
    (its numbers use its complete episodes only).

    Raises
    ------
    ValueError
        A bad option or model; no run under ``models``; ``resume`` with nothing to resume or
        with other options.
    FileExistsError
        ``out`` holds a selection and neither ``resume`` nor ``force`` is set, or it holds
        files that selection did not write.
    FileNotFoundError
        ``config.models`` is not a folder.
    """
    out = Path(out)
    if resume and force:
        raise ValueError("--resume and --force exclude each other")
    n_workers = check_workers(workers, backend, ray_address)
    _open_folder(
        out,
        resume=resume,
        force=force,
        tool=TOOL,
        marker=MARKER,
        noun="selection",
        held="a selection",
    )
    with FolderLock(out, _LOCK_NAME, what=TOOL):
        stored = _read_config(out) if resume else None
        if config is None:
            if stored is None:
                raise ValueError("--models is required: the folder of the trained runs")
            config = stored
        if not Path(config.models).is_dir():
            what = "is not a folder" if Path(config.models).exists() else "does not exist"
            raise FileNotFoundError(
                f"--models {config.models!r} {what} (a folder of <scenario>/<run>/model.zip)"
            )
        config = _resolved(config)
        if stored is not None:  # handoff planners and episodes may be added, not dropped
            stored = _with_handoff(stored, config.handoff, out)
            stored = _with_episodes(stored, config.episodes, out)
            stored = replace(
                stored,
                scenarios=appended_scenarios(stored.scenarios, config.scenarios, out, "selection"),
            )
            config = replace(config, handoff=stored.handoff)
        if stored is not None and config != stored:
            diff = [
                f.name for f in fields(config) if getattr(config, f.name) != getattr(stored, f.name)
            ]
            raise ValueError(
                f"--resume: the options differ from the selection stored in {str(out)!r} in "
                f"{', '.join(diff)}; resume without them or use a new --out"
            )
        plans = []
        for sid in config.scenarios:
            specs = model_policies(config.models, sid)
            if not specs:
                raise ValueError(
                    f"--scenario {sid}: no trained run under "
                    f"{Path(config.models) / scenario_slug(sid)} (<run>/model.zip or model.pt)"
                )
            sub = out / scenario_slug(sid)
            specs += _stored_variants(sub, specs, config.handoff) if resume else ()
            cfg = _scenario_plan(
                sid,
                specs,
                sub,
                episodes=config.episodes,
                base_seed=config.base_seed,
                bootstrap_samples=config.bootstrap_samples,
                resume=resume,
            )
            if config.handoff:  # a planner that cannot fly this scenario: refused before a file
                probe = tuple(handoff_variant(specs[0], p) for p in config.handoff)
                try:
                    check_policies(replace(cfg, policies=probe))
                except ValueError as exc:
                    raise ValueError(f"{sid}: --handoff: {exc}") from exc
            plans.append((sid, sub, cfg))
        meta = {
            TOOL_KEY: TOOL,
            **config.to_json(),
            "command": list(command) if command is not None else None,
        }
        atomic_write(out / MARKER, (json.dumps(meta, indent=2) + "\n").encode())
        docs: dict[str, dict[str, Any]] = {}

        def evaluate(sid: str, sub: Path, cfg: EvaluationConfig, resume: bool, force: bool) -> None:
            _evaluate_scenario(
                sid,
                sub,
                cfg,
                tool="select",
                workers=n_workers,
                backend=backend,
                ray_address=ray_address,
                resume=resume,
                force=force,
                progress=progress,
                command=command,
                stream=stream,
            )

        for sid, sub, cfg in plans:
            (sub / SELECTION_FILE).unlink(missing_ok=True)  # never a pick of older episodes
            evaluate(sid, sub, cfg, resume, force)
            doc = selection_document(sub, sid, models=config.models, handoff=config.handoff)
            pairs = [(doc["picked_run"], planner) for planner in config.handoff]
            added = [v for v in variants_of(cfg.policies, pairs) if v.label not in doc["runs"]]
            if added:  # the pick's handoff variants, appended to the same evaluation
                cfg = replace(cfg, policies=(*cfg.policies, *added))
                evaluate(sid, sub, cfg, True, False)
                doc = selection_document(sub, sid, models=config.models, handoff=config.handoff)
            atomic_write(sub / SELECTION_FILE, (json.dumps(doc, indent=2) + "\n").encode())
            docs[sid] = doc
    return docs
