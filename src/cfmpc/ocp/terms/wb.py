"""Whole-body phase terms: the cost of eq. (6) (Table I, WB) and the constraints of Sec. II-A.

Symbols (Build.extra): dq = [dq_base, dq_joints], v = [v_base, v_joints] (local coordinates
around q0, Pinocchio conventions), q0 = P["q0"], R0 = R(q0). Wrenches are in the sole frames.
Writers read the controller's tick (attributes named in each writer) on the WB gait rows.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from cfmpc.ocp.terms.base import (
    JOINTS,
    Build,
    ConstraintDefinition,
    CostDefinition,
    WeightSpec,
    repeat_cols,
    select,
)
from cfmpc.ocp.wrench_cone import WRENCH_CONE_ROWS
from cfmpc.robot import SIDES

__all__ = ["WB_COSTS", "WB_CONSTRAINTS", "base_pose_residual", "base_pose_cost",
           "base_vel_cost", "wrench_cost"]

_INF = np.inf


def base_pose_residual(dq_base: ca.SX, R0: ca.SX) -> ca.SX:
    """[R0 dp (world-frame displacement, m), dtheta (rad)]: W_q's (x, y, z) weights act on world
    axes, so the height weight is on the world height whatever the base's tilt."""
    return ca.vertcat(R0 @ dq_base[0:3], dq_base[3:6])


def _feet(b: Build, quantity: str) -> ca.SX:
    kin, dq, q0 = b.kin, b["dq"], b["q0"]
    if quantity == "roll_pitch":
        return ca.vertcat(*[ca.vertcat(kin.foot_roll(dq, q0, s), kin.foot_pitch(dq, q0, s))
                            for s in SIDES])
    fn = {"height": kin.foot_height, "yaw": kin.foot_yaw, "hip_y": kin.foot_hip_y_distance}
    return ca.vertcat(*[fn[quantity](dq, q0, s) for s in SIDES])


def _foot_vel_weight(tick, rows, w):
    swing = w.get("foot_vel_swing")
    swing = np.zeros(6) if swing is None else swing
    app = w.get("foot_vel_approach")
    app = swing if app is None else app
    sw = 1.0 - tick.contact[rows, :]
    return select(repeat_cols(tick.approach[rows, :], 3), app,
                  select(repeat_cols(sw, 3), swing, 0.0))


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


WB_COSTS: tuple[CostDefinition, ...] = (
    base_pose_cost("W_q"),
    CostDefinition(
        "joint_pos",
        (WeightSpec("joint_pos", (1e-8,), (JOINTS,),
                    "W_q joint position regularization to the nominal keyframe, 1 or n_j "
                    "entries (1/rad^2)"),),
        lambda b: b.model.X["dq_joints"],
        reference=lambda t, r: ca.repmat(t.joint_pos_ref.T, r.stop - r.start, 1),
    ),
    base_vel_cost("W_v"),
    CostDefinition(
        "joint_vel",
        (WeightSpec("joint_vel", (0.05,), (JOINTS,),
                    "W_v joint velocity to the differential-IK reference, 1 or n_j entries "
                    "(s^2/rad^2)"),),
        lambda b: b.model.X["v_joints"],
        reference=lambda t, r: t.joint_vel_ref[r, :],
    ),
    CostDefinition(
        "foot_height",
        (WeightSpec("foot_height", (10,), (1,), "w_h foot height to the swing reference, per "
                    "foot (1/m^2)"),),
        lambda b: _feet(b, "height"), per_foot=True,
        reference=lambda t, r: t.foot_height_ref[r, :],
    ),
    CostDefinition(
        "foot_roll_pitch",
        (WeightSpec("foot_roll_pitch", (30, 30), (2,), "w_phi, w_theta foot roll and pitch "
                    "(1/rad^2)"),),
        lambda b: _feet(b, "roll_pitch"), per_foot=True,
    ),
    CostDefinition(
        "foot_yaw",
        (WeightSpec("foot_yaw", (60,), (1,), "w_psi foot yaw in the base frame to the turning "
                    "reference (0 without a yaw rate) (1/rad^2)"),),
        lambda b: _feet(b, "yaw"), per_foot=True,
        reference=lambda t, r: t.foot_yaw_ref[r, :],
    ),
    CostDefinition(
        "foot_hip_y",
        (WeightSpec("foot_hip_y", (10,), (1,), "w_yb foot-hip distance along the base y axis "
                    "(1/m^2)"),),
        lambda b: _feet(b, "hip_y"), per_foot=True,
    ),
    CostDefinition(
        "foot_vel",
        (WeightSpec("foot_vel_swing", (1, 1, 1), (3,), "W_p swing-foot velocity (x, y, z) to "
                    "its reference, swing nodes (s^2/m^2)"),
         WeightSpec("foot_vel_approach", (10, 10, 30), (3,), "W_p swing-foot velocity (x, y, "
                    "z), approach nodes (the WB steps before touchdown) (s^2/m^2)")),
        lambda b: ca.vertcat(*[b.kin.foot_velocity(b["dq"], b["v"], b["q0"], s)
                               for s in SIDES]),
        per_foot=True,
        reference=lambda t, r: t.foot_vel_ref[r, :],
        node_weight=_foot_vel_weight,
    ),
    CostDefinition(
        "torque",
        (WeightSpec("torque", (1e-13,), (JOINTS,), "W_u joint torque regularization, 1 or n_j "
                    "entries (1/(N m)^2)"),),
        lambda b: b.model.U["tau"], inputs=True,
    ),
    wrench_cost("W_u"),
)


