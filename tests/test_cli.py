from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rigid_env.bench.env import run_env_bench
from rigid_env.cli import main
from rigid_env.core.config import ScenarioConfig


def test_demo_writes_png_and_gif(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(
        [
            "demo",
            "--out",
            str(tmp_path),
            "--policy",
            "straight",
            "--horizon-epochs",
            "12",
            "--frame-every",
            "4",
            "--num-uavs",
            "3",
        ]
    )
    assert rc == 0
    out = capsys.readouterr().out
    assert "final error" in out and "epochs            12" in out
    from PIL import Image

    png = Image.open(tmp_path / "episode.png")
    assert png.size[0] > 100
    gif = Image.open(tmp_path / "episode.gif")
    assert gif.n_frames == 4  # epochs 0, 4, 8 and the final frame (12)


def test_demo_bad_config_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(["demo", "--out", str(tmp_path), "--speed-mps", "-1"])
    assert rc == 2
    assert "speed_mps" in capsys.readouterr().err


def test_demo_unknown_policy(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--out", str(tmp_path), "--policy", "nope"]) == 2
    assert "nope" in capsys.readouterr().err


def test_bench_env_writes_its_figures(tmp_path: Path) -> None:
    res = run_env_bench(
        tmp_path, steps=300, accuracy_episodes=1, accuracy_scenario=ScenarioConfig(horizon_epochs=8)
    )
    data = json.loads((tmp_path / "env.json").read_text())
    assert data == json.loads(json.dumps(res))
    for key in ("gym_raw_steps_per_s", "parallel_env_steps_per_s", "cartpole_v1_steps_per_s"):
        assert data[key] > 0
    acc = data["estimator_accuracy"]
    assert acc["epochs"] == 8 and np.isfinite(acc["estimate_difference_m"]["max"])


def test_bench_writes_to_out_not_to_the_committed_results(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from rigid_env.cli import build_parser

    for what in ("env", "planners", "vector", "train"):
        out = Path(build_parser().parse_args(["bench", what]).out)
        assert "results" not in out.parts, what
    monkeypatch.chdir(tmp_path)  # as if run from the repository root
    (tmp_path / "results" / "bench").mkdir(parents=True)
    committed = tmp_path / "results" / "bench" / "env.json"
    committed.write_text("{}")
    assert main(["bench", "env", "--steps", "5", "--accuracy-episodes", "0"]) == 0
    assert committed.read_text() == "{}"
    assert json.loads((tmp_path / "out" / "bench" / "env.json").read_text())["goal_met"] in (
        True,
        False,
    )
