"""PPO (stable-baselines3) on the search scenario: the entry point of ``rigid-env train``.

Two modes (method.md section 6):

``central``
    one policy over the Gymnasium env (:class:`rigid_env.envs.gym_env.RSSLocalizationEnv`), one
    ``MultiDiscrete([41] * I)`` action per step (a heading index per UAV);
``shared``
    one policy shared by every UAV, each acting on its own per-agent observation (own block
    first; ``TrainConfig.agent_id`` appends its identity); every ``(episode, UAV)`` pair is one
    SB3 slot: of :class:`rigid_env.agents.sb3_adapters.SharedBatchedVecEnv` (``vec``
    "auto"/"batched": ``n_envs`` episodes in one batched simulation call per step) or of
    :class:`rigid_env.agents.sb3_adapters.ParallelEnvVecEnv` (``vec="pettingzoo"``: ``n_envs``
    copies of :class:`rigid_env.envs.pettingzoo_env.RSSLocalizationParallelEnv`, the earlier path).

``TrainConfig.timesteps`` counts env steps (epochs of one episode) in both modes. In the shared
mode SB3 counts one timestep per slot, ``I`` per env step, so the run asks SB3 for
``timesteps * I`` (``config.json``: ``"timesteps_unit": "env_steps"`` and
``"sb3_total_timesteps"``); checkpoint names and ``curves.csv`` keep SB3's count. A shared run
written before this (no ``timesteps_unit`` in its ``config.json``) counted SB3 timesteps and
resumes as it was, on the PettingZoo copies.

Training episodes end on success (``terminate_on_success``). The discount of PPO is the reward's
``gamma`` (:class:`rigid_env.core.config.RewardConfig`), so the potential-based shaping is exact for
the learner. A run folder holds::

    config.json          the TrainConfig, ScenarioConfig, EstimatorConfig, RewardConfig, versions
    tb/PPO_0/            TensorBoard logs (a resumed run appends to the same folder)
    curves.csv           one row per rollout: return, success rate, search time, throughput
    checkpoints/model_<timesteps>_steps.zip
    model.zip            the final model (written when the run reaches its timesteps)

Usage::

    cfg = TrainConfig(mode="shared", timesteps=100_000, out="out/ppo")
    result = train(cfg, ScenarioConfig(), EstimatorConfig(), RewardConfig(kind="rigidity"))
    result = train(dataclasses.replace(cfg, timesteps=200_000), resume=True)  # continue
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import numbers
import os
import platform
import re
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, NoReturn

import numpy as np

from rigid_env.agents.train_bounds import MAX_TORCH_THREADS, available_cores, check_resources
from rigid_env.core.config import (
    AgentIdKind,
    EstimatorConfig,
    ObservationConfig,
    ObservationKind,
    RewardConfig,
    ScenarioConfig,
    check_compatible,
    check_observation,
    estimator_for,
)
from rigid_env.fileio import TOOL_KEY, FolderLock, atomic_write, check_owner, folder_owner

__all__ = [
    "TrainConfig",
    "TrainResult",
    "load_ppo",
    "load_run_config",
    "make_vec_env",
    "policy_kwargs",
    "save_model",
    "train",
]

Mode = Literal["central", "shared"]

MAX_SEED = 2**32 - 1
"""Largest ``TrainConfig.seed``: SB3 seeds numpy's legacy generator (32-bit seeds)."""
MAX_N_EPOCHS = 1000
"""Largest ``TrainConfig.n_epochs``: more passes over one rollout only hang the run."""

_DEVICE_RE = re.compile(r"^(auto|(cpu|cuda|mps|xpu)(:\d+)?)$")


def check_device(name: str, value: object) -> str:
    """``ValueError`` unless ``value`` is a torch device string this code runs on: "auto",
    "cpu", "cuda", "mps" or "xpu", optionally with an index ("cuda:1")."""
    if not isinstance(value, str) or not _DEVICE_RE.match(value):
        raise ValueError(
            f"{name} must be 'auto', 'cpu', 'cuda', 'mps' or 'xpu' (optionally with an index, "
            f"e.g. 'cuda:1'), got {value!r}"
        )
    return value


