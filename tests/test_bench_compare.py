"""``rigid-env bench compare``: old commit against new, side by side (issue 23's speed goal).

The full comparison checks out a commit and compiles its kernels (minutes); here: the options
are refused with the value named, and one timing process runs in this tree and imports it."""

from __future__ import annotations

from pathlib import Path

import pytest

from rigid_env.bench.compare import MEASURES, _run_child, run_compare_bench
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


def test_a_timing_process_runs_in_the_tree_it_is_given() -> None:
    res = _run_child(ROOT, steps=50, num_envs=2, threads=1, warm=True)
    assert Path(res["rigid_env"]).resolve().parent == ROOT / "rigid_env"
    assert all(res[m] > 0 for m in MEASURES)
