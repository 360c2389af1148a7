"""The kernels' numba cache under hostile conditions (issue 22, rows 1, 2, 5, 6, 7).

Each case runs ``tests/kernel_cache_probe.py`` in a fresh process on a copy of the package
under ``tmp_path`` (so that the cache "beside the package" lies there too), with ``HOME`` and
``NUMBA_CACHE_DIR`` pointed under ``tmp_path``. The copy starts from this process's warm cache
(the cache does not depend on the path it lies at), so that only the kernels a fault hits
compile. The reference: :func:`kernel_cache_probe.ref_hash`, the same in every case.

Read-only folders are ``chmod -R a-w``; as root (which ignores modes) the probe runs under
``setpriv`` without ``CAP_DAC_OVERRIDE``.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from kernel_cache_probe import ref_hash

import rigid_env
from rigid_env.core.kernels import _cache, kernel_cache_dir

_PROBE = Path(__file__).with_name("kernel_cache_probe.py")
_ROOT = os.geteuid() == 0
_SETPRIV = shutil.which("setpriv")


@dataclass(frozen=True)
class Warm:
    src: Path  # a copy of rigid_env/ (planners included) whose in-tree kernel cache is warm
    ref: str  # ref_hash() of this process
    hit_names: list[str]  # the kernels a warm run of the rollout loads ("module.qualname")


def _copy_package(dst: Path) -> Path:
    dst.mkdir(parents=True)
    skip = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(Path(rigid_env.__file__).parent, dst / "rigid_env", ignore=skip)
    return dst


def _in_tree(src: Path) -> Path:
    return src / "rigid_env" / "core" / "kernels" / "__pycache__" / "rigid-env"


def _set_writable(paths: list[Path], writable: bool) -> None:
    for top in paths:
        for p in [top, *top.rglob("*")]:
            mode = p.stat().st_mode
            w = stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH
            p.chmod((mode | stat.S_IWUSR) if writable else (mode & ~w))


@pytest.fixture
def read_only() -> Iterator[list[Path]]:
    """Append folders to make read-only for the probe; they are made writable again after."""
    if _ROOT and _SETPRIV is None:
        pytest.skip("running as root without setpriv: read-only folders cannot be simulated")
    paths: list[Path] = []
    yield paths
    _set_writable(paths, True)


def probe(
    src: Path,
    home: Path,
    *args: str,
    numba_cache_dir: Path | None = None,
    read_only: Sequence[Path] = (),
) -> dict[str, Any]:
    """Run the probe on the package copy ``src``; its JSON line."""
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(PYTHONPATH=str(src), HOME=str(home))
    if numba_cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(numba_cache_dir)
    cmd = [sys.executable, str(_PROBE), *args]
    if read_only:
        _set_writable(list(read_only), False)
        if _ROOT:
            assert _SETPRIV is not None
            cmd = [_SETPRIV, "--bounding-set", "-dac_override", "--inh-caps", "-dac_override", *cmd]
    done = subprocess.run(
        cmd, env=env, cwd=home.parent, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-3000:]
    out: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    assert Path(out["file"]).is_relative_to(src), out["file"]  # the copy, not the checkout
    return out


@pytest.fixture(scope="module")
def warm(tmp_path_factory: pytest.TempPathFactory) -> Warm:
    """This process's warm cache, copied beside a copy of the package; checked by one run."""
    ref = ref_hash()  # compiles or loads the rollout's kernels into this process's cache
    here = kernel_cache_dir()
    if here is None:
        pytest.skip("this process runs its kernels uncached: no warm cache to copy")
    base = tmp_path_factory.mktemp("warm")
    src = _copy_package(base / "src")
    shutil.copytree(here, _in_tree(src) / here.name)
    (base / "home").mkdir()
    out = probe(src, base / "home", "--rollout")
    assert out["cache"] == str(_in_tree(src) / here.name)
    assert out["misses"] == 0 and out["hits"] > 0, out  # a copied cache loads
    assert out["hash"] == ref and out["warnings"] == []
    return Warm(src=src, ref=ref, hit_names=out["hit_names"])


