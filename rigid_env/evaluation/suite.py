"""The benchmark suite: every reference policy on every scenario, and a leaderboard.

``rigid-env suite --out results/suite`` runs one :func:`~rigid_env.evaluation.run_evaluation` per
scenario of :data:`rigid_env.SCENARIOS` (into ``<out>/<scenario>/``, with its records, summary
and figures; resumable and parallel like ``rigid-env evaluate``), then writes the leaderboard:

* ``leaderboard.json``: per scenario and policy, T80, the success rate at 60 s, the final RMSE,
  the mean decision time (each with its 95 % interval) and the normalised score
  ``(T80_random - T80) / (T80_random - T80_oracle)`` (1 = the oracle, 0 = random flight);
* ``README.md``: the same as tables, with the commands;
* ``overview.md``: one row per scenario (:func:`overview_table`: the oracle, the learned entry,
  the best planner, random, the final RMSE beside FIM's, the paired difference and the
  headroom, the best planner's T80 minus the oracle's: :func:`oracle_vs_planner`), the table
  that the project README shows;
* ``scores.png``: the normalised scores, one group of bars per scenario.

The policies are the references (:data:`REFERENCE_POLICIES`: the cheating ``oracle``, ``random``,
``straight``, ``fim``, ``rsv`` and its unit-row and sparse-edge variants) and every trained model
found under ``<models>/<scenario>/<run>/model.zip`` (as ``ppo-<run>``) and MAPPO/IPPO runs
under ``<models>/<scenario>/<run>/model.pt`` (as ``marl-<run>``).

The learned entry: per scenario, the leaderboard compares one learned run with the best planner
(:func:`best_learned_vs_planner`). With ``--selection`` (the folder of ``rigid-env select``,
:mod:`~rigid_env.evaluation.selection`) it is the run picked on validation episodes (base seed
:data:`~rigid_env.evaluation.config.VALIDATION_BASE_SEED`, never the leaderboard's); without, the
best run on the leaderboard's own episodes, which favours it (``"picked_on"`` says which). A
selection made with ``--handoff`` also holds handoff variants of its pick
(``<run>+<planner>``: the run searches, the planner refines once the estimate is confident,
:mod:`rigid_env.agents.handoff`); the suite evaluates those beside the runs
(:func:`selection_variants`), and the pick may be one of them. Each
scenario's ``methods`` give every method's (a run label without its ``-s<seed>``) T80 per seed,
with the mean and spread over its seeds. The episode sets: the leaderboard's base seed
:data:`~rigid_env.evaluation.config.LEADERBOARD_BASE_SEED` (0), the held-out check's
:data:`~rigid_env.evaluation.config.HELDOUT_BASE_SEED` (1), the validation's (2).

Score intervals: a paired percentile bootstrap over episodes (the episodes are common random
numbers: episode ``e`` has the same target and noise for every policy), resampling the same
episodes for the policy, random and the oracle, matched by episode and seed. A policy whose
episodes failed is scored on those it completed and listed in ``failed_episodes`` (the CLI
exits 1); the others keep all theirs. For the score, a T80 that is not reached within the
horizon counts as the horizon plus one epoch (the score stays finite and ordered); the tables
print such a T80 as ``> horizon``. The score and its interval are given together or not at all
(:data:`MIN_DEFINED_RESAMPLES`).

The folder: ``suite.json`` (the options, ``"tool": "rigid-env suite"``) marks it; the suite
writes only into an empty folder or its own (:func:`rigid_env.fileio.check_owner`), checks
every option, policy and model before it writes a file, and ``--resume`` continues with the
stored options (:func:`resume_config`; ``--selection`` may change, as it changes the
leaderboard and no stored episode: its handoff variants are appended and only they run; and
``--episodes`` may grow, never shrink: episode ``e`` has the seed ``episode_seed(base_seed, e)``
whatever their number, so only the added episodes run and the stored ones are kept).
"""

from __future__ import annotations

import csv
import dataclasses
import gzip
import json
import math
import numbers
import re
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from rigid_env.envs.scenarios import SCENARIOS, scenario_slug
from rigid_env.evaluation.config import (
    HELDOUT_BASE_SEED,
    LEADERBOARD_BASE_SEED,
    MAX_EPISODES,
    EvaluationConfig,
    episode_seed,
)
from rigid_env.evaluation.metrics import censored_quantile, first_time_at_least
from rigid_env.evaluation.orchestrate import check_policies, check_workers, run_evaluation
from rigid_env.evaluation.policies import LEARNED_POLICIES, PolicySpec
from rigid_env.fileio import TOOL_KEY, FolderLock, atomic_write, check_owner

