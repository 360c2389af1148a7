from __future__ import annotations

import numpy as np
import pytest

from rigid_env.core.channel import mean_rss, sample_rss
from rigid_env.core.config import ScenarioConfig


def test_mean_rss_follows_the_path_loss_model() -> None:
    cfg = ScenarioConfig()
    target = np.zeros(2)
    # P0 = 3 dBm at s0 = 1 m, -20 dB per decade for beta = 2
    pos = np.array([[1.0, 0.0], [10.0, 0.0], [0.0, 100.0], [0.3, 0.0]])
    np.testing.assert_allclose(mean_rss(pos, target, cfg), [3.0, -17.0, -37.0, 3.0])


@pytest.mark.parametrize("sigma", [0.0, 2.0, 5.0, 8.0])
def test_shadowing_mean_and_std_match_the_config(sigma: float) -> None:
    cfg = ScenarioConfig(shadowing_std_db=sigma)
    rng = np.random.default_rng(1)
    pos = np.tile([[30.0, 40.0]], (200_000, 1))
    noise = sample_rss(rng, pos, np.zeros(2), cfg) - mean_rss(pos, np.zeros(2), cfg)
    n = noise.size
    # 5-sigma bands of the sample mean and sample std of a Gaussian
    assert abs(noise.mean()) <= 5 * max(sigma, 1e-12) / np.sqrt(n)
    assert abs(noise.std() - sigma) <= 5 * sigma / np.sqrt(2 * n) + 1e-12


def test_sampling_is_reproducible_from_the_generator() -> None:
    cfg = ScenarioConfig()
    pos = np.random.default_rng(0).uniform(-100, 100, (10, 2))
    a = sample_rss(np.random.default_rng(3), pos, np.zeros(2), cfg)
    b = sample_rss(np.random.default_rng(3), pos, np.zeros(2), cfg)
    np.testing.assert_array_equal(a, b)
