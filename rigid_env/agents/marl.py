"""MAPPO and IPPO (TorchRL's loss modules and collector) on the batched multi-agent env.

The entry point of ``rigid-env train --algo mappo|ippo`` (extra ``marl``). Both train one actor
shared by every UAV (parameter sharing; each UAV acts on its own observation, with its agent
id appended by default, :class:`~rigid_env.core.config.ObservationConfig`) on
:class:`rigid_env.envs.torchrl_env.RSSMultiAgentEnv`, with TorchRL's ``SyncDataCollector``,
``ClipPPOLoss`` and its GAE value estimator. They differ in the critic (Yu et al. 2022, "The
Surprising Effectiveness of PPO in Cooperative Multi-Agent Games"; de Witt et al. 2020 for
IPPO):

``mappo``
    a centralised critic on the global state (the env's ``"state"``, the Gymnasium env's
    observation), one output per UAV (what BenchMARL's MAPPO does when the task has a state);
``ippo``
    a decentralised critic shared by the UAVs, each on its own observation.

Timesteps count env steps (one step of one sub-env moves every UAV once), not agent steps, so
budgets compare with the Gymnasium env's. Training episodes end on success
(``terminate_on_success``) and the discount is the reward's ``gamma``, as in
:mod:`rigid_env.agents.ppo`.

A run folder holds::

    config.json          "tool": "rigid-env train", the MarlConfig ("train"), the scenario,
                         estimator and reward configs, versions, the command
    curves.csv           one row per rollout (rigid_env.agents.curves.CURVE_COLUMNS;
                         timesteps = env steps)
    checkpoints/marl_<env steps>_steps.pt   actor, critic, optimizer, counters
    model.pt             the final actor (written when the run reaches its timesteps)

Every ``.pt`` file holds only tensors and plain containers: it is read with
``torch.load(weights_only=True)``, which unpickles no code, and the networks are built from
``config.json`` before the weights are loaded into them (a file whose tensors do not fit the
configured shapes is refused).
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import platform
import re
import sys
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from rigid_env.agents.train_bounds import MAX_TORCH_THREADS, available_cores, check_torch_threads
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
from rigid_env.core.info import TASK_TERMS
from rigid_env.fileio import TOOL_KEY, FolderLock, atomic_write, check_owner

__all__ = [
    "MARL_ALGOS",
    "MarlConfig",
    "MarlResult",
    "build_actor_net",
    "load_marl_actor",
    "load_marl_run_config",
    "train_marl",
]

MarlAlgo = Literal["mappo", "ippo"]
MARL_ALGOS: tuple[str, ...] = ("mappo", "ippo")

_CKPT_RE = re.compile(r"^marl_(\d+)_steps\.pt$")
_RUN_FILES = ("config.json", "curves.csv", "model.pt")
TOOL = "rigid-env train"
"""What a MARL run folder's config.json names as the tool that wrote it."""


