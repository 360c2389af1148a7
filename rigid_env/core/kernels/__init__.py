"""numba kernels: plain arrays in, plain arrays out, a leading episode or framework axis.

They import only numpy, math and numba (and their cache, :mod:`._cache`), never gymnasium,
pettingzoo or the rest of rigid_env, so they can be tested against their numpy oracles (kept in
``tests/``), timed and reused on their own. An episode's (or a framework's) result is computed
serially, so it does not depend on the batch it is in nor on the number of threads that
``numba.prange`` spreads the batch over. ``fastmath`` is off except for one flag, ``reassoc``,
on the few kernels that are long sums (the estimator's cost, Newton matrix and Fisher
information over the measurements; the rigidity solver's secular sums over the vertices): LLVM
may then reorder those additions and vectorise them (2-4x faster). The order it picks is fixed
in the compiled code, so the results stay deterministic and batch- and thread-independent on a
machine; they can differ in the last bits between CPUs with other vector widths (AVX2 against
AVX-512), as LAPACK's do.

Every kernel is decorated with :func:`~rigid_env.core.kernels._cache.cached_njit`: numba's
``njit`` with a cache of this package's own, in one folder per version of the kernel sources
(:func:`kernel_cache_dir`). It never loads code compiled from other sources, never deletes a
folder it did not make, uses a warm cache in a read-only install, and turns any cache fault
(read-only, corrupt file, disk full, no home folder) into a recompile or an uncached run with one
:class:`KernelCacheWarning`; :mod:`rigid_env.core.kernels._cache` says how.
"""

from __future__ import annotations

import operator
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import SupportsIndex

import numba

from rigid_env.core.kernels import _cache, epoch, estimator, fim, rigidity  # noqa: F401
from rigid_env.core.kernels._cache import KernelCacheWarning

__all__ = [
    "KernelCacheWarning",
    "check_num_threads",
    "kernel_cache_dir",
    "kernel_threads",
    "numba_threads_available",
]


def kernel_cache_dir() -> Path | None:
    """The folder this process caches the kernels in (None: uncached); chosen at import.

    ``<NUMBA_CACHE_DIR>/rigid-env/<hash>`` when ``NUMBA_CACHE_DIR`` is set; else
    ``rigid_env/core/kernels/__pycache__/rigid-env/<hash>`` beside the package, or
    ``~/.cache/rigid-env/numba/<hash>`` (``XDG_CACHE_HOME`` is honoured) where that cannot be
    written; a warm folder of the same hash found in one of these is used even if read-only.
    """
    return _cache.FOLDER


def numba_threads_available() -> int:
    """The size of numba's thread pool (``NUMBA_NUM_THREADS``, default: the cores)."""
    # numba.config sets its attributes at import from the environment: no static type for mypy
    return int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]


def check_num_threads(num_threads: object) -> int | None:
    """``num_threads`` validated: None (numba's default) or an int in [1, cores numba saw]."""
    if num_threads is None:
        return None
    top = numba_threads_available()
    n: int | None = None  # int and numpy integers; not floats, bools or numpy bools
    if not isinstance(num_threads, bool) and isinstance(num_threads, SupportsIndex):
        try:
            n = operator.index(num_threads)
        except TypeError:  # numpy bools have __index__ but refuse it
            n = None
    if n is None or n < 1:
        raise ValueError(f"num_threads must be None or an integer >= 1, got {num_threads!r}")
    if n > top:
        raise ValueError(
            f"num_threads must be at most {top} (numba's thread pool on this machine; set "
            f"NUMBA_NUM_THREADS to change it), got {num_threads}"
        )
    return n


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
