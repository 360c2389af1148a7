"""``rigid-env warmup`` runs every kernel path once (and so leaves numba's cache warm)."""

from __future__ import annotations

import pytest

from rigid_env.cli import main


def test_warmup_runs_every_path(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["warmup"]) == 0
    assert "kernels compiled or loaded in" in capsys.readouterr().out
