"""Issue 22 row 23: small gaps that gave unclear errors or silent results.

A vector env stepped (or reset) after ``close()``; a PettingZoo parallel action of the wrong
shape for one agent; ``rigid-env curves`` on a binary or garbage file; runs of different
scenarios averaged under one label.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import rigid_env
from rigid_env.agents.curves import CURVE_COLUMNS, append_curve_row, read_curves, summarize_curves
from rigid_env.cli import main


def test_vector_env_refuses_step_and_reset_after_close() -> None:
    venv = gym.make_vec(
        rigid_env.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", horizon_epochs=4
    )
    venv.reset(seed=0)
    venv.step(np.full((2, 2), 20))
    venv.close()
    with pytest.raises(RuntimeError, match=r"step\(\) called after close\(\)"):
        venv.step(np.full((2, 2), 20))
    with pytest.raises(RuntimeError, match=r"reset\(\) called after close\(\)"):
        venv.reset(seed=0)
    venv.close()  # a second close stays a no-op, as Gymnasium's


@pytest.mark.parametrize(
    "bad", [np.array([20, 3]), [20, 3], np.zeros((1, 2), dtype=np.int64)], ids=str
)
def test_parallel_action_of_the_wrong_shape_names_the_agent_and_the_shape(bad: object) -> None:
    penv = rigid_env.parallel_env(max_cycles=4)
    penv.reset(seed=0)
    with pytest.raises(ValueError, match=r"action of uav_1 must be one .*shape \(\) or \(1,\)"):
        penv.step({"uav_0": 20, "uav_1": bad})


def test_parallel_continuous_action_of_the_wrong_shape_names_the_agent() -> None:
    penv = rigid_env.parallel_env(max_cycles=4, continuous_actions=True)
    penv.reset(seed=0)
    with pytest.raises(ValueError, match=r"action of uav_0 must .*shape \(1,\)"):
        penv.step({"uav_0": np.array([0.1, 0.2]), "uav_1": np.array([0.0])})


def test_parallel_actions_of_shape_one_still_work() -> None:
    penv = rigid_env.parallel_env(max_cycles=4)
    penv.reset(seed=0)
    penv.step({"uav_0": np.array([20]), "uav_1": np.int64(3)})


def _run(folder: Path, scenario: dict[str, object], seed: int = 0) -> Path:
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(
        json.dumps({"train": {"mode": "central", "seed": seed}, "scenario": scenario})
    )
    for i, t in enumerate([100, 200]):
        row = dict.fromkeys(CURVE_COLUMNS, 1.0)
        row.update(timesteps=t, wall_s=float(i + 1))
        append_curve_row(folder / "curves.csv", row)
    return folder


def _one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_curves_on_a_binary_file_names_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "curves.csv").write_bytes(bytes(range(256)) * 4)
    assert main(["curves", "--run", f"x={run}", "--out", str(tmp_path / "c.png")]) == 2
    line = _one_line_error(capsys)
    assert str(run / "curves.csv") in line and "not a text" in line
    with pytest.raises(ValueError, match=r"curves\.csv"):
        read_curves(run)


def test_curves_with_a_garbage_config_names_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _run(tmp_path / "run", {"num_uavs": 2})
    (run / "config.json").write_bytes(b"\x00\xffnot json")
    assert main(["curves", "--run", f"x={run}", "--out", str(tmp_path / "c.png")]) == 2
    assert str(run / "config.json") in _one_line_error(capsys)


def test_runs_of_different_scenarios_under_one_label_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a = _run(tmp_path / "a", {"num_uavs": 2, "target_sampling": "fixed"}, seed=0)
    b = _run(tmp_path / "b", {"num_uavs": 2, "target_sampling": "uniform"}, seed=1)
    c = _run(tmp_path / "c", {"num_uavs": 2, "target_sampling": "fixed"}, seed=2)
    with pytest.raises(ValueError, match=r"label 'x'.*scenario\.target_sampling"):
        summarize_curves({"x": [a, b]})
    summarize_curves({"x": [a, c]})  # seeds of one configuration: fine
    summarize_curves({"x": [a], "y": [b]})  # two labels: fine
    png = tmp_path / "c.png"
    assert main(["curves", "--run", f"x={a}", f"x={b}", "--out", str(png)]) == 2
    line = _one_line_error(capsys)
    assert "scenario.target_sampling" in line and str(b) in line
    assert not png.exists()
