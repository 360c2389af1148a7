"""The module paths of the flat layout, kept working: ``rigid_env.gym_env`` is the module
``rigid_env.envs.gym_env``, with a DeprecationWarning.

``rigid_env`` was one folder of modules until it was grouped by layer (``core/``, ``envs/``,
``evaluation/``, ``bench/``). Code, pickles, SB3 model files and Gymnasium spec JSON (its
``entry_point`` strings) written before may name the old paths. :data:`MOVED` maps each old name
to its new one; an import finder (:func:`install`, called by ``rigid_env/__init__.py``) answers
an old name with the new module itself, the same object, so that ``isinstance`` checks,
monkeypatching and pickles see one module. A submodule of a moved package follows its package
(``rigid_env.evaluate.x`` would be ``rigid_env.evaluation.x``). One warning per old name and
process: the first import of it warns, later ones find it in ``sys.modules``.

The planners and the learning agents were the top-level packages ``baselines`` and ``agents``
until they moved into the package (``rigid_env.baselines``, ``rigid_env.agents``: one top-level
name, see docs/method.md, "Import names"). :data:`TOP_LEVEL` keeps the old names working where
nothing else provides them: a second finder, put *last* on :data:`sys.meta_path`, answers
``agents`` and ``baselines`` only after every other finder (a real package of that name on
``sys.path``, a user's ``agents/`` folder, OpenAI Baselines) has said no; their submodules
(``baselines.fim``) then follow the package, through the first finder, as the same module objects.

>>> import warnings
>>> import rigid_env.envs.gym_env
>>> with warnings.catch_warnings():
...     warnings.simplefilter("ignore", DeprecationWarning)
...     import rigid_env.gym_env
>>> rigid_env.gym_env is rigid_env.envs.gym_env
True
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import os
import sys
import warnings
from collections.abc import Sequence
from types import FrameType, ModuleType
from typing import Any

__all__ = ["MOVED", "TOP_LEVEL", "install"]

MOVED: dict[str, str] = {
    # the simulation and its numerical layers
    "rigid_env.channel": "rigid_env.core.channel",
    "rigid_env.config": "rigid_env.core.config",
    "rigid_env.estimator": "rigid_env.core.estimator",
    "rigid_env.fim": "rigid_env.core.fim",
    # the numba kernels (their modules follow: rigid_env.kernels.epoch, ...)
    "rigid_env.kernels": "rigid_env.core.kernels",
    "rigid_env.info": "rigid_env.core.info",
    "rigid_env.kinematics": "rigid_env.core.kinematics",
    "rigid_env.observation": "rigid_env.core.observation",
    "rigid_env.rigidity": "rigid_env.core.rigidity",
    # the former re-export of sigma_k_batch, which lives in core.rigidity
    "rigid_env.rigidity_batch": "rigid_env.core.rigidity",
    "rigid_env.simulation": "rigid_env.core.simulation",
    "rigid_env.state": "rigid_env.core.state",
    # the env views
    "rigid_env.gym_env": "rigid_env.envs.gym_env",
    "rigid_env.pettingzoo_env": "rigid_env.envs.pettingzoo_env",
    "rigid_env.render": "rigid_env.envs.render",
    "rigid_env.scenarios": "rigid_env.envs.scenarios",
    "rigid_env.vector_env": "rigid_env.envs.vector_env",
    # the evaluation harness (evaluate.py is now a package of one module per concern)
    "rigid_env.evaluate": "rigid_env.evaluation",
    "rigid_env.figures": "rigid_env.evaluation.figures",
    "rigid_env.metrics": "rigid_env.evaluation.metrics",
    "rigid_env.oracle": "rigid_env.evaluation.oracle",
    "rigid_env.suite": "rigid_env.evaluation.suite",
    # the benchmarks
    "rigid_env.bench_env": "rigid_env.bench.env",
    "rigid_env.bench_planners": "rigid_env.bench.planners",
    "rigid_env.bench_vector": "rigid_env.bench.vector",
}
"""Old dotted module name -> the module's name now."""

