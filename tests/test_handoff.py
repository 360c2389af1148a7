"""The handoff of a learned policy to a planner once the estimate is confident
(rigid_env/agents/handoff.py; issue 21, accuracy after success)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rigid_env.agents.handoff import Handoff, crlb_radius_m
from rigid_env.baselines import make_policy
from rigid_env.envs.gym_env import RSSLocalizationEnv
from rigid_env.envs.scenarios import SCENARIOS
from rigid_env.evaluation import PolicySpec

ROOT = Path(__file__).resolve().parents[1]
SEARCH = SCENARIOS["rigid_env/RSSSearch-v0"]
PPO_MODEL = ROOT / "results/suite/models/RSSSearch-v0/central-sparse-s0/model.zip"


@pytest.mark.parametrize(
    ("planner", "crlb", "match"),
    [("fimm", 17.0, "handoff must be one of"), ("fim", 0.0, "handoff_crlb_m"),
     ("fim", float("nan"), "handoff_crlb_m"), ("fim", True, "handoff_crlb_m")],
)  # fmt: skip
def test_bad_handoff_options_are_refused_naming_them(planner: str, crlb: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Handoff(planner, crlb)


def _episode(spec_handoff: PolicySpec, spec_plain: PolicySpec, crlb: float) -> int | None:
    """Step one search episode with the handoff policy; at every epoch its decision must be
    the learned policy's until the Cramer-Rao radius first falls to ``crlb``, the FIM
    planner's from then on. Returns the epoch of the handoff."""
    hp, plain, fim = spec_handoff.make(), spec_plain.make(), make_policy("fim")
    env = RSSLocalizationEnv(SEARCH.config(), estimator=SEARCH.estimator_config())
    env.reset(seed=7)
    for p in (hp, plain, fim):
        p.reset(seed=7)
    handed: int | None = None
    for _ in range(200):
        state = env.state
        if handed is None and crlb_radius_m(state) <= crlb:
            handed = int(state.epoch)
        a = hp.act(state)
        want = fim.act(state) if handed is not None else plain.act(state)
        np.testing.assert_array_equal(a, want)
        env.step(a)
    assert hp.handoff.handed_at == handed
    return handed


def test_ppo_handoff_flies_the_learned_policy_then_fim() -> None:
    pytest.importorskip("stable_baselines3")
    plain = PolicySpec(name="ppo", options=(("path", str(PPO_MODEL)),))
    spec = PolicySpec.parse(f"ppo:path={PPO_MODEL},handoff=fim,handoff_crlb_m=17")
    assert spec.make().handoff.crlb_m == 17.0
    assert PolicySpec.parse(f"ppo:path={PPO_MODEL},handoff=fim").make().handoff.crlb_m == 50.0
    assert dict(spec.options)["handoff"] == "fim"
    handed = _episode(spec, plain, 17.0)
    assert handed is not None and handed > 0  # confident within the horizon


def test_without_handoff_the_policy_is_unchanged() -> None:
    pytest.importorskip("stable_baselines3")
    plain = PolicySpec(name="ppo", options=(("path", str(PPO_MODEL)),))
    assert _episode(plain, plain, -1.0) is None  # a radius never reached: no handoff
