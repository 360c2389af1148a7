"""Decision-time benchmark of the heuristic planners (the paper's execution-time figure).

:func:`run_planner_bench` times one planning decision (all UAVs, all candidates) of each solver
against the number of measurements, on synthetic :class:`~rigid_env.core.state.PlannerState`
objects (random-walk trajectories of the UAVs from the single base, estimate near the origin),
in one process, and writes ``planners.json`` and ``planners.png``. Every solver decides on the
same states. The json holds the means and medians, the fitted log-log slopes, the paper's
complexity table, the speed ratios against Full SVD and whether each goal is met.

The literal solvers (Full SVD, R, R+S, R+S+V as the paper specifies them: numpy/LAPACK) are
timed on ``repeats`` consecutive states per size, once each (R+S+V, ~2 ms a decision, is
repeated like the compiled solvers, :data:`REPEATED_SOLVERS`, and its "flat beyond 2K" goal is
judged on medians): their cost is the paper's figure and takes up to minutes. The compiled
solvers (:data:`FAST_SOLVERS`: fim, exact, rs_exact, rsv_exact) decide in 0.05-5 ms, where a
3-decision mean swings 2x with the VM's load, so each size's ``repeats`` states are decided
``fast_rounds`` times over (default 30), each round from the same policy state (the pruning
queue as a running planner has it), and the compiled-core goals are judged on the **median**
decision time (``"statistic"`` in each goal says which); the means stay in the json beside the
medians. They are timed first, then the literal floors, then the literal solvers (the json's
order is the solvers' order below).

Timings are single-core by default: :func:`blas_threads` limits numpy's bundled OpenBLAS to
one thread for the run (on small machines its threading makes matrices of a few hundred rows
10-30x *slower*). The json records what was in effect.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import pathlib
import platform
import time
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from rigid_env._types import FloatArray
from rigid_env.core.config import ScenarioConfig
from rigid_env.core.kinematics import advance, turn_offsets
from rigid_env.core.state import PlannerState, _frozen
from rigid_env.fileio import atomic_write

__all__ = [
    "FAST_SOLVERS",
    "PAPER_COMPLEXITY",
    "REPEATED_SOLVERS",
    "blas_threads",
    "literal_floors",
    "run_planner_bench",
    "synthetic_episode",
]

PAPER_COMPLEXITY: dict[str, str] = {
    "full_svd": "O(l * max(m, n) * min(m, n)^2)",
    "r": "O(l * m * n * k)",
    "rs": "O(m * n * k)",
    "rsv": "O(m * n * k) while fewer than K measurements, O(1) otherwise",
}
"""Lee & Seo, Table "Comparison of Computational Complexity" (l candidates, R is m x n)."""

FAST_SOLVERS: tuple[str, ...] = ("fim", "exact", "rs_exact", "rsv_exact")
"""The compiled solvers, timed ``fast_rounds`` times over (the literal ones once)."""
REPEATED_SOLVERS: tuple[str, ...] = (*FAST_SOLVERS, "rsv")
"""The solvers timed ``fast_rounds`` times over: the compiled ones and the literal R+S+V, whose
~2 ms decisions (once each, 3 per size) swung its "flat beyond 2K" ratio from 1.03 to 1.59
between runs; Full SVD, R and R+S take up to seconds per decision and are timed once."""

_OURS_COMPLEXITY: dict[str, str] = {
    "fim": "O(N + l I): J accumulated once, O(1) per candidate",
    "exact": "O(l |V|) per UAV: numba certified Laguerre, O(|V|) per candidate and iteration",
    "rs_exact": "O(|V|) per UAV: exact reference + O(|V|) smooth update per candidate",
    "rsv_exact": "O(K) per UAV: rs_exact on the K retained vertices",
}


@contextlib.contextmanager
def blas_threads(n: int | None) -> Iterator[int | None]:
    """Limit the BLAS libraries (numpy's and scipy's OpenBLAS) to ``n`` threads in the block.

    By threadpoolctl, so no ``OPENBLAS_NUM_THREADS`` is needed. Yields the thread count in
    effect (None: ``n`` is None, or no BLAS library was found).
    """
    if n is None:
        yield None
        return
    import scipy.linalg  # noqa: F401 - load scipy's OpenBLAS too, so that the limit covers it
    from threadpoolctl import threadpool_info, threadpool_limits

    with threadpool_limits(limits=int(n), user_api="blas"):
        counts = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
        yield min(counts) if counts else None


def synthetic_episode(
    rng: np.random.Generator,
    num_epochs: int,
    *,
    config: ScenarioConfig | None = None,
    estimate_std_m: float = 10.0,
) -> list[PlannerState]:
    """Planner states of one synthetic episode, epoch ``0 .. num_epochs - 1``.

    The UAVs start at the scenario's base with its initial heading and turn by a uniform
    random candidate offset each epoch (a random walk); each measures the RSS of a target at
    the origin through the scenario's path-loss model. The estimate is the origin plus
    Gaussian noise of ``estimate_std_m`` per epoch; the covariance is isotropic.

    Returns
    -------
    states : list of PlannerState
        ``states[e]`` holds ``I (e + 1)`` measurements.
    """
    cfg = config if config is not None else ScenarioConfig()
    I = cfg.num_uavs
    offsets = turn_offsets(cfg.turn_limit_deg, cfg.num_headings)
    pos = np.array(cfg.starts(), dtype=np.float64)
    head = np.full(I, math.radians(cfg.initial_heading_deg))
    target = np.asarray(cfg.target_position_m)
    P, H = [pos], [head]
    for _ in range(num_epochs - 1):
        head = head + offsets[rng.integers(0, offsets.size, size=I)]
        pos = advance(pos, head, cfg.step_m)
        P.append(pos)
        H.append(head)
    pos_all = np.stack(P)  # (E, I, 2)
    s = np.maximum(np.linalg.norm(pos_all - target, axis=-1), cfg.reference_distance_m)
    rss = cfg.tx_power_dbm - 10.0 * cfg.path_loss_exponent * np.log10(s / cfg.reference_distance_m)
    rss = rss + cfg.shadowing_std_db * rng.standard_normal(rss.shape)
    est = target + estimate_std_m * rng.standard_normal((num_epochs, 2))
    cov = np.eye(2) * estimate_std_m**2
    uav = np.tile(np.arange(I), num_epochs)
    ep = np.repeat(np.arange(num_epochs), I)
    flat_pos = pos_all.reshape(-1, 2)
    flat_rss = rss.reshape(-1)
    states = []
    for e in range(num_epochs):
        n = I * (e + 1)
        states.append(
            PlannerState(
                epoch=e,
                positions=_frozen(pos_all[e]),
                headings=_frozen(H[e]),
                measurement_positions=_frozen(flat_pos[:n]),
                measurement_rss_dbm=_frozen(flat_rss[:n]),
                measurement_uav=_frozen(uav[:n]),
                measurement_epoch=_frozen(ep[:n]),
                estimate=_frozen(est[e]),
                covariance=_frozen(cov),
                config=cfg,
            )
        )
    return states


def _fit_slope(ns: Sequence[int], ts: Sequence[float]) -> float | None:
    x = np.log(np.asarray(ns, dtype=np.float64))
    y = np.log(np.asarray(ts, dtype=np.float64))
    if x.size < 2:
        return None
    return float(np.polyfit(x, y, 1)[0])


def _time_solver(
    name: str,
    options: dict[str, Any],
    states: list[PlannerState],
    sizes: Sequence[int],
    repeats: int,
    incremental: bool,
    rounds: int = 1,
) -> dict[int, list[float]]:
    """Every timed decision [s] at each measurement count.

    ``repeats`` consecutive states per size, decided ``rounds`` times over; every round starts
    from a copy of the policy as it stood before the first (for a pruning planner: its queue
    fed up to the timed states), so each round times the same decisions.
    """
    import copy

    from rigid_env.baselines import make_policy  # the planners import the core, not the reverse

    policy = make_policy(name, **options)
    # one untimed decision first: loads (or compiles) the numba kernels of the exact solver
    policy.act(states[min(len(states) - 1, 10)])
    policy.reset(seed=0)
    I = states[0].num_uavs
    out: dict[int, list[float]] = {}
    last = -1
    for n in sizes:
        e0 = n // I - 1
        if incremental:
            # feed the episode up to the timed states, as a running planner would see it
            for e in range(last + 1, e0):
                policy.act(states[e])
        policy.pop_records()
        snapshot = copy.deepcopy(policy) if rounds > 1 else policy
        times: list[float] = []
        for k in range(rounds):
            if k:
                policy = copy.deepcopy(snapshot)
            for r in range(repeats):
                policy.act(states[e0 + r])
            times.extend(rec.wall_time_s for rec in policy.pop_records())
        last = e0 + repeats - 1
        out[n] = times
    return out


def literal_floors(
    states: list[PlannerState], *, prune_k: int, ref_n: int, repeats: int = 20
) -> dict[str, Any]:
    """What the literal randomized-SVD solvers cannot avoid, timed on the benchmark's states.

    * ``rsv_lapack_floor_s``: per decision, the QR of the sketch ``Y = R Omega`` and the SVD of
      ``B = Q^T R`` that R+S+V computes for each UAV's reference framework (``K`` retained
      vertices, the UAVs already placed, one free vertex, the target), with the paper's sketch
      ``p = min(2k, n) = n``; median of ``repeats``. No implementation of the algorithm as
      specified decides faster than this.
    * ``rs_ratio_bound``: ``l`` Full SVDs (one per candidate) over one randomized SVD, both of
      the ``ref_n``-measurement framework: R+S replaces the ``l`` SVDs of a UAV's candidates by
      one randomized SVD (plus the cheap smooth update), so this is the most it can gain.
    """
    from rigid_env.core.rigidity import complete_edges, randomized_svd, rigidity_matrix

    rng = np.random.default_rng(0)
    I = states[0].num_uavs
    l = states[0].config.num_headings

    def framework(n_meas: int, i: int) -> FloatArray:
        st = states[n_meas // I - 1]
        pts = np.concatenate(
            (st.measurement_positions[-n_meas:], st.positions[: i + 1], st.estimate[None])
        )
        return rigidity_matrix(pts, complete_edges(pts.shape[0]))

    mats = [framework(prune_k, i) for i in range(I)]
    one_svd = []  # one numpy SVD of the largest pruned rigidity matrix (253 x 46 at K = 20)
    for _ in range(repeats):
        t0 = time.perf_counter()
        np.linalg.svd(mats[-1])
        one_svd.append(time.perf_counter() - t0)
    floor = []
    for _ in range(repeats):
        t = 0.0
        for R in mats:
            n = R.shape[1]
            Y = R @ rng.standard_normal((n, n))
            t0 = time.perf_counter()
            Q, _ = np.linalg.qr(Y)
            np.linalg.svd(Q.T @ R, full_matrices=False)
            t += time.perf_counter() - t0
        floor.append(t)
    R = framework(ref_n, 0)
    t0 = time.perf_counter()
    np.linalg.svd(R, full_matrices=False)
    t_svd = time.perf_counter() - t0
    t0 = time.perf_counter()
    randomized_svd(R, R.shape[1] - 3, rng=rng)
    t_rsvd = time.perf_counter() - t0
    return {
        "rsv_lapack_floor_s": float(np.median(floor)),
        "rsv_reference_shapes": [list(R_.shape) for R_ in mats],
        "svd_pruned_one_s": float(np.median(one_svd)),
        "rs_ratio_bound": l * t_svd / t_rsvd,
        "rs_bound_at_measurements": ref_n,
        "full_svd_one_s": t_svd,
        "randomized_svd_one_s": t_rsvd,
    }


def run_planner_bench(
    out_dir: pathlib.Path,
    *,
    quick: bool = False,
    seed: int = 0,
    prune_k: int = 20,
    slow_sizes: Sequence[int] | None = None,
    fast_sizes: Sequence[int] | None = None,
    repeats: int | None = None,
    threads: int | None = 1,
    fast_rounds: int | None = None,
    scenario: ScenarioConfig | None = None,
) -> dict[str, Any]:
    """Time every planner's decision against the number of measurements; write json + png.

    Parameters
    ----------
    out_dir : pathlib.Path
        Receives ``planners.json`` and ``planners.png`` (created if missing).
    quick : bool
        Small sizes and one repeat (seconds; for tests).
    seed : int
        Seed of the synthetic episode and of the policies.
    prune_k : int
        ``K`` of ``rsv``.
    slow_sizes, fast_sizes : sequence of int, optional
        Measurement counts (multiples of the number of UAVs) for the slow solvers (full_svd,
        r, rs: dense ``m x n`` rigidity matrices) and the fast ones (rsv, fim, exact,
        rs_exact, rsv_exact). Defaults: 10 ... 200 and 10 ... 1000.
    repeats : int, optional
        Decisions timed per size (consecutive epochs); default 3 (1 when quick). Full SVD and R
        take one decision of tens of seconds at 200 measurements, so they get
        ``max(1, repeats // 3)`` beyond 100.
    fast_rounds : int, optional
        Times the compiled solvers and the literal R+S+V (:data:`REPEATED_SOLVERS`) decide
        each size's ``repeats`` states; default 30 (2 when quick). The other literal solvers
        decide them once.
    threads : int, optional
        BLAS threads during the timing (:func:`blas_threads`); default 1 (one core). None
        leaves the process setting.
    scenario : ScenarioConfig, optional
        The scenario of the synthetic episode (its UAVs, base, channel); default the paper's.
        The sizes must be multiples of its number of UAVs.

    Returns
    -------
    report : dict
        What ``planners.json`` holds.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if quick:
        slow = list(slow_sizes or (10, 20, 40))
        fast = list(fast_sizes or (10, 20, 40, 80, 120))
        reps = repeats or 1
        rounds = fast_rounds or 2
    else:
        slow = list(slow_sizes or (10, 20, 50, 100, 200))
        fast = list(fast_sizes or (10, 20, 40, 60, 100, 200, 400, 700, 1000))
        reps = repeats or 3
        rounds = fast_rounds or 30
    cfg = scenario if scenario is not None else ScenarioConfig()
    I = cfg.num_uavs
    if I != 2:  # the default sizes, rounded up to whole epochs of this team
        if slow_sizes is None:
            slow = sorted({-(-n // I) * I for n in slow})
        if fast_sizes is None:
            fast = sorted({-(-n // I) * I for n in fast})
    for n in (*slow, *fast):
        if n % I or n < I:
            raise ValueError(f"sizes must be positive multiples of num_uavs={I}, got {n}")
    max_n = max((*slow, *fast))
    states = synthetic_episode(np.random.default_rng(seed), max_n // I + reps + 1, config=cfg)
    solvers: dict[str, tuple[str, dict[str, Any], list[int], bool]] = {
        "full_svd": ("full_svd", {}, slow, False),
        "r": ("r", {}, slow, False),
        "rs": ("rs", {}, slow, False),
        "rsv": ("rsv", {"prune_k": prune_k}, fast, True),
        "fim": ("fim", {}, fast, False),
        "exact": ("full_svd", {"solver": "exact"}, fast, False),
        "rs_exact": ("rs", {"solver": "exact"}, fast, False),
        "rsv_exact": ("rsv", {"prune_k": prune_k, "solver": "exact"}, fast, True),
    }
    t_start = time.perf_counter()
    samples: dict[str, dict[int, list[float]]] = {}
    ref_n = 200 if 200 in slow else max(slow)

    def run(key: str) -> None:
        name, opts, sizes, incremental = solvers[key]
        nr = rounds if key in REPEATED_SOLVERS else 1
        res: dict[int, list[float]] = {}
        for n in sizes:
            r = reps if key not in ("full_svd", "r") or n <= 100 else max(1, reps // 3)
            res.update(_time_solver(name, opts, states, [n], r, incremental, nr))
        samples[key] = res

    with blas_threads(threads) as threads_in_effect:
        # the repeated solvers (the compiled ones and the literal R+S+V) and the one-SVD floor
        # first, side by side (the compiled-core goal is their ratio), then the other literal
        # solvers (minutes)
        for key in REPEATED_SOLVERS:
            run(key)
        floors = literal_floors(states, prune_k=prune_k, ref_n=ref_n, repeats=5 if quick else 20)
        for key in solvers:
            if key not in samples:
                run(key)
    elapsed = time.perf_counter() - t_start
    samples = {key: samples[key] for key in solvers}
    means = {k: {n: float(np.mean(v)) for n, v in res.items()} for k, res in samples.items()}
    medians = {k: {n: float(np.median(v)) for n, v in res.items()} for k, res in samples.items()}
    counts = {k: {str(n): len(v) for n, v in res.items()} for k, res in samples.items()}

    def at(key: str, n: int) -> float | None:
        return means.get(key, {}).get(n)

    full = at("full_svd", ref_n)
    ratios = {
        key: (full / t if (full is not None and t) else None)
        for key in solvers
        if key != "full_svd" and (t := at(key, ref_n)) is not None
    }
    flat_sizes = [n for n in fast if n >= 2 * prune_k]
    flat_t = [means["rsv"][n] for n in flat_sizes]
    flat_med = [medians["rsv"][n] for n in flat_sizes]
    flat_ratio = max(flat_med) / min(flat_med) if flat_med else None
    rsv_worst = max(flat_t) if flat_t else max(means["rsv"].values())
    rs_ratio, rsv_ratio = ratios.get("rs"), ratios.get("rsv")
    goals = {
        f"rs_100x_full_svd_at_{ref_n}": {
            "ratio": rs_ratio,
            "met": bool(rs_ratio is not None and rs_ratio >= 100.0),
        },
        f"rsv_1000x_full_svd_at_{ref_n}": {
            "ratio": rsv_ratio,
            "met": bool(rsv_ratio is not None and rsv_ratio >= 1000.0),
        },
        "rsv_flat_beyond_2K": {
            "statistic": "max over min of the median decision time per size",
            "sizes": flat_sizes,
            "max_over_min": flat_ratio,
            "met": bool(flat_ratio is not None and flat_ratio <= 1.5),
        },
        "rsv_under_1ms": {"worst_mean_s": rsv_worst, "met": bool(rsv_worst < 1e-3)},
    }
    # the same goals for R+S and R+S+V with the exact solver in place of the randomized SVD
    # (same decisions as svd/randomized, tested): what the paper's structure gives without the
    # randomized SVD, whose sketch p = min(2k, n) = n costs a full SVD
    rs_exact_ratio = ratios.get("rs_exact")
    rsv_exact_sizes = flat_sizes or sorted(means["rsv_exact"])
    rsv_exact_t = [means["rsv_exact"][n] for n in rsv_exact_sizes]
    rsv_exact_med = [medians["rsv_exact"][n] for n in rsv_exact_sizes]
    goals["rs_exact_100x_full_svd_at_" + str(ref_n)] = {
        "ratio": rs_exact_ratio,
        "met": bool(rs_exact_ratio is not None and rs_exact_ratio >= 100.0),
    }
    goals["rsv_exact_under_1ms"] = {
        "worst_mean_s": max(rsv_exact_t),
        "met": bool(max(rsv_exact_t) < 1e-3),
    }
    # the compiled-core goals: R+S+V's exact decision against one numpy SVD of its pruned
    # rigidity matrix (<= 0.1x), and Full SVD's decisions by the exact solver at 200 (<= 1 ms);
    # judged on the median decision time per size (the worst size), robust to the VM's load
    svd_one = floors["svd_pruned_one_s"]
    worst = int(np.argmax(rsv_exact_med))
    goals["rsv_exact_over_one_pruned_svd"] = {
        "statistic": (
            f"median of {reps * rounds} decisions per size (worst size of {rsv_exact_sizes}) "
            f"over the median of {5 if quick else 20} SVDs"
        ),
        "ratio": rsv_exact_med[worst] / svd_one,
        "ratio_of_means": max(rsv_exact_t) / svd_one,
        "ratio_median_per_size": {
            str(n): t / svd_one for n, t in zip(rsv_exact_sizes, rsv_exact_med, strict=True)
        },
        "ratio_mean_per_size": {
            str(n): t / svd_one for n, t in zip(rsv_exact_sizes, rsv_exact_t, strict=True)
        },
        "worst_size": rsv_exact_sizes[worst],
        "median_s": rsv_exact_med[worst],
        "svd_s": svd_one,
        "svd_shape": floors["rsv_reference_shapes"][-1],
        "met": bool(rsv_exact_med[worst] / svd_one <= 0.1),
    }
    exact_ref = at("exact", ref_n)
    exact_med = medians.get("exact", {}).get(ref_n)
    goals[f"exact_under_1ms_at_{ref_n}"] = {
        "statistic": f"median of {reps * rounds} decisions",
        "mean_s": exact_ref,
        "median_s": exact_med,
        "met": bool(exact_med is not None and exact_med <= 1e-3),
    }
    slopes = {}
    for key, res in means.items():
        ns = sorted(res)
        tail = [n for n in ns if n >= 20] or ns
        slopes[key] = _fit_slope(tail, [res[n] for n in tail])
    report: dict[str, Any] = {
        "description": (
            f"Mean and median wall time of one planning decision ({I} UAVs x "
            f"{cfg.num_headings} candidates, "
            "estimator excluded) against the number of measurements, synthetic random-walk "
            "episode; the compiled solvers decide each size's states fast_rounds times over "
            "and their goals are judged on the median."
        ),
        "quick": quick,
        "seed": seed,
        "prune_k": prune_k,
        "repeats": reps,
        "fast_rounds": rounds,
        "fast_solvers": list(FAST_SOLVERS),
        "repeated_solvers": list(REPEATED_SOLVERS),
        "num_uavs": I,
        "num_headings": cfg.num_headings,
        "scenario": None if scenario is None else dataclasses.asdict(scenario),
        "solvers": {k: {"policy": v[0], "options": v[1]} for k, v in solvers.items()},
        "mean_decision_time_s": {k: {str(n): t for n, t in v.items()} for k, v in means.items()},
        "median_decision_time_s": {
            k: {str(n): t for n, t in v.items()} for k, v in medians.items()
        },
        "decisions_timed": counts,
        "loglog_slope": slopes,
        "speedup_vs_full_svd": {"at_measurements": ref_n, **ratios},
        "goals": goals,
        "literal_floors": floors,
        "complexity_paper": PAPER_COMPLEXITY,
        "complexity_ours": _OURS_COMPLEXITY,
        "complexity_table": "\n".join(
            f"{k:<10s} {v}" for k, v in {**PAPER_COMPLEXITY, **_OURS_COMPLEXITY}.items()
        ),
        "environment": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "machine": platform.machine(),
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "blas_threads": threads_in_effect,
            "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
            "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"),
        },
        "elapsed_s": elapsed,
    }
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write(out_dir / "planners.json", (json.dumps(report, indent=2) + "\n").encode())

    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    for key, res in means.items():
        ns = sorted(res)
        s = slopes[key]
        label = f"{key} (slope {s:.2f})" if s is not None else key
        ax.loglog(ns, [res[n] for n in ns], marker="o", label=label)
    ax.axvline(prune_k, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("number of measurements")
    ax.set_ylabel("mean decision time [s]")
    ax.set_title("Planner decision time (2 UAVs, 41 candidates each)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_dir / "planners.png", dpi=120)
    plt.close(fig)
    return report