@dataclass(frozen=True, kw_only=True)
class MarlConfig:
    """One MAPPO or IPPO run. Field names mean what they mean in
    :class:`rigid_env.agents.ppo.TrainConfig`.

    The defaults are the hyper-parameters that learn on the team of 4 (docs/method.md section
    8b), measured in ``rigid-env bench train`` and used by the suite's team runs: 512 envs,
    rollouts of 32 steps per env (16,384 env steps), 10 epochs over minibatches of 2,048 env
    steps (80 Adam steps per rollout), Adam 5e-4, training episodes that run the horizon.
    """

    algo: MarlAlgo = "mappo"
    """"mappo" (centralised critic on the global state) or "ippo" (decentralised critic)"""
    timesteps: int = 20_000_000
    """total env steps of the run (one step of one sub-env; every UAV acts once)"""
    seed: int = 0
    """seed of torch and of the training envs (derived: never the evaluation's seeds 0, 1, ...)"""
    out: str | None = None
    """run folder (default: a new out/train-<date>-<time>)"""
    n_envs: int = 512
    """sub-envs of the batched env"""
    n_steps: int = 32
    """steps per sub-env and rollout (a rollout holds n_envs x n_steps env steps)"""
    batch_size: int = 2048
    """minibatch size in env steps (each holds I agent samples)"""
    n_epochs: int = 10
    """passes over each rollout"""
    learning_rate: float = 5e-4
    """Adam step size"""
    gae_lambda: float = 0.95
    """GAE lambda"""
    clip_range: float = 0.2
    """PPO clipping of the probability ratio"""
    ent_coef: float = 0.01
    """entropy bonus"""
    vf_coef: float = 0.5
    """value-loss weight"""
    max_grad_norm: float = 0.5
    """gradient-norm clip, of the actor's and of the critic's gradients each on their own (one
    joint norm is the critic's alone: its gradients are 100-1000x the actor's)"""
    net_arch: tuple[int, ...] = (64, 64)
    """hidden layers of the shared actor"""
    critic_arch: tuple[int, ...] = (64, 64)
    """hidden layers of the critic"""
    value_norm: bool = True
    """the critic predicts value targets normalised by their running mean and std (MAPPO's value
    normalisation, Yu et al. 2022): the team's returns reach ~100, which a critic whose output
    starts at 0 takes thousands of Adam steps to reach, and advantages are noise until it does"""
    agent_id: AgentIdKind = "onehot"
    """agent identity in each UAV's observation ("none", "onehot", "index"): one shared actor
    needs it to tell UAVs that start together apart"""
    observation: ObservationKind = "vector"
    """the per-UAV observation layout ("vector" or "likelihood")"""
    likelihood_cells: int = 10
    """cells per side of the likelihood image (observation "likelihood" only)"""
    terminate_on_success: bool = False
    """end a training episode at its first success (default: run the horizon, so the success
    term pays for every epoch with the estimate within the radius: what T80 measures)"""
    checkpoint_every: int = 1_000_000
    """env steps between checkpoints (0: only at the end)"""
    device: str = "cpu"
    """torch device of the learner ("cpu" or "cuda"; the env runs on the CPU)"""
    torch_threads: int = 1
    """torch intra-op threads (0: torch's default, one per core); 1: torch's threads would
    compete with the env kernel's (numba) threads and run many times slower when they do"""

    def __post_init__(self) -> None:
        def fail(name: str, why: str) -> None:
            raise ValueError(f"{name} {why}, got {getattr(self, name)!r}")

        if self.algo not in MARL_ALGOS:
            fail("algo", f"must be one of {MARL_ALGOS}")
        for name, lo in (
            ("timesteps", 1),
            ("seed", 0),
            ("n_envs", 1),
            ("n_steps", 1),
            ("batch_size", 1),
            ("n_epochs", 1),
            ("checkpoint_every", 0),
            ("torch_threads", 0),
        ):
            v = getattr(self, name)
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < lo:
                fail(name, f"must be an integer >= {lo}")
            object.__setattr__(self, name, int(v))
        if self.seed >= 2**32:
            fail("seed", "must be below 2**32")
        if self.torch_threads > MAX_TORCH_THREADS:
            fail("torch_threads", f"must be at most {MAX_TORCH_THREADS}")
        if self.n_envs > 65_536:
            fail("n_envs", "must be at most 65536 (the batched env's memory grows with it)")
        for name in ("learning_rate", "clip_range", "max_grad_norm"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                fail(name, "must be a finite number > 0")
            if v <= 0:
                fail(name, "must be a finite number > 0")
        for name in ("ent_coef", "vf_coef"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                fail(name, "must be a finite number >= 0")
            if v < 0:
                fail(name, "must be a finite number >= 0")
        if not 0.0 <= self.gae_lambda <= 1.0:
            fail("gae_lambda", "must lie in [0, 1]")
        for name in ("net_arch", "critic_arch"):
            arch = tuple(getattr(self, name))
            if not arch or any(
                isinstance(h, bool) or not isinstance(h, (int, np.integer)) or not 1 <= h <= 4096
                for h in arch
            ):
                fail(name, "must hold one or more integers in [1, 4096]")
            object.__setattr__(self, name, tuple(int(h) for h in arch))
        if self.device not in ("cpu", "cuda") and not self.device.startswith("cuda:"):
            fail("device", "must be 'cpu', 'cuda' or 'cuda:N'")
        if not isinstance(self.terminate_on_success, bool):
            fail("terminate_on_success", "must be a bool")
        self.observation_config  # noqa: B018  (a bad observation option: its ValueError)

    @property
    def frames_per_batch(self) -> int:
        """Env steps per rollout (``n_envs * n_steps``)."""
        return self.n_envs * self.n_steps

    @property
    def observation_config(self) -> ObservationConfig:
        return ObservationConfig(
            observation=self.observation,
            likelihood_cells=self.likelihood_cells,
            agent_id=self.agent_id,
        )


@dataclass(frozen=True)
class MarlResult:
    """What :func:`train_marl` returns."""

    out: Path
    model_path: Path | None
    """``model.pt`` (None when interrupted)"""
    env_steps_total: int
    """env steps of the run (all its calls together)"""
    env_steps: int
    """env steps of this call"""
    wall_time_s: float
    """wall time of this call's training [s]"""

    @property
    def env_steps_per_s(self) -> float:
        return self.env_steps / self.wall_time_s if self.wall_time_s > 0 else float("nan")


# --------------------------------------------------------------------------- networks
def _mlp(n_in: int, n_out: int, arch: Sequence[int]) -> Any:
    import torch

    layers: list[Any] = []
    for h in arch:
        layers += [torch.nn.Linear(n_in, h), torch.nn.Tanh()]
        n_in = h
    layers.append(torch.nn.Linear(n_in, n_out))
    return torch.nn.Sequential(*layers)


def build_actor_net(obs_dim: int, num_headings: int, arch: Sequence[int]) -> Any:
    """The shared actor: an MLP from one UAV's observation to its ``num_headings`` logits.

    Applied to ``(..., I, D)`` it gives ``(..., I, l)``: every UAV through the same weights.
    """
    return _mlp(obs_dim, num_headings, arch)


class _TeamCritic:
    """Factory of the MAPPO critic: the global state -> one value per UAV ``(..., I, 1)``."""

    @staticmethod
    def build(state_dim: int, n_agents: int, arch: Sequence[int]) -> Any:
        import torch

        class TeamCritic(torch.nn.Module):
            def __init__(self) -> None:
                super().__init__()
                self.net = _mlp(state_dim, n_agents, arch)

            def forward(self, state: torch.Tensor) -> torch.Tensor:
                return self.net(state).unsqueeze(-1)

        return TeamCritic()


class _ValueNorm:
    """Factory of the value-normalising critic wrapper: ``net(x) * std + mean``, where mean and
    std are the running (exact, Welford/Chan) moments of every value target seen so far,
    updated once per rollout before its epochs; buffers, so checkpoints hold them."""

    @staticmethod
    def build(net: Any) -> Any:
        import torch

        class ValueNorm(torch.nn.Module):
            count: torch.Tensor
            mean: torch.Tensor
            m2: torch.Tensor

            def __init__(self) -> None:
                super().__init__()
                self.net = net
                dt = torch.float64
                self.register_buffer("count", torch.zeros((), dtype=dt))
                self.register_buffer("mean", torch.zeros((), dtype=dt))
                self.register_buffer("m2", torch.zeros((), dtype=dt))

            def std(self) -> torch.Tensor:  # 1 before two targets; no branch (vmap)
                var = self.m2 / self.count.clamp_min(1.0)
                return torch.where(
                    self.count >= 2, var.sqrt().clamp_min(1e-4), torch.ones_like(var)
                )

            def forward(self, x: torch.Tensor) -> torch.Tensor:
                raw = self.net(x)
                return raw * self.std().to(raw.dtype) + self.mean.to(raw.dtype)

            @torch.no_grad()
            def update(self, targets: torch.Tensor) -> None:
                t = targets.detach().reshape(-1).double()
                n = float(t.numel())
                if n == 0:
                    return
                bm = t.mean()
                bm2 = ((t - bm) ** 2).sum()
                tot = self.count + n
                delta = bm - self.mean
                self.mean += delta * (n / tot)
                self.m2 += bm2 + delta**2 * self.count * n / tot
                self.count.fill_(tot)

        return ValueNorm()


def _modules(cfg: MarlConfig, env: Any) -> tuple[Any, Any]:
    """The TorchRL actor (ProbabilisticActor) and critic (TensorDictModule) of ``cfg``."""
    import torch
    from tensordict.nn import TensorDictModule
    from torchrl.modules import ProbabilisticActor

    from rigid_env.envs.torchrl_env import GROUP

    obs_dim = env.observation_spec[GROUP, "observation"].shape[-1]
    state_dim = env.observation_spec["state"].shape[-1]
    I, l = env.n_agents, env.config.num_headings
    actor_net = build_actor_net(obs_dim, l, cfg.net_arch)
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "logits")]),
        in_keys={"logits": (GROUP, "logits")},
        out_keys=[(GROUP, "action")],
        distribution_class=torch.distributions.Categorical,
        return_log_prob=True,
        log_prob_key=(GROUP, "sample_log_prob"),
    )
    key: Any
    if cfg.algo == "mappo":
        net, key = _TeamCritic.build(state_dim, I, cfg.critic_arch), "state"
    else:
        net, key = _mlp(obs_dim, 1, cfg.critic_arch), (GROUP, "observation")
    if cfg.value_norm:
        net = _ValueNorm.build(net)
    critic = TensorDictModule(net, in_keys=[key], out_keys=[(GROUP, "state_value")])
    return actor, critic


