"""Frozen configuration dataclasses: the one home of every default.

Every default here is the paper's (Lee & Seo, arXiv 2502.11278, Sec. "Simulation Setting") or,
where the paper is silent, the one fixed in ``docs/method.md``. A typo in a keyword is a
``TypeError`` (the dataclasses are keyword-only); a bad value is a ``ValueError`` that names the
field and the value. Sweeps use :func:`dataclasses.replace`.

>>> cfg = ScenarioConfig(num_uavs=3)
>>> cfg.starts()[2]
(-125.0, -120.0)
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, Literal, NoReturn, TypeVar, get_args

__all__ = [
    "AGENT_ID_KINDS",
    "REWARD_KINDS",
    "AgentIdKind",
    "EstimatorConfig",
    "ObservationConfig",
    "ObservationKind",
    "Region",
    "RewardConfig",
    "RewardKind",
    "ScenarioConfig",
    "check_compatible",
    "check_observation",
    "coerce_config",
    "estimator_for",
    "model_height_m",
    "resolve_env_configs",
    "split_overrides",
]

Region = tuple[float, float, float, float]
"""An axis-aligned rectangle ``(x_min, x_max, y_min, y_max)`` in metres."""

ObservationKind = Literal["vector", "likelihood"]
"""The observation layouts (:class:`ObservationConfig`)."""

AgentIdKind = Literal["none", "onehot", "index"]
"""The agent-identity options of the per-agent observations (:class:`ObservationConfig`)."""
AGENT_ID_KINDS: tuple[str, ...] = get_args(AgentIdKind)
"""The same, as a tuple (validation, the CLI's choices)."""

RewardKind = Literal["rigidity", "sparse", "fim", "error"]
"""The shaping potentials of :class:`RewardConfig` (its ``kind``)."""
REWARD_KINDS: tuple[str, ...] = get_args(RewardKind)
"""The same, as a tuple (validation, the CLI's choices)."""


def _fail(name: str, value: object, why: str) -> NoReturn:
    raise ValueError(f"{name} {why}, got {value!r}")


# Bounds of the physical fields (docs/method.md section "Config bounds"): wide enough for any
# physical search, narrow enough that no square, power or product of them under- or overflows
# a float64 and that the arrays they size fit in memory. Coordinates: 1000 km around the origin.
COORD_LIMIT_M = 1e6
"""largest ``|x|`` or ``|y|`` of any position or region corner [m]"""
MAX_GRID_CELLS = 4_000_000
"""most cells of the estimator's likelihood grid (2000 x 2000; 32 MB per float64 grid)"""
MAX_MEASUREMENTS = 10_000_000
"""most RSS measurements of one episode, ``num_uavs * (horizon_epochs + 1)`` (~320 MB)"""


def _finite(name: str, value: Any) -> float:
    """``value`` as a Python float: any ``numbers.Real`` (numpy scalars too), not a bool."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        _fail(name, value, "must be a real number")
    v = float(value)
    if not math.isfinite(v):
        _fail(name, value, "must be finite")
    return v


def _in_range(name: str, value: Any, lo: float, hi: float, unit: str = "") -> float:
    """A finite real in ``[lo, hi]`` (the message states the range and its unit)."""
    v = _finite(name, value)
    if not lo <= v <= hi:
        _fail(name, value, f"must lie in [{lo!r}, {hi!r}]{' ' + unit if unit else ''}")
    return v


def _positive(name: str, value: object) -> float:
    v = _finite(name, value)
    if v <= 0.0:
        _fail(name, value, "must be > 0")
    return v


def _non_negative(name: str, value: object) -> float:
    v = _finite(name, value)
    if v < 0.0:
        _fail(name, value, "must be >= 0")
    return v


def _at_most(name: str, value: object, v: float, hi: float, unit: str = "") -> float:
    if v > hi:
        _fail(name, value, f"must be at most {hi!r}{' ' + unit if unit else ''}")
    return v


def _int_at_least(name: str, value: Any, lo: int, hi: int | None = None) -> int:
    """``value`` as a Python int: any ``numbers.Integral`` (numpy integers too), not a bool."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        _fail(name, value, "must be an integer")
    v = int(value)
    if v < lo:
        _fail(name, value, f"must be >= {lo}")
    if hi is not None and v > hi:
        _fail(name, value, f"must lie in [{lo}, {hi}]")
    return v


def _choice(name: str, value: object, options: Sequence[str]) -> None:
    if value not in options:
        _fail(name, value, f"must be one of {tuple(options)}")


def _coord(name: str, value: Any) -> float:
    return _in_range(name, value, -COORD_LIMIT_M, COORD_LIMIT_M, "m")


def _point(name: str, value: Any) -> tuple[float, float]:
    try:
        x, y = value
    except (TypeError, ValueError):
        _fail(name, value, "must be a pair (x, y) in metres")
    return (_coord(f"{name}[0]", x), _coord(f"{name}[1]", y))


def _region(name: str, value: Any) -> Region:
    try:
        x0, x1, y0, y1 = value
    except (TypeError, ValueError):
        _fail(name, value, "must be (x_min, x_max, y_min, y_max) in metres")
    r = (
        _coord(f"{name}[0]", x0),
        _coord(f"{name}[1]", x1),
        _coord(f"{name}[2]", y0),
        _coord(f"{name}[3]", y1),
    )
    if not (r[0] < r[1] and r[2] < r[3]):
        _fail(name, value, "must have x_min < x_max and y_min < y_max")
    return r


MAX_WEIGHT = 1e6
"""largest reward weight (``w_shaping``, ``w_success``, ``w_time``, ``w_accuracy``)"""
MAX_UAVS = 1000
"""most UAVs of a scenario"""
MAX_HEADINGS = 3601
"""most candidate headings per UAV and epoch (0.1 deg over the full circle)"""
MAX_HORIZON_EPOCHS = 1_000_000
"""most epochs of an episode (also bounded by :data:`MAX_MEASUREMENTS`)"""

_N = TypeVar("_N", int, float)


def _store(cfg: object, name: str, value: _N) -> _N:
    """Store a validated value on a frozen config (a Python int or float, also where a numpy
    scalar was given: the configs serialise to JSON and compare by value)."""
    object.__setattr__(cfg, name, value)
    return value


def _inside(region: Region, p: tuple[float, float]) -> bool:
    return region[0] <= p[0] <= region[1] and region[2] <= p[1] <= region[3]


@dataclass(frozen=True, kw_only=True)
class ScenarioConfig:
    """The search scenario: UAVs, target, radio channel, episode length (paper defaults)."""

    num_uavs: int = 2
    """number of UAVs ``I``, in [1, 1000]"""
    start_positions_m: tuple[tuple[float, float], ...] | None = None
    """start of each UAV [m]; None: the paper's single base, UAV i at (-125, -125 + 2.5 i);
    every coordinate of a position or region here and in :class:`EstimatorConfig` lies in
    [-1e6, 1e6] m"""
    initial_heading_deg: float = 0.0
    """heading of every UAV at reset [deg, 0 = east, counter-clockwise], in [-360, 360]; not
    given in the paper"""
    target_position_m: tuple[float, float] = (0.0, 0.0)
    """true target position [m] when ``target_sampling == "fixed"``"""
    target_sampling: Literal["fixed", "uniform"] = "fixed"
    """"fixed": the target sits at ``target_position_m``; "uniform": drawn in ``target_region_m``"""
    target_region_m: Region = (-250.0, 250.0, -250.0, 250.0)
    """region the target is drawn from when ``target_sampling == "uniform"`` [m]"""
    speed_mps: float = 5.0
    """UAV ground speed [m/s], in [1e-3, 1e3]"""
    epoch_s: float = 1.0
    """time between two RSS measurements (one decision per epoch) [s], in [1e-3, 1e4]"""
    turn_limit_deg: float = 20.0
    """largest heading change per epoch [deg], in (0, 180]"""
    num_headings: int = 41
    """candidate headings per UAV and epoch, evenly spaced over +-turn limit (odd: the middle one
    keeps the heading), at most 3601; 41 gives the paper's 1 deg grid"""
    tx_power_dbm: float = 3.0
    """``P0``: RSS at the reference distance [dBm], in [-300, 300]"""
    reference_distance_m: float = 1.0
    """``s0``: reference distance of the path-loss model [m], in [1e-3, 1e4] and below the
    estimator grid's half-width; distances are clamped to >= s0"""
    path_loss_exponent: float = 2.0
    """``beta``: path-loss exponent, in [0.1, 10]"""
    shadowing_std_db: float = 5.0
    """``sigma``: standard deviation of the log-normal shadowing [dB], in [0, 100] (0:
    noise-free)"""
    success_radius_m: float = 50.0
    """an estimate within this distance of the target is a success [m], in (0, 2e6] (FCC E911:
    50 m)"""
    horizon_epochs: int = 200
    """epochs per episode before truncation, in [1, 1e6], with ``num_uavs * (horizon_epochs +
    1)`` at most 1e7 measurements"""
    path_loss_exponent_range: tuple[float, float] | None = None
    """the true ``beta`` of each episode, drawn uniformly from (low, high) at reset, each in
    [0.1, 10]; the estimator still assumes ``path_loss_exponent`` (a mismatched channel). None:
    the true ``beta`` is ``path_loss_exponent``"""
    shadowing_std_range_db: tuple[float, float] | None = None
    """the true shadowing std of each episode [dB], drawn uniformly from (low, high) at reset,
    each in [0, 100]; the estimator still assumes ``shadowing_std_db``. None: it is
    ``shadowing_std_db``"""
    tx_power_range_dbm: tuple[float, float] | None = None
    """the true ``P0`` of each episode [dBm], drawn uniformly from (low, high) at reset, each in
    [-300, 300] (a phone's power set by its network); the estimator's model takes
    ``tx_power_dbm`` as known unless ``EstimatorConfig.transmit_power == "unknown"``. None: it
    is ``tx_power_dbm``"""
    uav_altitude_m: float = 0.0
    """height of every UAV above ground [m], in [-1e6, 1e6]; the channel uses the 3-D range"""
    target_altitude_m: float = 0.0
    """height of the target above ground [m], in [-1e6, 1e6]"""
    target_motion: str = "static"
    """how the target moves: a name in :data:`rigid_env.core.motion.TARGET_MOTIONS`
    ("static", "random_walk", "waypoints"); the estimator assumes a static target"""
    target_speed_mps: float = 1.4
    """the moving target's walking speed [m/s], in [1e-3, 1e3] ("random_walk",
    "waypoints")"""
    target_turn_std_deg: float = 30.0
    """std of the random walk's heading change per epoch [deg], in [0, 360]
    ("random_walk")"""
    target_waypoints_m: tuple[tuple[float, float], ...] = ()
    """the points the target walks through in turn from its start [m] ("waypoints")"""

    def __post_init__(self) -> None:
        n = _store(self, "num_uavs", _int_at_least("num_uavs", self.num_uavs, 1, MAX_UAVS))
        if self.start_positions_m is not None:
            starts = self.start_positions_m
            if not isinstance(starts, Sequence) or len(starts) != n:
                _fail(
                    "start_positions_m",
                    starts,
                    f"must hold one (x, y) per UAV (num_uavs={n})",
                )
            pts = tuple(_point(f"start_positions_m[{i}]", p) for i, p in enumerate(starts))
            object.__setattr__(self, "start_positions_m", pts)
        _store(
            self,
            "initial_heading_deg",
            _in_range("initial_heading_deg", self.initial_heading_deg, -360.0, 360.0, "deg"),
        )
        object.__setattr__(
            self, "target_position_m", _point("target_position_m", self.target_position_m)
        )
        _choice("target_sampling", self.target_sampling, ("fixed", "uniform"))
        object.__setattr__(
            self, "target_region_m", _region("target_region_m", self.target_region_m)
        )
        _store(self, "speed_mps", _in_range("speed_mps", self.speed_mps, 1e-3, 1e3, "m/s"))
        _store(self, "epoch_s", _in_range("epoch_s", self.epoch_s, 1e-3, 1e4, "s"))
        turn = _store(self, "turn_limit_deg", _finite("turn_limit_deg", self.turn_limit_deg))
        if not 0.0 < turn <= 180.0:
            _fail("turn_limit_deg", self.turn_limit_deg, "must lie in (0, 180]")
        h = _store(
            self, "num_headings", _int_at_least("num_headings", self.num_headings, 1, MAX_HEADINGS)
        )
        if h % 2 == 0:
            _fail("num_headings", h, "must be odd, so that the middle candidate keeps the heading")
        _store(
            self, "tx_power_dbm", _in_range("tx_power_dbm", self.tx_power_dbm, -300.0, 300.0, "dBm")
        )
        _store(
            self,
            "reference_distance_m",
            _in_range("reference_distance_m", self.reference_distance_m, 1e-3, 1e4, "m"),
        )
        _store(
            self,
            "path_loss_exponent",
            _in_range("path_loss_exponent", self.path_loss_exponent, 0.1, 10.0),
        )
        _store(
            self,
            "shadowing_std_db",
            _in_range("shadowing_std_db", self.shadowing_std_db, 0.0, 100.0, "dB"),
        )
        r = _store(self, "success_radius_m", _positive("success_radius_m", self.success_radius_m))
        _at_most("success_radius_m", self.success_radius_m, r, 2 * COORD_LIMIT_M, "m")
        t = _store(
            self,
            "horizon_epochs",
            _int_at_least("horizon_epochs", self.horizon_epochs, 1, MAX_HORIZON_EPOCHS),
        )
        if n * (t + 1) > MAX_MEASUREMENTS:
            raise ValueError(
                f"num_uavs * (horizon_epochs + 1) must be at most {MAX_MEASUREMENTS} "
                f"measurements per episode (the episode's arrays must fit in memory), got "
                f"num_uavs={n} and horizon_epochs={t}"
            )
        for name, lo, hi, unit in (
            ("path_loss_exponent_range", 0.1, 10.0, ""),
            ("shadowing_std_range_db", 0.0, 100.0, "dB"),
            ("tx_power_range_dbm", -300.0, 300.0, "dBm"),
        ):
            rng = getattr(self, name)
            if rng is not None:
                try:
                    lo_v, hi_v = rng
                except (TypeError, ValueError):
                    _fail(name, rng, "must be None or a pair (low, high)")
                pair = (
                    _in_range(f"{name}[0]", lo_v, lo, hi, unit),
                    _in_range(f"{name}[1]", hi_v, lo, hi, unit),
                )
                if pair[0] > pair[1]:
                    _fail(name, rng, "must have low <= high")
                object.__setattr__(self, name, pair)
        _store(self, "uav_altitude_m", _coord("uav_altitude_m", self.uav_altitude_m))
        _store(self, "target_altitude_m", _coord("target_altitude_m", self.target_altitude_m))
        from rigid_env.core.motion import TARGET_MOTIONS  # the registry imports no config

        _choice("target_motion", self.target_motion, sorted(TARGET_MOTIONS))
        _store(
            self,
            "target_speed_mps",
            _in_range("target_speed_mps", self.target_speed_mps, 1e-3, 1e3, "m/s"),
        )
        _store(
            self,
            "target_turn_std_deg",
            _in_range("target_turn_std_deg", self.target_turn_std_deg, 0.0, 360.0, "deg"),
        )
        wps = self.target_waypoints_m
        if not isinstance(wps, Sequence):
            _fail("target_waypoints_m", wps, "must be a sequence of (x, y) points")
        pts = tuple(_point(f"target_waypoints_m[{i}]", p) for i, p in enumerate(wps))
        object.__setattr__(self, "target_waypoints_m", pts)
        if self.target_motion == "waypoints" and not pts:
            _fail("target_waypoints_m", wps, 'must hold at least one point with "waypoints"')

    def starts(self) -> tuple[tuple[float, float], ...]:
        """The start position of every UAV [m] (resolves the single-base default)."""
        if self.start_positions_m is not None:
            return self.start_positions_m
        return tuple((-125.0, -125.0 + 2.5 * i) for i in range(self.num_uavs))

    @property
    def step_m(self) -> float:
        """Distance flown per epoch [m]."""
        return self.speed_mps * self.epoch_s


@dataclass(frozen=True, kw_only=True)
class EstimatorConfig:
    """The maximum-likelihood target estimator (method.md section 2).

    ``EstimatorConfig()`` searches the default region [-500, 500]^2 m. Where an estimator is
    built for a scenario without its region given (the envs, ``train``, ``EvaluationConfig``,
    the CLI), :func:`estimator_for` gives the region the scenario's target can be in: its
    ``target_region_m`` when the target is drawn uniformly.
    """

    region_m: Region = (-500.0, 500.0, -500.0, 500.0)
    """search region of the likelihood grid [m]; it must contain every UAV start"""
    grid_spacing_m: float = 20.0
    """spacing of the likelihood grid [m], at most the region's width and giving at most 4e6
    cells; the local refinement removes its quantisation"""
    refine: Literal["gauss_newton", "none"] = "gauss_newton"
    """local step from the best grid cell: damped Gauss-Newton, or none (the cell centre)"""
    refine_iterations: int = 8
    """most Levenberg-Marquardt iterations per epoch, in [0, 1000]; each episode stops once its
    step is below
    1 cm (warm-started from the previous estimate, one or two usually suffice)"""
    prior_std_m: float | None = None
    """std of the weak isotropic prior added to the Fisher information so that the covariance
    stays finite with fewer than two independent bearings [m], in [1e-3, 1e7]; None: the
    region's half-diagonal"""
    transmit_power: Literal["known", "unknown"] = "known"
    """"known": the model's ``P0`` is the scenario's ``tx_power_dbm``; "unknown": ``P0`` is
    estimated with the position (the ML estimate over position and power, profiled per grid
    cell; the Cramer-Rao bound of the three-parameter model; method.md section 2)"""
    exponent: Literal["known", "unknown"] = "known"
    """"known": the model's path-loss exponent ``beta`` is the scenario's
    ``path_loss_exponent``; "unknown": ``beta`` is estimated with the position (the ML estimate
    over position and exponent, profiled per grid cell and clamped to [1, 6]; the Cramer-Rao
    bound of the three-parameter model at the fitted exponent; method.md section 2). Not with
    ``transmit_power="unknown"``. The planners' Fisher information then takes ``beta`` as a
    nuisance (its Schur complement, :func:`rigid_env.core.fim.fisher_information`)"""
    height_difference_m: float | None = None
    """known height ``dz`` of the UAVs above the target that the model assumes [m], in
    [0, 2e6]: the range is ``sqrt(dx^2 + dy^2 + dz^2)``; None: the scenario's
    (:func:`model_height_m`)"""

    def __post_init__(self) -> None:
        object.__setattr__(self, "region_m", _region("region_m", self.region_m))
        s = _store(self, "grid_spacing_m", _positive("grid_spacing_m", self.grid_spacing_m))
        r = self.region_m
        if s > min(r[1] - r[0], r[3] - r[2]):
            _fail("grid_spacing_m", self.grid_spacing_m, "must not exceed the region's width")
        # the cell count as a float first: a tiny spacing would overflow math.floor
        cells = ((r[1] - r[0]) / s + 1.0) * ((r[3] - r[2]) / s + 1.0)
        if not cells <= MAX_GRID_CELLS:
            lo = math.sqrt((r[1] - r[0]) * (r[3] - r[2]) / MAX_GRID_CELLS)
            _fail(
                "grid_spacing_m",
                self.grid_spacing_m,
                f"must lie in [{lo:.3g}, {min(r[1] - r[0], r[3] - r[2])!r}] m for region_m={r!r}"
                f" (at most {MAX_GRID_CELLS} grid cells; it would make {cells:.3g})",
            )
        _choice("refine", self.refine, ("gauss_newton", "none"))
        _store(
            self,
            "refine_iterations",
            _int_at_least("refine_iterations", self.refine_iterations, 0, 1000),
        )
        if self.prior_std_m is not None:
            _store(self, "prior_std_m", _in_range("prior_std_m", self.prior_std_m, 1e-3, 1e7, "m"))
        _choice("transmit_power", self.transmit_power, ("known", "unknown"))
        _choice("exponent", self.exponent, ("known", "unknown"))
        if self.power_unknown and self.exponent_unknown:
            # P0 and beta together: a 2x2 least squares per cell and a 4x4 bound, not
            # implemented; over a search's ranges the two are nearly collinear (method.md
            # section 2)
            _fail(
                "exponent",
                self.exponent,
                "cannot be 'unknown' together with transmit_power='unknown' (the estimator "
                "fits one of the two with the position)",
            )
        if self.height_difference_m is not None:
            _store(
                self,
                "height_difference_m",
                _in_range(
                    "height_difference_m", self.height_difference_m, 0.0, 2 * COORD_LIMIT_M, "m"
                ),
            )

    @property
    def power_unknown(self) -> bool:
        """Whether the model estimates the transmit power (``transmit_power == "unknown"``)."""
        return self.transmit_power == "unknown"

    @property
    def exponent_unknown(self) -> bool:
        """Whether the model estimates the path-loss exponent (``exponent == "unknown"``)."""
        return self.exponent == "unknown"

    @property
    def grid_shape(self) -> tuple[int, int]:
        """``(ny, nx)``: cells of the likelihood grid along y and x (51 x 51 by default).

        The lattice has the spacing ``grid_spacing_m`` and is centred in the region
        (:class:`rigid_env.core.estimator.GridEstimator` places the cells).
        """
        x0, x1, y0, y1 = self.region_m
        h = self.grid_spacing_m
        nx = math.floor((x1 - x0) / h + 1e-9) + 1
        ny = math.floor((y1 - y0) / h + 1e-9) + 1
        return ny, nx

    @property
    def prior_std(self) -> float:
        """The prior's standard deviation [m] with the default resolved."""
        if self.prior_std_m is not None:
            return self.prior_std_m
        r = self.region_m
        return 0.5 * math.hypot(r[1] - r[0], r[3] - r[2])


@dataclass(frozen=True, kw_only=True)
class RewardConfig:
    """The per-epoch reward (method.md section 6).

    ``r_t = w_shaping (gamma Phi(s_{t+1}) - Phi(s_t)) + w_success [e_t <= radius] - w_time
    - w_accuracy log(1 + e_t / accuracy_scale_m)``
    with ``Phi = sigma_k / rigidity_scale`` ("rigidity"), ``Phi = log det J / fim_scale`` ("fim"),
    ``Phi = -log(1 + e_t / error_scale)`` ("error": the estimate's error ``e_t`` against the
    true target, a privileged potential that only the simulator can compute, like the success
    term; the policy's observation is unchanged) or no shaping ("sparse"). ``Phi`` of a
    terminal state is 0, which keeps the shaping potential-based (Ng et al. 1999) also when an
    episode ends on success. The accuracy term (off by default: ``w_accuracy = 0`` leaves every
    reward bit for bit as before) is not a potential difference: it pays at every epoch for an
    accurate estimate, so it changes what the optimal policy does after a success (privileged,
    like the "error" potential; added for every ``kind``).
    """

    kind: RewardKind = "rigidity"
    """which shaping potential: rigidity value, none, log det of the Fisher information, or
    the estimate's error against the true target (privileged: computed by the simulator)"""
    w_shaping: float = 1.0
    """weight of the potential-based shaping term, in [0, 1e6] (as the other weights)"""
    w_success: float = 1.0
    """reward for every epoch whose estimate is a success"""
    w_time: float = 0.01
    """cost per epoch"""
    gamma: float = 0.99
    """discount used inside the shaping term; match the learner's discount"""
    rigidity_scale: float = 100.0
    """``sigma_k`` is divided by this [m for raw rows]; of the order of ``sigma_k`` late in an
    episode with the default pruning, so that ``Phi`` is of order 1; in [1e-6, 1e9], as the
    other scales"""
    fim_scale: float = 10.0
    """``log det J`` is divided by this"""
    error_scale: float = 50.0
    """[m] the "error" potential is ``-log(1 + e / error_scale)``: about linear in the error
    below this (the success radius by default), logarithmic beyond, so that a mirror estimate
    500 m off does not dwarf the success term"""
    w_accuracy: float = 0.0
    """weight of the per-epoch accuracy term ``-w_accuracy log(1 + e_t / accuracy_scale_m)``
    (``e_t`` the estimate's error against the true target: privileged, computed by the
    simulator), added for every reward kind; 0 (the default) turns it off, bit for bit"""
    accuracy_scale_m: float = 5.0
    """[m] the accuracy term's scale: about linear in the error below it, logarithmic beyond
    (at the default, 8 m costs 0.96 w_accuracy per epoch, 0.5 m 0.095 w_accuracy); in
    [1e-3, 1e4]"""
    rigidity_prune_k: int | None = 20
    """UAV vertices kept in the reward's framework (highest priority first); None keeps all"""
    rigidity_priority: Literal["rss", "recent", "fisher"] = "rss"
    """priority of the pruning queue: measured RSS, most recent, Fisher weight at the estimate"""
    rigidity_edges: Literal["complete", "sparse"] = "complete"
    """edge set of the framework"""
    rigidity_unit_rows: bool = False
    """normalise each rigidity-matrix row to unit length"""

    def __post_init__(self) -> None:
        _choice("kind", self.kind, REWARD_KINDS)
        for name in ("w_shaping", "w_success", "w_time", "w_accuracy"):
            value = getattr(self, name)
            _store(self, name, _at_most(name, value, _non_negative(name, value), MAX_WEIGHT))
        g = _store(self, "gamma", _finite("gamma", self.gamma))
        if not 0.0 < g <= 1.0:
            _fail("gamma", self.gamma, "must lie in (0, 1]")
        for name in ("rigidity_scale", "fim_scale", "error_scale"):
            _store(self, name, _in_range(name, getattr(self, name), 1e-6, 1e9))
        _store(
            self,
            "accuracy_scale_m",
            _in_range("accuracy_scale_m", self.accuracy_scale_m, 1e-3, 1e4, "m"),
        )
        if self.rigidity_prune_k is not None:
            _store(
                self,
                "rigidity_prune_k",
                _int_at_least("rigidity_prune_k", self.rigidity_prune_k, 1),
            )
        _choice("rigidity_priority", self.rigidity_priority, ("rss", "recent", "fisher"))
        _choice("rigidity_edges", self.rigidity_edges, ("complete", "sparse"))
        if not isinstance(self.rigidity_unit_rows, bool):
            _fail("rigidity_unit_rows", self.rigidity_unit_rows, "must be a bool")


@dataclass(frozen=True, kw_only=True)
class ObservationConfig:
    """What the learner observes (:mod:`rigid_env.core.observation`); the envs' ``observation``
    and ``likelihood_cells`` keywords (and the multi-agent views' ``agent_id``), and the fields
    of the same names of ``TrainConfig``.

    Its own small dataclass rather than a field of :class:`ScenarioConfig`: the observation is a
    view of the episode for a learned policy, not part of the task. The scenario is what the
    planners, the oracle and the evaluation harness see (``PlannerState.config``, the scenario
    of every stored result); an observation option there would be part of every scenario's
    identity without changing its physics. Nor does it belong to :class:`EstimatorConfig`: it
    leaves the estimate unchanged, it only shows more of the estimator's grid.
    """

    observation: ObservationKind = "vector"
    """"vector": the ``6 I + 7`` features; "likelihood": the same vector followed by a
    ``likelihood_cells x likelihood_cells`` image of the estimator's normalised likelihood grid
    (max-pooled; values in [0, 1])"""
    likelihood_cells: int = 10
    """cells per side ``G`` of the likelihood image (``"likelihood"`` only); at most the grid's
    cells per axis (:attr:`EstimatorConfig.grid_shape`)"""
    agent_id: AgentIdKind = "none"
    """the agent's identity, appended to each per-agent observation (the multi-agent views
    only; the central observation is unchanged): "none", "onehot" (``I`` values, 1 at the
    agent's index) or "index" (one value ``i / (I - 1)`` in [0, 1]; 0 for one UAV); a policy
    shared by UAVs that start together needs it to tell them apart (docs/method.md)"""

    def __post_init__(self) -> None:
        _choice("observation", self.observation, ("vector", "likelihood"))
        _store(
            self, "likelihood_cells", _int_at_least("likelihood_cells", self.likelihood_cells, 1)
        )
        _choice("agent_id", self.agent_id, AGENT_ID_KINDS)

    @property
    def image_cells(self) -> int:
        """Values the image adds to the vector: ``G^2`` for "likelihood", else 0."""
        return self.likelihood_cells**2 if self.observation == "likelihood" else 0

    def agent_id_size(self, num_uavs: int) -> int:
        """Values the agent identity adds to a per-agent observation: ``I``, 1 or 0."""
        return {"none": 0, "onehot": num_uavs, "index": 1}[self.agent_id]


def model_height_m(scenario: ScenarioConfig, estimator: EstimatorConfig | None) -> float:
    """The height ``dz`` of the UAVs above the target that the estimator's model assumes [m].

    ``estimator.height_difference_m`` where given; else the scenario's true one,
    ``|uav_altitude_m - target_altitude_m|`` (0 by default: the paper's 2-D range). The
    estimator (:class:`~rigid_env.core.estimator.GridEstimator`), the epoch kernel and the
    planners (:func:`rigid_env.core.fim.planner_model`) all read ``dz`` from here.

    >>> model_height_m(ScenarioConfig(), EstimatorConfig(height_difference_m=60.0))
    60.0
    >>> model_height_m(ScenarioConfig(), None)
    0.0
    >>> model_height_m(ScenarioConfig(uav_altitude_m=60.0, target_altitude_m=1.5), None)
    58.5
    """
    if estimator is not None and estimator.height_difference_m is not None:
        return float(estimator.height_difference_m)
    return abs(float(scenario.uav_altitude_m) - float(scenario.target_altitude_m))


def check_observation(observation: ObservationConfig, estimator: EstimatorConfig) -> None:
    """Raise ``ValueError`` when the likelihood image does not fit the estimator's grid.

    Each side of the ``G x G`` image pools whole grid cells, so ``G`` (``likelihood_cells``) may
    not exceed the grid's cells along x or y. Nothing to check for ``"vector"``.
    """
    if observation.observation != "likelihood":
        return
    ny, nx = estimator.grid_shape
    if observation.likelihood_cells > min(ny, nx):
        raise ValueError(
            f"likelihood_cells must not exceed the estimator grid's cells per axis "
            f"(ny x nx = {ny} x {nx} for region_m={estimator.region_m!r}, grid_spacing_m="
            f"{estimator.grid_spacing_m!r}), got {observation.likelihood_cells!r}"
        )


def check_compatible(scenario: ScenarioConfig, estimator: EstimatorConfig) -> None:
    """Raise ``ValueError`` when the scenario and the estimator do not fit together.

    The estimator's grid must contain every UAV start and every target the scenario can place
    (``target_position_m`` when fixed, ``target_region_m`` when uniform: a target off the grid
    is never located). ``reference_distance_m`` must lie below the half-width ``L`` of the
    grid, which normalises the RSS feature of the observation by ``log10(L / s0)``
    (:mod:`rigid_env.core.observation`): at ``s0 = L`` it divides by zero, beyond it flips sign.
    """
    r = estimator.region_m
    half = 0.5 * max(r[1] - r[0], r[3] - r[2])
    if not scenario.reference_distance_m < half:
        raise ValueError(
            f"ScenarioConfig.reference_distance_m must be below the half-width L={half:g} m "
            f"of EstimatorConfig.region_m={r!r} (the observation's RSS feature is normalised by "
            f"log10(L / reference_distance_m)), got {scenario.reference_distance_m!r}"
        )
    if scenario.target_sampling == "fixed" and not _inside(r, scenario.target_position_m):
        raise ValueError(
            f"EstimatorConfig.region_m must contain target_position_m (a target off the "
            f"estimator's grid is never located), got region_m={r!r} and target_position_m="
            f"{scenario.target_position_m!r}"
        )
    for i, p in enumerate(scenario.starts()):
        if not _inside(estimator.region_m, p):
            raise ValueError(
                f"EstimatorConfig.region_m must contain every UAV start, got region_m="
                f"{estimator.region_m!r} and start_positions_m[{i}]={p!r}"
            )
    if scenario.target_sampling == "uniform" or scenario.target_motion == "random_walk":
        r, g = scenario.target_region_m, estimator.region_m
        if not (_inside(g, (r[0], r[2])) and _inside(g, (r[1], r[3]))):
            raise ValueError(
                f"EstimatorConfig.region_m must contain target_region_m (where the target is "
                f"drawn or walks), got region_m={g!r} and target_region_m={r!r}"
            )
    walks = scenario.target_motion == "random_walk" and scenario.target_sampling == "fixed"
    if walks and not _inside(scenario.target_region_m, scenario.target_position_m):
        raise ValueError(
            f"ScenarioConfig.target_region_m must contain target_position_m (the random "
            f"walk stays in the region), got target_region_m={scenario.target_region_m!r} "
            f"and target_position_m={scenario.target_position_m!r}"
        )
    for i, w in enumerate(scenario.target_waypoints_m if scenario.target_motion == "waypoints"
                          else ()):  # fmt: skip
        if not _inside(estimator.region_m, w):
            raise ValueError(
                f"EstimatorConfig.region_m must contain every waypoint of the target, got "
                f"region_m={estimator.region_m!r} and target_waypoints_m[{i}]={w!r}"
            )


_SCENARIO_FIELDS = frozenset(f.name for f in fields(ScenarioConfig))


def split_overrides(
    config: ScenarioConfig | None, overrides: dict[str, Any]
) -> tuple[ScenarioConfig, dict[str, Any]]:
    """Apply the keyword overrides that name ``ScenarioConfig`` fields; return the rest.

    ``gym.make(id, num_uavs=3)`` and ``gym.make(id, config=ScenarioConfig(num_uavs=3))`` give the
    same env; both together apply the keyword on top of the passed config.
    """
    base = config if config is not None else ScenarioConfig()
    if not isinstance(base, ScenarioConfig):
        raise TypeError(f"config must be a ScenarioConfig, got {type(base).__name__}")
    mine = {k: v for k, v in overrides.items() if k in _SCENARIO_FIELDS}
    rest = {k: v for k, v in overrides.items() if k not in _SCENARIO_FIELDS}
    return (dataclasses.replace(base, **mine) if mine else base), rest


_C = TypeVar("_C", ScenarioConfig, EstimatorConfig, RewardConfig)


def coerce_config(cls: type[_C], value: _C | Mapping[str, Any] | None, name: str) -> _C:
    """``value`` as a ``cls``: the instance itself, a dict of its fields, or None (defaults).

    A dict is validated as the dataclass's own constructor does (the same ``ValueError`` for a
    bad value, a ``TypeError`` for an unknown field); JSON's lists stand for the tuples. This is
    what lets ``gym.make(EnvSpec.from_json(spec.to_json()))`` rebuild an env: Gymnasium's
    ``to_json`` writes a config as a dict of its fields.

    >>> coerce_config(RewardConfig, {"w_time": 0.1}, "reward").w_time
    0.1
    """
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, Mapping):
        known = {f.name for f in fields(cls)}
        for key in value:
            if key not in known:
                raise TypeError(
                    f"{cls.__name__}.__init__() got an unexpected keyword argument {key!r}"
                )
        return cls(**value)
    raise TypeError(f"{name} must be a {cls.__name__} or a dict of its fields, got {value!r}")


