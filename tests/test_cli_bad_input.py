"""Issue 22, its goal: no traceback for bad input anywhere in the CLI.

Every ``rigid-env`` subcommand (demo, suite, select, warmup, bench
env/vector/planners/train/compare, evaluate, curves, train, export) runs in-process
(``rigid_env.cli.main``) with bad values: a negative count, an unknown choice, a value that
is no number, a missing or binary file. Each must exit 2 (bad input) or 3 (a missing file, an
I/O error) with a one-line error and no traceback: our own errors are the only line on
stderr; argparse's are its last line, after argparse's usage. Every case fails before any
work starts, so the test is quick; each runs in ``tmp_path``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from rigid_env.cli import main

# "{tmp}" is replaced by the test's tmp_path; {bin} is a binary file, {binrun} a run folder
# whose curves.csv is binary, {badcfg} one whose config.json is.
CASES: list[tuple[str, str] | tuple[str, str, str]] = [
    # demo
    ("demo-negative-seed", "demo --out {tmp}/d --seed -1", "--seed"),
    ("demo-negative-uavs", "demo --out {tmp}/d --num-uavs -3"),
    ("demo-negative-frame-every", "demo --out {tmp}/d --frame-every -1"),
    ("demo-non-number", "demo --out {tmp}/d --speed-mps abc"),
    ("demo-unknown-policy", "demo --out {tmp}/d --policy nope", "unknown policy 'nope'"),
    ("demo-unknown-choice", "demo --out {tmp}/d --target-sampling nope"),
    ("demo-not-json", "demo --out {tmp}/d --start-positions-m notjson"),
    ("demo-underflow", "demo --out {tmp}/d --reference-distance-m 1e-300"),
    ("demo-out-under-a-file", "demo --out {bin}/d --horizon-epochs 2 --no-gif"),
    # suite
    ("suite-negative-episodes", "suite --out {tmp}/s --episodes -1"),
    ("suite-negative-workers", "suite --out {tmp}/s --workers -2 --episodes -1"),
    ("suite-unknown-scenario", "suite --out {tmp}/s --scenario nope"),
    ("suite-unknown-backend", "suite --out {tmp}/s --backend nope"),
    ("suite-non-number", "suite --out {tmp}/s --workers abc"),
    ("suite-missing-selection", "suite --out {tmp}/s --selection {tmp}/none", "--selection"),
    # select
    ("select-no-models", "select --out {tmp}/x", "--models"),
    ("select-missing-models", "select --out {tmp}/x --models {tmp}/none", "--models"),
    ("select-models-a-file", "select --out {tmp}/x --models {bin}", "binary.dat"),
    ("select-no-runs", "select --out {tmp}/x --models {tmp}", "no trained run"),
    ("select-negative-episodes", "select --out {tmp}/x --models {tmp} --episodes -1", "episodes"),
    ("select-negative-workers", "select --out {tmp}/x --models {tmp} --workers -2", "--workers"),
    ("select-unknown-scenario", "select --out {tmp}/x --models {tmp} --scenario nope"),
    ("select-non-number", "select --out {tmp}/x --models {tmp} --episodes abc"),
    ("select-resume-missing", "select --out {tmp}/none --resume", "nothing to resume"),
    ("select-out-under-a-file", "select --out {bin}/x --models {tmp}"),
    # warmup (it takes no option)
    ("warmup-unknown-option", "warmup --bogus"),
    # bench
    ("bench-unknown-what", "bench nope --out {tmp}/b"),
    ("bench-env-negative-steps", "bench env --out {tmp}/b --steps -5"),
    ("bench-env-negative-episodes", "bench env --out {tmp}/b --accuracy-episodes -1"),
    ("bench-env-non-number", "bench env --out {tmp}/b --accuracy-episodes abc"),
    ("bench-train-negative-steps", "bench train --out {tmp}/b --steps -1"),
    ("bench-train-non-number", "bench train --out {tmp}/b --steps abc"),
    ("bench-vector-out-under-a-file", "bench vector --out {bin}/b"),
    ("bench-planners-out-under-a-file", "bench planners --out {bin}/b --quick"),
    ("bench-compare-no-base", "bench compare --out {tmp}/b", "--base"),
    ("bench-compare-unknown-base", "bench compare --base nope-rev --out {tmp}/b", "nope-rev"),
    ("bench-compare-zero-rounds", "bench compare --base HEAD --rounds 0 --out {tmp}/b", "rounds"),
    ("bench-compare-non-number", "bench compare --base HEAD --rounds abc --out {tmp}/b"),
    ("bench-compare-scenario", "bench compare --base HEAD --num-uavs 3 --out {tmp}/b", "scenario"),
    # evaluate
    ("evaluate-negative-episodes", "evaluate --out {tmp}/e --episodes -1"),
    ("evaluate-negative-workers", "evaluate --out {tmp}/e --workers -3 --episodes 1"),
    ("evaluate-negative-seed", "evaluate --out {tmp}/e --seed -1"),
    ("evaluate-negative-times", "evaluate --out {tmp}/e --report-times -5 --episodes 1"),
    ("evaluate-unknown-policy", "evaluate --out {tmp}/e --policy nope --episodes 1"),
    ("evaluate-unknown-option", "evaluate --out {tmp}/e --policy rsv:bogus=1 --episodes 1"),
    ("evaluate-unknown-backend", "evaluate --out {tmp}/e --backend nope"),
    ("evaluate-non-number", "evaluate --out {tmp}/e --workers abc"),
    ("evaluate-bad-option-value", "evaluate --out {tmp}/e --policy rsv:prune_k=abc"),
    ("evaluate-grid-overflow", "evaluate --out {tmp}/e --estimator-grid-spacing-m 1e-300"),
    ("evaluate-missing-model", "evaluate --out {tmp}/e --policy ppo:{tmp}/no/model.zip"),
    ("evaluate-resume-missing", "evaluate --out {tmp}/none --resume"),
    # curves
    ("curves-missing-folder", "curves --run x={tmp}/none --out {tmp}/c.png"),
    ("curves-binary-file", "curves --run x={binrun} --out {tmp}/c.png", "binrun/curves.csv"),
    ("curves-binary-config", "curves --run x={badcfg} --out {tmp}/c.png", "badcfg/config.json"),
    ("curves-file-not-folder", "curves --run x={bin} --out {tmp}/c.png", "binary.dat"),
    ("curves-no-label", "curves --run nolabel --out {tmp}/c.png"),
    # train
    ("train-negative-timesteps", "train --out {tmp}/t --timesteps -1"),
    ("train-negative-envs", "train --out {tmp}/t --num-envs -2"),
    ("train-negative-seed", "train --out {tmp}/t --seed -1"),
    ("train-unknown-mode", "train --out {tmp}/t --mode nope"),
    ("train-unknown-reward", "train --out {tmp}/t --reward nope"),
    ("train-non-number", "train --out {tmp}/t --n-envs abc"),
    ("train-nan", "train --out {tmp}/t --learning-rate nan"),
    ("train-resume-missing", "train --out {tmp}/none --resume"),
    # train: issue 22 rows 13-17 (refused before config.json, or the folder, is written)
    ("train-unknown-device", "train --out {tmp}/t --device tpu --timesteps 64", "device"),
    ("train-seed-overflow", f"train --out {{tmp}}/t --seed {2**64}", "seed"),
    ("train-too-many-envs", "train --out {tmp}/t --num-envs 10000000", "n_envs=10000000"),
    ("train-rollout-over-budget", "train --out {tmp}/t --num-envs 100000 --timesteps 256"),
    ("train-too-many-threads", "train --out {tmp}/t --torch-threads 100000", "torch_threads"),
    ("train-resume-binary-config", "train --out {badcfg} --resume", "badcfg/config.json"),
    # export (issue 22 row 26)
    ("export-missing-model", "export --onnx {tmp}/p.onnx {tmp}/none", "none"),
    ("export-negative-check", "export --onnx {tmp}/p.onnx {tmp}/none --check -1", "check"),
    ("export-bad-opset", "export --onnx {tmp}/p.onnx {tmp}/none --opset 99", "opset"),
    ("export-non-number", "export --onnx {tmp}/p.onnx {tmp}/none --check abc"),
    ("export-not-a-model", "export --onnx {tmp}/p.onnx {bin}", "binary.dat"),
    # the gaps once listed below, fixed: row 12 (a missing --models folder), an empty LABEL,
    # row 22 (the suite refuses a bad policy before it writes or starts anything)
    ("suite-missing-models", "suite --out {tmp}/s --models {tmp}/none --episodes 1", "--models"),
    ("evaluate-empty-label", "evaluate --out {tmp}/e --policy =rsv --episodes 1", "LABEL"),
    ("suite-unknown-policy", "suite --out {tmp}/s --policy nope --episodes 1", "nope"),
]


def _files(tmp: Path) -> dict[str, str]:
    binary = tmp / "binary.dat"
    binary.write_bytes(bytes(range(256)) * 8)
    binrun = tmp / "binrun"
    binrun.mkdir()
    (binrun / "curves.csv").write_bytes(bytes(range(255, -1, -1)) * 8)
    badcfg = tmp / "badcfg"
    badcfg.mkdir()
    (badcfg / "config.json").write_bytes(b"\xff\x00\x13garbage")
    (badcfg / "curves.csv").write_text("timesteps\n1\n")
    return {"tmp": str(tmp), "bin": str(binary), "binrun": str(binrun), "badcfg": str(badcfg)}


def _run(argv: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> tuple[object, str]:
    args = argv.format(**_files(tmp_path)).split()
    capsys.readouterr()
    try:
        rc: object = main(args)
        parsed = True
    except SystemExit as exc:  # argparse: usage, then one error line
        rc, parsed = exc.code, False
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    lines = err.rstrip("\n").splitlines()
    assert lines, "no error message"
    last = lines[-1]
    assert last.startswith("rigid-env") and "error:" in last, err
    if parsed:
        assert len(lines) == 1, f"more than one line on stderr:\n{err}"
    else:
        assert lines[0].startswith("usage: rigid-env"), err
    return rc, last


@pytest.mark.parametrize(
    ("argv", "expect"),
    [(c[1], c[2] if len(c) > 2 else "") for c in CASES],
    ids=[c[0] for c in CASES],
)
def test_bad_input_is_one_line_and_exit_2_or_3(
    argv: str,
    expect: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)  # any default out/ lands here
    rc, last = _run(argv, tmp_path, capsys)
    assert rc in (2, 3), (rc, last)
    assert expect in last  # the option or the file at fault is named


def test_every_subcommand_is_covered() -> None:
    """A new subcommand (or bench target) must get its bad-input cases here."""
    from rigid_env.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    commands = set(sub.choices)  # type: ignore[arg-type]
    bench = sub.choices["bench"]  # type: ignore[index]
    what = next(a for a in bench._actions if a.dest == "what")
    covered = {c[1].split()[0] for c in CASES}
    assert commands <= covered, commands - covered
    bench_covered = {c[1].split()[1] for c in CASES if c[1].startswith("bench ")}
    assert set(what.choices) <= bench_covered, set(what.choices) - bench_covered  # type: ignore[arg-type]
