"""What a training run needs, checked before ``rigid-env train`` writes anything.

A run is refused, with the reason, when one PPO rollout holds more timesteps than the whole
run, when its estimated memory exceeds ``TrainConfig.max_memory_gib`` (default: the machine's
physical memory), when it would write more than :data:`MAX_CHECKPOINTS` checkpoints, or ask
for more torch threads than the CPUs it may use. The estimates (:func:`memory_estimate`) are
sums of the large arrays of SB3's PPO and of the envs, above what the process holds by at most
a factor of about two (measured for the envs: :data:`ENV_GRID_ARRAYS`); they exist to turn a run
that cannot fit (``--num-envs 100000``) into one clear line instead of a swap storm or an
``_ArrayMemoryError`` minutes later. See docs/method.md, "Training bounds".
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

from rigid_env.core.config import EstimatorConfig, ScenarioConfig, estimator_for
from rigid_env.core.observation import agent_obs_bounds, obs_bounds

if TYPE_CHECKING:
    from rigid_env.agents.ppo import TrainConfig

__all__ = [
    "ENV_COPY_BASE_BYTES",
    "MAX_CHECKPOINTS",
    "MAX_TORCH_THREADS",
    "SUBPROC_WORKER_BYTES",
    "available_cores",
    "check_resources",
    "check_torch_threads",
    "checkpoint_bytes",
    "expected_state_shapes",
    "memory_estimate",
    "param_count",
    "parameter_shapes",
    "physical_memory",
]

SHARED_EXTRACTOR_PREFIXES = (
    "features_extractor.",
    "pi_features_extractor.",
    "vf_features_extractor.",
)
"""The names under which SB3's ``state_dict`` lists one features extractor shared by the policy
and value networks (the first owns the parameters; the others are aliases)."""
MAX_TORCH_THREADS = 1024
"""Largest ``torch_threads`` of a run config anywhere (``TrainConfig``, ``MarlConfig``); a run is
also refused above the CPUs it may use (:func:`check_resources`, :func:`check_torch_threads`):
more threads than cores only oversubscribe them, and 100000 made libgomp run out of memory."""
MAX_CHECKPOINTS = 10_000
"""Most checkpoints one run may write (``timesteps // checkpoint_every``): each is a full model
(weights and Adam state) that ``--resume`` reads again to find the newest complete one, and a
small interval with a large budget fills the disk (which is checked too)."""
ENV_COPY_BASE_BYTES = 16 * 1024
"""Memory of one env copy besides its estimator grid [bytes]."""
ENV_GRID_ARRAYS = 2
"""Float64 arrays of the estimator grid's size counted per env copy. Measured (resident memory
after reset and 5 steps, per copy): the batched env 36-40 KiB with the default 51 x 51 grid,
103 KiB with 101 x 101, 340 KiB with 201 x 201 (about one grid array and 16 KiB); single envs
(``--vec dummy``) 50 KiB with the default grid. Two arrays and :data:`ENV_COPY_BASE_BYTES`
(58, 176, 648 KiB) stay above each, by at most a factor of two."""
SUBPROC_WORKER_BYTES = 200 * 2**20
"""Memory of one ``--vec subproc`` worker process (Python, numpy, numba, the kernels) [bytes]."""


def available_cores() -> int:
    """The CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def check_torch_threads(threads: int) -> None:
    """``ValueError`` when ``threads`` (a run's ``torch_threads``) exceeds the CPUs this process
    may use (:func:`available_cores`; 0, torch's default, always passes)."""
    cores = available_cores()
    if threads > cores:
        raise ValueError(
            f"torch_threads={threads} exceeds the {cores} CPU(s) this process may use: give at "
            f"most {cores} (0: torch's default)"
        )