def _fresh(warm: Warm, tmp_path: Path) -> tuple[Path, Path, Path]:
    """A writable copy of the warm package, an empty home, and the copy's cache folder."""
    src = tmp_path / "src"
    shutil.copytree(warm.src, src)
    (tmp_path / "home").mkdir()
    (folder,) = _in_tree(src).iterdir()
    return src, tmp_path / "home", folder


def _cheap(warm: Warm) -> tuple[str, str]:
    """Two kernels the rollout loads that recompile in about a second each (the cases that
    break their cache files stay fast; the parallel epoch_batch takes 15 s)."""
    names = ("epoch.epoch_serial", "epoch.observe_batch")
    assert set(names) <= set(warm.hit_names), warm.hit_names
    return names


def _files(folder: Path, name: str, ext: str) -> list[Path]:
    found = sorted(folder.glob(f"{name}-*.{ext}"))
    assert found, f"no {ext} file of {name} in {folder}"
    return found


def _mark(folder: Path, age_s: float) -> None:
    folder.mkdir(parents=True)
    marker = folder / _cache.MARKER
    marker.write_text(f"{_cache._MARKER_HEAD}\n")
    os.utime(marker, (time.time() - age_s,) * 2)


def test_prune_removes_only_its_own_old_folders(tmp_path: Path) -> None:
    """Row 1: a user's ``rigid-env-*`` folders, unmarked ones and the recent versions stay."""
    src = _copy_package(tmp_path / "src")
    (tmp_path / "home").mkdir()
    nc = tmp_path / "numba"
    (nc / "rigid-env-runs" / ".git").mkdir(parents=True)  # a user's checkout
    (nc / "rigid-env-runs" / ".git" / "HEAD").write_text("ref: refs/heads/main\n")
    (nc / "rigid-env-0123456789abcdef").mkdir()  # an earlier release's layout (unmarked)
    unmarked = nc / "rigid-env" / "00000000000000ff"  # named like a tag, not made by us
    unmarked.mkdir(parents=True)
    (unmarked / "data.txt").write_text("keep me")
    ages = {f"{i:016x}": 3600.0 * (i + 1) for i in range(6)}  # six other versions, newest first
    for tag, age in ages.items():
        _mark(nc / "rigid-env" / tag, age)
    out = probe(src, tmp_path / "home", numba_cache_dir=nc)
    assert (nc / "rigid-env-runs" / ".git" / "HEAD").read_text() == "ref: refs/heads/main\n"
    assert (nc / "rigid-env-0123456789abcdef").is_dir()
    assert (unmarked / "data.txt").read_text() == "keep me"
    assert out["cache"] is not None and Path(out["cache"]).parent == nc / "rigid-env"
    kept = sorted(p.name for p in (nc / "rigid-env").iterdir() if p.name in ages)
    assert kept == sorted(ages)[: _cache.KEEP - 1]  # the current one and the 3 most recent


@pytest.mark.parametrize("home", [None, "", "relative/home"])
def test_no_home_folder_means_no_user_cache(
    monkeypatch: pytest.MonkeyPatch, home: str | None
) -> None:
    """No HOME (unset without a passwd entry, empty, relative): only the folder beside the
    package, never ``/.cache`` nor the current folder; an absolute XDG_CACHE_HOME still works."""
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/xdg")  # ignored, as the XDG spec says
    if home is None:
        monkeypatch.delenv("HOME")

        def no_home(cls: type[Path]) -> Path:
            raise RuntimeError("Could not determine home directory.")

        monkeypatch.setattr(Path, "home", classmethod(no_home))
    else:
        monkeypatch.setenv("HOME", home)
    beside = _cache._HERE / "__pycache__" / "rigid-env"
    assert _cache._parents() == ([beside], [beside])
    monkeypatch.setenv("XDG_CACHE_HOME", "/xdg")
    user = Path("/xdg/rigid-env/numba")
    assert _cache._parents() == ([beside, user], [beside, user])


def test_read_only_install_uses_its_warm_cache(
    warm: Warm, tmp_path: Path, read_only: list[Path]
) -> None:
    """Row 2: read-only site-packages with a warm cache: loaded, with or without a HOME."""
    src, home, folder = _fresh(warm, tmp_path)
    ro_home = tmp_path / "ro-home"
    ro_home.mkdir()
    read_only += [src, ro_home]
    for h in (ro_home, home):  # an unwritable HOME (crashed), a writable one (recompiled)
        out = probe(src, h, "--rollout", read_only=read_only)
        assert out["cache"] == str(folder)
        assert out["misses"] == 0, out
        assert out["hash"] == warm.ref and out["warnings"] == []
    assert list(home.iterdir()) == []  # nothing written to the user's cache