# --------------------------------------------------------------------------- run folder
def _versions() -> dict[str, str]:
    import torch
    import torchrl

    import rigid_env

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "torch": torch.__version__,
        "torchrl": torchrl.__version__,
        "rigid_env": rigid_env.__version__,
    }


def load_marl_run_config(
    folder: str | Path,
) -> tuple[MarlConfig, ScenarioConfig, EstimatorConfig, RewardConfig]:
    """The four configs of a MARL run folder's ``config.json``; ``ValueError`` naming the file
    when it is not one (or is damaged), ``FileNotFoundError`` when it is missing."""
    path = Path(folder) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"no config.json in {folder} (not a rigid-env train folder)")
    try:
        d = json.loads(path.read_text())
        if d.get("train", {}).get("algo") not in MARL_ALGOS:
            raise ValueError("it holds no MAPPO/IPPO run (train.algo)")

        def tup(v: Any) -> Any:
            return tuple(tup(x) for x in v) if isinstance(v, list) else v

        def build(cls: type, values: dict[str, Any]) -> Any:
            return cls(**{k: tup(v) for k, v in values.items()})

        return (
            build(MarlConfig, d["train"]),
            build(ScenarioConfig, d["scenario"]),
            build(EstimatorConfig, d["estimator"]),
            build(RewardConfig, d["reward"]),
        )
    except (ValueError, TypeError, KeyError, AttributeError) as exc:
        raise ValueError(f"{path}: not a readable MAPPO/IPPO run config ({exc})") from None


