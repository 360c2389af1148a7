"""The run: :func:`run_evaluation` prepares the output folder, runs both phases and reports.

Two phases run per policy:

``mc``
    the Monte Carlo accuracy episodes, with the policy's options as given (``solver="exact"``
    may stand in for a slow literal solver: it makes the same decisions);
``timing``
    ``timing_episodes`` episodes with the *literal* solver of the preset (any ``solver``
    option dropped), run one at a time in the main process so that their decision wall times
    are not disturbed by other episodes; they feed the decision-time figure only.

Only the episodes without a complete file run, so ``resume=True`` continues an interrupted
run, and a resumed run may grow by appended policies or more episodes (:func:`growth`); one run
at a time writes to a folder (its lock). This module uses the harness's other modules
(policies, config, runner, store, executors, report); none of them imports it.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from tqdm import tqdm

from rigid_env.evaluation import store
from rigid_env.evaluation.config import EvaluationConfig, Phase
from rigid_env.evaluation.executors import Backend, _local_results, _ray_results, check_ray
from rigid_env.evaluation.policies import dotted_factories
from rigid_env.evaluation.report import _finish
from rigid_env.evaluation.runner import Failure, _tasks
from rigid_env.evaluation.store import (
    _LOCK_NAME,
    _check_out,
    _episode_path,
    _prepare_out,
    _read_episode,
    _remove_partial_writes,
)
from rigid_env.fileio import TOOL_KEY, FolderLock

__all__ = ["EvaluationResult", "check_workers", "run_evaluation"]


@dataclass
class EvaluationResult:
    """What :func:`run_evaluation` returns."""

    out: Path
    summary: dict[str, Any]
    failures: list[Failure]
    table: str


def _diff(a: Any, b: Any, path: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[str] = []
        for k in sorted(set(a) | set(b)):
            out += _diff(a.get(k), b.get(k), f"{path}.{k}" if path else str(k))
        return out
    return [] if a == b else [path or "<root>"]


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("rigid-env")
    except Exception:  # not installed: the source tree's own version
        from rigid_env import __version__

        return __version__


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
        Parallel episodes (default ``os.cpu_count()``), never more than the episodes to run; 1
        runs them in this process. Each policy's first episode runs alone, before the others,
        so that numba compiles the kernels once and the other workers load them from its cache.
    backend : {"process", "ray"}
        Local processes (:class:`concurrent.futures.ProcessPoolExecutor`) or Ray tasks.
    ray_address : str, optional
        Address of a Ray cluster (default: ``$RAY_ADDRESS``, else a local Ray).
    resume : bool
        Continue the run stored in ``out``: completed episodes are kept, the rest run. A
        ``config`` given with it must equal the stored one, or grow it (:func:`growth`:
        policies appended, more episodes).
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
        ``check_scenario`` or ``check_estimator`` refuses it, e.g. a PPO model trained for
        another team size, or on the likelihood image of another grid).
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
    n_workers = check_workers(workers, backend, ray_address)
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


WORKERS_PER_CORE = 4
"""Most local workers per CPU core (``os.cpu_count()``): more only add memory and start-up
time (each worker holds a Python process, numpy and the compiled kernels, some 150 MB)."""
MAX_CLUSTER_WORKERS = 4096
"""Most parallel tasks on a Ray cluster (``ray_address``), whose cores are not this machine's."""


def added_policies(old: EvaluationConfig, new: EvaluationConfig) -> tuple[str, ...]:
    """The labels of the policies that ``new`` appends to ``old``'s, when that is all that
    differs (else ``()``): a resumed evaluation may grow by policies given after the stored
    ones (a model trained since), whose episodes then run while the stored ones' files stay
    valid (an episode file is named by its policy's position and label, so only appended
    policies keep the others' names)."""
    grown = growth(old, new)
    return grown[0] if grown is not None and new.episodes == old.episodes else ()


def growth(old: EvaluationConfig, new: EvaluationConfig) -> tuple[tuple[str, ...], int] | None:
    """``(appended policies, old episodes)`` when ``new`` differs from ``old`` only by policies
    appended after the stored ones and/or by more episodes; None for any other change.

    A resumed evaluation may grow both ways and keep every stored episode file: episode ``e``
    has the seed ``episode_seed(base_seed, e)`` whatever the number of episodes, so the first
    ``old.episodes`` of a longer run are the stored ones (a validation set made longer, e.g.
    ``rigid-env select --resume --episodes 250``). Fewer episodes are refused (the stored
    ones beyond would be left over)."""
    n = len(old.policies)
    if len(new.policies) < n or tuple(new.policies[:n]) != tuple(old.policies):
        return None
    if new.episodes < old.episodes:
        return None
    if dataclasses.replace(new, policies=old.policies, episodes=old.episodes) != old:
        return None
    return tuple(p.label for p in new.policies[n:]), old.episodes