__all__ = [
    "OVERVIEW_FILE",
    "REFERENCE_POLICIES",
    "SELECTION_FILE",
    "SuiteConfig",
    "best_learned_vs_planner",
    "build_leaderboard",
    "capped_t80s",
    "grown_episodes",
    "handoff_variant",
    "method_of",
    "method_stats",
    "model_policies",
    "oracle_vs_planner",
    "overview_table",
    "read_selection",
    "resume_config",
    "run_suite",
    "selection_variants",
    "stored_labels",
    "variants_of",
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
TOOL = "rigid-env suite"
"""The ``"tool"`` entry of ``suite.json`` (:func:`rigid_env.fileio.check_owner`)."""
MIN_DEFINED_RESAMPLES = 0.95
"""The score and its interval are shown only together: when the score is defined on the
episodes (random slower than the oracle) and on at least this fraction of the bootstrap
resamples (else a 95 % percentile interval cannot be told; with few episodes random and the
oracle often tie)."""
RESUMABLE_OPTIONS = ("selection",)
"""The options that ``--resume`` may change: they change the leaderboard, not a stored
episode (a selection's handoff variants, :func:`selection_variants`, are policies appended to
their scenario's evaluation: only their episodes run)."""
SELECTION_FILE = "selection.json"
"""Each scenario's pick in a ``rigid-env select`` folder: ``<selection>/<scenario slug>/``."""
_SEED_SUFFIX = re.compile(r"-s\d+(?=(\+[A-Za-z0-9_.-]+)?$)")
HANDOFF_SEP = "+"
"""A handoff variant's label: its run's label, this, and the planner (``marl-mappo-s0+fim``)."""


def model_policies(models: str | Path, scenario_id: str) -> tuple[PolicySpec, ...]:
    """The trained runs of one scenario: ``<models>/<slug>/<run>/model.zip`` as ``ppo-<run>``,
    then ``<models>/<slug>/<run>/model.pt`` (MAPPO/IPPO, extra ``marl``) as ``marl-<run>``."""
    folder = Path(models) / scenario_slug(scenario_id)
    specs = []
    for model in sorted(folder.glob("*/model.zip")):
        # built, not parsed: a run folder may be named lr=3e-4, a,b or v1:final
        specs.append(
            PolicySpec(
                name="ppo",
                options=(("path", str(model)),),
                label=f"ppo-{model.parent.name}",
            )
        )
    for model in sorted(folder.glob("*/model.pt")):  # MAPPO/IPPO runs (extra marl)
        specs.append(
            PolicySpec(
                name="marl",
                options=(("path", str(model.parent)),),
                label=f"marl-{model.parent.name}",
            )
        )
    return tuple(specs)


def handoff_variant(spec: PolicySpec, planner: str) -> PolicySpec:
    """The learned run ``spec`` handing its episodes to ``planner`` once the estimate is
    confident (:mod:`rigid_env.agents.handoff`), labelled ``<spec.label>+<planner>``.

    >>> run = PolicySpec("marl", (("path", "runs/mappo-s0"),), "marl-mappo-s0")
    >>> v = handoff_variant(run, "fim")
    >>> v.label, dict(v.options)["handoff"]
    ('marl-mappo-s0+fim', 'fim')
    """
    if spec.name not in LEARNED_POLICIES:
        raise ValueError(f"a handoff variant needs a learned run (ppo, marl), got {spec.label!r}")
    if "handoff" in dict(spec.options):
        raise ValueError(f"{spec.label!r} hands off already; a variant would hand off twice")
    return PolicySpec(
        name=spec.name,
        options=(*spec.options, ("handoff", planner)),
        label=f"{spec.label}{HANDOFF_SEP}{planner}",
    )


def variants_of(
    specs: Sequence[PolicySpec], pairs: Iterable[tuple[object, object]]
) -> tuple[PolicySpec, ...]:
    """The handoff variants named by ``pairs`` of (run label, planner), built on the runs of
    ``specs``; a pair whose run is not in ``specs`` (or is not a pair of strings) is skipped."""
    by_label = {s.label: s for s in specs}
    return tuple(
        handoff_variant(by_label[of], planner)
        for of, planner in pairs
        if isinstance(of, str) and isinstance(planner, str) and of in by_label
    )


def selection_variants(
    selection: str | Path, scenario_id: str, specs: Sequence[PolicySpec]
) -> tuple[PolicySpec, ...]:
    """The handoff variants that ``rigid-env select --handoff`` evaluated for one scenario (the
    runs of its ``selection.json`` with a ``handoff``), built on the runs of ``specs`` they
    vary. Empty without a selection file; an unreadable file or a variant of a run not in
    ``specs`` is left to :func:`read_selection`, which refuses it naming the file."""
    path = Path(selection) / scenario_slug(scenario_id) / SELECTION_FILE
    try:
        runs = json.loads(path.read_bytes())["runs"]
        pairs = [(r["of"], r["handoff"]) for r in runs.values() if r.get("handoff")]
    except (OSError, ValueError, KeyError, TypeError, AttributeError, UnicodeDecodeError):
        return ()
    return variants_of(specs, pairs)


def method_of(label: str) -> str:
    """The method of a run: its label without its ``-s<digits>`` (its training seed), which
    ends the label or comes before a handoff variant's ``+<planner>``.

    >>> method_of("ppo-central-sparse-s2"), method_of("marl-mappo-s10"), method_of("fim")
    ('ppo-central-sparse', 'marl-mappo', 'fim')
    >>> method_of("marl-mappo-sparse-s1+fim")
    'marl-mappo-sparse+fim'
    """
    return _SEED_SUFFIX.sub("", label)


def method_stats(t80: Mapping[str, float]) -> dict[str, dict[str, Any]]:
    """Per method (:func:`method_of`), its runs' T80 and their mean, spread, min and max.

    ``t80`` holds one T80 per run (a T80 not reached counting as the horizon plus one epoch,
    as for the score). The spread is the sample standard deviation over the runs (``ddof=1``;
    None for a method of one run).

    >>> m = method_stats({"ppo-a-s0": 40.0, "ppo-a-s1": 44.0, "ppo-b-s0": 50.0})
    >>> m["ppo-a"]["mean_t80_s"], round(m["ppo-a"]["std_t80_s"], 3), m["ppo-b"]["std_t80_s"]
    (42.0, 2.828, None)
    """
    groups: dict[str, list[str]] = {}
    for label in sorted(t80):
        groups.setdefault(method_of(label), []).append(label)
    out: dict[str, dict[str, Any]] = {}
    for method, runs in groups.items():
        v = np.array([t80[r] for r in runs], dtype=np.float64)
        out[method] = {
            "runs": runs,
            "t80_s": {r: float(t80[r]) for r in runs},
            "mean_t80_s": float(v.mean()),
            "std_t80_s": float(v.std(ddof=1)) if v.size > 1 else None,
            "min_t80_s": float(v.min()),
            "max_t80_s": float(v.max()),
        }
    return out


@dataclass(frozen=True)
class SuiteConfig:
    """What the suite runs."""

    scenarios: tuple[str, ...] = tuple(SCENARIOS)
    """scenario ids (default: all of :data:`rigid_env.SCENARIOS`)"""
    policies: tuple[str, ...] = REFERENCE_POLICIES
    """the reference policies (``--policy`` forms), run on every scenario"""
    models: str | None = None
    """folder of trained models ``<models>/<scenario slug>/<run>/model.zip`` (None: none)"""
    selection: str | None = None
    """folder of ``rigid-env select``: each scenario's learned entry is the run it picked on
    validation episodes (None, or a scenario without a pick: the best run on these episodes)"""
    episodes: int = 250
    """episodes per policy and scenario"""
    base_seed: int = LEADERBOARD_BASE_SEED
    """episode e of every scenario uses episode_seed(base_seed, e)"""
    bootstrap_samples: int = 2000
    """resamples of the score intervals"""
    extra: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """further policies per scenario id (``--policy`` forms)"""

    def __post_init__(self) -> None:
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        object.__setattr__(self, "policies", tuple(self.policies))
        object.__setattr__(self, "extra", {k: tuple(v) for k, v in self.extra.items()})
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
        for name, lo, hi in (("episodes", 1, MAX_EPISODES), ("bootstrap_samples", 1, None)):
            v = getattr(self, name)
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral):
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
            if int(v) < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
            if hi is not None and int(v) > hi:
                raise ValueError(f"{name} must be <= {hi:,}, got {v!r}")
            object.__setattr__(self, name, int(v))  # numpy integers too, stored as int

    def scenario_policies(self, scenario_id: str) -> tuple[PolicySpec, ...]:
        """The policies of one scenario: the references, its extra ones, its trained models."""
        specs = [PolicySpec.parse(p) for p in self.policies]
        specs += [PolicySpec.parse(p) for p in self.extra.get(scenario_id, ())]
        if self.models is not None:
            specs += model_policies(self.models, scenario_id)
        return tuple(specs)

    def to_json(self) -> dict[str, Any]:
        return {
            "scenarios": list(self.scenarios),
            "policies": list(self.policies),
            "models": self.models,
            "selection": self.selection,
            "episodes": self.episodes,
            "base_seed": self.base_seed,
            "bootstrap_samples": self.bootstrap_samples,
            "extra": {k: list(v) for k, v in self.extra.items()},
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> SuiteConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown entries {unknown}")
        return cls(**d)


def _read_suite(out: Path) -> SuiteConfig:
    """The suite stored in ``out/suite.json`` (``ValueError`` naming the file if unreadable)."""
    path = out / "suite.json"
    try:
        doc = json.loads(path.read_bytes())
        cfg = {k: v for k, v in doc.items() if k not in (TOOL_KEY, "command")}
        return SuiteConfig.from_json(cfg)
    except (ValueError, TypeError, AttributeError, UnicodeDecodeError) as exc:
        raise ValueError(
            f"--resume: {path} is not the suite.json of a suite ({type(exc).__name__}: {exc}); "
            f"use --force to start over in {str(out)!r}"
        ) from exc


def resume_config(out: str | Path, **given: Any) -> SuiteConfig:
    """``suite --resume``: the stored suite, refused when ``given`` changes one of its options.

    ``given`` holds only the options the user gave (``SuiteConfig`` fields). Stored dotted-path
    factories run only when ``policies`` names them again. ``selection`` may change: it
    changes which run the leaderboard compares, no episode (:data:`RESUMABLE_OPTIONS`);
    ``scenarios`` may add scenarios (:func:`appended_scenarios`), not drop one; ``episodes``
    may add episodes (:func:`grown_episodes`), not drop one.
    """
    out = Path(out)
    _check_resumable(out)
    stored = _read_suite(out)
    if "scenarios" in given:
        scenarios = appended_scenarios(stored.scenarios, given.pop("scenarios"), out, "suite")
        stored = replace(stored, scenarios=scenarios)
    if "episodes" in given:
        stored = replace(
            stored, episodes=grown_episodes(stored.episodes, given.pop("episodes"), out)
        )
    changed = [
        k for k, v in given.items() if k not in RESUMABLE_OPTIONS and getattr(stored, k) != v
    ]
    if changed:
        flag = {"scenarios": "--scenario", "policies": "--policy", "base_seed": "--seed"}
        flags = ", ".join(flag.get(k, "--" + k) for k in changed)
        raise ValueError(
            f"--resume: {flags} differ from the suite stored in {str(out)!r} "
            f"({', '.join(f'{k}={getattr(stored, k)!r}' for k in changed)}); resume without "
            "them, or use a new --out"
        )
    if "policies" not in given:
        _refuse_stored_factories(stored, out)
    return replace(stored, **{k: v for k, v in given.items() if k in RESUMABLE_OPTIONS})


def grown_episodes(stored: int, given: Any, out: Path) -> int:
    """``--resume --episodes``: ``given`` when it is no fewer than the ``stored`` episodes per
    policy and scenario (only the added episodes run; the evaluations' ``orchestrate.growth``),
    else ``ValueError`` naming the option and both values (the stored episodes beyond would be
    left over)."""
    if isinstance(given, bool) or not isinstance(given, int):
        raise TypeError(f"--episodes must be an integer, got {given!r}")
    if given < stored:
        raise ValueError(
            f"--resume: the suite stored in {str(out)!r} has {stored} episodes per policy and "
            f"scenario; --episodes may add episodes on --resume, not drop them (got {given})"
        )
    return given


def appended_scenarios(
    stored: Sequence[str], given: Sequence[str], out: Path, noun: str
) -> tuple[str, ...]:
    """``--resume --scenario``: the stored scenarios, then the given ones not stored (a scenario
    registered since: its evaluation starts, the stored ones' continue).

    Every stored scenario must be given again (dropping one is refused, naming it): a resumed
    run may grow, never lose results. ``noun`` names the run in the message.
    """
    dropped = [sid for sid in stored if sid not in given]
    if dropped:
        raise ValueError(
            f"--resume: the {noun} stored in {str(out)!r} holds {dropped} too; --scenario may "
            f"add scenarios on --resume, not drop them (got {list(given)})"
        )
    return (*stored, *(sid for sid in given if sid not in stored))


def _refuse_stored_factories(config: SuiteConfig, out: Path) -> None:
    texts = [*config.policies, *(p for v in config.extra.values() for p in v)]
    dotted = [t for t in texts if PolicySpec.parse(t).dotted]
    if dotted:
        raise ValueError(
            f"--resume: {out / 'suite.json'} names the factories {dotted}, which run code: "
            "they run only when given on the command line again (resume with "
            + " ".join(f"--policy {t}" for t in dotted)
            + " if you trust them)"
        )


def _check_resumable(out: Path, marker: str = "suite.json", noun: str = "suite") -> None:
    """``--resume`` of a folder without ``marker`` (a mistyped ``--out``) is refused."""
    if not (out / marker).is_file():
        what = "does not exist" if not out.exists() else f"has no {marker} of an earlier {noun}"
        raise ValueError(
            f"--resume: nothing to resume in {str(out)!r}: it {what} (check --out, or drop "
            f"--resume to start a new {noun})"
        )


def _open_folder(
    out: Path, *, resume: bool, force: bool, tool: str, marker: str, noun: str, held: str
) -> None:
    """The checks before a suite-like tool (the suite, ``select``) writes into ``out``: a
    folder of that tool only; ``resume`` needs its ``marker``; without ``resume`` or ``force``
    an earlier run (``held``) is refused."""
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"output path {str(out)!r} exists and is not a folder")
    # only the tool's own folder: it writes README.md, a name that users' folders hold too
    check_owner(out, tool, foreign_files=False)
    if resume:
        _check_resumable(out, marker, noun)
    elif not force and (out / marker).exists():
        raise FileExistsError(
            f"{out} holds {held}: continue it with --resume or replace it with --force"
        )