def _checkpoints(folder: Path) -> list[tuple[Path, int]]:
    """The checkpoints of ``folder``, newest first."""
    if not folder.is_dir():
        return []
    found = [(p, int(m.group(1))) for p in folder.iterdir() if (m := _CKPT_RE.match(p.name))]
    return sorted(found, key=lambda t: t[1], reverse=True)


def _torch_load(path: Path) -> dict[str, Any]:
    """A ``.pt`` file of a run, read without unpickling code (``weights_only=True``)."""
    import torch

    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises UnpicklingError, RuntimeError, EOFError, ...
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"{path} is not a readable rigid-env MARL file: {first}") from None
    if not isinstance(data, dict) or "actor" not in data:
        raise ValueError(f"{path} is not a rigid-env MARL file (no 'actor' weights)")
    return data


def _load_state(module: Any, state: Any, path: Path, what: str) -> None:
    """``module.load_state_dict(state)``, refusing tensors of other names or shapes."""
    own = module.state_dict()
    if not isinstance(state, dict) or set(state) != set(own):
        raise ValueError(f"{path}: the {what} weights do not match the run's config.json")
    for k, v in own.items():
        if getattr(state[k], "shape", None) != v.shape:
            raise ValueError(
                f"{path}: the {what} weight {k} has shape {tuple(getattr(state[k], 'shape', ()))}"
                f", the run's config.json gives {tuple(v.shape)}"
            )
    module.load_state_dict(state)


def _save(path: Path, data: dict[str, Any]) -> None:
    import torch

    buf = io.BytesIO()
    torch.save(data, buf)
    atomic_write(path, buf.getvalue())


