"""Crash-safe file writes, a folder lock and the folder's owner, shared by the commands.

:func:`atomic_write` writes to a temporary name in the same folder, fsyncs it and renames it
over the target, so that the target is always either its old content or the new, complete one
(a ``kill -9`` or a full disk leaves at worst a ``.tmp-*`` file, never a truncated target).
:class:`FolderLock` keeps a second run out of a folder that a first run is writing to.
:func:`folder_owner` tells which command wrote a folder (the ``"tool"`` entry of its
``config.json``, ``suite.json`` or ``select.json``), so that ``--force`` replaces only a folder
of its own command (:func:`check_owner`).
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from types import TracebackType

__all__ = [
    "MARKER_NAMES",
    "TOOL_KEY",
    "FolderBusyError",
    "FolderLock",
    "atomic_write",
    "check_owner",
    "folder_owner",
    "fsync_dir",
]

TOOL_KEY = "tool"
"""The entry of ``config.json`` / ``suite.json`` / ``select.json`` naming the command that
wrote the folder: ``"rigid-env evaluate"``, ``"rigid-env train"``, ``"rigid-env suite"`` or
``"rigid-env select"``."""

MARKER_NAMES = ("suite.json", "select.json", "config.json")
"""The files that mark a command's folder, in the order :func:`folder_owner` reads them."""
LOCK_NAMES = (".evaluate.lock", ".train.lock", ".suite.lock", ".select.lock")
"""The commands' lock files: they alone do not make a folder non-empty."""


def fsync_dir(path: Path) -> None:
    """fsync a folder, so that a rename in it survives a crash (a no-op where unsupported)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # not supported everywhere (Windows): the rename is still atomic
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _umask() -> int:
    """The process's umask (read by setting it and setting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that ``path`` is either absent (or old) or complete."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=path.suffix)
    try:
        # mkstemp creates the file 0600; give it the mode a plain open() would (0666 - umask)
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


class FolderBusyError(FileExistsError):
    """Another process holds the folder's lock."""


class FolderLock:
    """An exclusive, non-blocking lock on a folder (``fcntl.flock`` on a file in it).

    The operating system releases the lock when its process ends, also on ``kill -9``, so a
    killed run never leaves a stale lock behind. Where ``fcntl`` is missing (Windows) the lock
    does nothing.

    Parameters
    ----------
    folder : path
        The folder (created if missing).
    name : str
        The lock file's name in it.
    what : str
        The command, for the error message.

    Raises
    ------
    FolderBusyError
        On ``__enter__``, when another process holds the lock.
    """

    def __init__(self, folder: str | Path, name: str = ".lock", *, what: str = "rigid-env") -> None:
        self.folder = Path(folder)
        self.path = self.folder / name
        self.what = what
        self._fd: int | None = None
        self._made_folder = self._made_file = False

    def __enter__(self) -> FolderLock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows
            return self
        self._made_folder = not self.folder.exists()
        self.folder.mkdir(parents=True, exist_ok=True)
        for _ in range(10):
            self._made_file = not self.path.exists()
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise FolderBusyError(
                    f"{str(self.folder)!r} is in use by another {self.what} (it holds the lock "
                    f"{self.path.name}); wait for that run to end or choose another --out"
                ) from None
            # a refused run removes the lock file it made (__exit__): if that happened between
            # our open and flock, we hold a lock on a removed file; open the new one
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self._fd = fd
                return self
            os.close(fd)
        raise FolderBusyError(f"{str(self.folder)!r}: cannot take the lock {self.path.name}")

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._fd is None:
            return
        if exc_type is not None:
            # a refused or failed start leaves nothing behind: the lock file it made, and the
            # folder it made if nothing else is in it (so that the corrected rerun can start)
            if self._made_file:
                self.path.unlink(missing_ok=True)
            if self._made_folder:
                with contextlib.suppress(OSError):  # not empty: the run wrote files, keep them
                    self.folder.rmdir()
        os.close(self._fd)  # closing the descriptor releases the flock
        self._fd = None


def _tool_of(path: Path) -> str:
    """The command that wrote ``path`` (a file of :data:`MARKER_NAMES`), or ``"other"``.

    Folders written before the ``"tool"`` entry existed are told by their sections: an
    evaluation's ``config.json`` holds ``"experiment"``, a training run's ``"train"``; a
    ``suite.json`` holds ``"scenarios"``.
    """
    try:
        doc = json.loads(path.read_bytes())
    except (OSError, ValueError, UnicodeDecodeError):
        return "other"
    if not isinstance(doc, dict):
        return "other"
    tool = doc.get(TOOL_KEY)
    if isinstance(tool, str) and tool.startswith("rigid-env "):
        return tool
    if path.name == "suite.json":
        return "rigid-env suite" if "scenarios" in doc else "other"
    if path.name != "config.json":  # select.json has always had its "tool" entry
        return "other"
    if "experiment" in doc:
        return "rigid-env evaluate"
    if "train" in doc:
        return "rigid-env train"
    return "other"


def folder_owner(folder: str | Path) -> str | None:
    """Which command wrote ``folder``.

    Returns
    -------
    str or None
        ``"rigid-env evaluate"``, ``"rigid-env train"``, ``"rigid-env suite"`` or
        ``"rigid-env select"``; ``"other"`` when it holds a file of :data:`MARKER_NAMES` that
        none of them wrote; ``"files"`` when it holds other files only; None when it is
        missing or empty (lock files aside).
    """
    folder = Path(folder)
    if not folder.is_dir():
        return None
    for name in MARKER_NAMES:
        if (folder / name).exists():
            return _tool_of(folder / name)
    if any(p.name not in LOCK_NAMES for p in folder.iterdir()):
        return "files"
    return None


def check_owner(folder: str | Path, tool: str, *, foreign_files: bool = True) -> None:
    """Refuse ``folder`` when another command (or no rigid-env command) wrote its config.

    ``tool`` is the command that is about to write, e.g. ``"rigid-env evaluate"``;
    ``foreign_files=False`` also refuses a folder of other files (a command that would
    overwrite a file of the user's, such as the suite's ``README.md``).

    Raises
    ------
    FileExistsError
        One line naming the folder and the command that wrote it.
    """
    owner = folder_owner(folder)
    if owner in (None, tool) or (owner == "files" and foreign_files):
        return
    if owner == "files":
        what = "files that rigid-env did not write"
    elif owner == "other":
        name = next(n for n in MARKER_NAMES if (Path(folder) / n).exists())
        what = f"a {name} that rigid-env did not write"
    else:
        what = f"the output of {owner}"
    raise FileExistsError(
        f"output folder {str(folder)!r} holds {what}; {tool} does not write into it (not "
        "even with --force, which replaces only its own runs): choose another --out"
    )
