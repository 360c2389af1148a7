"""Monte Carlo evaluation of the planners: common random numbers, resumable, parallel.

One *experiment* (:class:`EvaluationConfig`) is a list of policies (:class:`PolicySpec`), a
number of episodes, a base seed and the scenario. Episode ``e`` uses the seed
:func:`episode_seed` ``(base_seed, e)`` for every policy (common random numbers: the same
shadowing draws wherever the UAVs fly alike); the env and the policy's own Generator are both
seeded with it.

Two phases run per policy:

``mc``
    the Monte Carlo accuracy episodes, with the policy's options as given (``solver="exact"``
    may stand in for a slow literal solver: it makes the same decisions);
``timing``
    ``timing_episodes`` episodes with the *literal* solver of the preset (any ``solver``
    option dropped), run one at a time in the main process so that their decision wall times
    are not disturbed by other episodes; they feed the decision-time figure only.

Every finished episode is written at once to its own file ``episodes/<phase>/<policy>/
e<episode>.json`` (written to a temporary name, fsync'd, renamed): a file exists exactly when
its episode is complete, so an interrupted run resumes (``resume=True``) without losing or
repeating an episode. At the end the episode files are merged into ``records.csv.gz``
(per episode and epoch), ``timing.csv.gz``, ``episodes.csv`` (per episode), ``summary.json`` /
``summary.md`` and the figures under ``figures/``.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import dataclasses
import datetime
import gzip
import importlib
import io
import json
import math
import os
import re
import sys
import threading
import time
import traceback
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TextIO

import numpy as np
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from rigid_env import metrics
from rigid_env.config import EstimatorConfig, RewardConfig, ScenarioConfig, check_compatible
from rigid_env.fileio import FolderLock, atomic_write
from rigid_env.info import search_time

__all__ = [
    "COLUMNS",
    "EPISODE_COLUMNS",
    "PAPER_POLICIES",
    "WALL_TIME_COLUMNS",
    "EvaluationConfig",
    "EvaluationResult",
    "Failure",
    "PolicySpec",
    "episode_seed",
    "format_table",
    "read_csv",
    "run_episode",
    "run_evaluation",
]

Phase = Literal["mc", "timing"]
Backend = Literal["process", "ray"]

COLUMNS: tuple[str, ...] = (
    "policy",
    "episode",
    "seed",
    "epoch",
    "time_s",
    "error_m",
    "success",
    "estimate_x_m",
    "estimate_y_m",
    "num_measurements",
    "framework_measurements",
    "decision_time_s",
    "search_time_s",
)
"""Columns of ``records.csv.gz`` and ``timing.csv.gz``: one row per episode and epoch.

