"""The benchmark suite: registered scenarios, each testing something named.

``rigid_env.SCENARIOS`` maps each Gymnasium id to a :class:`Scenario`: the
:class:`~rigid_env.core.config.ScenarioConfig` fields it sets (its ``kwargs``, which Gymnasium's
registry passes to the env) and what it tests. Every id is registered on import of
``rigid_env``, with its horizon as the spec's ``max_episode_steps``; the horizon is the paper's
200 epochs in every scenario, so search times compare across them.

=========================================  =======================================================
id                                         what it tests
=========================================  =======================================================
``rigid_env/RSSLocalization-v0``           the paper's scenario (target fixed at the origin)
``rigid_env/RSSSearch-v0``                 search: the target drawn uniformly in a 500 m square
``rigid_env/RSSSearchHarsh-v0``            the search under 8 dB shadowing
``rigid_env/RSSSearchTeam-v0``             four UAVs, the target anywhere in an 800 m square
``rigid_env/RSSSearchTeam8-v0``            eight UAVs, the target anywhere in a 1,200 m square
``rigid_env/RSSSearchSeparated-v0``        the search from two bases 250 m apart
``rigid_env/RSSSearchMismatch-v0``         the search when the true channel is not the assumed one
``rigid_env/RSSSearchMoving-v0``           the search for a target walking at 1.4 m/s
``rigid_env/RSSSearchAltitude-v0``         the search with the UAVs flying 60 m above ground
``rigid_env/RSSSearchUnknownPower-v0``     the search for a target of unknown transmit power
``rigid_env/RSSSearchUnknownExponent-v0``  the mismatched channel with the exponent fitted
``rigid_env/RSSSearchTeam8Harsh-v0``       the team of 8 under 8 dB shadowing
=========================================  =======================================================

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

from rigid_env.core.config import EstimatorConfig, ScenarioConfig, estimator_for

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
    estimator: Mapping[str, Any] = field(default_factory=dict)
    """the EstimatorConfig fields it sets: the model the searcher assumes, where the scenario
    is about it (the registry passes them as the env's ``estimator`` keyword; the region stays
    :func:`~rigid_env.core.config.estimator_for`'s). An ``estimator`` given to ``gym.make``,
    :meth:`parallel_env` or ``RSSMultiAgentEnv`` replaces them whole (Gymnasium merges the
    keywords shallowly); the CLI's ``--estimator-*`` options replace them field by field"""

    def config(self) -> ScenarioConfig:
        """The scenario's :class:`~rigid_env.core.config.ScenarioConfig`."""
        return ScenarioConfig(**dict(self.kwargs))

    def estimator_config(self) -> EstimatorConfig:
        """The scenario's estimator: :attr:`estimator`'s fields, the region resolved."""
        return estimator_for(self.config(), dict(self.estimator))

    def registry_kwargs(self) -> dict[str, Any]:
        """The keywords Gymnasium's registry passes to the env: :attr:`kwargs`, and
        ``estimator`` where the scenario sets estimator fields."""
        out = dict(self.kwargs)
        if self.estimator:
            out["estimator"] = dict(self.estimator)
        return out

    def parallel_env(self, **kwargs: Any) -> Any:
        """The scenario as a PettingZoo parallel env (kwargs: as ``rigid_env.parallel_env``)."""
        from rigid_env.envs.pettingzoo_env import parallel_env

        if self.estimator:  # a dict: its region resolved against the overridden config
            kwargs.setdefault("estimator", dict(self.estimator))
        return parallel_env(config=self.config(), **kwargs)


def scenario_slug(scenario_id: str) -> str:
    """A folder name for a scenario id: ``rigid_env/RSSSearch-v0`` -> ``RSSSearch-v0``."""
    return scenario_id.split("/")[-1]


_MISMATCHED_CHANNEL: dict[str, Any] = {
    "target_sampling": "uniform",
    "path_loss_exponent_range": (1.5, 4.1),
    "shadowing_std_range_db": (2.2, 5.3),
}
"""The mismatched channel's episodes (air-to-ground measurement campaigns' ranges of the
exponent and the shadowing std), shared by the mismatched channel and the unknown exponent
(each gets its own copy)."""

_TEAM_OF_8: dict[str, Any] = {
    "num_uavs": 8,
    "target_sampling": "uniform",
    "target_region_m": (-600.0, 600.0, -600.0, 600.0),
}
"""The team of 8's start and target region, shared by the team of 8 and its harsh-channel
variant (each gets its own copy)."""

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
        id="rigid_env/RSSSearchTeam8-v0",
        title="team of 8, wider area",
        tests="Eight UAVs from one base, the target anywhere in a 1,200 m square (2.25 times the "
        "team of 4's area for twice the UAVs): a team large enough to cover the area in "
        "spread-out directions before it has a bearing, where sequential planners weigh 8 x 41 "
        "candidates per decision and a shared policy must tell eight identical starts apart.",
        kwargs=dict(_TEAM_OF_8),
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
    Scenario(
        id="rigid_env/RSSSearchMismatch-v0",
        title="mismatched channel",
        tests="The search when the channel is not the one the estimator and the planners "
        "assume: each episode's true path-loss exponent is drawn from 1.5-4.1 and its "
        "shadowing std from 2.2-5.3 dB (the ranges of air-to-ground measurement campaigns), "
        "while the estimator's likelihood, its Cramer-Rao bound and the FIM and rigidity "
        "planners keep the nominal exponent 2 and 5 dB. It tests which policies survive a "
        "biased range model: an exponent above 2 makes every range look longer, and the "
        "estimate's CRLB no longer bounds its error.",
        kwargs=dict(_MISMATCHED_CHANNEL),
    ),
    Scenario(
        id="rigid_env/RSSSearchMoving-v0",
        title="moving target",
        tests="The search for a person walking at 1.4 m/s, a correlated random walk whose "
        "heading turns by 30 deg (std) per epoch, kept in the 500 m square, while the estimator "
        "assumes a static target (docs/method.md section 1: old measurements are not "
        "down-weighted). It tests whether a policy keeps the estimate within 50 m of a target "
        "that walks about 70 m in a 50 s search: early measurements mislead, and a policy that "
        "keeps measuring near the target tracks it.",
        kwargs={"target_sampling": "uniform", "target_motion": "random_walk"},
    ),
    Scenario(
        id="rigid_env/RSSSearchAltitude-v0",
        title="altitude 60 m",
        tests="The search with the UAVs 60 m above a target on the ground: the channel uses the "
        "3-D range (the estimator, its bound and the planners know the height), so within ~60 m "
        "of the target the RSS hardly changes with the ground distance, and flying over the "
        "target, which the oracle and near-field geometry rely on, tells little. It tests "
        "which policies still locate the target to 50 m when the closest range is 60 m.",
        kwargs={"target_sampling": "uniform", "uav_altitude_m": 60.0},
    ),
    Scenario(
        id="rigid_env/RSSSearchUnknownPower-v0",
        title="unknown transmit power",
        tests="The search for a phone whose transmit power its network's power control sets: "
        "each episode's true P0 is drawn from -7 to 13 dBm (the nominal 3 dBm +- 10 dB) and the "
        "estimator fits it with the position (the ML estimate over position and power, the "
        "three-parameter Cramer-Rao bound; the FIM and rigidity planners on the same model). "
        "Without the power one RSS says nothing about the range, only differences between "
        "measurements do: it tests which policies gather informative differences fastest.",
        kwargs={"target_sampling": "uniform", "tx_power_range_dbm": (-7.0, 13.0)},
        estimator={"transmit_power": "unknown"},
    ),
    Scenario(
        id="rigid_env/RSSSearchUnknownExponent-v0",
        title="unknown path-loss exponent",
        tests="The mismatched channel's episodes (each episode's true path-loss exponent drawn "
        "from 1.5-4.1, its shadowing std from 2.2-5.3 dB) with an estimator that fits the "
        "exponent with the position (the ML estimate over position and exponent, clamped to "
        "[1, 6]; the three-parameter Cramer-Rao bound at the fitted exponent); the FIM and "
        "rigidity planners take the exponent as a nuisance (the Schur complement of the "
        "exponent in their Fisher information). The mismatched channel's remedy: "
        "it tests which policies gather the spread of ranges that tells the exponent apart "
        "from the range.",
        kwargs=dict(_MISMATCHED_CHANNEL),
        estimator={"exponent": "unknown"},
    ),
    Scenario(
        id="rigid_env/RSSSearchTeam8Harsh-v0",
        title="team of 8, harsh channel",
        tests="The team of 8 under 8 dB log-normal shadowing (the harsh channel's): eight UAVs "
        "collect so many measurements under 5 dB that the oracle, random flight and the "
        "planners end close together there; with the noisier channel how the team places its "
        "measurements decides how soon the estimate settles, so the team scenario separates "
        "methods again.",
        kwargs={**_TEAM_OF_8, "shadowing_std_db": 8.0},
    ),
)

SCENARIOS: Mapping[str, Scenario] = MappingProxyType({s.id: s for s in _SCENARIOS})
"""The suite: Gymnasium id -> :class:`Scenario` (read-only)."""
