"""stable-baselines3 callbacks of ``rigid-env train``: episode statistics, checkpoints, progress.

:class:`EpisodeStatsCallback`
    at every rollout's end, logs to TensorBoard (SB3's logger) the mean over the last
    ``window`` finished episodes of each reward term (``info["reward_<term>"]``, summed over
    the episode, so the terms add up to the episode return), the success rate
    (``info["is_success"]``) and the mean search time of the successful episodes
    (``info["search_time_s"]``).
:class:`CheckpointCallback`
    saves ``checkpoints/model_<timesteps>_steps.zip`` whenever the timestep count crosses a
    multiple of the interval (counted from 0, so a resumed run keeps the same grid).
:class:`ProgressCallback`
    a tqdm progress bar (what SB3's own ``progress_bar=True`` uses) over the run's timesteps,
    counted across resumed runs.
"""

from __future__ import annotations

import os
import re
import time
import zipfile
from collections import deque
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from tqdm import tqdm

from rigid_env.agents.curves import append_curve_row, last_wall_time
from rigid_env.core.info import REWARD_TERMS, TASK_TERMS, search_time

__all__ = [
    "CheckpointCallback",
    "EpisodeStatsCallback",
    "ProgressCallback",
    "checkpoint_path",
    "complete_checkpoints",
    "latest_checkpoint",
]

_CKPT_RE = re.compile(r"^model_(\d+)_steps\.zip$")
_CKPT_FILE_RE = re.compile(r"^(model_\d+_steps\.zip(\.corrupt)?|\.tmp-.*\.zip)$")
"""Files of a checkpoint folder that a run writes (``--force`` removes only these)."""


def checkpoint_path(folder: Path, timesteps: int) -> Path:
    """``folder / model_<timesteps>_steps.zip``."""
    return Path(folder) / f"model_{int(timesteps)}_steps.zip"


def latest_checkpoint(folder: Path) -> tuple[Path, int] | None:
    """The checkpoint with the most timesteps in ``folder`` and its count, or None."""
    best: tuple[Path, int] | None = None
    folder = Path(folder)
    if not folder.is_dir():
        return None
    for p in folder.iterdir():
        m = _CKPT_RE.match(p.name)
        if m and (best is None or int(m.group(1)) > best[1]):
            best = (p, int(m.group(1)))
    return best


def _is_complete_zip(path: Path) -> bool:
    """True when ``path`` is a readable zip whose members all pass their CRC check."""
    try:
        with zipfile.ZipFile(path) as z:
            return z.testzip() is None and "data" in z.namelist()
    except (zipfile.BadZipFile, OSError, EOFError, ValueError):
        return False