def physical_memory() -> int | None:
    """The machine's physical memory [bytes], or None where the OS does not say."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):  # no sysconf (Windows) or no such name
        return None


def _sizes(cfg: TrainConfig, scenario: ScenarioConfig) -> tuple[int, int, int, int]:
    """Observation size ``D``, action entries per slot, logits per slot, slots per copy (the
    shared mode: the per-agent observation, its identity included, one slot per UAV)."""
    bounds = obs_bounds if cfg.mode == "central" else agent_obs_bounds
    obs_dim = int(bounds(scenario.num_uavs, cfg.observation_config)[0].size)
    if cfg.mode == "central":
        return obs_dim, scenario.num_uavs, scenario.num_uavs * scenario.num_headings, 1
    return obs_dim, 1, scenario.num_headings, scenario.num_uavs


def expected_state_shapes(cfg: TrainConfig, scenario: ScenarioConfig) -> dict[str, tuple[int, ...]]:
    """The ``state_dict`` shapes of the SB3 ``MlpPolicy`` of a run, from its configs alone.

    SB3's ``ActorCriticPolicy`` with ``net_arch=[h1, ..., hn]``: separate policy and value
    MLPs (``Linear``, ``Tanh`` alternating, so the Linear layers are at even indices), the
    action head (logits of every sub-action) and the value head. The weights of a model file
    are checked against these before anything of the file's own sizes is allocated.
    """
    obs_dim, _, logits, _ = _sizes(cfg, scenario)
    shapes: dict[str, tuple[int, ...]] = {}
    width0 = obs_dim
    if cfg.features == "cnn":
        from rigid_env.agents.extractors import cnn_features_dim, cnn_shapes

        cells = cfg.likelihood_cells
        cnn = cnn_shapes(obs_dim, scenario.num_uavs, cells)
        # one extractor shared by both networks; SB3's state_dict lists it under three names
        for prefix in SHARED_EXTRACTOR_PREFIXES:
            shapes.update({prefix + k: v for k, v in cnn.items()})
        width0 = cnn_features_dim(obs_dim, scenario.num_uavs, cells)
    for net in ("policy_net", "value_net"):
        width = width0
        for j, h in enumerate(cfg.net_arch):
            shapes[f"mlp_extractor.{net}.{2 * j}.weight"] = (h, width)
            shapes[f"mlp_extractor.{net}.{2 * j}.bias"] = (h,)
            width = h
    last = cfg.net_arch[-1]
    shapes["action_net.weight"] = (logits, last)
    shapes["action_net.bias"] = (logits,)
    shapes["value_net.weight"] = (1, last)
    shapes["value_net.bias"] = (1,)
    return shapes


def param_count(cfg: TrainConfig, scenario: ScenarioConfig) -> int:
    """Weights of the run's policy and value networks (a shared extractor counted once)."""
    return sum(int(np.prod(s)) for s in parameter_shapes(expected_state_shapes(cfg, scenario)))


def parameter_shapes(state_shapes: dict[str, tuple[int, ...]]) -> list[tuple[int, ...]]:
    """The shapes of ``policy.parameters()``, in order, from :func:`expected_state_shapes`: the
    state dict without the aliases of the shared extractor (the optimizer's parameter list)."""
    aliases = SHARED_EXTRACTOR_PREFIXES[1:]
    return [v for k, v in state_shapes.items() if not k.startswith(aliases)]


def checkpoint_bytes(cfg: TrainConfig, scenario: ScenarioConfig) -> int:
    """Size of one saved model [bytes]: weights and Adam's two moments (float32), plus about
    64 KiB of JSON and torch headers."""
    return 3 * 4 * param_count(cfg, scenario) + 64 * 1024


def _free_disk(out: str | None) -> int | None:
    """Free bytes on the file system of ``out`` (its nearest existing folder), or None."""
    import shutil
    from pathlib import Path

    p = Path(out if out is not None else ".").absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        return shutil.disk_usage(p).free
    except OSError:
        return None


