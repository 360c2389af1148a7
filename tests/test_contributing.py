"""docs/contributing.md: its lists and the CLI help's match the registries; its motion recipe,
followed in this file alone, gives a target motion that runs in every view."""

from __future__ import annotations

import argparse
import math
import re
from pathlib import Path

import numpy as np
import pytest

import rigid_env
from rigid_env import SCENARIOS
from rigid_env.baselines import available_policies
from rigid_env.cli import build_parser
from rigid_env.core.config import REWARD_KINDS, ScenarioConfig
from rigid_env.core.motion import TARGET_MOTIONS, register_target_motion
from rigid_env.envs.pettingzoo_env import parallel_env
from rigid_env.envs.scenarios import Scenario
from rigid_env.envs.vector_env import RSSLocalizationVectorEnv

DOC = Path(__file__).resolve().parents[1] / "docs" / "contributing.md"


def _table(header: str) -> list[str]:
    """The first column (a `code` name) of the markdown table whose header starts `| header |`."""
    lines = DOC.read_text().splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith(f"| {header} |"))
    names = []
    for ln in lines[start + 2 :]:
        if not ln.startswith("|"):
            break
        names.append(re.match(r"\| `([^`]+)` \|", ln).group(1))  # type: ignore[union-attr]
    return names


BUILTIN_MOTIONS = ("static", "random_walk", "waypoints")


def test_the_docs_tables_are_the_registries() -> None:
    assert sorted(_table("planner")) == sorted(available_policies())
    assert _table("scenario") == list(SCENARIOS)
    assert _table("motion") == list(BUILTIN_MOTIONS)
    assert set(BUILTIN_MOTIONS) <= set(TARGET_MOTIONS)
    assert sorted(_table("reward")) == sorted(REWARD_KINDS)


def _subparser(name: str) -> argparse.ArgumentParser:
    p = build_parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]  # type: ignore[no-any-return]


def _option(parser: argparse.ArgumentParser, flag: str) -> argparse.Action:
    return next(a for a in parser._actions if flag in a.option_strings)


def test_the_cli_help_lists_are_the_registries() -> None:
    epilog = _subparser("evaluate").epilog or ""
    block = epilog.split("planners (rigid_env.baselines.PLANNERS):\n", 1)[1].split("\n\n", 1)[0]
    listed = [ln.split()[0] for ln in block.splitlines() if re.match(r"    \S", ln)]
    assert sorted(listed) == sorted(available_policies())
    assert sorted(_option(_subparser("suite"), "--scenario").choices) == sorted(SCENARIOS)  # type: ignore[arg-type]
    assert list(_option(_subparser("train"), "--reward").choices) == list(REWARD_KINDS)  # type: ignore[arg-type]
    motion_help = _option(_subparser("evaluate"), "--target-motion").help or ""
    for name in BUILTIN_MOTIONS:
        assert f'"{name}"' in motion_help, name


# ---- the recipe "add a target motion", followed here (no package file touched) -------------


def circle_path(
    rng: np.random.Generator, start: np.ndarray, scenario: ScenarioConfig
) -> np.ndarray:
    """The target circles at target_speed_mps on a 30 m circle through its start, in a
    direction drawn from rng (one uniform)."""
    H, r = scenario.horizon_epochs, 30.0
    sign = 1.0 if rng.uniform() < 0.5 else -1.0
    w = sign * scenario.target_speed_mps * scenario.epoch_s / r
    a = np.arange(H + 1) * w
    centre = np.asarray(start) - (r, 0.0)
    return np.stack((centre[0] + r * np.cos(a), centre[1] + r * np.sin(a)), axis=1)


if "test_circle" not in TARGET_MOTIONS:
    register_target_motion("test_circle", circle_path)

CIRCLING = Scenario(
    id="rigid_env_test/RSSSearchCircling-v0",
    title="circling target (test)",
    tests="a target circling at walking speed: the recipe's example",
    kwargs={"target_sampling": "uniform", "target_motion": "test_circle", "horizon_epochs": 30},
)


def test_a_registered_motion_runs_the_same_in_every_view() -> None:
    cfg = CIRCLING.config()
    actions = np.random.default_rng(1).integers(0, 41, size=(cfg.horizon_epochs, 2))
    seeds = [3, 4]
    gym_paths, pz_paths = [], []
    for s in seeds:
        env = rigid_env.RSSLocalizationEnv(config=cfg)
        env.reset(seed=s)
        pz = parallel_env(config=cfg)
        pz.reset(seed=s)
        g, p = [env.sim.target[0].copy()], [pz.sim.target[0].copy()]
        for a in actions:
            env.step(a)
            pz.step({n: int(a[i]) for i, n in enumerate(pz.possible_agents)})
            g.append(env.sim.target[0].copy())
            p.append(pz.sim.target[0].copy())
        gym_paths.append(np.array(g))
        pz_paths.append(np.array(p))
    np.testing.assert_array_equal(np.stack(pz_paths), np.stack(gym_paths))
    vec = RSSLocalizationVectorEnv(num_envs=2, config=cfg)
    vec.reset(seed=seeds)
    v = [vec.sim.target.copy()]
    for a in actions[:-1]:  # the last step would autoreset nothing yet; stop one before
        vec.step(np.repeat(a[None], 2, axis=0))
        v.append(vec.sim.target.copy())
    np.testing.assert_array_equal(np.stack(v, 1), np.stack(gym_paths)[:, :-1])
    # it is the registered model's trajectory, at walking speed on a 30 m circle
    steps = np.hypot(*np.diff(gym_paths[0], axis=0).T)
    assert steps == pytest.approx(2 * 30.0 * math.sin(1.4 / 60.0))
    start = gym_paths[0][0]
    assert np.hypot(*(gym_paths[0] - (start - (30.0, 0.0))).T) == pytest.approx(30.0)


def test_a_motion_name_is_registered_once() -> None:
    with pytest.raises(ValueError, match="already registered"):
        register_target_motion("random_walk", circle_path)
    with pytest.raises(ValueError, match="target_motion"):
        ScenarioConfig(target_motion="no_such_motion")