def _scenario_plan(
    sid: str,
    policies: tuple[PolicySpec, ...],
    sub: Path,
    *,
    episodes: int,
    base_seed: int,
    bootstrap_samples: int,
    resume: bool,
) -> EvaluationConfig:
    """One scenario's evaluation (its registered config and estimator, no timing episodes),
    with a resumed folder's stored policy order (policies added since are appended) and every
    policy checked before any file is written."""
    cfg = EvaluationConfig(
        policies=policies,
        episodes=episodes,
        base_seed=base_seed,
        timing_episodes=0,
        scenario=SCENARIOS[sid].config(),
        estimator=SCENARIOS[sid].estimator_config(),
        bootstrap_samples=bootstrap_samples,
    )
    if resume and (sub / "config.json").exists():
        cfg = _stored_order(cfg, sub)  # runs trained since: appended, only they run
    try:
        check_policies(cfg)  # a bad --policy or a model that cannot run: refused here
    except ValueError as exc:
        raise ValueError(f"{sid}: {exc}") from exc
    return cfg


def _evaluate_scenario(
    sid: str,
    sub: Path,
    cfg: EvaluationConfig,
    *,
    tool: str,
    workers: int,
    backend: str,
    ray_address: str | None,
    resume: bool,
    force: bool,
    progress: bool,
    command: Sequence[str] | None,
    stream: TextIO | None,
) -> None:
    """Run (or resume, or start within a resumed run) one scenario's evaluation into ``sub``."""
    started = (sub / "config.json").exists()
    print(f"{tool}: {sid} -> {sub}", file=stream if stream is not None else sys.stderr)
    run_evaluation(
        cfg,
        sub,
        workers=workers,
        backend=backend,  # type: ignore[arg-type]
        ray_address=ray_address,
        resume=resume and started,
        force=force or (resume and not started and sub.exists()),
        progress=progress,
        command=command,
        stream=stream,
    )


