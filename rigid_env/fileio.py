"""Crash-safe file writes and a folder lock, shared by ``evaluate`` and ``train``.

:func:`atomic_write` writes to a temporary name in the same folder, fsyncs it and renames it
over the target, so that the target is always either its old content or the new, complete one
(a ``kill -9`` or a full disk leaves at worst a ``.tmp-*`` file, never a truncated target).
:class:`FolderLock` keeps a second run out of a folder that a first run is writing to.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from types import TracebackType

__all__ = ["FolderBusyError", "FolderLock", "atomic_write", "fsync_dir"]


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

    def __enter__(self) -> FolderLock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows
            return self
        self.folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise FolderBusyError(
                f"{str(self.folder)!r} is in use by another {self.what} (it holds the lock "
                f"{self.path.name}); wait for that run to end or choose another --out"
            ) from None
        self._fd = fd
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor releases the flock
            self._fd = None