def complete_checkpoints(folder: Path, *, warn: TextIO | None = None) -> list[tuple[Path, int]]:
    """The complete checkpoints of ``folder``, newest first.

    A checkpoint that is not a complete zip (truncated: a full disk or a kill while an older
    version wrote it in place) is renamed to ``<name>.corrupt`` (reported on ``warn``), so that
    a resume falls back to the newest good one.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return []
    found = sorted(
        ((p, int(m.group(1))) for p in folder.iterdir() if (m := _CKPT_RE.match(p.name))),
        key=lambda t: t[1],
        reverse=True,
    )
    good: list[tuple[Path, int]] = []
    for p, n in found:
        if _is_complete_zip(p):
            good.append((p, n))
            continue
        aside = p.with_name(p.name + ".corrupt")
        os.replace(p, aside)
        if warn is not None:
            warn.write(f"rigid-env: checkpoint {p} is incomplete; moved to {aside.name}\n")
    return good


class EpisodeStatsCallback(BaseCallback):
    """Log reward terms, success rate and search time as means over recent episodes.

    Parameters
    ----------
    window : int
        Finished episodes in each mean (SB3's ``ep_rew_mean`` uses 100).
    group_size : int
        Consecutive VecEnv slots that share one episode (the ``I`` agents of a copy in the
        shared mode, 1 otherwise): each episode is counted once, from its first slot.

    Notes
    -----
    Logged keys: ``episode/reward_<term>`` (episode sum of each reward term),
    ``episode/success_rate`` (fraction of episodes that reached the success radius),
    ``episode/search_time_s`` (mean over the successful ones; absent while none succeeded),
    ``episode/length`` (epochs) and ``episode/count`` (episodes finished so far).

    With ``csv_path``, the same means go as one row per rollout into a CSV file
    (:data:`rigid_env.agents.curves.CURVE_COLUMNS`; appended to, so a resumed run continues the
    file), with the wall time and the env-step throughput of the rollout: the training curves.
    """

    def __init__(
        self,
        *,
        window: int = 100,
        group_size: int = 1,
        csv_path: str | Path | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if window < 1 or group_size < 1:
            raise ValueError(f"window and group_size must be >= 1, got {window}, {group_size}")
        self.window = window
        self.group_size = group_size
        self.csv_path = None if csv_path is None else Path(csv_path)
        self._t_start = 0.0
        self._t_last = 0.0
        self._steps_last = 0
        self._wall_before = 0.0
        self.terms: dict[str, deque[float]] = {}
        self.success: deque[float] = deque(maxlen=window)
        self.search_time: deque[float] = deque(maxlen=window)
        self.length: deque[float] = deque(maxlen=window)
        self.episodes = 0
        self._sums: list[dict[str, float]] = []
        self._len: np.ndarray = np.zeros(0, dtype=np.int64)

    def _on_training_start(self) -> None:
        n = self.training_env.num_envs
        self._sums = [{} for _ in range(n)]
        self._len = np.zeros(n, dtype=np.int64)
        self._t_start = self._t_last = time.perf_counter()
        self._steps_last = self.num_timesteps
        self._wall_before = last_wall_time(self.csv_path)

    def _on_step(self) -> bool:
        infos: list[dict[str, Any]] = self.locals["infos"]
        dones = np.asarray(self.locals["dones"])
        for k in range(0, len(infos), self.group_size):
            info = infos[k]
            sums = self._sums[k]
            for name in REWARD_TERMS:
                key = f"reward_{name}"
                if key in info:
                    sums[name] = sums.get(name, 0.0) + float(info[key])
            self._len[k] += 1
            if dones[k]:
                self._end_episode(k, info)
        return True

    def _end_episode(self, k: int, info: dict[str, Any]) -> None:
        for name, total in self._sums[k].items():
            self.terms.setdefault(name, deque(maxlen=self.window)).append(total)
        st = search_time(info) if "search_time_s" in info else None
        self.success.append(float(st is not None))
        if st is not None:
            self.search_time.append(float(st))
        self.length.append(float(self._len[k]))
        self.episodes += 1
        self._sums[k] = {}
        self._len[k] = 0

    def _on_rollout_end(self) -> None:
        now = time.perf_counter()
        env_steps = (self.num_timesteps - self._steps_last) / self.group_size
        rate = env_steps / (now - self._t_last) if now > self._t_last else float("nan")
        self._t_last, self._steps_last = now, self.num_timesteps
        if not self.success:
            return
        for name, values in self.terms.items():
            self.logger.record(f"episode/reward_{name}", float(np.mean(values)))
        self.logger.record("episode/success_rate", float(np.mean(self.success)))
        if self.search_time:
            self.logger.record("episode/search_time_s", float(np.mean(self.search_time)))
        self.logger.record("episode/length", float(np.mean(self.length)))
        self.logger.record("episode/count", self.episodes)
        self.logger.record("time/env_steps_per_s", rate)
        if self.csv_path is not None:
            ret = sum(float(np.mean(v)) for v in self.terms.values())
            task = sum(float(np.mean(v)) for k, v in self.terms.items() if k in TASK_TERMS)
            row = {
                "timesteps": self.num_timesteps,
                "wall_s": self._wall_before + (now - self._t_start),
                "episodes": self.episodes,
                "return": ret,
                "task_return": task,
                "success_rate": float(np.mean(self.success)),
                "search_time_s": float(np.mean(self.search_time)) if self.search_time else "",
                "length": float(np.mean(self.length)),
                "env_steps_per_s": rate,
            }
            append_curve_row(self.csv_path, row)


class CheckpointCallback(BaseCallback):
    """Save the model whenever ``num_timesteps`` crosses a multiple of ``every``.

    Parameters
    ----------
    folder : path
        Where the checkpoints go (``model_<timesteps>_steps.zip``).
    every : int
        Interval in timesteps (0: never; :meth:`save_now` still works).
    """

    def __init__(self, folder: Path, every: int, verbose: int = 0) -> None:
        super().__init__(verbose)
        if every < 0:
            raise ValueError(f"every must be >= 0, got {every}")
        self.folder = Path(folder)
        self.every = every
        self._last = 0

    def _on_training_start(self) -> None:
        self._last = self.num_timesteps

    def _on_step(self) -> bool:
        if self.every and self.num_timesteps // self.every > self._last // self.every:
            self.save_now()
        return True

    def save_now(self) -> Path:
        """Save a checkpoint at the current timestep count; return its path."""
        self.folder.mkdir(parents=True, exist_ok=True)
        from rigid_env.agents.ppo import save_model

        path = checkpoint_path(self.folder, self.model.num_timesteps)
        save_model(self.model, path)  # atomic: a full disk leaves the older checkpoints intact
        self._last = self.model.num_timesteps
        if self.verbose:
            print(f"saved {path}")
        return path


class ProgressCallback(BaseCallback):
    """A progress bar from the run's first timestep to ``total`` (all runs together)."""

    def __init__(self, total: int, *, desc: str = "train", enabled: bool = True) -> None:
        super().__init__(0)
        self.total = total
        self.desc = desc
        self.enabled = enabled
        self.bar: tqdm[Any] | None = None
        self._shown = 0

    def _on_training_start(self) -> None:
        self.bar = tqdm(total=self.total, desc=self.desc, disable=not self.enabled, unit="step")
        self._shown = min(self.num_timesteps, self.total)
        self.bar.update(self._shown)

    def _on_step(self) -> bool:
        assert self.bar is not None
        now = min(self.num_timesteps, self.total)
        # redraw at most 200 times a run (a terminal redraws on every update)
        if now - self._shown >= max(self.total // 200, 1) or (now == self.total > self._shown):
            self.bar.update(now - self._shown)
            self._shown = now
        return True

    def _on_training_end(self) -> None:
        if self.bar is not None:
            now = min(self.num_timesteps, self.total)
            if now > self._shown:
                self.bar.update(now - self._shown)
                self._shown = now
            self.bar.close()
