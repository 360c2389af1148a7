"""The planner benchmark's quick mode writes its json and png (timing goals are not asserted)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rigid_env.bench.planners import blas_threads, run_planner_bench, synthetic_episode


def test_quick_bench_writes_outputs(tmp_path) -> None:
    report = run_planner_bench(tmp_path, quick=True)
    data = json.loads((tmp_path / "planners.json").read_text())
    assert (tmp_path / "planners.png").stat().st_size > 0
    assert set(data["mean_decision_time_s"]) == {
        "full_svd",
        "r",
        "rs",
        "rsv",
        "fim",
        "exact",
        "rs_exact",
        "rsv_exact",
    }
    assert set(data["goals"]) == set(report["goals"])
    assert all(isinstance(g["met"], bool) for g in data["goals"].values())
    assert "O(l * max(m, n) * min(m, n)^2)" in data["complexity_table"]
    assert all(t > 0 for v in data["mean_decision_time_s"].values() for t in v.values())
    # medians beside the means; the compiled solvers decide each size's states fast_rounds
    # times over (quick: 1 state x 2 rounds), the literal ones once
    med = data["median_decision_time_s"]
    assert {k: set(v) for k, v in med.items()} == {
        k: set(v) for k, v in data["mean_decision_time_s"].items()
    }
    assert all(t > 0 for v in med.values() for t in v.values())
    assert data["fast_rounds"] == 2 and data["repeats"] == 1
    assert set(data["fast_solvers"]) == {"fim", "exact", "rs_exact", "rsv_exact"}
    assert set(data["repeated_solvers"]) == {*data["fast_solvers"], "rsv"}
    for key, counts in data["decisions_timed"].items():
        want = 2 if key in data["repeated_solvers"] else 1
        assert set(counts.values()) == {want}, key
    flat = data["goals"]["rsv_flat_beyond_2K"]
    rsv_med = [data["median_decision_time_s"]["rsv"][str(n)] for n in flat["sizes"]]
    if rsv_med:
        assert flat["max_over_min"] == pytest.approx(max(rsv_med) / min(rsv_med))
        assert "median" in flat["statistic"]
    goal = data["goals"]["rsv_exact_over_one_pruned_svd"]
    assert "median" in goal["statistic"]
    assert goal["ratio"] == pytest.approx(goal["median_s"] / goal["svd_s"])
    assert goal["ratio"] == pytest.approx(goal["ratio_median_per_size"][str(goal["worst_size"])])
    assert goal["ratio"] == pytest.approx(max(goal["ratio_median_per_size"].values()))
    assert goal["ratio_of_means"] == pytest.approx(max(goal["ratio_mean_per_size"].values()))
    assert goal["svd_s"] == floors_svd(data) and goal["svd_shape"] == [253, 46]
    assert goal["met"] == (goal["ratio"] <= 0.1)
    floors = data["literal_floors"]
    # K = 20 retained vertices + the placed UAVs + one free vertex + the target, complete edges
    assert floors["rsv_reference_shapes"] == [[231, 44], [253, 46]]
    assert floors["rsv_lapack_floor_s"] > 0 and floors["rs_ratio_bound"] > 0
    assert floors["rs_bound_at_measurements"] == 40  # the largest slow size in quick mode


def floors_svd(data: dict) -> float:
    return float(data["literal_floors"]["svd_pruned_one_s"])


def test_synthetic_episode_shapes() -> None:
    states = synthetic_episode(np.random.default_rng(0), 5)
    assert [s.num_measurements for s in states] == [2, 4, 6, 8, 10]
    s = states[-1]
    assert s.measurement_positions.shape == (10, 2) and not s.measurement_rss_dbm.flags.writeable
    np.testing.assert_array_equal(s.measurement_uav, [0, 1] * 5)
    np.testing.assert_allclose(s.measurement_positions[-2:], s.positions)


def test_blas_threads_restores() -> None:
    with blas_threads(1) as n:
        assert n in (1, None)
    with blas_threads(None) as n:
        assert n is None
