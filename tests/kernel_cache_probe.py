"""A fresh process's view of the kernel cache, for ``tests/test_kernel_cache.py``.

Run as a script in a subprocess (whose environment sets ``PYTHONPATH``, ``HOME``,
``NUMBA_CACHE_DIR`` as the test needs): it imports the kernels, optionally runs the reference
rollout (:func:`ref_hash`), and prints one JSON line: where the kernels are cached, numba's cache
hits and misses, the cache warnings raised, and the rollout's hash.

``--enospc`` makes every file written under the kernel cache folder fail with ``ENOSPC`` (a full
disk), as a 2 MB tmpfs would, after the import.
"""

from __future__ import annotations

import argparse
import builtins
import errno
import hashlib
import json
import os
import warnings
from typing import Any


def ref_hash() -> str:
    """sha256 over a fixed rollout: the rsv planner on two seeds, then the batched env (8 envs).

    Every number the rollout produces (observations, rewards, the actions taken) goes into the
    hash, so stale or corrupt machine code in any kernel these paths run changes it.
    """
    import numpy as np
    from gymnasium.spaces import MultiDiscrete

    from rigid_env.baselines import make_policy
    from rigid_env.core.config import ScenarioConfig
    from rigid_env.envs.gym_env import RSSLocalizationEnv
    from rigid_env.envs.vector_env import RSSLocalizationVectorEnv

    h = hashlib.sha256()
    scenario = ScenarioConfig(horizon_epochs=40)
    env = RSSLocalizationEnv(scenario)
    policy = make_policy("rsv", solver="exact")
    for seed in (0, 1):
        obs, _ = env.reset(seed=seed)
        policy.reset(seed=seed)
        h.update(obs.tobytes())
        while True:
            action = np.asarray(policy.act(env.state))
            obs, reward, term, trunc, _ = env.step(action)
            for a in (action, obs, np.float64(reward)):
                h.update(np.ascontiguousarray(a).tobytes())
            if term or trunc:
                break
    env.close()
    venv = RSSLocalizationVectorEnv(8, scenario, num_threads=1)
    obs, _ = venv.reset(seed=0)
    h.update(obs.tobytes())
    rng = np.random.default_rng(0)
    space = venv.single_action_space
    assert isinstance(space, MultiDiscrete)
    nvec = np.asarray(space.nvec)
    for _ in range(scenario.horizon_epochs):
        actions = rng.integers(0, nvec, size=(8, scenario.num_uavs))
        step = venv.step(actions)
        for a in (actions, *step[:4]):
            h.update(np.ascontiguousarray(a).tobytes())
    venv.close()
    return h.hexdigest()


def _dispatchers() -> list[Any]:
    """Every numba kernel of ``rigid_env.core.kernels``."""
    import importlib

    from numba.core.dispatcher import Dispatcher

    out = []
    for name in ("epoch", "estimator", "fim", "rigidity"):
        mod = importlib.import_module(f"rigid_env.core.kernels.{name}")
        for obj in vars(mod).values():
            if isinstance(obj, Dispatcher) and obj.py_func.__module__ == mod.__name__:
                out.append(obj)
    return out


def _full_disk(root: str) -> None:
    """Writes under ``root`` fail as on a full disk (``open`` is how numba writes its files)."""
    real_open = builtins.open

    def open_(file: Any, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
        writes = isinstance(file, (str, os.PathLike)) and any(c in mode for c in "wax+")
        if writes and os.path.abspath(os.fspath(file)).startswith(root):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), os.fspath(file))
        return real_open(file, mode, *args, **kwargs)

    builtins.open = open_


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--rollout", action="store_true", help="run ref_hash()")
    p.add_argument("--enospc", action="store_true", help="a full disk under the cache folder")
    args = p.parse_args()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        import rigid_env
        from rigid_env.core import kernels

        cache = kernels.kernel_cache_dir()
        if args.enospc:
            assert cache is not None
            _full_disk(os.path.abspath(cache))
        digest = ref_hash() if args.rollout else None
    disps = _dispatchers()
    print(
        json.dumps(
            {
                "file": rigid_env.__file__,
                "cache": None if cache is None else str(cache),
                "cache_paths": sorted({str(d.stats.cache_path) for d in disps}),
                "hits": sum(sum(d.stats.cache_hits.values()) for d in disps),
                "misses": sum(sum(d.stats.cache_misses.values()) for d in disps),
                "hit_names": sorted(
                    f"{d.py_func.__module__.rsplit('.', 1)[-1]}.{d.py_func.__qualname__}"
                    for d in disps
                    if sum(d.stats.cache_hits.values())
                ),
                "warnings": [
                    f"{w.category.__name__}: {w.message}"
                    for w in caught
                    if "cache" in str(w.message).lower()
                ],
                "hash": digest,
            }
        )
    )


if __name__ == "__main__":
    main()
