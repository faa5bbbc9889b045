"""Typed, frozen run configuration, loaded from TOML (``configs/paper.toml`` is the paper's setup).

Every section is a frozen dataclass; a :class:`Config` is built once and passed explicitly.
:func:`from_mapping` is a generic loader: it builds any (nested) frozen dataclass from a plain
mapping by reading the field annotations, so dataclasses of other modules nest and load the same
way. Unknown keys, wrong types, non-finite numbers and out-of-range values raise
:class:`~cfmpc.errors.ConfigError` naming the source (file) and the dotted field at fault::

    configs/paper.toml: horizon.alpha: must be in (0, 1], got 1.5

A dataclass may define ``validate(self)``; the loader calls it after construction and re-raises
its ``ValueError`` / ``ConfigError`` with the file and field context. Raise
:class:`FieldValueError` from ``validate`` to point at a sub-field (relative dotted name); a
plain ``ValueError("[ClassName.]field: text")`` is mapped to that field too. The ``solver``
section is :class:`cfmpc.solver.SolverOptions`, loaded by the same code.

Units: SI throughout (s, m, m/s, rad, rad/s, N, Hz) unless a field's docstring says otherwise.
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import hashlib
import json
import math
import numbers
import re
import tomllib
import types
import typing
from collections.abc import Iterable, Mapping
from functools import cache
from pathlib import Path
from typing import Any, ClassVar, Literal, TypeVar, Union, get_args, get_origin

import numpy as np

from cfmpc.errors import ConfigError, RobotError
from cfmpc.ocp.terms import JOINTS, SRB_COSTS, WB_COSTS, term_table
from cfmpc.resources import CONFIGS, data_dir
from cfmpc.robot.description import TOML_NAME, parse_description, resolve_robot_folder
from cfmpc.solver.options import SolverOptions

__all__ = [
    "CONFIG_DIR",
    "DEFAULT_CONFIG",
    "FieldValueError",
    "HorizonConfig",
    "GaitConfig",
    "TargetConfig",
    "CostTerm",
    "WBCost",
    "SRBCost",
    "CostConfig",
    "ReachBox",
    "Slack",
    "ConstraintsConfig",
    "SolverOptions",
    "ControllerConfig",
    "SimConfig",
    "Config",
    "from_mapping",
    "load_config",
    "replace_dotted",
    "parse_overrides",
    "to_dict",
    "to_toml",
    "config_hash",
    "default_robot",
    "robot_overrides",
]

T = TypeVar("T")

#: Folder of the bundled configuration files (``configs/`` of the repository, ``cfmpc/configs``
#: when installed), found with importlib.resources.
CONFIG_DIR: Path = data_dir(CONFIGS)
#: The default configuration: the paper's setup. Its ``sim.robot`` is the default robot.
DEFAULT_CONFIG: Path = CONFIG_DIR / "paper.toml"

_NO_OVERRIDES: Mapping[str, object] = types.MappingProxyType({})
_INT_TOL = 1e-9  # relative tolerance for "is an integer" checks on float products (-)


class FieldValueError(ConfigError, ValueError):
    """A value is out of range; ``field`` is the dotted name relative to the validated dataclass."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


