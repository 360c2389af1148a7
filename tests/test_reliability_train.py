"""Reliability of ``rigid-env train``, of model loading and of ``rigid-env export`` (issue 22,
rows 13-17 and 26): bad options refused before any file is written, bounds on memory and
threads, corrupt config.json and crafted model archives reported in one line."""

from __future__ import annotations

import io
import json
import shutil
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch

from rigid_env.agents.ppo import TrainConfig, load_run_config, train
from rigid_env.agents.ppo_policy import PPOPolicy
from rigid_env.cli import main
from rigid_env.core.config import ScenarioConfig

SCENARIO = ScenarioConfig(horizon_epochs=20)
TINY = ["--n-steps", "64", "--batch-size", "64", "--n-epochs", "1", "--net-arch", "[8]"]
TINY += ["--num-envs", "1", "--horizon-epochs", "20", "--no-progress"]


def _tiny_cfg(out: Path, **kw: object) -> TrainConfig:
    opts: dict[str, object] = {
        "timesteps": 128,
        "checkpoint_every": 64,
        "n_envs": 1,
        "n_steps": 64,
        "batch_size": 64,
        "n_epochs": 1,
        "net_arch": (8,),
        **kw,
    }
    return TrainConfig(out=str(out), **opts)  # type: ignore[arg-type]


