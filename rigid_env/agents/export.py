"""ONNX export of a trained policy: ``rigid-env export --onnx OUT.onnx <run or model.zip>``.

The exported graph is the deterministic action of the SB3 policy (what
``model.predict(obs, deterministic=True)`` returns), for a UAV's companion computer that runs
onnxruntime rather than Python, torch and stable-baselines3:

input ``observation``
    float32 array of shape ``(batch, D)``: the env observation the model was trained on
    (``D = 6 I + 7``, plus ``G^2`` likelihood cells for ``observation="likelihood"``;
    :mod:`rigid_env.core.observation` documents each entry). Central mode: one row per team;
    shared mode: one row per UAV, its per-agent observation (own block first, then its
    identity when ``TrainConfig.agent_id`` is set).
output ``action``
    int64 heading indices in ``[0, num_headings)``: shape ``(batch, I)`` in the central mode
    (one per UAV), ``(batch,)`` in the shared mode (the row's UAV).

The graph is the policy MLP, the action head and an argmax over each UAV's logits; the model's
mode, sizes and source are in the ONNX file's metadata (``metadata_props``). It is exported
with torch's TorchScript exporter (``torch.onnx.export(..., dynamo=False)``): torch 2.13's
default exporter fails on SB3's policy (``GuardOnDataDependentSymNode``).
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rigid_env.fileio import atomic_write

__all__ = ["ExportResult", "export_onnx", "resolve_model"]

INPUT_NAME = "observation"
OUTPUT_NAME = "action"
MAX_CHECK = 100_000
"""Most observations of the onnxruntime check (``check``)."""
MIN_OPSET, MAX_OPSET = 7, 20
"""The opsets accepted: the range of torch's TorchScript exporter (``dynamo=False``)."""


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_onnx` wrote and checked."""

    path: Path
    """the ONNX file"""
    model: Path
    """the exported model.zip (or checkpoint)"""
    mode: str
    """"central" or "shared" """
    obs_dim: int
    """``D``, the observation's length"""
    checked: int
    """observations on which onnxruntime's actions equalled the torch policy's (0: not
    checked, onnxruntime missing)"""


def resolve_model(target: str | Path) -> Path:
    """The model of ``target``: a model zip itself, or a run folder's ``model.zip``."""
    p = Path(target)
    if p.is_dir():
        model = p / "model.zip"
        if not model.is_file() and (p / "model.pt").is_file():
            raise ValueError(
                f"{p} is a MAPPO/IPPO run (model.pt): rigid-env export takes the PPO models "
                "of rigid-env train --algo ppo (model.zip)"
            )
        if not model.is_file():
            raise FileNotFoundError(
                f"no model.zip in {p} (a run that has not finished: pass one of its "
                "checkpoints/model_<timesteps>_steps.zip)"
            )
        return model
    if not p.is_file():
        raise FileNotFoundError(f"no model or run folder at {p}")
    return p


def _actor(model: Any, mode: str) -> Any:
    """A torch module: observation -> deterministic heading indices."""
    import torch

    policy = model.policy
    nvec = (
        [int(n) for n in model.action_space.nvec]
        if mode == "central"
        else [int(model.action_space.n)]
    )

    class DeterministicActor(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.features = policy.pi_features_extractor
            self.mlp = policy.mlp_extractor
            self.action_net = policy.action_net

        def forward(self, observation: torch.Tensor) -> torch.Tensor:
            # SB3's Box preprocessing is a float cast; then the actor's MLP and its logits
            latent = self.mlp.forward_actor(self.features(observation.float()))
            logits = self.action_net(latent)
            if mode == "shared":
                return logits.argmax(dim=1)
            parts = torch.split(logits, nvec, dim=1)
            return torch.stack([p.argmax(dim=1) for p in parts], dim=1)

    return DeterministicActor().eval()


def export_onnx(
    target: str | Path,
    out: str | Path,
    *,
    force: bool = False,
    check: int = 100,
    opset: int | None = None,
) -> ExportResult:
    """Export the deterministic policy of a ``rigid-env train`` model to ONNX.

    Parameters
    ----------
    target : path
        A run folder (its ``model.zip``) or a model zip (``model.zip``, a checkpoint).
    out : path
        The ONNX file (written atomically).
    force : bool
        Replace an existing ``out``.
    check : int
        Observations (uniform within the observation bounds) on which onnxruntime's actions
        are compared with the torch policy's; a difference is a ``RuntimeError``. 0, or
        onnxruntime missing: no check.
    opset : int, optional
        ONNX opset (default: torch's).

    Raises
    ------
    FileExistsError
        ``out`` exists and ``force`` is not set.
    FileNotFoundError
        No model at ``target``.
    ValueError
        The model or its run's ``config.json`` does not load (one line, naming the file).
    ImportError
        ``onnx`` is not installed (the ``export`` extra).
    """
    import importlib.util

    import torch

    from rigid_env import __version__
    from rigid_env.agents.ppo import load_ppo, load_run_config
    from rigid_env.agents.ppo_policy import find_run_folder
    from rigid_env.core.observation import agent_obs_bounds, obs_bounds

    if isinstance(check, bool) or not isinstance(check, int) or not 0 <= check <= MAX_CHECK:
        raise ValueError(f"check must be an integer in [0, {MAX_CHECK}], got {check!r}")
    if opset is not None and (
        isinstance(opset, bool) or not isinstance(opset, int) or not MIN_OPSET <= opset <= MAX_OPSET
    ):
        raise ValueError(
            f"opset must be an integer in [{MIN_OPSET}, {MAX_OPSET}] (torch's TorchScript "
            f"exporter), got {opset!r}"
        )
    out = Path(out)
    if out.exists() and not force:
        raise FileExistsError(f"{out} exists: pass --force to replace it")
    # the model first: a missing or bad one is named even where onnx is not installed
    model_path = resolve_model(target)
    folder = find_run_folder(model_path)
    cfg, scenario, _, reward = load_run_config(folder)
    model = load_ppo(model_path, cfg, scenario, gamma=reward.gamma, device="cpu")
    if importlib.util.find_spec("onnx") is None:
        raise ImportError(
            'export needs onnx (the export extra): pip install "rigid-env[export]" (in a '
            'checkout: pip install -e ".[export]")'
        )
    import onnx

    actor = _actor(model, cfg.mode)
    bounds = obs_bounds if cfg.mode == "central" else agent_obs_bounds
    lo, hi = bounds(scenario.num_uavs, cfg.observation_config)
    dummy = torch.zeros(1, lo.size, dtype=torch.float32)
    buf = io.BytesIO()
    with warnings.catch_warnings():
        # the TorchScript exporter is deprecated in torch 2.9+, and the only one that works
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", FutureWarning)
        torch.onnx.export(
            actor,
            (dummy,),
            buf,  # type: ignore[arg-type]  # the TorchScript exporter writes to a file object too
            input_names=[INPUT_NAME],
            output_names=[OUTPUT_NAME],
            dynamic_axes={INPUT_NAME: {0: "batch"}, OUTPUT_NAME: {0: "batch"}},
            opset_version=opset,
            dynamo=False,
        )
    proto = onnx.load_from_string(buf.getvalue())
    meta = {
        "rigid_env_version": __version__,
        "mode": cfg.mode,
        "num_uavs": str(scenario.num_uavs),
        "num_headings": str(scenario.num_headings),
        "observation": cfg.observation,
        "obs_dim": str(lo.size),
        "source_model": str(model_path),
        "input": f"{INPUT_NAME}: float32 (batch, {lo.size}), the env observation",
        "output": (
            f"{OUTPUT_NAME}: int64 heading indices, "
            + (f"(batch, {scenario.num_uavs})" if cfg.mode == "central" else "(batch,)")
        ),
    }
    for key, value in meta.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    blob = proto.SerializeToString()
    checked = 0
    if check > 0 and importlib.util.find_spec("onnxruntime") is not None:
        checked = _check(blob, actor, lo, hi, check)
    atomic_write(out, blob)
    return ExportResult(out, model_path, cfg.mode, int(lo.size), checked)


def _check(blob: bytes, actor: Any, lo: np.ndarray, hi: np.ndarray, n: int) -> int:
    """Compare onnxruntime's actions with the torch actor's on ``n`` random observations."""
    import onnxruntime as ort
    import torch

    obs = np.random.default_rng(0).uniform(lo, hi, size=(n, lo.size)).astype(np.float32)
    sess = ort.InferenceSession(blob, providers=["CPUExecutionProvider"])
    (got,) = sess.run(None, {INPUT_NAME: obs})
    with torch.no_grad():
        want = actor(torch.as_tensor(obs)).numpy()
    if not np.array_equal(got, want):
        bad = int(np.sum(np.any(np.asarray(got).reshape(n, -1) != want.reshape(n, -1), axis=1)))
        raise RuntimeError(
            f"the exported graph's actions differ from the torch policy's on {bad} of {n} "
            "observations (a torch.onnx bug?); the file was not written"
        )
    return n