def _no_slip_bounds(t, r):
    lo = select(repeat_cols(t.contact[r, :], 6), 0.0, -_INF)
    return lo, -lo


def _foot_height_bounds(t, r):
    c = t.contact[r, :]
    held = t.held_vals[r, [0, 3]]
    return select(c, held, 0.0), select(c, held, t.h_max)


def _foot_flat_bounds(t, r):
    c = repeat_cols(t.contact[r, :], 2)
    held = t.held_vals[r, [1, 2, 4, 5]]
    return select(c, held, -_INF), select(c, held, _INF)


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


def _slack(name: str):
    def get(c):
        s = getattr(c, name)
        return (s.l1, s.l2) if s.soft else None
    return get


WB_CONSTRAINTS: tuple[ConstraintDefinition, ...] = (
    cone_constraint(),
    fz_constraint(),
    ConstraintDefinition(
        "torque_limits",
        lambda b: b.model.U["tau"],
        lambda b: (b.robot.tau_min, b.robot.tau_max),
        "joint torque limits (N m), always hard",
        inputs=True, enabled=lambda c: c.torque_limits,
    ),
    ConstraintDefinition(
        "no_slip",
        lambda b: ca.vertcat(*[ca.reshape(b.model.P[f"Jc_{s}"], 6, b.robot.nv) @ b["v"]
                               for s in SIDES]),
        lambda b: (-_INF, _INF),
        "stance sole twist J_c(q0) v = 0, eq. (3)-(5) (m/s, rad/s); inactive in swing",
        slack=_slack("slack_foot_kinematics"), bounds_writer=_no_slip_bounds,
    ),
    ConstraintDefinition(
        "foot_height",
        lambda b: _feet(b, "height"),
        lambda b: (0.0, b.constraints.h_max),
        "sole height, eq. (4): the held support height in stance, [0, h_max] in swing (m)",
        slack=_slack("slack_foot_kinematics"), bounds_writer=_foot_height_bounds,
    ),
    ConstraintDefinition(
        "foot_flat",
        lambda b: _feet(b, "roll_pitch"),
        lambda b: (-_INF, _INF),
        "sole roll and pitch, eq. (5): the held support tilt in stance (rad); inactive in "
        "swing",
        slack=_slack("slack_foot_kinematics"), bounds_writer=_foot_flat_bounds,
    ),
    ConstraintDefinition(
        "joint_position",
        lambda b: b["q0"][7:] + b.model.X["dq_joints"],
        lambda b: (b.robot.q_min, b.robot.q_max),
        "joint position limits on q0 + dq (rad), paper II-A.5",
        slack=_slack("slack_joint_limits"), enabled=lambda c: c.joint_position_limits,
    ),
    ConstraintDefinition(
        "joint_velocity",
        lambda b: b.model.X["v_joints"],
        lambda b: (-b.robot.v_max, b.robot.v_max),
        "joint velocity limits (rad/s)",
        slack=_slack("slack_joint_limits"), enabled=lambda c: c.joint_velocity_limits,
    ),
)