TOP_LEVEL: dict[str, str] = {
    "agents": "rigid_env.agents",
    "baselines": "rigid_env.baselines",
}
"""The old top-level packages -> their names now: aliases only where no other package of that
name is found (their finder is the last one on :data:`sys.meta_path`)."""


def _aliased(head: str) -> bool:
    """Whether ``sys.modules[head]`` is the alias of our package (not a foreign ``agents``)."""
    module = sys.modules.get(head)
    return module is not None and module is sys.modules.get(TOP_LEVEL[head])


def _leftover_folders_only(name: str) -> bool:
    """Whether all that ``sys.path`` holds of ``name`` is folders with nothing but
    ``__pycache__`` in them: what ``git pull`` of the move leaves of ``agents/`` and
    ``baselines/`` in a checkout. The path finder would import them as an empty namespace
    package ahead of the alias (then ``agents.ppo`` is not found); they are nobody's code."""
    try:
        spec = importlib.machinery.PathFinder.find_spec(name)
    except (ImportError, ValueError):
        return False
    if spec is None or spec.origin not in (None, "namespace"):
        return False  # nothing there, or a real module or package: it wins
    folders = list(spec.submodule_search_locations or ())
    try:
        return bool(folders) and all(
            {e.name for e in os.scandir(f)} <= {"__pycache__"} for f in folders
        )
    except OSError:
        return False


def new_name(old: str) -> str | None:
    """The name ``old`` now has: by :data:`MOVED`, or under a moved package; None if not moved."""
    if old in MOVED:
        return MOVED[old]
    parts = old.split(".")
    if parts[0] in TOP_LEVEL:
        return ".".join([TOP_LEVEL[parts[0]], *parts[1:]])
    for i in range(len(parts) - 1, 1, -1):
        head = ".".join(parts[:i])
        if head in MOVED:
            return ".".join([MOVED[head], *parts[i:]])
    return None


# The frames between the importing code and the warning: the import system's own (frozen,
# which warnings.warn skips itself), importlib.import_module, and rigid_env's import hooks.
_OWN_FILES = (
    os.path.normcase(os.path.abspath(__file__)),
    os.path.normcase(os.path.join(os.path.dirname(os.path.abspath(__file__)), "__init__.py")),
    os.path.normcase(os.path.abspath(importlib.__file__ or "")),
)


def _skipped_by_warn(frame: FrameType) -> bool:
    """The frames that ``warnings.warn`` does not count in ``stacklevel`` (the import system)."""
    name = frame.f_code.co_filename
    return "importlib" in name and "_bootstrap" in name


def _importer_stacklevel() -> int:
    """``stacklevel`` for :func:`warnings.warn` called in :func:`_warn`: the importing code."""
    level = 2  # 1: _warn; 2: its caller (the loader)
    frame: FrameType | None = sys._getframe(2)
    while frame is not None and (
        _skipped_by_warn(frame) or os.path.normcase(frame.f_code.co_filename) in _OWN_FILES
    ):
        frame = frame.f_back
        if frame is not None and not _skipped_by_warn(frame):
            level += 1
    return level


def _warn(old: str, new: str) -> None:
    since = (
        "rigid_env was grouped into subpackages"
        if old.startswith("rigid_env.")
        else "the planners and agents moved into rigid_env"
    )
    warnings.warn(
        f"{old} is deprecated since {since}: use {new}",
        DeprecationWarning,
        stacklevel=_importer_stacklevel(),
    )


