"""``--scenario ID`` on demo, evaluate, train and bench: the registered scenario's config, each
ScenarioConfig option given on the command line overriding its field."""

from __future__ import annotations

import collections
import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest

from rigid_env.cli import build_parser, main, scenario_from_options
from rigid_env.core.config import ScenarioConfig
from rigid_env.envs.scenarios import SCENARIOS

TEAM = "rigid_env/RSSSearchTeam-v0"
SUBCOMMANDS = [
    ["demo"],
    ["evaluate"],
    ["train"],
    ["bench", "env"],
    ["bench", "planners"],
    ["bench", "vector"],
    ["bench", "train"],
]
IDS = [" ".join(c) for c in SUBCOMMANDS]


@pytest.mark.parametrize("cmd", SUBCOMMANDS, ids=IDS)
@pytest.mark.parametrize("scenario_id", sorted(SCENARIOS))
def test_scenario_with_an_override(cmd: list[str], scenario_id: str) -> None:
    ns = build_parser().parse_args([*cmd, "--scenario", scenario_id, "--shadowing-std-db", "7"])
    want = dataclasses.replace(SCENARIOS[scenario_id].config(), shadowing_std_db=7.0)
    assert scenario_from_options(ns) == want
    ns = build_parser().parse_args([*cmd, "--scenario", scenario_id])
    assert scenario_from_options(ns) == SCENARIOS[scenario_id].config()


@pytest.mark.parametrize("cmd", SUBCOMMANDS, ids=IDS)
def test_options_override_the_team_scenario_field_by_field(cmd: list[str]) -> None:
    args = [*cmd, "--horizon-epochs", "9", "--scenario", TEAM, "--num-uavs", "3"]
    got = scenario_from_options(build_parser().parse_args(args))
    base = SCENARIOS[TEAM].config()
    assert got == dataclasses.replace(base, horizon_epochs=9, num_uavs=3)
    assert got.target_region_m == (-400.0, 400.0, -400.0, 400.0)  # the scenario's, kept
    # without --scenario: the default scenario with the override
    ns = build_parser().parse_args([*cmd, "--horizon-epochs", "9"])
    assert scenario_from_options(ns) == ScenarioConfig(horizon_epochs=9)