def _train_seed(seed: int, env_steps: int) -> int:
    """The training envs' base seed: derived, so training never plays the evaluation's seeds
    (0, 1, ...), and fresh for a resumed run (it does not replay the first run's episodes)."""
    ss = np.random.SeedSequence(entropy=int(seed), spawn_key=(0x6D61, int(env_steps)))
    return int(ss.generate_state(1, dtype=np.uint32)[0]) // 2


def load_marl_actor(folder: str | Path, path: str | Path | None = None) -> tuple[Any, MarlConfig]:
    """The trained actor network of a MARL run (``model.pt``, or ``path``) and its config."""
    folder = Path(folder)
    cfg, scenario, _, _ = load_marl_run_config(folder)
    from rigid_env.core.observation import agent_obs_bounds

    lo, _ = agent_obs_bounds(scenario.num_uavs, cfg.observation_config)
    net = build_actor_net(lo.size, scenario.num_headings, cfg.net_arch)
    p = folder / "model.pt" if path is None else Path(path)
    _load_state(net, _torch_load(p)["actor"], p, "actor")
    net.eval()
    return net, cfg


# --------------------------------------------------------------------------- training
def train_marl(
    cfg: MarlConfig,
    scenario: ScenarioConfig | None = None,
    estimator: EstimatorConfig | None = None,
    reward: RewardConfig | None = None,
    *,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    command: Sequence[str] | None = None,
) -> MarlResult:
    """Train MAPPO or IPPO and write the run folder ``cfg.out`` (conventions of
    :func:`rigid_env.agents.ppo.train`: ``resume`` continues from the newest readable checkpoint
    with the saved configs, only ``timesteps`` may grow; ``force`` replaces an earlier MARL run,
    removing only the files a run writes; a lock keeps two trainers out of one folder)."""
    if resume and force:
        raise ValueError("--resume and --force exclude each other")
    if cfg.out is None:
        cfg = dataclasses.replace(cfg, out=f"out/train-{time.strftime('%Y%m%d-%H%M%S')}")
    assert cfg.out is not None
    out = Path(cfg.out)
    if resume and not (out / "config.json").is_file():
        raise FileNotFoundError(
            f"nothing to resume: no config.json in {out} (not a rigid-env train folder)"
        )
    if not resume:  # a resumed run uses the CPUs here (_train_locked)
        check_torch_threads(cfg.torch_threads)
    check_owner(out, TOOL)  # an evaluation's or a suite's folder: never replaced
    with FolderLock(out, ".train.lock", what="rigid-env train"):
        return _train_locked(
            cfg, scenario, estimator, reward, resume=resume, force=force, progress=progress,
            command=command,
        )  # fmt: skip


def _remove_run(out: Path) -> None:
    for name in _RUN_FILES:
        (out / name).unlink(missing_ok=True)
    ckpt = out / "checkpoints"
    for p, _ in _checkpoints(ckpt):
        p.unlink()
    if ckpt.is_dir() and not any(ckpt.iterdir()):
        ckpt.rmdir()


def _prepare(
    cfg: MarlConfig,
    scenario: ScenarioConfig | None,
    estimator: EstimatorConfig | None,
    reward: RewardConfig | None,
    *,
    resume: bool,
    force: bool,
    out: Path,
) -> tuple[MarlConfig, ScenarioConfig, EstimatorConfig, RewardConfig, dict[str, Any] | None]:
    """The run's configs and, when resuming, its newest readable checkpoint."""
    state: dict[str, Any] | None = None
    if resume:
        if scenario is not None or estimator is not None or reward is not None:
            raise ValueError(
                "resume uses the run's saved configs: pass no scenario/estimator/reward"
            )
        saved, scenario, estimator, reward = load_marl_run_config(out)
        cfg = dataclasses.replace(saved, timesteps=cfg.timesteps, out=str(out))
        for p, n in _checkpoints(out / "checkpoints"):
            try:
                state = _torch_load(p)
            except ValueError as exc:
                aside = p.with_name(p.name + ".corrupt")
                p.replace(aside)
                print(f"rigid-env: {exc}; moved to {aside.name}", file=sys.stderr)
                continue
            if cfg.timesteps < n:
                raise ValueError(
                    f"--timesteps {cfg.timesteps} is below the {n} env steps the run in {out} "
                    f"has done; give a larger total (the saved one is {saved.timesteps})"
                )
            break
        if state is None:
            print("no checkpoint yet: starting the run from scratch with its saved configs",
                  file=sys.stderr)  # fmt: skip
    else:
        scenario = scenario if scenario is not None else ScenarioConfig()
        estimator = estimator_for(scenario, estimator)
        reward = reward if reward is not None else RewardConfig()
        check_compatible(scenario, estimator)
        check_observation(cfg.observation_config, estimator)
        if (out / "config.json").exists() or _checkpoints(out / "checkpoints"):
            if not force:
                raise FileExistsError(
                    f"{out} already holds a training run: pass --resume to continue it, "
                    "--force to replace it, or choose another --out"
                )
            _check_own_folder(out)
            _remove_run(out)
        out.mkdir(parents=True, exist_ok=True)
    return cfg, scenario, estimator, reward, state