def memory_estimate(
    cfg: TrainConfig,
    scenario: ScenarioConfig,
    estimator: EstimatorConfig | None = None,
) -> dict[str, int]:
    """Estimated memory of a training run [bytes], by part, and their ``"total"``.

    ``rollout_buffer``
        SB3's ``RolloutBuffer``: ``n_steps x slots`` transitions of the observation, the
        action and six scalars (reward, return, episode start, value, log-probability,
        advantage), float32; doubled, since ``get()`` copies it into flat arrays.
    ``envs``
        ``n_envs`` env copies, each :data:`ENV_GRID_ARRAYS` float64 arrays of the estimator's
        grid plus :data:`ENV_COPY_BASE_BYTES`.
    ``network``
        weights, gradients and Adam's two moments (4 float32 per weight), plus the activations
        of one minibatch (forward and backward).
    ``subprocesses``
        ``--vec subproc``: :data:`SUBPROC_WORKER_BYTES` per worker process.
    """
    estimator = estimator_for(scenario, estimator)
    obs_dim, action_dim, logits, per_copy = _sizes(cfg, scenario)
    slots = cfg.n_envs * per_copy
    ny, nx = estimator.grid_shape
    parts = {
        "rollout_buffer": 2 * cfg.n_steps * slots * (obs_dim + action_dim + 6) * 4,
        "envs": cfg.n_envs * (ENV_GRID_ARRAYS * ny * nx * 8 + ENV_COPY_BASE_BYTES),
        "network": 4 * 4 * param_count(cfg, scenario)
        + 3
        * 4
        * min(cfg.batch_size, cfg.n_steps * slots)
        * (obs_dim + 2 * sum(cfg.net_arch) + logits + 1),
        "subprocesses": cfg.n_envs * SUBPROC_WORKER_BYTES if cfg.vec == "subproc" else 0,
    }
    parts["total"] = sum(parts.values())
    return parts


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def check_resources(
    cfg: TrainConfig,
    scenario: ScenarioConfig,
    estimator: EstimatorConfig | None = None,
    *,
    scale: int | None = None,
) -> list[str]:
    """Refuse (``ValueError``, one line with the reason) a run that cannot fit; return notes.

    Checked: one rollout (``n_steps`` x slots SB3 timesteps, slots = ``n_envs`` or
    ``n_envs x I`` in the shared mode) is at most the run's SB3 total, ``timesteps x scale``
    (``scale``: SB3 timesteps per unit of ``timesteps``; default that of a new run, ``I`` in
    the shared mode, whose ``timesteps`` count env steps; 1 for a shared run written before
    that, resumed); the memory estimate
    (:func:`memory_estimate`) is at most ``max_memory_gib`` (None: the machine's physical
    memory, :func:`physical_memory`); at most :data:`MAX_CHECKPOINTS`
    checkpoints, whose size (:func:`checkpoint_bytes`) fits the free disk; ``torch_threads``
    at most :func:`available_cores`; a ``cuda:<index>`` device exists. The notes (to print)
    say what SB3 will do differently from what was asked (no CUDA: it trains on the CPU).
    """
    import torch

    notes: list[str] = []
    _, _, _, per_copy = _sizes(cfg, scenario)
    slots = cfg.n_envs * per_copy
    rollout = cfg.n_steps * slots  # SB3 timesteps
    scale = per_copy if scale is None else scale
    if rollout > cfg.timesteps * scale:
        if scale == per_copy:  # in the unit of --timesteps (env steps)
            what = f"{cfg.n_steps * cfg.n_envs} env steps"
        else:
            what = f"{rollout} timesteps (x {scenario.num_uavs} UAVs)"
        raise ValueError(
            f"one PPO rollout of n_steps={cfg.n_steps} x n_envs={cfg.n_envs} is {what}, more "
            f"than --timesteps {cfg.timesteps}: SB3 would run the whole rollout; lower "
            "--num-envs or --n-steps, or raise --timesteps"
        )
    mem = memory_estimate(cfg, scenario, estimator)
    if cfg.max_memory_gib is not None:
        cap: float | None = cfg.max_memory_gib * 2**30
        limit = f"max_memory_gib={cfg.max_memory_gib:g}"
    else:
        cap = physical_memory()
        limit = f"this machine's {_gib(cap or 0)} of memory (--max-memory-gib to override)"
    net = 4 * 4 * param_count(cfg, scenario)
    if cap is not None and net > cap:
        raise ValueError(
            f"net_arch={list(cfg.net_arch)} needs about {_gib(net)} for its weights, gradients "
            f"and Adam state, more than {limit}; choose smaller layers"
        )
    if cap is not None and mem["total"] > cap:
        parts = ", ".join(f"{k} {_gib(v)}" for k, v in mem.items() if k != "total" and v)
        raise ValueError(
            f"the run's estimated memory is {_gib(mem['total'])} ({parts}), more than "
            f"{limit}: lower --num-envs or --n-steps"
        )
    count = cfg.timesteps // cfg.checkpoint_every if cfg.checkpoint_every else 0
    if count > MAX_CHECKPOINTS:
        raise ValueError(
            f"checkpoint_every={cfg.checkpoint_every} with timesteps={cfg.timesteps} writes "
            f"{count} checkpoints, more than {MAX_CHECKPOINTS} (each a full model, all read "
            f"again by --resume): raise --checkpoint-every to at least "
            f"{-(-cfg.timesteps // MAX_CHECKPOINTS)}"
        )
    disk = (count + 2) * checkpoint_bytes(cfg, scenario)  # + the last checkpoint, model.zip
    free = _free_disk(cfg.out)
    if free is not None and disk > free:
        raise ValueError(
            f"the run's {count + 2} model files need about {_gib(disk)} on disk, more than the "
            f"{_gib(free)} free at {cfg.out}: raise --checkpoint-every or free some space"
        )
    check_torch_threads(cfg.torch_threads)
    device = torch.device("cuda" if cfg.device == "auto" else cfg.device)
    if device.type == "cuda":
        if not torch.cuda.is_available():
            if cfg.device != "auto":
                notes.append(f"--device {cfg.device}: CUDA is not available, training on the CPU")
        elif device.index is not None and device.index >= torch.cuda.device_count():
            raise ValueError(
                f"device={cfg.device!r}: this machine has {torch.cuda.device_count()} CUDA "
                "device(s)"
            )
    return notes
