"""``rigid-env suite``: per-scenario evaluations, the leaderboard, resume without loss."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import rigid_env.evaluation.suite as suite_mod
from rigid_env.cli import main
from rigid_env.evaluation.suite import SuiteConfig, run_suite

SCEN = ("rigid_env/RSSSearch-v0", "rigid_env/RSSSearchSeparated-v0")
POLICIES = ("oracle", "random", "straight", "fim")


def _config(**kw: object) -> SuiteConfig:
    opts: dict[str, object] = {
        "scenarios": SCEN,
        "policies": POLICIES,
        "episodes": 4,
        "bootstrap_samples": 50,
        **kw,
    }
    return SuiteConfig(**opts)  # type: ignore[arg-type]


def _stable(board: dict) -> dict:
    """The leaderboard without wall-clock figures (decision times differ between runs)."""
    out = {}
    for sid, sc in board["scenarios"].items():
        out[sid] = {
            p: {k: v for k, v in row.items() if "decision" not in k}
            for p, row in sc["policies"].items()
        }
    return out


def test_suite_writes_a_leaderboard_with_the_score_anchors(tmp_path: Path) -> None:
    board = run_suite(_config(), tmp_path, workers=1, progress=False)
    for name in ("leaderboard.json", "README.md", "scores.png", "suite.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert json.loads((tmp_path / "leaderboard.json").read_text()) == board
    for sid in SCEN:
        sc = board["scenarios"][sid]
        assert set(sc["policies"]) == set(POLICIES)
        assert (tmp_path / sid.split("/")[-1] / "summary.json").exists()
        if sc["t80_random_s"] > sc["t80_oracle_s"]:  # the score is defined
            assert sc["policies"]["oracle"]["score"] == pytest.approx(1.0)
            assert sc["policies"]["random"]["score"] == pytest.approx(0.0)
    text = (tmp_path / "README.md").read_text()
    assert "cheating reference" in text and "rigid_env/RSSSearch-v0" in text
    # no learned policy here: no best-learned-against-planner comparison
    assert all(sc["best_learned_vs_planner"] is None for sc in board["scenarios"].values())
    assert "Best learned run" not in text
    # the headroom needs no learned policy: the best planner against the oracle
    for sc in board["scenarios"].values():
        room = sc["oracle_vs_planner"]
        t = {p: row["t80_s"] for p, row in sc["policies"].items() if p != "oracle"}
        assert room["planner"] in t and room["t80_oracle_s"] == sc["t80_oracle_s"]
        lo, hi = room["difference_ci_s"]
        assert lo <= room["difference_s"] <= hi
    assert "Headroom: `" in text
    overview = (tmp_path / "overview.md").read_text().splitlines()
    assert overview[0].endswith("| planner minus oracle [s] |")
    assert all(row.count("|") == overview[0].count("|") for row in overview)


def test_suite_resumes_without_loss_or_duplicates(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    whole = run_suite(_config(), tmp_path / "whole", workers=1, progress=False)
    real = suite_mod.run_evaluation
    calls = []

    def interrupted(config, out, **kw):  # type: ignore[no-untyped-def]
        calls.append(out)
        if len(calls) == 2:  # killed during the second scenario
            raise KeyboardInterrupt
        return real(config, out, **kw)

    monkeypatch.setattr(suite_mod, "run_evaluation", interrupted)
    part = tmp_path / "part"
    with pytest.raises(KeyboardInterrupt):
        run_suite(_config(), part, workers=1, progress=False)
    monkeypatch.setattr(suite_mod, "run_evaluation", real)
    with pytest.raises(FileExistsError, match="--resume"):
        run_suite(_config(), part, workers=1, progress=False)
    again = run_suite(_config(), part, workers=1, progress=False, resume=True)
    assert _stable(again) == _stable(whole)
    for sid in SCEN:
        slug = sid.split("/")[-1]
        rows = (part / slug / "episodes.csv").read_text().splitlines()
        assert len(rows) == 1 + len(POLICIES) * 4  # no episode lost or run twice


def test_suite_resume_adds_episodes_and_runs_only_them(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--resume --episodes`` more: the stored episodes are kept (episode e's seed does not
    depend on the number), only the added ones run, and the board is a fresh run's."""
    from rigid_env.evaluation.suite import resume_config

    one = (SCEN[0],)
    fresh = run_suite(
        _config(scenarios=one, episodes=6), tmp_path / "fresh", workers=1, progress=False
    )
    out = tmp_path / "grown"
    run_suite(_config(scenarios=one), out, workers=1, progress=False)  # 4 episodes
    slug = SCEN[0].split("/")[-1]
    stored = out / slug / "episodes"
    before = {f.relative_to(stored): f.read_bytes() for f in stored.rglob("*") if f.is_file()}
    assert len(before) >= len(POLICIES) * 4
    cfg = resume_config(out, episodes=6)
    assert cfg.episodes == 6
    grown = run_suite(cfg, out, workers=1, progress=False, resume=True)
    assert _stable(grown) == _stable(fresh)
    rows = (out / slug / "episodes.csv").read_text().splitlines()
    assert len(rows) == 1 + len(POLICIES) * 6  # the 4 kept, 2 added, none twice
    after = {f.relative_to(stored): f.read_bytes() for f in stored.rglob("*") if f.is_file()}
    assert len(after) == len(POLICIES) * 6
    assert all(after[name] == data for name, data in before.items())
    # fewer episodes would orphan the stored ones beyond: refused, naming both numbers
    with pytest.raises(ValueError, match=r"--episodes may add episodes.*got 3"):
        resume_config(out, episodes=3)
    with pytest.raises(ValueError, match="episodes"):
        run_suite(_config(scenarios=one, episodes=3), out, workers=1, progress=False, resume=True)


