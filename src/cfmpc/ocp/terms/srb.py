"""Single-rigid-body phase terms: the cost of eq. (13) (Table I, SRB) and eqs. (9)-(12).

Symbols (Build.extra): q0 = P["q0"], R0 = R(q0). The state is [dq_base, v_base, p_left,
p_right] with the feet in the base frame at q0; inputs [w_left, w_right, pd_left, pd_right].
Writers read the controller's tick on the SRB gait rows.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from cfmpc.ocp.terms.base import (
    Build,
    ConstraintDefinition,
    CostDefinition,
    WeightSpec,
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

__all__ = ["SRB_COSTS", "SRB_CONSTRAINTS", "foot_world_height"]

_INF = np.inf


def foot_world_height(b: Build) -> ca.SX:
    """World sole heights, eq. (11): z of p_base + R0 (dp + p_side) (m)."""
    X, q0, R0 = b.model.X, b["q0"], b["R0"]
    base = q0[0:3] + R0 @ X["dq_base"][0:3]
    return ca.vertcat(*[(base + R0 @ X[f"p_{s}"])[2] for s in SIDES])


SRB_COSTS: tuple[CostDefinition, ...] = (
    base_pose_cost("W_qb"),
    base_vel_cost("W_vb"),
    CostDefinition(
        "foot_pos_xy",
        (WeightSpec("foot_pos_xy", (100, 100), (2,), "W_p foot position in the base frame, x "
                    "and y, to the below-hip reference (1/m^2)"),),
        lambda b: ca.vertcat(*[b.model.X[f"p_{s}"][0:2] for s in SIDES]), per_foot=True,
        reference=lambda t, r: t.foot_pos_ref[r, :],
    ),
    CostDefinition(
        "foot_height",
        (WeightSpec("foot_height", (10,), (1,), "W_h world foot height to the swing "
                    "reference (1/m^2)"),),
        foot_world_height, per_foot=True,
        reference=lambda t, r: t.foot_height_ref[r, :],
    ),
    CostDefinition(
        "foot_vel",
        (WeightSpec("foot_vel", (2,), (1, 3), "W_usrb foot velocity inputs p-dot, 1 or 3 "
                    "entries (s^2/m^2)"),),
        lambda b: ca.vertcat(b.model.U["pd_left"], b.model.U["pd_right"]), inputs=True,
        per_foot=True,
    ),
    wrench_cost("W_usrb"),
)


def _reach(b: Build):
    c = b.constraints
    return (np.concatenate([c.reach_left.lower, c.reach_right.lower]),
            np.concatenate([c.reach_left.upper, c.reach_right.upper]))


SRB_CONSTRAINTS: tuple[ConstraintDefinition, ...] = (
    cone_constraint(),
    fz_constraint(),
    ConstraintDefinition(
        "no_slip",
        lambda b: ca.vertcat(*[b.model.X["v_base"][0:3] + b.model.U[f"pd_{s}"] for s in SIDES]),
        lambda b: (-_INF, _INF),
        "stance foot velocity v_base + p-dot = 0, eq. (12) (m/s); inactive in swing",
        inputs=True, slack=slack_weights("slack_foot_kinematics"), bounds_writer=no_slip_bounds(3),
    ),
    ConstraintDefinition(
        "foot_height",
        foot_world_height,
        lambda b: (0.0, b.constraints.h_max),
        "world foot height, eq. (10): the held support height in stance, [0, h_max] in swing "
        "(m)",
        slack=slack_weights("slack_foot_kinematics"), bounds_writer=foot_height_bounds,
    ),
    ConstraintDefinition(
        "reach",
        lambda b: ca.vertcat(b.model.X["p_left"], b.model.X["p_right"]),
        _reach,
        "kinematic reachability, eq. (9): foot positions in a box in the base frame (m)",
        slack=slack_weights("slack_reachability"),
    ),
)
