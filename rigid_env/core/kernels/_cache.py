"""The kernels' numba cache: a folder of its own per version of the kernel sources.

numba's ``cache=True`` keys a function on its own source file only (a kernel whose callee in
another file changed would load stale machine code); it takes the first folder that it can
write among ``NUMBA_CACHE_DIR``, the source's ``__pycache__`` and the user's cache, so a
read-only choice falls back to a folder that another version may have filled; where none is
writable it refuses to define the function (a read-only install crashes at import, even with a
warm cache); and an unreadable cache file (truncated, empty) or an unwritable one (disk full)
raises inside the first call of the kernel, in every later process too. So the kernels are
decorated with :func:`cached_njit`, which gives each one a :class:`KernelCache` in place of
numba's cache:

- **One folder**, ``<parent>/<tag>``: ``tag`` hashes every kernel source file and the numba and
  numpy versions (:func:`source_tag`), so any edit compiles all kernels afresh, once. The folder
  is chosen once per process, at import (:func:`choose_folder`), and is the only place where
  numba reads or writes these kernels. Its entries do not depend on where it lies (numba's add a
  hash of the source folder's path), so a cache built into an image or copied still loads.
- **Parents**, in order: ``$NUMBA_CACHE_DIR/rigid-env`` when it is set (then the only parent
  written); ``rigid_env/core/kernels/__pycache__/rigid-env`` beside the package;
  ``~/.cache/rigid-env/numba`` (``XDG_CACHE_HOME`` honoured). A folder made by this code for
  the tag (it holds the marker file :data:`MARKER`) is used wherever it is found, read-only too
  (a warm cache in a read-only image is used, not recompiled); else the folder is made, with its
  marker, in the first parent where that works; else the kernels run uncached (they compile in
  every process), with a warning.
- **Pruning** never deletes what this code did not make: only folders named like a tag and
  holding the marker, in the parent in use; the :data:`KEEP` most recently used stay (each
  import touches its marker), so that versions sharing a parent do not delete each other's.
- **Faults**: a cache file written with a sha256 of its contents; one that does not parse or
  whose checksum fails, or any error loading it, is a miss: the kernel compiles and its entry is
  rewritten. An error writing (read-only folder, disk full) leaves the kernel compiled and
  uncached. Each kind of fault warns once per process (:class:`KernelCacheWarning`), naming
  the folder; none changes a result.

This relies on numba's cache classes (``numba.core.caching``: the locator, ``CacheImpl``,
``IndexDataCacheFile``), which are stable since numba 0.49 but not a public API.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import inspect
import os
import pickle
import re
import shutil
import sys
import tempfile
import uuid
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numba.core.caching import (
    CompileResultCacheImpl,
    FunctionCache,
    IndexDataCacheFile,
    _CacheLocator,
)

__all__ = ["FOLDER", "KEEP", "MARKER", "KernelCache", "KernelCacheWarning", "cached_njit"]

_HERE = Path(__file__).resolve().parent

MARKER = ".rigid-env-kernel-cache"
"""The file that marks a folder as made by this code (its first line is :data:`_MARKER_HEAD`)."""

_MARKER_HEAD = "rigid-env numba kernel cache"

KEEP = 4
"""Folders of this code kept in a parent, the current one included: the most recently used."""

_TAG = re.compile(r"[0-9a-f]{16}")
_DIGEST = 32  # bytes of the sha256 that heads each cache file


class KernelCacheWarning(RuntimeWarning):
    """The kernel cache cannot be used: the kernels compile afresh or run uncached."""


_warned: set[tuple[str, str]] = set()
_unwritable: set[str] = set()


def _warn_once(kind: str, folder: object, text: str) -> None:
    if (kind, str(folder)) not in _warned:
        _warned.add((kind, str(folder)))
        warnings.warn(text, KernelCacheWarning, stacklevel=3)


def source_tag(files: list[Path] | None = None) -> str:
    """A hash of the kernel sources (default: every ``*.py`` here), numba's and numpy's versions."""
    h = hashlib.sha256(f"{numba.__version__} {np.__version__}".encode())
    for f in sorted(_HERE.glob("*.py") if files is None else files):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _parents() -> tuple[list[Path], list[Path]]:
    """Where a warm cache is looked for, and where a new one may be made, in order."""
    beside = _HERE / "__pycache__" / "rigid-env"
    if os.environ.get("NUMBA_CACHE_DIR"):
        user = Path(os.environ["NUMBA_CACHE_DIR"]) / "rigid-env"
        return [user, beside], [user]
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    if os.path.isabs(xdg):  # a relative one is ignored, as the XDG spec says
        home = Path(xdg)
    elif os.environ.get("HOME") == "":  # set empty: no home (Python would say "/")
        return [beside], [beside]
    else:
        try:
            home = Path.home() / ".cache"
        except (RuntimeError, KeyError):  # no HOME and no passwd entry
            return [beside], [beside]
    if not home.is_absolute():  # a relative HOME: not the current folder
        return [beside], [beside]
    user = home / "rigid-env" / "numba"
    return [beside, user], [beside, user]


def _is_ours(folder: Path) -> bool:
    """Whether ``folder`` is a cache folder made by this code (it holds the marker)."""
    try:
        with open(folder / MARKER, encoding="utf-8") as f:
            return f.readline().rstrip("\n") == _MARKER_HEAD
    except (OSError, UnicodeDecodeError):
        return False


def _writable(folder: Path) -> bool:
    try:
        tempfile.TemporaryFile(dir=folder).close()
        return True
    except OSError:
        return False


def _make(folder: Path) -> bool:
    """Make ``folder`` with its marker (atomically: never without it); whether it is ours and
    writable now. A folder that exists and is not ours is left alone."""
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        if not folder.exists():
            new = folder.parent / f".new-{folder.name}-{uuid.uuid4().hex[:8]}"
            new.mkdir()
            try:
                (new / MARKER).write_text(
                    f"{_MARKER_HEAD}\nmade by rigid_env.core.kernels for the kernel sources "
                    f"{folder.name}; safe to delete\n",
                    encoding="utf-8",
                )
                os.rename(new, folder)  # fails where another process made it meanwhile
            except OSError:
                shutil.rmtree(new, ignore_errors=True)
    except OSError:
        return False
    return _is_ours(folder) and _writable(folder)


def _prune(parent: Path, current: Path, keep: int = KEEP) -> list[Path]:
    """Remove this code's folders in ``parent`` beyond the ``keep`` most recently used ones.

    Only folders named like a tag and holding the marker; ``current`` always stays. Returns the
    folders removed (best effort: an error leaves a folder where it is).
    """
    found: list[tuple[float, Path]] = []
    try:
        entries = list(parent.iterdir())
    except OSError:
        return []
    for p in entries:
        if p.name == current.name or not _TAG.fullmatch(p.name) or p.is_symlink():
            continue
        if p.is_dir() and _is_ours(p):
            try:
                found.append(((p / MARKER).stat().st_mtime, p))
            except OSError:
                continue
    found.sort(reverse=True)
    removed = []
    for _, p in found[max(keep - 1, 0) :]:
        shutil.rmtree(p, ignore_errors=True)
        removed.append(p)
    return removed


def choose_folder() -> Path | None:
    """The folder the kernels are cached in for this process (None: uncached); see the module."""
    tag = source_tag()
    look, make = _parents()
    for parent in look:
        folder = parent / tag
        if _is_ours(folder):
            if _writable(folder):  # a read-only (warm) folder is used as it is
                with contextlib.suppress(OSError):
                    os.utime(folder / MARKER)  # used now: kept by _prune
                _prune(parent, folder)
            return folder
    for parent in make:
        folder = parent / tag
        if _make(folder):
            _prune(parent, folder)
            return folder
    _warn_once(
        "none",
        make,
        "rigid-env: no folder for the numba kernel cache can be written "
        f"({', '.join(str(p) for p in make)}): the kernels compile in every process (about a "
        "minute); set NUMBA_CACHE_DIR to a writable folder",
    )
    return None


@functools.cache
def _file_hash(path: str) -> bytes:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).digest()


class _KernelLocator(_CacheLocator):
    """numba's cache locator for a kernel: always :data:`FOLDER`, never a fallback."""

    def __init__(self, py_func: Any, py_file: str, folder: Path) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._folder = folder

    def ensure_cache_path(self) -> None:
        if not self._folder.is_dir():  # pruned by another version meanwhile: made again, marked
            _make(self._folder)
        tempfile.TemporaryFile(dir=self._folder).close()  # numba's check that it is writable

    def get_cache_path(self) -> str:
        return str(self._folder)

    def get_source_stamp(self) -> bytes:
        return _file_hash(self._py_file)

    def get_disambiguator(self) -> str:
        return str(self._lineno)


