"""``rigid-env bench compare``: old commit against new, side by side (issue 23's speed goal).

The full comparison checks out a commit and compiles its kernels (minutes); here: the options
are refused with the value named, and one timing process runs in this tree and imports it."""

from __future__ import annotations

from pathlib import Path

import pytest

from rigid_env.bench.compare import MEASURES, _Timer, run_compare_bench
from rigid_env.cli import main

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"rounds": 0}, "rounds must be an integer >= 1, got 0"),
        ({"steps": -1}, "steps must be an integer >= 1, got -1"),
        ({"num_envs": True}, "num_envs must be an integer >= 1, got True"),
        ({"threads": 0}, "threads must be an integer >= 1, got 0"),
        ({"max_slowdown": 1.0}, r"max_slowdown must lie in \[0, 1\), got 1.0"),
        ({"base": "no-such-revision-xyz"}, "no-such-revision-xyz"),
    ],
)
def test_bad_options_are_refused(kw: dict, match: str, tmp_path: Path) -> None:
    args = {"base": "HEAD", **kw}
    with pytest.raises(ValueError, match=match):
        run_compare_bench(tmp_path, **args)
    assert not (tmp_path / "compare.json").exists()


def test_cli_needs_a_base_and_no_scenario(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["bench", "compare", "--out", str(tmp_path)]) == 2
    assert "--base" in capsys.readouterr().err
    args = ["bench", "compare", "--base", "HEAD", "--num-uavs", "3", "--out", str(tmp_path)]
    assert main(args) == 2
    assert "paper scenario" in capsys.readouterr().err


def test_a_timing_process_times_each_measure_in_its_tree() -> None:
    timer = _Timer(ROOT, steps=50, num_envs=2, threads=1)  # refuses another tree's rigid_env
    try:
        assert all(timer.measure(m) > 0 for m in MEASURES)
        assert timer.measure("gym_make") > 0  # a second request: the same work again
    finally:
        timer.close()
    assert timer.proc.returncode == 0