``error_m``, ``success`` (0/1), the estimate and ``num_measurements`` hold after the epoch's
measurements; ``framework_measurements`` and ``decision_time_s`` describe the decision taken at
that epoch (empty at the last epoch, which has none); ``search_time_s`` is the episode's (empty
when never successful), repeated on each of its rows."""

WALL_TIME_COLUMNS: tuple[str, ...] = ("decision_time_s",)
"""Columns that hold wall times: they differ between two runs of the same experiment."""

EPISODE_COLUMNS: tuple[str, ...] = (
    "policy",
    "episode",
    "seed",
    "epochs",
    "search_time_s",
    "final_error_m",
    "mean_decision_time_s",
    "wall_time_s",
)
"""Columns of ``episodes.csv``: one row per episode (``wall_time_s``: the whole episode)."""

PAPER_POLICIES: tuple[str, ...] = (
    "fim",
    "full_svd=full_svd:solver=exact",
    "r=r:solver=exact",
    "rs=rs:solver=exact",
    "rsv",
)
"""The paper's experiment: FIM and the four rigidity cases. ``full_svd``, ``r`` and ``rs`` run
their Monte Carlo episodes with the exact fast solver, which makes the literal solvers'
decisions (tested in tests/test_baselines.py; for ``r`` because its sketch ``p = min(2k, n)``
is ``n``, so the randomized SVD is exact up to rounding) at a small fraction of their cost;
their timing episodes use the literal solvers (``numpy.linalg.svd``, randomized SVD)."""

_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_.]*$")
_OUR_FILES = (
    "config.json",
    "records.csv.gz",
    "timing.csv.gz",
    "episodes.csv",
    "summary.json",
    "summary.md",
    "evaluate.log",
)
"""The files an evaluation writes at the top of ``--out`` (``--force`` removes only these, the
episode files and the figures)."""
_OUR_FIGURES = ("success_rate.png", "rmse.png", "search_time.png", "decision_time.png")
_EPISODE_FILE_RE = re.compile(r"^(e\d{6}\.json(\.corrupt)?|\.tmp-.*)$")
_LOCK_NAME = ".evaluate.lock"


def episode_seed(base_seed: int, episode: int) -> int:
    """The seed of episode ``episode``, the same for every policy (a 32-bit integer).

    Derived with :class:`numpy.random.SeedSequence` from ``(base_seed, episode)``, so that the
    seeds of neighbouring episodes and base seeds are statistically independent.

    >>> episode_seed(0, 0) == episode_seed(0, 0) != episode_seed(0, 1)
    True
    """
    if base_seed < 0 or episode < 0:
        raise ValueError(f"base_seed and episode must be >= 0, got {base_seed}, {episode}")
    ss = np.random.SeedSequence(entropy=int(base_seed), spawn_key=(int(episode),))
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def _parse_value(text: str) -> Any:
    if text.lower() in ("none", "null"):
        return None
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _format_value(v: Any) -> str:
    return "none" if v is None else v if isinstance(v, str) else json.dumps(v)


@dataclass(frozen=True)
class PolicySpec:
    """One policy of an experiment: a planner name, its options and a unique label.

    The text form (``--policy``) is ``[LABEL=]NAME[:KEY=VALUE[,KEY=VALUE...]]``, e.g. ``rsv``,
    ``rsv:prune_k=40``, ``K40=rsv:prune_k=40,priority=fisher``. ``NAME`` is a name of
    :func:`baselines.available_policies` or the dotted path of a factory
    (``package.module.callable``) that takes the options as keywords and returns a policy.
    Values are JSON (``40``, ``0.5``, ``true``), ``none``, or else a string. The label defaults
    to the canonical text without a label (``rsv:prune_k=40``).

    >>> PolicySpec.parse("K40=rsv:prune_k=40").label, PolicySpec.parse("rsv:prune_k=40").label
    ('K40', 'rsv:prune_k=40')
    """

    name: str
    options: tuple[tuple[str, Any], ...] = ()
    label: str = ""

    def __post_init__(self) -> None:
        if not _NAME_RE.match(self.name):
            raise ValueError(f"policy name must be a name or dotted path, got {self.name!r}")
        object.__setattr__(self, "options", tuple((str(k), v) for k, v in self.options))
        keys = [k for k, _ in self.options]
        if len(set(keys)) != len(keys):
            raise ValueError(f"policy {self.name!r} got an option twice: {keys}")
        if not self.label:
            object.__setattr__(self, "label", self.canonical())

    @classmethod
    def parse(cls, text: str) -> PolicySpec:
        """Parse ``[LABEL=]NAME[:KEY=VALUE,...]``; ``ValueError`` naming the text if malformed."""
        head, _, opts = text.strip().partition(":")
        label, eq, name = head.partition("=")
        if not eq:
            label, name = "", head
        if name.strip() == "ppo" and opts and "=" not in opts:
            opts = "path=" + opts  # ppo:<model.zip> is short for ppo:path=<model.zip>
        options: list[tuple[str, Any]] = []
        for item in filter(None, (s.strip() for s in opts.split(","))):
            key, eq, value = item.partition("=")
            if not eq or not key.strip():
                raise ValueError(
                    f"--policy {text!r}: options must be KEY=VALUE, got {item!r} "
                    "(form: [LABEL=]NAME[:KEY=VALUE,...])"
                )
            options.append((key.strip(), _parse_value(value.strip())))
        if not name.strip():
            raise ValueError(f"--policy {text!r}: no policy name")
        return cls(name=name.strip(), options=tuple(options), label=label.strip())

    def canonical(self) -> str:
        """``NAME[:KEY=VALUE,...]``, the text form without the label."""
        opts = ",".join(f"{k}={_format_value(v)}" for k, v in self.options)
        return f"{self.name}:{opts}" if opts else self.name

    def literal_options(self) -> dict[str, Any]:
        """The options of the timing phase: these without ``solver`` (the preset's own)."""
        return {k: v for k, v in self.options if k != "solver"}

    def make(self, *, literal: bool = False) -> Any:
        """Build the policy (``literal``: with the preset's literal solver)."""
        opts = self.literal_options() if literal else dict(self.options)
        if self.name == "ppo":  # a trained PPO model (extra "rl"); see agents.ppo_policy
            return importlib.import_module("agents.ppo_policy").PPOPolicy(**opts)
        if self.name == "oracle":  # the suite's cheating reference, never a planner
            from rigid_env.oracle import OraclePolicy

            return OraclePolicy(**opts)
        if "." in self.name:
            module, _, attr = self.name.rpartition(".")
            return getattr(importlib.import_module(module), attr)(**opts)
        from baselines import make_policy

        return make_policy(self.name, **opts)

    def to_json(self) -> dict[str, Any]:
        return {
            "label": self.label,
            "name": self.name,
            "options": dict(self.options),
            "timing_options": self.literal_options(),
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> PolicySpec:
        return cls(name=d["name"], options=tuple(d["options"].items()), label=d["label"])


@dataclass(frozen=True, kw_only=True)
class EvaluationConfig:
    """One experiment: what is run (not how: workers and backend are run options)."""

    policies: tuple[PolicySpec, ...] = tuple(PolicySpec.parse(p) for p in PAPER_POLICIES)
    """the policies, each with a unique label"""
    episodes: int = 250
    """Monte Carlo episodes per policy"""
    base_seed: int = 0
    """episode e uses episode_seed(base_seed, e), for every policy"""
    timing_episodes: int = 1
    """episodes per policy with the literal solvers, for the decision-time figure (0: none)"""
    timing_horizon_epochs: int | None = 40
    """horizon of the timing episodes (None: the scenario's); the literal Full SVD and R take
    seconds per decision beyond about 100 measurements (``rigid-env bench planners`` times
    them up to 200, and the fast solvers up to 1,000)"""
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    """the scenario (paper defaults)"""
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    """the target estimator"""
    report_times_s: tuple[float, ...] = (30.0, 60.0, 120.0)
    """times at which the summary reports the success rate [s]"""
    bootstrap_samples: int = 2000
    """bootstrap resamples of the confidence intervals"""
    bootstrap_seed: int = 0
    """seed of the bootstrap's Generator"""

    def __post_init__(self) -> None:
        pols = tuple(self.policies)
        if not pols:
            raise ValueError("policies must name at least one policy")
        labels = [p.label for p in pols]
        dup = sorted({x for x in labels if labels.count(x) > 1})
        if dup:
            raise ValueError(f"policy labels must be unique, got {dup} more than once")
        object.__setattr__(self, "policies", pols)
        for name in ("episodes", "timing_episodes", "base_seed", "bootstrap_seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes!r}")
        if self.bootstrap_samples < 1:
            raise ValueError(f"bootstrap_samples must be >= 1, got {self.bootstrap_samples!r}")
        times = tuple(float(t) for t in self.report_times_s)
        if any(not math.isfinite(t) or t < 0 for t in times):
            raise ValueError(f"report_times_s must be finite and >= 0, got {times!r}")
        object.__setattr__(self, "report_times_s", times)
        th = self.timing_horizon_epochs
        if th is not None and (isinstance(th, bool) or not isinstance(th, int) or th < 1):
            raise ValueError(f"timing_horizon_epochs must be an integer >= 1 or None, got {th!r}")
        check_compatible(self.scenario, self.estimator)

    def phase_scenario(self, phase: str) -> ScenarioConfig:
        """The scenario of a phase: the timing phase may use a shorter horizon."""
        if phase == "timing" and self.timing_horizon_epochs is not None:
            return dataclasses.replace(self.scenario, horizon_epochs=self.timing_horizon_epochs)
        return self.scenario

    def seeds(self) -> list[int]:
        """The seed of every episode."""
        return [episode_seed(self.base_seed, e) for e in range(self.episodes)]

    def to_json(self) -> dict[str, Any]:
        return {
            "policies": [p.to_json() for p in self.policies],
            "episodes": self.episodes,
            "base_seed": self.base_seed,
            "timing_episodes": self.timing_episodes,
            "timing_horizon_epochs": self.timing_horizon_epochs,
            "scenario": dataclasses.asdict(self.scenario),
            "estimator": dataclasses.asdict(self.estimator),
            "report_times_s": list(self.report_times_s),
            "bootstrap_samples": self.bootstrap_samples,
            "bootstrap_seed": self.bootstrap_seed,
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> EvaluationConfig:
        def tup(v: Any) -> Any:
            return tuple(tup(x) for x in v) if isinstance(v, list) else v

        return cls(
            policies=tuple(PolicySpec.from_json(p) for p in d["policies"]),
            episodes=d["episodes"],
            base_seed=d["base_seed"],
            timing_episodes=d["timing_episodes"],
            timing_horizon_epochs=d.get("timing_horizon_epochs"),
            scenario=ScenarioConfig(**{k: tup(v) for k, v in d["scenario"].items()}),
            estimator=EstimatorConfig(**{k: tup(v) for k, v in d["estimator"].items()}),
            report_times_s=tuple(d["report_times_s"]),
            bootstrap_samples=d["bootstrap_samples"],
            bootstrap_seed=d["bootstrap_seed"],
        )


@dataclass(frozen=True)
class Failure:
    """An episode that raised: where, with which seed, and why."""

    phase: str
    policy: str
    episode: int
    seed: int
    error: str


@dataclass
class EvaluationResult:
    """What :func:`run_evaluation` returns."""

    out: Path
    summary: dict[str, Any]
    failures: list[Failure]
    table: str


# --------------------------------------------------------------------------- one episode
def run_episode(
    spec: PolicySpec,
    scenario: ScenarioConfig,
    estimator: EstimatorConfig,
    *,
    episode: int,
    seed: int,
    literal: bool = False,
) -> dict[str, Any]:
    """Run one whole episode (to the horizon) and return its record.

    Returns
    -------
    dict
        ``rows``: one list per epoch in the order of :data:`COLUMNS`; ``episode``: a dict in
        the order of :data:`EPISODE_COLUMNS`.
    """
    from rigid_env.gym_env import RSSLocalizationEnv

    # The reward is not needed here; "sparse" skips its rigidity potential (it does not
    # change the episode: the reward never feeds back into the dynamics or the estimate).
    env = RSSLocalizationEnv(scenario, estimator=estimator, reward=RewardConfig(kind="sparse"))
    policy = spec.make(literal=literal)
    t0 = time.perf_counter()
    policy.reset(seed=seed)
    _, info = env.reset(seed=seed)
    infos = [info]
    decisions: list[tuple[int | None, float]] = []
    pop = getattr(policy, "pop_records", None)
    privileged = bool(getattr(policy, "privileged", False))
    while True:
        td = time.perf_counter()
        # the oracle reads the true target from the env; every other policy sees only the
        # planner-facing state
        action = policy.act_privileged(env) if privileged else policy.act(env.state)
        td = time.perf_counter() - td
        recs = pop() if callable(pop) else []
        if recs:
            decisions.append((int(recs[-1].framework_measurements), float(recs[-1].wall_time_s)))
        else:  # a custom policy without records: time the call here
            decisions.append((None, td))
        _, _, term, trunc, info = env.step(action)
        infos.append(info)
        if term or trunc:
            break
    wall = time.perf_counter() - t0
    env.close()
    search = search_time(info)
    rows: list[list[Any]] = []
    for t, inf in enumerate(infos):
        fw, dt = decisions[t] if t < len(decisions) else (None, None)
        est = inf["estimate"]
        rows.append(
            [
                spec.label,
                episode,
                seed,
                int(inf["epoch"]),
                int(inf["epoch"]) * scenario.epoch_s,
                float(inf["error_m"]),
                int(bool(inf["success"])),
                float(est[0]),
                float(est[1]),
                int(inf["num_measurements"]),
                fw,
                dt,
                search,
            ]
        )
    dts = [d for _, d in decisions]
    ep = [
        spec.label,
        episode,
        seed,
        len(infos) - 1,
        search,
        float(info["error_m"]),
        float(np.mean(dts)),
        wall,
    ]
    return {"rows": rows, "episode": ep}


@dataclass(frozen=True)
class _Task:
    phase: Phase
    index: int
    spec: PolicySpec
    episode: int
    seed: int
    scenario: ScenarioConfig
    estimator: EstimatorConfig


def _run_task(task: _Task) -> dict[str, Any]:
    """Run one task and never raise: errors come back with their traceback.

    BLAS runs single-threaded inside (threadpoolctl), in the workers and in this process
    alike: with one worker per core, a multi-threaded OpenBLAS is many times slower on the
    planners' small matrices, and the timing phase measures what the Monte Carlo phase runs.
    This is what ``OPENBLAS_NUM_THREADS=1`` did from outside before.
    """
    # threadpoolctl limits the libraries loaded so far: load scipy's OpenBLAS (numpy has its own)
    import scipy.linalg  # noqa: F401

    with threadpool_limits(limits=1, user_api="blas"):
        return _run_task_unlimited(task)


def _run_task_unlimited(task: _Task) -> dict[str, Any]:
    try:
        res = run_episode(
            task.spec,
            task.scenario,
            task.estimator,
            episode=task.episode,
            seed=task.seed,
            literal=task.phase == "timing",
        )
        return {"ok": True, **res}
    except Exception as exc:
        return {
            "ok": False,
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": (traceback.format_exc()),
        }


# --------------------------------------------------------------------------- files
def _slug(index: int, label: str) -> str:
    return f"{index:02d}-" + re.sub(r"[^A-Za-z0-9_.-]+", "_", label)[:60]


def _episode_path(out: Path, task: _Task) -> Path:
    return (
        out
        / "episodes"
        / task.phase
        / _slug(task.index, task.spec.label)
        / (f"e{task.episode:06d}.json")
    )


_atomic_write = atomic_write  # write to a temporary name, fsync, rename (rigid_env.fileio)


def _read_episode(path: Path, task: _Task) -> dict[str, Any] | None:
    """The record in ``path`` if it is a complete record of ``task``, else None.

    A file that does not parse (truncated by hand or by a broken disk; our own writes are
    atomic) or that belongs to another task is renamed to ``<name>.corrupt`` and reported, so
    that its episode is run again instead of blocking every later resume.
    """
    try:
        rec = json.loads(path.read_bytes())
        ok = (
            isinstance(rec, dict)
            and rec.get("phase") == task.phase
            and rec.get("policy") == task.spec.label
            and rec.get("episode") == task.episode
            and rec.get("seed") == task.seed
            and isinstance(rec.get("rows"), list)
            and isinstance(rec.get("episode_row"), list)
        )
        why = "" if ok else "it is not this episode's record"
    except FileNotFoundError:
        return None
    except (ValueError, UnicodeDecodeError) as exc:  # json.JSONDecodeError is a ValueError
        ok, why = False, f"{type(exc).__name__}: {exc}"
    if ok:
        return dict(rec)
    aside = path.with_name(path.name + ".corrupt")
    os.replace(path, aside)
    sys.stderr.write(
        f"rigid-env: episode file {path} is unreadable ({why}); moved to {aside.name}, the "
        "episode runs again\n"
    )
    return None


CSV_FLOAT_FORMAT = ".5g"
"""Floats in the CSV tables keep 5 significant digits (1 cm at 100 m, 10 ns at 1 ms): enough
for every figure and summary, and it keeps the committed per-epoch records small. The
per-episode JSON files under ``episodes/`` keep full precision."""


def _csv_cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return format(v, CSV_FLOAT_FORMAT)
    return str(v)


def _write_csv(path: Path, columns: Sequence[str], rows: Iterable[Sequence[Any]]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_csv_cell(v) for v in r])
    data = buf.getvalue().encode()
    if path.name.endswith(".gz"):
        zbuf = io.BytesIO()
        # mtime=0 and no file name: the same records give the same bytes
        with gzip.GzipFile(filename="", mode="wb", fileobj=zbuf, mtime=0) as g:
            g.write(data)
        data = zbuf.getvalue()
    _atomic_write(path, data)


def read_csv(path: str | Path) -> tuple[list[str], list[list[str]]]:
    """Read a CSV written by the evaluation (gzip-compressed if its name ends in ``.gz``).

    Returns the header and the rows, as strings (empty string: no value).
    """
    p = Path(path)
    opener: Any = gzip.open if p.name.endswith(".gz") else open
    with opener(p, "rt", newline="") as f:
        r = csv.reader(f)
        header = next(r)
        return header, [row for row in r]


def _check_out(out: Path, *, resume: bool) -> None:
    """Refuse, before anything is created, an ``out`` that cannot be used."""
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"output path {str(out)!r} exists and is not a folder")
    if resume and not (out / "config.json").is_file():
        what = "does not exist" if not out.exists() else "has no config.json of an earlier run"
        raise ValueError(
            f"--resume: nothing to resume in {str(out)!r}: it {what} (check --out, or drop "
            "--resume to start a new run)"
        )


def _prepare_out(out: Path, *, resume: bool, force: bool) -> dict[str, Any] | None:
    """Check and prepare the output folder; return the stored config when resuming."""
    _check_out(out, resume=resume)
    cfg_path = out / "config.json"
    if resume:
        try:
            stored = json.loads(cfg_path.read_text())
            EvaluationConfig.from_json(stored["experiment"])
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(
                f"--resume: {cfg_path} is not the config.json of an evaluation "
                f"({type(exc).__name__}: {exc}); use --force to start over in {str(out)!r}"
            ) from exc
        return dict(stored)
    if out.exists() and any(p.name != _LOCK_NAME for p in out.iterdir()):
        if not force:
            raise FileExistsError(
                f"output folder {str(out)!r} already exists and is not empty; pass --force to "
                "overwrite it, --resume to continue the run in it, or choose another --out"
            )
        _remove_our_outputs(out)
    out.mkdir(parents=True, exist_ok=True)
    return None


def _remove_our_outputs(out: Path) -> None:
    """Delete what an evaluation writes (and nothing else of the user's) for ``--force``."""
    for name in _OUR_FILES:
        p = out / name
        if p.is_file() or p.is_symlink():
            p.unlink()
    for name in _OUR_FIGURES:
        (out / "figures" / name).unlink(missing_ok=True)
    episodes = out / "episodes"
    if episodes.is_dir():
        for p in episodes.glob("*/*/*"):
            if p.parent.parent.name in ("mc", "timing") and _EPISODE_FILE_RE.match(p.name):
                p.unlink()
    # the folders we made, once empty (a user's file keeps its folder)
    dirs = [*episodes.glob("*/*"), *episodes.glob("*"), episodes, out / "figures"]
    for d in dirs:
        if d.is_dir() and not d.is_symlink() and not any(d.iterdir()):
            d.rmdir()


def _remove_partial_writes(out: Path) -> None:
    """Delete the temporary files of writes that a killed run left unfinished."""
    for p in (out / "episodes").glob("*/*/.tmp-*"):
        p.unlink(missing_ok=True)
    for p in out.glob(".tmp-*"):
        p.unlink(missing_ok=True)


def _diff(a: Any, b: Any, path: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[str] = []
        for k in sorted(set(a) | set(b)):
            out += _diff(a.get(k), b.get(k), f"{path}.{k}" if path else str(k))
        return out
    return [] if a == b else [path or "<root>"]


# --------------------------------------------------------------------------- running
def _version() -> str:
    try:
        from importlib.metadata import version

        return version("rigid-env")
    except Exception:  # not installed: the source tree's own version
        from rigid_env import __version__

        return __version__


_WATCHDOG_PERIOD_S = 0.5


def _exit_with_parent() -> None:
    """Worker initializer: end this worker soon after the evaluation process is gone.

    A ``kill -9`` of the evaluation gives its pool no chance to stop the workers; without this
    they would run their episode to the end and linger. A thread polls the parent's pid: a
    worker is re-parented once its parent dies (the evaluation with "fork" and "spawn"; the
    fork server with "forkserver", which itself ends with the evaluation), and then leaves
    with ``os._exit``.
    """
    parent = os.getppid()
    if parent == 1:  # already orphaned
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(_WATCHDOG_PERIOD_S)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _local_results(tasks: list[_Task], workers: int) -> Iterator[tuple[_Task, dict[str, Any]]]:
    if workers <= 1:
        for t in tasks:
            yield t, _run_task(t)
        return
    with cf.ProcessPoolExecutor(max_workers=workers, initializer=_exit_with_parent) as pool:
        futs = {pool.submit(_run_task, t): t for t in tasks}
        try:
            for fut in cf.as_completed(futs):
                task = futs[fut]
                try:
                    res = fut.result()
                except Exception as exc:  # the worker process died (e.g. killed, out of memory)
                    res = {
                        "ok": False,
                        "error": f"{type(exc).__name__}: {exc}",
                        "traceback": traceback.format_exc(),
                    }
                yield task, res
        finally:
            for f in futs:
                f.cancel()


def _ray_results(
    tasks: list[_Task], workers: int, address: str | None
) -> Iterator[tuple[_Task, dict[str, Any]]]:
    try:
        import ray
    except ImportError as exc:
        raise ValueError(
            "--backend ray needs Ray: pip install 'ray[default]' (or use --backend process)"
        ) from exc
    if not ray.is_initialized():
        if address or os.environ.get("RAY_ADDRESS"):
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(_run_task)
    pending = {remote.remote(t): t for t in tasks}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                task = pending.pop(ref)
                try:
                    res = ray.get(ref)
                except Exception as exc:  # the worker died
                    res = {
                        "ok": False,
                        "error": f"{type(exc).__name__}: {exc}",
                        "traceback": (traceback.format_exc()),
                    }
                yield task, res
    finally:
        for ref in pending:
            ray.cancel(ref)


def _tasks(config: EvaluationConfig, phase: Phase) -> list[_Task]:
    n = config.episodes if phase == "mc" else min(config.timing_episodes, config.episodes)
    seeds = config.seeds()
    # episode-major: a partial run holds the same episodes of every policy
    return [
        _Task(phase, i, spec, e, seeds[e], config.phase_scenario(phase), config.estimator)
        for e in range(n)
        for i, spec in enumerate(config.policies)
    ]


def _log(out: Path, text: str) -> None:
    with open(out / "evaluate.log", "a") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def run_evaluation(
    config: EvaluationConfig | None,
    out: str | Path,
    *,
    workers: int | None = None,
    backend: Backend = "process",
    ray_address: str | None = None,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    command: Sequence[str] | None = None,
    stream: TextIO | None = None,
) -> EvaluationResult:
    """Run (or resume) an experiment into ``out`` and write its records, summary and figures.

    Parameters
    ----------
    config : EvaluationConfig or None
        The experiment. None: the one stored in ``out`` when resuming, else the paper's.
    out : path
        Output folder; it must not exist or be empty unless ``resume`` or ``force``.
    workers : int, optional
        Parallel episodes (default ``os.cpu_count()``); 1 runs them in this process.
    backend : {"process", "ray"}
        Local processes (:class:`concurrent.futures.ProcessPoolExecutor`) or Ray tasks.
    ray_address : str, optional
        Address of a Ray cluster (default: ``$RAY_ADDRESS``, else a local Ray).
    resume : bool
        Continue the run stored in ``out``: completed episodes are kept, the rest run.
    force : bool
        Replace an earlier evaluation's files in ``out``.
    progress : bool
        Draw a progress bar on ``stream``.
    command : sequence of str, optional
        The command line, recorded in ``config.json``.
    stream : text stream, optional
        Progress and failure messages (default ``sys.stderr``).

    Returns
    -------
    EvaluationResult
        The summary, the failed episodes (each with its seed) and the printed table.

    Raises
    ------
    FileExistsError
        ``out`` holds files and neither ``resume`` nor ``force`` is set;
        :class:`rigid_env.fileio.FolderBusyError` (a subclass) when another evaluation is
        writing to ``out`` (it holds ``out/.evaluate.lock``).
    ValueError
        A bad option; ``resume`` with nothing to resume in ``out`` or with a ``config`` that
        differs from the stored one; a policy that cannot run the scenario (its
        ``check_scenario`` refuses it, e.g. a PPO model trained for another team size).
    OSError
        ``out`` cannot be written (read-only, disk full); ``--resume`` continues once fixed.

    Notes
    -----
    ``force`` removes only what an evaluation writes (its files, the episode files, the four
    figures); other files in ``out`` stay. An episode file that does not parse is renamed to
    ``*.corrupt`` and its episode runs again. Worker processes end with the evaluation, also
    when it is killed (``kill -9``).
    """
    err = stream if stream is not None else sys.stderr
    out = Path(out)
    if backend not in ("process", "ray"):
        raise ValueError(f"backend must be 'process' or 'ray', got {backend!r}")
    n_workers = int(workers) if workers is not None else (os.cpu_count() or 1)
    if n_workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers!r}")
    if resume and force:
        raise ValueError("--resume and --force exclude each other")
    _check_out(out, resume=resume)  # before the lock creates the folder
    # One run per folder: a second one (another experiment, or the same one twice) would mix
    # its episode files with the first's. The OS drops the lock when the process ends.
    with FolderLock(out, _LOCK_NAME, what="rigid-env evaluate"):
        return _run_locked(
            config,
            out,
            n_workers=n_workers,
            backend=backend,
            ray_address=ray_address,
            resume=resume,
            force=force,
            progress=progress,
            command=command,
            err=err,
        )


def _check_policies(config: EvaluationConfig) -> None:
    """Build every policy once, and ask it whether it can run the scenario, before any work."""
    for spec in config.policies:
        for literal, phase in ((False, "mc"), (True, "timing")):
            try:
                policy = spec.make(literal=literal)
            except (TypeError, ImportError, AttributeError) as exc:
                raise ValueError(f"--policy {spec.label!r}: {exc}") from exc
            check = getattr(policy, "check_scenario", None)
            if callable(check):
                try:
                    check(config.phase_scenario(phase))
                except ValueError as exc:
                    raise ValueError(f"--policy {spec.label!r} cannot run: {exc}") from exc


def _run_locked(
    config: EvaluationConfig | None,
    out: Path,
    *,
    n_workers: int,
    backend: Backend,
    ray_address: str | None,
    resume: bool,
    force: bool,
    progress: bool,
    command: Sequence[str] | None,
    err: TextIO,
) -> EvaluationResult:
    stored = _prepare_out(out, resume=resume, force=force)
    if stored is not None:
        old = EvaluationConfig.from_json(stored["experiment"])
        if config is not None and config != old:
            diff = _diff(old.to_json(), config.to_json())
            raise ValueError(
                f"--resume: the options differ from the run stored in {str(out)!r} in "
                f"{', '.join(diff)}; resume without them or use a new --out"
            )
        config = old
        _remove_partial_writes(out)
    if config is None:
        config = EvaluationConfig()
    _check_policies(config)  # fail before any work on a bad name, option or scenario
    run_info = {
        "command": list(command) if command is not None else list(sys.argv),
        "started_utc": _now(),
        "package_version": _version(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "workers": n_workers,
        "backend": backend,
        "resumed": stored is not None,
    }
    exact_mc = [p.label for p in config.policies if dict(p.options).get("solver") == "exact"]
    doc = {
        "experiment": config.to_json(),
        "seeds": config.seeds(),
        "runs": [*(stored or {}).get("runs", []), run_info],
        "notes": [
            "Monte Carlo (mc) episodes use each policy's options as given; timing episodes "
            "use timing_options (the preset's literal solver) and feed only the decision-time "
            "figure.",
            *(
                [
                    f"Policies {exact_mc} run their Monte Carlo episodes with solver='exact', "
                    "which makes the same decisions as the literal solver at a fraction of its "
                    "cost; their decision times come from the literal timing episodes."
                ]
                if exact_mc
                else []
            ),
            "Success: error_m <= scenario.success_radius_m. Search time: first epoch of "
            "success times epoch_s; never-successful episodes are censored (infinite; null in "
            "JSON, empty in CSV).",
        ],
    }
    _atomic_write(out / "config.json", (json.dumps(doc, indent=2) + "\n").encode())

    failures: list[Failure] = []
    for phase in ("mc", "timing"):
        ph: Phase = "mc" if phase == "mc" else "timing"
        todo = [t for t in _tasks(config, ph) if _read_episode(_episode_path(out, t), t) is None]
        if not todo:
            continue
        if ph == "mc":
            if backend == "ray":
                results = _ray_results(todo, n_workers, ray_address)
            else:
                results = _local_results(todo, n_workers)
        else:  # one at a time, undisturbed, for the decision wall times
            results = _local_results(todo, 1)
        desc = "episodes" if ph == "mc" else "timing (literal solvers)"
        # tqdm (SB3's progress bar): redrawn in place on a terminal; in a log file, a line
        # at most every 30 s, so that CI logs stay short
        tty = bool(getattr(err, "isatty", lambda: False)())
        bar = tqdm(
            total=len(todo),
            desc=desc,
            file=err,
            disable=not progress,
            unit="ep",
            mininterval=0.1 if tty else 30.0,
            dynamic_ncols=tty,
        )
        n_failed = 0
        with bar:
            for task, res in results:
                if res["ok"]:
                    rec = {
                        "phase": task.phase,
                        "policy": task.spec.label,
                        "episode": task.episode,
                        "seed": task.seed,
                        "rows": res["rows"],
                        "episode_row": res["episode"],
                    }
                    _atomic_write(_episode_path(out, task), json.dumps(rec).encode())
                    bar.update()
                else:
                    f = Failure(task.phase, task.spec.label, task.episode, task.seed, res["error"])
                    failures.append(f)
                    _log(
                        out,
                        f"[{_now()}] FAILED phase={f.phase} policy={f.policy} "
                        f"episode={f.episode} seed={f.seed}: {f.error}\n{res['traceback']}\n",
                    )
                    bar.write(  # above the bar, which tqdm redraws below
                        f"episode failed: policy={f.policy} episode={f.episode} seed={f.seed} "
                        f"({f.phase}): {f.error} (traceback in {out / 'evaluate.log'})",
                        file=err,
                    )
                    n_failed += 1
                    bar.set_postfix(failed=n_failed, refresh=False)
                    bar.update()
    summary, table = _finish(out, config, failures)
    return EvaluationResult(out=out, summary=summary, failures=failures, table=table)


# --------------------------------------------------------------------------- merging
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
    from rigid_env import figures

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
    _atomic_write(out / "summary.json", (json.dumps(summary, indent=2) + "\n").encode())
    table = format_table(summary, config.report_times_s)
    md = format_table(summary, config.report_times_s, markdown=True)
    _atomic_write(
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
