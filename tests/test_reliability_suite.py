"""Issue 22, the suite and evaluate rows: failed episodes, --force across tools, --resume of
stored options and foreign folders, the model folders' names, upper bounds, Ray, the score."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from rigid_env.cli import main
from rigid_env.evaluation import COLUMNS, PolicySpec, episode_seed
from rigid_env.evaluation.suite import SuiteConfig, _scenario_board, run_suite

ROOT = Path(__file__).resolve().parents[1]
SCEN = "rigid_env/RSSSearch-v0"
FAST = ["--workers", "1", "--no-progress"]
TINY_EVAL = ["--episodes", "2", "--horizon-epochs", "5", "--timing-episodes", "0"]
TINY_EVAL += ["--bootstrap-samples", "20", *FAST]
BAD_EPISODES = (0, 1, 2, 4)
FAST_API: dict[str, Any] = {"workers": 1, "progress": False}

HELPERS = '''
from pathlib import Path
from typing import Any

from rigid_env.baselines.simple import StraightPolicy

BAD_SEEDS = {bad_seeds}


class Failing(StraightPolicy):
    """Straight, but raises in the episodes whose seeds are BAD_SEEDS."""

    name = "failing"

    def reset(self, seed=None):
        if seed in BAD_SEEDS:
            raise RuntimeError("injected failure")
        super().reset(seed)


def make(path):
    """A factory with a side effect: it writes ``path`` (a stand-in for os.system)."""
    Path(path).write_text("ran")
    return StraightPolicy()
'''


@pytest.fixture
def helpers(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    d = tmp_path / "helpers"
    d.mkdir()
    bad = {episode_seed(0, e) for e in BAD_EPISODES}
    (d / "suitehelpers.py").write_text(HELPERS.format(bad_seeds=bad))
    monkeypatch.syspath_prepend(str(d))
    old = os.environ.get("PYTHONPATH")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(d), str(ROOT), old])))
    sys.modules.pop("suitehelpers", None)
    return "suitehelpers"


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


# ------------------------------------------------------------------ row 3: failed episodes
def test_suite_pairs_episodes_by_seed_and_names_the_failed_ones(
    tmp_path: Path, helpers: str
) -> None:
    kw = {"scenarios": (SCEN,), "episodes": 6, "bootstrap_samples": 200}
    base = ("oracle", "random", "straight")
    clean = run_suite(SuiteConfig(policies=base, **kw), tmp_path / "clean", **FAST_API)  # type: ignore[arg-type]
    cfg = SuiteConfig(policies=(*base, f"bad={helpers}.Failing"), **kw)  # type: ignore[arg-type]
    board = run_suite(cfg, tmp_path / "failing", **FAST_API)
    sc, ref = board["scenarios"][SCEN], clean["scenarios"][SCEN]
    # the complete policies keep every episode: the same numbers as without the failing one
    for p in base:
        assert sc["policies"][p]["score"] == ref["policies"][p]["score"], p
        assert sc["policies"][p]["score_ci"] == ref["policies"][p]["score_ci"], p
        assert sc["policies"][p]["failed_seeds"] == []
    bad = sc["policies"]["bad"]
    assert bad["episodes"] == 2
    assert sorted(bad["failed_seeds"]) == sorted(episode_seed(0, e) for e in BAD_EPISODES)
    assert [f["episode"] for f in board["failed_episodes"]] == list(BAD_EPISODES)
    text = (tmp_path / "failing" / "README.md").read_text()
    assert "bad (4 episodes failed)" in text and str(episode_seed(0, 4)) in text


def test_cli_suite_with_failed_episodes_exits_1_naming_the_seeds(
    tmp_path: Path, helpers: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s"
    args = ["suite", "--scenario", SCEN, "--episodes", "2", "--policy", f"bad={helpers}.Failing"]
    assert main([*args, "--out", str(out), *FAST]) == 1
    err = capsys.readouterr().err
    for e in (0, 1):
        assert f"seed {episode_seed(0, e)}" in err
    assert "episode(s) failed" in err


# ------------------------------------------------------------------ row 21: the score
def _synthetic_scenario(folder: Path, traces: dict[str, Any]) -> None:
    """A scenario folder with the given success traces per policy: a list (one per episode) or
    a dict {episode: trace} (the missing episodes failed); episode e has the seed 100 + e."""
    from rigid_env.evaluation.store import _write_csv

    rows = []
    for pol, eps in traces.items():
        for e, trace in eps.items() if isinstance(eps, dict) else enumerate(eps):
            for t, ok in enumerate(trace):
                r = dict.fromkeys(COLUMNS, None)
                r.update(policy=pol, episode=e, seed=100 + e, epoch=t, time_s=float(t), success=ok)
                rows.append([r[c] for c in COLUMNS])
    folder.mkdir(parents=True)
    _write_csv(folder / "records.csv.gz", COLUMNS, rows)
    none = dict.fromkeys(
        ["t80_s", "t80_ci_s", "final_rmse_m", "final_rmse_ci_m", "mean_decision_time_s"]
    )
    pols = {p: {"name": p, **none, "mean_decision_time_ci_s": None} for p in traces}
    summary = {"horizon_s": 3.0, "episodes_per_policy": 8, "policies": pols}
    (folder / "summary.json").write_text(json.dumps(summary))


def test_score_shows_its_interval_only_with_its_point(tmp_path: Path) -> None:
    fast, late = [0, 1, 1, 1], [0, 0, 0, 1]
    # on all 4 episodes random ties the oracle (both reach 80 % at 3 s): the score is
    # undefined, though many resamples (those without episode 3) define it
    _synthetic_scenario(
        tmp_path / "tie",
        {"oracle": [fast, fast, fast, late], "random": [late] * 4, "x": [fast] * 4},
    )
    board = _scenario_board(tmp_path / "tie", samples=200)
    for p, row in board["policies"].items():
        assert row["score"] is None and row["score_ci"] == [None, None], p
        assert "undefined" in row["score_note"]
    # a clear case: both
    _synthetic_scenario(
        tmp_path / "clear", {"oracle": [fast] * 4, "random": [late] * 4, "x": [fast] * 4}
    )
    board = _scenario_board(tmp_path / "clear", samples=200)
    assert board["policies"]["x"]["score"] == 1.0
    assert board["policies"]["x"]["score_ci"] == [1.0, 1.0]


def test_bootstrap_pairs_by_seed_when_a_policy_failed_episodes(tmp_path: Path) -> None:
    o, r = [0, 1, 1, 1], [0, 0, 0, 1]
    m = [0, 0, 1, 1]
    mixed = [o, o, o, o, m, m, o, m]  # its first 4 episodes are not like its last 4
    base = {"oracle": [o] * 8, "random": [r] * 8, "straight": mixed}
    kept = (3, 5, 6, 7)
    _synthetic_scenario(tmp_path / "clean", base)
    _synthetic_scenario(tmp_path / "failing", {**base, "bad": {e: [0, 0, 0, 1] for e in kept}})
    clean = _scenario_board(tmp_path / "clean", samples=300)["policies"]
    board = _scenario_board(tmp_path / "failing", samples=300)
    row = board["policies"]["straight"]
    assert row["score"] is not None and row["score_ci"][0] < row["score_ci"][1]
    # straight keeps all 8 episodes: the numbers of the run without the failing policy
    assert (row["score"], row["score_ci"]) == (
        clean["straight"]["score"],
        clean["straight"]["score_ci"],
    )
    # the failing policy's score pairs its 4 episodes with those of random and the oracle:
    # it reaches 80 % at 3 s like random, the oracle at 1 s: a score of 0
    bad = board["policies"]["bad"]
    assert bad["failed_seeds"] == [100, 101, 102, 104] and bad["episodes"] == 4
    assert bad["score"] == pytest.approx((3.0 - 3.0) / (3.0 - 1.0))
    assert [f["episode"] for f in board["failed_episodes"]] == [0, 1, 2, 4]


# ------------------------------------------------------------------ row 4: --force across tools
def _train_folder(path: Path) -> Path:
    """A training run's folder as ``rigid-env train`` writes it (before the "tool" entry)."""
    path.mkdir(parents=True)
    doc = {"train": {"mode": "central"}, "scenario": {}, "estimator": {}, "reward": {}}
    (path / "config.json").write_text(json.dumps(doc))
    (path / "model.zip").write_bytes(b"PK")
    return path


