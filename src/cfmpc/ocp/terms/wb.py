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
from cfmpc.ocp.terms.shared import (
    base_pose_cost,
    base_vel_cost,
    cone_constraint,
    foot_height_bounds,
    fz_constraint,
    no_slip_bounds,
    slack_weights,
    wrench_cost,
)
from cfmpc.robot import SIDES

__all__ = ["WB_COSTS", "WB_CONSTRAINTS"]

_INF = np.inf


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


def _foot_flat_bounds(t, r):
    c = repeat_cols(t.contact[r, :], 2)
    held = t.held_vals[r, [1, 2, 4, 5]]
    return select(c, held, -_INF), select(c, held, _INF)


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
        slack=slack_weights("slack_foot_kinematics"), bounds_writer=no_slip_bounds(6),
    ),
    ConstraintDefinition(
        "foot_height",
        lambda b: _feet(b, "height"),
        lambda b: (0.0, b.constraints.h_max),
        "sole height, eq. (4): the held support height in stance, [0, h_max] in swing (m)",
        slack=slack_weights("slack_foot_kinematics"), bounds_writer=foot_height_bounds,
    ),
    ConstraintDefinition(
        "foot_flat",
        lambda b: _feet(b, "roll_pitch"),
        lambda b: (-_INF, _INF),
        "sole roll and pitch, eq. (5): the held support tilt in stance (rad); inactive in "
        "swing",
        slack=slack_weights("slack_foot_kinematics"), bounds_writer=_foot_flat_bounds,
    ),
    ConstraintDefinition(
        "joint_position",
        lambda b: b["q0"][7:] + b.model.X["dq_joints"],
        lambda b: (b.robot.q_min, b.robot.q_max),
        "joint position limits on q0 + dq (rad), paper II-A.5",
        slack=slack_weights("slack_joint_limits"), enabled=lambda c: c.joint_position_limits,
    ),
    ConstraintDefinition(
        "joint_velocity",
        lambda b: b.model.X["v_joints"],
        lambda b: (-b.robot.v_max, b.robot.v_max),
        "joint velocity limits (rad/s)",
        slack=slack_weights("slack_joint_limits"), enabled=lambda c: c.joint_velocity_limits,
    ),
)
