"""The ocp layer's config sections: the cost tables (derived from :mod:`cfmpc.ocp.terms`) and
the constraint parameters."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar, Literal

from cfmpc.configlib import Section, nonnegative, positive, require
from cfmpc.ocp.terms import (
    JOINTS,
    SRB_CONSTRAINTS,
    SRB_COSTS,
    WB_CONSTRAINTS,
    WB_COSTS,
    term_table,
)

__all__ = ["CostWeights", "WBCost", "SRBCost", "CostConfig", "ReachBox", "Slack",
           "ConstraintsConfig", "SOFT_CONSTRAINTS"]

#: The constraints a slack group softens, named ``<phase>.<constraint>`` (phase "wb": the WB
#: and transition nodes; "srb": the SRB and terminal nodes), the names ``constraints.hard``
#: takes.
SOFT_CONSTRAINTS: tuple[str, ...] = tuple(
    f"{phase}.{spec.name}"
    for phase, specs in (("wb", WB_CONSTRAINTS), ("srb", SRB_CONSTRAINTS))
    for spec in specs if spec.slack is not None
)


@dataclasses.dataclass(frozen=True, slots=True)
class CostWeights(Section):
    """The config entry of one cost term (``cost.<phase>.<key>``): its diagonal ``weight``
    entries, and ``enabled`` to switch it off."""

    weight: tuple[float, ...]
    """Diagonal weights (units: 1 / residual unit squared); see the table for the length."""
    enabled: bool = True
    """False drops the residual from the OCP entirely."""

    def validate(self) -> None:
        """Check a non-empty, non-negative weight vector."""
        require(len(self.weight) >= 1, "weight", "must have at least one entry")
        for i, w in enumerate(self.weight):
            nonnegative(w, f"weight[{i}]")


class _CostTable(Section):
    """Shared behaviour of the cost tables (one :class:`CostWeights` field per weight entry of the
    phase's terms in :mod:`cfmpc.ocp.terms`)."""

    __slots__ = ()
    _PREFIX: ClassVar[str] = "cost"
    _SPECS: ClassVar[Mapping[str, Any]] = {}

    def validate(self) -> None:
        """Check each entry's weight length against the term's allowed sizes."""
        for name, spec in self._SPECS.items():
            term: CostWeights = getattr(self, name)
            n = len(term.weight)
            if JOINTS in spec.sizes:
                continue  # 1 or n_j: checked against the robot when the problem is built
            require(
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
    """A frozen config dataclass with one CostWeights field per weight entry of ``costs``,
    defaulting to the terms' Table I values."""
    specs = term_table(costs)

    def default(w: Any) -> Any:
        return dataclasses.field(default_factory=lambda: CostWeights(weight=tuple(
            float(x) for x in w.default)))

    cls = dataclasses.make_dataclass(
        cls_name,
        [(key, CostWeights, default(w)) for key, w in specs.items()],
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
class CostConfig(Section):
    """Cost tables of both phases (transition / terminal reuse them, minus the input terms)."""

    wb: WBCost = dataclasses.field(default_factory=WBCost)  # type: ignore[valid-type]
    """Whole-body stage and transition cost."""
    srb: SRBCost = dataclasses.field(default_factory=SRBCost)  # type: ignore[valid-type]
    """Single-rigid-body stage and terminal cost."""


@dataclasses.dataclass(frozen=True, slots=True)
class ReachBox(Section):
    """Axis-aligned box of admissible sole-centre positions in the base frame (m), eq. (9)."""

    lower: tuple[float, float, float]
    """Lower corner (x, y, z) in the base frame (m)."""
    upper: tuple[float, float, float]
    """Upper corner (x, y, z) in the base frame (m)."""

    def validate(self) -> None:
        """Check lower < upper on every axis."""
        for i, axis in enumerate("xyz"):
            require(
                self.lower[i] < self.upper[i],
                f"lower[{i}]",
                f"{axis}: lower {self.lower[i]!r} must be < upper {self.upper[i]!r}",
            )


@dataclasses.dataclass(frozen=True, slots=True)
class Slack(Section):
    """Softening of a constraint group: L1 and L2 penalties on the slack (acados z, Z)."""

    soft: bool = True
    """False: hard constraint (no slack)."""
    l1: float = 1e3
    """Linear penalty per unit of violation (1/m or 1/rad)."""
    l2: float = 1e4
    """Quadratic penalty per squared unit of violation (1/m^2 or 1/rad^2)."""

    def validate(self) -> None:
        """Check non-negative penalties; a soft constraint needs some penalty."""
        nonnegative(self.l1, "l1")
        nonnegative(self.l2, "l2")
        require(
            not self.soft or self.l1 > 0.0 or self.l2 > 0.0,
            "l1",
            "a soft constraint needs l1 > 0 or l2 > 0",
        )


@dataclasses.dataclass(frozen=True, slots=True)
class ConstraintsConfig(Section):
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
    hard: tuple[str, ...] = ()
    """Soft constraints made hard one by one (no slack, whatever their group's ``soft``),
    named ``<phase>.<constraint>``: wb.no_slip, wb.foot_height, wb.foot_flat,
    wb.joint_position, wb.joint_velocity, srb.no_slip, srb.foot_height, srb.reach
    (:data:`SOFT_CONSTRAINTS`)."""

    def is_hard(self, phase: str, name: str) -> bool:
        """Whether constraint ``name`` of phase ``phase`` ("wb" or "srb") is in ``hard``."""
        return f"{phase}.{name}" in self.hard

    def validate(self) -> None:
        """Check ranges, that the lateral bounds keep the left foot left of the right foot,
        and that ``hard`` names soft constraints, each once."""
        for name in self.hard:
            require(name in SOFT_CONSTRAINTS, "hard",
                    f"{name!r} is not a soft constraint (one of {', '.join(SOFT_CONSTRAINTS)})")
        require(len(set(self.hard)) == len(self.hard), "hard", "a constraint is named twice")
        positive(self.mu, "mu")
        require(
            0.0 < self.cop_margin <= 1.0, "cop_margin", f"must be in (0, 1], got {self.cop_margin}"
        )
        positive(self.fz_max, "fz_max")
        positive(self.h_max, "h_max")
        require(
            self.reach_left.lower[1] >= self.reach_right.upper[1],
            "reach_left.lower",
            f"left lateral lower bound {self.reach_left.lower[1]!r} m must be >= right lateral "
            f"upper bound {self.reach_right.upper[1]!r} m (side-dependent bounds, eq. 9)",
        )


