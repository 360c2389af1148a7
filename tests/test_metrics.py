"""Metrics on hand-built error traces (answers computed by hand)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rigid_env.evaluation import metrics

# 5 episodes x 6 epochs (epoch_s = 2 s); success: error <= 50 m
ERRORS = np.array(
    [
        [300.0, 120.0, 40.0, 30.0, 20.0, 10.0],  # first success at epoch 2 -> 4 s
        [300.0, 45.0, 60.0, 30.0, 20.0, 10.0],  # epoch 1 -> 2 s (then loses it once)
        [300.0, 200.0, 100.0, 50.0, 40.0, 30.0],  # epoch 3 (50 m counts) -> 6 s
        [300.0, 200.0, 100.0, 80.0, 45.0, 40.0],  # epoch 4 -> 8 s
        [300.0, 250.0, 200.0, 150.0, 100.0, 90.0],  # never -> inf
    ]
)


def test_success_rate_by_hand() -> None:
    rate = metrics.success_rate(ERRORS, 50.0)
    np.testing.assert_allclose(rate, [0.0, 0.2, 0.2, 0.6, 0.8, 0.8])


def test_t80_by_hand() -> None:
    rate = metrics.success_rate(ERRORS, 50.0)
    assert metrics.first_time_at_least(rate, 0.8, epoch_s=2.0) == 8.0
    assert metrics.first_time_at_least(rate, 0.5, epoch_s=2.0) == 6.0
    assert metrics.first_time_at_least(rate, 0.9, epoch_s=2.0) == math.inf


def test_search_times_by_hand() -> None:
    st = metrics.search_times(ERRORS, 50.0, epoch_s=2.0)
    assert st.tolist() == [4.0, 2.0, 6.0, 8.0, math.inf]


def test_censored_quantiles_by_hand() -> None:
    st = [4.0, 2.0, 6.0, 8.0, math.inf]
    # sorted 2, 4, 6, 8, inf: median = 3rd of 5; p90 needs ceil(4.5) = 5th -> censored
    assert metrics.censored_quantile(st, 0.5) == 6.0
    assert metrics.censored_quantile(st, 0.8) == 8.0
    assert metrics.censored_quantile(st, 0.9) == math.inf
    # even n: the lower middle value (the time by which half the episodes succeeded)
    assert metrics.censored_quantile([10.0, 20.0, 30.0, math.inf], 0.5) == 20.0
    assert metrics.censored_quantile([10.0, math.inf, math.inf, math.inf], 0.5) == math.inf
    assert math.isnan(metrics.censored_quantile([], 0.5))


def test_rmse_by_hand() -> None:
    final = ERRORS[:, -1]  # 10, 10, 30, 40, 90 -> mean square (100+100+900+1600+8100)/5 = 2160
    assert metrics.rmse(final) == pytest.approx(math.sqrt(2160.0))
    r = metrics.rmse(ERRORS)
    assert r.shape == (6,)
    assert r[0] == pytest.approx(300.0)


def test_wilson_interval_known_values() -> None:
    # Wilson 95 % for 8/10: (0.4902, 0.9433) (Newcombe 1998, table I style values)
    lo, hi = metrics.wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4)
    assert hi == pytest.approx(0.9433, abs=1e-4)
    lo, hi = metrics.wilson_interval(0, 5)
    assert lo == 0.0
    assert hi == pytest.approx(0.4345, abs=1e-4)
    assert metrics.wilson_interval(5, 5)[1] == 1.0
    with pytest.raises(ValueError, match="successes"):
        metrics.wilson_interval(6, 5)


def _wilson_closed_form(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The closed form metrics.wilson_interval used before scipy.stats (the oracle)."""
    p = k / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return (max(0.0, centre - half), min(1.0, centre + half))


@pytest.mark.parametrize(
    ("k", "n"), [(0, 1), (1, 1), (0, 5), (8, 10), (5, 5), (1, 250), (123, 250), (249, 250)]
)
def test_wilson_interval_matches_the_former_closed_form(k: int, n: int) -> None:
    lo, hi = metrics.wilson_interval(k, n)
    want = _wilson_closed_form(k, n)
    assert lo == pytest.approx(want[0], abs=1e-14)
    assert hi == pytest.approx(want[1], abs=1e-14)


def test_bootstrap_is_seeded_and_brackets_the_statistic() -> None:
    x = np.arange(100, dtype=np.float64)
    a = metrics.bootstrap_ci(x, lambda v: float(np.mean(v)), np.random.default_rng(1))
    b = metrics.bootstrap_ci(x, lambda v: float(np.mean(v)), np.random.default_rng(1))
    assert a == b
    assert a[0] < 49.5 < a[1]
    # standard error of the mean ~ 29 / 10: the 95 % interval is about +-5.7 wide
    assert 3.0 < 49.5 - a[0] < 9.0


def test_summarize_by_hand() -> None:
    s = metrics.summarize(
        ERRORS,
        radius=50.0,
        epoch_s=2.0,
        report_times_s=(2.0, 6.0, 100.0),
        decision_times_s=[0.1, 0.2, 0.3, 0.4, 0.5],
        rng=np.random.default_rng(0),
        bootstrap_samples=200,
    )
    assert s["episodes"] == 5
    assert s["t80_s"] == 8.0
    assert s["search_time_median_s"] == 6.0
    assert s["search_time_p90_s"] is None  # infinite: JSON null
    assert s["success_ever"] == pytest.approx(0.8)
    at = s["success_rate_at"]
    assert at["2"]["rate"] == pytest.approx(0.2)
    assert at["6"]["rate"] == pytest.approx(0.6)
    assert at["100"] is None  # beyond the horizon
    assert s["success_rate_horizon"]["rate"] == pytest.approx(0.8)
    assert s["final_rmse_m"] == pytest.approx(math.sqrt(2160.0))
    assert s["mean_decision_time_s"] == pytest.approx(0.3)
    lo, hi = s["final_rmse_ci_m"]
    assert lo <= s["final_rmse_m"] <= hi