def _real(v: object) -> bool:
    """A real number (``numbers.Real``: numpy scalars too), not a bool."""
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """One PPO training run (CleanRL's ``Args``): mode, budget, seed, PPO hyperparameters.

    The scenario, estimator and reward are their own dataclasses (:mod:`rigid_env.core.config`);
    the reward's ``gamma`` is PPO's discount.
    """

    mode: Mode = "central"
    """"central": one policy steers every UAV (Gymnasium env); "shared": one policy shared by
    every UAV, each on its own per-agent observation (the PettingZoo env's; see vec)"""
    timesteps: int = 1_000_000
    """total env steps of the run (epochs of one episode; shared mode: SB3 counts I timesteps,
    one per UAV, per env step, and is asked for timesteps * I)"""
    seed: int = 0
    """seed of PPO (torch, numpy) and of the envs (copy c gets seed + c); in [0, 2**32 - 1]"""
    out: str | None = None
    """run folder (default: a new out/train-<date>-<time>)"""
    n_envs: int = 8
    """env copies stepped together (shared mode: each holds I slots)"""
    vec: Literal["auto", "dummy", "subproc", "batched", "pettingzoo"] = "auto"
    """central mode: "batched" (one numpy-batched RSSLocalizationVectorEnv; what "auto" picks),
    "dummy" (SB3 DummyVecEnv of single envs, one process) or "subproc" (SB3 SubprocVecEnv, one
    process per copy); shared mode: "batched" (n_envs episodes x I UAVs as SB3 slots from one
    simulation call per step; what "auto" picks) or "pettingzoo" ("dummy" too: n_envs copies
    of the PettingZoo env, one step call each)"""
    terminate_on_success: bool = True
    """end a training episode at its first success (method.md section 6)"""
    observation: ObservationKind = "vector"
    """the env observation (rigid_env.core.config.ObservationConfig): "vector" (6 I + 7
    features) or "likelihood" (the vector followed by a likelihood_cells^2 image of the
    estimator's likelihood grid); saved in config.json, so that --resume and the evaluation of
    the model build the same (a config.json without it: "vector")"""
    likelihood_cells: int = 10
    """cells per side of the likelihood image (observation "likelihood" only)"""
    agent_id: AgentIdKind = "none"
    """shared mode: the agent identity appended to each UAV's observation ("none", "onehot",
    "index"; rigid_env.core.config.ObservationConfig); UAVs that start together at one base
    look alike to a shared policy without it (docs/method.md)"""
    features: Literal["flat", "cnn"] = "flat"
    """how the network reads the observation: "flat" (SB3's MlpPolicy: all of it into the MLPs)
    or "cnn" (observation "likelihood" only: the image through two convolutions,
    rigid_env.agents.extractors.LikelihoodCNN, its features beside the vector; docs/method.md;
    a config.json without it: "flat")"""
    learning_rate: float = 3e-4
    """Adam step size"""
    n_steps: int = 256
    """steps per slot and rollout (a rollout holds n_steps x slots transitions)"""
    batch_size: int = 256
    """minibatch size"""
    n_epochs: int = 10
    """passes over each rollout (at most MAX_N_EPOCHS)"""
    gae_lambda: float = 0.95
    """GAE lambda"""
    clip_range: float = 0.2
    """PPO clipping of the probability ratio"""
    ent_coef: float = 0.01
    """entropy bonus (41 headings per UAV: some exploration pressure helps early on)"""
    vf_coef: float = 0.5
    """value-loss weight"""
    max_grad_norm: float = 0.5
    """gradient-norm clip"""
    net_arch: tuple[int, ...] = (64, 64)
    """hidden layers of the policy and of the (separate) value network"""
    checkpoint_every: int = 50_000
    """env steps between checkpoints (0: only at the end); the files are named by SB3's count"""
    device: str = "cpu"
    """torch device ("cpu", "cuda", "auto"); an MLP this small runs fastest on the CPU"""
    torch_threads: int = 1
    """torch intra-op threads (0: torch's default); 1 avoids oversubscribing the env's CPU; at
    most the CPUs the process may use (and MAX_TORCH_THREADS)"""
    max_memory_gib: float | None = None
    """refuse a run whose estimated memory (rollout buffer, envs, network, subprocesses;
    rigid_env.agents.train_bounds.memory_estimate) exceeds this [GiB] (None: the machine's physical
    memory)"""

    def __post_init__(self) -> None:
        def fail(name: str, why: str) -> NoReturn:
            raise ValueError(f"{name} {why}, got {getattr(self, name)!r}")

        def integer(name: str, lo: int, hi: int | None = None) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral):
                fail(name, "must be an integer")
            n = int(v)
            if n < lo or (hi is not None and n > hi):
                fail(name, f"must be an integer in [{lo}, {hi}]" if hi else f"must be >= {lo}")
            object.__setattr__(self, name, n)  # numpy integers become plain ints (JSON)

        def real(name: str, lo: float, *, strict: bool, hi: float | None = None) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real):
                fail(name, "must be a real number")
            x = float(v)
            bad = not math.isfinite(x) or (x <= lo if strict else x < lo)
            if bad or (hi is not None and x > hi):
                rel = ">" if strict else ">="
                why = f"must be a finite number {rel} {lo:g}"
                fail(name, f"must lie in [{lo:g}, {hi:g}]" if hi is not None else why)
            object.__setattr__(self, name, x)

        if self.mode not in ("central", "shared"):
            fail("mode", "must be one of ('central', 'shared')")
        if self.vec not in ("auto", "dummy", "subproc", "batched", "pettingzoo"):
            fail("vec", "must be one of ('auto', 'dummy', 'subproc', 'batched', 'pettingzoo')")
        if self.vec == "subproc" and self.mode != "central":
            fail("vec", f"{self.vec!r} needs mode='central'")
        if self.vec == "pettingzoo" and self.mode != "shared":
            fail("vec", f"{self.vec!r} needs mode='shared'")
        if self.agent_id != "none" and self.mode != "shared":
            fail("agent_id", "needs mode='shared' (the central observation has no agent identity)")
        if isinstance(self.out, os.PathLike):
            object.__setattr__(self, "out", os.fspath(self.out))
        if self.out is not None and not isinstance(self.out, str):
            fail("out", "must be a folder path or None")
        integer("timesteps", 1)
        # SB3 seeds numpy's legacy global generator, which takes 32-bit seeds
        integer("seed", 0, MAX_SEED)
        integer("n_envs", 1)
        integer("n_steps", 2)
        integer("batch_size", 2)
        integer("n_epochs", 1, MAX_N_EPOCHS)
        integer("checkpoint_every", 0)
        integer("torch_threads", 0, MAX_TORCH_THREADS)
        for name in ("learning_rate", "clip_range", "max_grad_norm"):
            real(name, 0.0, strict=True)
        if self.max_memory_gib is not None:
            real("max_memory_gib", 0.0, strict=True)
        for name in ("ent_coef", "vf_coef"):
            real(name, 0.0, strict=False)
        real("gae_lambda", 0.0, strict=False, hi=1.0)
        check_device("device", self.device)
        try:
            arch = tuple(self.net_arch)
        except TypeError:
            fail("net_arch", "must hold one or more integers >= 1")
        if not arch or any(
            isinstance(h, (bool, np.bool_)) or not isinstance(h, numbers.Integral) or h < 1
            for h in arch
        ):
            fail("net_arch", "must hold one or more integers >= 1")
        object.__setattr__(self, "net_arch", tuple(int(h) for h in arch))
        if not isinstance(self.terminate_on_success, bool):
            fail("terminate_on_success", "must be a bool")
        # a bad observation option: ObservationConfig's ValueError, naming the field
        ObservationConfig(
            observation=self.observation,
            likelihood_cells=self.likelihood_cells,
            agent_id=self.agent_id,
        )
        integer("likelihood_cells", 1)
        if self.features not in ("flat", "cnn"):
            fail("features", "must be one of ('flat', 'cnn')")
        if self.features == "cnn" and self.observation != "likelihood":
            fail("features", "'cnn' reads the likelihood image: it needs observation='likelihood'")

    @property
    def observation_config(self) -> ObservationConfig:
        """The env observation of the run (``observation``, ``likelihood_cells``,
        ``agent_id``)."""
        return ObservationConfig(
            observation=self.observation,
            likelihood_cells=self.likelihood_cells,
            agent_id=self.agent_id,
        )


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` returns."""

    out: Path
    """the run folder"""
    model_path: Path | None
    """``model.zip`` (None when the run was interrupted)"""
    num_timesteps: int
    """SB3 timesteps reached (all runs of the folder together; shared mode: I per env step)"""
    env_steps: int
    """env epochs stepped in this call (timesteps / I in the shared mode)"""
    wall_time_s: float
    """wall time of this call's learning [s]"""
    model: Any = dataclasses.field(default=None, repr=False, compare=False)
    """the trained ``stable_baselines3.PPO`` (its env closed)"""

    @property
    def env_steps_per_s(self) -> float:
        return self.env_steps / self.wall_time_s if self.wall_time_s > 0 else float("nan")


# --------------------------------------------------------------------------- envs
def make_vec_env(
    cfg: TrainConfig,
    scenario: ScenarioConfig,
    estimator: EstimatorConfig,
    reward: RewardConfig,
) -> Any:
    """The SB3 ``VecEnv`` of a run (monitored: SB3 logs ``rollout/ep_rew_mean``)."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    kw: dict[str, Any] = {
        "estimator": estimator,
        "reward": reward,
        "terminate_on_success": cfg.terminate_on_success,
        "observation": cfg.observation,
        "likelihood_cells": cfg.likelihood_cells,
    }
    if cfg.mode == "shared":
        kw["agent_id"] = cfg.agent_id
        if cfg.vec in ("batched", "auto"):
            from rigid_env.agents.sb3_adapters import SharedBatchedVecEnv

            return VecMonitor(SharedBatchedVecEnv(cfg.n_envs, scenario, **kw))
        from rigid_env.agents.sb3_adapters import ParallelEnvVecEnv
        from rigid_env.envs.pettingzoo_env import RSSLocalizationParallelEnv

        def make_parallel() -> RSSLocalizationParallelEnv:
            return RSSLocalizationParallelEnv(scenario, **kw)

        return VecMonitor(ParallelEnvVecEnv([make_parallel] * cfg.n_envs))
    if cfg.vec in ("batched", "auto"):
        from rigid_env.agents.sb3_adapters import BatchedVecEnv
        from rigid_env.envs.vector_env import RSSLocalizationVectorEnv

        return VecMonitor(BatchedVecEnv(RSSLocalizationVectorEnv(cfg.n_envs, scenario, **kw)))
    from rigid_env.envs.gym_env import RSSLocalizationEnv

    if cfg.vec == "subproc":
        # a picklable factory (a closure is not, under forkserver/spawn)
        fns: list[Callable[[], Any]] = [_SingleEnvFactory(scenario, kw)] * cfg.n_envs
        return SubprocVecEnv(fns)

    def make_single() -> Monitor:
        return Monitor(RSSLocalizationEnv(scenario, **kw))

    return DummyVecEnv([make_single] * cfg.n_envs)


class _SingleEnvFactory:
    """A picklable ``() -> Monitor(RSSLocalizationEnv(...))`` for SubprocVecEnv workers."""

    def __init__(self, scenario: ScenarioConfig, kw: dict[str, Any]) -> None:
        self.scenario = scenario
        self.kw = kw

    def __call__(self) -> Any:
        from stable_baselines3.common.monitor import Monitor

        from rigid_env.envs.gym_env import RSSLocalizationEnv

        return Monitor(RSSLocalizationEnv(self.scenario, **self.kw))


# --------------------------------------------------------------------------- run folder
def _to_json(obj: Any) -> Any:
    return dataclasses.asdict(obj)


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    import rigid_env

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gymnasium.__version__,
        "rigid_env": rigid_env.__version__,
    }


_SECTIONS: dict[str, type] = {
    "train": TrainConfig,
    "scenario": ScenarioConfig,
    "estimator": EstimatorConfig,
    "reward": RewardConfig,
}


def load_run_config(
    folder: str | Path,
) -> tuple[TrainConfig, ScenarioConfig, EstimatorConfig, RewardConfig]:
    """The four configs of a run folder's ``config.json``.

    Raises
    ------
    FileNotFoundError
        No ``config.json`` in ``folder``.
    OSError
        It cannot be read (the message names the file).
    ValueError
        It is not a train run's config: not UTF-8 JSON, not an object, a section missing or
        not an object, a key its section does not know (a file of a newer rigid-env), or a
        value its config refuses. One line naming the file and the problem.
    """
    path = Path(folder) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"no config.json in {folder} (not a rigid-env train folder)")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise OSError(exc.errno, f"cannot read {path}: {exc.strerror}") from None
    try:
        d = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"{path} is not a JSON file ({exc})") from None
    names = ", ".join(_SECTIONS)
    if not isinstance(d, dict):
        raise ValueError(
            f"{path}: expected a JSON object with the sections {names}, got {type(d).__name__}"
        )
    owner = folder_owner(folder)  # an evaluation's or a suite's config: a one-line refusal
    if owner != "rigid-env train":
        by = "not by rigid-env" if owner == "other" else f"by {owner}"
        raise ValueError(f"{path} is not the config.json of a rigid-env train run (written {by})")

    def tup(v: Any) -> Any:
        return tuple(tup(x) for x in v) if isinstance(v, list) else v

    def build(section: str, cls: type) -> Any:
        values = d.get(section)
        if values is None:
            raise ValueError(
                f"{path}: section {section!r} is missing (a train run's config.json has {names})"
            )
        if not isinstance(values, dict):
            raise ValueError(
                f"{path}: section {section!r} must be a JSON object, got {type(values).__name__}"
            )
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(k for k in values if k not in known)
        if unknown:
            import rigid_env

            versions = d.get("versions")
            written = versions.get("rigid_env") if isinstance(versions, dict) else None
            raise ValueError(
                f"{path}: unknown key(s) {', '.join(map(repr, unknown))} in section {section!r} "
                f"(written by rigid-env {written or '?'}, a newer version? this is "
                f"rigid-env {rigid_env.__version__})"
            )
        try:
            return cls(**{k: tup(v) for k, v in values.items()})
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: section {section!r}: {exc}") from None

    return (
        build("train", TrainConfig),
        build("scenario", ScenarioConfig),
        build("estimator", EstimatorConfig),
        build("reward", RewardConfig),
    )


def _write_json(path: Path, data: dict[str, Any]) -> None:
    atomic_write(path, (json.dumps(data, indent=2) + "\n").encode())


def save_model(model: Any, path: str | Path) -> Path:
    """Save an SB3 model atomically: ``path`` is the old file or the new, complete one.

    SB3 writes its zip in place, so a full disk or a kill mid-write left a truncated newest
    checkpoint that ``--resume`` then failed on; here the zip is built in memory first.
    """
    buf = io.BytesIO()
    model.save(buf)
    atomic_write(path, buf.getvalue())
    return Path(path)


def policy_kwargs(cfg: TrainConfig, scenario: ScenarioConfig) -> dict[str, Any]:
    """SB3's ``policy_kwargs`` of a run: ``net_arch`` and, with ``features="cnn"``, the
    :class:`~rigid_env.agents.extractors.LikelihoodCNN` extractor of the team's image."""
    kw: dict[str, Any] = {"net_arch": list(cfg.net_arch)}
    if cfg.features == "cnn":
        from rigid_env.agents.extractors import LikelihoodCNN

        kw["features_extractor_class"] = LikelihoodCNN
        kw["features_extractor_kwargs"] = {
            "num_uavs": scenario.num_uavs,
            "cells": cfg.likelihood_cells,
        }
    return kw


def _safe_objects(cfg: TrainConfig, scenario: ScenarioConfig) -> dict[str, Any]:
    """``custom_objects`` for ``PPO.load``: every entry SB3 stores cloudpickled, rebuilt from
    the run's config (spaces, schedules, the policy class) or None (the last observation and
    the episode buffers, which learning rebuilds)."""
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy

    try:
        from stable_baselines3.common.utils import FloatSchedule as get_schedule_fn
    except ImportError:  # stable-baselines3 < 2.6
        from stable_baselines3.common.utils import get_schedule_fn  # type: ignore[assignment]

    from rigid_env.core.observation import agent_obs_bounds, obs_bounds

    bounds = obs_bounds if cfg.mode == "central" else agent_obs_bounds
    lo, hi = bounds(scenario.num_uavs, cfg.observation_config)
    return {
        "policy_class": ActorCriticPolicy,  # what PPO("MlpPolicy") uses
        "policy_kwargs": policy_kwargs(cfg, scenario),
        "observation_space": spaces.Box(lo, hi, dtype=np.float32),
        "action_space": (
            spaces.MultiDiscrete([scenario.num_headings] * scenario.num_uavs)
            if cfg.mode == "central"
            else spaces.Discrete(scenario.num_headings)
        ),
        "lr_schedule": get_schedule_fn(cfg.learning_rate),
        "clip_range": get_schedule_fn(cfg.clip_range),
        "_last_obs": None,
        "_last_episode_starts": None,
        "ep_info_buffer": None,
        "ep_success_buffer": None,
        "rollout_buffer_class": None,
    }


def load_ppo(
    path: str | Path,
    cfg: TrainConfig,
    scenario: ScenarioConfig,
    *,
    gamma: float | None = None,
    env: Any = None,
    device: str = "cpu",
    **kwargs: Any,
) -> Any:
    """``PPO.load`` of a ``rigid-env train`` model that trusts nothing in the file.

    The network is built with ``cfg``'s architecture (config.json's), never the archive's
    ``policy_kwargs`` or sizes; the weights are read with ``torch.load(weights_only=True)`` and
    their shapes checked against that architecture before loading; nothing is unpickled
    (:func:`rigid_env.agents.model_file.sanitized_archive`). ``gamma``: the discount (the run's
    ``RewardConfig.gamma``; default the reward's default). Still load only models you trust:
    the policy network computes whatever its weights say.

    Raises
    ------
    ValueError
        One line naming the file: not a model archive, pickled objects in a torch file,
        weights of another architecture than ``cfg``'s, or a file SB3 cannot load.
    OSError
        The file cannot be read.
    """
    from stable_baselines3 import PPO

    from rigid_env.agents.model_file import sanitized_archive

    check_device("device", device)
    path = Path(path)
    objects = _safe_objects(cfg, scenario)
    g = RewardConfig().gamma if gamma is None else gamma
    archive = sanitized_archive(path, cfg, scenario, gamma=g, custom_objects=objects)
    try:
        return PPO.load(
            io.BytesIO(archive), env=env, device=device, custom_objects=objects, **kwargs
        )
    except (RuntimeError, ValueError, KeyError, TypeError, AssertionError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"{path}: stable-baselines3 cannot load the model ({first})") from None


_ENV_UNIT, _SB3_UNIT = "env_steps", "sb3_timesteps"
"""``config.json``'s ``timesteps_unit``: what ``TrainConfig.timesteps`` counts (a file without
it is older: SB3 timesteps, which differ from env steps in the shared mode only)."""


def _sb3_per_env_step(cfg: TrainConfig, scenario: ScenarioConfig, unit: str) -> int:
    """SB3 timesteps per unit of ``cfg.timesteps``: ``I`` for a shared run counted in env
    steps (SB3 counts one timestep per UAV slot), else 1."""
    return scenario.num_uavs if cfg.mode == "shared" and unit == _ENV_UNIT else 1


def _derived_seed(seed: int, timesteps: int) -> int:
    """A fresh seed for a resumed run, so that it does not replay the first run's episodes."""
    ss = np.random.SeedSequence(entropy=int(seed), spawn_key=(int(timesteps),))
    return int(ss.generate_state(1, dtype=np.uint32)[0])


# --------------------------------------------------------------------------- training
def train(
    cfg: TrainConfig,
    scenario: ScenarioConfig | None = None,
    estimator: EstimatorConfig | None = None,
    reward: RewardConfig | None = None,
    *,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    verbose: int = 0,
    command: Sequence[str] | None = None,
) -> TrainResult:
    """Train PPO and write the run folder ``cfg.out``.

    Parameters
    ----------
    cfg : TrainConfig
        The run; with ``resume``, only its ``timesteps`` (the new total) and ``out`` are used,
        the rest comes from the folder's ``config.json``.
    scenario, estimator, reward : configs, optional
        Defaults: the paper's scenario, the default estimator, the "rigidity" reward. Must be
        None with ``resume`` (the saved ones are used).
    resume : bool
        Continue the run in ``cfg.out`` from its last complete checkpoint (a truncated one is
        renamed ``*.corrupt`` and skipped); the timestep count goes on
        (``reset_num_timesteps=False``) up to ``cfg.timesteps``. A run killed before its first
        checkpoint starts again from scratch with its saved configs.
    force : bool
        Replace an earlier run in ``cfg.out`` (only the files a run writes are removed).
    progress : bool
        Show a progress bar on stderr.
    verbose : int
        SB3's verbosity (1: its log table on stdout).
    command : sequence of str, optional
        The command line, recorded in ``config.json``.

    Raises
    ------
    FileExistsError
        ``cfg.out`` already holds a run and neither ``resume`` nor ``force`` is set;
        :class:`rigid_env.fileio.FolderBusyError` when another ``train`` is writing to it.
    FileNotFoundError
        ``resume`` without a run (``config.json``) in ``cfg.out``.
    ValueError
        ``resume`` with ``cfg.timesteps`` below the timesteps the run has already done.
    """
    if resume and force:
        raise ValueError("--resume and --force exclude each other")
    if cfg.out is None:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        cfg = dataclasses.replace(cfg, out=f"out/train-{stamp}")
    assert cfg.out is not None
    out = Path(cfg.out)
    if resume:
        if not (out / "config.json").is_file():
            raise FileNotFoundError(
                f"nothing to resume: no config.json in {out} (not a rigid-env train folder)"
            )
        # one line naming config.json: another command's, corrupt, or of a newer rigid-env
        load_run_config(out)
    else:
        check_owner(out, "rigid-env train")  # an evaluation's or a suite's folder: never replaced
        if not force and _holds_run(out):  # checked again under the lock
            raise _taken(out)
        # every option is checked before anything is written (not even the folder or its
        # lock): a refused run leaves nothing that would refuse the corrected one
        scenario = scenario if scenario is not None else ScenarioConfig()
        estimator = estimator_for(scenario, estimator)
        reward = reward if reward is not None else RewardConfig()
        check_compatible(scenario, estimator)
        check_observation(cfg.observation_config, estimator)
        _print_notes(check_resources(cfg, scenario, estimator))
    with FolderLock(out, ".train.lock", what="rigid-env train"):
        return _train_locked(
            cfg,
            scenario,
            estimator,
            reward,
            resume=resume,
            force=force,
            progress=progress,
            verbose=verbose,
            command=command,
        )


def _holds_run(out: Path) -> bool:
    from rigid_env.agents.callbacks import latest_checkpoint

    return (out / "config.json").exists() or latest_checkpoint(out / "checkpoints") is not None


def _taken(out: Path) -> FileExistsError:
    return FileExistsError(
        f"{out} already holds a training run: pass --resume to continue it, --force to "
        "replace it, or choose another --out"
    )


def _print_notes(notes: list[str]) -> None:
    for note in notes:
        print(f"rigid-env: note: {note}", file=sys.stderr)


def _remove_run(out: Path) -> None:
    """Delete what a training run writes in ``out`` (for ``force``), nothing else."""
    import shutil

    from rigid_env.agents.callbacks import _CKPT_FILE_RE

    for name in ("config.json", "curves.csv", "model.zip"):
        (out / name).unlink(missing_ok=True)
    ckpt = out / "checkpoints"
    if ckpt.is_dir():
        for p in ckpt.iterdir():
            if _CKPT_FILE_RE.match(p.name):
                p.unlink()
        if not any(ckpt.iterdir()):
            ckpt.rmdir()
    tb = out / "tb"
    if tb.is_dir():
        for p in tb.glob("PPO_*"):
            if p.is_dir():
                shutil.rmtree(p)
        if not any(tb.iterdir()):
            tb.rmdir()


def _train_locked(
    cfg: TrainConfig,
    scenario: ScenarioConfig | None,
    estimator: EstimatorConfig | None,
    reward: RewardConfig | None,
    *,
    resume: bool,
    force: bool,
    progress: bool,
    verbose: int,
    command: Sequence[str] | None,
) -> TrainResult:
    import torch

    from rigid_env.agents.callbacks import complete_checkpoints

    assert cfg.out is not None
    out = Path(cfg.out)
    ckpt_dir = out / "checkpoints"
    last: tuple[Path, int] | None = None
    threads = cfg.torch_threads
    if resume:
        if scenario is not None or estimator is not None or reward is not None:
            raise ValueError(
                "resume uses the run's saved configs: pass no scenario/estimator/reward"
            )
        saved, scenario, estimator, reward = load_run_config(out)
        cfg = dataclasses.replace(saved, timesteps=cfg.timesteps, out=str(out))
        unit = json.loads((out / "config.json").read_text()).get("timesteps_unit", _SB3_UNIT)
        if unit == _SB3_UNIT and cfg.mode == "shared":  # a shared run of the PettingZoo path
            cfg = dataclasses.replace(cfg, vec="pettingzoo")
        scale = _sb3_per_env_step(cfg, scenario, unit)
        threads, cores = cfg.torch_threads, available_cores()
        if threads > cores:  # a run resumed on a smaller machine: not a dead end
            print(
                f"rigid-env: note: the run's torch_threads={threads} exceeds the {cores} "
                f"CPU(s) here; using {cores}",
                file=sys.stderr,
            )
            threads = cores
        checked = dataclasses.replace(cfg, torch_threads=threads)
        _print_notes(check_resources(checked, scenario, estimator, scale=scale))
        good = complete_checkpoints(ckpt_dir, warn=sys.stderr)
        last = good[0] if good else None
        if last is not None and cfg.timesteps * scale < last[1]:
            raise ValueError(
                f"--timesteps {cfg.timesteps} is below the {last[1] // scale} timesteps the run "
                f"in {out} has done; give a larger total (the saved one is {saved.timesteps})"
            )
        if last is None:
            print(
                f"no checkpoint in {ckpt_dir} yet: starting the run from scratch with its "
                "saved configs",
                file=sys.stderr,
            )
        else:  # refuse a checkpoint that is not this run's before config.json is rewritten
            from rigid_env.agents.model_file import sanitized_archive

            objects = _safe_objects(cfg, scenario)
            sanitized_archive(last[0], cfg, scenario, gamma=reward.gamma, custom_objects=objects)
    else:
        assert scenario is not None  # resolved and checked by train()
        if _holds_run(out):
            if not force:
                raise _taken(out)
            _remove_run(out)
        out.mkdir(parents=True, exist_ok=True)
        unit = _ENV_UNIT
        scale = _sb3_per_env_step(cfg, scenario, unit)
    assert estimator is not None and reward is not None
    config_doc = {
        TOOL_KEY: "rigid-env train",
        "train": _to_json(cfg),
        "scenario": _to_json(scenario),
        "estimator": _to_json(estimator),
        "reward": _to_json(reward),
        "ppo_gamma": reward.gamma,
        "timesteps_unit": unit,
        "sb3_total_timesteps": cfg.timesteps * scale,
        "versions": _versions(),
        "command": list(command) if command is not None else None,
    }
    if resume:
        old = json.loads((out / "config.json").read_text())  # parsed by load_run_config
        before = old.get("resumed")
        before = before if isinstance(before, list) else []
        config_doc["resumed"] = [*before, {"command": config_doc["command"]}]
        config_doc["command"] = old.get("command")
    _write_json(out / "config.json", config_doc)

    if threads:
        torch.set_num_threads(threads)
    venv = make_vec_env(cfg, scenario, estimator, reward)
    try:
        return _learn(
            cfg,
            scenario,
            reward,
            venv,
            last,
            scale,
            resume=resume,
            progress=progress,
            verbose=verbose,
        )
    finally:
        venv.close()


def _learn(
    cfg: TrainConfig,
    scenario: ScenarioConfig,
    reward: RewardConfig,
    venv: Any,
    last: tuple[Path, int] | None,
    scale: int,
    *,
    resume: bool,
    progress: bool,
    verbose: int,
) -> TrainResult:
    """Build or load the model and learn up to ``cfg.timesteps`` (``scale`` SB3 timesteps per
    unit; the caller closes ``venv``)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList

    from rigid_env.agents.callbacks import (
        CheckpointCallback,
        EpisodeStatsCallback,
        ProgressCallback,
    )
    from rigid_env.agents.curves import truncate_curves

    assert cfg.out is not None
    out = Path(cfg.out)
    ckpt_dir, tb_dir = out / "checkpoints", out / "tb"
    group = scenario.num_uavs if cfg.mode == "shared" else 1  # slots per episode
    if last is not None:
        model = load_ppo(
            last[0],
            cfg,
            scenario,
            gamma=reward.gamma,
            env=venv,
            device=cfg.device,
            tensorboard_log=str(tb_dir),
        )
        truncate_curves(out / "curves.csv", int(model.num_timesteps))
        # load() re-seeds with the first run's seed; a fresh one avoids replaying its episodes
        model.set_random_seed(_derived_seed(cfg.seed, model.num_timesteps))
    else:
        if resume:  # killed before its first checkpoint: the rows it wrote are stale
            truncate_curves(out / "curves.csv", 0)
        model = PPO(
            "MlpPolicy",
            venv,
            learning_rate=cfg.learning_rate,
            n_steps=cfg.n_steps,
            batch_size=cfg.batch_size,
            n_epochs=cfg.n_epochs,
            gamma=reward.gamma,
            gae_lambda=cfg.gae_lambda,
            clip_range=cfg.clip_range,
            ent_coef=cfg.ent_coef,
            vf_coef=cfg.vf_coef,
            max_grad_norm=cfg.max_grad_norm,
            policy_kwargs=policy_kwargs(cfg, scenario),
            tensorboard_log=str(tb_dir),
            seed=cfg.seed,
            device=cfg.device,
            verbose=verbose,
        )
    start = int(model.num_timesteps)
    total = cfg.timesteps * scale  # in SB3 timesteps (slots)
    remaining = total - start
    model_path = out / "model.zip"
    if remaining <= 0:  # the run is complete (its last checkpoint is its end)
        if not model_path.exists():
            save_model(model, model_path)
        return TrainResult(out, model_path, start, 0, 0.0, model)
    ckpt = CheckpointCallback(ckpt_dir, cfg.checkpoint_every * scale)
    callbacks = CallbackList(
        [
            EpisodeStatsCallback(group_size=group, csv_path=out / "curves.csv"),
            ckpt,
            ProgressCallback(total, desc=f"train {cfg.mode}", enabled=progress),
        ]
    )
    t0 = time.perf_counter()
    interrupted = False
    try:
        model.learn(
            total_timesteps=remaining,
            callback=callbacks,
            reset_num_timesteps=False,
            tb_log_name="PPO",
        )
    except KeyboardInterrupt:
        interrupted = True
    finally:
        wall = time.perf_counter() - t0
    ckpt.save_now()  # the last checkpoint is always the latest state: --resume starts there
    if not interrupted:
        save_model(model, model_path)
    steps = (int(model.num_timesteps) - start) // group
    if interrupted:
        print(
            f"interrupted at {model.num_timesteps} timesteps; continue with --resume",
            file=sys.stderr,
        )
    return TrainResult(
        out, None if interrupted else model_path, int(model.num_timesteps), steps, wall, model
    )
