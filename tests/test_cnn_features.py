"""The likelihood image through a CNN (``TrainConfig.features="cnn"``): the cut of the image out
of the flat observation, the extractor's shapes against SB3's own network, validation, and a
tiny run that trains, resumes, loads checked, evaluates and refuses a tampered file."""

from __future__ import annotations

import dataclasses
import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")  # the extractor is a torch module (the rl extra)

from rigid_env.agents.extractors import (
    CNN_FEATURES,
    cnn_features_dim,
    cnn_shapes,
    image_slice,
    split_likelihood_obs,
)
from rigid_env.core.config import ObservationConfig, ScenarioConfig
from rigid_env.core.observation import agent_obs_size, obs_size


def test_image_slice_is_where_the_observation_puts_the_image() -> None:
    lik = ObservationConfig(observation="likelihood", likelihood_cells=4)
    for uavs in (1, 2, 4):
        s = image_slice(uavs, 4)
        assert s.start == obs_size(uavs) and s.stop == obs_size(uavs, lik)
    # the per-agent view puts the identity after the image: the slice is the same
    onehot = ObservationConfig(observation="likelihood", likelihood_cells=4, agent_id="onehot")
    assert agent_obs_size(4, onehot) == image_slice(4, 4).stop + 4


def test_split_cuts_the_image_and_keeps_the_rest_in_order() -> None:
    uavs, g = 2, 3
    d = obs_size(uavs) + g * g + uavs  # with a one-hot identity after the image
    obs = np.arange(2 * d, dtype=np.float32).reshape(2, d)
    parts = split_likelihood_obs(obs, uavs, g)
    start = obs_size(uavs)
    assert parts["image"].shape == (2, 1, g, g) and parts["vector"].shape == (2, d - g * g)
    np.testing.assert_array_equal(parts["image"][1, 0, 0], obs[1, start : start + g])
    np.testing.assert_array_equal(parts["image"][0, 0, 2, 1], obs[0, start + 2 * g + 1])
    np.testing.assert_array_equal(parts["vector"][0, :start], obs[0, :start])
    np.testing.assert_array_equal(parts["vector"][0, start:], obs[0, -uavs:])


def test_bad_sizes_are_refused_naming_the_value() -> None:
    with pytest.raises(ValueError, match=r"obs_dim=20 is shorter .* \(28\) of num_uavs=2"):
        cnn_shapes(20, 2, 3)
    with pytest.raises(ValueError, match="cells must be an integer >= 1, got 0"):
        cnn_features_dim(120, 2, 0)
    with pytest.raises(ValueError, match=r"got shape \(\)"):
        split_likelihood_obs(np.float32(1.0), 2, 3)


def test_train_config_needs_the_likelihood_observation() -> None:
    ppo = pytest.importorskip("rigid_env.agents.ppo")
    assert ppo.TrainConfig().features == "flat"
    with pytest.raises(ValueError, match=r"features 'cnn' .* needs observation='likelihood'"):
        ppo.TrainConfig(features="cnn")
    with pytest.raises(ValueError, match=r"features must be one of \('flat', 'cnn'\), got 'conv'"):
        ppo.TrainConfig(features="conv", observation="likelihood")
    ppo.TrainConfig(features="cnn", observation="likelihood")


