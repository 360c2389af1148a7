"""The experiment: :class:`EvaluationConfig` (what is run, not how) and its seeds.

Episode ``e`` uses the seed :func:`episode_seed` ``(base_seed, e)`` for every policy (common
random numbers: the same shadowing draws wherever the UAVs fly alike). The workers, the backend
and the output folder are options of the run (:func:`~rigid_env.evaluation.run_evaluation`),
not of the experiment, so that a run resumed with other workers is the same experiment.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from rigid_env.core.config import (
    EstimatorConfig,
    ScenarioConfig,
    check_compatible,
    estimator_for,
)
from rigid_env.evaluation.policies import PAPER_POLICIES, PolicySpec

__all__ = [
    "HELDOUT_BASE_SEED",
    "LEADERBOARD_BASE_SEED",
    "MAX_BOOTSTRAP_DRAWS",
    "MAX_EPISODES",
    "MAX_RECORD_ROWS",
    "VALIDATION_BASE_SEED",
    "EvaluationConfig",
    "Phase",
    "episode_seed",
]

MAX_EPISODES = 10**6
"""Most Monte Carlo episodes per policy (the paper's experiment runs 250)."""
MAX_RECORD_ROWS = 10**7
"""Most per-epoch records of an experiment, ``episodes * policies * (horizon_epochs + 1)``
(the paper's: 250 * 5 * 121 = 151,250). The report holds every record in memory (about
0.5 kB each as Python lists: 10**7 is some 5 GB), and at a few ms per epoch it is days of
CPU time; a larger study runs as several experiments (other ``base_seed``)."""
MAX_BOOTSTRAP_DRAWS = 10**8
"""Most ``bootstrap_samples * episodes``: each interval draws an index array of that size
(8 bytes an entry: 800 MB)."""

Phase = Literal["mc", "timing"]
"""The two phases of an experiment: Monte Carlo accuracy episodes and literal-solver timing."""


LEADERBOARD_BASE_SEED = 0
"""The base seed of the leaderboard's episodes (``rigid-env suite``'s default ``--seed``)."""
HELDOUT_BASE_SEED = 1
"""The base seed of the held-out check (``results/suite/make.sh heldout``): runs picked on the
leaderboard's episodes, again on other episodes."""
VALIDATION_BASE_SEED = 2
"""The base seed of the validation episodes on which ``rigid-env select`` picks each
scenario's learned run (:mod:`~rigid_env.evaluation.selection`): neither the leaderboard's
nor the held-out's, so that the pick is made on episodes that the leaderboard does not
score."""


def episode_seed(base_seed: int, episode: int) -> int:
    """The seed of episode ``episode``, the same for every policy (a 32-bit integer).

    Derived with :class:`numpy.random.SeedSequence` from ``(base_seed, episode)``, so that the
    seeds of neighbouring episodes and base seeds are statistically independent.

    >>> episode_seed(0, 0) == episode_seed(0, 0) != episode_seed(0, 1)
    True
    """
    if base_seed < 0 or episode < 0:
        raise ValueError(f"base_seed and episode must be >= 0, got {base_seed}, {episode}")
    ss = np.random.SeedSequence(entropy=int(base_seed), spawn_key=(int(episode),))
    return int(ss.generate_state(1, dtype=np.uint32)[0])


@dataclass(frozen=True, kw_only=True)
class EvaluationConfig:
    """One experiment: what is run (not how: workers and backend are run options)."""

    policies: tuple[PolicySpec, ...] = tuple(PolicySpec.parse(p) for p in PAPER_POLICIES)
    """the policies, each with a unique label"""
    episodes: int = 250
    """Monte Carlo episodes per policy"""
    base_seed: int = 0
    """episode e uses episode_seed(base_seed, e), for every policy"""
    timing_episodes: int = 1
    """episodes per policy with the literal solvers, for the decision-time figure (0: none)"""
    timing_horizon_epochs: int | None = 40
    """horizon of the timing episodes (None: the scenario's); the literal Full SVD and R take
    seconds per decision beyond about 100 measurements (``rigid-env bench planners`` times
    them up to 200, and the fast solvers up to 1,000)"""
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    """the scenario (paper defaults)"""
    estimator: EstimatorConfig | None = None
    """the target estimator (None: :func:`~rigid_env.core.config.estimator_for` the scenario,
    whose search region is the target region when the target is drawn uniformly)"""
    report_times_s: tuple[float, ...] = (30.0, 60.0, 120.0)
    """times at which the summary reports the success rate [s]"""
    bootstrap_samples: int = 2000
    """bootstrap resamples of the confidence intervals"""
    bootstrap_seed: int = 0
    """seed of the bootstrap's Generator"""

    def __post_init__(self) -> None:
        pols = tuple(self.policies)
        if not pols:
            raise ValueError("policies must name at least one policy")
        labels = [p.label for p in pols]
        dup = sorted({x for x in labels if labels.count(x) > 1})
        if dup:
            raise ValueError(f"policy labels must be unique, got {dup} more than once")
        object.__setattr__(self, "policies", pols)
        for name in ("episodes", "timing_episodes", "base_seed", "bootstrap_seed"):
            v = getattr(self, name)
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral) or v < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
            object.__setattr__(self, name, int(v))  # numpy integers too, stored as int
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes!r}")
        if self.episodes > MAX_EPISODES:
            raise ValueError(
                f"episodes must be <= {MAX_EPISODES:,} (MAX_EPISODES), got {self.episodes!r}: "
                "run a larger study as several experiments (another base_seed)"
            )
        bs = self.bootstrap_samples
        if isinstance(bs, (bool, np.bool_)) or not isinstance(bs, numbers.Integral) or bs < 1:
            raise ValueError(f"bootstrap_samples must be an integer >= 1, got {bs!r}")
        object.__setattr__(self, "bootstrap_samples", int(bs))
        if bs * self.episodes > MAX_BOOTSTRAP_DRAWS:
            raise ValueError(
                f"bootstrap_samples * episodes must be <= {MAX_BOOTSTRAP_DRAWS:,} (an index "
                f"array of that size per interval), got {bs} * {self.episodes}"
            )
        times = tuple(float(t) for t in self.report_times_s)
        if any(not math.isfinite(t) or t < 0 for t in times):
            raise ValueError(f"report_times_s must be finite and >= 0, got {times!r}")
        object.__setattr__(self, "report_times_s", times)
        th = self.timing_horizon_epochs
        if th is not None and (
            isinstance(th, (bool, np.bool_)) or not isinstance(th, numbers.Integral) or th < 1
        ):
            raise ValueError(f"timing_horizon_epochs must be an integer >= 1 or None, got {th!r}")
        if th is not None:
            object.__setattr__(self, "timing_horizon_epochs", int(th))
        est = estimator_for(self.scenario, self.estimator)
        object.__setattr__(self, "estimator", est)
        check_compatible(self.scenario, est)
        rows = self.episodes * len(pols) * (self.scenario.horizon_epochs + 1)
        if rows > MAX_RECORD_ROWS:
            raise ValueError(
                f"episodes * policies * (horizon_epochs + 1) must be <= {MAX_RECORD_ROWS:,} "
                f"(the report holds every per-epoch record in memory, ~0.5 kB each), got "
                f"{self.episodes} * {len(pols)} * {self.scenario.horizon_epochs + 1} = "
                f"{rows:,}: run fewer episodes per experiment"
            )

    def phase_scenario(self, phase: str) -> ScenarioConfig:
        """The scenario of a phase: the timing phase may use a shorter horizon."""
        if phase == "timing" and self.timing_horizon_epochs is not None:
            return dataclasses.replace(self.scenario, horizon_epochs=self.timing_horizon_epochs)
        return self.scenario

    def seeds(self) -> list[int]:
        """The seed of every episode."""
        return [episode_seed(self.base_seed, e) for e in range(self.episodes)]

    def to_json(self) -> dict[str, Any]:
        assert self.estimator is not None  # resolved in __post_init__
        return {
            "policies": [p.to_json() for p in self.policies],
            "episodes": self.episodes,
            "base_seed": self.base_seed,
            "timing_episodes": self.timing_episodes,
            "timing_horizon_epochs": self.timing_horizon_epochs,
            "scenario": dataclasses.asdict(self.scenario),
            "estimator": dataclasses.asdict(self.estimator),
            "report_times_s": list(self.report_times_s),
            "bootstrap_samples": self.bootstrap_samples,
            "bootstrap_seed": self.bootstrap_seed,
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> EvaluationConfig:
        def tup(v: Any) -> Any:
            return tuple(tup(x) for x in v) if isinstance(v, list) else v

        return cls(
            policies=tuple(PolicySpec.from_json(p) for p in d["policies"]),
            episodes=d["episodes"],
            base_seed=d["base_seed"],
            timing_episodes=d["timing_episodes"],
            timing_horizon_epochs=d.get("timing_horizon_epochs"),
            scenario=ScenarioConfig(**{k: tup(v) for k, v in d["scenario"].items()}),
            estimator=EstimatorConfig(**{k: tup(v) for k, v in d["estimator"].items()}),
            report_times_s=tuple(d["report_times_s"]),
            bootstrap_samples=d["bootstrap_samples"],
            bootstrap_seed=d["bootstrap_seed"],
        )