class _Section:
    """Mixin: a frozen section validates itself on construction (``validate`` raises)."""

    __slots__ = ()

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise :class:`FieldValueError` if a value is out of range; default: nothing to check."""


def _require(ok: bool, field: str, message: str) -> None:
    if not ok:
        raise FieldValueError(field, message)


def _positive(value: float, field: str) -> None:
    _require(value > 0.0, field, f"must be > 0, got {value!r}")


def _nonnegative(value: float, field: str) -> None:
    _require(value >= 0.0, field, f"must be >= 0, got {value!r}")


# --------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, slots=True)
class HorizonConfig(_Section):
    """Two-phase prediction horizon: ``n_wb`` whole-body steps, then ``n_srb`` SRB steps.

    ``alpha = n_wb / n`` (paper Sec. III). The split is ``n_wb = round(alpha * n)`` and
    ``alpha * n`` must BE an integer (within 1e-9): an alpha that does not hit an integer split is
    an error instead of being rounded silently, so the alpha reported by a sweep is the one run.
    ``n_wb >= 1`` always (the WB phase holds the measured state); ``alpha = 1`` means whole-body
    only (``n_srb = 0``). Paper: n = 10, alpha = 0.5 -> 5 WB + 5 SRB steps.

    Node times relative to the tick (s), ``n + 1`` distinct nodes: WB nodes
    ``k * dt_wb`` for ``k = 0..n_wb``, then SRB nodes ``n_wb * dt_wb + j * dt_srb`` for
    ``j = 1..n_srb``. Node ``n_wb`` is both the WB terminal (transition) node ``x_wb,N_wb`` and
    the SRB initial node ``x_srb,0 = f_t(x_wb,N_wb)`` (same time instant).
    """

    n: int = 10
    """Total number of shooting intervals ``N = n_wb + n_srb`` (-)."""
    alpha: float = 0.5
    """Whole-body fraction ``n_wb / n`` in (0, 1] (-)."""
    dt_wb: float = 0.02
    """Whole-body discretization step (s)."""
    dt_srb: float = 0.1
    """Single-rigid-body discretization step (s)."""

    def validate(self) -> None:
        """Check n >= 1, alpha in (0, 1] with an integer split, positive steps."""
        _require(self.n >= 1, "n", f"must be >= 1, got {self.n}")
        _require(0.0 < self.alpha <= 1.0, "alpha", f"must be in (0, 1], got {self.alpha!r}")
        split = self.alpha * self.n
        _require(
            abs(split - round(split)) <= _INT_TOL * self.n,
            "alpha",
            f"alpha * n = {self.alpha!r} * {self.n} = {split!r} is not an integer number of "
            "whole-body steps",
        )
        _require(round(split) >= 1, "alpha", f"gives n_wb = {round(split)}, need >= 1")
        _positive(self.dt_wb, "dt_wb")
        _positive(self.dt_srb, "dt_srb")

    @property
    def n_wb(self) -> int:
        """Number of whole-body intervals (-)."""
        return round(self.alpha * self.n)

    @property
    def n_srb(self) -> int:
        """Number of single-rigid-body intervals (-); 0 when alpha = 1."""
        return self.n - self.n_wb

    @property
    def duration(self) -> float:
        """Prediction horizon ``T = n_wb dt_wb + n_srb dt_srb`` (s)."""
        return self.n_wb * self.dt_wb + self.n_srb * self.dt_srb

    def node_times(self) -> np.ndarray:
        """The ``n + 1`` node times relative to the tick (s), shape ``(n + 1,)``."""
        t_wb = self.dt_wb * np.arange(self.n_wb + 1)
        t_srb = self.n_wb * self.dt_wb + self.dt_srb * np.arange(1, self.n_srb + 1)
        return np.concatenate([t_wb, t_srb])

    def node_dt(self) -> np.ndarray:
        """Length of the interval starting at each node (s), shape ``(n + 1,)``; 0 at the last."""
        return np.concatenate(
            [np.full(self.n_wb, self.dt_wb), np.full(self.n_srb, self.dt_srb), [0.0]]
        )


@dataclasses.dataclass(frozen=True, slots=True)
class GaitConfig(_Section):
    """Periodic walking gait (see :class:`cfmpc.gait.ContactSchedule` for the exact timing).

    Reading of the paper's "per-foot stance time 0.5 s, double support 0.1 s": each foot is on
    the ground for ``stance_time`` per cycle, which spans its own single support and BOTH
    adjacent double supports. Hence swing = single support = ``stance_time - 2 ds`` (0.3 s) and
    cycle = stance + swing = ``2 (single support + ds)`` (0.8 s).
    """

    kind: Literal["walk", "stand"] = "walk"
    """``walk``: the periodic schedule; ``stand``: both feet always in contact."""
    stance_time: float = 0.5
    """Time each foot is in contact per gait cycle, both double supports included (s)."""
    double_support_time: float = 0.1
    """Duration of each double-support period (s); two per cycle."""
    initial_double_support_time: float = 0.1
    """The gait starts at t = 0 in double support for this long before the first lift-off (s)."""
    first_swing_foot: Literal["left", "right"] = "left"
    """The foot that lifts off first."""
    swing_height: float = 0.03
    """Apex clearance of the swing-foot height arc (m), reached at mid-swing."""
    approach_steps: int = 1
    """Swing stages within this many WB steps before touchdown are 'approach' stages (-)."""

    def validate(self) -> None:
        """Check positive times, a positive swing time and a non-negative clearance."""
        _positive(self.stance_time, "stance_time")
        _nonnegative(self.double_support_time, "double_support_time")
        _nonnegative(self.initial_double_support_time, "initial_double_support_time")
        _require(
            self.swing_time > 0.0,
            "double_support_time",
            f"swing time = stance_time - 2 * double_support_time = {self.swing_time!r} s, "
            "must be > 0",
        )
        _nonnegative(self.swing_height, "swing_height")
        _require(
            self.approach_steps >= 0,
            "approach_steps",
            f"must be >= 0, got {self.approach_steps}",
        )

    @property
    def swing_time(self) -> float:
        """Swing duration of one foot = single-support duration (s)."""
        return self.stance_time - 2.0 * self.double_support_time

    @property
    def cycle_time(self) -> float:
        """Gait period: two steps (s)."""
        return self.stance_time + self.swing_time


@dataclasses.dataclass(frozen=True, slots=True)
class TargetConfig(_Section):
    """Walking command. Velocities are in the base (heading) frame."""

    vx: float = 0.3
    """Forward base velocity (m/s)."""
    vy: float = 0.0
    """Lateral base velocity (m/s)."""
    wz: float = 0.0
    """Yaw rate (rad/s)."""
    base_height: float | None = None
    """Base height reference (m); None: the robot's standing keyframe height."""

    def validate(self) -> None:
        """Check a positive base height when one is given."""
        if self.base_height is not None:
            _positive(self.base_height, "base_height")


