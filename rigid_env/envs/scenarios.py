"""The benchmark suite: registered scenarios, each testing something named.

``rigid_env.SCENARIOS`` maps each Gymnasium id to a :class:`Scenario`: the
:class:`~rigid_env.core.config.ScenarioConfig` fields it sets (its ``kwargs``, which Gymnasium's
registry passes to the env) and what it tests. Every id is registered on import of
``rigid_env``, with its horizon as the spec's ``max_episode_steps``; the horizon is the paper's
200 epochs in every scenario, so search times compare across them.

=====================================  ===================================================
id                                     what it tests
=====================================  ===================================================
``rigid_env/RSSLocalization-v0``       the paper's scenario (target fixed at the origin)
``rigid_env/RSSSearch-v0``             search: the target drawn uniformly in a 500 m square
``rigid_env/RSSSearchHarsh-v0``        the search under 8 dB shadowing
``rigid_env/RSSSearchTeam-v0``         four UAVs, the target anywhere in an 800 m square
``rigid_env/RSSSearchSeparated-v0``    the search from two bases 250 m apart
=====================================  ===================================================

>>> sorted(SCENARIOS)[:2]
['rigid_env/RSSLocalization-v0', 'rigid_env/RSSSearch-v0']
>>> SCENARIOS["rigid_env/RSSSearch-v0"].config().target_sampling
'uniform'
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from rigid_env.core.config import ScenarioConfig

__all__ = ["SCENARIOS", "Scenario", "scenario_slug"]


@dataclass(frozen=True)
class Scenario:
    """One registered scenario of the suite."""

    id: str
    """the Gymnasium id"""
    title: str
    """a short name for tables"""
    tests: str
    """what the scenario tests, and why policies should differ on it"""
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    """the ScenarioConfig fields it sets (the registry's kwargs)"""

    def config(self) -> ScenarioConfig:
        """The scenario's :class:`~rigid_env.core.config.ScenarioConfig`."""
        return ScenarioConfig(**dict(self.kwargs))

    def parallel_env(self, **kwargs: Any) -> Any:
        """The scenario as a PettingZoo parallel env (kwargs: as ``rigid_env.parallel_env``)."""
        from rigid_env.envs.pettingzoo_env import parallel_env

        return parallel_env(config=self.config(), **kwargs)


def scenario_slug(scenario_id: str) -> str:
    """A folder name for a scenario id: ``rigid_env/RSSSearch-v0`` -> ``RSSSearch-v0``."""
    return scenario_id.split("/")[-1]


_SCENARIOS = (
    Scenario(
        id="rigid_env/RSSLocalization-v0",
        title="paper",
        tests="The paper's experiment (Lee & Seo): two UAVs from one base, the target fixed at "
        "the origin. Kept for comparison with the paper; a learned policy can memorise the way "
        "to the fixed target, so it no longer separates learned policies from the oracle.",
    ),
    Scenario(
        id="rigid_env/RSSSearch-v0",
        title="search",
        tests="The search task: the target drawn uniformly in the 500 m square around the "
        "origin each episode, so a policy must locate it from the measurements rather than "
        "fly to a known place. The planners, random flight and learned policies differ here.",
        kwargs={"target_sampling": "uniform"},
    ),
    Scenario(
        id="rigid_env/RSSSearchHarsh-v0",
        title="harsh channel",
        tests="The search under 8 dB log-normal shadowing (5 dB in the paper): one RSS fixes the "
        "range only to within a factor of about 2.5, so measurement geometry, which the FIM "
        "and rigidity planners optimise, matters more and mirror ambiguities last longer.",
        kwargs={"target_sampling": "uniform", "shadowing_std_db": 8.0},
    ),
    Scenario(
        id="rigid_env/RSSSearchTeam-v0",
        title="team of 4, wide area",
        tests="Four UAVs from one base, the target anywhere in an 800 m square: the sequential "
        "planners at a larger team (4 x 41 candidates per decision), the PettingZoo shared "
        "policy with more agents, and how a team spreads out to cover a wider area.",
        kwargs={
            "num_uavs": 4,
            "target_sampling": "uniform",
            "target_region_m": (-400.0, 400.0, -400.0, 400.0),
        },
    ),
    Scenario(
        id="rigid_env/RSSSearchSeparated-v0",
        title="separated bases",
        tests="The search from two bases 250 m apart, (-125, -125) and (125, -125): a "
        "favourable start geometry in which two bearings cross from the first epoch, where the "
        "paper reports that the FIM planner does well; it tests whether the advantage of "
        "geometry-aware planning survives when the start already provides geometry.",
        kwargs={
            "target_sampling": "uniform",
            "start_positions_m": ((-125.0, -125.0), (125.0, -125.0)),
        },
    ),
)

SCENARIOS: Mapping[str, Scenario] = MappingProxyType({s.id: s for s in _SCENARIOS})
"""The suite: Gymnasium id -> :class:`Scenario` (read-only)."""
