from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from hypothesis import HealthCheck, settings

from rigid_env.bench.planners import blas_threads

# Hypothesis profiles. Select one with `--hypothesis-profile NAME` (wins) or the environment
# variable RIGID_ENV_HYPOTHESIS_PROFILE; the default is "ci" when $CI is set, else "dev".
#   ci      derandomized (the same examples on every run and machine) and no example database,
#           so that a CI result depends on the code alone; fewer examples to stay in budget
#   dev     random examples (seeded by --hypothesis-seed), the local .hypothesis/ database
#           replays a failure until it is fixed
#   random  fresh random examples and no database, more of them: the non-blocking CI step
#           that looks for failures the fixed examples miss
_COMMON = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow]}
settings.register_profile(
    "ci", max_examples=25, derandomize=True, database=None, print_blob=True, **_COMMON
)
settings.register_profile("dev", max_examples=50, **_COMMON)
settings.register_profile(
    "random", max_examples=100, derandomize=False, database=None, print_blob=True, **_COMMON
)
settings.load_profile(
    os.environ.get("RIGID_ENV_HYPOTHESIS_PROFILE") or ("ci" if os.environ.get("CI") else "dev")
)


@pytest.fixture(scope="module")
def one_blas_thread() -> Iterator[None]:
    """Limit OpenBLAS to one thread: threading makes small matrices 10-30x slower here.

    Modules full of small linear algebra use it with
    ``pytestmark = pytest.mark.usefixtures("one_blas_thread")``.
    """
    with blas_threads(1):
        yield