def _one_line(err: str) -> str:
    """The error output, asserted to be one ``rigid-env: error:`` line and no traceback."""
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("rigid-env: error: "), err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One tiny central run (model.zip and checkpoints), copied by the tests that alter it."""
    run = tmp_path_factory.mktemp("trained") / "run"
    train(_tiny_cfg(run), SCENARIO, progress=False)
    return run


def _copy(run: Path, dest: Path) -> Path:
    shutil.copytree(run, dest)
    return dest


# ------------------------------------------------------------------ row 13: option errors
@pytest.mark.parametrize(
    ("flags", "names"),
    [
        (["--device", "tpu"], ("device", "tpu")),
        (["--seed", str(2**64)], ("seed", str(2**64))),
        (["--num-envs", "10000000"], ("n_envs", "10000000")),
        (["--n-envs", "10000000", "--timesteps", str(10**12)], ("memory", "--max-memory-gib")),
    ],
    ids=["device", "seed", "num-envs", "num-envs-memory"],
)
def test_bad_train_option_is_refused_before_any_file_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str], names: tuple[str, ...]
) -> None:
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), "--timesteps", "128", *TINY, *flags]) == 2
    line = _one_line(capsys.readouterr().err)
    for name in names:
        assert name in line
    assert not out.exists()  # nothing written, not even the lock or the folder
    # the corrected rerun is not refused (no --force needed)
    assert main(["train", "--out", str(out), "--timesteps", "64", *TINY]) == 0, (
        capsys.readouterr().err
    )
    assert (out / "model.zip").is_file()


def test_device_that_torch_does_not_know_is_a_config_error() -> None:
    for bad in ("tpu", "cuda:x", "", "cpu:0:1"):
        with pytest.raises(ValueError, match="device"):
            TrainConfig(device=bad)
    for good in ("cpu", "auto", "cuda", "cuda:1", "mps"):
        assert TrainConfig(device=good).device == good


# ------------------------------------------------------------------ row 14: rollout size
def test_one_rollout_larger_than_the_run_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), "--num-envs", "100000", "--timesteps", "256"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "25600000" in line and "--timesteps 256" in line
    assert not out.exists()
    # the shared mode: --timesteps counts env steps (SB3's 64 x 2 copies x 2 UAVs = 256 slots
    # per rollout are 128 env steps)
    cfg = _tiny_cfg(out, mode="shared", n_envs=2, timesteps=100)
    with pytest.raises(ValueError, match="128 env steps"):
        train(cfg, SCENARIO, progress=False)
    assert not out.exists()


def test_memory_estimate_and_its_cap() -> None:
    from rigid_env.agents.train_bounds import check_resources, memory_estimate

    default = memory_estimate(TrainConfig(), SCENARIO)
    assert 0 < default["total"] < 2**30  # the default run fits well below 1 GiB
    big = TrainConfig(n_envs=100_000, timesteps=10**9, max_memory_gib=8)
    est = memory_estimate(big, SCENARIO)
    # the rollout buffer alone: 256 steps x 100000 slots x (19 obs + 2 actions + 6) float32, x2
    assert est["rollout_buffer"] == 2 * 256 * 100_000 * (19 + 2 + 6) * 4
    assert est["total"] > 8 * 2**30
    with pytest.raises(ValueError, match="max_memory_gib"):
        check_resources(big, SCENARIO)
    roomy = TrainConfig(
        n_envs=100_000, timesteps=10**9, max_memory_gib=1000, checkpoint_every=10**6
    )
    assert check_resources(roomy, SCENARIO) == []
    # the default cap: the machine's physical memory (10**7 copies need about 1 TiB)
    with pytest.raises(ValueError, match=r"this machine's .* of memory"):
        check_resources(TrainConfig(n_envs=10**7, timesteps=10**12), SCENARIO)
    # a network too large for memory: [200000, 200000] has 4e10 weights per net
    with pytest.raises(ValueError, match="net_arch"):
        check_resources(TrainConfig(net_arch=(200_000, 200_000)), SCENARIO)


# ------------------------------------------------------------------ row 15: config.json
def _edit(section: str, key: str, value: object) -> Callable[[dict], None]:
    def f(doc: dict) -> None:
        doc[section][key] = value

    return f


CORRUPT: dict[str, tuple[Callable[[Path], None], str]] = {
    "garbage": (lambda p: p.write_bytes(b"\x00\x9f garbage {"), "not a JSON"),
    "truncated": (lambda p: p.write_text(p.read_text()[:50]), "not a JSON"),
    "list": (lambda p: p.write_text("[1, 2]"), "JSON object"),
    "missing-section": (
        lambda p: p.write_text(
            json.dumps({k: v for k, v in json.loads(p.read_text()).items() if k != "reward"})
        ),
        "section 'reward'",
    ),
    "unknown-key": (
        lambda p: p.write_text(
            json.dumps(
                {**(d := json.loads(p.read_text())), "train": {**d["train"], "future_knob": 1}}
            )
        ),
        "future_knob",
    ),
    "bad-value": (
        lambda p: p.write_text(
            json.dumps(
                {**(d := json.loads(p.read_text())), "train": {**d["train"], "n_envs": "eight"}}
            )
        ),
        "n_envs",
    ),
    "section-not-object": (
        lambda p: p.write_text(json.dumps({**json.loads(p.read_text()), "scenario": 3})),
        "section 'scenario'",
    ),
}


@pytest.mark.parametrize("case", sorted(CORRUPT))
def test_corrupt_config_json_is_one_line_naming_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], trained: Path, case: str
) -> None:
    run = _copy(trained, tmp_path / "run")
    corrupt, what = CORRUPT[case]
    cfg_path = run / "config.json"
    corrupt(cfg_path)
    before = cfg_path.read_bytes()
    with pytest.raises(ValueError, match=what) as info:
        load_run_config(run)
    assert str(cfg_path) in str(info.value)
    # train --resume
    assert main(["train", "--out", str(run), "--resume", "--timesteps", "192"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert str(cfg_path) in line and what in line
    assert cfg_path.read_bytes() == before  # not overwritten
    # the harness: ppo:<model>
    with pytest.raises(ValueError, match=what):
        PPOPolicy(run / "model.zip")
    args = ["evaluate", "--policy", f"ppo:{run / 'model.zip'}", "--episodes", "1"]
    args += ["--timing-episodes", "0", "--no-progress", "--out", str(tmp_path / "eval")]
    assert main(args) == 2
    line = _one_line(capsys.readouterr().err)
    assert str(cfg_path) in line and what in line


def test_unreadable_config_json_is_an_io_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], trained: Path
) -> None:
    import os

    if os.geteuid() == 0:
        pytest.skip("root reads any file")
    run = _copy(trained, tmp_path / "run")
    (run / "config.json").chmod(0)
    try:
        assert main(["train", "--out", str(run), "--resume", "--timesteps", "192"]) == 3
        assert str(run / "config.json") in _one_line(capsys.readouterr().err)
    finally:
        (run / "config.json").chmod(0o644)


# ------------------------------------------------------------------ row 16: crafted model.zip
def _rewrite_zip(path: Path, replace: dict[str, bytes]) -> None:
    with zipfile.ZipFile(path) as z:
        members = {n: z.read(n) for n in z.namelist()}
    members.update(replace)
    with zipfile.ZipFile(path, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)


class _Payload:
    """What a hostile policy.pth carries: unpickling it creates a marker file."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, tuple[str]]:
        return (Path.touch, (str(self.marker),))  # type: ignore[return-value]


