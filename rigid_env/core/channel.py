"""RSS channel: log-distance path loss with log-normal shadowing (numpy only).

``P = P0 - 10 beta log10(max(s, s0) / s0) + N(0, sigma^2)`` [dBm]
(Lee & Seo, arXiv 2502.11278, eq. (1); the clamp ``s >= s0`` is ours, see docs/method.md).
"""

from __future__ import annotations

import numpy as np

from rigid_env._types import FloatArray
from rigid_env.core.config import ScenarioConfig

__all__ = ["log_range_coefficient", "mean_rss", "sample_rss"]


def log_range_coefficient(path_loss_exponent: float) -> float:
    """``c`` with ``10 beta log10(s / s0) = c ln(s^2 / s0^2)``: ``c = 5 beta / ln 10``.

    Working with squared distances avoids a square root per measurement and per grid cell.
    """
    return 5.0 * path_loss_exponent / float(np.log(10.0))


def mean_rss(positions: FloatArray, target: FloatArray, cfg: ScenarioConfig) -> FloatArray:
    """Noise-free RSS [dBm] at ``positions`` (..., 2) from a target at ``target`` (..., 2)."""
    d = np.asarray(positions, dtype=np.float64) - np.asarray(target, dtype=np.float64)
    s0 = cfg.reference_distance_m
    s2 = np.maximum(np.einsum("...i,...i->...", d, d), s0 * s0) / (s0 * s0)
    return np.asarray(cfg.tx_power_dbm - log_range_coefficient(cfg.path_loss_exponent) * np.log(s2))


def sample_rss(
    rng: np.random.Generator, positions: FloatArray, target: FloatArray, cfg: ScenarioConfig
) -> FloatArray:
    """Measured RSS [dBm]: :func:`mean_rss` plus shadowing drawn from ``rng``.

    One standard-normal draw per measurement, in the order of ``positions`` (C order), so a
    batched env and a single env with the same generator see the same noise.
    """
    mean = mean_rss(positions, target, cfg)
    return np.asarray(mean + cfg.shadowing_std_db * rng.standard_normal(mean.shape))
