"""One top-level import name, ``rigid_env`` (issue 22, row 11).

The planners and the learning agents were the top-level packages ``baselines`` and ``agents``:
names that unrelated PyPI projects (OpenAI Baselines, ``agents``) and many local folders also
have. Whichever came first on ``sys.path`` won (``ModuleNotFoundError: agents.ppo``) and
installing one overwrote the other's files. They are now ``rigid_env.baselines`` and
``rigid_env.agents``; the old names still import through an alias that ``import rigid_env``
puts last on ``sys.meta_path``, so that a real package of that name wins.

The checks run in a fresh interpreter started with ``-S`` and an explicit ``sys.path`` (a
foreign folder first where the test needs one, then this tree, then the parent's path): no
``.pth`` hooks, because an editable install of the old layout maps ``agents`` and
``baselines`` to its checkout through a finder of its own.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import pytest

import rigid_env

ROOT = Path(rigid_env.__file__).resolve().parent.parent
PPO_MODEL = ROOT / "results" / "ppo" / "central-sparse-s0" / "model.zip"


def _python(code: str, *first: Path, timeout: float = 300) -> str:
    """Run ``code`` with ``first`` (then this tree, then our ``sys.path``) as ``sys.path``;
    its stdout, or the test fails with its stderr."""
    path = [str(p) for p in first] + [str(ROOT)] + [p for p in sys.path if p]
    prelude = f"import sys\nsys.path[:] = {path!r} + sys.path\n"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    res = subprocess.run(
        [sys.executable, "-S", "-c", prelude + textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=ROOT,
    )
    assert res.returncode == 0, res.stderr[-4000:]
    return res.stdout


def _foreign(tmp_path: Path, name: str) -> Path:
    """A folder holding an unrelated package ``name`` (a user's own, or the PyPI one)."""
    folder = tmp_path / "foreign"
    (folder / name).mkdir(parents=True, exist_ok=True)
    (folder / name / "__init__.py").write_text(f'"""Not rigid-env."""\nFOREIGN = "{name}"\n')
    return folder


def _needs(*modules: str) -> None:
    for m in modules:
        if importlib.util.find_spec(m) is None:
            pytest.skip(f"{m} is not installed")


# (1) a foreign agents/ or baselines/ first on sys.path breaks nothing of ours


@pytest.mark.parametrize("name", ["agents", "baselines"])
def test_foreign_package_first_on_the_path(tmp_path: Path, name: str) -> None:
    folder = _foreign(tmp_path, name)
    out = _python(
        f"""
        import warnings
        warnings.simplefilter("error", DeprecationWarning)  # our code never uses the alias
        from rigid_env.cli import main
        try:
            main(["--version"])
        except SystemExit as e:
            assert e.code in (0, None), e.code
        import {name}
        assert {name}.FOREIGN == "{name}", {name}.__file__  # theirs, not an alias of ours
        import rigid_env.agents.ppo, rigid_env.agents.observation, rigid_env.baselines.fim
        from rigid_env.evaluation import PolicySpec
        for planner in ("straight", "fim", "rsv"):
            assert type(PolicySpec.parse(planner).make()).__module__.startswith(
                "rigid_env.baselines."
            )
        from rigid_env.evaluation.suite import run_suite  # the suite's imports too
        print("ok")
        """,
        folder,
    )
    assert out.splitlines()[0].startswith("rigid-env ") and out.splitlines()[-1] == "ok"


def test_foreign_agents_and_the_ppo_policy_spec(tmp_path: Path) -> None:
    """``ppo:<model.zip>`` builds our PPOPolicy and acts, with a foreign ``agents`` first."""
    _needs("torch", "stable_baselines3")
    folder = _foreign(tmp_path, "agents")
    out = _python(
        f"""
        import agents
        assert agents.FOREIGN == "agents"
        from rigid_env.evaluation import PolicySpec, run_episode
        from rigid_env.agents.ppo_policy import PPOPolicy
        spec = PolicySpec.parse("ppo:{PPO_MODEL}")
        policy = spec.make()
        assert type(policy) is PPOPolicy, type(policy)
        import dataclasses
        scenario = dataclasses.replace(policy.scenario, horizon_epochs=3)
        rec = run_episode(spec, scenario, policy.estimator, episode=0, seed=0)
        assert len(rec["rows"]) == 4, rec
        print("ok")
        """,
        folder,
    )
    assert out.strip() == "ok"


def test_foreign_agents_and_the_marl_policy_spec(tmp_path: Path) -> None:
    """``marl:<run>`` trains and builds our MarlPolicy, with a foreign ``agents`` first."""
    _needs("torch", "torchrl")
    folder = _foreign(tmp_path, "agents")
    run = tmp_path / "run"
    out = _python(
        f"""
        import warnings
        warnings.simplefilter("ignore")
        import agents
        assert agents.FOREIGN == "agents"
        from rigid_env.agents.marl import MarlConfig, train_marl
        from rigid_env.agents.marl_policy import MarlPolicy
        from rigid_env.envs.gym_env import RSSLocalizationEnv
        from rigid_env.envs.scenarios import SCENARIOS
        from rigid_env.evaluation import PolicySpec
        team = SCENARIOS["rigid_env/RSSSearchTeam-v0"].config()
        cfg = MarlConfig(algo="mappo", timesteps=32, n_envs=8, n_steps=4, batch_size=16,
                         n_epochs=1, checkpoint_every=32, out={str(run)!r}, net_arch=(16,),
                         critic_arch=(16,))
        train_marl(cfg, team, progress=False)
        policy = PolicySpec.parse("marl:{run}").make()
        assert type(policy) is MarlPolicy, type(policy)
        env = RSSLocalizationEnv(team, horizon_epochs=2)
        env.reset(seed=0)
        policy.reset(seed=0)
        assert policy.act(env.state).shape == (4,)
        print("ok")
        """,
        folder,
    )
    assert out.strip() == "ok"


# (2) the old names, where nothing else provides them: an alias of the same module objects


def test_old_names_alias_the_new_modules() -> None:
    out = _python(
        """
        import pickle, sys, warnings
        import rigid_env
        import rigid_env.baselines.fim, rigid_env.baselines.simple
        finder = sys.meta_path[-1]
        assert type(finder).__name__ == "_TopLevelAliasFinder", sys.meta_path  # last
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            import baselines.fim
        assert baselines.fim is rigid_env.baselines.fim  # the same module, not a copy
        assert sys.modules["baselines"] is rigid_env.baselines
        assert baselines.fim.__name__ == "rigid_env.baselines.fim"
        assert baselines.fim.__spec__.name == "rigid_env.baselines.fim"
        got = [str(w.message) for w in caught]
        assert all(w.category is DeprecationWarning for w in caught), caught
        assert any("use rigid_env.baselines.fim" in m for m in got), got
        assert any(m.startswith("baselines is deprecated") for m in got), got
        # from-imports, a pickle naming an old module, the agents package likewise
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            from baselines import make_policy
            import agents.observation
            # protocol 0: GLOBAL "baselines.simple StraightPolicy"
            obj = pickle.loads(b"cbaselines.simple\\nStraightPolicy\\n.")
        assert make_policy is rigid_env.baselines.make_policy
        assert agents.observation is sys.modules["rigid_env.agents.observation"]
        assert obj is rigid_env.baselines.simple.StraightPolicy
        # a dotted factory of an old config.json still builds
        from rigid_env.evaluation import PolicySpec
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            p = PolicySpec.parse("baselines.simple.StraightPolicy").make()
        assert type(p) is rigid_env.baselines.simple.StraightPolicy
        # once per name and process: a second import is silent
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            import baselines.fim
        print("ok")
        """
    )
    assert out.strip() == "ok"


def test_a_missing_old_submodule_is_the_usual_error() -> None:
    _python(
        """
        import warnings
        warnings.simplefilter("ignore", DeprecationWarning)
        import rigid_env
        try:
            import baselines.nothing_here
        except ModuleNotFoundError as e:
            assert e.name == "baselines.nothing_here", e.name
        else:
            raise AssertionError("imported a module that does not exist")
        import sys
        assert "baselines.nothing_here" not in sys.modules
        """
    )


def test_a_real_foreign_package_wins_over_the_alias(tmp_path: Path) -> None:
    folder = _foreign(tmp_path, "baselines")
    out = _python(
        """
        import warnings
        warnings.simplefilter("error", DeprecationWarning)  # the alias is never used
        import rigid_env, rigid_env.baselines
        import baselines
        assert baselines.FOREIGN == "baselines", baselines.__file__
        assert baselines is not rigid_env.baselines
        try:
            import baselines.fim  # theirs has none; ours is not spliced in under theirs
        except ModuleNotFoundError:
            pass
        else:
            raise AssertionError("baselines.fim imported under a foreign baselines")
        from rigid_env.evaluation import PolicySpec
        assert type(PolicySpec.parse("fim").make()).__module__ == "rigid_env.baselines.fim"
        print("ok")
        """,
        folder,
    )
    assert out.strip() == "ok"


def test_a_leftover_old_folder_does_not_shadow_the_alias(tmp_path: Path) -> None:
    """``git pull`` of the move leaves ``agents/__pycache__/`` in a checkout: a folder that
    would import as an empty namespace package ahead of the alias."""
    cache = tmp_path / "checkout" / "agents" / "__pycache__"
    cache.mkdir(parents=True)
    (cache / "ppo.cpython-311.pyc").write_bytes(b"")
    out = _python(
        """
        import warnings
        warnings.simplefilter("ignore", DeprecationWarning)
        import rigid_env, rigid_env.agents.observation
        import agents.observation
        assert agents.observation is rigid_env.agents.observation
        print("ok")
        """,
        tmp_path / "checkout",
    )
    assert out.strip() == "ok"


def test_no_alias_files_and_no_old_modules() -> None:
    """The old names live in the finder only: no modules in ``agents/`` or ``baselines/``
    beside the package (they would be found first and load as second copies)."""
    for old in ("agents", "baselines"):
        left = sorted(str(p.relative_to(ROOT)) for p in ROOT.glob(f"{old}/**/*.py"))
        assert not left, f"modules of the old layout: {left} (remove the {old}/ folder)"
    assert (ROOT / "rigid_env" / "agents" / "ppo.py").is_file()
    assert (ROOT / "rigid_env" / "baselines" / "fim.py").is_file()


# (3) the wheel installs rigid_env only


def test_the_wheel_has_one_top_level_package(tmp_path: Path) -> None:
    try:
        import setuptools
    except ImportError:
        pytest.skip("setuptools is not installed (the build backend)")
    if int(setuptools.__version__.split(".")[0]) < 77:
        pytest.skip(f"setuptools {setuptools.__version__} < 77 (pyproject's build requirement)")
    # a copy of what the wheel is built from, so that the build leaves nothing in the tree
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, src / name)
    # every package folder of the checkout (a top-level agents/ left by a merge would show)
    for pkg in sorted(p.parent for p in ROOT.glob("*/__init__.py")):
        shutil.copytree(
            pkg,
            src / pkg.name,
            ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc"),
        )
    t0 = time.perf_counter()
    # no build isolation and no index: the build backend of this environment, no network
    pip = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index"]
    res = subprocess.run(
        [*pip, "-q", "-w", str(tmp_path / "dist"), str(src)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    (wheel,) = (tmp_path / "dist").glob("rigid_env-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names}
    assert top == {"rigid_env", wheel.name.split("-py")[0] + ".dist-info"}, sorted(top)
    assert "rigid_env/agents/ppo.py" in names and "rigid_env/baselines/fim.py" in names
    assert "rigid_env/py.typed" in names
    info = [n for n in names if n.endswith(".dist-info/top_level.txt")]
    for n in info:
        assert zipfile.ZipFile(wheel).read(n).decode().split() == ["rigid_env"]
    entry = [n for n in names if n.endswith(".dist-info/entry_points.txt")]
    assert entry and "rigid_env.cli:main" in zipfile.ZipFile(wheel).read(entry[0]).decode()
    print(json.dumps({"wheel_build_s": round(time.perf_counter() - t0, 1)}))
