"""numba kernels: plain arrays in, plain arrays out, a leading episode or framework axis.

They import only numpy, math and numba, never gymnasium, pettingzoo or the rest of rigid_env,
so they can be tested against their numpy oracles (kept in ``tests/``), timed and reused on
their own. Every kernel is ``@numba.njit(cache=True)``, and an episode's (or a framework's)
result is computed serially, so it does not depend on the batch it is in nor on the number of
threads that ``numba.prange`` spreads the batch over. ``fastmath`` is off except for one flag,
``reassoc``, on the few kernels that are long sums (the estimator's cost, Newton matrix and
Fisher information over the measurements; the rigidity solver's secular sums over the
vertices): LLVM may then reorder those additions and vectorise them (2-4x faster). The order it
picks is fixed in the compiled code, so the results stay deterministic and batch- and
thread-independent on a machine; they can differ in the last bits between CPUs with other
vector widths (AVX2 against AVX-512), as LAPACK's do.

numba's cache keys a function on its own source file only, so a kernel whose callee in another
file changed would load stale machine code. The kernels are therefore cached in a folder named
after a hash of every kernel source file (:func:`kernel_cache_dir`): any change to any kernel
compiles them all afresh, once.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numba
import numpy as np

__all__ = [
    "check_num_threads",
    "kernel_cache_dir",
    "kernel_threads",
    "numba_threads_available",
]

_HERE = Path(__file__).resolve().parent


def _source_hash(files: list[Path]) -> str:
    """A hash of the kernel sources and of the numba and numpy versions they compile with."""
    h = hashlib.sha256(f"{numba.__version__} {np.__version__}".encode())
    for f in sorted(files):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def kernel_cache_dir() -> Path:
    """Where numba caches the kernels: a folder per version of the kernel sources.

    ``<NUMBA_CACHE_DIR>/rigid-env-<hash>`` when the user set ``NUMBA_CACHE_DIR``; else
    ``rigid_env/core/kernels/__pycache__/numba-<hash>`` (numba's own default place) when writable;
    else ``~/.cache/rigid-env/numba-<hash>`` (``XDG_CACHE_HOME`` is honoured).
    """
    tag = _source_hash(list(_HERE.glob("*.py")))
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"]) / f"rigid-env-{tag}"
    local = _HERE / "__pycache__"
    try:
        local.mkdir(exist_ok=True)
        if os.access(local, os.W_OK):
            return local / f"numba-{tag}"
    except OSError:
        pass
    home = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return home / "rigid-env" / f"numba-{tag}"


def _prune_stale(current: Path) -> None:
    """Remove the caches of earlier kernel versions beside ``current`` (best effort)."""
    prefix = current.name.rsplit("-", 1)[0] + "-"
    try:
        for old in current.parent.glob(prefix + "*"):
            if old != current and old.is_dir():
                shutil.rmtree(old, ignore_errors=True)
    except OSError:
        pass


def numba_threads_available() -> int:
    """The size of numba's thread pool (``NUMBA_NUM_THREADS``, default: the cores)."""
    # numba.config sets its attributes at import from the environment: no static type for mypy
    return int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]


def check_num_threads(num_threads: object) -> int | None:
    """``num_threads`` validated: None (numba's default) or an int in [1, cores numba saw]."""
    if num_threads is None:
        return None
    top = numba_threads_available()
    if (
        isinstance(num_threads, (bool, np.bool_))
        or not isinstance(num_threads, (int, np.integer))
        or num_threads < 1
    ):
        raise ValueError(f"num_threads must be None or an integer >= 1, got {num_threads!r}")
    if num_threads > top:
        raise ValueError(
            f"num_threads must be at most {top} (numba's thread pool on this machine; set "
            f"NUMBA_NUM_THREADS to change it), got {num_threads}"
        )
    return int(num_threads)


@contextmanager
def kernel_threads(num_threads: int | None) -> Iterator[None]:
    """Run the enclosed kernels on ``num_threads`` threads (None: leave numba's setting)."""
    if num_threads is None:
        yield
        return
    old = numba.get_num_threads()
    numba.set_num_threads(num_threads)
    try:
        yield
    finally:
        numba.set_num_threads(old)


# Decorate the kernels with numba's cache pointed at kernel_cache_dir(): the locator reads
# numba.config.CACHE_DIR when a cached function is defined, so the setting is needed only while
# the kernel modules are imported, and other libraries' numba caches are left where they are.
_CACHE = kernel_cache_dir()
_prune_stale(_CACHE)
_config: Any = numba.config  # attributes set at import from the environment (untyped)
_saved = _config.CACHE_DIR
_config.CACHE_DIR = str(_CACHE)
try:
    from rigid_env.core.kernels import epoch, estimator, fim, rigidity  # noqa: F401
finally:
    _config.CACHE_DIR = _saved
