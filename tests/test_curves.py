"""Training curves (rigid_env.agents.curves) and `rigid-env curves`: files, aggregation over seeds,
figure."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rigid_env.agents.curves import (
    CURVE_COLUMNS,
    aggregate,
    append_curve_row,
    last_wall_time,
    read_curves,
    summarize_curves,
    timesteps_per_env_step,
    truncate_curves,
)
from rigid_env.cli import main


def _run(folder: Path, timesteps: list[int], search: list[float], mode: str = "central") -> Path:
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(
        json.dumps({"train": {"mode": mode}, "scenario": {"num_uavs": 2}})
    )
    for i, (t, s) in enumerate(zip(timesteps, search, strict=True)):
        row = dict.fromkeys(CURVE_COLUMNS, 1.0)
        row.update(timesteps=t, wall_s=float(i + 1), search_time_s=s, success_rate=0.5)
        append_curve_row(folder / "curves.csv", row)
    return folder


def test_rows_round_trip_and_missing_cells_are_nan(tmp_path: Path) -> None:
    path = tmp_path / "curves.csv"
    row = dict.fromkeys(CURVE_COLUMNS, 2.5)
    append_curve_row(path, {**row, "timesteps": 10, "search_time_s": ""})
    append_curve_row(path, {**row, "timesteps": 20, "wall_s": 7.0})
    c = read_curves(path)
    assert c["timesteps"].tolist() == [10.0, 20.0]
    assert np.isnan(c["search_time_s"][0]) and c["search_time_s"][1] == 2.5
    assert last_wall_time(path) == 7.0 and last_wall_time(tmp_path / "none.csv") == 0.0
    with pytest.raises(ValueError, match="lacks the columns"):
        append_curve_row(path, {"timesteps": 1})
    truncate_curves(path, 15)
    assert read_curves(path)["timesteps"].tolist() == [10.0]


def test_read_curves_rejects_foreign_files(tmp_path: Path) -> None:
    bad = tmp_path / "curves.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="columns"):
        read_curves(bad)
    with pytest.raises(FileNotFoundError, match="no curves file"):
        read_curves(tmp_path / "nothing")


def test_shared_runs_count_env_steps_not_uav_steps(tmp_path: Path) -> None:
    shared = _run(tmp_path / "s", [200, 400], [10.0, 8.0], mode="shared")
    central = _run(tmp_path / "c", [100, 200], [10.0, 8.0])
    assert timesteps_per_env_step(shared) == 2 and timesteps_per_env_step(central) == 1
    assert read_curves(shared)["env_steps"].tolist() == [100.0, 200.0]
    assert read_curves(central)["env_steps"].tolist() == [100.0, 200.0]


def test_aggregate_interpolates_onto_the_first_run_and_stops_at_the_shortest(
    tmp_path: Path,
) -> None:
    a = read_curves(_run(tmp_path / "a", [100, 200, 300, 400], [10.0, 8.0, 6.0, 4.0]))
    b = read_curves(_run(tmp_path / "b", [150, 350], [12.0, 8.0]))
    agg = aggregate([a, b], "search_time_s")
    # b stops at 350: the grid holds a's points up to it
    assert agg["env_steps"].tolist() == [100.0, 200.0, 300.0]
    # b at 100 (before its first point) is its first value, at 200 and 300 on its line
    b_on_grid = np.array([12.0, 11.0, 9.0])
    np.testing.assert_allclose(agg["mean"], (np.array([10.0, 8.0, 6.0]) + b_on_grid) / 2)
    np.testing.assert_allclose(agg["min"], [10.0, 8.0, 6.0])
    np.testing.assert_allclose(agg["max"], b_on_grid)
    with pytest.raises(ValueError, match="column"):
        aggregate([a], "nope")


def test_summary_and_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    r0 = _run(tmp_path / "r0", [100, 200], [10.0, 6.0])
    r1 = _run(tmp_path / "r1", [100, 200], [12.0, 8.0])
    s = summarize_curves({"x": [r0, r1]})
    assert s["x"]["final_search_time_s_mean"] == pytest.approx(7.0)
    assert s["x"]["final_search_time_s_std"] == pytest.approx(np.std([6.0, 8.0], ddof=1))
    png, js = tmp_path / "c.png", tmp_path / "c.json"
    rc = main(["curves", "--run", f"x={r0}", f"x={r1}", "--out", str(png), "--json", str(js)])
    assert rc == 0, capsys.readouterr().err
    assert png.stat().st_size > 10_000
    assert json.loads(js.read_text())["x"]["final_search_time_s_mean"] == pytest.approx(7.0)
    assert main(["curves", "--run", str(r0), "--out", str(png)]) == 2
    assert "LABEL=FOLDER" in capsys.readouterr().err
    assert main(["curves", "--run", f"x={tmp_path / 'none'}", "--out", str(png)]) == 2


def test_a_label_refuses_another_task_but_not_an_older_file_of_the_same(tmp_path: Path) -> None:
    from rigid_env.agents.curves import check_same_configuration

    def run(name: str, reward: dict[str, object]) -> Path:
        folder = _run(tmp_path / name, [100, 200], [30.0, 20.0])
        doc = json.loads((folder / "config.json").read_text())
        doc["reward"] = reward
        (folder / "config.json").write_text(json.dumps(doc))
        return folder

    new = run("new", {"kind": "sparse", "w_accuracy": 0.0, "accuracy_scale_m": 5.0})
    # written before the accuracy fields existed: their defaults, the same task
    old = run("old", {"kind": "sparse"})
    check_same_configuration({"sparse": [new, old]})
    other = run("other", {"kind": "sparse", "w_accuracy": 0.5})
    with pytest.raises(ValueError, match=r"label 'sparse' differ in reward\.w_accuracy \("):
        check_same_configuration({"sparse": [old, other]})
    fim = run("fim", {"kind": "fim"})
    with pytest.raises(ValueError, match=r"differ in reward\.kind"):
        check_same_configuration({"sparse": [new, fim]})