def _check_own_folder(out: Path) -> None:
    """``--force`` replaces only a MARL run: refuse a folder another tool (or PPO) wrote."""
    try:
        d = json.loads((out / "config.json").read_text())
    except (OSError, ValueError):
        d = {}
    if d.get("train", {}).get("algo") not in MARL_ALGOS:
        raise FileExistsError(
            f"{out} holds something other than a MAPPO/IPPO run (its config.json is not one): "
            "--force replaces only a run of the same kind; choose another --out"
        )


def _train_locked(
    cfg: MarlConfig,
    scenario: ScenarioConfig | None,
    estimator: EstimatorConfig | None,
    reward: RewardConfig | None,
    *,
    resume: bool,
    force: bool,
    progress: bool,
    command: Sequence[str] | None,
) -> MarlResult:
    import torch
    from torchrl.objectives import ClipPPOLoss, ValueEstimators
    from tqdm import tqdm

    from rigid_env.agents.curves import append_curve_row, last_wall_time, truncate_curves
    from rigid_env.envs.torchrl_env import GROUP, RSSMultiAgentEnv

    out = Path(str(cfg.out))
    cfg, scenario, estimator, reward, state = _prepare(
        cfg, scenario, estimator, reward, resume=resume, force=force, out=out
    )
    doc: dict[str, Any] = {
        TOOL_KEY: TOOL,
        "train": dataclasses.asdict(cfg),
        "scenario": dataclasses.asdict(scenario),
        "estimator": dataclasses.asdict(estimator),
        "reward": dataclasses.asdict(reward),
        "ppo_gamma": reward.gamma,
        "timesteps_unit": "env steps",
        "versions": _versions(),
        "command": list(command) if command is not None else None,
    }
    if resume:
        old = json.loads((out / "config.json").read_text())
        doc["resumed"] = [*old.get("resumed", []), {"command": doc["command"]}]
        doc["command"] = old.get("command")
    atomic_write(out / "config.json", (json.dumps(doc, indent=2) + "\n").encode())

    if cfg.torch_threads:  # resumed on a machine with fewer CPUs: those it has
        torch.set_num_threads(min(cfg.torch_threads, available_cores()))
    done_steps = int(state["env_steps"]) if state is not None else 0
    if state is None:
        truncate_curves(out / "curves.csv", 0)
    else:
        truncate_curves(out / "curves.csv", done_steps)
    torch.manual_seed(_train_seed(cfg.seed, done_steps))
    env = RSSMultiAgentEnv(
        scenario,
        num_envs=cfg.n_envs,
        estimator=estimator,
        reward=reward,
        terminate_on_success=cfg.terminate_on_success,
        observation=cfg.observation,
        likelihood_cells=cfg.likelihood_cells,
        agent_id=cfg.agent_id,
    )
    env.set_seed(_train_seed(cfg.seed, done_steps))
    actor, critic = _modules(cfg, env)
    device = torch.device(cfg.device)
    actor.to(device)
    critic.to(device)
    loss = ClipPPOLoss(
        actor,
        critic,
        clip_epsilon=cfg.clip_range,
        entropy_coeff=cfg.ent_coef,
        critic_coeff=cfg.vf_coef,
        loss_critic_type="l2",
        normalize_advantage=True,
        normalize_advantage_exclude_dims=(-2,),  # each UAV's advantages on their own
    )
    loss.set_keys(
        reward=(GROUP, "reward"),
        action=(GROUP, "action"),
        sample_log_prob=(GROUP, "sample_log_prob"),
        value=(GROUP, "state_value"),
        done=(GROUP, "done"),
        terminated=(GROUP, "terminated"),
        advantage=(GROUP, "advantage"),
        value_target=(GROUP, "value_target"),
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=reward.gamma, lmbda=cfg.gae_lambda)
    optim = _adam(loss.parameters(), cfg.learning_rate)
    actor_params, critic_params = list(actor.parameters()), list(critic.parameters())
    if state is not None:
        ckpt_path = out / "checkpoints" / f"marl_{done_steps}_steps.pt"
        _load_state(actor.module[0].module, state["actor"], ckpt_path, "actor")
        _load_state(critic.module, state["critic"], ckpt_path, "critic")
        optim.load_state_dict(state["optimizer"])
    episodes = int(state["episodes"]) if state is not None else 0

    remaining = cfg.timesteps - done_steps
    model_path = out / "model.pt"
    if remaining <= 0:
        if not model_path.exists():
            _save(model_path, {"actor": actor.module[0].module.state_dict()})
        return MarlResult(out, model_path, done_steps, 0, 0.0)
    fpb = cfg.frames_per_batch
    n_batches = math.ceil(remaining / fpb)
    collector = _collector_class()(
        env, actor, frames_per_batch=fpb, total_frames=n_batches * fpb, device=device
    )
    window: deque[tuple[float, float, bool, float, int]] = deque(maxlen=max(100, cfg.n_envs))
    run_ret = np.zeros(cfg.n_envs)
    run_task = np.zeros(cfg.n_envs)
    wall_before = last_wall_time(out / "curves.csv")
    bar = tqdm(total=cfg.timesteps, initial=done_steps, desc=f"train {cfg.algo}", unit="step",
               disable=not progress, file=sys.stderr, dynamic_ncols=True)  # fmt: skip
    next_ckpt = _next_multiple(done_steps, cfg.checkpoint_every)
    t0 = time.perf_counter()
    t_batch = t0
    interrupted = False
    gen = torch.Generator().manual_seed(_train_seed(cfg.seed, done_steps) + 1)
    try:
        for data in collector:
            episodes += _episode_stats(data, run_ret, run_task, window)
            with torch.no_grad():
                loss.value_estimator(
                    data,
                    params=loss.critic_network_params,
                    target_params=loss.target_critic_network_params,
                )
            if cfg.value_norm:
                critic.module.update(data[GROUP, "value_target"])
            # only what the loss reads: a minibatch gathers each of these (the infos and the
            # "next" entries would triple the gather's cost)
            flat = data.select(*_loss_keys(cfg.algo)).reshape(-1)
            n = flat.shape[0]
            for _ in range(cfg.n_epochs):
                perm = torch.randperm(n, generator=gen)
                for i in range(0, n, cfg.batch_size):
                    mb = flat[perm[i : i + cfg.batch_size]].to(device)
                    lv = loss(mb)
                    total = lv["loss_objective"] + lv["loss_critic"] + lv["loss_entropy"]
                    optim.zero_grad(set_to_none=True)
                    total.backward()
                    torch.nn.utils.clip_grad_norm_(actor_params, cfg.max_grad_norm)
                    torch.nn.utils.clip_grad_norm_(critic_params, cfg.max_grad_norm)
                    optim.step()
            collector.update_policy_weights_()
            done_steps += n
            now = time.perf_counter()
            append_curve_row(out / "curves.csv", _curve_row(
                done_steps, wall_before + now - t0, episodes, window, n / (now - t_batch)
            ))  # fmt: skip
            t_batch = now
            bar.update(n)
            if cfg.checkpoint_every and done_steps >= next_ckpt:
                _checkpoint(out, actor, critic, optim, done_steps, episodes)
                next_ckpt = _next_multiple(done_steps, cfg.checkpoint_every)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        wall = time.perf_counter() - t0
        bar.close()
        collector.shutdown()
    # the last checkpoint is always the latest state: --resume starts there
    _checkpoint(out, actor, critic, optim, done_steps, episodes)
    stepped = done_steps - (cfg.timesteps - remaining)
    if interrupted:
        print(f"interrupted at {done_steps} env steps; continue with --resume", file=sys.stderr)
        return MarlResult(out, None, done_steps, stepped, wall)
    _save(model_path, {"actor": actor.module[0].module.state_dict()})
    return MarlResult(out, model_path, done_steps, stepped, wall)


