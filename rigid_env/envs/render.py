"""Matplotlib drawing of an episode (imported lazily: the envs do not need matplotlib to run).

One picture: each UAV's trajectory and current heading, the true target, the estimate with
its 2-sigma Cramer-Rao ellipse, the 50 m success circle, and optionally the log-likelihood
surface of the estimator's grid.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from rigid_env.core.simulation import Simulation

__all__ = ["Renderer", "draw_episode"]

_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink")


def _ellipse_points(centre: np.ndarray, cov: np.ndarray, nsig: float = 2.0) -> np.ndarray:
    lam, vec = np.linalg.eigh(cov)
    t = np.linspace(0.0, 2.0 * np.pi, 100)
    circle = np.stack((np.cos(t), np.sin(t)))
    return np.asarray(
        centre[:, None] + vec @ (nsig * np.sqrt(np.maximum(lam, 0.0))[:, None] * circle)
    )


def draw_episode(ax: Any, sim: Simulation, b: int = 0, *, likelihood: bool = False) -> None:
    """Draw episode ``b`` of ``sim`` on the matplotlib axes ``ax``."""
    cfg = sim.scenario
    I = sim.num_uavs
    n_ep = int(sim.epoch[b]) + 1
    traj = sim.hist_pos[b, : n_ep * I].reshape(n_ep, I, 2)
    if likelihood:
        est = sim.estimator
        ll = est.log_likelihood(b)
        ll = ll - ll.max()
        h = est.config.grid_spacing_m
        ax.imshow(
            np.maximum(ll, -50.0),
            origin="lower",
            extent=(
                est.grid_x[0] - h / 2,
                est.grid_x[-1] + h / 2,
                est.grid_y[0] - h / 2,
                est.grid_y[-1] + h / 2,
            ),
            cmap="Greys",
            alpha=0.6,
            zorder=0,
        )
    for i in range(I):
        c = _COLOURS[i % len(_COLOURS)]
        ax.plot(traj[:, i, 0], traj[:, i, 1], "-", color=c, lw=1.2, label=f"UAV {i}")
        ax.plot(*traj[0, i], "s", color=c, ms=4)
        h = sim.headings[b, i]
        ax.annotate(
            "",
            xy=traj[-1, i] + 20.0 * np.array([np.cos(h), np.sin(h)]),
            xytext=traj[-1, i],
            arrowprops={"arrowstyle": "->", "color": c, "lw": 1.5},
        )
    tgt, xh = sim.target[b], sim.estimate[b]
    t = np.linspace(0.0, 2.0 * np.pi, 100)
    r = cfg.success_radius_m
    ax.plot(tgt[0] + r * np.cos(t), tgt[1] + r * np.sin(t), ":", color="tab:green", lw=1.0)
    ax.plot(*tgt, "*", color="tab:red", ms=14, label="target", zorder=5)
    ax.plot(*xh, "X", color="black", ms=9, label="estimate", zorder=6)
    ell = _ellipse_points(xh, sim.covariance[b])
    ax.plot(ell[0], ell[1], "-", color="black", lw=1.0, label="2σ CRLB")
    x0, x1, y0, y1 = sim.estimator_config.region_m
    pts = np.concatenate((traj.reshape(-1, 2), tgt[None], xh[None]))
    lo = np.minimum(pts.min(axis=0) - 60.0, [x0, y0] if likelihood else np.inf)
    hi = np.maximum(pts.max(axis=0) + 60.0, [x1, y1] if likelihood else -np.inf)
    span = float(np.max(hi - lo))
    mid = 0.5 * (lo + hi)
    ax.set_xlim(mid[0] - span / 2, mid[0] + span / 2)
    ax.set_ylim(mid[1] - span / 2, mid[1] + span / 2)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    status = "success" if sim.error[b] <= r else "searching"
    ax.set_title(
        f"epoch {int(sim.epoch[b])}  t = {int(sim.epoch[b]) * cfg.epoch_s:.0f} s  "
        f"error {sim.error[b]:.1f} m ({status})"
    )
    ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    ax.grid(True, lw=0.3, alpha=0.5)


class Renderer:
    """Keeps one figure and redraws it; returns RGB arrays or shows a window."""

    def __init__(self, *, human: bool = False, size_in: float = 5.0, dpi: int = 100) -> None:
        self.human = human
        if human:
            import matplotlib.pyplot as plt

            plt.ion()
            self.fig = plt.figure(figsize=(size_in, size_in), dpi=dpi)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.fig = Figure(figsize=(size_in, size_in), dpi=dpi)
            FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_subplot(1, 1, 1)

    def draw(self, sim: Simulation, b: int = 0, *, likelihood: bool = False) -> np.ndarray | None:
        self.ax.clear()
        draw_episode(self.ax, sim, b, likelihood=likelihood)
        self.fig.tight_layout()
        self.fig.canvas.draw()
        if self.human:
            import matplotlib.pyplot as plt

            plt.pause(0.001)
            return None
        buf = np.asarray(self.fig.canvas.buffer_rgba())  # type: ignore[attr-defined]
        return np.array(buf[..., :3])

    def close(self) -> None:
        if self.human:
            import matplotlib.pyplot as plt

            plt.close(self.fig)