class _KernelCacheImpl(CompileResultCacheImpl):
    def __init__(self, py_func: Any, folder: Path) -> None:
        # numba's CacheImpl.__init__, with our locator in place of its search over locators
        self._lineno = py_func.__code__.co_firstlineno
        source = inspect.getfile(py_func)
        self._locator = _KernelLocator(py_func, source, folder)
        modname = os.path.splitext(os.path.basename(source))[0]
        fullname = f"{modname}.{py_func.__qualname__}"
        self._filename_base = self.get_filename_base(fullname, getattr(sys, "abiflags", ""))


def _corrupt(path: str, reason: object) -> None:
    folder = os.path.dirname(path)
    _warn_once(
        "read",
        folder,
        f"rigid-env: the numba kernel cache in {folder} holds a corrupt file "
        f"({os.path.basename(path)}: {reason}); its kernels compile afresh and are rewritten",
    )


class _CheckedCacheFile(IndexDataCacheFile):
    """numba's index (``.nbi``) and data (``.nbc``) files, each with a sha256 of its payload.

    A file that cannot be read, does not parse or fails its checksum is a miss (and is
    overwritten when the kernel has compiled), never an error.
    """

    def _save_index(self, overloads: dict[Any, str]) -> None:
        payload = self._dump((self._source_stamp, overloads))
        with self._open_for_write(self._index_path) as f:
            pickle.dump(self._version, f, protocol=-1)
            f.write(hashlib.sha256(payload).digest())
            f.write(payload)

    def _load_index(self) -> dict[Any, str]:
        try:
            with open(self._index_path, "rb") as f:
                version = pickle.load(f)
                digest = f.read(_DIGEST)
                payload = f.read()
        except FileNotFoundError:
            return {}
        except Exception as exc:  # unreadable, or not a pickle (empty, truncated, garbage)
            _corrupt(self._index_path, f"{type(exc).__name__}: {exc}")
            return {}
        if version != self._version:  # another numba (not in a tagged folder, but cheap)
            return {}
        if hashlib.sha256(payload).digest() != digest:
            _corrupt(self._index_path, "checksum mismatch")
            return {}
        stamp, overloads = pickle.loads(payload)
        return overloads if stamp == self._source_stamp else {}

    def _save_data(self, name: str, data: Any) -> None:
        payload = self._dump(data)
        with self._open_for_write(self._data_path(name)) as f:
            f.write(hashlib.sha256(payload).digest())
            f.write(payload)

    def _load_data(self, name: str) -> Any:
        path = self._data_path(name)
        with open(path, "rb") as f:  # an OSError here is a miss in numba's load()
            blob = f.read()
        if hashlib.sha256(blob[_DIGEST:]).digest() != blob[:_DIGEST]:
            _corrupt(path, "checksum mismatch")
            return None
        return pickle.loads(blob[_DIGEST:])


