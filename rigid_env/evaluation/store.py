"""The result store: the output folder, the per-episode files and the CSV tables.

Every finished episode is written at once to its own file ``episodes/<phase>/<policy>/
e<episode>.json`` (written to a temporary name, fsync'd, renamed): a file exists exactly when
its episode is complete, so an interrupted run resumes without losing or repeating an episode.
An unreadable episode file is set aside (``*.corrupt``) and its episode runs again. ``--force``
removes only what an evaluation writes (:func:`_remove_our_outputs`).

Every write goes through :data:`_atomic_write` (the other modules call it as
``store._atomic_write``), one place for a test to make the disk fail.
"""

from __future__ import annotations

import csv
import gzip
import io
import json
import os
import re
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from rigid_env.evaluation.config import EvaluationConfig
from rigid_env.evaluation.runner import _Task
from rigid_env.fileio import atomic_write, check_owner

__all__ = ["CSV_FLOAT_FORMAT", "read_csv"]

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
TOOL = "rigid-env evaluate"
"""The ``"tool"`` entry of an evaluation's ``config.json`` (see
:func:`rigid_env.fileio.check_owner`)."""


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
    # a train run's or a suite's folder, or a config.json of someone else's: never ours to
    # replace or resume (--force would delete the run's config.json)
    check_owner(out, TOOL)
    if resume and not (out / "config.json").is_file():
        what = "does not exist" if not out.exists() else "has no config.json of an earlier run"
        raise ValueError(
            f"--resume: nothing to resume in {str(out)!r}: it {what} (check --out, or drop "
            "--resume to start a new run)"
        )


def stored_run(out: Path) -> tuple[EvaluationConfig, dict[str, Any]]:
    """The experiment stored in ``out/config.json`` and the whole document (for ``--resume``).

    It only reads: no stored policy is built here (dotted-path factories are refused by
    :func:`~rigid_env.evaluation.run_evaluation` unless the caller gives them again).
    """
    _check_out(out, resume=True)
    cfg_path = out / "config.json"
    try:
        stored = json.loads(cfg_path.read_text())
        return EvaluationConfig.from_json(stored["experiment"]), dict(stored)
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ValueError(
            f"--resume: {cfg_path} is not the config.json of an evaluation "
            f"({type(exc).__name__}: {exc}); use --force to start over in {str(out)!r}"
        ) from exc


def _prepare_out(out: Path, *, resume: bool, force: bool) -> dict[str, Any] | None:
    """Check and prepare the output folder; return the stored config when resuming."""
    _check_out(out, resume=resume)
    if resume:
        return stored_run(out)[1]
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
