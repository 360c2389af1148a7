"""numba kernels: plain arrays in, plain arrays out, a leading episode or framework axis.

They import only numpy, math and numba, never gymnasium, pettingzoo or the rest of rigid_env,
so they can be tested against their numpy oracles (kept in ``tests/``), timed and reused on
their own. Every kernel is ``@numba.njit(cache=True)`` without ``fastmath``: an episode's (or
a framework's) result is computed serially, so it does not depend on the batch it is in nor
on the number of threads that ``numba.prange`` spreads the batch over.
"""