def _check_models(config: SuiteConfig) -> None:
    if config.models is not None and not Path(config.models).is_dir():
        what = "is not a folder" if Path(config.models).exists() else "does not exist"
        raise FileNotFoundError(
            f"--models {config.models!r} {what} (a folder of <scenario>/<run>/model.zip)"
        )
    if config.selection is not None and not Path(config.selection).is_dir():
        what = "is not a folder" if Path(config.selection).exists() else "does not exist"
        raise FileNotFoundError(
            f"--selection {config.selection!r} {what} (a folder of rigid-env select, with "
            f"<scenario>/{SELECTION_FILE})"
        )


def read_selection(
    selection: str | Path,
    scenario_id: str,
    *,
    base_seed: int | None,
    seeds: Iterable[int],
    runs: Iterable[str],
) -> dict[str, Any] | None:
    """The pick of ``rigid-env select`` for one scenario, checked against the leaderboard's.

    Reads ``<selection>/<scenario slug>/selection.json`` (None when the scenario has none) and
    refuses it, naming the file, when it was made on the leaderboard's base seed
    ``base_seed`` (None: unknown) or the held-out check's (:data:`~rigid_env.evaluation.config.
    HELDOUT_BASE_SEED`), when one of its validation episodes' seeds is one of the
    leaderboard's ``seeds``, or when its runs are not the leaderboard's learned ``runs`` of
    the scenario (a pick among other runs is no pick of these).

    Raises
    ------
    ValueError
        An unreadable ``selection.json`` or one refused for the reasons above.
    """
    path = Path(selection) / scenario_slug(scenario_id) / SELECTION_FILE
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_bytes())
        sel_seed, sel_episodes = doc["base_seed"], doc["episodes"]
        picked, sel_runs = doc["picked"], doc["runs"]
        if not (isinstance(sel_seed, int) and isinstance(sel_episodes, int)):
            raise TypeError(f"base_seed and episodes must be integers, got {sel_seed!r}")
        if sel_seed < 0 or not 1 <= sel_episodes <= MAX_EPISODES:
            raise ValueError(f"base_seed {sel_seed} or episodes {sel_episodes} out of range")
        if not (isinstance(sel_runs, dict) and isinstance(doc["methods"], dict)):
            raise TypeError("runs and methods must be objects")
    except (OSError, ValueError, TypeError, KeyError, UnicodeDecodeError) as exc:
        raise ValueError(
            f"--selection: {path} is not the {SELECTION_FILE} of rigid-env select "
            f"({type(exc).__name__}: {exc})"
        ) from exc
    for seed, what in ((base_seed, "the leaderboard's"), (HELDOUT_BASE_SEED, "the held-out's")):
        if sel_seed == seed:
            raise ValueError(
                f"--selection: {path} was made on base seed {sel_seed}, {what} base seed: a "
                f"run picked on the episodes that score it is favoured by them; run "
                "rigid-env select with its own (validation) base seed"
            )
    shared = sorted({episode_seed(sel_seed, e) for e in range(sel_episodes)} & set(seeds))
    if shared:
        raise ValueError(
            f"--selection: {path}: {len(shared)} of its validation episodes have the seeds of "
            f"leaderboard episodes ({shared[:5]}); the pick must use no leaderboard episode"
        )
    if picked not in sel_runs:
        raise ValueError(f"--selection: {path} picks {picked!r}, which is none of its runs")
    if set(sel_runs) != set(runs):
        raise ValueError(
            f"--selection: {path} picked among the runs {sorted(sel_runs)}, but the leaderboard "
            f"of {scenario_id} has the learned runs {sorted(runs)}; run rigid-env select on the "
            "suite's --models"
        )
    return dict(doc)


