"""The module paths of the flat layout: each old name is the new module, with a warning."""

from __future__ import annotations

import importlib
import pickle
import subprocess
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path

import gymnasium as gym
import pytest
from gymnasium.envs.registration import load_env_creator

import rigid_env
from rigid_env._compat import MOVED, new_name
from rigid_env.core.config import ScenarioConfig
from rigid_env.envs.gym_env import RSSLocalizationEnv

PACKAGE = Path(rigid_env.__file__).parent


def _forget(old: str) -> None:
    """Make the next import of ``old`` go through the finder again (as in a fresh process)."""
    sys.modules.pop(old, None)
    parent, _, leaf = old.rpartition(".")
    vars(sys.modules[parent]).pop(leaf, None)


@pytest.fixture
def fresh() -> Iterator[None]:
    """Forget every old name before and after the test."""
    for old in MOVED:
        _forget(old)
    yield
    for old in MOVED:
        _forget(old)


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_name_is_the_new_module_with_a_warning(old: str, fresh: None) -> None:
    new = importlib.import_module(MOVED[old])
    with pytest.warns(DeprecationWarning, match=f"{old} is deprecated.*use {MOVED[old]}$"):
        mod = importlib.import_module(old)
    assert mod is new
    # the module keeps its own identity: name, spec (its file) and file
    assert mod.__name__ == MOVED[old]
    assert mod.__spec__ is not None and mod.__spec__.name == MOVED[old]
    assert mod.__spec__.origin == mod.__file__
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once per process: the second import is silent
        assert importlib.import_module(old) is new


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_file_is_gone(old: str) -> None:
    """No shim files: the old names exist only in the alias table."""
    rel = old.removeprefix("rigid_env.")
    assert not (PACKAGE / (rel + ".py")).exists() and not (PACKAGE / rel).exists()


def test_from_import_isinstance_and_monkeypatch(
    fresh: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    with pytest.warns(DeprecationWarning):
        from rigid_env.gym_env import RSSLocalizationEnv as Old
        from rigid_env.info import INFO_KEYS
    assert Old is RSSLocalizationEnv
    assert isinstance(gym.make("rigid_env/RSSLocalization-v0").unwrapped, Old)
    assert INFO_KEYS is importlib.import_module("rigid_env.core.info").INFO_KEYS
    with pytest.warns(DeprecationWarning):
        import rigid_env.config as old_config
    monkeypatch.setattr(old_config, "ScenarioConfig", int)
    assert importlib.import_module("rigid_env.core.config").ScenarioConfig is int


def test_old_names_as_attributes_of_the_package(fresh: None) -> None:
    """``import rigid_env; rigid_env.config.X`` worked: the flat package imported its modules."""
    with pytest.warns(DeprecationWarning, match="use rigid_env.core.config"):
        cfg = rigid_env.config  # type: ignore[attr-defined]
    assert cfg.ScenarioConfig is ScenarioConfig
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = rigid_env.nope  # type: ignore[attr-defined]


def test_evaluate_is_the_evaluation_package(fresh: None) -> None:
    with pytest.warns(DeprecationWarning):
        from rigid_env.evaluate import PolicySpec, run_evaluation
    ev = importlib.import_module("rigid_env.evaluation")
    assert PolicySpec is ev.PolicySpec and run_evaluation is ev.run_evaluation
    # a module under a moved package follows its package
    assert new_name("rigid_env.evaluate.store") == "rigid_env.evaluation.store"
    with pytest.warns(DeprecationWarning):
        store = importlib.import_module("rigid_env.evaluate.store")
    assert store is importlib.import_module("rigid_env.evaluation.store")
    sys.modules.pop("rigid_env.evaluate.store")


@pytest.mark.parametrize(
    "name", ["rigid_env.nope", "rigid_env.evaluate.nope", "rigid_env.gym_env.x"]
)
def test_unknown_names_still_fail(name: str, fresh: None) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        with pytest.raises(ModuleNotFoundError, match=f"No module named '{name}'"):
            importlib.import_module(name)


def test_saved_old_paths_load(fresh: None) -> None:
    """Pickles and spec entry points written with the old paths."""
    cfg = ScenarioConfig(num_uavs=3)
    data = pickle.dumps(cfg, protocol=0)
    assert b"rigid_env.core.config" in data
    old = data.replace(b"rigid_env.core.config", b"rigid_env.config")
    with pytest.warns(DeprecationWarning):
        assert pickle.loads(old) == cfg
    with pytest.warns(DeprecationWarning):
        assert load_env_creator("rigid_env.gym_env:RSSLocalizationEnv") is RSSLocalizationEnv


def test_registry_names_the_new_modules() -> None:
    for env_id in rigid_env.SCENARIOS:
        spec = gym.spec(env_id)
        assert spec.entry_point == "rigid_env.envs.gym_env:RSSLocalizationEnv"
        assert spec.vector_entry_point == "rigid_env.envs.vector_env:RSSLocalizationVectorEnv"


def test_warning_points_at_the_importing_line() -> None:
    """In a fresh process, as a user sees it: the warning names the user's file and line."""
    code = (
        "import warnings; warnings.simplefilter('always')\n"
        "import rigid_env\n"
        "import rigid_env.gym_env\n"
        "from rigid_env.info import INFO_KEYS\n"
        "import importlib; importlib.import_module('rigid_env.state')\n"
        "rigid_env.metrics\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    lines = [ln for ln in res.stderr.splitlines() if "is deprecated since rigid_env" in ln]
    assert lines == [
        f"<string>:{n}: DeprecationWarning: rigid_env.{old} is deprecated since rigid_env was "
        f"grouped into subpackages: use rigid_env.{new}"
        for n, old, new in [
            (3, "gym_env", "envs.gym_env"),
            (4, "info", "core.info"),
            (5, "state", "core.state"),
            (6, "metrics", "evaluation.metrics"),
        ]
    ], res.stderr