class KernelCache(FunctionCache):
    """numba's per-function cache, in ``folder`` only, and never raising.

    A load that fails (corrupt file, a machine-code blob LLVM refuses) is a miss: the kernel
    compiles; a save that fails (read-only folder, disk full) leaves it uncached, and this
    process stops writing to ``folder``. Each warns once per process.
    """

    def __init__(self, py_func: Any, folder: Path) -> None:
        # numba's Cache.__init__, with our CacheImpl and cache-file classes
        self._name = repr(py_func)
        self._py_func = py_func
        self._impl = _KernelCacheImpl(py_func, folder)
        self._cache_path = str(folder)
        self._cache_file = _CheckedCacheFile(
            cache_path=self._cache_path,
            filename_base=self._impl.filename_base,
            source_stamp=self._impl.locator.get_source_stamp(),
        )
        self.enable()

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        try:
            return super().load_overload(sig, target_context)
        except Exception as exc:
            _warn_once(
                "read",
                self._cache_path,
                f"rigid-env: the numba kernel cache in {self._cache_path} cannot be read "
                f"({type(exc).__name__}: {exc}); its kernels compile afresh",
            )
            return None

    def save_overload(self, sig: Any, data: Any) -> None:
        if self._cache_path in _unwritable:
            return
        try:
            super().save_overload(sig, data)
        except Exception as exc:
            _unwritable.add(self._cache_path)
            _warn_once(
                "write",
                self._cache_path,
                f"rigid-env: the numba kernel cache in {self._cache_path} cannot be written "
                f"({type(exc).__name__}: {exc}); the kernels this process compiles are not "
                "cached (set NUMBA_CACHE_DIR to a writable folder with free space)",
            )


FOLDER: Path | None = choose_folder()
"""The folder this process caches the kernels in (None: uncached; chosen at import)."""


def cached_njit(**options: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit(**options)`` with the kernels' cache in :data:`FOLDER` (see the module)."""
    if "cache" in options:
        raise TypeError("cached_njit takes no 'cache' option: it always caches in FOLDER")

    def wrap(py_func: Callable[..., Any]) -> Any:
        dispatcher = numba.njit(**options)(py_func)
        if FOLDER is not None:
            # what numba's Dispatcher.enable_caching does (cache=True), with our cache class
            dispatcher._cache = KernelCache(py_func, FOLDER)
        return dispatcher

    return wrap