def _loss_keys(algo: str) -> list[Any]:
    """The entries of a rollout that ClipPPOLoss reads (after GAE wrote the advantage)."""
    from rigid_env.envs.torchrl_env import GROUP

    keys: list[Any] = [(GROUP, k) for k in ("observation", "action", "sample_log_prob",
                                             "advantage", "value_target")]  # fmt: skip
    return [*keys, "state"] if algo == "mappo" else keys


def _adam(params: Any, lr: float) -> Any:
    """Adam, fused where this torch has the fused CPU kernel (one call for every parameter)."""
    import torch

    params = list(params)
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(params, lr=lr)


def _collector_class() -> Any:
    """TorchRL's single-process collector: ``Collector`` (TorchRL >= 0.11), else the older
    ``SyncDataCollector`` (the same class under its deprecated name)."""
    import torchrl.collectors as collectors

    return getattr(collectors, "Collector", None) or collectors.SyncDataCollector


def _next_multiple(n: int, every: int) -> int:
    return (n // every + 1) * every if every else sys.maxsize


def _checkpoint(out: Path, actor: Any, critic: Any, optim: Any, steps: int, episodes: int) -> None:
    (out / "checkpoints").mkdir(exist_ok=True)
    _save(
        out / "checkpoints" / f"marl_{steps}_steps.pt",
        {
            "actor": actor.module[0].module.state_dict(),
            "critic": critic.module.state_dict(),
            "optimizer": optim.state_dict(),
            "env_steps": steps,
            "episodes": episodes,
        },
    )


def _episode_stats(
    data: Any,
    run_ret: np.ndarray,
    run_task: np.ndarray,
    window: deque[tuple[float, float, bool, float, int]],
) -> int:
    """Add the episodes that ended in rollout ``data`` (shape ``(B, T)``) to ``window``."""
    from rigid_env.envs.torchrl_env import GROUP

    nxt = data["next"]
    reward = nxt[GROUP, "reward"][..., 0, 0].double().numpy()  # (B, T), the team reward
    done = nxt["done"][..., 0].numpy()
    info = nxt["info"]
    task = np.sum([info[f"reward_{t}"].numpy() for t in TASK_TERMS], axis=0)  # no accuracy term
    success = info["is_success"].numpy()
    stime = info["search_time_s"].numpy()
    length = info["epoch"].numpy()
    ended = 0
    for t in range(reward.shape[1]):
        run_ret += reward[:, t]
        run_task += task[:, t]
        for b in np.flatnonzero(done[:, t]).tolist():
            window.append((run_ret[b], run_task[b], bool(success[b, t]), stime[b, t],
                           int(length[b, t])))  # fmt: skip
            run_ret[b] = run_task[b] = 0.0
            ended += 1
    return ended


def _curve_row(
    steps: int,
    wall: float,
    episodes: int,
    window: deque[tuple[float, float, bool, float, int]],
    rate: float,
) -> dict[str, Any]:
    if window:
        ret, task, ok, st, ln = (np.asarray(c) for c in zip(*window, strict=True))
        hit = st[ok]
        return {
            "timesteps": steps,
            "wall_s": wall,
            "episodes": episodes,
            "return": float(ret.mean()),
            "task_return": float(task.mean()),
            "success_rate": float(ok.mean()),
            "search_time_s": float(hit.mean()) if hit.size else "",
            "length": float(ln.mean()),
            "env_steps_per_s": rate,
        }
    return {
        "timesteps": steps, "wall_s": wall, "episodes": episodes, "return": "",
        "task_return": "", "success_rate": "", "search_time_s": "", "length": "",
        "env_steps_per_s": rate,
    }  # fmt: skip
