from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from hypothesis import HealthCheck, settings

from rigid_env.bench_planners import blas_threads

# CI runs fewer examples to stay well inside its time budget; locally use the default profile.
settings.register_profile(
    "ci", max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile(
    "dev", max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("ci" if os.environ.get("CI") else "dev")


@pytest.fixture(scope="module")
def one_blas_thread() -> Iterator[None]:
    """Limit OpenBLAS to one thread: threading makes small matrices 10-30x slower here.

    Modules full of small linear algebra use it with
    ``pytestmark = pytest.mark.usefixtures("one_blas_thread")``.
    """
    with blas_threads(1):
        yield
