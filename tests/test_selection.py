"""Issue 21, honest selection: ``rigid-env select`` picks each scenario's learned run on
validation episodes, and ``rigid-env suite --selection`` puts that pick on the leaderboard."""

from __future__ import annotations

import csv
import gzip
import json
import math
from pathlib import Path

import pytest

import rigid_env.evaluation.selection as selection_mod
from rigid_env import SCENARIOS
from rigid_env.cli import main
from rigid_env.envs.scenarios import scenario_slug
from rigid_env.evaluation import COLUMNS, PolicySpec, episode_seed
from rigid_env.evaluation.config import (
    HELDOUT_BASE_SEED,
    LEADERBOARD_BASE_SEED,
    VALIDATION_BASE_SEED,
)
from rigid_env.evaluation.selection import SelectionConfig, selection_document
from rigid_env.evaluation.suite import (
    SuiteConfig,
    build_leaderboard,
    method_of,
    method_stats,
    read_selection,
    run_suite,
)

SCEN = "rigid_env/RSSSearch-v0"
SLUG = "RSSSearch-v0"
FAST = ["--workers", "1", "--no-progress"]


def _seeds(base_seed: int, episodes: int) -> set[int]:
    return {episode_seed(base_seed, e) for e in range(episodes)}


# ------------------------------------------------------------------ the seed sets
def test_the_validation_episodes_are_none_of_the_leaderboards_or_the_held_outs() -> None:
    assert (LEADERBOARD_BASE_SEED, HELDOUT_BASE_SEED, VALIDATION_BASE_SEED) == (0, 1, 2)
    validation = _seeds(VALIDATION_BASE_SEED, 1000)
    leaderboard = _seeds(LEADERBOARD_BASE_SEED, 250)
    heldout = _seeds(HELDOUT_BASE_SEED, 250)
    assert len(validation) == 1000 and len(leaderboard) == len(heldout) == 250  # no repeats
    assert not validation & leaderboard
    assert not validation & heldout
    assert not leaderboard & heldout
    # the defaults are these sets, and selection refuses the other two base seeds
    assert SuiteConfig().base_seed == LEADERBOARD_BASE_SEED
    assert SelectionConfig(models="m").base_seed == VALIDATION_BASE_SEED
    for seed in (LEADERBOARD_BASE_SEED, HELDOUT_BASE_SEED):
        with pytest.raises(ValueError, match=f"base_seed.*got {seed}"):
            SelectionConfig(models="m", base_seed=seed)
    # the CLI's help spells the three out (it does not import them)
    from rigid_env.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    text = " ".join(sub.choices["select"].description.split())  # type: ignore[index]
    assert (
        f"base seed {VALIDATION_BASE_SEED}: neither the leaderboard's {LEADERBOARD_BASE_SEED} "
        f"nor the held-out's {HELDOUT_BASE_SEED}"
    ) in text


# ------------------------------------------------------------------ methods
def test_methods_group_the_runs_by_their_seed_suffix() -> None:
    assert method_of("ppo-central-sparse-s0") == "ppo-central-sparse"
    assert method_of("marl-mappo-sparse-s12") == "marl-mappo-sparse"
    assert method_of("ppo-central-sparse-term-s0") == "ppo-central-sparse-term"
    for label in ("ppo-lr=3e-4", "ppo-s1x", "ppo-central-sparse", "fim"):
        assert method_of(label) == label  # no trailing -s<digits>: a method of its own
    m = method_stats(
        {
            "ppo-central-sparse-s0": 48.0,
            "ppo-central-sparse-s1": 45.0,
            "ppo-central-sparse-s2": 51.0,
            "ppo-central-sparse-term-s0": 45.0,
        }
    )
    assert set(m) == {"ppo-central-sparse", "ppo-central-sparse-term"}
    sparse = m["ppo-central-sparse"]
    assert sparse["runs"] == [f"ppo-central-sparse-s{s}" for s in range(3)]
    assert sparse["mean_t80_s"] == pytest.approx(48.0)
    assert sparse["std_t80_s"] == pytest.approx(3.0)  # the sample std (ddof=1) of 45, 48, 51
    assert (sparse["min_t80_s"], sparse["max_t80_s"]) == (45.0, 51.0)
    assert m["ppo-central-sparse-term"]["std_t80_s"] is None  # one seed: no spread