def check_workers(workers: int | None, backend: str, ray_address: str | None = None) -> int:
    """The number of workers, or ``ValueError`` naming the option and its bound.

    With ``backend="ray"`` it also checks Ray (:func:`~rigid_env.evaluation.executors.
    check_ray`: installed, and a cluster's address that answers; else ``ConnectionError``).

    The default is ``os.cpu_count()``. Each phase starts at most as many workers as it has
    episodes left to run (a resumed run with 3 episodes left and ``workers=8`` starts 3).
    """
    if backend not in ("process", "ray"):
        raise ValueError(f"backend must be 'process' or 'ray', got {backend!r}")
    if backend == "ray":
        check_ray(ray_address)  # Ray installed, and something listens at its address
    cores = os.cpu_count() or 1
    if workers is None:
        return cores
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"--workers must be an integer >= 1, got {workers!r}")
    cluster = backend == "ray" and bool(ray_address or os.environ.get("RAY_ADDRESS"))
    cap = MAX_CLUSTER_WORKERS if cluster else WORKERS_PER_CORE * cores
    if workers > cap:
        where = "on a Ray cluster" if cluster else f"{WORKERS_PER_CORE} per core, {cores} cores"
        raise ValueError(f"--workers must be <= {cap} ({where}), got {workers}")
    return workers


def refuse_stored_factories(config: EvaluationConfig, out: Path) -> None:
    """Refuse to rebuild dotted-path factories named only by a stored ``config.json``."""
    dotted = dotted_factories(config.policies)
    if dotted:
        specs = " ".join(
            "--policy " + (s.label if s.label == s.canonical() else f"{s.label}={s.canonical()}")
            for s in config.policies
        )
        raise ValueError(
            f"--resume: {out / 'config.json'} names the factories "
            f"{[s.name for s in dotted]}, which run code: they run only when given on the "
            f"command line again (if you trust them, resume with every policy: {specs})"
        )


def check_policies(config: EvaluationConfig) -> None:
    """Build every policy once, and ask it whether it can run the scenario, before any work."""
    for spec in config.policies:
        for literal, phase in ((False, "mc"), (True, "timing")):
            try:
                policy = spec.make(literal=literal)
            except (TypeError, ImportError, AttributeError) as exc:
                raise ValueError(f"--policy {spec.label!r}: {exc}") from exc
            check = getattr(policy, "check_scenario", None)
            # optional: a policy that reads the estimator's grid (a PPO model trained on the
            # likelihood observation) asks whether the estimator's grid fits it
            check_est = getattr(policy, "check_estimator", None)
            try:
                if callable(check):
                    check(config.phase_scenario(phase))
                if callable(check_est):
                    check_est(config.estimator)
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
    grown = None  # a resumed run: (the policies it appends, the stored episodes)
    if stored is not None:
        old = EvaluationConfig.from_json(stored["experiment"])
        if config is None:
            refuse_stored_factories(old, out)
            config = old
        grown = growth(old, config)
        if grown is None:
            diff = _diff(old.to_json(), config.to_json())
            more = " (policies may only be appended, episodes only added)"
            raise ValueError(
                f"--resume: the options differ from the run stored in {str(out)!r} in "
                f"{', '.join(diff)}{more}; resume without them or use a new --out"
            )
        _remove_partial_writes(out)
    if config is None:
        config = EvaluationConfig()
    check_policies(config)  # fail before any work on a bad name, option or scenario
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
    if grown is not None and grown[0]:
        run_info["added_policies"] = list(grown[0])
    if grown is not None and grown[1] != config.episodes:
        run_info["episodes_from"] = grown[1]  # the episodes before this run added some
    exact_mc = [p.label for p in config.policies if dict(p.options).get("solver") == "exact"]
    doc = {
        TOOL_KEY: store.TOOL,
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
    store._atomic_write(out / "config.json", (json.dumps(doc, indent=2) + "\n").encode())

    failures: list[Failure] = []
    for phase in ("mc", "timing"):
        ph: Phase = "mc" if phase == "mc" else "timing"
        todo = [t for t in _tasks(config, ph) if _read_episode(_episode_path(out, t), t) is None]
        if not todo:
            continue
        if ph == "mc":
            n = min(n_workers, len(todo))  # never more workers than episodes left
            if backend == "ray":
                results = _ray_results(todo, n, ray_address)
            else:
                results = _local_results(todo, n)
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
                    store._atomic_write(_episode_path(out, task), json.dumps(rec).encode())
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