@dataclasses.dataclass(frozen=True, slots=True)
class CostTerm(_Section):
    """One named least-squares residual: diagonal ``weight`` entries, switchable by ``enabled``."""

    weight: tuple[float, ...]
    """Diagonal weights (units: 1 / residual unit squared); see the table for the length."""
    enabled: bool = True
    """False drops the residual from the OCP entirely."""

    def validate(self) -> None:
        """Check a non-empty, non-negative weight vector."""
        _require(len(self.weight) >= 1, "weight", "must have at least one entry")
        for i, w in enumerate(self.weight):
            _nonnegative(w, f"weight[{i}]")


class _CostTable(_Section):
    """Shared behaviour of the cost tables (one :class:`CostTerm` field per weight entry of the
    phase's terms in :mod:`cfmpc.ocp.terms`)."""

    __slots__ = ()
    _PREFIX: ClassVar[str] = "cost"
    _SPECS: ClassVar[Mapping[str, Any]] = {}

    def validate(self) -> None:
        """Check each entry's weight length against the term's allowed sizes."""
        for name, spec in self._SPECS.items():
            term: CostTerm = getattr(self, name)
            n = len(term.weight)
            if JOINTS in spec.sizes:
                continue  # 1 or n_j: checked against the robot when the problem is built
            _require(
                n in spec.sizes,
                f"{name}.weight",
                f"has {n} entries, expected {' or '.join(map(str, spec.sizes))}",
            )

    def term_names(self) -> tuple[str, ...]:
        """All weight entries, in table order."""
        return tuple(self._SPECS)

    def enabled(self, name: str) -> bool:
        """Whether weight entry ``name`` is enabled."""
        return bool(getattr(self, name).enabled)


def _cost_table(cls_name: str, prefix: str, costs: tuple[Any, ...], doc: str) -> type:
    """A frozen config dataclass with one CostTerm field per weight entry of ``costs``,
    defaulting to the terms' Table I values."""
    specs = term_table(costs)

    def default(w: Any) -> Any:
        return dataclasses.field(default_factory=lambda: CostTerm(weight=tuple(
            float(x) for x in w.default)))

    cls = dataclasses.make_dataclass(
        cls_name,
        [(key, CostTerm, default(w)) for key, w in specs.items()],
        bases=(_CostTable,),
        frozen=True,
        slots=True,
        namespace={"_PREFIX": prefix, "_SPECS": specs,
                   "__doc__": doc + "\n\nEntries: " + "; ".join(
                       f"``{k}``: {w.doc}" for k, w in specs.items())},
    )
    cls.__module__ = __name__
    return cls


WBCost = _cost_table(
    "WBCost", "cost.wb", WB_COSTS,
    "Whole-body stage cost, eq. (6) and Table I (WB phase); the transition cost L_t uses the "
    "terms without the input terms (torque, wrench).")
SRBCost = _cost_table(
    "SRBCost", "cost.srb", SRB_COSTS,
    "Single-rigid-body stage cost, eq. (13) and Table I (SRB phase); the terminal cost L_f "
    "uses the terms without the input terms (foot_vel, wrench).")


@dataclasses.dataclass(frozen=True, slots=True)
class CostConfig(_Section):
    """Cost tables of both phases (transition / terminal reuse them, minus the input terms)."""

    wb: WBCost = dataclasses.field(default_factory=WBCost)  # type: ignore[valid-type]
    """Whole-body stage and transition cost."""
    srb: SRBCost = dataclasses.field(default_factory=SRBCost)  # type: ignore[valid-type]
    """Single-rigid-body stage and terminal cost."""


