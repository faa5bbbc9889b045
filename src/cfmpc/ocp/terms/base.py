"""Term objects: one named cost residual or constraint, with everything that depends on it.

A :class:`CostDefinition` holds a residual's name, its config weights (names, defaults, allowed
lengths, units), whether it uses the input, its CasADi residual and its per-tick reference (and
per-node weight) writers. A :class:`ConstraintDefinition` holds a constraint's name, its CasADi
expression, default bounds, softening and its per-tick bound writer; its solver form (box,
linear, nonlinear) follows from the expression (:func:`cfmpc.ocp.blocks.detect_kind`). The
config tables, the stage models and the controller's per-tick writing are all derived from
these objects, so a term is written in one place.

Builders receive a :class:`Build` (the model being built and the robot data); writers receive a
symbolic tick (the controller's per-tick quantities as CasADi matrices, fields and shapes in
:data:`TICK_FIELDS`) and the rows (horizon nodes) of the phase they write, and return CasADi
expressions of shape (rows, size): the controller compiles every writer of a configuration
into one function (:class:`cfmpc.controller.writer.TermWriter`). :func:`select` and
:func:`repeat_cols` are the elementwise helpers writers need.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["JOINTS", "TICK_FIELDS", "tick_field_shape", "WeightSpec", "CostDefinition",
           "ConstraintDefinition", "Build", "expand_weight", "term_table", "select", "repeat_cols"]

#: Marker in WeightSpec.sizes: 1 (broadcast) or one value per joint.
JOINTS = "joints"

#: The tick fields writers read: name -> shape in terms of n1 (horizon rows), rows_wb (WB rows,
#: n_wb + 1) and nj. contact / approach: 1.0 where true (left, right); pose, vel_ref: base
#: pose residual and base-frame velocity references; foot_height_ref (m); held_vals: held
#: support height (m), roll, pitch (rad) of the left then the right foot (0 where not held);
#: joint_pos_ref, joint_vel_ref (rad, rad/s); foot_vel_ref: world sole velocities (m/s);
#: foot_pos_ref: SRB foot xy in the base frame (m); foot_yaw_ref: sole yaw in the base frame
#: (rad); h_max (m), fz_max (N): scalars.
TICK_FIELDS: dict[str, tuple[str, ...]] = {
    "contact": ("n1", "2"), "approach": ("n1", "2"), "pose": ("n1", "6"),
    "vel_ref": ("n1", "6"), "foot_height_ref": ("n1", "2"), "held_vals": ("n1", "6"),
    "joint_pos_ref": ("nj",), "joint_vel_ref": ("rows_wb", "nj"),
    "foot_vel_ref": ("rows_wb", "6"), "foot_pos_ref": ("n1", "4"), "foot_yaw_ref": ("n1", "2"),
    "h_max": (),
    "fz_max": (),
}


def tick_field_shape(name: str, n1: int, rows_wb: int, nj: int) -> tuple[int, ...]:
    """The shape of tick field ``name`` (:data:`TICK_FIELDS`) for a horizon of n1 rows,
    rows_wb WB rows and nj joints."""
    dims = {"n1": n1, "rows_wb": rows_wb, "nj": nj}
    return tuple(dims[k] if k in dims else int(k) for k in TICK_FIELDS[name])


def _full(x: Any, n: int, m: int) -> ca.SX:
    if isinstance(x, ca.SX):
        return ca.repmat(x, n, m) if x.shape == (1, 1) else x
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        return ca.SX(ca.DM.ones(n, m) * float(a))
    return ca.SX(ca.repmat(ca.DM(a.reshape(1, -1)), n, 1))


def select(c: ca.SX, a: Any, b: Any) -> ca.SX:
    """Elementwise ``a`` where ``c`` (1.0 / 0.0 entries) else ``b``; a, b: matrices of c's
    shape, 1 x 1 expressions, scalars or rows (broadcast over c's rows; +-inf allowed)."""
    n, m = c.shape
    return ca.if_else(c > 0.5, _full(a, n, m), _full(b, n, m))


def repeat_cols(c: ca.SX, k: int) -> ca.SX:
    """Each column of c repeated k times ([c0 c0 c1 c1] for k = 2), as numpy's repeat."""
    return ca.horzcat(*[c[:, j] for j in range(c.shape[1]) for _ in range(k)])


@dataclass(frozen=True)
class WeightSpec:
    """One config weight entry ``cost.<phase>.<key>`` (diagonal weights, ``enabled``).

    default: Table I values; sizes: allowed lengths (ints, or :data:`JOINTS` for 1 or n_j);
    doc: what it weighs, with units.
    """

    key: str
    default: tuple[float, ...]
    sizes: tuple[int | str, ...]
    doc: str


@dataclass(frozen=True)
class Build:
    """What builders see: the stage model and the data of the robot and configuration.

    model: the StageModel being built; robot, kin: the robot and its symbolic kinematics;
    constraints: the ConstraintsConfig; geometry: the contact geometry; extra: phase-specific
    symbols (e.g. "dq", "v", "R0").
    """

    model: Any
    robot: Any
    kin: Any
    constraints: Any
    geometry: Any
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __getitem__(self, key: str) -> Any:
        return self.extra[key]


Writer = Callable[[Any, slice], np.ndarray]


@dataclass(frozen=True)
class CostDefinition:
    """The registry's definition of one cost term of a phase: a named least-squares residual.

    weights: its config entries (usually one, named like the term); per_foot: the weights
    apply to each foot's half of the residual; inputs: the residual uses u (left out of the
    transition / terminal nodes); residual(build) -> SX; reference(tick, rows) -> (rows, size)
    or None for 0; node_weight(tick, rows, weights) -> (rows, size) per-node weights or None
    (the config weights on every node), weights being {key: expanded vector}.
    """

    name: str
    weights: tuple[WeightSpec, ...]
    residual: Callable[[Build], Any]
    inputs: bool = False
    per_foot: bool = False
    reference: Writer | None = None
    node_weight: Callable[[Any, slice, Mapping[str, np.ndarray]], np.ndarray] | None = None


@dataclass(frozen=True)
class ConstraintDefinition:
    """The registry's definition of one constraint block of a phase: ``lower <= expr <=
    upper``.

    expr(build) -> SX; bounds(build) -> (lower, upper) defaults (+-inf open a side);
    slack(constraints config) -> SlackSpec-like (l1, l2) or None for a hard constraint;
    enabled(constraints config) -> bool; inputs: the block uses u (left out of transition /
    terminal nodes); bounds_writer(tick, rows) -> ((rows, size), (rows, size)) per tick or
    None (defaults kept). State-only blocks are inactive at the fixed first node.
    """

    name: str
    expr: Callable[[Build], Any]
    bounds: Callable[[Build], tuple[Any, Any]]
    doc: str
    inputs: bool = False
    slack: Callable[[Any], Any] | None = None
    enabled: Callable[[Any], bool] | None = None
    bounds_writer: Callable[[Any, slice], tuple[np.ndarray, np.ndarray]] | None = None


def expand_weight(values: Any, spec: WeightSpec, block: int, per_foot: bool, nj: int,
                  where: str) -> np.ndarray:
    """The diagonal of a term's W from its config values: a length-1 entry broadcasts over the
    block (one foot's part when per_foot), then the block is repeated per foot."""
    w = np.asarray(values, dtype=float).reshape(-1)
    allowed = {nj if s == JOINTS else s for s in spec.sizes} | ({1} if JOINTS in spec.sizes
                                                               else set())
    if w.size not in allowed:
        sizes = " or ".join(str(s) for s in sorted(allowed))
        raise ValueError(f"{where}.weight: has {w.size} entries, expected {sizes}")
    if w.size == 1 and block != 1:
        w = np.full(block, w[0])
    if w.size != block:
        raise ValueError(f"{where}.weight: has {w.size} entries, the residual needs {block}")
    return np.tile(w, 2) if per_foot else w


def term_table(costs: tuple[CostDefinition, ...]) -> dict[str, WeightSpec]:
    """The weight entries of a phase's cost terms by config key (checked unique)."""
    out: dict[str, WeightSpec] = {}
    for c in costs:
        for w in c.weights:
            if w.key in out:
                raise ValueError(f"cost weight '{w.key}' is declared twice")
            out[w.key] = w
    return out
