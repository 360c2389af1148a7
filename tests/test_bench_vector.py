from __future__ import annotations

import json
from pathlib import Path

import pytest

from rigid_env.bench.vector import run_vector_bench


def test_vector_bench_writes_json_and_plot(tmp_path: Path) -> None:
    res = run_vector_bench(tmp_path, sizes=(1, 8), sync_max=8, min_env_steps=16, threads=(1,))
    data = json.loads((tmp_path / "vector.json").read_text())
    assert data["num_envs"] == [1, 8]
    assert data["batched_rigidity_by_threads"]["1"] == data["batched_rigidity"]
    # a missing reference is an error entry, never a silent null
    for ref in (data["mpe_simple_spread_single"], data["vmas_simple_spread"]):
        assert ref is not None
        assert isinstance(ref, (float, list)) or set(ref) == {"error"}
    assert len(data["batched_rigidity"]) == len(data["batched_sparse"]) == 2
    assert all(v > 0 for v in data["batched_rigidity"] + data["sync"])
    assert (tmp_path / "vector.png").stat().st_size > 1000
    assert res["sync_num_envs"] == [1, 8]
    br = data["step_breakdown"]
    assert br["num_envs"] == 8
    parts = br["ms_per_step_call"]
    assert set(parts) == {
        "epoch_kernel",
        "observations",
        "other",
        "total",
        "of_which_rigidity_reward",
    }
    assert all(parts[k] > 0 for k in ("epoch_kernel", "observations", "of_which_rigidity_reward"))
    shares = ("epoch_kernel", "observations", "other")
    assert sum(parts[k] for k in shares) == pytest.approx(parts["total"])


def test_vector_bench_bad_sizes(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="sizes"):
        run_vector_bench(tmp_path, sizes=(0,))


def test_mpe_reference_is_a_rate_or_an_error() -> None:
    from rigid_env.bench.vector import mpe_simple_spread_rate

    got = mpe_simple_spread_rate(8)
    try:
        import mpe2  # noqa: F401
    except ImportError:
        assert isinstance(got, dict) and "mpe2" in got["error"]
    else:
        assert isinstance(got, float) and got > 0


def test_vector_bench_bad_threads(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="threads"):
        run_vector_bench(tmp_path, sizes=(1,), threads=(0,))