@pytest.mark.parametrize(
    ("mode", "uavs", "cells", "agent_id"),
    [("central", 2, 10, "none"), ("shared", 4, 5, "onehot"), ("shared", 3, 1, "none")],
)
def test_expected_shapes_are_sb3_networks_own(
    mode: str, uavs: int, cells: int, agent_id: str
) -> None:
    pytest.importorskip("stable_baselines3")
    import torch
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy

    from rigid_env.agents.ppo import TrainConfig, _safe_objects
    from rigid_env.agents.train_bounds import expected_state_shapes, param_count

    cfg = TrainConfig(
        mode=mode, observation="likelihood", likelihood_cells=cells, features="cnn",
        agent_id=agent_id, net_arch=(16, 8),
    )  # fmt: skip
    scenario = ScenarioConfig(num_uavs=uavs)
    objects = _safe_objects(cfg, scenario)
    policy = ActorCriticPolicy(
        objects["observation_space"], objects["action_space"], lambda _: 1e-3,
        **objects["policy_kwargs"],
    )  # fmt: skip
    got = {k: tuple(v.shape) for k, v in policy.state_dict().items()}
    assert got == expected_state_shapes(cfg, scenario)
    assert param_count(cfg, scenario) == sum(p.numel() for p in policy.parameters())
    # the features: the observation without its image, then the CNN's; the rest passes through
    space = objects["observation_space"]
    assert isinstance(space, spaces.Box)
    d = space.shape[0]
    assert policy.features_dim == d - cells * cells + CNN_FEATURES
    rng = np.random.default_rng(0)
    obs = rng.uniform(0, 1, (3, d)).astype(np.float32)
    with torch.no_grad():
        feats = policy.extract_features(torch.as_tensor(obs), policy.features_extractor).numpy()
    rest = split_likelihood_obs(obs, uavs, cells)["vector"]
    np.testing.assert_array_equal(feats[:, : d - cells * cells], rest)
    # the image changes the CNN's features only
    other = obs.copy()
    other[:, image_slice(uavs, cells)] = rng.uniform(0, 1, (3, cells * cells))
    with torch.no_grad():
        feats2 = policy.extract_features(torch.as_tensor(other), policy.features_extractor).numpy()
    np.testing.assert_array_equal(feats2[:, : d - cells * cells], rest)
    assert not np.allclose(feats2[:, d - cells * cells :], feats[:, d - cells * cells :])


def test_tiny_cnn_run_trains_resumes_evaluates_and_refuses_another_architecture(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("stable_baselines3")
    from rigid_env.agents.ppo import load_ppo, load_run_config
    from rigid_env.agents.ppo_policy import PPOPolicy
    from rigid_env.cli import main

    run = tmp_path / "run"
    base = ["train", "--out", str(run), "--no-progress"]
    opts = ["--n-steps", "64", "--batch-size", "64", "--n-epochs", "1", "--net-arch", "[8]"]
    opts += ["--n-envs", "2", "--horizon-epochs", "15", "--target-sampling", "uniform"]
    opts += ["--checkpoint-every", "128", "--reward", "sparse", "--observation", "likelihood"]
    assert main([*base, *opts, "--timesteps", "256", "--features", "cnn"]) == 0
    doc = json.loads((run / "config.json").read_text())
    assert doc["train"]["features"] == "cnn"
    policy = PPOPolicy(run / "model.zip")
    assert type(policy.model.policy.features_extractor).__name__ == "LikelihoodCNN"
    # --resume continues the CNN run from its checkpoint (the optimizer's state checked too)
    assert main([*base, "--resume", "--timesteps", "384"]) == 0, capsys.readouterr().err
    cfg, scenario, _, _ = load_run_config(run)
    assert cfg.features == "cnn" and PPOPolicy(run / "model.zip").model.num_timesteps == 384
    # through the harness
    out = tmp_path / "eval"
    ev = ["evaluate", "--policy", f"ppo:{run / 'model.zip'}", "--episodes", "2"]
    ev += ["--horizon-epochs", "10", "--timing-episodes", "0", "--no-progress"]
    ev += ["--target-sampling", "uniform", "--bootstrap-samples", "50", "--workers", "1"]
    assert main([*ev, "--out", str(out)]) == 0, capsys.readouterr().err
    assert len((out / "episodes.csv").read_text().splitlines()) == 3
    # the same file read as a flat model (its config.json edited) is refused, naming the key
    flat = dataclasses.replace(cfg, features="flat")
    with pytest.raises(ValueError, match=r"does not fit the architecture of config\.json"):
        load_ppo(run / "model.zip", flat, scenario)
    # a CNN layer of another shape in the archive is refused before loading
    tampered = tmp_path / "tampered.zip"
    with zipfile.ZipFile(run / "model.zip") as z, zipfile.ZipFile(tampered, "w") as w:
        for info in z.infolist():
            blob = z.read(info.filename)
            if info.filename == "policy.pth":
                import torch

                state = torch.load(io.BytesIO(blob), weights_only=True)
                state["features_extractor.cnn.0.weight"] = torch.zeros(3, 1, 3, 3)
                buf = io.BytesIO()
                torch.save(state, buf)
                blob = buf.getvalue()
            w.writestr(info, blob)
    with pytest.raises(
        ValueError, match=r"features_extractor.cnn.0.weight has shape \(3, 1, 3, 3\)"
    ):
        load_ppo(tampered, cfg, scenario)
