"""Reading a stable-baselines3 model archive of ``rigid-env train`` without trusting it.

An SB3 zip holds ``data`` (JSON, some entries cloudpickled), ``policy.pth`` and
``policy.optimizer.pth`` (torch files) and ``pytorch_variables.pth``. A plain ``PPO.load``
unpickles the cloudpickled entries (running whatever code they carry) and builds the network
from the zip's own ``policy_kwargs`` and sizes (``n_steps``, ``n_envs``): a crafted file asking
for ``net_arch=[200000, 200000]`` allocates 160 GB. :func:`sanitized_archive` instead

1. bounds every member's declared size by what the run's ``config.json`` architecture needs,
   before reading it;
2. reads the torch files with ``torch.load(weights_only=True)`` only (a file with pickled
   objects is refused in one line, never unpickled) and checks every tensor's shape against
   the architecture of ``config.json``
   (:func:`rigid_env.agents.train_bounds.expected_state_shapes`);
3. writes a new archive in memory whose ``data`` holds only the run's own hyperparameters
   (from ``config.json``), a few validated counters (timesteps, updates) and placeholders for
   the pickled entries, which ``custom_objects`` replaces by objects rebuilt from the configs.

Every problem is a ``ValueError`` of one line naming the file (an unreadable file an
``OSError``).
"""

from __future__ import annotations

import io
import json
import math
import numbers
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rigid_env.agents.train_bounds import expected_state_shapes, param_count, parameter_shapes
from rigid_env.core.config import ScenarioConfig

if TYPE_CHECKING:
    from rigid_env.agents.ppo import TrainConfig

__all__ = ["sanitized_archive"]

_MIB = 2**20
_TORCH_FILES = ("policy.pth", "policy.optimizer.pth", "pytorch_variables.pth")
_COUNTERS = (
    "num_timesteps",
    "_total_timesteps",
    "_num_timesteps_at_start",
    "_episode_num",
    "_n_updates",
    "start_time",
)
"""Integer counters of ``data`` that a resumed run continues (each checked: an int >= 0)."""


def _limits(cfg: TrainConfig, scenario: ScenarioConfig) -> dict[str, int]:
    """Largest declared size of each member [bytes]: the weights' float32 bytes (x3 for the
    optimizer: the weights' two Adam moments and per-tensor steps), plus 1 MiB of headers."""
    weights = 4 * param_count(cfg, scenario)
    return {
        "data": 16 * _MIB,
        "policy.pth": 2 * weights + _MIB,
        "policy.optimizer.pth": 3 * weights + _MIB,
        "pytorch_variables.pth": _MIB,
    }


def _torch_load(path: Path, name: str, blob: bytes) -> Any:
    import torch

    try:
        return torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises UnpicklingError, RuntimeError, EOFError, ...
        # not torch's message: it is many lines and advises weights_only=False
        why = "pickled objects other than tensors" if "Weights only" in str(exc) else "no"
        raise ValueError(
            f"{path}: {name} is not a plain tensor file ({why} torch data; refused: rigid-env "
            f"reads weights with torch.load(weights_only=True) only, {type(exc).__name__})"
        ) from None


def _check_policy(path: Path, state: Any, shapes: dict[str, tuple[int, ...]]) -> None:
    import torch

    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"{path}: policy.pth is not a state dict of tensors")
    missing = [k for k in shapes if k not in state]
    extra = [k for k in state if k not in shapes]
    if missing or extra:
        raise ValueError(
            f"{path}: policy.pth does not fit the architecture of config.json "
            f"(missing {missing[:3]}, unexpected {extra[:3]})"
        )
    for k, want in shapes.items():
        got = tuple(state[k].shape)
        if got != want or not state[k].is_floating_point():
            raise ValueError(
                f"{path}: policy.pth's {k} has shape {got} ({state[k].dtype}); the architecture "
                f"of config.json (net_arch and the scenario's sizes) needs {want}"
            )


def _check_optimizer(path: Path, state: Any, shapes: dict[str, tuple[int, ...]]) -> None:
    import torch

    order = parameter_shapes(shapes)  # the policy's parameters, in state-dict order
    groups = state.get("param_groups") if isinstance(state, dict) else None
    per_param = state.get("state") if isinstance(state, dict) else None
    if not isinstance(groups, list) or not isinstance(per_param, dict) or len(groups) != 1:
        raise ValueError(f"{path}: policy.optimizer.pth is not an Adam state of one group")
    ids = groups[0].get("params") if isinstance(groups[0], dict) else None
    if ids != list(range(len(order))):
        raise ValueError(
            f"{path}: policy.optimizer.pth holds another parameter list than the architecture "
            "of config.json"
        )
    for i, entry in per_param.items():
        if not isinstance(i, int) or not 0 <= i < len(order) or not isinstance(entry, dict):
            raise ValueError(f"{path}: policy.optimizer.pth has a bad state entry {i!r}")
        for key, t in entry.items():
            if isinstance(t, torch.Tensor) and t.ndim and tuple(t.shape) != order[i]:
                raise ValueError(
                    f"{path}: policy.optimizer.pth's {key} of parameter {i} has shape "
                    f"{tuple(t.shape)}, the architecture of config.json needs {order[i]}"
                )


