"""numba kernels: plain arrays in, plain arrays out, a leading episode or framework axis.

They import only numpy, math and numba, never gymnasium, pettingzoo or the rest of rigid_env,
so they can be tested against their numpy oracles (kept in ``tests/``), timed and reused on
their own. Every kernel is ``@numba.njit(cache=True)`` without ``fastmath``: an episode's (or
a framework's) result is computed serially, so it does not depend on the batch it is in nor
on the number of threads that ``numba.prange`` spreads the batch over.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numba

__all__ = ["check_num_threads", "kernel_threads"]


def check_num_threads(num_threads: object) -> int | None:
    """``num_threads`` validated: None (numba's default) or an int in [1, cores numba saw]."""
    if num_threads is None:
        return None
    top = int(numba.config.NUMBA_NUM_THREADS)
    if isinstance(num_threads, bool) or not isinstance(num_threads, int) or num_threads < 1:
        raise ValueError(f"num_threads must be None or an integer >= 1, got {num_threads!r}")
    if num_threads > top:
        raise ValueError(
            f"num_threads must be at most {top} (numba's thread pool on this machine; set "
            f"NUMBA_NUM_THREADS to change it), got {num_threads}"
        )
    return num_threads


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
