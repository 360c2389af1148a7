"""A resumed evaluation grows by appended policies (a model trained since): only their episodes
run, the stored ones' files stay; any other change of the policies is still refused. The suite
puts a scenario's stored policies first, so new models in ``--models`` are appended."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rigid_env.cli import main
from rigid_env.evaluation import PolicySpec
from rigid_env.evaluation.config import EvaluationConfig
from rigid_env.evaluation.orchestrate import added_policies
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
