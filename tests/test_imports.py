"""Imports: the core (envs, planners, evaluation) must not import the RL stack or Ray; the layers
import one way; nothing of the project imports the old top-level names ``agents``/``baselines``.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Imports point one way (README, "Layout"): kernels <- core <- envs <- evaluation, bench, and the
# planners (rigid_env.baselines) and agents (rigid_env.agents) beside them. Each package below
# never imports the modules listed for it, at the top of a file or inside a function.
LAYERS: dict[str, tuple[str, ...]] = {
    "rigid_env.core": (
        "rigid_env.envs",
        "rigid_env.evaluation",
        "rigid_env.bench",
        "rigid_env.baselines",
        "rigid_env.agents",
        "rigid_env.cli",
    ),
    "rigid_env.envs": (
        "rigid_env.evaluation",
        "rigid_env.bench",
        "rigid_env.baselines",
        "rigid_env.agents",
        "rigid_env.cli",
    ),
    "rigid_env.baselines": (
        "rigid_env.agents",
        "rigid_env.evaluation",
        "rigid_env.bench",
        "rigid_env.cli",
    ),
    "rigid_env.agents": ("rigid_env.evaluation", "rigid_env.cli"),
}

_OLD = re.compile(r"(agents|baselines)(\.[A-Za-z_]\w*)*")


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import in ``path`` (absolute imports; the project uses no
    relative ones), and of every ``import_module``/``importorskip`` of a literal name."""
    found: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path}:{node.lineno}: a relative import"
            found.append((node.lineno, node.module or ""))
        elif (
            isinstance(node, ast.Call)
            and getattr(node.func, "attr", getattr(node.func, "id", None))
            in ("import_module", "importorskip")
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            found.append((node.lineno, node.args[0].value))
    return found


def _sources() -> list[Path]:
    return sorted([*(ROOT / "rigid_env").rglob("*.py"), *(ROOT / "tests").rglob("*.py")])


def test_core_imports_no_rl_dependencies() -> None:
    code = (
        "import sys, gymnasium as gym, rigid_env, rigid_env.baselines, rigid_env.evaluation\n"
        "import rigid_env.cli\n"
        "env = gym.make('rigid_env/RSSLocalization-v0'); env.reset(seed=0)\n"
        "rigid_env.parallel_env().reset(seed=0)\n"
        "rl = ('torch', 'stable_baselines3', 'tensorboard', 'ray', 'torchrl', 'benchmarl')\n"
        "bad = [m for m in rl if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


@pytest.mark.parametrize("layer", sorted(LAYERS))
def test_imports_point_one_way(layer: str) -> None:
    folder = ROOT.joinpath(*layer.split("."))
    bad = [
        f"{path.relative_to(ROOT)}:{line}: {name}"
        for path in sorted(folder.rglob("*.py"))
        for line, name in _imports(path)
        if any(name == f or name.startswith(f + ".") for f in LAYERS[layer])
    ]
    assert not bad, f"{layer} must not import {LAYERS[layer]}: {bad}"


def test_no_module_imports_the_old_top_level_names() -> None:
    """``agents`` and ``baselines`` are aliases for old code (tests/test_import_names.py checks
    them in fresh interpreters): within the project, a foreign package of that name would win."""
    bad = [
        f"{path.relative_to(ROOT)}:{line}: {name}"
        for path in [*_sources(), ROOT / "conftest.py"]
        for line, name in _imports(path)
        if _OLD.fullmatch(name)
    ]
    assert not bad, f"use rigid_env.agents / rigid_env.baselines: {bad}"
