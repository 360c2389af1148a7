"""Monte Carlo evaluation of the planners: common random numbers, resumable, parallel.

One *experiment* (:class:`EvaluationConfig`) is a list of policies (:class:`PolicySpec`), a
number of episodes, a base seed and the scenario. Episode ``e`` uses the seed
:func:`episode_seed` ``(base_seed, e)`` for every policy (common random numbers: the same
shadowing draws wherever the UAVs fly alike); the env and the policy's own Generator are both
seeded with it. :func:`run_evaluation` runs it into a folder: a Monte Carlo phase and a timing
phase with the literal solvers, one file per finished episode (so a killed run resumes), then
``records.csv.gz``, ``timing.csv.gz``, ``episodes.csv``, ``summary.json`` / ``summary.md`` and
the figures under ``figures/``.

The harness, one module per concern (each imports only those above it):

=================  ===========================================================================
``policies``       :class:`PolicySpec` (``--policy``) and :data:`PAPER_POLICIES`
``config``         :class:`EvaluationConfig` (the experiment) and :func:`episode_seed`
``runner``         :func:`run_episode`, the tasks and the records' columns
``store``          the output folder, the per-episode files, the CSV tables
``executors``      local worker processes or Ray tasks
``report``         the merged tables, ``summary.json`` / ``summary.md``, the figures
``orchestrate``    :func:`run_evaluation`: the folder, both phases, the report
=================  ===========================================================================

Beside it: :mod:`~rigid_env.evaluation.metrics` (rates, censored search times, intervals),
:mod:`~rigid_env.evaluation.figures`, :mod:`~rigid_env.evaluation.oracle` (the suite's
cheating reference policy), :mod:`~rigid_env.evaluation.suite` (every reference policy on
every scenario, and the leaderboard) and :mod:`~rigid_env.evaluation.selection` (each
scenario's learned run picked on validation episodes, for the leaderboard).
"""

from __future__ import annotations

from rigid_env.evaluation.config import EvaluationConfig, Phase, episode_seed
from rigid_env.evaluation.executors import Backend
from rigid_env.evaluation.orchestrate import EvaluationResult, run_evaluation
from rigid_env.evaluation.policies import PAPER_POLICIES, PolicySpec
from rigid_env.evaluation.report import format_table
from rigid_env.evaluation.runner import (
    COLUMNS,
    EPISODE_COLUMNS,
    WALL_TIME_COLUMNS,
    Failure,
    run_episode,
)
from rigid_env.evaluation.store import CSV_FLOAT_FORMAT, read_csv

__all__ = [
    "COLUMNS",
    "CSV_FLOAT_FORMAT",
    "EPISODE_COLUMNS",
    "PAPER_POLICIES",
    "WALL_TIME_COLUMNS",
    "Backend",
    "EvaluationConfig",
    "EvaluationResult",
    "Failure",
    "Phase",
    "PolicySpec",
    "episode_seed",
    "format_table",
    "read_csv",
    "run_episode",
    "run_evaluation",
]