@dataclasses.dataclass(frozen=True, slots=True)
class ReachBox(_Section):
    """Axis-aligned box of admissible sole-centre positions in the base frame (m), eq. (9)."""

    lower: tuple[float, float, float]
    """Lower corner (x, y, z) in the base frame (m)."""
    upper: tuple[float, float, float]
    """Upper corner (x, y, z) in the base frame (m)."""

    def validate(self) -> None:
        """Check lower < upper on every axis."""
        for i, axis in enumerate("xyz"):
            _require(
                self.lower[i] < self.upper[i],
                f"lower[{i}]",
                f"{axis}: lower {self.lower[i]!r} must be < upper {self.upper[i]!r}",
            )


@dataclasses.dataclass(frozen=True, slots=True)
class Slack(_Section):
    """Softening of a constraint group: L1 and L2 penalties on the slack (acados z, Z)."""

    soft: bool = True
    """False: hard constraint (no slack)."""
    l1: float = 1e3
    """Linear penalty per unit of violation (1/m or 1/rad)."""
    l2: float = 1e4
    """Quadratic penalty per squared unit of violation (1/m^2 or 1/rad^2)."""

    def validate(self) -> None:
        """Check non-negative penalties; a soft constraint needs some penalty."""
        _nonnegative(self.l1, "l1")
        _nonnegative(self.l2, "l2")
        _require(
            not self.soft or self.l1 > 0.0 or self.l2 > 0.0,
            "l1",
            "a soft constraint needs l1 > 0 or l2 > 0",
        )


@dataclasses.dataclass(frozen=True, slots=True)
class ConstraintsConfig(_Section):
    """Constraint parameters. Values the paper leaves unnumbered are ours (see paper.toml)."""

    mu: float = 0.7
    """Friction coefficient of the rectangular wrench cone (-)."""
    cop_margin: float = 0.9
    """Fraction of the foot's half-length / half-width the CoP may use in the cone (-)."""
    fz_max: float = 2.0
    """f_z^max as a multiple of the robot weight m g, per foot (-)."""
    h_max: float = 0.10
    """Maximal swing-foot height in eqs. (4), (10) (m)."""
    reach_left: ReachBox = dataclasses.field(
        default_factory=lambda: ReachBox(lower=(-0.30, 0.03, -0.76), upper=(0.30, 0.25, -0.45))
    )
    """SRB reachability box of the left foot in the base frame (m)."""
    reach_right: ReachBox = dataclasses.field(
        default_factory=lambda: ReachBox(lower=(-0.30, -0.25, -0.76), upper=(0.30, -0.03, -0.45))
    )
    """SRB reachability box of the right foot in the base frame (m)."""
    joint_position_limits: bool = True
    """Enforce the robot's joint position limits (box on the state)."""
    joint_velocity_limits: bool = True
    """Enforce the robot's joint velocity limits (box on the state)."""
    torque_limits: bool = True
    """Enforce the robot's torque limits (box on the input; always hard)."""
    forms: Literal["cheapest", "nonlinear"] = "cheapest"
    """Solver form of the constraints: "cheapest" gives each constraint the cheapest form its
    expression allows (boxes on x / u, linear rows, nonlinear rows); "nonlinear" makes them
    all nonlinear rows (the same constraints, for comparison)."""
    slack_joint_limits: Slack = dataclasses.field(
        default_factory=lambda: Slack(soft=True, l1=1e2, l2=1e3)
    )
    """Softening of the joint position / velocity limits."""
    slack_foot_kinematics: Slack = dataclasses.field(
        default_factory=lambda: Slack(soft=True, l1=10.0, l2=1e5)
    )
    """Softening of the contact kinematics, eqs. (4), (5), (10), and of no-slip (small L1, large
    L2: no-slip uses J_c(q0) while (4)-(5) use the exact kinematics)."""
    slack_reachability: Slack = dataclasses.field(
        default_factory=lambda: Slack(soft=True, l1=1e3, l2=1e4)
    )
    """Softening of the SRB reachability box, eq. (9)."""

    def validate(self) -> None:
        """Check ranges and that the lateral bounds keep the left foot left of the right foot."""
        _positive(self.mu, "mu")
        _require(
            0.0 < self.cop_margin <= 1.0, "cop_margin", f"must be in (0, 1], got {self.cop_margin}"
        )
        _positive(self.fz_max, "fz_max")
        _positive(self.h_max, "h_max")
        _require(
            self.reach_left.lower[1] >= self.reach_right.upper[1],
            "reach_left.lower",
            f"left lateral lower bound {self.reach_left.lower[1]!r} m must be >= right lateral "
            f"upper bound {self.reach_right.upper[1]!r} m (side-dependent bounds, eq. 9)",
        )