def run_suite(
    config: SuiteConfig | None,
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
) -> dict[str, Any]:
    """Evaluate every policy on every scenario into ``out``, then write the leaderboard.

    ``resume`` continues each scenario's evaluation from its episode files (a scenario not yet
    started starts) with the stored options (``config`` None: as stored; else it must equal
    the stored one, but for :data:`RESUMABLE_OPTIONS`); ``force`` replaces an earlier suite
    (only its own files). Every option, policy, model and selection is checked before a file
    is written, so a refused start leaves nothing behind. Returns the leaderboard (as written
    to ``leaderboard.json``); its ``failed_episodes`` lists the episodes that did not run
    (their policies' numbers use their complete episodes only).

    Raises
    ------
    ValueError
        A bad option or policy; a selection refused by :func:`read_selection`; ``resume``
        with nothing to resume or with other options.
    FileExistsError
        ``out`` holds a suite and neither ``resume`` nor ``force`` is set, or it holds files
        that the suite did not write (a train run, an evaluation, the user's own files).
    FileNotFoundError
        ``config.models`` or ``config.selection`` is not a folder.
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
        marker="suite.json",
        noun="suite",
        held="a suite run",
    )
    with FolderLock(out, _LOCK_NAME, what="rigid-env suite"):
        if resume:
            stored = _read_suite(out)
            if config is None:
                _refuse_stored_factories(stored, out)
                config = stored
            elif config != replace(
                stored,
                selection=config.selection,
                scenarios=appended_scenarios(stored.scenarios, config.scenarios, out, "suite"),
                episodes=grown_episodes(stored.episodes, config.episodes, out),
            ):
                diff = [
                    f.name
                    for f in fields(SuiteConfig)
                    if getattr(config, f.name) != getattr(stored, f.name)
                    and f.name not in RESUMABLE_OPTIONS
                ]
                raise ValueError(
                    f"--resume: the options differ from the suite stored in {str(out)!r} in "
                    f"{', '.join(diff)}; resume without them or use a new --out"
                )
        if config is None:
            config = SuiteConfig()
        _check_models(config)
        plans = []
        for sid in config.scenarios:
            sub = out / scenario_slug(sid)
            specs = config.scenario_policies(sid)
            if config.selection is not None:  # the handoff variants the selection evaluated
                specs += selection_variants(config.selection, sid, specs)
            cfg = _scenario_plan(
                sid,
                specs,
                sub,
                episodes=config.episodes,
                base_seed=config.base_seed,
                bootstrap_samples=config.bootstrap_samples,
                resume=resume,
            )
            if config.selection is not None:  # a pick on the wrong episodes: refused here too
                read_selection(
                    config.selection,
                    sid,
                    base_seed=config.base_seed,
                    seeds=cfg.seeds(),
                    runs=[p.label for p in cfg.policies if p.name in LEARNED_POLICIES],
                )
            plans.append((sid, sub, cfg))
        meta = {
            TOOL_KEY: TOOL,
            **config.to_json(),
            "command": list(command) if command is not None else None,
        }
        _write_json(out / "suite.json", meta)
        for sid, sub, cfg in plans:
            _evaluate_scenario(
                sid,
                sub,
                cfg,
                tool="suite",
                workers=n_workers,
                backend=backend,
                ray_address=ray_address,
                resume=resume,
                force=force,
                progress=progress,
                command=command,
                stream=stream,
            )
        board = build_leaderboard(
            out, config.scenarios, samples=config.bootstrap_samples, selection=config.selection
        )
    return board


def stored_labels(sub: Path) -> list[str] | None:
    """The policy labels of the evaluation stored in ``sub`` (None: none readable there)."""
    try:
        stored = json.loads((sub / "config.json").read_text())["experiment"]["policies"]
        return [PolicySpec.from_json(p).label for p in stored]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _stored_order(cfg: EvaluationConfig, sub: Path) -> EvaluationConfig:
    """``cfg`` with the policies of the scenario's stored evaluation first, in their stored
    order, and the others (models trained since) after them: a resumed suite then evaluates
    only the new models (:func:`~rigid_env.evaluation.orchestrate.added_policies`). A stored
    policy that is gone (a model removed) leaves the order as it is, and the evaluation's
    resume refuses the changed set."""
    labels = stored_labels(sub)
    if labels is None:
        return cfg
    by_label = {p.label: p for p in cfg.policies}
    if not all(lb in by_label for lb in labels):
        return cfg
    first = [by_label[lb] for lb in labels]
    rest = [p for p in cfg.policies if p.label not in set(labels)]
    return dataclasses.replace(cfg, policies=(*first, *rest))


# --------------------------------------------------------------------------- the leaderboard

_Episode = tuple[int, int]
"""An episode of a scenario: its index and its seed (the same for every policy)."""


def _success_curves(records: Path) -> tuple[dict[str, dict[_Episode, np.ndarray]], float]:
    """Per policy and episode, ``success`` per epoch (a bool array); and the epoch length [s]."""
    rows: dict[str, dict[_Episode, list[tuple[int, int]]]] = {}
    epoch_s = 1.0
    with gzip.open(records, "rt", newline="") as f:
        reader = csv.DictReader(f)
        for r in reader:
            key = (int(r["episode"]), int(r["seed"]))
            t = int(r["epoch"])
            rows.setdefault(r["policy"], {}).setdefault(key, []).append((t, int(r["success"])))
            if t == 1:
                epoch_s = float(r["time_s"])
    out: dict[str, dict[_Episode, np.ndarray]] = {}
    for pol, eps in rows.items():
        out[pol] = {k: np.asarray([s for _, s in sorted(v)], dtype=bool) for k, v in eps.items()}
    return out, epoch_s


def _expected_episodes(
    folder: Path, traces: dict[str, dict[_Episode, np.ndarray]]
) -> list[_Episode]:
    """Every episode of the scenario's experiment (its ``config.json`` seeds), in order."""
    try:
        seeds = json.loads((folder / "config.json").read_bytes())["seeds"]
        return [(e, int(s)) for e, s in enumerate(seeds)]
    except (OSError, ValueError, KeyError, TypeError):  # no config.json: what the records hold
        return sorted({k for eps in traces.values() for k in eps})


def _t80(ok: np.ndarray, epoch_s: float, cap: float) -> float:
    t = first_time_at_least(ok.mean(axis=0), 0.8, epoch_s=epoch_s)
    return min(t, cap)


def _score(t: float, t_random: float, t_oracle: float) -> float:
    span = t_random - t_oracle
    return (t_random - t) / span if span > 0 else math.nan


class _PairedBootstrap:
    """T80s of every policy on the same episodes and on the same resamples of them.

    Episodes are matched by (index, seed), never by position: a policy whose episodes failed
    is compared on the episodes it completed, and the other policies keep all of theirs. One
    set of resamples per set of episodes (the first set asked for draws first: with no
    failure, that is every episode, and the draws are those of a run without this class).
    """

    def __init__(
        self,
        traces: dict[str, dict[_Episode, np.ndarray]],
        epoch_s: float,
        cap: float,
        samples: int,
        rng: np.random.Generator,
    ) -> None:
        self.traces, self.epoch_s, self.cap = traces, epoch_s, cap
        self.samples, self.rng = samples, rng
        self._cache: dict[tuple[_Episode, ...], dict[str, np.ndarray]] = {}

    def _matrix(self, policy: str, keys: tuple[_Episode, ...]) -> np.ndarray:
        return np.stack([self.traces[policy][k] for k in keys])

    def point(self, policy: str, keys: tuple[_Episode, ...]) -> float:
        return _t80(self._matrix(policy, keys), self.epoch_s, self.cap)

    def resamples(self, keys: tuple[_Episode, ...]) -> dict[str, np.ndarray]:
        """Per policy that ran all of ``keys``, its T80 on each resample of them."""
        if keys not in self._cache:
            n = len(keys)
            idx = self.rng.integers(0, n, size=(self.samples, n))
            self._cache[keys] = {
                p: np.array([_t80(ok[i], self.epoch_s, self.cap) for i in idx])
                for p in self.traces
                if all(k in self.traces[p] for k in keys)
                for ok in [self._matrix(p, keys)]
            }
        return self._cache[keys]


def capped_t80s(
    folder: str | Path, labels: Iterable[str], horizon_s: float
) -> tuple[dict[str, dict[_Episode, np.ndarray]], float, list[_Episode], dict[str, float]]:
    """Each policy's T80 on the episodes it completed, from an evaluation folder's records.

    A T80 not reached within the horizon counts as the horizon plus one epoch (the score's
    convention: finite and ordered). Returns the success traces, the epoch length [s], every
    episode of the experiment and the T80 per policy (none for a policy without an episode).
    """
    folder = Path(folder)
    traces, epoch_s = _success_curves(folder / "records.csv.gz")
    expected = _expected_episodes(folder, traces)
    cap = horizon_s + epoch_s  # T80 beyond the horizon, for the score
    t: dict[str, float] = {}
    for p in labels:
        keys = [k for k in expected if k in traces.get(p, {})]
        if keys:
            t[p] = _t80(np.stack([traces[p][k] for k in keys]), epoch_s, cap)
    return traces, epoch_s, expected, t


