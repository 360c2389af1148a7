from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

# CI runs fewer examples to stay well inside its time budget; locally use the default profile.
settings.register_profile(
    "ci", max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile(
    "dev", max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("ci" if os.environ.get("CI") else "dev")