@dataclasses.dataclass(frozen=True, slots=True)
class ControllerConfig(_Section):
    """The MPC loop."""

    rate_hz: float = 100.0
    """Control rate (Hz); one MPC solve per tick."""
    realtime: bool = False
    """False: simulation pauses while solving; True: simulated time advances by the measured
    solve time and the new torque arrives that late."""
    fallback: Literal["previous_plan", "hold", "damping", "abort"] = "previous_plan"
    """On a failed solve: play the previous plan's next input, hold the last torque, apply joint
    damping, or abort the run."""
    max_consecutive_failures: int = 10
    """After this many failed solves in a row the run is declared failed (-)."""

    def validate(self) -> None:
        """Check a positive rate and failure count."""
        _positive(self.rate_hz, "rate_hz")
        _require(
            self.max_consecutive_failures >= 1,
            "max_consecutive_failures",
            f"must be >= 1, got {self.max_consecutive_failures}",
        )

    @property
    def period(self) -> float:
        """Control period (s)."""
        return 1.0 / self.rate_hz


@cache
def default_robot() -> str:
    """The default robot: ``sim.robot`` of :data:`DEFAULT_CONFIG` (no robot is named in code)."""
    try:
        with open(DEFAULT_CONFIG, "rb") as fh:
            name = tomllib.load(fh).get("sim", {}).get("robot")
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{DEFAULT_CONFIG}: cannot read the default robot: {exc}") from exc
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{DEFAULT_CONFIG}: sim.robot: missing (it names the default robot)")
    return name


@dataclasses.dataclass(frozen=True, slots=True)
class SimConfig(_Section):
    """MuJoCo simulation of one run."""

    robot: str = dataclasses.field(default_factory=default_robot)
    """Bundled robot name or robot folder path; default: the one named by DEFAULT_CONFIG."""
    timestep: float = 0.001
    """Physics step (s)."""
    duration: float = 5.0
    """Simulated time of a run (s)."""
    seed: int = 0
    """Seed of the initial-state perturbation (-)."""
    init_q_std: float = 0.0
    """Std of the Gaussian initial perturbation of q (m for base position, rad otherwise)."""
    init_v_std: float = 0.0
    """Std of the Gaussian initial perturbation of v (m/s, rad/s)."""

    def validate(self) -> None:
        """Check positive times, a non-negative seed and perturbation scales."""
        _require(bool(self.robot), "robot", "must not be empty")
        _positive(self.timestep, "timestep")
        _positive(self.duration, "duration")
        _require(self.seed >= 0, "seed", f"must be >= 0, got {self.seed}")
        _nonnegative(self.init_q_std, "init_q_std")
        _nonnegative(self.init_v_std, "init_v_std")


@dataclasses.dataclass(frozen=True, slots=True)
class Config(_Section):
    """The whole run configuration; build with :func:`load_config`, pass explicitly."""

    horizon: HorizonConfig = dataclasses.field(default_factory=HorizonConfig)
    gait: GaitConfig = dataclasses.field(default_factory=GaitConfig)
    target: TargetConfig = dataclasses.field(default_factory=TargetConfig)
    cost: CostConfig = dataclasses.field(default_factory=CostConfig)
    constraints: ConstraintsConfig = dataclasses.field(default_factory=ConstraintsConfig)
    solver: SolverOptions = dataclasses.field(default_factory=SolverOptions)
    """acados SQP options, Appendix B (:class:`cfmpc.solver.SolverOptions`)."""
    controller: ControllerConfig = dataclasses.field(default_factory=ControllerConfig)
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)

    def validate(self) -> None:
        """Cross-section checks: clearance <= h_max, approach fits the swing, period / timestep."""
        _require(
            self.gait.swing_height <= self.constraints.h_max,
            "gait.swing_height",
            f"{self.gait.swing_height!r} m exceeds constraints.h_max = "
            f"{self.constraints.h_max!r} m",
        )
        window = self.gait.approach_steps * self.horizon.dt_wb
        _require(
            window <= self.gait.swing_time + 1e-12,
            "gait.approach_steps",
            f"approach window {window!r} s (approach_steps * horizon.dt_wb) exceeds the swing "
            f"time {self.gait.swing_time!r} s",
        )
        ratio = self.controller.period / self.sim.timestep
        _require(
            abs(ratio - round(ratio)) <= _INT_TOL * max(ratio, 1.0) and round(ratio) >= 1,
            "sim.timestep",
            f"control period 1/controller.rate_hz = {self.controller.period!r} s is not an "
            f"integer multiple of {self.sim.timestep!r} s",
        )

    def replace_dotted(self, overrides: Mapping[str, object], where: str = "overrides") -> Config:
        """A new validated config with dotted keys replaced, e.g. ``{"horizon.alpha": 0.3}``."""
        return replace_dotted(self, overrides, where)