def test_suite_refuses_bad_configs() -> None:
    with pytest.raises(ValueError, match="scenarios"):
        SuiteConfig(scenarios=("rigid_env/Nope-v0",))
    with pytest.raises(ValueError, match="oracle"):
        SuiteConfig(policies=("random", "fim"))
    with pytest.raises(ValueError, match="episodes"):
        SuiteConfig(episodes=0)


def test_suite_finds_trained_models(tmp_path: Path) -> None:
    run = tmp_path / "models" / "RSSSearch-v0" / "central-sparse-s0"
    run.mkdir(parents=True)
    (run / "model.zip").write_bytes(b"")
    cfg = SuiteConfig(models=str(tmp_path / "models"))
    labels = [p.label for p in cfg.scenario_policies("rigid_env/RSSSearch-v0")]
    assert labels[-1] == "ppo-central-sparse-s0"
    assert "ppo-central-sparse-s0" not in [
        p.label for p in cfg.scenario_policies("rigid_env/RSSSearchHarsh-v0")
    ]


def test_cli_suite(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s"
    args = ["suite", "--out", str(out), "--scenario", SCEN[0], "--episodes", "2"]
    assert main([*args, "--workers", "1", "--no-progress"]) == 0
    assert "oracle (cheating reference)" in capsys.readouterr().out
    assert main([*args, "--workers", "1", "--no-progress"]) == 2  # a second run needs --resume


def test_best_learned_against_the_best_planner_is_a_paired_difference() -> None:
    import numpy as np

    from rigid_env.evaluation.suite import best_learned_vs_planner

    rng = np.random.default_rng(0)
    t = {"oracle": 30.0, "random": 70.0, "fim": 55.0, "rsv": 60.0, "ppo-a": 45.0, "ppo-b": 45.0}
    shared = rng.normal(0.0, 5.0, size=400)  # the same episodes move every policy alike
    boot = {p: v + shared + rng.normal(0.0, 1.0, size=400) for p, v in t.items()}
    r = best_learned_vs_planner(t, boot, {"ppo-a", "ppo-b"}, {"ppo-a": 0.8, "ppo-b": 0.9})
    assert r is not None
    assert (r["learned"], r["planner"], r["learned_runs"]) == ("ppo-b", "fim", 2)  # tie: SR@60
    assert r["difference_s"] == 10.0
    lo, hi = r["difference_ci_s"]
    # pairing cancels the shared part: the interval is that of the 1 s noise, not of the 5 s
    assert 10.0 - 4.0 < lo < 10.0 < hi < 10.0 + 4.0
    # the oracle is never the planner, and without a learned policy there is no comparison
    assert best_learned_vs_planner({"oracle": 1.0, "fim": 2.0}, boot, set(), {}) is None
    assert best_learned_vs_planner({"oracle": 1.0, "ppo-a": 2.0}, boot, {"ppo-a"}, {}) is None


def test_the_headroom_is_the_best_planner_against_the_oracle_paired() -> None:
    import numpy as np

    from rigid_env.evaluation.suite import _PairedBootstrap, oracle_vs_planner

    rng = np.random.default_rng(1)
    n, epochs = 200, 20
    # success traces per episode: the step at which each policy's estimate gets within 50 m,
    # the oracle 2 epochs ahead of fim on every episode plus a shared episode difficulty
    start = rng.integers(3, 12, size=n)
    steps = {"oracle": start, "fim": start + 2, "random": start + 6, "ppo-a": start}
    traces = {
        p: {(e, 100 + e): (np.arange(epochs) >= s[e]).astype(np.float64) for e in range(n)}
        for p, s in steps.items()
    }
    boot = _PairedBootstrap(traces, 5.0, 105.0, 300, np.random.default_rng(0))
    t = {p: boot.point(p, tuple(traces[p])) for p in steps}
    have = {p: list(traces[p]) for p in steps}
    room = oracle_vs_planner(t, {"ppo-a"}, {}, boot, have)
    assert room is not None
    # the learned run (as fast as the oracle) is not a planner, random is slower than fim
    assert room["planner"] == "fim"
    assert room["difference_s"] == pytest.approx(10.0)  # 2 epochs of 5 s
    assert room["difference_ci_s"] == pytest.approx([10.0, 10.0])  # paired: no spread
    # without the oracle or without a planner there is no headroom
    assert oracle_vs_planner({"fim": 1.0}, set(), {}, boot, have) is None
    assert oracle_vs_planner({"oracle": 1.0, "ppo-a": 1.0}, {"ppo-a"}, {}, boot, have) is None


def test_the_readme_shows_the_committed_leaderboards_overview() -> None:
    """The project README's suite table is results/suite/overview.md, spliced in by
    `bash results/suite/make.sh readme`, and that file is the committed leaderboard's."""
    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text()
    shown = readme.split("<!-- suite-overview:begin -->", 1)[1]
    shown = shown.split("<!-- suite-overview:end -->", 1)[0].strip()
    overview = (root / "results" / "suite" / suite_mod.OVERVIEW_FILE).read_text().strip()
    assert shown == overview
    board = json.loads((root / "results" / "suite" / "leaderboard.json").read_text())
    assert suite_mod.overview_table(board).strip() == overview
    assert len(overview.splitlines()) == 2 + len(board["scenarios"])