def estimator_for(
    scenario: ScenarioConfig, estimator: EstimatorConfig | Mapping[str, Any] | None = None
) -> EstimatorConfig:
    """The estimator of ``scenario``: ``estimator`` with its search region resolved.

    An :class:`EstimatorConfig` instance is kept as it is. None, or a dict of fields without
    ``region_m``, gets the scenario's search region: when the target is drawn uniformly, the
    smallest rectangle holding ``target_region_m`` and every UAV start (the target region
    itself in every registered scenario: the maximum-likelihood estimate under the scenario's
    uniform prior, which puts no estimate where no target can be); else the default
    [-500, 500]^2 m (docs/method.md section 2).

    >>> estimator_for(ScenarioConfig(target_sampling="uniform")).region_m
    (-250.0, 250.0, -250.0, 250.0)
    >>> estimator_for(ScenarioConfig()).region_m
    (-500.0, 500.0, -500.0, 500.0)
    """
    if estimator is None or isinstance(estimator, Mapping):
        values = dict(estimator) if estimator is not None else {}
        if "region_m" not in values and scenario.target_sampling == "uniform":
            x0, x1, y0, y1 = scenario.target_region_m
            for px, py in scenario.starts():  # the grid must hold the starts too
                x0, x1, y0, y1 = min(x0, px), max(x1, px), min(y0, py), max(y1, py)
            values["region_m"] = (x0, x1, y0, y1)
        estimator = values
    return coerce_config(EstimatorConfig, estimator, "estimator")


def resolve_env_configs(
    owner: str,
    config: ScenarioConfig | Mapping[str, Any] | None,
    estimator: EstimatorConfig | Mapping[str, Any] | None,
    reward: RewardConfig | Mapping[str, Any] | None,
    overrides: dict[str, Any],
) -> tuple[ScenarioConfig, EstimatorConfig, RewardConfig]:
    """An env view's three configs from its constructor arguments.

    ``overrides`` are keywords naming :class:`ScenarioConfig` fields, applied on top of
    ``config``; any other keyword is Python's own ``TypeError`` (``owner() got an unexpected
    keyword argument 'x'``), which libraries such as TorchRL probe for (``frameskip``).
    """
    for key in overrides:
        if key not in _SCENARIO_FIELDS:
            raise TypeError(f"{owner}() got an unexpected keyword argument {key!r}")
    scenario, _ = split_overrides(coerce_config(ScenarioConfig, config, "config"), overrides)
    return (
        scenario,
        estimator_for(scenario, estimator),
        coerce_config(RewardConfig, reward, "reward"),
    )
