"""The evaluation figures: legends that do not cover the curves, curves that stay distinct."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rigid_env.evaluation import figures


@pytest.mark.parametrize("n", [3, 20])
def test_legend_moves_outside_and_colours_stay_distinct_for_many_curves(n: int) -> None:
    import matplotlib.pyplot as plt

    fig, ax = figures._figure("t", n)
    t = np.arange(10.0)
    lines = [ax.plot(t, t * (i + 1), label=f"p{i}")[0] for i in range(n)]
    ax.axhline(1.0, label="ref")
    figures._legend(fig, ax, "lower right", "policy")
    styles = {(line.get_color(), line.get_linestyle()) for line in lines}
    assert len(styles) == n  # no two curves look alike
    if n > figures._INSIDE_LEGEND_MAX:
        assert ax.get_legend() is None and len(fig.legends) == 1
        assert len(fig.legends[0].get_texts()) == n + 1
    else:
        assert ax.get_legend() is not None and not fig.legends
    plt.close(fig)


def test_success_rate_figure_with_a_suite_sized_legend(tmp_path: Path) -> None:
    t = np.arange(201.0)
    rates = {f"policy-{i}": np.clip(t / (40.0 + i), 0.0, 1.0) for i in range(20)}
    out = figures.plot_success_rate(tmp_path / "sr.png", t, rates, episodes=250)
    assert out.is_file() and out.stat().st_size > 10_000