def _scenario_board(
    folder: Path,
    samples: int,
    seed: int = 0,
    *,
    selection: str | Path | None = None,
    scenario_id: str = "",
) -> dict[str, Any]:
    summary = json.loads((folder / "summary.json").read_text())
    horizon = float(summary["horizon_s"])
    labels = list(summary["policies"])
    traces, epoch_s, expected, t = capped_t80s(folder, labels, horizon)
    cap = horizon + epoch_s
    have = {p: [k for k in expected if k in traces.get(p, {})] for p in labels}
    anchors = set(have.get("random", [])) & set(have.get("oracle", []))
    # each policy's score pairs it with random and the oracle on the episodes all three ran
    paired = {p: tuple(k for k in have[p] if k in anchors) for p in labels}
    boot = _PairedBootstrap(traces, epoch_s, cap, samples, np.random.default_rng(seed))
    for keys in sorted(set(paired.values()), key=lambda k: (-len(k), k)):
        if keys:
            boot.resamples(keys)  # draw in a fixed order: the largest set first
    board: dict[str, Any] = {}
    failed: list[dict[str, Any]] = []
    for label, s in summary["policies"].items():
        keys = paired[label]
        score: float | None = None
        score_ci: list[float | None] = [None, None]
        note: str | None = None
        if keys:
            b = boot.resamples(keys)
            point = _score(*(boot.point(p, keys) for p in (label, "random", "oracle")))
            scores = np.array(
                [_score(*v) for v in zip(b[label], b["random"], b["oracle"], strict=True)]
            )
            finite = scores[np.isfinite(scores)]
            if not math.isfinite(point):
                note = f"undefined: random is not slower than the oracle on {len(keys)} episodes"
            elif finite.size < MIN_DEFINED_RESAMPLES * scores.size:
                note = (
                    f"undefined: random is not slower than the oracle in "
                    f"{scores.size - finite.size} of {scores.size} resamples (too few episodes)"
                )
            else:
                score = float(point)
                score_ci = [
                    _finite(censored_quantile(finite, 0.025)),
                    _finite(censored_quantile(finite, 0.975)),
                ]
        else:
            note = "undefined: no episode that this policy, random and the oracle all ran"
        missing = [k for k in expected if k not in set(have[label])]
        failed += [{"policy": label, "episode": e, "seed": sd} for e, sd in missing]
        at60 = (s.get("success_rate_at") or {}).get("60")
        board[label] = {
            "episodes": len(have[label]),
            "failed_seeds": [sd for _, sd in missing],
            "t80_s": s.get("t80_s"),
            "t80_ci_s": s.get("t80_ci_s"),
            "success_rate_60s": None if at60 is None else at60["rate"],
            "success_rate_60s_ci": None if at60 is None else at60["ci"],
            "final_rmse_m": s.get("final_rmse_m"),
            "final_rmse_ci_m": s.get("final_rmse_ci_m"),
            "mean_decision_time_s": s.get("mean_decision_time_s"),
            "mean_decision_time_ci_s": s.get("mean_decision_time_ci_s"),
            "score": score,
            "score_ci": score_ci,
            **({"score_note": note} if note else {}),
        }
    learned = {
        label for label, s in summary["policies"].items() if s.get("name") in LEARNED_POLICIES
    }
    for label, row in board.items():
        row["learned"] = label in learned
    at60 = {label: (row["success_rate_60s"] or 0.0) for label, row in board.items()}
    picked: dict[str, Any] | None = None
    if selection is not None:
        picked = read_selection(
            selection,
            scenario_id,
            base_seed=_base_seed(folder),
            seeds=[sd for _, sd in expected],
            runs=learned,
        )
    pick = _pick_best(t, learned, at60, picked=None if picked is None else picked["picked"])
    versus = None
    if pick is not None:
        lp, pp = pick
        common = tuple(k for k in have[lp] if k in set(have[pp]))
        versus = best_learned_vs_planner(
            t, boot.resamples(common), learned, at60, validation=picked
        )
    # after the comparison: a set of episodes not drawn yet would move the draws it uses
    headroom = oracle_vs_planner(t, learned, at60, boot, have)
    methods = method_stats({p: t[p] for p in learned if p in t})
    for name, m in methods.items():
        val = None if picked is None else picked["methods"].get(name)
        m["validation_mean_t80_s"] = None if val is None else val.get("mean_t80_s")
        m["validation_std_t80_s"] = None if val is None else val.get("std_t80_s")
    return {
        "horizon_s": horizon,
        "episodes": summary["episodes_per_policy"],
        "t80_oracle_s": t.get("oracle"),
        "t80_random_s": t.get("random"),
        "policies": board,
        "failed_episodes": failed,
        "best_learned_vs_planner": versus,
        "oracle_vs_planner": headroom,
        "methods": methods,
    }


