"""PPO training (rigid_env.agents.ppo), the `rigid-env train` CLI and trained policies in the
harness."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch
from stable_baselines3 import PPO

from rigid_env.agents.callbacks import latest_checkpoint
from rigid_env.agents.curves import read_curves
from rigid_env.agents.observation import observation_from_state
from rigid_env.agents.ppo import TrainConfig, load_run_config, train
from rigid_env.agents.ppo_policy import PPOPolicy
from rigid_env.cli import main
from rigid_env.core.config import EstimatorConfig, RewardConfig, ScenarioConfig
from rigid_env.envs.gym_env import RSSLocalizationEnv
from rigid_env.evaluation import PolicySpec, run_episode

SCENARIO = ScenarioConfig(horizon_epochs=20)
# A small estimator region (not the default) checks that the policy uses the run's region.
ESTIMATOR = EstimatorConfig(region_m=(-400.0, 400.0, -400.0, 400.0))
TINY = {"n_steps": 64, "batch_size": 64, "n_epochs": 2, "net_arch": (8,)}


def _tiny(out: Path, **kw: object) -> TrainConfig:
    opts: dict[str, object] = {
        "timesteps": 256,
        "checkpoint_every": 128,
        "n_envs": 1,
        **TINY,
        **kw,
    }
    return TrainConfig(out=str(out), **opts)  # type: ignore[arg-type]


def _params(model: PPO) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in model.policy.state_dict().items()}


@pytest.mark.slow
@pytest.mark.parametrize(
    ("mode", "kind", "vec"),
    [
        ("central", "rigidity", "dummy"),
        ("shared", "fim", "auto"),
        ("central", "sparse", "batched"),
    ],
    ids=["central-rigidity", "shared-fim", "central-sparse-batched"],
)
def test_smoke_train_save_load_act(tmp_path: Path, mode: str, kind: str, vec: str) -> None:
    cfg = _tiny(tmp_path / "run", mode=mode, timesteps=1024, n_envs=2, vec=vec)
    res = train(cfg, SCENARIO, ESTIMATOR, RewardConfig(kind=kind), progress=False)
    I = SCENARIO.num_uavs
    s = I if mode == "shared" else 1  # SB3 timesteps per env step
    assert res.num_timesteps == 1024 * s and res.model_path is not None
    assert res.env_steps == 1024  # --timesteps counts env steps in both modes
    run = tmp_path / "run"
    assert (run / "model.zip").is_file()
    assert {p.name for p in (run / "checkpoints").iterdir()} == {
        f"model_{t}_steps.zip"
        for t in range(128 * s, 1024 * s + 1, 128 * s)  # every 128 env steps: each is met
    }
    train_cfg, scenario, estimator, reward = load_run_config(run)
    assert train_cfg == dataclasses.replace(cfg, out=str(run))
    assert (scenario, estimator, reward) == (SCENARIO, ESTIMATOR, RewardConfig(kind=kind))
    doc = json.loads((run / "config.json").read_text())
    assert doc["ppo_gamma"] == reward.gamma == res.model.gamma
    assert doc["timesteps_unit"] == "env_steps" and doc["sb3_total_timesteps"] == 1024 * s
    # TensorBoard: the reward terms, success rate and search time were logged
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ea = EventAccumulator(str(next((run / "tb").iterdir())))
    ea.Reload()
    tags = set(ea.Tags()["scalars"])
    assert {"episode/reward_shaping", "episode/reward_success", "episode/reward_time"} <= tags
    assert {"episode/success_rate", "rollout/ep_rew_mean"} <= tags
    if kind == "sparse":
        assert all(e.value == 0.0 for e in ea.Scalars("episode/reward_shaping"))

    # the loaded model acts as the trained one, and PPOPolicy acts as the loaded model
    loaded = PPO.load(run / "model.zip", device="cpu")
    policy = PPOPolicy(run / "model.zip")
    policy.reset(seed=0)
    env = RSSLocalizationEnv(SCENARIO, estimator=ESTIMATOR)
    env.reset(seed=5)
    for _ in range(SCENARIO.horizon_epochs):
        central, per_agent = observation_from_state(env.state, ESTIMATOR)
        x = central if mode == "central" else per_agent
        a_trained, _ = res.model.predict(x, deterministic=True)
        a_loaded, _ = loaded.predict(x, deterministic=True)
        np.testing.assert_array_equal(a_trained, a_loaded)
        action = policy.act(env.state)
        np.testing.assert_array_equal(action, np.asarray(a_loaded).reshape(I))
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            break
    assert len(policy.pop_records()) > 0


def test_same_seed_same_model(tmp_path: Path) -> None:
    runs = [
        train(_tiny(tmp_path / name, seed=seed), SCENARIO, progress=False)
        for name, seed in (("a", 3), ("b", 3), ("c", 4))
    ]
    pa, pb, pc = (_params(r.model) for r in runs)
    assert pa.keys() == pb.keys()
    for k in pa:
        torch.testing.assert_close(pa[k], pb[k], rtol=0, atol=0)
    assert any(not torch.equal(pa[k], pc[k]) for k in pa)


def test_resume_continues_the_timestep_count(tmp_path: Path) -> None:
    run = tmp_path / "run"
    first = train(
        _tiny(run, mode="shared", timesteps=128, checkpoint_every=64), SCENARIO, progress=False
    )
    assert first.num_timesteps == 256  # 128 env steps x 2 UAV slots
    assert latest_checkpoint(run / "checkpoints") == (
        run / "checkpoints" / "model_256_steps.zip",
        256,
    )
    with pytest.raises(FileExistsError, match="resume"):
        train(_tiny(run, mode="shared"), SCENARIO, progress=False)
    with pytest.raises(ValueError, match="below the 128 timesteps"):  # env steps, as given
        train(_tiny(run, timesteps=100), resume=True, progress=False)
    again = train(_tiny(run, timesteps=256), resume=True, progress=False)
    assert again.num_timesteps == 512  # continued from 256, not restarted at 0
    assert again.env_steps == 128  # only the new ones
    assert latest_checkpoint(run / "checkpoints") == (
        run / "checkpoints" / "model_512_steps.zip",
        512,
    )
    assert PPO.load(run / "model.zip", device="cpu").num_timesteps == 512
    assert load_run_config(run)[0].mode == "shared"  # the saved config, not the passed one
    # TensorBoard: one run folder whose steps go on past the first run's
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    (tb,) = (run / "tb").iterdir()
    ea = EventAccumulator(str(tb))
    ea.Reload()
    steps = [e.step for e in ea.Scalars("time/fps")]
    assert max(steps) == 512 and min(steps) <= 256
    # curves.csv: one row per rollout of both runs, timesteps and wall time increasing
    curves = read_curves(run / "curves.csv")
    assert curves["timesteps"][-1] == 512 and curves["timesteps"][0] <= 256
    assert np.all(np.diff(curves["timesteps"]) > 0) and np.all(np.diff(curves["wall_s"]) > 0)
    assert np.all((curves["success_rate"] >= 0) & (curves["success_rate"] <= 1))
    assert np.all(curves["env_steps_per_s"] > 0)


def test_resume_drops_curve_rows_past_the_checkpoint(tmp_path: Path) -> None:
    run = tmp_path / "run"
    train(_tiny(run, checkpoint_every=0), SCENARIO, progress=False)
    # rows written after the last checkpoint (a run killed between two checkpoints)
    with (run / "curves.csv").open("a") as f:
        f.write("9999,1,1,0,0,,1,1\n")
    train(_tiny(run, timesteps=384), resume=True, progress=False)
    ts = read_curves(run / "curves.csv")["timesteps"]
    assert 9999 not in ts and ts[-1] == 384 and np.all(np.diff(ts) > 0)


def test_cli_train_and_resume(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    base = ["train", "--out", str(out), "--no-progress"]
    opts = ["--n-steps", "64", "--batch-size", "64", "--n-epochs", "1", "--net-arch", "[8]"]
    opts += ["--num-envs", "1"]  # Gymnasium's name of --n-envs
    rc = main(
        [
            *base,
            "--mode",
            "central",
            "--reward",
            "sparse",
            "--timesteps",
            "128",
            *opts,
            "--horizon-epochs",
            "15",
            "--reward-w-time",
            "0.02",
            "--checkpoint-every",
            "64",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    assert "env steps/s" in capsys.readouterr().out
    doc = json.loads((out / "config.json").read_text())
    assert doc["reward"]["kind"] == "sparse" and doc["reward"]["w_time"] == 0.02
    assert doc["scenario"]["horizon_epochs"] == 15 and doc["train"]["net_arch"] == [8]
    assert doc["command"][:2] == ["rigid-env", "train"]
    # the same folder again without --resume: a clear error
    assert main([*base, "--timesteps", "128"]) == 2
    assert "--resume" in capsys.readouterr().err
    # --resume takes no config options
    assert main([*base, "--resume", "--reward", "fim"]) == 2
    assert "--reward-kind" in capsys.readouterr().err
    assert main([*base, "--resume", "--timesteps", "256"]) == 0
    assert PPO.load(out / "model.zip", device="cpu").num_timesteps == 256
    assert main(["train", "--out", str(tmp_path / "none"), "--resume"]) == 2


def test_ppo_policy_in_the_harness(tmp_path: Path) -> None:
    run = tmp_path / "run"
    train(_tiny(run, mode="shared", timesteps=128), SCENARIO, ESTIMATOR, progress=False)
    spec = PolicySpec.parse(f"PPO=rigid_env.agents.ppo_policy.PPOPolicy:path={run / 'model.zip'}")
    recs = [run_episode(spec, SCENARIO, ESTIMATOR, episode=0, seed=9) for _ in range(2)]
    assert len(recs[0]["rows"]) == SCENARIO.horizon_epochs + 1
    strip = [[r[:11] + r[12:] for r in rec["rows"]] for rec in recs]  # drop the wall times
    assert strip[0] == strip[1]  # deterministic
    # the short spelling of the issue: ppo:<path to model.zip>
    short = PolicySpec.parse(f"ppo:{run / 'model.zip'}")
    assert short.name == "ppo" and dict(short.options) == {"path": str(run / "model.zip")}
    rec = run_episode(short, SCENARIO, ESTIMATOR, episode=0, seed=9)
    assert [r[1:11] + r[12:] for r in rec["rows"]] == [r[1:11] + r[12:] for r in recs[0]["rows"]]
    # a stochastic policy is reproducible through its own seeded Generator
    stoch = PolicySpec.parse(
        f"rigid_env.agents.ppo_policy.PPOPolicy:path={run / 'model.zip'},deterministic=false"
    )
    a, b = (run_episode(stoch, SCENARIO, ESTIMATOR, episode=0, seed=9) for _ in range(2))
    assert [r[:11] for r in a["rows"]] == [r[:11] for r in b["rows"]]
    # another team size does not fit the model: a clear error
    with pytest.raises(ValueError, match="num_uavs=2"):
        run_episode(spec, dataclasses.replace(SCENARIO, num_uavs=3), ESTIMATOR, episode=0, seed=0)
    with pytest.raises(FileNotFoundError):
        PPOPolicy(tmp_path / "missing.zip")


# ------------------------------------------------------------------ reliability (issue 12)
def test_truncated_newest_checkpoint_falls_back_to_the_last_good_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    train(_tiny(run, checkpoint_every=64), SCENARIO, progress=False)
    newest = run / "checkpoints" / "model_256_steps.zip"
    newest.write_bytes(newest.read_bytes()[:1000])  # what a full disk left before the fix
    (run / "model.zip").unlink()
    res = train(_tiny(run, timesteps=320), resume=True, progress=False)
    assert res.num_timesteps == 320
    assert "model_256_steps.zip is incomplete" in capsys.readouterr().err
    assert (run / "checkpoints" / "model_256_steps.zip.corrupt").is_file()
    assert latest_checkpoint(run / "checkpoints") == (
        run / "checkpoints" / "model_320_steps.zip",
        320,
    )


def test_checkpoint_save_is_atomic_on_a_full_disk(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import rigid_env.agents.ppo as ppo_mod

    run = tmp_path / "run"
    real = ppo_mod.atomic_write
    calls = {"n": 0}

    def flaky(path: Path, data: bytes) -> None:
        if Path(path).name.startswith("model_"):
            calls["n"] += 1
            if calls["n"] == 2:  # the second checkpoint hits a full disk half-way
                Path(path).with_name(".tmp-partial.zip").write_bytes(data[: len(data) // 2])
                Path(path).with_name(".tmp-partial.zip").unlink()
                raise OSError(28, "No space left on device", str(path))
        real(path, data)

    monkeypatch.setattr(ppo_mod, "atomic_write", flaky)
    with pytest.raises(OSError, match="No space"):
        train(_tiny(run, checkpoint_every=64), SCENARIO, progress=False)
    monkeypatch.setattr(ppo_mod, "atomic_write", real)
    assert [p.name for p in (run / "checkpoints").iterdir()] == ["model_64_steps.zip"]
    res = train(_tiny(run, timesteps=192), resume=True, progress=False)
    assert res.num_timesteps == 192


def test_run_killed_before_its_first_checkpoint_can_resume_or_be_forced(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    train(_tiny(run, timesteps=128), SCENARIO, progress=False)
    # what a kill before the first checkpoint leaves: config.json, curves, tb, no checkpoint
    import shutil

    shutil.rmtree(run / "checkpoints")
    (run / "model.zip").unlink()
    base = ["train", "--out", str(run), "--no-progress"]
    assert main([*base, "--resume"]) == 0
    out = capsys.readouterr()
    assert "from scratch" in out.err
    assert PPO.load(run / "model.zip", device="cpu").num_timesteps == 128
    # --force replaces the run, and keeps what is not ours
    (run / "notes.txt").write_text("mine")
    (run / "checkpoints" / "keep.txt").write_text("mine")
    opts = ["--timesteps", "64", "--n-steps", "64", "--batch-size", "64", "--n-epochs", "1"]
    assert main([*base, "--force", *opts, "--net-arch", "[8]", "--n-envs", "1"]) == 0
    assert PPO.load(run / "model.zip", device="cpu").num_timesteps == 64
    assert (run / "notes.txt").read_text() == "mine"
    assert (run / "checkpoints" / "keep.txt").read_text() == "mine"
    assert load_run_config(run)[0].timesteps == 64
    assert main([*base, "--resume", "--force"]) == 2


def test_resume_below_the_timesteps_done_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    train(_tiny(run), SCENARIO, progress=False)
    (run / "model.zip").unlink()
    before = (run / "config.json").read_text()
    assert main(["train", "--out", str(run), "--resume", "--timesteps", "100"]) == 2
    err = capsys.readouterr().err
    assert "--timesteps 100 is below the 256 timesteps" in err
    assert (run / "config.json").read_text() == before  # the target is not overwritten
    assert not (run / "model.zip").exists()
    # the same total: nothing to train, the final model is written, no "nan"
    assert main(["train", "--out", str(run), "--resume", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "nan" not in out and (run / "model.zip").is_file()


def test_model_for_another_team_size_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    train(_tiny(run, timesteps=64), SCENARIO, ESTIMATOR, progress=False)
    out = tmp_path / "eval"
    args = ["evaluate", "--policy", f"ppo:{run / 'model.zip'}", "--num-uavs", "3"]
    args += ["--episodes", "2", "--timing-episodes", "0", "--no-progress", "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "trained with num_uavs=2" in err and "num_uavs=3" in err and "--resume" not in err
    assert not (out / "episodes").exists()


def test_models_load_without_unpickling(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import cloudpickle

    import rigid_env.agents.ppo_policy as pp

    run = tmp_path / "run"
    train(_tiny(run, timesteps=64), SCENARIO, ESTIMATOR, progress=False)

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("the model file was unpickled")

    monkeypatch.setattr(cloudpickle, "loads", refuse)
    pp._load_model.cache_clear()
    policy = PPOPolicy(run / "model.zip")
    env = RSSLocalizationEnv(SCENARIO, estimator=ESTIMATOR)
    env.reset(seed=0)
    policy.reset(seed=0)
    assert policy.act(env.state).shape == (2,)
    # resuming loads its checkpoint the same way
    assert train(_tiny(run, timesteps=128), resume=True, progress=False).num_timesteps == 128


def test_resume_of_a_shared_run_counted_in_sb3_timesteps(tmp_path: Path) -> None:
    """A shared run written before --timesteps counted env steps (no timesteps_unit in its
    config.json) resumes as it was: its timesteps are SB3's, on the PettingZoo copies."""
    run = tmp_path / "run"
    train(_tiny(run, mode="shared", timesteps=64, checkpoint_every=0), SCENARIO, progress=False)
    doc = json.loads((run / "config.json").read_text())
    del doc["timesteps_unit"], doc["sb3_total_timesteps"]
    doc["train"]["timesteps"] = 128  # what the old run asked SB3 for
    (run / "config.json").write_text(json.dumps(doc))
    again = train(_tiny(run, timesteps=256), resume=True, progress=False)
    assert again.num_timesteps == 256 and again.env_steps == 64
    doc = json.loads((run / "config.json").read_text())
    assert doc["timesteps_unit"] == "sb3_timesteps" and doc["train"]["vec"] == "pettingzoo"