class _AliasLoader(importlib.abc.Loader):
    """Loads an old name as the new module (which it imports under its own name first)."""

    def __init__(self) -> None:
        self._own_specs: dict[str, importlib.machinery.ModuleSpec | None] = {}

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        new = new_name(spec.name)
        assert new is not None, spec.name  # the finder makes specs for moved names only
        module = importlib.import_module(new)
        # the import system sets module.__spec__ to the alias's next, whatever the module
        # had: keep the module's own for exec_module to put back
        self._own_specs[module.__name__] = module.__spec__
        _warn(spec.name, new)
        return module

    def exec_module(self, module: ModuleType) -> None:
        # The module ran when it was imported under its new name; only its own __spec__
        # (its name and file, which importlib.reload and multiprocessing read) is restored.
        module.__spec__ = self._own_specs.pop(module.__name__, module.__spec__)


class _AliasFinder(importlib.abc.MetaPathFinder):
    """Finds the old names of :data:`MOVED` (and names under them), and the submodules of an
    aliased :data:`TOP_LEVEL` package (``baselines.fim`` once ``baselines`` is our alias:
    first, or the path finder would load ``rigid_env/baselines/fim.py`` again as a second
    module); nothing else."""

    def find_spec(
        self,
        fullname: str,
        path: Sequence[str] | None = None,
        target: ModuleType | None = None,
    ) -> importlib.machinery.ModuleSpec | None:
        head, dot, _ = fullname.partition(".")
        if head in TOP_LEVEL:
            if not dot:
                # the top-level name waits for every other finder (_TopLevelAliasFinder), but
                # for a leftover folder of the old layout, which is nobody's package
                if _leftover_folders_only(fullname):
                    return importlib.machinery.ModuleSpec(fullname, _LOADER, is_package=True)
                return None
            if not _aliased(head):
                return None
        elif head != "rigid_env" or not dot:
            return None
        new = new_name(fullname)
        if new is None:
            return None
        # under a moved package, only a module that exists: otherwise the usual
        # ModuleNotFoundError, with the name as the user wrote it
        if fullname not in MOVED:
            try:
                if importlib.util.find_spec(new) is None:
                    return None
            except (ImportError, AttributeError, ValueError):  # e.g. a parent is no package
                return None
        return importlib.machinery.ModuleSpec(fullname, _LOADER)


class _TopLevelAliasFinder(importlib.abc.MetaPathFinder):
    """Finds the old top-level names of :data:`TOP_LEVEL` (``agents``, ``baselines``) and
    nothing else; it is the last finder, so it answers only where no other finder found a
    package of that name."""

    def find_spec(
        self,
        fullname: str,
        path: Sequence[str] | None = None,
        target: ModuleType | None = None,
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in TOP_LEVEL:
            return None
        return importlib.machinery.ModuleSpec(fullname, _LOADER, is_package=True)


_LOADER = _AliasLoader()
_FINDER = _AliasFinder()
_TOP_LEVEL_FINDER = _TopLevelAliasFinder()


def install() -> None:
    """Put the finders on :data:`sys.meta_path` (once): the old ``rigid_env.*`` names first,
    ahead of the path finders, and the old top-level names last, after them.

    First, so that a stale file of the old layout left in an installed copy cannot load as a
    second module beside the new one. Last, so that a real ``agents`` or ``baselines``
    package (a user's folder, another distribution) is found before the alias: the alias must
    never shadow someone else's code.
    """
    # by class name: a reloaded _compat has new classes, and one finder of each is enough
    names = {type(f).__name__ for f in sys.meta_path}
    if "_AliasFinder" not in names:
        sys.meta_path.insert(0, _FINDER)
    if "_TopLevelAliasFinder" not in names:
        sys.meta_path.append(_TOP_LEVEL_FINDER)


def package_getattr(name: str) -> Any:
    """``rigid_env.<name>`` for an old module name: the package's ``__getattr__``.

    The flat package imported most of its modules itself, so ``import rigid_env`` then
    ``rigid_env.config.ScenarioConfig`` worked without importing ``rigid_env.config``.
    """
    old = f"rigid_env.{name}"
    if old not in MOVED:
        raise AttributeError(f"module 'rigid_env' has no attribute {name!r}")
    return importlib.import_module(old)