@pytest.mark.parametrize("cmd", SUBCOMMANDS, ids=IDS)
def test_unknown_scenario_is_one_line_listing_the_ids(
    cmd: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([*cmd, "--scenario", "rigid_env/Nope-v0", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'rigid_env/Nope-v0'" in err
    assert all(sid in err for sid in SCENARIOS)
    assert not (tmp_path / "o").exists()  # refused before anything ran


def test_evaluate_records_the_resolved_scenario(tmp_path: Path) -> None:
    out = tmp_path / "eval"
    args = ["evaluate", "--scenario", TEAM, "--horizon-epochs", "4", "--policy", "straight"]
    args += ["--episodes", "1", "--timing-episodes", "0", "--bootstrap-samples", "10"]
    assert main([*args, "--workers", "1", "--no-progress", "--out", str(out)]) == 0
    doc = json.loads((out / "config.json").read_text())
    want = dataclasses.replace(SCENARIOS[TEAM].config(), horizon_epochs=4)
    assert doc["experiment"]["scenario"] == json.loads(json.dumps(dataclasses.asdict(want)))
    # the estimator's region: the scenario's own (its target region)
    assert doc["experiment"]["estimator"]["region_m"] == [-400.0, 400.0, -400.0, 400.0]
    # --resume with --scenario: the same resolved scenario continues, another one is refused
    again = ["evaluate", "--resume", "--workers", "1", "--no-progress", "--out", str(out)]
    assert main([*again, "--scenario", TEAM, "--horizon-epochs", "4"]) == 0
    assert main([*again, "--scenario", TEAM]) == 2  # horizon 200, not the stored 4


def test_demo_runs_the_resolved_scenario(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["demo", "--scenario", TEAM, "--horizon-epochs", "3", "--policy", "straight"]
    assert main([*args, "--no-gif", "--out", str(tmp_path / "d")]) == 0
    assert "epochs            3" in capsys.readouterr().out


def test_train_records_the_resolved_scenario(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "run"
    args = ["train", "--scenario", TEAM, "--mode", "shared", "--horizon-epochs", "8"]
    args += ["--timesteps", "32", "--n-envs", "1", "--n-steps", "32", "--batch-size", "32"]
    args += ["--n-epochs", "1", "--net-arch", "[8]", "--agent-id", "onehot", "--no-progress"]
    assert main([*args, "--out", str(out)]) == 0
    doc = json.loads((out / "config.json").read_text())
    want = dataclasses.replace(SCENARIOS[TEAM].config(), horizon_epochs=8)
    assert doc["scenario"] == json.loads(json.dumps(dataclasses.asdict(want)))
    assert doc["estimator"]["region_m"] == [-400.0, 400.0, -400.0, 400.0]
    assert doc["train"]["agent_id"] == "onehot" and doc["sb3_total_timesteps"] == 32 * 4
    # --scenario is a config option: refused with --resume, as the others are
    assert main(["train", "--out", str(out), "--resume", "--scenario", TEAM]) == 2


@pytest.mark.parametrize("what", ["env", "planners", "vector", "train"])
def test_bench_passes_the_resolved_scenario(what: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each benchmark gets the resolved scenario, and None (its own default) without one."""
    import rigid_env.agents.bench_train
    import rigid_env.bench.env
    import rigid_env.bench.planners
    import rigid_env.bench.vector

    module, name = {
        "env": (rigid_env.bench.env, "run_env_bench"),
        "planners": (rigid_env.bench.planners, "run_planner_bench"),
        "vector": (rigid_env.bench.vector, "run_vector_bench"),
        "train": (rigid_env.agents.bench_train, "run_train_bench"),
    }[what]
    seen: list[Any] = []

    def fake(out: Path, **kw: Any) -> dict[str, Any]:
        seen.append(kw["scenario"])
        return collections.defaultdict(float)  # any figure the command prints: 0.0

    monkeypatch.setattr(module, name, fake)
    assert main(["bench", what, "--out", "unused", "--scenario", TEAM, "--num-uavs", "3"]) == 0
    assert main(["bench", what, "--out", "unused"]) == 0
    assert seen == [dataclasses.replace(SCENARIOS[TEAM].config(), num_uavs=3), None]


@pytest.mark.parametrize("algo", ["mappo", "ippo"])
def test_train_marl_gets_the_resolved_scenario(algo: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """--algo mappo|ippo resolves --scenario as --algo ppo does."""
    pytest.importorskip("torchrl")
    import types

    import rigid_env.agents.marl

    seen: list[Any] = []

    def fake(cfg: Any, scenario: Any, estimator: Any, reward: Any, **kw: Any) -> Any:
        seen.append((scenario, estimator))
        return types.SimpleNamespace(
            env_steps_total=0, env_steps=0, env_steps_per_s=0.0, model_path="m", out="o"
        )

    monkeypatch.setattr(rigid_env.agents.marl, "train_marl", fake)
    args = ["train", "--algo", algo, "--scenario", TEAM, "--shadowing-std-db", "6"]
    assert main([*args, "--out", "unused", "--no-progress"]) == 0
    ((scenario, estimator),) = seen
    assert scenario == dataclasses.replace(SCENARIOS[TEAM].config(), shadowing_std_db=6.0)
    assert estimator.region_m == (-400.0, 400.0, -400.0, 400.0)


UNKNOWN = "rigid_env/RSSSearchUnknownPower-v0"
ESTIMATOR_COMMANDS = [["demo"], ["evaluate"], ["train"], ["bench", "env"], ["bench", "vector"]]


@pytest.mark.parametrize("cmd", ESTIMATOR_COMMANDS, ids=[" ".join(c) for c in ESTIMATOR_COMMANDS])
def test_scenario_carries_its_estimator_fields(cmd: list[str]) -> None:
    """--scenario of a scenario that sets estimator fields (the power unknown): its estimator,
    each --estimator-* option given replacing a field; other scenarios set none."""
    from rigid_env.cli import _estimator_from_options

    ns = build_parser().parse_args([*cmd, "--scenario", UNKNOWN])
    est = _estimator_from_options(ns, scenario_from_options(ns))
    assert est == SCENARIOS[UNKNOWN].estimator_config() and est.transmit_power == "unknown"
    if cmd != ["demo"] and cmd[0] != "bench":  # the commands with --estimator-* options
        args = [*cmd, "--scenario", UNKNOWN, "--estimator-transmit-power", "known"]
        ns = build_parser().parse_args(args)
        assert _estimator_from_options(ns, scenario_from_options(ns)).transmit_power == "known"
    ns = build_parser().parse_args([*cmd, "--scenario", "rigid_env/RSSSearch-v0"])
    assert _estimator_from_options(ns, scenario_from_options(ns)).transmit_power == "known"


def test_evaluate_records_the_scenario_estimator(tmp_path: Path) -> None:
    out = tmp_path / "eval"
    args = ["evaluate", "--scenario", UNKNOWN, "--horizon-epochs", "4", "--policy", "fim"]
    args += ["--episodes", "1", "--timing-episodes", "0", "--bootstrap-samples", "10"]
    assert main([*args, "--workers", "1", "--no-progress", "--out", str(out)]) == 0
    doc = json.loads((out / "config.json").read_text())
    assert doc["experiment"]["estimator"]["transmit_power"] == "unknown"
    assert doc["experiment"]["scenario"]["tx_power_range_dbm"] == [-7.0, 13.0]
    again = ["evaluate", "--resume", "--workers", "1", "--no-progress", "--out", str(out)]
    assert main([*again, "--scenario", UNKNOWN, "--horizon-epochs", "4"]) == 0


def test_demo_runs_the_scenario_estimator(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import rigid_env.envs.gym_env

    seen: list[Any] = []
    real = rigid_env.envs.gym_env.RSSLocalizationEnv

    def spy(*args: Any, **kw: Any) -> Any:
        env = real(*args, **kw)
        seen.append(env.sim.estimator_config)
        return env

    monkeypatch.setattr(rigid_env.envs.gym_env, "RSSLocalizationEnv", spy)
    args = ["demo", "--scenario", UNKNOWN, "--horizon-epochs", "3", "--policy", "straight"]
    assert main([*args, "--no-gif", "--out", str(tmp_path / "d")]) == 0
    assert [e.transmit_power for e in seen] == ["unknown"]


@pytest.mark.parametrize("what", ["env", "vector", "planners", "train"])
def test_bench_gets_the_scenario_estimator(
    what: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """bench env and vector time the scenario's estimator; planners and train, which time the
    default model, refuse such a scenario in one line."""
    import rigid_env.bench.env
    import rigid_env.bench.vector

    seen: list[Any] = []

    def fake(out: Path, **kw: Any) -> dict[str, Any]:
        seen.append(kw["estimator"])
        return collections.defaultdict(float)

    monkeypatch.setattr(rigid_env.bench.env, "run_env_bench", fake)
    monkeypatch.setattr(rigid_env.bench.vector, "run_vector_bench", fake)
    code = main(["bench", what, "--out", "unused", "--scenario", UNKNOWN])
    if what in ("env", "vector"):
        assert code == 0 and seen == [SCENARIOS[UNKNOWN].estimator_config()]
        assert main(["bench", what, "--out", "unused", "--scenario", TEAM]) == 0
        assert seen[1] is None  # a scenario without estimator fields: the benchmark's default
    else:
        assert code == 2 and "transmit_power" in capsys.readouterr().err