@pytest.mark.slow
def test_shared_agent_id_run_acts_in_the_harness(tmp_path: Path) -> None:
    """A shared model with the one-hot identity: saved, loaded without unpickling, and the
    harness's policy rebuilds its (I, D + I) observation from the state."""
    run = tmp_path / "run"
    cfg = _tiny(run, mode="shared", timesteps=128, agent_id="onehot", vec="pettingzoo")
    res = train(cfg, SCENARIO, ESTIMATOR, progress=False)
    assert res.model.observation_space.shape == (6 * 2 + 7 + 2,)
    policy = PPOPolicy(run / "model.zip")
    policy.reset(seed=0)
    env = RSSLocalizationEnv(SCENARIO, estimator=ESTIMATOR)
    env.reset(seed=1)
    x = policy.observation(env.state)
    assert x.shape == (2, 6 * 2 + 7 + 2)
    np.testing.assert_array_equal(x[:, -2:], np.eye(2))
    a, _ = res.model.predict(x, deterministic=True)
    np.testing.assert_array_equal(policy.act(env.state), np.asarray(a).reshape(2))


def test_train_option_checks_for_the_shared_paths() -> None:
    with pytest.raises(ValueError, match="agent_id needs mode='shared'"):
        TrainConfig(agent_id="onehot")
    with pytest.raises(ValueError, match="'pettingzoo' needs mode='shared'"):
        TrainConfig(vec="pettingzoo")
    with pytest.raises(ValueError, match="agent_id must be one of"):
        TrainConfig(mode="shared", agent_id="id")  # type: ignore[arg-type]


def test_shared_batched_and_pettingzoo_paths_train_the_same_model(tmp_path: Path) -> None:
    """The batched VecEnv and the PettingZoo copies give the same slots, so PPO with one seed
    learns the same weights on either (bit for bit), episode statistics included."""
    runs = {  # timesteps: one rollout, 64 steps x 3 copies (a larger rollout is refused)
        vec: train(
            _tiny(
                tmp_path / vec, mode="shared", n_envs=3, timesteps=192, agent_id="onehot", vec=vec
            ),
            SCENARIO,
            progress=False,
        )
        for vec in ("batched", "pettingzoo")
    }
    pa, pb = (_params(r.model) for r in runs.values())
    for k in pa:
        torch.testing.assert_close(pa[k], pb[k], rtol=0, atol=0)
    ca, cb = (read_curves(tmp_path / vec / "curves.csv") for vec in runs)
    np.testing.assert_array_equal(ca["return"], cb["return"])
    assert runs["batched"].num_timesteps == runs["pettingzoo"].num_timesteps == 3 * 64 * 2
