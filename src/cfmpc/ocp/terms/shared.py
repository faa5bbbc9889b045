"""Terms both phases use: the base pose and velocity costs, the wrench regularization, the
wrench cone and normal-force constraints, and the bound writers and slack of the stance
constraints (no slip, foot height).

Wrenches are each foot's 6D wrench (WB: sole frame; SRB: base frame at q0); writers read the
controller's tick on the phase's gait rows.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from cfmpc.ocp.terms.base import (
    ConstraintDefinition,
    CostDefinition,
    WeightSpec,
    repeat_cols,
    select,
)
from cfmpc.ocp.wrench_cone import WRENCH_CONE_ROWS
from cfmpc.robot import SIDES

__all__ = ["base_pose_residual", "base_pose_cost", "base_vel_cost", "wrench_cost",
           "cone_constraint", "fz_constraint", "slack_weights", "no_slip_bounds",
           "foot_height_bounds"]

_INF = np.inf


def base_pose_residual(dq_base: ca.SX, R0: ca.SX) -> ca.SX:
    """[R0 dp (world-frame displacement, m), dtheta (rad)]: W_q's (x, y, z) weights act on world
    axes, so the height weight is on the world height whatever the base's tilt."""
    return ca.vertcat(R0 @ dq_base[0:3], dq_base[3:6])


def base_pose_cost(symbol: str) -> CostDefinition:
    """The base pose cost (weight ``symbol`` of Table I) on the pose residual, to tick.pose."""
    return CostDefinition(
        "base_pose",
        (WeightSpec("base_pose", (0, 0, 50, 10, 10, 1), (6,),
                    f"{symbol} base position / orientation (x, y, z world; roll, pitch, yaw) "
                    "(1/m^2, 1/rad^2)"),),
        lambda b: base_pose_residual(b.model.X["dq_base"], b["R0"]),
        reference=lambda t, r: t.pose[r, :],
    )


def base_vel_cost(symbol: str) -> CostDefinition:
    """The base velocity cost (weight ``symbol`` of Table I) on v_base, to tick.vel_ref."""
    return CostDefinition(
        "base_vel",
        (WeightSpec("base_vel", (40, 40, 10, 10, 10, 1), (6,),
                    f"{symbol} base velocity (vx, vy, vz, wx, wy, wz) in the base frame "
                    "(s^2/m^2, s^2/rad^2)"),),
        lambda b: b.model.X["v_base"],
        reference=lambda t, r: t.vel_ref[r, :],
    )


def wrench_cost(symbol: str) -> CostDefinition:
    """The contact wrench regularization (weight ``symbol`` of Table I) on both feet's
    wrenches (inputs w_left, w_right)."""
    return CostDefinition(
        "wrench",
        (WeightSpec("wrench", (1e-8,), (1, 6), f"{symbol} contact wrench regularization, 1 or "
                    "6 entries (fx, fy, fz, mx, my, mz) (1/N^2, 1/(N m)^2)"),),
        lambda b: ca.vertcat(b.model.U["w_left"], b.model.U["w_right"]), inputs=True,
        per_foot=True,
    )


def _fz_bounds(t, r):
    c = t.contact[r, :]
    return select(c, 0.0, -_INF), select(c, t.fz_max, _INF)


def _cone_bounds(t, r):
    c = repeat_cols(t.contact[r, :], WRENCH_CONE_ROWS)
    return select(c, t.cone_floor, -_INF), select(c, 0.0, _INF)


def cone_constraint() -> ConstraintDefinition:
    """The rectangular wrench cone of both feet (Caron et al. 2015), linear in u: A w <= 0
    on each foot's 6D wrench (WB: sole frame; SRB: base frame at q0); open in swing, where
    the wrench does not act (the contact parameter of the dynamics is 0)."""
    return ConstraintDefinition(
        "cone",
        lambda b: ca.vertcat(*[ca.DM(b.geometry.cone) @ b.model.U[f"w_{s}"] for s in SIDES]),
        lambda b: (b.geometry.cone_floor, 0.0),
        "rectangular wrench cone A w <= 0 of each foot in contact (friction, CoP, yaw torque) "
        "(N, N m); the lower side is never active (the writer's cone_floor)",
        inputs=True, bounds_writer=_cone_bounds,
    )


def fz_constraint() -> ConstraintDefinition:
    """The contact schedule, Sec. II-A.2: 0 <= f_z <= f_z^max for a foot in contact (a box on
    u); open in swing, where the wrench does not act."""
    return ConstraintDefinition(
        "fz",
        lambda b: ca.vertcat(*[b.model.U[f"w_{s}"][2] for s in SIDES]),
        lambda b: (0.0, b.geometry.fz_max),
        "normal force of each foot in contact: 0 <= f_z <= f_z^max (N); open in swing",
        inputs=True, bounds_writer=_fz_bounds,
    )


def slack_weights(name: str) -> Callable[[Any], tuple[Any, Any] | None]:
    """A term's slack: the (l1, l2) of the constraints config's slack ``name`` when it is
    soft, else None (hard)."""
    def get(c):
        s = getattr(c, name)
        return (s.l1, s.l2) if s.soft else None
    return get


def no_slip_bounds(width: int) -> Callable[[Any, slice], tuple[Any, Any]]:
    """The no-slip bound writer of ``width`` rows per foot: 0 = 0 in stance, open in swing."""
    def bounds(t, r):
        lo = select(repeat_cols(t.contact[r, :], width), 0.0, -_INF)
        return lo, -lo
    return bounds


def foot_height_bounds(t, r):
    """The foot height bound writer: the held support height in stance, [floor, floor +
    h_max] in swing, floor = the lower of the swing's lift-off and landing heights (held_vals'
    swing rows; 0 on the flat floor)."""
    c = t.contact[r, :]
    held = t.held_vals[r, [0, 3]]
    return held, select(c, held, held + t.h_max)
