"""Compile (or load from numba's cache) every kernel of the envs and planners: ``rigid-env warmup``.

The kernels are cached: the first process that calls one compiles it (about a minute of CPU
for all of them) and writes the machine code to the kernel cache
(:func:`rigid_env.core.kernels.kernel_cache_dir`: beside the package, else the user's cache
directory; under ``NUMBA_CACHE_DIR`` when set); every later process loads it in well under a
second. :func:`warm_up` runs each code path once on a tiny scenario, so that a user (or an
image build, which then ships a warm, read-only cache) pays the compile once, up front, rather
than in the middle of a timed run. (The evaluation harness needs no warm-up: it runs each
policy's first episode alone before starting the other workers.)
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["warm_up"]


def warm_up(*, planners: bool = True) -> float:
    """Run every kernel once (single env, batched env, each reward, the planners); seconds."""
    t0 = time.perf_counter()
    from rigid_env.core.config import EstimatorConfig, RewardConfig, ScenarioConfig
    from rigid_env.core.simulation import Simulation

    scen = ScenarioConfig(horizon_epochs=3)
    for reward in (RewardConfig(), RewardConfig(kind="fim"), RewardConfig(kind="sparse")):
        for batch in (1, 8):  # the serial and the threaded epoch kernel
            sim = Simulation(scen, EstimatorConfig(), reward, batch=batch)
            sim.reset(np.arange(batch), [np.random.default_rng(b) for b in range(batch)])
            sim.step(sim.headings_from_actions(np.full((batch, scen.num_uavs), 20)))
            sim.central_observations()
    if planners:
        from rigid_env.baselines import available_policies, make_policy
        from rigid_env.envs.gym_env import RSSLocalizationEnv

        env = RSSLocalizationEnv(config=scen)
        for name in available_policies():
            options = {"solver": "exact"} if name in ("full_svd", "r", "rs", "rsv") else {}
            policy = make_policy(name, **options)
            env.reset(seed=0)
            policy.reset(seed=0)
            env.step(policy.act(env.state))
    return time.perf_counter() - t0
