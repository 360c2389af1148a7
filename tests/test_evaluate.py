"""The evaluation harness: files, determinism, resume after a kill, failures, Ray."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rigid_env.cli import main
from rigid_env.evaluation import (
    COLUMNS,
    WALL_TIME_COLUMNS,
    EvaluationConfig,
    PolicySpec,
    episode_seed,
    read_csv,
)

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["--episodes", "3", "--horizon-epochs", "15", "--timing-episodes", "1"]
SMALL += ["--bootstrap-samples", "100", "--no-progress"]
POLICIES = ["--policy", "straight", "--policy", "random", "--policy", "fim"]
FILES = [
    "config.json",
    "records.csv.gz",
    "timing.csv.gz",
    "episodes.csv",
    "summary.json",
    "summary.md",
    "figures/success_rate.png",
    "figures/rmse.png",
    "figures/decision_time.png",
    "figures/search_time.png",
]

HELPERS = '''
from __future__ import annotations

import time

from rigid_env.baselines.simple import StraightPolicy

BAD_SEED = {bad_seed}


class Exploding(StraightPolicy):
    """Straight, but raises in the episode whose seed is BAD_SEED."""

    name = "exploding"

    def reset(self, seed=None):
        super().reset(seed)
        self.seed = seed

    def _decide(self, state):
        if self.seed == BAD_SEED and state.epoch == 3:
            raise RuntimeError("injected failure")
        return super()._decide(state)


class Slow(StraightPolicy):
    """Straight, but each episode takes a while to start (to be killed mid-run)."""

    name = "slow"

    def reset(self, seed=None):
        time.sleep(0.25)
        super().reset(seed)
'''


def _records(out: Path, name: str = "records.csv.gz") -> list[list[str]]:
    """The records without the wall-time columns (which differ between runs)."""
    header, rows = read_csv(out / name)
    assert tuple(header) == COLUMNS
    keep = [i for i, c in enumerate(header) if c not in WALL_TIME_COLUMNS]
    return [[r[i] for i in keep] for r in rows]


@pytest.fixture
def helpers(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """A module of test policies on sys.path (and PYTHONPATH, for subprocesses)."""
    d = tmp_path / "helpers"
    d.mkdir()
    (d / "evalhelpers.py").write_text(HELPERS.format(bad_seed=episode_seed(0, 1)))
    monkeypatch.syspath_prepend(str(d))
    old = os.environ.get("PYTHONPATH")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(d), str(ROOT), old])))
    sys.modules.pop("evalhelpers", None)
    return "evalhelpers"


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("eval") / "serial"
    assert main(["evaluate", *POLICIES, *SMALL, "--workers", "1", "--out", str(out)]) == 0
    return out


def test_writes_every_file_and_figure(serial_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for name in FILES:
        p = serial_run / name
        assert p.is_file() and p.stat().st_size > 0, name
    assert (serial_run / "figures/success_rate.png").read_bytes()[:4] == b"\x89PNG"
    cfg = json.loads((serial_run / "config.json").read_text())
    assert cfg["runs"][0]["command"][:2] == ["rigid-env", "evaluate"]
    assert cfg["runs"][0]["package_version"]
    assert cfg["experiment"]["scenario"]["horizon_epochs"] == 15
    assert [p["label"] for p in cfg["experiment"]["policies"]] == ["straight", "random", "fim"]
    assert len(cfg["seeds"]) == 3
    # records: 3 policies x 3 episodes x 16 epochs (0..15), same seeds for every policy
    _, rows = read_csv(serial_run / "records.csv.gz")
    assert len(rows) == 3 * 3 * 16
    seeds = {(r[0], r[1]): r[2] for r in rows}
    for e in range(3):
        assert {seeds[(p, str(e))] for p in ("straight", "random", "fim")} == {
            str(episode_seed(0, e))
        }
    summary = json.loads((serial_run / "summary.json").read_text())
    assert set(summary["policies"]) == {"straight", "random", "fim"}
    fim = summary["policies"]["fim"]
    assert fim["episodes"] == 3
    assert fim["literal_mean_decision_time_s"] > 0
    assert "| policy |" in (serial_run / "summary.md").read_text()


def test_same_seeds_same_records_serial_and_parallel(serial_run: Path, tmp_path: Path) -> None:
    again, par = tmp_path / "again", tmp_path / "parallel"
    assert main(["evaluate", *POLICIES, *SMALL, "--workers", "1", "--out", str(again)]) == 0
    assert main(["evaluate", *POLICIES, *SMALL, "--workers", "2", "--out", str(par)]) == 0
    ref = _records(serial_run)
    assert _records(again) == ref
    assert _records(par) == ref
    assert _records(par, "timing.csv.gz") == _records(serial_run, "timing.csv.gz")


def test_resume_after_kill_gives_the_same_records(tmp_path: Path, helpers: str) -> None:
    args = ["evaluate", "--policy", f"{helpers}.Slow", "--policy", "fim", "--episodes", "6"]
    args += ["--horizon-epochs", "15", "--timing-episodes", "0", "--bootstrap-samples", "50"]
    args += ["--no-progress", "--workers", "1"]
    ref, out = tmp_path / "ref", tmp_path / "killed"
    assert main([*args, "--out", str(ref)]) == 0
    proc = subprocess.Popen(
        [sys.executable, "-m", "rigid_env.cli", *args, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 60
    done: list[Path] = []
    while time.monotonic() < deadline and proc.poll() is None:
        done = list((out / "episodes").glob("mc/*/e*.json"))
        if len(done) >= 3:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert 3 <= len(done) < 12, "the run was not killed mid-way"
    assert not (out / "records.csv.gz").exists()
    # resuming uses the stored options; a dotted-path factory runs only when given again
    again = ["--policy", f"{helpers}.Slow", "--policy", "fim", "--no-progress", "--workers", "1"]
    assert main(["evaluate", "--resume", *again, "--out", str(out)]) == 0
    assert _records(out) == _records(ref)
    assert len(json.loads((out / "config.json").read_text())["runs"]) == 2


def test_resume_with_other_options_is_refused(
    serial_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = _records(serial_run)
    # fewer episodes than stored (more may be added: tests/test_resume_added_policies.py)
    rc = main(
        ["evaluate", *POLICIES, *SMALL[2:], "--episodes", "2", "--resume", "--out", str(serial_run)]
    )
    assert rc == 2
    assert "episodes" in capsys.readouterr().err
    small = [a if a != "15" else "16" for a in SMALL]  # another horizon
    assert main(["evaluate", *POLICIES, *small, "--resume", "--out", str(serial_run)]) == 2
    assert "horizon_epochs" in capsys.readouterr().err
    assert _records(serial_run) == before


def test_existing_folder_needs_force(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "taken"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    args = ["evaluate", "--policy", "straight", *SMALL, "--timing-episodes", "0", "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert str(out) in err and "--force" in err
    assert main([*args, "--force"]) == 0
    assert (out / "records.csv.gz").is_file()
    assert (out / "notes.txt").read_text() == "mine"  # --force removes only evaluation files


def test_failing_episode_is_reported_with_its_seed(
    tmp_path: Path, helpers: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "fails"
    rc = main(
        [
            "evaluate",
            "--policy",
            "straight",
            "--policy",
            f"bad={helpers}.Exploding",
            *SMALL,
            "--timing-episodes",
            "0",
            "--workers",
            "2",
            "--out",
            str(out),
        ]
    )
    assert rc == 1
    bad_seed = episode_seed(0, 1)
    err = capsys.readouterr().err
    assert f"seed={bad_seed}" in err and "injected failure" in err
    log = (out / "evaluate.log").read_text()
    assert "Traceback" in log and "RuntimeError: injected failure" in log and str(bad_seed) in log
    _, rows = read_csv(out / "records.csv.gz")
    episodes = {(r[0], r[1]) for r in rows}
    assert episodes == {
        ("straight", "0"),
        ("straight", "1"),
        ("straight", "2"),
        ("bad", "0"),
        ("bad", "2"),
    }
    summary = json.loads((out / "summary.json").read_text())
    assert summary["policies"]["bad"]["failed_episodes"] == 1
    assert summary["failed_episodes"][0]["seed"] == bad_seed


def test_policy_specs() -> None:
    s = PolicySpec.parse("K5=rsv:prune_k=5,priority=fisher")
    assert (s.label, s.name, dict(s.options)) == ("K5", "rsv", {"prune_k": 5, "priority": "fisher"})
    assert PolicySpec.parse("full_svd:solver=exact").literal_options() == {}
    assert PolicySpec.parse("rsv:prune_k=none").options == (("prune_k", None),)
    assert PolicySpec.parse("rsv:prune_k=40").label == "rsv:prune_k=40"
    with pytest.raises(ValueError, match="KEY=VALUE"):
        PolicySpec.parse("rsv:prune_k")
    with pytest.raises(ValueError, match="unique"):
        EvaluationConfig(policies=(PolicySpec.parse("rsv"), PolicySpec.parse("rsv")))
    # K sweep: distinct labels by default
    sweep = [PolicySpec.parse(f"rsv:prune_k={k}") for k in (5, 10)]
    assert len({p.label for p in sweep}) == 2


def test_unknown_policy_option_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(["evaluate", "--policy", "rsv:prun_k=5", *SMALL, "--out", str(tmp_path / "x")])
    assert rc == 2
    assert "prun_k" in capsys.readouterr().err


def test_ray_backend_gives_the_same_records(serial_run: Path, tmp_path: Path) -> None:
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install ray)")
    out = tmp_path / "ray"
    try:
        rc = main(
            ["evaluate", *POLICIES, *SMALL, "--backend", "ray", "--workers", "2", "--out", str(out)]
        )
    finally:
        ray.shutdown()
    assert rc == 0
    assert _records(out) == _records(serial_run)


def test_help_documents_the_policy_form(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    text = capsys.readouterr().out
    assert "[LABEL=]NAME[:KEY=VALUE,...]" in text and "--horizon-epochs" in text


# ------------------------------------------------------------------ reliability (issue 12)
def _start_slow_run(out: Path, helpers: str, workers: int = 1) -> subprocess.Popen[bytes]:
    """A ``rigid-env evaluate`` subprocess of slow episodes; returns once it has written one."""
    args = ["evaluate", "--policy", f"{helpers}.Slow", "--episodes", "40", "--timing-episodes"]
    args += ["0", "--horizon-epochs", "5", "--no-progress", "--workers", str(workers)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "rigid_env.cli", *args, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if list((out / "episodes").glob("mc/*/e*.json")):
            return proc
        time.sleep(0.02)
    proc.kill()
    raise AssertionError("the slow run wrote no episode")


def test_second_run_into_a_busy_out_is_refused(
    tmp_path: Path, helpers: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "busy"
    proc = _start_slow_run(out, helpers)
    try:
        for extra in ([], ["--resume"], ["--force"]):  # another experiment, or the same one
            args = ["evaluate", "--policy", "straight", "--num-uavs", "3", *SMALL, *extra]
            if extra == ["--resume"]:
                args = ["evaluate", "--resume", "--no-progress"]
            assert main([*args, "--out", str(out)]) == 2
            err = capsys.readouterr().err
            assert "in use by another rigid-env evaluate" in err and str(out) in err
    finally:
        proc.kill()
        proc.wait()
    # the lock ends with its process: the folder can be resumed at once (its factory given
    # again: a stored one alone is not run)
    again = ["--policy", f"{helpers}.Slow", "--no-progress", "--workers", "1"]
    assert main(["evaluate", "--resume", *again, "--out", str(out)]) == 0


def _children(pid: int) -> set[int]:
    kids: set[int] = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        text = (task / "children").read_text().split()
        kids |= {int(x) for x in text}
    return kids


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_workers_end_with_a_killed_evaluation(tmp_path: Path, helpers: str) -> None:
    proc = _start_slow_run(tmp_path / "orphans", helpers, workers=2)
    workers = _children(proc.pid)
    assert workers, "no worker processes"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 10  # the watchdog polls every 0.5 s; an episode is short
    alive = workers
    while alive and time.monotonic() < deadline:
        alive = {w for w in alive if Path(f"/proc/{w}").exists() and not _zombie(w)}
        time.sleep(0.05)
    assert not alive, f"worker processes {sorted(alive)} outlived their evaluation"


def _zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] == "Z"
    except OSError:
        return True


def test_resume_of_a_mistyped_out_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    typo = tmp_path / "evaluaet-run"
    assert main(["evaluate", "--resume", "--no-progress", "--out", str(typo)]) == 2
    err = capsys.readouterr().err
    assert "nothing to resume" in err and str(typo) in err
    assert not typo.exists()  # and nothing was started
    typo.mkdir()
    (typo / "notes.txt").write_text("mine")
    assert main(["evaluate", "--resume", "--no-progress", "--out", str(typo)]) == 2
    assert "no config.json" in capsys.readouterr().err


def test_truncated_episode_file_is_named_and_redone(
    serial_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "copy"
    shutil.copytree(serial_run, out)
    (victim,) = list((out / "episodes/mc").glob("01-random/e000001.json"))
    victim.write_bytes(victim.read_bytes()[:300])  # cut mid-record
    other = out / "episodes/mc/00-straight/e000002.json"
    other.write_text("")  # an empty file, too
    assert main(["evaluate", "--resume", "--no-progress", "--workers", "1", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert str(victim) in err and str(other) in err and "runs again" in err
    assert _records(out) == _records(serial_run)
    assert json.loads(victim.read_text())["episode"] == 1
    assert (out / "episodes/mc/01-random/e000001.json.corrupt").is_file()


def test_force_removes_only_our_files(
    serial_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "forced"
    shutil.copytree(serial_run, out)
    mine = [out / "figures/my_plot.png", out / "episodes/notes.txt", out / "README"]
    mine.append(out / "episodes/mc/00-straight/analysis.py")
    for p in mine:
        p.write_text("mine")
    args = ["evaluate", "--policy", "straight", *SMALL, "--timing-episodes", "0", "--force"]
    assert main([*args, "--out", str(out)]) == 0
    for p in mine:
        assert p.read_text() == "mine", p
    assert (out / "figures/success_rate.png").is_file()
    # the old run's episodes of other policies are gone, the new run's are there
    assert not (out / "episodes/mc/02-fim").exists()
    assert not list((out / "episodes").glob("timing/*/e*.json"))
    assert len(list((out / "episodes/mc/00-straight").glob("e*.json"))) == 3


def test_joint_search_too_large_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "joint"
    t0 = time.perf_counter()
    rc = main(
        ["evaluate", "--policy", "fim:search=joint", "--num-uavs", "5", *SMALL, "--out", str(out)]
    )
    assert rc == 2 and time.perf_counter() - t0 < 5
    err = capsys.readouterr().err
    assert "fim:search=joint" in err and "joint actions" in err
    assert not (out / "episodes").exists()


@pytest.mark.parametrize(
    "error",
    [OSError(28, "No space left on device"), PermissionError(13, "Permission denied")],
    ids=["disk-full", "read-only"],
)
def test_unwritable_out_is_a_one_line_error_with_its_own_code(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    error: OSError,
) -> None:
    from rigid_env.evaluation import store

    def fail(path: Path, data: bytes) -> None:
        raise type(error)(error.errno, error.strerror, str(path))

    monkeypatch.setattr(store, "_atomic_write", fail)  # every write of the harness
    out = tmp_path / "full"
    rc = main(["evaluate", "--policy", "straight", *SMALL, "--workers", "1", "--out", str(out)])
    assert rc == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("rigid-env: error:")
    assert str(error.strerror) in err and "--resume" in err


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root ignores permissions")
def test_read_only_out_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        rc = main(["evaluate", "--policy", "straight", *SMALL, "--out", str(ro / "run")])
    finally:
        ro.chmod(0o700)
    assert rc == 3 and "Permission denied" in capsys.readouterr().err


def test_missing_ppo_model_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "nope" / "model.zip"
    rc = main(["evaluate", "--policy", f"ppo:{missing}", *SMALL, "--out", str(tmp_path / "o")])
    assert rc == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(missing) in err and "Traceback" not in err


def test_help_documents_exit_codes_and_security(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    for code in ("0", "1", "2", "3", "130"):
        assert f"\n  {code} " in text
    assert "pickled" in text
    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    assert "pickled" in capsys.readouterr().out


def test_atomic_write_gives_the_mode_of_a_plain_open(tmp_path: Path) -> None:
    """A result file written atomically is readable as any other (mkstemp alone makes 0600)."""
    from rigid_env.fileio import atomic_write

    old = os.umask(0o022)
    try:
        atomic_write(tmp_path / "a.json", b"{}")
        (tmp_path / "b.json").write_bytes(b"{}")
    finally:
        os.umask(old)
    mode = (tmp_path / "a.json").stat().st_mode & 0o777
    assert mode == (tmp_path / "b.json").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "a.json").read_bytes() == b"{}"


def test_evaluate_and_train_search_the_target_region_of_a_uniform_scenario(tmp_path: Path) -> None:
    out = tmp_path / "uniform"
    args = ["evaluate", "--policy", "straight", *SMALL, "--timing-episodes", "0"]
    assert main([*args, "--target-sampling", "uniform", "--workers", "1", "--out", str(out)]) == 0
    saved = json.loads((out / "config.json").read_text())["experiment"]["estimator"]
    assert saved["region_m"] == [-250.0, 250.0, -250.0, 250.0]
    spaced = tmp_path / "spaced"
    extra = ["--target-region-m", "[-100,100,-100,100]", "--estimator-grid-spacing-m", "25"]
    assert main([*args, "--target-sampling", "uniform", *extra, "--out", str(spaced)]) == 0
    saved = json.loads((spaced / "config.json").read_text())["experiment"]["estimator"]
    assert saved["region_m"] == [-125.0, 100.0, -125.0, 100.0]  # and the UAVs' base
    assert saved["grid_spacing_m"] == 25.0