def _eval_folder(path: Path) -> Path:
    path.mkdir(parents=True)
    (path / "config.json").write_text(json.dumps({"experiment": {}, "seeds": [1]}))
    (path / "records.csv.gz").write_bytes(b"")
    return path


def test_evaluate_force_refuses_a_train_run_and_a_suite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for folder, tool in (
        (_train_folder(tmp_path / "run"), "rigid-env train"),
        (tmp_path / "suite", "rigid-env suite"),
    ):
        if tool.endswith("suite"):
            folder.mkdir()
            (folder / "suite.json").write_text(json.dumps({"scenarios": [SCEN]}))
        before = _tree(folder)
        for flag in ("--force", "--resume"):
            rc = main(["evaluate", "--policy", "straight", *TINY_EVAL, "--out", str(folder), flag])
            assert rc == 2, (folder, flag)
            err = capsys.readouterr().err.strip()
            assert len(err.splitlines()) == 1 and str(folder) in err and tool in err
        assert _tree(folder) == before


def test_train_force_refuses_an_evaluation_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("stable_baselines3")
    folder = _eval_folder(tmp_path / "ev")
    before = _tree(folder)
    args = ["train", "--out", str(folder), "--timesteps", "64", "--n-steps", "32"]
    args += ["--batch-size", "32", "--n-envs", "1", "--no-progress"]
    for argv in ([*args, "--force"], ["train", "--out", str(folder), "--resume"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and str(folder) in err and "rigid-env evaluate" in err
    assert _tree(folder) == before


def test_suite_force_refuses_an_evaluation_a_train_run_and_a_users_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    user = tmp_path / "mine"
    user.mkdir()
    (user / "README.md").write_text("my notes")
    folders = {
        _eval_folder(tmp_path / "ev"): "rigid-env evaluate",
        _train_folder(tmp_path / "run"): "rigid-env train",
        user: "did not write",  # row 10
    }
    for folder, what in folders.items():
        before = _tree(folder)
        for flags in ([], ["--force"]):
            args = ["suite", "--scenario", SCEN, "--episodes", "2", "--out", str(folder)]
            assert main([*args, *flags, *FAST]) == 2, (folder, flags)
            err = capsys.readouterr().err.strip()
            assert len(err.splitlines()) == 1 and str(folder) in err and what in err
        assert _tree(folder) == before


# ------------------------------------------------------------------ row 8: stored factories
def test_evaluate_resume_runs_no_factory_named_only_by_a_stored_config(
    tmp_path: Path, helpers: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out, marker = tmp_path / "shared", tmp_path / "marker"
    assert main(["evaluate", "--policy", "straight", *TINY_EVAL, "--out", str(out)]) == 0
    cfg = json.loads((out / "config.json").read_text())
    cfg["experiment"]["policies"][0].update(
        name=f"{helpers}.make", options={"path": str(marker)}, timing_options={"path": str(marker)}
    )
    (out / "config.json").write_text(json.dumps(cfg))
    capsys.readouterr()
    for extra in ([], ["--episodes", "2"]):  # bare, and with a stored option repeated
        assert main(["evaluate", "--resume", "--out", str(out), *extra, *FAST]) == 2
        err = capsys.readouterr().err
        assert f"{helpers}.make" in err and "--policy" in err
        assert not marker.exists()
    # named again on the command line: the user's choice; the other options are the stored ones
    spec = f"straight={helpers}.make:path={marker}"
    assert main(["evaluate", "--resume", "--out", str(out), "--policy", spec, *FAST]) == 0
    assert marker.read_text() == "ran"


def test_evaluate_resume_takes_the_stored_options_and_refuses_changed_ones(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "e"
    assert main(["evaluate", "--policy", "straight", *TINY_EVAL, "--out", str(out)]) == 0
    assert main(["evaluate", "--resume", "--out", str(out), "--episodes", "2", *FAST]) == 0
    assert main(["evaluate", "--resume", "--out", str(out), "--horizon-epochs", "6", *FAST]) == 2
    assert "horizon_epochs" in capsys.readouterr().err


# ------------------------------------------------------------------ rows 9 and 22: suite --resume
def test_suite_refused_start_leaves_nothing_and_resume_keeps_the_stored_options(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s"
    args = ["suite", "--scenario", SCEN, "--episodes", "2", "--out", str(out), *FAST]
    assert main([*args, "--policy", "nope.nothing"]) == 2  # row 22
    assert "nope" in capsys.readouterr().err
    assert not out.exists()
    assert main(args) == 0
    stored = (out / "suite.json").read_bytes()
    # a bare --resume continues the stored suite (one scenario, 2 episodes)
    assert main(["suite", "--resume", "--out", str(out), *FAST]) == 0
    now = (out / "suite.json").read_bytes()
    doc = json.loads(now)
    assert doc["scenarios"] == [SCEN] and doc["episodes"] == 2
    assert doc["policies"] == json.loads(stored)["policies"]
    assert not (out / "RSSSearchHarsh-v0").exists()
    # changed options: refused, naming them; nothing rewritten (more episodes may be added,
    # fewer not: tests/test_suite.py)
    for flags, name in (
        (["--episodes", "1"], "--episodes"),
        (["--scenario", "rigid_env/RSSSearchHarsh-v0"], "--scenario"),
        (["--seed", "1"], "--seed"),
        (["--policy", "fim2=fim"], "--policy"),
    ):
        assert main(["suite", "--resume", "--out", str(out), *flags, *FAST]) == 2
        assert name in capsys.readouterr().err
        assert (out / "suite.json").read_bytes() == now
    # a typo in --out: nothing to resume, and nothing created
    typo = tmp_path / "sutie"
    assert main(["suite", "--resume", "--out", str(typo), *FAST]) == 2
    assert "nothing to resume" in capsys.readouterr().err
    assert not typo.exists()


def test_evaluate_refused_start_leaves_no_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "e"
    assert main(["evaluate", "--policy", "nope", *TINY_EVAL, "--out", str(out)]) == 2
    assert not out.exists()


# ------------------------------------------------------------------ row 12: --models
def test_models_in_folders_with_separator_names(tmp_path: Path) -> None:
    names = ["lr=3e-4", "a,b", "v1:final"]
    for name in names:
        run = tmp_path / "models" / "RSSSearch-v0" / name
        run.mkdir(parents=True)
        (run / "model.zip").write_bytes(b"")
    specs = SuiteConfig(models=str(tmp_path / "models")).scenario_policies(SCEN)
    got = {s.label: dict(s.options) for s in specs if s.name == "ppo"}
    assert got == {
        f"ppo-{n}": {"path": str(tmp_path / "models" / "RSSSearch-v0" / n / "model.zip")}
        for n in names
    }
    # evaluate's short form ppo:<model.zip> takes such a path too
    path = str(tmp_path / "models" / "RSSSearch-v0" / "lr=3e-4" / "model.zip")
    assert dict(PolicySpec.parse(f"ppo:{path}").options) == {"path": path}
    path = str(tmp_path / "models" / "RSSSearch-v0" / "a,b" / "model.zip")
    assert dict(PolicySpec.parse(f"m=ppo:{path}").options) == {"path": path}


def test_missing_models_folder_is_exit_3_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, missing = tmp_path / "s", tmp_path / "no-models"
    args = ["suite", "--scenario", SCEN, "--episodes", "2", "--models", str(missing)]
    assert main([*args, "--out", str(out), *FAST]) == 3
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(missing) in err
    assert not out.exists()


# ------------------------------------------------------------------ row 17: bounds
@pytest.mark.parametrize(
    ("command", "flags", "name"),
    [
        ("evaluate", ["--episodes", str(10**12)], "episodes"),
        ("evaluate", ["--episodes", "900000", "--bootstrap-samples", "100"], "horizon_epochs"),
        ("evaluate", ["--episodes", "1000", "--bootstrap-samples", str(10**6)], "bootstrap"),
        ("evaluate", ["--workers", str(10**5)], "--workers"),
        ("suite", ["--episodes", str(10**12)], "episodes"),
        ("suite", ["--workers", str(10**5)], "--workers"),
        ("suite", ["--workers", "0"], "--workers"),
    ],
)
def test_bounds_are_refused_before_any_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str, flags: list[str], name: str
) -> None:
    out = tmp_path / "o"
    extra = ["--scenario", SCEN] if command == "suite" else []
    assert main([command, *extra, *flags, "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and name in err
    assert not out.exists()


def test_workers_never_exceed_the_episodes_left(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import rigid_env.evaluation.orchestrate as orch

    seen: list[int] = []
    real = orch._local_results

    def spy(tasks, workers):
        seen.append(workers)
        return real(tasks, 1)

    monkeypatch.setattr(orch, "_local_results", spy)
    args = ["evaluate", "--policy", "straight", *TINY_EVAL[:-3], "--no-progress"]
    assert main([*args, "--workers", "8", "--out", str(tmp_path / "e")]) == 0
    assert seen == [2]  # 2 episodes of one policy: 2 workers, not 8


# ------------------------------------------------------------------ row 20: Ray
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_dead_ray_address_fails_fast_in_one_line(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    addr = f"127.0.0.1:{_free_port()}"  # nothing listens there
    args = [sys.executable, "-m", "rigid_env.cli", "evaluate", "--policy", "straight"]
    args += [*TINY_EVAL[:-3], "--no-progress", "--backend", "ray", "--ray-address", addr]
    t0 = time.monotonic()
    proc = subprocess.run(
        [*args, "--workers", "2", "--out", str(tmp_path / "e")],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert time.monotonic() - t0 < 60
    assert proc.returncode == 3, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and addr in lines[0] and "Traceback" not in proc.stderr


def _marked_pids(mark: str) -> list[int]:
    """Processes whose environment holds ``mark`` (Ray's agents rename their command line)."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if mark.encode() in (d / "environ").read_bytes():
                    pids.append(int(d.name))
            except OSError:
                pass
    return pids


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads /proc")
def test_local_ray_ends_with_a_killed_driver(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    mark = f"RIGID_ENV_TEST_MARK={tmp_path.name}-{os.getpid()}"
    out = tmp_path / "e"
    args = [sys.executable, "-m", "rigid_env.cli", "evaluate", "--policy", "straight"]
    args += ["--episodes", "400", "--horizon-epochs", "5", "--timing-episodes", "0"]
    args += ["--no-progress", "--backend", "ray", "--workers", "2", "--out", str(out)]
    key, _, value = mark.partition("=")
    env = {**os.environ, "PYTHONPATH": str(ROOT), key: value}
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if list((out / "episodes").glob("mc/*/e*.json")):
                break
            time.sleep(0.1)
        assert proc.poll() is None, "the evaluation ended before it could be killed"
        assert len(_marked_pids(mark)) > 3  # the driver, Ray's head, agents and workers
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and _marked_pids(mark):
        time.sleep(0.5)
    left = _marked_pids(mark)
    for pid in left:  # do not leave them to the other tests
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
    assert not left, f"Ray processes outlived the killed driver by 20 s: {left}"


def test_a_refused_start_removes_the_lock_and_the_folder_it_made(tmp_path: Path) -> None:
    from rigid_env.fileio import FolderLock

    new = tmp_path / "new"
    with pytest.raises(ValueError), FolderLock(new, ".evaluate.lock"):
        raise ValueError("refused")
    assert not new.exists()
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    with pytest.raises(ValueError), FolderLock(mine, ".evaluate.lock"):
        raise ValueError("refused")
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    with FolderLock(new, ".evaluate.lock"):  # a run that ends normally keeps its folder
        pass
    assert new.is_dir()