# ------------------------------------------------------------------ synthetic evaluations
HORIZON = 10
LEARNED = ("ppo-a-s0", "ppo-a-s1", "ppo-b-s0")


def _evaluation(folder: Path, base_seed: int, first_success: dict[str, int | None]) -> None:
    """An evaluation folder whose every episode of a policy succeeds from the epoch given
    (None: never), so that its T80 is that epoch's time; 5 episodes of ``base_seed``."""
    from rigid_env.evaluation.store import _write_csv

    seeds = [episode_seed(base_seed, e) for e in range(5)]
    rows = []
    for pol, k in first_success.items():
        for e, seed in enumerate(seeds):
            for t in range(HORIZON + 1):
                r = dict.fromkeys(COLUMNS, None)
                ok = int(k is not None and t >= k)
                r.update(policy=pol, episode=e, seed=seed, epoch=t, time_s=float(t), success=ok)
                rows.append([r[c] for c in COLUMNS])
    folder.mkdir(parents=True)
    _write_csv(folder / "records.csv.gz", COLUMNS, rows)
    experiment = {"base_seed": base_seed, "episodes": len(seeds)}
    (folder / "config.json").write_text(json.dumps({"experiment": experiment, "seeds": seeds}))
    pols = {}
    for p, k in first_success.items():
        rate = 1.0 if k is not None else 0.0
        pols[p] = {
            "name": "ppo" if p in LEARNED else p,
            "t80_s": None if k is None else float(k),
            "t80_ci_s": None,
            "success_rate_at": {"60": {"rate": rate, "ci": [rate, rate]}},
            "final_rmse_m": 1.0,
            "final_rmse_ci_m": None,
            "mean_decision_time_s": None,
            "mean_decision_time_ci_s": None,
        }
    summary = {"horizon_s": float(HORIZON), "episodes_per_policy": len(seeds), "policies": pols}
    (folder / "summary.json").write_text(json.dumps(summary))


def _select_into(selection: Path, first_success: dict[str, int | None], base_seed: int) -> dict:
    sub = selection / SLUG
    _evaluation(sub, base_seed, first_success)
    doc = selection_document(sub, SCEN)
    (sub / "selection.json").write_text(json.dumps(doc))
    return doc