def _base_seed(folder: Path) -> int | None:
    """The base seed of an evaluation folder's experiment (its ``config.json``; None without)."""
    try:
        return int(json.loads((folder / "config.json").read_bytes())["experiment"]["base_seed"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _best_by_t80(
    labels: Iterable[str], t80: Mapping[str, float], success_60s: Mapping[str, float]
) -> str:
    """The best of ``labels``: the lowest T80, ties broken by the higher success rate at 60 s,
    then the label (the rule of the leaderboard's comparison and of ``rigid-env select``)."""
    return min(labels, key=lambda p: (t80[p], -success_60s.get(p, 0.0), p))


def oracle_vs_planner(
    t80: Mapping[str, float],
    learned: set[str],
    success_60s: Mapping[str, float],
    boot: _PairedBootstrap,
    have: Mapping[str, Sequence[_Episode]],
) -> dict[str, Any] | None:
    """The headroom: the best planner's T80 minus the cheating oracle's, on their common
    episodes, with the 95 % paired-bootstrap interval (the resamples of ``boot``).

    The oracle flies straight at the true target, so a policy ahead of the best planner by more
    than this is ahead of flying straight in; where the interval reaches 0 or below, "ahead of
    the best planner with the interval above 0" asks a policy to beat the oracle. None without
    the oracle or a planner (the planners of :func:`best_learned_vs_planner`).
    """
    planners = [p for p in t80 if p not in learned and p != "oracle"]
    if "oracle" not in t80 or not planners:
        return None
    pp = _best_by_t80(planners, t80, success_60s)
    ran = set(have[pp])
    b = boot.resamples(tuple(k for k in have["oracle"] if k in ran))
    return {
        "planner": pp,
        "t80_oracle_s": t80["oracle"],
        "t80_planner_s": t80[pp],
        "difference_s": float(t80[pp] - t80["oracle"]),
        "difference_ci_s": _paired_interval(b[pp], b["oracle"]),
    }


def _pick_best(
    t80: dict[str, float],
    learned: set[str],
    success_60s: dict[str, float],
    *,
    picked: str | None = None,
) -> tuple[str, str] | None:
    """The best learned policy (``picked``, if given) and the best planner (see
    :func:`best_learned_vs_planner`)."""
    planners = [p for p in t80 if p not in learned and p != "oracle"]
    runs = [p for p in t80 if p in learned]
    if not planners or not runs or (picked is not None and picked not in runs):
        return None
    learned_pick = picked if picked is not None else _best_by_t80(runs, t80, success_60s)
    return learned_pick, _best_by_t80(planners, t80, success_60s)


def best_learned_vs_planner(
    t80: dict[str, float],
    boot_t80: dict[str, np.ndarray],
    learned: set[str],
    success_60s: dict[str, float],
    *,
    validation: Mapping[str, Any] | None = None,
) -> dict[str, Any] | None:
    """The best learned policy against the best planner, on the same episodes.

    "Best": the lowest T80, ties broken by the higher success rate at 60 s, then the label.
    Planners: every policy that is neither learned nor the oracle (the baselines, random and
    straight among them). The difference is the planner's T80 minus the learned one's (> 0:
    the learned policy is faster), with the 95 % percentile interval of that difference over
    the paired bootstrap resamples ``boot_t80`` (each resample draws the same episodes for
    every policy). Picking the best of several learned runs on the same episodes favours it,
    so ``learned_runs`` says how many it was picked from, and ``picked_on`` where:
    ``"leaderboard"`` (these episodes), or, with ``validation`` (a ``rigid-env select``
    pick, :func:`read_selection`), ``"validation"``: the learned run is the one picked there
    (with its ``validation_base_seed`` and ``validation_episodes``), whatever its T80 here.
    None without a learned policy or a planner (or when the picked run has no episode here).

    >>> b = {"ppo-a": np.array([40.0, 44.0]), "fim": np.array([50.0, 52.0])}
    >>> r = best_learned_vs_planner({"ppo-a": 42.0, "fim": 51.0}, b, {"ppo-a"}, {})
    >>> r["difference_s"], r["difference_ci_s"], r["picked_on"]
    (9.0, [8.05, 9.95], 'leaderboard')
    """
    picked = None if validation is None else str(validation["picked"])
    pick = _pick_best(t80, learned, success_60s, picked=picked)
    if pick is None:
        return None
    lp, pp = pick
    runs = [p for p in t80 if p in learned]
    return {
        "learned": lp,
        "planner": pp,
        "learned_runs": len(runs),
        "picked_on": "leaderboard" if validation is None else "validation",
        "validation_base_seed": None if validation is None else validation["base_seed"],
        "validation_episodes": None if validation is None else validation["episodes"],
        "t80_learned_s": t80[lp],
        "t80_planner_s": t80[pp],
        "difference_s": float(t80[pp] - t80[lp]),
        "difference_ci_s": _paired_interval(boot_t80[pp], boot_t80[lp]),
    }


def _paired_interval(slow: Any, fast: Any) -> list[float]:
    """The 95 % percentile interval of ``slow - fast`` over paired bootstrap resamples (each
    resample's T80s of the two policies on the same episodes)."""
    diff = np.asarray(slow, dtype=np.float64) - np.asarray(fast, dtype=np.float64)
    return [float(np.quantile(diff, 0.025)), float(np.quantile(diff, 0.975))]


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def build_leaderboard(
    out: str | Path,
    scenarios: Sequence[str],
    *,
    samples: int = 2000,
    selection: str | Path | None = None,
) -> dict[str, Any]:
    """Read each scenario's evaluation in ``out``; write leaderboard.json, README.md, scores.png.

    ``selection``: a ``rigid-env select`` folder; a scenario with a pick in it compares that
    run with the best planner (:func:`read_selection` checks the pick first).
    """
    out = Path(out)
    board: dict[str, Any] = {
        "score": "(T80_random - T80) / (T80_random - T80_oracle): 1 = the oracle, 0 = random",
        "intervals": "95 %: Wilson (rates), percentile bootstrap over episodes (the rest; the "
        "score's pairs the episodes of the policy, random and the oracle, matched by seed)",
        "scenarios": {},
        "failed_episodes": [],
    }
    for sid in scenarios:
        entry = _scenario_board(
            out / scenario_slug(sid), samples, selection=selection, scenario_id=sid
        )
        entry["title"] = SCENARIOS[sid].title
        entry["tests"] = SCENARIOS[sid].tests
        board["scenarios"][sid] = entry
        board["failed_episodes"] += [{"scenario": sid, **f} for f in entry["failed_episodes"]]
    _write_json(out / "leaderboard.json", board)
    atomic_write(out / "README.md", _markdown(board, out).encode())
    atomic_write(out / OVERVIEW_FILE, (overview_table(board) + "\n").encode())
    _plot(board, out / "scores.png")
    return board


OVERVIEW_FILE = "overview.md"
"""The one-table summary of :func:`overview_table` (the project README shows it)."""


def _learned_entry(sc: Mapping[str, Any]) -> str | None:
    """A scenario's learned entry: the comparison's learned run (picked on validation where a
    selection was given), else the learned run of the best score; None without one."""
    cmp = sc.get("best_learned_vs_planner")
    if cmp is not None:
        return str(cmp["learned"])
    runs = [
        (k, v) for k, v in sc["policies"].items() if _is_learned(k, v) and v["score"] is not None
    ]
    return max(runs, key=lambda kv: kv[1]["score"])[0] if runs else None


def overview_table(board: Mapping[str, Any]) -> str:
    """One row per scenario: T80 [s] (normalised score) of the oracle, the learned entry, the
    best planner and random, the learned entry's run and final RMSE beside FIM's, the paired
    T80 difference against the best planner with its 95 % interval (> 0: learned faster), and
    the headroom: the best planner's T80 minus the oracle's, paired the same way
    (:func:`oracle_vs_planner`; an interval reaching 0 says that no policy short of beating the
    oracle is ahead of that planner with the interval above 0).

    >>> sc = {"title": "t", "horizon_s": 200.0, "best_learned_vs_planner": None, "policies": {
    ...     "oracle": {"t80_s": 40.0, "score": 1.0, "final_rmse_m": 0.7, "learned": False},
    ...     "random": {"t80_s": 60.0, "score": 0.0, "final_rmse_m": 9.0, "learned": False},
    ...     "fim": {"t80_s": 50.0, "score": 0.5, "final_rmse_m": 2.0, "learned": False},
    ...     "ppo-a-s0": {"t80_s": None, "score": -0.1, "final_rmse_m": 12.0, "learned": True}}}
    >>> print(overview_table({"scenarios": {"x": sc}}).splitlines()[-1])
    | t | 40 | > 200 (-0.10) `ppo-a-s0` | 50 (0.50) `fim` | 60 | 12.0 / 2.0 | - | - |
    """
    lines = [
        "| scenario | oracle (cheating) | learned entry | best planner | random "
        "| final RMSE [m] learned / FIM | planner minus learned [s] | planner minus oracle [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def t80(p: Mapping[str, Any] | None, h: float, score: bool = True) -> str:
        if p is None:
            return "-"
        text = _fmt(p["t80_s"], horizon=h)
        return text if not score or p["score"] is None else f"{text} ({p['score']:.2f})"

    for sc in board["scenarios"].values():
        h = sc["horizon_s"]
        pols = sc["policies"]
        cmp = sc.get("best_learned_vs_planner")
        entry = _learned_entry(sc)
        planners = {k: v for k, v in pols.items() if not _is_learned(k, v) and k != "oracle"}
        best: str | None
        if cmp is not None:
            best = str(cmp["planner"])
        elif planners:  # the comparison's rule; a T80 not reached ranks last
            t = {
                k: math.inf if v["t80_s"] is None else float(v["t80_s"])
                for k, v in planners.items()
            }
            sr = {k: v.get("success_rate_60s") or 0.0 for k, v in planners.items()}
            best = _best_by_t80(planners, t, sr)
        else:
            best = None
        lp = None if entry is None else pols[entry]
        rmse = "-" if lp is None else _fmt(lp["final_rmse_m"], 1)
        fim = pols.get("fim")
        rmse += " / " + ("-" if fim is None else _fmt(fim["final_rmse_m"], 1))
        if cmp is None:
            diff = "-"
        else:
            lo, hi = cmp["difference_ci_s"]
            diff = f"{cmp['difference_s']:.0f} [{lo:.0f}, {hi:.0f}]"
            if cmp.get("picked_on") == "validation":
                diff += " (picked on validation)"
        room = sc.get("oracle_vs_planner")
        if room is None:
            headroom = "-"
        else:
            lo, hi = room["difference_ci_s"]
            headroom = f"{room['difference_s']:.0f} [{lo:.0f}, {hi:.0f}]"
        cells = [
            sc["title"],
            t80(pols.get("oracle"), h, score=False),
            "-" if entry is None else f"{t80(lp, h)} `{entry}`",
            "-" if best is None else f"{t80(planners[best], h)} `{best}`",
            t80(pols.get("random"), h, score=False),
            rmse,
            diff,
            headroom,
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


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
        cmp = sc.get("best_learned_vs_planner")
        on_validation = cmp is not None and cmp.get("picked_on") == "validation"
        for label, p in pols:
            name = f"{label} (cheating reference)" if label == "oracle" else label
            if on_validation and label == cmp["learned"]:
                name += " (picked on validation)"
            if p.get("failed_seeds"):
                name += f" ({len(p['failed_seeds'])} episodes failed)"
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
                        "-" if p["score"] is None else _fmt_ci(p["score"], p["score_ci"], 2),
                    ]
                )
                + " |"
            )
        failed = sc.get("failed_episodes") or []
        if failed:
            lines += [
                "",
                f"{len(failed)} episodes failed (their policies' numbers use their complete "
                "episodes, paired by seed): "
                + ", ".join(f"{f['policy']} seed {f['seed']}" for f in failed[:20])
                + (" ..." if len(failed) > 20 else "")
                + ".",
            ]
        if cmp is not None:
            lo, hi = cmp["difference_ci_s"]
            if on_validation:
                picked = (
                    f" It was picked from {cmp['learned_runs']} learned runs on "
                    f"{cmp['validation_episodes']} validation episodes (base seed "
                    f"{cmp['validation_base_seed']}, `rigid-env select`), not on these."
                )
            elif cmp["learned_runs"] > 1:
                picked = (
                    f" It is the best of {cmp['learned_runs']} learned runs, picked on these "
                    "episodes, which favours it."
                )
            else:
                picked = ""
            what = "Picked" if on_validation else "Best"
            lines += [
                "",
                f"{what} learned run against the best planner, on the same episodes: "
                f"`{cmp['learned']}` {_fmt(cmp['t80_learned_s'], horizon=h)} s against "
                f"`{cmp['planner']}` {_fmt(cmp['t80_planner_s'], horizon=h)} s; the planner's "
                f"T80 minus the learned one's {cmp['difference_s']:.0f} s [{lo:.0f}, {hi:.0f}] "
                "(paired bootstrap over the episodes; > 0: the learned policy is faster)." + picked,
            ]
        room = sc.get("oracle_vs_planner")
        if room is not None:
            lo, hi = room["difference_ci_s"]
            lines += [
                "",
                f"Headroom: `{room['planner']}`'s T80 minus the oracle's (it flies straight at "
                f"the true target) {room['difference_s']:.0f} s [{lo:.0f}, {hi:.0f}], paired the "
                "same way"
                + (
                    "; the interval reaches 0, so only a policy faster than the oracle is ahead "
                    "of this planner with the interval above 0."
                    if lo <= 0
                    else "."
                ),
            ]
        lines += _methods_table(sc.get("methods") or {}, h)
        lines.append("")
    return "\n".join(lines)


def _fmt_t80(v: float | None, horizon: float) -> str:
    """A T80 of :func:`method_stats` (not reached: the horizon plus one epoch)."""
    if v is None:
        return "-"
    return f"> {horizon:g}" if v > horizon else f"{v:.0f}"


def _fmt_mean(mean: float | None, std: float | None, horizon: float) -> str:
    if mean is None:
        return "-"
    text = f"> {horizon:g}" if mean > horizon else f"{mean:.1f}"
    return text if std is None else f"{text} ± {std:.1f}"


def _methods_table(methods: dict[str, Any], horizon: float) -> list[str]:
    """The learned methods over their seeds: T80 per seed, mean ± std here and on validation."""
    if not methods:
        return []
    lines = [
        "",
        "| method | seeds | T80 per seed [s] | mean ± std [s] | validation mean ± std [s] |",
        "|---|---|---|---|---|",
    ]
    for name, m in methods.items():
        per_seed = ", ".join(_fmt_t80(v, horizon) for v in m["t80_s"].values())
        lines.append(
            f"| {name} | {len(m['runs'])} | {per_seed} | "
            f"{_fmt_mean(m['mean_t80_s'], m['std_t80_s'], horizon)} | "
            f"{_fmt_mean(m['validation_mean_t80_s'], m['validation_std_t80_s'], horizon)} |"
        )
    lines += [
        "",
        "Methods: the runs named `<method>-s<seed>`; mean and sample standard deviation of their "
        "T80 over the seeds (a T80 not reached counts as the horizon plus one epoch); "
        "validation: on the episodes of `rigid-env select` (`-`: no selection).",
    ]
    return lines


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
        "Overview (T80 [s], the normalised score in brackets; every run and interval is in the "
        "scenario's table below):",
        "",
        overview_table(board),
        "",
    ]
    return "\n".join(head) + leaderboard_tables(board) + "\n"


_LEARNED_SERIES = "learned entry"


def _is_learned(label: str, row: Mapping[str, Any]) -> bool:
    # a leaderboard.json written before the "learned" field named its runs ppo-/marl-
    return bool(row.get("learned", label.startswith(("ppo-", "marl-"))))


def _plot(board: dict[str, Any], path: Path) -> None:
    """Grouped bars of the normalised score: every reference policy, and each scenario's
    learned entry (:func:`_learned_entry`: the run picked on validation where a selection was
    given; the tables list every run); the axis is cut at -1.5, lower scores are printed at the
    cut."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    scen = list(board["scenarios"].items())
    refs = sorted(
        {p for _, sc in scen for p, v in sc["policies"].items() if not _is_learned(p, v)},
        key=lambda p: (p != "oracle", p != "random", p),
    )
    series = [*refs, _LEARNED_SERIES]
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
            if label == _LEARNED_SERIES:
                entry = _learned_entry(sc)
                p = None if entry is None else pols[entry]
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