def test_corrupt_cache_files_recompile_once_and_are_rewritten(warm: Warm, tmp_path: Path) -> None:
    """Row 5: an empty ``.nbi``, a truncated ``.nbc``, a flipped byte: recompiled, repaired."""
    src, home, folder = _fresh(warm, tmp_path)
    a, b = _cheap(warm)
    _files(folder, a, "nbi")[0].write_bytes(b"")
    for nbc in _files(folder, b, "nbc"):  # one per compiled signature
        nbc.write_bytes(nbc.read_bytes()[: nbc.stat().st_size // 2])
    out = probe(src, home, "--rollout")
    assert out["hash"] == warm.ref
    assert out["misses"] >= 2, out
    assert len(out["warnings"]) == 1 and str(folder) in out["warnings"][0], out["warnings"]
    for nbc in _files(folder, a, "nbc"):  # rewritten by that run; a flip that still unpickles
        blob = bytearray(nbc.read_bytes())
        blob[len(blob) // 2] ^= 0x01
        nbc.write_bytes(bytes(blob))
    out = probe(src, home, "--rollout")
    assert out["hash"] == warm.ref and out["misses"] >= 1, out
    assert len(out["warnings"]) == 1 and "checksum" in out["warnings"][0], out["warnings"]
    again = probe(src, home, "--rollout")  # the broken entries were rewritten
    assert again["hash"] == warm.ref and again["misses"] == 0 and again["warnings"] == []


def test_full_disk_runs_uncached_with_one_warning(warm: Warm, tmp_path: Path) -> None:
    """Row 6: the cache cannot be written (``ENOSPC``): the kernels compile, run, warn once."""
    src, home, folder = _fresh(warm, tmp_path)
    for name in _cheap(warm):
        for f in folder.glob(f"{name}-*"):
            f.unlink()
    out = probe(src, home, "--rollout", "--enospc")
    assert out["hash"] == warm.ref
    assert out["misses"] >= 2, out
    assert len(out["warnings"]) == 1 and str(folder) in out["warnings"][0], out["warnings"]
    assert "cannot be written" in out["warnings"][0]
    assert not [f for name in _cheap(warm) for f in folder.glob(f"{name}-*")]


def test_read_only_numba_cache_dir_never_falls_back(
    warm: Warm, tmp_path: Path, read_only: list[Path]
) -> None:
    """Row 7: a read-only ``NUMBA_CACHE_DIR`` warm for other sources, a kernel edited.

    numba used to fall back to the unhashed ``__pycache__`` beside the kernels (where it loaded
    code compiled from the old callee); every kernel must be cached in the folder of the new
    sources' hash, or not at all.
    """
    src, home, folder = _fresh(warm, tmp_path)
    nc = tmp_path / "numba"
    shutil.copytree(folder, nc / "rigid-env" / folder.name)  # warm, for the sources before
    shutil.rmtree(_in_tree(src))
    with open(src / "rigid_env" / "core" / "kernels" / "rigidity.py", "a") as f:
        f.write("\n# an edited callee\n")
    read_only.append(nc)
    out = probe(src, home, numba_cache_dir=nc, read_only=read_only)
    assert out["cache"] is None  # the only place it may write is read-only
    assert out["cache_paths"] == ["None"], out["cache_paths"]  # no kernel has a cache
    assert len(out["warnings"]) == 1 and str(nc) in out["warnings"][0], out["warnings"]
    # the same, unedited: the read-only warm cache is used as it is
    shutil.copy2(
        warm.src / "rigid_env" / "core" / "kernels" / "rigidity.py",
        src / "rigid_env" / "core" / "kernels" / "rigidity.py",
    )
    out = probe(src, home, "--rollout", numba_cache_dir=nc, read_only=read_only)
    assert out["cache"] == str(nc / "rigid-env" / folder.name)
    assert out["misses"] == 0 and out["hash"] == warm.ref and out["warnings"] == []
