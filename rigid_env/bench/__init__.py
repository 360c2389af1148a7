"""The benchmarks behind ``rigid-env bench ...``: timings, written as JSON and figures.

:mod:`~rigid_env.bench.env` (``bench env``: env steps per second, the first step's start-up,
the estimator's accuracy), :mod:`~rigid_env.bench.vector` (``bench vector``: the batched env
against a loop of single envs and against MPE2 / VMAS) and :mod:`~rigid_env.bench.planners`
(``bench planners``: decision times of the planners' solvers).
"""
