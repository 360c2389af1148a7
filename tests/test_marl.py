"""MAPPO/IPPO training (rigid_env.agents.marl) and its run folder: config, curves, checkpoints,
resume, force, pickle-free loading, and the trained actor in the evaluation harness (marl:<run>)."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torchrl", reason="TorchRL is not installed (extra: marl)")
torch = pytest.importorskip("torch")

from rigid_env.agents.marl import MarlConfig, load_marl_actor, load_marl_run_config, train_marl  # noqa: E402
from rigid_env.agents.marl_policy import MarlPolicy  # noqa: E402
from rigid_env.cli import main  # noqa: E402
from rigid_env.core.config import ScenarioConfig  # noqa: E402
from rigid_env.envs.scenarios import SCENARIOS  # noqa: E402
from rigid_env.evaluation.policies import PolicySpec  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::UserWarning")

TEAM = SCENARIOS["rigid_env/RSSSearchTeam-v0"].config()


def _cfg(out: Path, algo: str = "mappo", **kw: object) -> MarlConfig:
    base = {
        "algo": algo,
        "timesteps": 64,
        "n_envs": 8,
        "n_steps": 4,
        "batch_size": 16,
        "n_epochs": 1,
        "checkpoint_every": 32,
        "out": str(out),
        "net_arch": (16,),
        "critic_arch": (16,),
    }
    return MarlConfig(**{**base, **kw})  # type: ignore[arg-type]


@pytest.mark.parametrize("algo", ["mappo", "ippo"])
def test_train_writes_a_run_folder(algo: str, tmp_path: Path) -> None:
    out = tmp_path / algo
    res = train_marl(_cfg(out, algo), TEAM, progress=False)
    assert res.env_steps_total == 64 and res.env_steps == 64
    doc = json.loads((out / "config.json").read_text())
    assert doc["tool"] == "rigid-env train" and doc["train"]["algo"] == algo
    assert doc["timesteps_unit"] == "env steps"
    rows = (out / "curves.csv").read_text().splitlines()
    assert rows[0].startswith("timesteps,") and [r.split(",")[0] for r in rows[1:]] == ["32", "64"]
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == [
        "marl_32_steps.pt",
        "marl_64_steps.pt",
    ]
    net, cfg = load_marl_actor(out)
    assert cfg.algo == algo
    obs = torch.zeros(2, 4, 6 * 4 + 7 + 4)  # onehot ids by default
    assert net(obs).shape == (2, 4, TEAM.num_headings)


def test_resume_continues_from_the_checkpoint(tmp_path: Path) -> None:
    out = tmp_path / "run"
    train_marl(_cfg(out, timesteps=32), TEAM, progress=False)
    saved = torch.load(out / "checkpoints" / "marl_32_steps.pt", weights_only=True)
    # resuming to the steps already done trains nothing and keeps the checkpoint's weights
    res = train_marl(_cfg(out, timesteps=32), resume=True, progress=False)
    assert res.env_steps == 0
    final = torch.load(out / "model.pt", weights_only=True)["actor"]
    for k, v in saved["actor"].items():
        torch.testing.assert_close(final[k], v)
    res = train_marl(_cfg(out, timesteps=64), resume=True, progress=False)
    assert res.env_steps_total == 64 and res.env_steps == 32
    rows = (out / "curves.csv").read_text().splitlines()[1:]
    assert [r.split(",")[0] for r in rows] == ["32", "64"]
    assert len(json.loads((out / "config.json").read_text())["resumed"]) == 2
    with pytest.raises(ValueError, match="below the 64 env steps"):
        train_marl(_cfg(out, timesteps=40), resume=True, progress=False)


def test_an_existing_run_is_kept_unless_forced(tmp_path: Path) -> None:
    out = tmp_path / "run"
    train_marl(_cfg(out, timesteps=32), TEAM, progress=False)
    with pytest.raises(FileExistsError, match="--resume"):
        train_marl(_cfg(out, timesteps=32), TEAM, progress=False)
    train_marl(_cfg(out, timesteps=32, seed=1), TEAM, force=True, progress=False)
    assert load_marl_run_config(out)[0].seed == 1
    # --force replaces only a MARL run: a folder another tool wrote is refused, so is an SB3 run
    other = tmp_path / "other"
    other.mkdir()
    (other / "config.json").write_text(json.dumps({"policies": []}))
    with pytest.raises(FileExistsError, match="did not write"):
        train_marl(_cfg(other), TEAM, force=True, progress=False)
    assert json.loads((other / "config.json").read_text()) == {"policies": []}
    sb3 = {"tool": "rigid-env train", "train": {"mode": "central"}}
    (other / "config.json").write_text(json.dumps(sb3))
    with pytest.raises(FileExistsError, match="other than a MAPPO/IPPO run"):
        train_marl(_cfg(other), TEAM, force=True, progress=False)
    assert json.loads((other / "config.json").read_text()) == sb3


class _Boom:
    def __reduce__(self) -> tuple:
        return (print, ("pwned",))


def test_weights_are_loaded_without_unpickling_code(tmp_path: Path) -> None:
    out = tmp_path / "run"
    train_marl(_cfg(out, timesteps=32), TEAM, progress=False)
    (out / "model.pt").write_bytes(pickle.dumps({"actor": _Boom()}))
    with pytest.raises(ValueError, match="not a readable rigid-env MARL file"):
        load_marl_actor(out)
    # tensors of other shapes than config.json's architecture are refused
    good = torch.load(out / "checkpoints" / "marl_32_steps.pt", weights_only=True)["actor"]
    torch.save({"actor": {**good, "0.weight": torch.zeros(300, 7)}}, out / "model.pt")
    with pytest.raises(ValueError, match=r"has shape \(300, 7\), the run's config.json gives"):
        load_marl_actor(out)
    torch.save({"actor": {"0.weight": torch.zeros(3, 3)}}, out / "model.pt")
    with pytest.raises(ValueError, match=r"do not match the run's config\.json"):
        load_marl_actor(out)


def test_marl_policy_in_the_harness(tmp_path: Path) -> None:
    out = tmp_path / "run"
    train_marl(_cfg(out, timesteps=32), TEAM, progress=False)
    policy = PolicySpec.parse(f"marl:{out}").make()
    assert isinstance(policy, MarlPolicy)
    from rigid_env.envs.gym_env import RSSLocalizationEnv

    env = RSSLocalizationEnv(TEAM, horizon_epochs=5)
    env.reset(seed=0)
    policy.reset(seed=0)
    policy.check_scenario(env.config)
    for _ in range(5):
        a = policy.act(env.state)
        assert a.shape == (4,) and a.dtype == np.int64
        env.step(a)
    with pytest.raises(ValueError, match="num_uavs=4"):
        policy.check_scenario(ScenarioConfig())


def test_cli_train_mappo_and_bad_options(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "cli"
    args = ["train", "--algo", "ippo", "--num-uavs", "4", "--timesteps", "16", "--n-envs", "4",
            "--n-steps", "4", "--batch-size", "8", "--n-epochs", "1", "--net-arch", "[8]",
            "--critic-arch", "[8]", "--checkpoint-every", "0", "--no-progress",
            "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    assert (out / "model.pt").is_file()
    assert load_marl_run_config(out)[1].num_uavs == 4
    capsys.readouterr()
    assert main(["train", "--algo", "mappo", "--mode", "shared", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "--mode" in err and "--algo ppo" in err
    assert not (tmp_path / "x").exists()


def test_cli_resume_takes_the_runs_own_algo(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """``train --resume --out <MAPPO/IPPO run>`` without --algo continues that run (argparse's
    default "ppo" once made every --resume fail with "got --algo"); a wrong --algo is refused."""
    out = tmp_path / "run"
    args = ["train", "--algo", "ippo", "--num-uavs", "2", "--timesteps", "16", "--n-envs", "4",
            "--n-steps", "4", "--batch-size", "8", "--n-epochs", "1", "--net-arch", "[8]",
            "--critic-arch", "[8]", "--checkpoint-every", "0", "--no-progress",
            "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    capsys.readouterr()
    resume = ["train", "--resume", "--out", str(out), "--no-progress"]
    assert main([*resume, "--timesteps", "32"]) == 0, capsys.readouterr().err
    assert json.loads((out / "config.json").read_text())["train"]["timesteps"] == 32
    assert main([*resume, "--algo", "mappo", "--timesteps", "48"]) == 2
    assert "--algo ippo" in capsys.readouterr().err


def test_value_norm_tracks_the_moments_of_every_target() -> None:
    """The critic's value normalisation: its mean/std are the exact moments of all targets
    seen (batches merged, against numpy), its output is net * std + mean, the loss's copy of
    the buffers is the module's, and its buffers go into the critic's state dict."""
    import torch

    from rigid_env.agents.marl import _ValueNorm

    net = torch.nn.Linear(3, 1)
    vn = _ValueNorm.build(net)
    x = torch.randn(5, 3)
    assert torch.equal(vn(x), net(x))  # before any target: the identity
    rng = np.random.default_rng(0)
    seen = []
    for n in (7, 1, 300, 2):
        t = rng.normal(40.0, 12.0, size=(n, 2, 1))
        seen.append(t.ravel())
        vn.update(torch.as_tensor(t, dtype=torch.float32))
    allt = np.concatenate(seen).astype(np.float32).astype(np.float64)
    assert vn.count.item() == allt.size
    assert vn.mean.item() == pytest.approx(allt.mean(), rel=1e-12)
    assert vn.std().item() == pytest.approx(allt.std(), rel=1e-10)
    expect = net(x) * float(allt.std()) + float(allt.mean())
    assert torch.allclose(vn(x), expect, rtol=1e-5)
    assert {"count", "mean", "m2"} <= set(vn.state_dict())


def test_value_norm_off_gives_the_plain_critic(tmp_path: Path) -> None:
    import torch

    res = train_marl(_cfg(tmp_path / "plain", timesteps=32, value_norm=False), progress=False)
    assert json.loads((res.out / "config.json").read_text())["train"]["value_norm"] is False
    ckpts = list((res.out / "checkpoints").iterdir())
    assert ckpts
    for ckpt in ckpts:
        assert not any("mean" in k for k in torch.load(ckpt, weights_only=True)["critic"])
    normed = train_marl(_cfg(tmp_path / "normed", timesteps=32), progress=False)
    for ckpt in (normed.out / "checkpoints").iterdir():
        critic = torch.load(ckpt, weights_only=True)["critic"]
        assert critic["count"].item() > 0  # updated from the rollout's targets