def test_the_suite_takes_the_pick_made_on_validation_not_the_best_on_its_own_episodes(
    tmp_path: Path,
) -> None:
    suite = tmp_path / "suite"
    # on the leaderboard's episodes ppo-b-s0 is the fastest learned run ...
    board_t = {"oracle": 2, "random": 9, "fim": 6, "ppo-a-s0": 5, "ppo-a-s1": 4, "ppo-b-s0": 3}
    _evaluation(suite / SLUG, LEADERBOARD_BASE_SEED, board_t)
    # ... on the validation episodes ppo-a-s1 is, and ppo-b-s0 never reaches 80 %
    doc = _select_into(
        tmp_path / "sel", {"ppo-a-s0": 5, "ppo-a-s1": 3, "ppo-b-s0": None}, VALIDATION_BASE_SEED
    )
    assert doc["picked"] == "ppo-a-s1"
    assert doc["base_seed"] == VALIDATION_BASE_SEED
    assert doc["runs"]["ppo-b-s0"]["t80_s"] == HORIZON + 1  # not reached: horizon + one epoch
    assert doc["runs"]["ppo-b-s0"]["t80_reached"] is False
    assert doc["methods"]["ppo-a"]["mean_t80_s"] == pytest.approx(4.0)
    assert doc["methods"]["ppo-a"]["std_t80_s"] == pytest.approx(math.sqrt(2.0))

    old = build_leaderboard(suite, [SCEN], samples=50)["scenarios"][SCEN]
    assert old["best_learned_vs_planner"]["learned"] == "ppo-b-s0"
    assert old["best_learned_vs_planner"]["picked_on"] == "leaderboard"
    assert old["methods"]["ppo-a"]["validation_mean_t80_s"] is None

    board = build_leaderboard(suite, [SCEN], samples=50, selection=tmp_path / "sel")
    sc = board["scenarios"][SCEN]
    cmp = sc["best_learned_vs_planner"]
    assert (cmp["learned"], cmp["planner"], cmp["learned_runs"]) == ("ppo-a-s1", "fim", 3)
    assert cmp["picked_on"] == "validation"
    assert (cmp["validation_base_seed"], cmp["validation_episodes"]) == (VALIDATION_BASE_SEED, 5)
    assert cmp["t80_learned_s"] == 4.0 and cmp["difference_s"] == 2.0  # its leaderboard T80
    a = sc["methods"]["ppo-a"]
    assert a["t80_s"] == {"ppo-a-s0": 5.0, "ppo-a-s1": 4.0}  # the leaderboard's, per seed
    assert a["mean_t80_s"] == pytest.approx(4.5)
    assert a["std_t80_s"] == pytest.approx(math.sqrt(0.5))
    assert a["validation_mean_t80_s"] == pytest.approx(4.0)
    assert sc["methods"]["ppo-b"]["validation_mean_t80_s"] == HORIZON + 1
    text = (suite / "README.md").read_text()
    assert "ppo-a-s1 (picked on validation)" in text
    assert "ppo-b-s0 (picked" not in text
    assert "| ppo-a | 2 | 5, 4 | 4.5 ± 0.7 | 4.0 ± 1.4 |" in text
    assert "| ppo-b | 1 | 3 | 3.0 | > 10 |" in text
    assert "validation episodes (base seed 2" in text
    # the overview (the project README's table) shows the pick, not the leaderboard's fastest
    rows = (suite / "overview.md").read_text().splitlines()
    assert len(rows) == 3 and rows[2].startswith(f"| {SCENARIOS[SCEN].title} |")
    cells = [c.strip() for c in rows[2].strip("|").split("|")]
    assert cells[2].endswith("`ppo-a-s1`") and cells[2].startswith("4 (")
    assert cells[3].startswith("6 (") and cells[3].endswith("`fim`")
    assert cells[6] == "2 [" + cells[6].split("[", 1)[1] and "(picked on validation)" in cells[6]
    assert "\n".join(rows) in text  # the suite README carries it too
    assert old["policies"]["ppo-b-s0"]["learned"] and not old["policies"]["fim"]["learned"]


