"""pytest's collection of the package modules (``--doctest-modules``): the modules that import an
optional extra at the top are skipped where that extra is not installed (``tests/`` skips its
own tests with ``pytest.importorskip``)."""

from __future__ import annotations

import importlib.util

collect_ignore: list[str] = []
if importlib.util.find_spec("torchrl") is None:  # extra "marl"
    collect_ignore += ["rigid_env/torchrl.py", "rigid_env/envs/torchrl_env.py"]
if importlib.util.find_spec("benchmarl") is None:  # extra "marl"
    collect_ignore += ["rigid_env/benchmarl.py"]
