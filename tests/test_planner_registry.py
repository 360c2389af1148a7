"""Issue 22 row 24: one registry for the planners, loud on an unknown or half-registered name.

The old code kept the option table and ``make_policy``'s if-chain apart: a name added to the
table but not to the chain silently built a ``StraightPolicy``. Now one table holds name,
factory, options and help text; ``make_policy``, the CLI help and the README are checked
against it.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from rigid_env import baselines
from rigid_env.baselines import (
    PLANNERS,
    Planner,
    available_policies,
    make_policy,
    planners_markdown,
)
from rigid_env.baselines.registry import _checked
from rigid_env.baselines.rigidity import PRESETS
from rigid_env.cli import build_parser

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.mark.parametrize("name", available_policies())
def test_every_registered_name_builds_its_own_planner(name: str) -> None:
    policy = make_policy(name)
    assert isinstance(policy, baselines.BasePolicy)
    assert policy.name == name  # never a StraightPolicy standing in for another name


def test_names_and_options_keep_their_old_behaviour() -> None:
    assert available_policies() == (
        "fim",
        "full_svd",
        "homing",
        "r",
        "random",
        "rigidity",
        "rs",
        "rsv",
        "straight",
    )
    assert make_policy("rsv").config.prune_k == 20
    assert make_policy("full_svd", solver="exact").config.solver == "exact"
    assert make_policy("fim", search="joint").search == "joint"
    assert type(make_policy("straight")).__name__ == "StraightPolicy"
    with pytest.raises(ValueError, match="unknown policy 'nope'; known policies: fim, "):
        make_policy("nope")
    with pytest.raises(TypeError, match="policy 'random' got an unknown option 'x'"):
        make_policy("random", x=1)


def test_a_half_registered_entry_fails_at_registration() -> None:
    ok = PLANNERS["straight"]
    with pytest.raises(RuntimeError, match="'half' has no factory"):
        _checked((Planner("half", None, (), "x"),))  # type: ignore[arg-type]
    with pytest.raises(RuntimeError, match="'dup' has a duplicate name"):
        _checked((Planner("dup", ok.factory, (), "x"), Planner("dup", ok.factory, (), "x")))
    with pytest.raises(RuntimeError, match="'nohelp' has no help text"):
        _checked((Planner("nohelp", ok.factory, (), " "),))
    with pytest.raises(RuntimeError, match="presets without a planner registry entry"):
        _checked((ok,))  # the rigidity presets are not registered


def test_every_rigidity_preset_is_registered() -> None:
    assert set(PRESETS) <= set(PLANNERS)


def test_a_name_missing_from_the_registry_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    from rigid_env.baselines import registry

    table = dict(PLANNERS)
    del table["rs"]
    monkeypatch.setattr(registry, "PLANNERS", table)
    with pytest.raises(ValueError, match="unknown policy 'rs'"):
        make_policy("rs")


def test_readme_planner_table_is_the_registry() -> None:
    text = README.read_text()
    m = re.search(r"<!-- planners: .*?-->\n(.*?)<!-- /planners -->", text, re.S)
    assert m, "README lacks the planner table between <!-- planners: ... --> markers"
    assert m.group(1) == planners_markdown(), (
        "README's planner table is out of date; paste rigid_env.baselines.planners_markdown()"
    )


def _subparser(name: str) -> object:
    parser = build_parser()
    action = next(a for a in parser._actions if a.dest == "command")
    return action.choices[name]  # type: ignore[attr-defined]


def test_cli_help_lists_every_planner() -> None:
    demo = _subparser("demo")
    policy = next(a for a in demo._actions if a.dest == "policy")  # type: ignore[attr-defined]
    assert policy.metavar == "{" + ",".join(available_policies()) + "}"
    epilog = _subparser("evaluate").epilog  # type: ignore[attr-defined]
    for p in PLANNERS.values():
        assert p.name in epilog
        assert p.help in " ".join(epilog.split())


def test_demo_refuses_an_unknown_planner_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from rigid_env.cli import main

    assert main(["demo", "--out", str(tmp_path), "--policy", "nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown policy 'nope'; known policies: fim," in err and "Traceback" not in err
    assert not any(tmp_path.iterdir())  # refused before anything is written