def test_the_suite_refuses_a_selection_made_on_leaderboard_or_held_out_episodes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    runs = {"ppo-a-s0": 3, "ppo-a-s1": 4}
    sel = tmp_path / "sel"
    path = sel / SLUG / "selection.json"
    leaderboard = sorted(_seeds(LEADERBOARD_BASE_SEED, 5))
    # a selection made on the suite's own base seed (the default's, or another --seed)
    for made_on, suite_seed, what in (
        (LEADERBOARD_BASE_SEED, LEADERBOARD_BASE_SEED, "the leaderboard's"),
        (HELDOUT_BASE_SEED, LEADERBOARD_BASE_SEED, "the held-out's"),
        (5, 5, "the leaderboard's"),
    ):
        _select_into(sel, runs, made_on)
        with pytest.raises(ValueError, match=f"base seed {made_on}, {what}") as info:
            read_selection(sel, SCEN, base_seed=suite_seed, seeds=[], runs=runs)
        assert str(path) in str(info.value)
        (sel / SLUG).rename(tmp_path / f"made-on-{made_on}-{suite_seed}")
    # an honest one passes, and is refused when its episodes' seeds meet the leaderboard's
    _select_into(sel, runs, VALIDATION_BASE_SEED)
    doc = read_selection(sel, SCEN, base_seed=0, seeds=leaderboard, runs=runs)
    assert doc is not None and doc["picked"] == "ppo-a-s0"
    validation = sorted(_seeds(VALIDATION_BASE_SEED, 5))
    with pytest.raises(ValueError, match="seeds of leaderboard episodes"):
        read_selection(sel, SCEN, base_seed=0, seeds=[*leaderboard, validation[3]], runs=runs)
    # a pick among other runs than the leaderboard's is no pick of them
    with pytest.raises(ValueError, match="ppo-c-s0"):
        read_selection(sel, SCEN, base_seed=0, seeds=leaderboard, runs=[*runs, "ppo-c-s0"])
    harsh = "rigid_env/RSSSearchHarsh-v0"  # no pick of its own: None, the old comparison
    assert read_selection(sel, harsh, base_seed=0, seeds=[], runs=[]) is None

    # the suite refuses it before it writes a file (API and CLI: one line, exit 2)
    sub = sel / SLUG
    doc = json.loads((sub / "selection.json").read_text())
    (sub / "selection.json").write_text(json.dumps({**doc, "base_seed": 0}))
    out = tmp_path / "s"
    cfg = SuiteConfig(
        scenarios=(SCEN,), policies=("oracle", "random"), episodes=2, selection=str(sel)
    )
    with pytest.raises(ValueError, match="base seed 0"):
        run_suite(cfg, out, workers=1, progress=False)
    assert not out.exists()
    args = ["suite", "--scenario", SCEN, "--episodes", "2", "--selection", str(sel)]
    assert main([*args, "--out", str(out), *FAST]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(sub / "selection.json") in err[0] and "base seed 0" in err[0]
    assert not out.exists()


# ------------------------------------------------------------------ a real selection
def test_select_evaluates_the_runs_on_validation_episodes_and_picks_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # cheap planners stand in for trained runs (the models folder only has to exist)
    stand_ins = tuple(
        PolicySpec.parse(p)
        for p in ("ppo-rand-s0=random", "ppo-rand-s1=random", "ppo-straight-s0=straight")
    )
    monkeypatch.setattr(
        selection_mod, "model_policies", lambda models, sid: stand_ins if sid == SCEN else ()
    )
    models, out = tmp_path / "models", tmp_path / "sel"
    models.mkdir()
    base = ["select", "--models", str(models), "--out", str(out)]
    args = [*base, "--episodes", "4", *FAST]
    assert main(args) == 0
    printed = capsys.readouterr().out
    doc = json.loads((out / SLUG / "selection.json").read_text())
    assert f"{SCEN}: picked {doc['picked']}" in printed
    marker = json.loads((out / "select.json").read_text())
    assert marker["tool"] == "rigid-env select" and marker["scenarios"] == [SCEN]
    # the seed sets: the episodes that the pick was made on are the validation episodes
    with gzip.open(out / SLUG / "records.csv.gz", "rt", newline="") as f:
        used = {int(r["seed"]) for r in csv.DictReader(f)}
    assert used == _seeds(VALIDATION_BASE_SEED, 4)
    assert not used & _seeds(LEADERBOARD_BASE_SEED, 250)
    assert not used & _seeds(HELDOUT_BASE_SEED, 250)
    # the pick: the lowest validation T80 (ties: SR@60s, then the label), among every run
    runs = doc["runs"]
    assert set(runs) == {s.label for s in stand_ins}
    key = {p: (r["t80_s"], -(r["success_rate_60s"] or 0.0), p) for p, r in runs.items()}
    assert doc["picked"] == min(key, key=key.__getitem__)
    assert set(doc["methods"]) == {"ppo-rand", "ppo-straight"}
    rand = doc["methods"]["ppo-rand"]
    assert rand["runs"] == ["ppo-rand-s0", "ppo-rand-s1"]
    assert rand["mean_t80_s"] == pytest.approx(
        (runs["ppo-rand-s0"]["t80_s"] + runs["ppo-rand-s1"]["t80_s"]) / 2
    )
    assert doc["methods"]["ppo-straight"]["std_t80_s"] is None
    for r in runs.values():  # capped at the horizon plus one epoch, never None
        assert r["t80_s"] <= doc["t80_cap_s"] and r["episodes"] == 4 and r["failed_seeds"] == []
    # a second run needs --resume; --resume keeps the stored options and the pick
    assert main(args) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([*base, "--episodes", "3", "--resume", *FAST]) == 2  # fewer: refused
    assert "--episodes may add episodes" in capsys.readouterr().err
    assert main(["select", "--out", str(out), "--resume", *FAST]) == 0
    assert json.loads((out / SLUG / "selection.json").read_text()) == doc
    # more validation episodes on --resume: the stored ones stay, the added ones run, and the
    # picks are those of a selection made on all of them from the start
    with gzip.open(out / SLUG / "records.csv.gz", "rt", newline="") as f:
        before = [r for r in csv.DictReader(f)]
    assert main([*base, "--episodes", "7", "--resume", *FAST]) == 0
    grown = json.loads((out / SLUG / "selection.json").read_text())
    assert grown["episodes"] == 7 and all(r["episodes"] == 7 for r in grown["runs"].values())
    assert json.loads((out / "select.json").read_text())["episodes"] == 7
    with gzip.open(out / SLUG / "records.csv.gz", "rt", newline="") as f:
        after = [r for r in csv.DictReader(f)]
    assert [r for r in after if int(r["episode"]) < 4] == before
    fresh = tmp_path / "fresh"
    assert (
        main(["select", "--models", str(models), "--out", str(fresh), "--episodes", "7", *FAST])
        == 0
    )
    assert json.loads((fresh / SLUG / "selection.json").read_text()) == grown
    # the suite and evaluate do not write into a selection's folder
    assert main(["suite", "--out", str(out), "--scenario", SCEN, "--episodes", "1", *FAST]) == 2
    assert "rigid-env select" in capsys.readouterr().err


def test_suite_resume_may_add_a_selection_and_nothing_else(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, sel = tmp_path / "s", tmp_path / "sel"
    sel.mkdir()  # a selection without a pick for this scenario: the old comparison
    cfg = SuiteConfig(scenarios=(SCEN,), policies=("oracle", "random"), episodes=2)
    run_suite(cfg, out, workers=1, progress=False)
    assert json.loads((out / "suite.json").read_text())["selection"] is None
    resume = ["suite", "--resume", "--out", str(out), *FAST]
    # fewer episodes (more may be added: tests/test_suite.py)
    assert main([*resume, "--selection", str(sel), "--episodes", "1"]) == 2
    assert "--episodes may add episodes" in capsys.readouterr().err
    assert main([*resume, "--selection", str(sel)]) == 0
    doc = json.loads((out / "suite.json").read_text())
    assert doc["selection"] == str(sel) and doc["episodes"] == 2
    assert main([*resume, "--selection", str(tmp_path / "none")]) == 3  # checked like --models
    assert "--selection" in capsys.readouterr().err


def test_suite_and_select_resume_may_add_a_scenario_and_not_drop_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A scenario registered since: ``--resume --scenario`` (the stored ones and the new one)
    starts its evaluation and keeps every stored episode; a stored scenario left out is refused."""
    harsh = "rigid_env/RSSSearchHarsh-v0"
    out = tmp_path / "s"
    run_suite(
        SuiteConfig(scenarios=(SCEN,), policies=("oracle", "random"), episodes=2),
        out,
        workers=1,
        progress=False,
    )
    with gzip.open(out / SLUG / "records.csv.gz", "rt", newline="") as f:
        before = [r for r in csv.DictReader(f)]
    resume = ["suite", "--resume", "--out", str(out), *FAST]
    assert main([*resume, "--scenario", harsh]) == 2  # the stored one left out
    assert f"['{SCEN}']" in capsys.readouterr().err
    assert main([*resume, "--scenario", SCEN, "--scenario", harsh]) == 0
    assert json.loads((out / "suite.json").read_text())["scenarios"] == [SCEN, harsh]
    with gzip.open(out / SLUG / "records.csv.gz", "rt", newline="") as f:
        assert [r for r in csv.DictReader(f)] == before  # no stored episode ran again
    board = json.loads((out / "leaderboard.json").read_text())["scenarios"]
    assert list(board) == [SCEN, harsh] and board[harsh]["episodes"] == 2
    assert main(resume) == 0  # a bare --resume: both, nothing to run
    # select: the same rule
    stand_ins = (PolicySpec.parse("ppo-rand-s0=random"), PolicySpec.parse("ppo-rand-s1=random"))
    monkeypatch.setattr(selection_mod, "model_policies", lambda models, sid: stand_ins)
    models, sel = tmp_path / "models", tmp_path / "sel"
    models.mkdir()
    base = ["select", "--models", str(models), "--out", str(sel), "--episodes", "2", *FAST]
    assert main([*base, "--scenario", SCEN]) == 0
    doc = json.loads((sel / SLUG / "selection.json").read_text())
    again = ["select", "--out", str(sel), "--resume", *FAST]
    assert main([*again, "--scenario", harsh]) == 2
    assert "not drop them" in capsys.readouterr().err
    assert main([*again, "--scenario", SCEN, "--scenario", harsh]) == 0
    assert json.loads((sel / "select.json").read_text())["scenarios"] == [SCEN, harsh]
    assert json.loads((sel / SLUG / "selection.json").read_text()) == doc
    assert json.loads((sel / scenario_slug(harsh) / "selection.json").read_text())["picked"]


# ------------------------------------------------------------------ handoff variants
def _two_search_runs(models: Path) -> None:
    """Two committed search-task runs, copied (config and model) into ``models``."""
    import shutil

    src = Path(__file__).resolve().parents[1] / "results/suite/models" / SLUG
    for run in ("central-sparse-s0", "central-fim-s0"):
        (models / SLUG / run).mkdir(parents=True)
        for name in ("config.json", "model.zip"):
            shutil.copy(src / run / name, models / SLUG / run / name)


def test_select_handoff_adds_the_picks_variants_and_the_suite_evaluates_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("stable_baselines3")
    models, out, suite = tmp_path / "models", tmp_path / "sel", tmp_path / "suite"
    _two_search_runs(models)
    base = ["select", "--models", str(models), "--out", str(out), "--scenario", SCEN]
    assert main([*base, "--episodes", "3", *FAST]) == 0
    plain = json.loads((out / SLUG / "selection.json").read_text())
    assert plain["handoff"] == [] and plain["picked"] == plain["picked_run"]
    assert set(plain["runs"]) == {"ppo-central-sparse-s0", "ppo-central-fim-s0"}
    records = (out / SLUG / "records.csv.gz").read_bytes()
    with gzip.open(out / SLUG / "records.csv.gz", "rt", newline="") as f:
        before = [r for r in csv.DictReader(f)]

    # --resume may add a planner: only the pick's variant runs, on the same validation episodes
    resume = ["select", "--out", str(out), "--resume", *FAST]
    assert main([*resume, "--handoff", "fim"]) == 0
    assert "+fim" in capsys.readouterr().out
    doc = json.loads((out / SLUG / "selection.json").read_text())
    variant = f"{plain['picked_run']}+fim"
    assert doc["picked_run"] == plain["picked_run"] and doc["handoff"] == ["fim"]
    assert set(doc["runs"]) == {*plain["runs"], variant}
    assert doc["runs"][variant]["of"] == plain["picked_run"]
    assert doc["runs"][variant]["handoff"] == "fim"
    assert doc["runs"][plain["picked_run"]]["handoff"] is None
    assert doc["methods"][method_of(variant)]["runs"] == [variant]
    key = {p: (r["t80_s"], -(r["success_rate_60s"] or 0.0), p) for p, r in doc["runs"].items()}
    assert doc["picked"] == min(key, key=key.__getitem__)  # among the runs and the variant
    with gzip.open(out / SLUG / "records.csv.gz", "rt", newline="") as f:
        after = [r for r in csv.DictReader(f)]
    assert [r for r in after if r["policy"] != variant] == before  # no stored episode moved
    assert {int(r["seed"]) for r in after if r["policy"] == variant} == _seeds(
        VALIDATION_BASE_SEED, 3
    )
    assert records != (out / SLUG / "records.csv.gz").read_bytes()
    assert json.loads((out / "select.json").read_text())["handoff"] == ["fim"]
    # resumed again without --handoff: the stored planners, nothing new to run
    assert main(resume) == 0
    assert json.loads((out / SLUG / "selection.json").read_text()) == doc
    # a planner dropped or unknown is refused, naming it
    assert main([*resume, "--handoff", "rsv"]) == 2
    assert "['fim']" in capsys.readouterr().err
    assert main([*resume, "--handoff", "fim", "--handoff", "fimm"]) == 2
    assert "'fimm'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="list of planner names"):
        SelectionConfig(models="m", handoff="fim")  # type: ignore[arg-type]

    # the suite evaluates the variant beside the runs and compares the pick; a suite resumed
    # with the selection appends the variant (only its episodes run)
    cfg = SuiteConfig(
        scenarios=(SCEN,), policies=("oracle", "random"), models=str(models), episodes=2
    )
    run_suite(cfg, suite, workers=1, progress=False)
    with gzip.open(suite / SLUG / "records.csv.gz", "rt", newline="") as f:
        before = [r for r in csv.DictReader(f)]
    assert variant not in {r["policy"] for r in before}
    assert main(["suite", "--resume", "--out", str(suite), "--selection", str(out), *FAST]) == 0
    with gzip.open(suite / SLUG / "records.csv.gz", "rt", newline="") as f:
        after = [r for r in csv.DictReader(f)]
    assert [r for r in after if r["policy"] != variant] == before
    assert {int(r["episode"]) for r in after if r["policy"] == variant} == {0, 1}
    board = json.loads((suite / "leaderboard.json").read_text())["scenarios"][SCEN]
    assert variant in board["policies"] and board["policies"][variant]["learned"]
    assert board["best_learned_vs_planner"]["learned"] == doc["picked"]
    assert board["best_learned_vs_planner"]["learned_runs"] == 3
    stored = json.loads((suite / SLUG / "config.json").read_text())["experiment"]["policies"]
    opts = {p["label"]: p["options"] for p in stored}
    assert opts[variant]["handoff"] == "fim" and "handoff" not in opts[plain["picked_run"]]


def test_select_passes_the_backend_on(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict = {}

    def fake(config: SelectionConfig, out: str, **kw: object) -> dict:
        seen.update(config=config, **kw)
        return {}

    monkeypatch.setattr(selection_mod, "run_selection", fake)
    args = ["select", "--models", str(tmp_path), "--out", str(tmp_path / "o"), "--no-progress"]
    assert main([*args, "--backend", "ray", "--ray-address", "auto", "--handoff", "fim"]) == 0
    assert (seen["backend"], seen["ray_address"]) == ("ray", "auto")
    assert seen["config"].handoff == ("fim",)
    with pytest.raises(SystemExit):  # argparse names the choices
        main([*args, "--backend", "dask"])


def test_the_committed_leaderboards_learned_entries_were_picked_on_validation() -> None:
    """results/suite: each scenario's learned entry is its committed selection's pick, made on
    validation episodes none of which is a leaderboard episode, among exactly its learned runs
    (handoff variants included)."""
    root = Path(__file__).resolve().parents[1] / "results" / "suite"
    board = json.loads((root / "leaderboard.json").read_text())
    suite = json.loads((root / "suite.json").read_text())
    assert suite["selection"] == "results/suite/selection"
    for sid, sc in board["scenarios"].items():
        learned = sorted(k for k, v in sc["policies"].items() if v["learned"])
        if not learned:
            continue
        seeds = _seeds(suite["base_seed"], suite["episodes"])
        doc = read_selection(root / "selection", sid, base_seed=0, seeds=seeds, runs=learned)
        assert doc is not None, sid
        assert doc["base_seed"] == VALIDATION_BASE_SEED
        cmp = sc["best_learned_vs_planner"]
        assert (cmp["learned"], cmp["picked_on"]) == (doc["picked"], "validation"), sid
        for label, run in doc["runs"].items():  # a variant is of the run picked among the runs
            if run["handoff"] is not None:
                assert run["of"] in doc["runs"] and label == f"{run['of']}+{run['handoff']}"