# --------------------------------------------------------------------------------------------
# Generic loader
# --------------------------------------------------------------------------------------------


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix and name else prefix or name


def _err(where: str, path: str, message: str) -> ConfigError:
    return ConfigError(f"{where}: {path or '<top level>'}: {message}")


@cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _init_fields(cls: type) -> dict[str, dataclasses.Field[Any]]:
    return {f.name: f for f in dataclasses.fields(cls) if f.init}


def _describe(value: object) -> str:
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{type(value).__name__} {text}"


def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in get_args(tp))
    if origin in (Union, types.UnionType):
        return " | ".join(_type_name(a) for a in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"list of {_type_name(args[0])}"
        return f"list of {len(args)} ({', '.join(_type_name(a) for a in args)})"
    if tp is type(None):
        return "None"
    if dataclasses.is_dataclass(tp):
        return f"table ({tp.__name__})"
    return getattr(tp, "__name__", repr(tp))


def _suggest(key: str, names: Iterable[str], prefix: str) -> str:
    close = difflib.get_close_matches(key, list(names), n=1, cutoff=0.6)
    return f" (did you mean '{_join(prefix, close[0])}'?)" if close else ""


def _convert(tp: Any, value: object, where: str, path: str) -> Any:
    """Check ``value`` against annotation ``tp`` and return it in its canonical (frozen) form."""
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None:
            if type(None) in args:
                return None
            raise _err(where, path, f"expected {_type_name(tp)}, got None")
        options = [a for a in args if a is not type(None)]
        if len(options) == 1:
            return _convert(options[0], value, where, path)
        for option in options:
            try:
                return _convert(option, value, where, path)
            except ConfigError:
                continue
        raise _err(where, path, f"expected {_type_name(tp)}, got {_describe(value)}")
    if value is None:
        raise _err(where, path, f"expected {_type_name(tp)}, got None")
    if origin is Literal:
        for allowed in get_args(tp):
            if value == allowed and isinstance(value, bool) == isinstance(allowed, bool):
                return allowed
        raise _err(where, path, f"must be one of {_type_name(tp)}, got {value!r}")
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if isinstance(value, tp):
            value = to_dict(value)
        if not isinstance(value, Mapping):
            raise _err(where, path, f"expected a table, got {_describe(value)}")
        return from_mapping(tp, value, where, prefix=path)
    if origin is tuple:
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if not isinstance(value, list | tuple):
            raise _err(where, path, f"expected {_type_name(tp)}, got {_describe(value)}")
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            item_types = [args[0]] * len(value)
        else:
            if len(value) != len(args):
                raise _err(where, path, f"expected {len(args)} entries, got {len(value)}")
            item_types = list(args)
        return tuple(
            _convert(t, v, where, f"{path}[{i}]")
            for i, (t, v) in enumerate(zip(item_types, value, strict=True))
        )
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        for member in tp:
            if value == member or value == member.value or value == member.name:
                return member
        allowed = ", ".join(repr(m.value) for m in tp)
        raise _err(where, path, f"must be one of {allowed}, got {value!r}")
    if tp is bool:
        if isinstance(value, bool | np.bool_):
            return bool(value)
        raise _err(where, path, f"expected a boolean, got {_describe(value)}")
    if tp is int:
        if isinstance(value, numbers.Integral) and not isinstance(value, bool):
            return int(value)
        raise _err(where, path, f"expected an integer, got {_describe(value)}")
    if tp is float:
        if isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_):
            x = float(value)
            if not math.isfinite(x):
                raise _err(where, path, f"must be a finite number, got {x!r}")
            return x
        raise _err(where, path, f"expected a number, got {_describe(value)}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise _err(where, path, f"expected a string, got {_describe(value)}")
    raise TypeError(f"{path}: unsupported field annotation {tp!r} for the config loader")


def _default_of(f: dataclasses.Field[Any]) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def _is_instance(obj: object) -> bool:
    return dataclasses.is_dataclass(obj) and not isinstance(obj, type)


def from_mapping(cls: type[T], mapping: Mapping[str, object], where: str, *, prefix: str = "") -> T:
    """Build the frozen dataclass ``cls`` from a (nested) mapping, checking every value.

    ``where`` names the source in error messages (a file path); ``prefix`` is the dotted name of
    ``cls`` inside it. Keys that are not init fields are errors; missing keys take the field
    default (a field without default is required), also inside a partial table whose field has
    a dataclass default. Supported annotations: bool, int, float
    (finite; ints accepted), str, Literal, Enum, ``tuple[X, ...]``, fixed ``tuple[X, Y]``,
    nested dataclasses and ``X | None``. After construction ``validate()`` is called if defined.
    """
    if not (dataclasses.is_dataclass(cls) and isinstance(cls, type)):
        raise TypeError(f"from_mapping needs a dataclass type, got {cls!r}")
    if not isinstance(mapping, Mapping):
        raise _err(where, prefix, f"expected a table, got {_describe(mapping)}")
    fields = _init_fields(cls)
    for key in mapping:
        if not isinstance(key, str) or key not in fields:
            known = ", ".join(fields)
            raise _err(
                where,
                _join(prefix, str(key)),
                f"unknown key{_suggest(str(key), fields, prefix)}; known keys here: {known}",
            )
    hints = _hints(cls)
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        path = _join(prefix, name)
        if name in mapping:
            value = mapping[name]
            default = _default_of(f)
            if isinstance(value, Mapping) and _is_instance(default):
                merged = to_dict(default)  # a partial table keeps the field's default values
                _merge(merged, value)
                value = merged
            kwargs[name] = _convert(hints[name], value, where, path)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise _err(where, path, "missing required key")
    try:
        obj = cls(**kwargs)
        validate = getattr(obj, "validate", None)
        if callable(validate):
            validate()
    except FieldValueError as exc:
        raise _err(where, _join(prefix, exc.field), exc.message) from exc
    except (ConfigError, ValueError, TypeError) as exc:
        field, message = _field_of_message(cls, str(exc))
        raise _err(where, _join(prefix, field), message) from exc
    return obj


def _field_of_message(cls: type, message: str) -> tuple[str, str]:
    """Split ``"[ClassName.]field[.sub]: text"`` into (field, text) if ``field`` is a field."""
    pattern = r"^(?:" + re.escape(cls.__name__) + r"\.)?([A-Za-z_][\w.\[\]]*):\s*(.*)$"
    match = re.match(pattern, message, re.DOTALL)
    if match and re.split(r"[.\[]", match.group(1))[0] in _init_fields(cls):
        return match.group(1), match.group(2)
    return "", message


def _leaf_type(cls: type, parts: list[str], where: str, key: str) -> Any:
    """The annotation at dotted path ``parts`` below dataclass ``cls``; unknown paths raise."""
    tp: Any = cls
    for i, part in enumerate(parts):
        options = [tp, *get_args(tp)] if get_origin(tp) in (Union, types.UnionType) else [tp]
        dc = next((o for o in options if dataclasses.is_dataclass(o)), None)
        here = ".".join(parts[:i])
        if dc is None:
            raise _err(where, key, f"'{here}' is a value, not a table")
        fields = _init_fields(dc)
        if part not in fields:
            raise _err(where, key, f"unknown key{_suggest(part, fields, here)}")
        tp = _hints(dc)[part]
    return tp


def _merge(base: dict[str, Any], update: Mapping[str, object]) -> None:
    for k, v in update.items():
        if isinstance(v, Mapping) and isinstance(base.get(k), dict):
            _merge(base[k], v)
        else:
            base[k] = v


def replace_dotted(obj: T, overrides: Mapping[str, object], where: str = "overrides") -> T:
    """A copy of dataclass ``obj`` with dotted-key overrides applied, re-validated as a whole.

    A mapping value at a table key updates that table's keys (the others keep their values).
    Unknown dotted keys raise :class:`ConfigError` naming ``where`` and the key.
    """
    data = to_dict(obj)
    for key, value in overrides.items():
        parts = key.split(".") if isinstance(key, str) else [""]
        if not all(parts):
            raise _err(where, str(key), "malformed dotted key")
        _leaf_type(type(obj), parts, where, key)
        node = data
        for part in parts[:-1]:
            if not isinstance(node.get(part), dict):
                node[part] = {}
            node = node[part]
        leaf = parts[-1]
        if isinstance(value, Mapping) and isinstance(node.get(leaf), dict):
            _merge(node[leaf], value)
        else:
            node[leaf] = value
    return from_mapping(type(obj), data, where)


def parse_overrides(items: Iterable[str], where: str = "command line") -> dict[str, object]:
    """Parse ``key=value`` strings (CLI flags); values are TOML literals, else plain strings."""
    out: dict[str, object] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key, text = key.strip(), text.strip()
        if not sep or not key:
            raise _err(where, key or item, f"expected key=value, got {item!r}")
        try:
            out[key] = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            out[key] = text
    return out


def robot_overrides(robot: str) -> tuple[str, Mapping[str, object]]:
    """The ``[config]`` table of robot ``robot``'s robot.toml and its source name for errors.

    ``robot`` is a bundled robot name or a folder, as ``sim.robot``. A folder without a
    robot.toml gives no overrides (loading the robot reports it); a malformed robot.toml raises
    :class:`~cfmpc.errors.RobotError`.
    """
    folder = resolve_robot_folder(robot)
    if not folder.is_dir():
        parse_description(folder)  # raises the RobotError "robot folder: not found"
    if not (folder / TOML_NAME).is_file():
        return "", _NO_OVERRIDES
    desc = parse_description(folder)
    return f"{desc.toml_path} [config]", desc.config


def _robot_name(cfg: Config, overrides: Mapping[str, object]) -> str:
    name = overrides.get("sim.robot")
    sim = overrides.get("sim")
    if name is None and isinstance(sim, Mapping):
        name = sim.get("robot")
    return name if isinstance(name, str) and name else cfg.sim.robot


def load_config(
    path: str | Path | None = None,
    overrides: Mapping[str, object] = _NO_OVERRIDES,
    *,
    robot_tuning: bool = True,
    overrides_source: str | None = None,
) -> Config:
    """Load a :class:`Config`: built-in defaults < config file < robot tuning < ``overrides``.

    ``path`` (default ``configs/paper.toml``) may also be a bare name found in
    :data:`CONFIG_DIR` (``"paper"``); keys missing from the file take the dataclass defaults
    (which equal paper.toml). The robot is ``overrides["sim.robot"]`` if given, else the file's
    ``sim.robot``; its robot.toml ``[config]`` table (values that scale with the robot: gait
    timing, swing height, base height, reachability boxes...) is applied next unless
    ``robot_tuning`` is false, then ``overrides`` (the command line), which win over both.
    Errors name the file and dotted key (``overrides_source`` names the overrides).
    """
    if path is None:
        file = DEFAULT_CONFIG
    else:
        file = Path(path)
        if not file.exists() and file.suffix == "" and (CONFIG_DIR / f"{file}.toml").exists():
            file = CONFIG_DIR / f"{file}.toml"
    try:
        with open(file, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{file}: config file not found") from None
    except OSError as exc:
        raise ConfigError(f"{file}: cannot read: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{file}: invalid TOML: {exc}") from exc
    cfg = from_mapping(Config, data, str(file))
    if robot_tuning:
        robot = _robot_name(cfg, overrides)
        named_by = str(file) if robot == cfg.sim.robot else overrides_source or "overrides"
        try:
            where, tuned = robot_overrides(robot)
        except RobotError as exc:
            raise ConfigError(f"{named_by}: sim.robot = {robot!r}: {exc}") from exc
        if tuned:
            cfg = replace_dotted(cfg, tuned, where)
    if overrides:
        cfg = replace_dotted(cfg, overrides, overrides_source or f"{file} (overrides)")
    return cfg


# --------------------------------------------------------------------------------------------
# Serialization
# --------------------------------------------------------------------------------------------


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value) if f.init}
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, enum.Enum):
        return _plain(value.value)
    if isinstance(value, np.generic):
        return value.item()
    return value


