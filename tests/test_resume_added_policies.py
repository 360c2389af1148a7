"""A resumed evaluation grows by appended policies (a model trained since) or by more episodes:
only their episodes run, the stored ones' files stay, and the result is the fresh run's; any
other change of the policies or fewer episodes is still refused. The suite puts a scenario's
stored policies first, so new models in ``--models`` are appended."""

from __future__ import annotations

import csv
import gzip
import json
from pathlib import Path

import pytest

from rigid_env.cli import main
from rigid_env.evaluation import PolicySpec
from rigid_env.evaluation.config import EvaluationConfig
from rigid_env.evaluation.orchestrate import added_policies, growth
from rigid_env.evaluation.suite import _stored_order

FAST = ["--workers", "1", "--no-progress", "--timing-episodes", "0"]
TINY = ["--episodes", "2", "--horizon-epochs", "5", "--bootstrap-samples", "20", *FAST]


def _files(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in (out / "episodes").rglob("*.json")}


def test_resume_with_an_appended_policy_runs_only_its_episodes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "e"
    assert main(["evaluate", "--policy", "straight", *TINY, "--out", str(out)]) == 0
    before = _files(out)
    assert len(before) == 2
    args = ["evaluate", "--resume", "--out", str(out), *TINY]
    assert main([*args, "--policy", "straight", "--policy", "random"]) == 0
    after = _files(out)
    assert len(after) == 4
    assert {k: after[k] for k in before} == before  # the stored episodes did not run again
    doc = json.loads((out / "config.json").read_text())
    assert doc["runs"][-1]["added_policies"] == ["random"]
    summary = json.loads((out / "summary.json").read_text())
    assert "random" in json.dumps(summary)
    # inserted before a stored one, or a stored one dropped: refused, naming the policies
    for pols in (["random", "straight", "fim"], ["fim"]):
        flags = [f for p in pols for f in ("--policy", p)]
        assert main([*args, *flags]) == 2
        assert "policies" in capsys.readouterr().err
    assert _files(out) == after


def _rows(out: Path) -> list[dict[str, str]]:
    """The records without the decision wall time (the one column that is not deterministic)."""
    with gzip.open(out / "records.csv.gz", "rt", newline="") as f:
        return [{k: v for k, v in r.items() if k != "decision_time_s"} for r in csv.DictReader(f)]


def test_resume_with_more_episodes_runs_only_them_and_equals_a_fresh_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    grown, fresh = tmp_path / "grown", tmp_path / "fresh"
    pols = ["--policy", "straight", "--policy", "random"]
    small = [a if a != "2" else "3" for a in TINY]  # 3 episodes
    assert main(["evaluate", *pols, *small, "--out", str(grown)]) == 0
    before = _files(grown)
    assert len(before) == 6
    resume = ["evaluate", "--resume", "--out", str(grown), *FAST]
    assert main([*resume, "--episodes", "5"]) == 0
    after = _files(grown)
    assert len(after) == 10 and {k: after[k] for k in before} == before  # only the new ran
    doc = json.loads((grown / "config.json").read_text())
    assert doc["experiment"]["episodes"] == 5 and doc["runs"][-1]["episodes_from"] == 3
    assert "added_policies" not in doc["runs"][-1]
    # the same records and summary as a run of 5 episodes from the start
    big = [a if a != "2" else "5" for a in TINY]
    assert main(["evaluate", *pols, *big, "--out", str(fresh)]) == 0
    assert _rows(grown) == _rows(fresh)
    t80 = {
        d: {
            p: s["t80_s"]
            for p, s in json.loads((d / "summary.json").read_text())["policies"].items()
        }
        for d in (grown, fresh)
    }
    assert t80[grown] == t80[fresh]
    # fewer episodes than stored: refused, naming the option, nothing removed
    assert main([*resume, "--episodes", "4"]) == 2
    err = capsys.readouterr().err
    assert "episodes" in err and "only added" in err
    assert _files(grown) == after


def test_growth_is_appended_policies_and_more_episodes_only() -> None:
    straight, fim = PolicySpec.parse("straight"), PolicySpec.parse("fim")
    a = EvaluationConfig(policies=(straight,), episodes=3)
    both = EvaluationConfig(policies=(straight, fim), episodes=7)
    assert growth(a, a) == ((), 3)
    assert growth(a, both) == (("fim",), 3)
    assert growth(a, EvaluationConfig(policies=(straight,), episodes=7)) == ((), 3)
    assert growth(both, a) is None  # fewer policies and episodes
    assert growth(EvaluationConfig(policies=(straight,), episodes=8), a) is None
    assert growth(a, EvaluationConfig(policies=(fim, straight), episodes=3)) is None
    assert growth(a, EvaluationConfig(policies=(straight,), episodes=3, base_seed=5)) is None


def test_added_policies_only_when_nothing_else_changed() -> None:
    a = EvaluationConfig(policies=(PolicySpec.parse("straight"),), episodes=3)
    b = EvaluationConfig(
        policies=(PolicySpec.parse("straight"), PolicySpec.parse("fim")), episodes=3
    )
    assert added_policies(a, b) == ("fim",)
    assert added_policies(b, a) == ()
    assert added_policies(a, a) == ()
    c = EvaluationConfig(policies=b.policies, episodes=4)
    assert added_policies(a, c) == ()  # the episodes changed too


def test_suite_puts_the_stored_policies_first(tmp_path: Path) -> None:
    specs = tuple(PolicySpec.parse(p) for p in ("oracle", "new=fim", "random"))
    stored = EvaluationConfig(policies=(specs[0], specs[2]), episodes=2)
    (tmp_path / "config.json").write_text(json.dumps({"experiment": stored.to_json()}))
    cfg = EvaluationConfig(policies=specs, episodes=2)
    assert [p.label for p in _stored_order(cfg, tmp_path).policies] == ["oracle", "random", "new"]
    assert added_policies(stored, _stored_order(cfg, tmp_path)) == ("new",)
    # a stored policy that is gone: the order is left alone (and the resume refused later)
    cfg2 = EvaluationConfig(policies=(specs[1], specs[2]), episodes=2)
    assert _stored_order(cfg2, tmp_path) == cfg2