def _torch_bytes(obj: object) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def test_pickle_in_policy_pth_never_runs_and_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], trained: Path
) -> None:
    run = _copy(trained, tmp_path / "run")
    marker = tmp_path / "pwned"
    evil = _torch_bytes({"weight": _Payload(marker)})
    _rewrite_zip(run / "model.zip", {"policy.pth": evil})
    with pytest.raises(ValueError, match=r"policy\.pth") as info:
        PPOPolicy(run / "model.zip")
    assert "weights_only=False" not in str(info.value) and "\n" not in str(info.value)
    assert not marker.exists()
    args = ["evaluate", "--policy", f"ppo:{run / 'model.zip'}", "--episodes", "1"]
    args += ["--timing-episodes", "0", "--no-progress", "--out", str(tmp_path / "eval")]
    assert main(args) == 2
    line = _one_line(capsys.readouterr().err)
    assert "policy.pth" in line and "weights_only=False" not in line
    # train --resume from a crafted newest checkpoint: the same one line
    ckpt = run / "checkpoints" / "model_128_steps.zip"
    _rewrite_zip(ckpt, {"policy.pth": evil})
    (run / "model.zip").unlink()
    assert main(["train", "--out", str(run), "--resume", "--timesteps", "192"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "policy.pth" in line and str(ckpt) in line
    assert not marker.exists()


def test_architecture_comes_from_config_json_not_from_the_zip(
    tmp_path: Path, trained: Path
) -> None:
    run = _copy(trained, tmp_path / "run")
    with zipfile.ZipFile(run / "model.zip") as z:
        data = json.loads(z.read("data"))
    data["policy_kwargs"] = {"net_arch": [200_000, 200_000]}
    data["n_steps"] = 10**12  # the rollout buffer's size: also config.json's, not the zip's
    data["n_envs"] = 10**9
    _rewrite_zip(run / "model.zip", {"data": json.dumps(data).encode()})
    policy = PPOPolicy(run / "model.zip")
    assert policy.model.policy.net_arch == [8]  # config.json's, nothing of 200000 allocated
    assert policy.model.n_steps == 64
    from rigid_env.envs.gym_env import RSSLocalizationEnv

    env = RSSLocalizationEnv(SCENARIO)
    env.reset(seed=0)
    policy.reset(seed=0)
    assert policy.act(env.state).shape == (2,)


def test_weights_of_another_shape_are_refused_before_allocation(
    tmp_path: Path, trained: Path
) -> None:
    run = _copy(trained, tmp_path / "run")
    with zipfile.ZipFile(run / "model.zip") as z:
        sd = torch.load(io.BytesIO(z.read("policy.pth")), weights_only=True)
    wrong = dict(sd)
    wrong["mlp_extractor.policy_net.0.weight"] = torch.zeros(9, 19)
    _rewrite_zip(run / "model.zip", {"policy.pth": _torch_bytes(wrong)})
    with pytest.raises(ValueError, match=r"mlp_extractor\.policy_net\.0\.weight") as info:
        PPOPolicy(run / "model.zip")
    assert "(9, 19)" in str(info.value) and "(8, 19)" in str(info.value)
    # a member far larger than config.json's architecture needs: refused before torch.load
    huge = dict(sd)
    huge["extra"] = torch.zeros(2**20)  # 4 MiB against a network of ~1000 weights
    _rewrite_zip(run / "model.zip", {"policy.pth": _torch_bytes(huge)})
    with pytest.raises(ValueError, match="bytes"):
        PPOPolicy(run / "model.zip")
    # not a zip at all
    (run / "model.zip").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a stable-baselines3 model archive"):
        PPOPolicy(run / "model.zip")


# ------------------------------------------------------------------ row 17: bounds, numbers
def test_torch_threads_are_bounded(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import os

    with pytest.raises(ValueError, match="torch_threads"):
        TrainConfig(torch_threads=100_000)
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), "--torch-threads", "100000", *TINY]) == 2
    assert "torch_threads" in _one_line(capsys.readouterr().err)
    cores = len(os.sched_getaffinity(0))
    assert main(["train", "--out", str(out), "--torch-threads", str(cores + 1), *TINY]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "torch_threads" in line and f"{cores} CPU" in line
    assert not out.exists()
    with pytest.raises(ValueError, match="torch_threads"):
        PPOPolicy(tmp_path / "none.zip", torch_threads=100_000)


def test_marl_torch_threads_are_bounded(tmp_path: Path) -> None:
    """The same bound for --algo mappo|ippo (rigid_env.agents.marl), checked before the folder
    exists."""
    import os

    pytest.importorskip("torchrl")
    from rigid_env.agents.marl import MarlConfig, train_marl

    with pytest.raises(ValueError, match="torch_threads"):
        MarlConfig(torch_threads=100_000)
    out = tmp_path / "marl"
    cores = len(os.sched_getaffinity(0))
    cfg = MarlConfig(out=str(out), timesteps=64, torch_threads=cores + 1)
    with pytest.raises(ValueError, match=f"{cores} CPU"):
        train_marl(cfg, SCENARIO, progress=False)
    assert not out.exists()


@pytest.mark.parametrize(
    ("field", "value", "what"),
    [
        ("n_epochs", 10**9, "n_epochs"),
        ("checkpoint_every", 1, "checkpoint"),
        ("n_steps", 10**9, "memory"),
        ("gae_lambda", "0.9", "gae_lambda"),
        ("max_memory_gib", 0, "max_memory_gib"),
    ],
)
def test_other_train_numbers_are_bounded(
    tmp_path: Path, field: str, value: object, what: str
) -> None:
    out = tmp_path / "run"
    with pytest.raises(ValueError, match=what):
        train(_tiny_cfg(out, timesteps=10**10, **{field: value}), SCENARIO, progress=False)
    assert not out.exists()


def test_numpy_numbers_are_accepted(tmp_path: Path) -> None:
    cfg = TrainConfig(
        out=str(tmp_path / "run"),
        timesteps=np.int64(64),
        seed=np.uint32(3),
        n_envs=np.int32(1),
        n_steps=np.int64(64),
        batch_size=np.int64(64),
        n_epochs=np.int8(1),
        checkpoint_every=np.int64(0),
        learning_rate=np.float32(1e-3),
        gae_lambda=np.float64(0.9),
        ent_coef=np.float32(0),
        net_arch=(np.int64(8),),
        torch_threads=np.int64(1),
    )
    assert type(cfg.timesteps) is int and type(cfg.learning_rate) is float
    assert type(cfg.net_arch[0]) is int
    res = train(cfg, SCENARIO, progress=False)
    assert res.num_timesteps == 64
    saved = load_run_config(tmp_path / "run")[0]
    assert saved.seed == 3 and saved.learning_rate == pytest.approx(1e-3)


# ------------------------------------------------------------------ row 26: ONNX export
def _episode_observations(mode: str, agent_id: str, n: int, rng: np.random.Generator) -> list:
    """``n`` observations of random-action episodes: the team's (central) or each UAV's."""
    out: list[np.ndarray] = []
    if mode == "central":
        from rigid_env.envs.gym_env import RSSLocalizationEnv

        env = RSSLocalizationEnv(SCENARIO)
        x, _ = env.reset(seed=1)
        while len(out) < n:
            out.append(x)
            x, _, term, trunc, _ = env.step(rng.integers(0, 41, SCENARIO.num_uavs))
            if term or trunc:
                x, _ = env.reset(seed=len(out))
        return out
    from rigid_env.envs.pettingzoo_env import RSSLocalizationParallelEnv

    penv = RSSLocalizationParallelEnv(SCENARIO, agent_id=agent_id)  # type: ignore[arg-type]
    obs, _ = penv.reset(seed=1)
    while len(out) < n:
        out.extend(obs.values())
        obs, _, terms, truncs, _ = penv.step({a: int(rng.integers(0, 41)) for a in penv.agents})
        if not obs or any(terms.values()) or any(truncs.values()):
            obs, _ = penv.reset(seed=len(out))
    return out[:n]


@pytest.mark.parametrize(
    ("mode", "agent_id"), [("central", "none"), ("shared", "none"), ("shared", "onehot")]
)
def test_onnx_export_matches_the_torch_policy(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], mode: str, agent_id: str
) -> None:
    pytest.importorskip("onnx")
    ort = pytest.importorskip("onnxruntime")
    from stable_baselines3 import PPO

    from rigid_env.core.observation import agent_obs_bounds, obs_bounds

    run = tmp_path / "run"
    cfg = _tiny_cfg(run, mode=mode, agent_id=agent_id, timesteps=256, n_epochs=2)
    train(cfg, SCENARIO, progress=False)
    onnx_path = tmp_path / "policy.onnx"
    assert main(["export", "--onnx", str(onnx_path), str(run)]) == 0, capsys.readouterr().err
    assert str(onnx_path) in capsys.readouterr().out
    # 100 observations: 50 from episodes of the env, 50 uniform within the observation bounds
    rng = np.random.default_rng(0)
    bounds = obs_bounds if mode == "central" else agent_obs_bounds
    lo, hi = bounds(SCENARIO.num_uavs, cfg.observation_config)
    obs = rng.uniform(lo, hi, size=(100, lo.size)).astype(np.float32)
    obs[:50] = _episode_observations(mode, agent_id, 50, rng)
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    assert [i.name for i in sess.get_inputs()] == ["observation"]
    assert [o.name for o in sess.get_outputs()] == ["action"]
    (got,) = sess.run(None, {"observation": obs})
    model = PPO.load(run / "model.zip", device="cpu")
    want, _ = model.predict(obs, deterministic=True)
    assert got.dtype == np.int64
    np.testing.assert_array_equal(got, np.asarray(want).reshape(got.shape))
    assert got.shape == ((100, SCENARIO.num_uavs) if mode == "central" else (100,))
    # the policy's actions differ across observations (not a constant graph)
    assert len(np.unique(got)) > 1
    # an existing file is not overwritten without --force; a model zip is accepted too
    assert main(["export", "--onnx", str(onnx_path), str(run / "model.zip")]) == 2
    assert "--force" in _one_line(capsys.readouterr().err)
    assert main(["export", "--onnx", str(onnx_path), "--force", str(run / "model.zip")]) == 0


def test_export_of_something_that_is_not_a_model(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "policy.onnx"
    assert main(["export", "--onnx", str(out), str(tmp_path / "missing")]) in (2, 3)
    assert "missing" in _one_line(capsys.readouterr().err)
    assert not out.exists()
    marl = tmp_path / "marl"
    marl.mkdir()
    (marl / "model.pt").write_bytes(b"")
    assert main(["export", "--onnx", str(out), str(marl)]) == 2
    assert "MAPPO/IPPO" in _one_line(capsys.readouterr().err)


def test_export_without_onnx_names_the_extra(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    trained: Path,
) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "onnx" else real(name, *a)
    )
    out = tmp_path / "policy.onnx"
    assert main(["export", "--onnx", str(out), str(trained)]) == 2
    assert "rigid-env[export]" in _one_line(capsys.readouterr().err)
    assert not out.exists()