def to_dict(obj: object) -> dict[str, Any]:
    """Nested plain dict (lists for tuples, None kept) of a config dataclass; deterministic."""
    if not (dataclasses.is_dataclass(obj) and not isinstance(obj, type)):
        raise TypeError(f"to_dict needs a dataclass instance, got {type(obj).__name__}")
    return _plain(obj)


def config_hash(*objs: object) -> str:
    """SHA-256 hex digest of one or more config dataclasses (type names + values)."""
    payload = [[type(o).__qualname__, to_dict(o)] for o in objs]
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        inner = ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items() if v is not None)
        return "{ " + inner + " }" if inner else "{}"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def to_toml(obj: object) -> str:
    """TOML text of a config dataclass that :func:`load_config` reads back (None fields omitted)."""
    lines: list[str] = []

    def table(name: str, data: dict[str, Any]) -> None:
        scalars = {k: v for k, v in data.items() if not isinstance(v, dict)}
        nested = {k: v for k, v in data.items() if isinstance(v, dict)}
        if scalars or not nested:
            if name:
                lines.append(f"[{name}]")
            lines.extend(f"{k} = {_toml_value(v)}" for k, v in scalars.items() if v is not None)
            lines.append("")
        for k, v in nested.items():
            table(_join(name, k), v)

    table("", to_dict(obj))
    return "\n".join(lines).strip() + "\n"