def _counter(path: Path, key: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, numbers.Integral) or not 0 <= int(v) < 2**63:
        raise ValueError(f"{path}: data's {key} must be an integer >= 0, got {v!r}")
    return int(v)


def sanitized_archive(
    path: Path,
    cfg: TrainConfig,
    scenario: ScenarioConfig,
    *,
    gamma: float,
    custom_objects: dict[str, Any],
) -> bytes:
    """A checked copy of the model archive at ``path``, ready for ``PPO.load``.

    ``custom_objects`` (the spaces, schedules and policy class rebuilt from the configs) are
    the values of the pickled entries; every other entry comes from ``cfg`` and ``gamma``, or
    is one of the checked counters. See the module docstring.
    """
    try:
        z = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, ValueError, EOFError) as exc:
        raise ValueError(f"{path} is not a stable-baselines3 model archive: {exc}") from None
    with z:
        infos = {i.filename: i for i in z.infolist()}
        if "data" not in infos or "policy.pth" not in infos:
            raise ValueError(
                f"{path} is not a stable-baselines3 model archive (it has no data or policy.pth)"
            )
        others = sorted(n for n in infos if n.endswith(".pth") and n not in _TORCH_FILES)
        if others:
            raise ValueError(f"{path}: unexpected torch file(s) {others} in the archive")
        limits = _limits(cfg, scenario)
        for name, limit in limits.items():
            if name in infos and infos[name].file_size > limit:
                raise ValueError(
                    f"{path}: {name} declares {infos[name].file_size} bytes, more than the "
                    f"{limit} bytes that the architecture of config.json (net_arch="
                    f"{list(cfg.net_arch)}) needs: not this run's model"
                )
        try:
            blobs = {n: z.read(n) for n in limits if n in infos}
        except (zipfile.BadZipFile, EOFError, ValueError) as exc:  # a bad CRC, a truncation
            raise ValueError(f"{path}: the archive is damaged ({exc})") from None
    try:
        data = json.loads(blobs["data"].decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"{path}: the archive's data is not JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: the archive's data is not a JSON object")
    shapes = expected_state_shapes(cfg, scenario)
    _check_policy(path, _torch_load(path, "policy.pth", blobs["policy.pth"]), shapes)
    if "policy.optimizer.pth" in blobs:
        opt = _torch_load(path, "policy.optimizer.pth", blobs["policy.optimizer.pth"])
        _check_optimizer(path, opt, shapes)
    if "pytorch_variables.pth" in blobs:
        _torch_load(path, "pytorch_variables.pth", blobs["pytorch_variables.pth"])

    per_copy = scenario.num_uavs if cfg.mode == "shared" else 1
    clean: dict[str, Any] = {
        # the run's hyperparameters: config.json's, whatever the archive says
        "policy_kwargs": {"net_arch": list(cfg.net_arch)},
        "n_steps": cfg.n_steps,
        "n_envs": cfg.n_envs * per_copy,  # replaced by the env's when one is given
        "batch_size": cfg.batch_size,
        "n_epochs": cfg.n_epochs,
        "gamma": float(gamma),
        "gae_lambda": cfg.gae_lambda,
        "ent_coef": cfg.ent_coef,
        "vf_coef": cfg.vf_coef,
        "max_grad_norm": cfg.max_grad_norm,
        "learning_rate": cfg.learning_rate,
        "verbose": 0,
        "use_sde": False,
        "sde_sample_freq": -1,
        "normalize_advantage": True,
        "clip_range_vf": None,
        "target_kl": None,
        "action_noise": None,
        "rollout_buffer_kwargs": {},
        "_last_original_obs": None,
        "_stats_window_size": 100,
        "seed": cfg.seed,
    }
    for key in _COUNTERS:
        if key in data:
            clean[key] = _counter(path, key, data[key])
    progress = data.get("_current_progress_remaining", 1.0)
    if isinstance(progress, numbers.Real) and math.isfinite(float(progress)):
        clean["_current_progress_remaining"] = float(progress)
    log = data.get("tensorboard_log")
    clean["tensorboard_log"] = log if isinstance(log, str) else None
    # the pickled entries: placeholders that custom_objects replaces (keys must be present)
    for key in custom_objects:
        clean[key] = None
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as out:
        out.writestr("data", json.dumps(clean))
        for name in _TORCH_FILES:
            if name in blobs:
                out.writestr(name, blobs[name])
    return buf.getvalue()
