"""Every committed learned model loads and acts in the harness on its scenario, and is refused,
with the reason, on a scenario whose observation or action sizes differ (issue 21)."""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path

import pytest

from rigid_env.core.config import EstimatorConfig, ScenarioConfig
from rigid_env.envs.scenarios import SCENARIOS, scenario_slug
from rigid_env.evaluation import PolicySpec
from rigid_env.evaluation.runner import EPISODE_COLUMNS, run_episode

ROOT = Path(__file__).resolve().parents[1]
RUNS = sorted(
    p.parent
    for pattern in (
        "results/*/models/*/*/model.*",
        "results/suite/ablation/models/*/model.*",
        "results/ppo/*/model.*",
    )
    for p in ROOT.glob(pattern)
    if p.suffix in (".zip", ".pt")
)
BY_SLUG = {scenario_slug(sid): sid for sid in SCENARIOS}


def _spec(run: Path) -> PolicySpec:
    if (run / "model.pt").exists():
        pytest.importorskip("torchrl")
        return PolicySpec(name="marl", options=(("path", str(run)),), label=run.name)
    pytest.importorskip("stable_baselines3")
    return PolicySpec(name="ppo", options=(("path", str(run / "model.zip")),), label=run.name)


def _trained(run: Path) -> tuple[ScenarioConfig, EstimatorConfig]:
    """The run's own scenario (its registered one under results/suite/models/<slug>/)."""
    if run.parent.name in BY_SLUG:
        sc = SCENARIOS[BY_SLUG[run.parent.name]]
        return sc.config(), sc.estimator_config()
    d = json.loads((run / "config.json").read_text())

    def tup(v: object) -> object:
        return tuple(tup(x) for x in v) if isinstance(v, list) else v

    cfg = ScenarioConfig(**{k: tup(v) for k, v in d["scenario"].items()})
    return cfg, EstimatorConfig(**{k: tup(v) for k, v in d["estimator"].items()})


def test_the_committed_models_are_found() -> None:
    assert len(RUNS) >= 20  # results/ppo, the suite's models and the ablation's
    assert any(r.parent.name == "RSSSearchTeam-v0" for r in RUNS)


@pytest.mark.parametrize("run", RUNS, ids=lambda p: str(p.relative_to(ROOT)))
def test_a_committed_model_acts_on_its_scenario(run: Path) -> None:
    scenario, estimator = _trained(run)
    spec = _spec(run)
    policy = spec.make()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # its own scenario: not even a warning
        policy.check_scenario(scenario)
    short = dataclasses.replace(scenario, horizon_epochs=3)
    rec = run_episode(spec, short, estimator, episode=0, seed=12345)
    assert len(rec["rows"]) >= 3
    assert rec["episode"][EPISODE_COLUMNS.index("epochs")] == 3


@pytest.mark.parametrize("run", RUNS[:: max(1, len(RUNS) // 6)], ids=lambda p: p.name)
def test_a_committed_model_is_refused_on_another_team_size(run: Path) -> None:
    scenario, _ = _trained(run)
    other = dataclasses.replace(scenario, num_uavs=scenario.num_uavs + 1, start_positions_m=None)
    policy = _spec(run).make()
    with pytest.raises(
        ValueError, match=rf"num_uavs={scenario.num_uavs}.*num_uavs={other.num_uavs}"
    ):
        policy.check_scenario(other)


def test_a_model_on_another_scenario_of_its_sizes_runs_with_a_warning() -> None:
    run = next(r for r in RUNS if r.parent.name == "RSSSearch-v0")
    policy = _spec(run).make()
    harsh = SCENARIOS["rigid_env/RSSSearchHarsh-v0"].config()
    with pytest.warns(UserWarning, match=r"shadowing_std_db=8\.0 \(trained: 5\.0\)"):
        policy.check_scenario(harsh)
