"""The maths of the per-tick references as one CasADi function, compiled once (ours; the
choices are documented in :mod:`cfmpc.controller.references` and ``configs/paper.toml``).

Inputs: the measured state (q0, v0), the sole Jacobians and rotations at q0, the node times
``t`` (the base references' time) and the gait clock's node times ``tau`` (the schedule's:
:mod:`cfmpc.gait.clock`; ``tau = t`` on the periodic clock), the commanded base motion, the
velocity offset of the integral action and the ground estimate (:mod:`cfmpc.controller.terrain`:
``support_z`` under each standing sole, ``liftoff_z`` / ``landing`` (height, roll, pitch) of
each foot's swing, ``ground_z`` under the base; all 0 on the flat floor); outputs: every array of
a :class:`~cfmpc.controller.references.Tick`. Array shapes are numpy's (C order, see
:mod:`cfmpc.solver.compiled`); ``n1`` = horizon rows, ``rows`` = WB rows (n_wb + 1).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from cfmpc.gait.swing import swing_arc_between_sx
from cfmpc.kinematics import SymbolicKinematics
from cfmpc.kinematics.sx_lie import (
    matrix_yaw_sx,
    quat_from_rpy_sx,
    quat_log_sx,
    quat_matrix_sx,
    quat_mul_sx,
    roll_pitch_sx,
)
from cfmpc.ocp.terms.base import tick_field_shape
from cfmpc.robot import SIDES
from cfmpc.solver.compiled import sx_array, sx_flat

__all__ = ["ReferenceConstants", "TICK_INPUTS", "TICK_OUTPUTS", "GAIT_FIELDS", "tick_function",
           "swing_xy_shape"]


#: Inputs of the tick function, in order: name -> shape key (see _shapes).
TICK_INPUTS = ("q0", "v0", "jc_left", "jc_right", "sole_rot_left", "sole_rot_right", "t",
               "base_vel", "base_height", "base_xy", "base_yaw", "velocity_offset", "tau",
               "support_z", "liftoff_z", "landing", "ground_z")
#: The gait schedule's quantities at the gait node times tau, computed inside the function
#: (HorizonSampler.sample_sx): name -> the (n1, 2) entries it provides.
GAIT_FIELDS = ("contact", "approach", "swing_phase", "foot_height", "foot_vz",
               "time_to_touchdown")
#: Outputs, in order (the Tick fields of the same names).
TICK_OUTPUTS = ("contact", "approach", "pose", "vel_ref", "held_vals", "foot_height_ref",
                "joint_pos_ref", "joint_vel_ref", "foot_vel_ref", "foot_pos_ref", "foot_yaw_ref")


def swing_xy_shape(s):
    """Profile of the swing foot's horizontal velocity reference over the swing phase s in
    [0, 1] (numpy or CasADi): 1.25 (1 - (2 s - 1)^4), mean 1 (the foot covers the full step),
    0 at lift-off and touchdown (like the vertical arc's velocity: a controlled touchdown),
    flat in between (peak 1.25 x the mean speed)."""
    return 1.25 * (1.0 - (2.0 * s - 1.0) ** 4)


@dataclass(frozen=True)
class ReferenceConstants:
    """What the robot, the gait and the horizon fix for the references.

    n1, n_wb: horizon rows and WB stages; nq, nv; dt_wb (s); walking: the gait walks;
    swing_speed: cycle / swing time; stance_time, swing_time (s); approach_time: time constant
    of the height / tilt approach (s; None = step references); q_stand_joints (nj,);
    foot_nominal_xy (4,): SRB foot references of a standing robot (base frame, m);
    leg_cols: the 6 columns of v each sole depends on; ground_height (m), ground_angle (rad):
    largest support surface depth / tilt read from a standing foot; touch_height (m): sole
    height below which a foot rests on the floor; swing_height: the arc's clearance (m).
    """

    n1: int
    n_wb: int
    nq: int
    nv: int
    dt_wb: float
    walking: bool
    swing_speed: float
    stance_time: float
    swing_time: float
    approach_time: float | None
    q_stand_joints: np.ndarray
    foot_nominal_xy: np.ndarray
    leg_cols: tuple[np.ndarray, np.ndarray]
    ground_height: float
    ground_angle: float
    touch_height: float
    swing_height: float


def _shapes(c: ReferenceConstants) -> dict[str, tuple[int, ...]]:
    """Input shapes, and the outputs' from the tick fields the term writers read."""
    n1 = c.n1
    out = {"q0": (c.nq,), "v0": (c.nv,), "jc_left": (6, c.nv), "jc_right": (6, c.nv),
           "sole_rot_left": (3, 3), "sole_rot_right": (3, 3), "t": (n1,),
           "base_vel": (n1, 6), "base_height": (n1,),
           "base_xy": (n1, 2), "base_yaw": (n1,), "velocity_offset": (2,), "tau": (n1,),
           "support_z": (2,), "liftoff_z": (2,), "landing": (2, 3), "ground_z": (1,)}
    for name in TICK_OUTPUTS:
        out[name] = tick_field_shape(name, n1, c.n_wb + 1, c.nv - 6)
    return out


def _clip(x, lo, hi):
    return ca.fmin(ca.fmax(x, lo), hi)


def _tilt(R) -> tuple[ca.SX, ca.SX]:
    """ZYX (roll, pitch) of a rotation matrix (rad)."""
    return roll_pitch_sx(R[2, 0], R[2, 1], R[2, 2])


def tick_function(kin: SymbolicKinematics, c: ReferenceConstants,
                  gait: Callable[[ca.SX], dict[str, ca.SX]]
                  ) -> tuple[ca.Function, list[tuple[int, ...]], list[tuple[int, ...]]]:
    """(the function, its input shapes, its output shapes) of the tick references; gait: the
    schedule's quantities (:data:`GAIT_FIELDS`) at symbolic node times (n1 x 1)."""
    shapes = _shapes(c)
    syms, m = [], {}
    for name in TICK_INPUTS:
        s, mat = sx_array(name, shapes[name])
        syms.append(s)
        m[name] = mat
    sampled = gait(m["tau"])
    for name in GAIT_FIELDS:
        m[name] = sampled[name]
    n1, rows, n_wb = c.n1, c.n_wb + 1, c.n_wb
    q0, v0 = m["q0"], m["v0"]
    contact = m["contact"]

    # support surface under each sole at node 1 (q1 = q0 (+) dt_wb v0): height, roll, pitch,
    # the height within the soft-contact band below the estimated ground
    ground = []
    for i, side in enumerate(SIDES):
        z = kin.sole_position(c.dt_wb * v0, q0, side)[2]
        roll, pitch = _tilt(kin.sole_rotation(c.dt_wb * v0, q0, side))
        zg = m["support_z"][i]
        touching = z <= zg + c.touch_height
        ground.append([_clip(z, zg - c.ground_height, zg),
                       ca.if_else(touching, _clip(roll, -c.ground_angle, c.ground_angle), 0.0),
                       ca.if_else(touching, _clip(pitch, -c.ground_angle, c.ground_angle), 0.0)])
    # a foot standing at t0 holds that surface until it first lifts off; after that, its
    # contact rows hold the landing surface and its swing rows the lower of the lift-off and
    # landing heights (the floor of its height bound)
    landing, lift = m["landing"], m["liftoff_z"]
    held_vals = ca.SX.zeros(n1, 6)
    for i in range(2):
        held = contact[0, i]
        floor = ca.fmin(lift[i], landing[i, 0])
        for k in range(n1):
            if k > 0:
                held = held * contact[k, i]
            c_k = contact[k, i]
            for j in range(3):
                other = landing[i, j] if j else c_k * landing[i, 0] + (1.0 - c_k) * floor
                held_vals[k, 3 * i + j] = held * ground[i][j] + (1.0 - held) * other
    # swing arcs from the lift-off height to the landing height
    arc_h, arc_vz = [], []
    for i in range(2):
        h, vz = swing_arc_between_sx(m["swing_phase"][:, i], lift[i], landing[i, 0],
                                     c.swing_height, c.swing_time)
        arc_h.append(h)
        arc_vz.append(vz)
    arc_h, arc_vz = ca.horzcat(*arc_h), ca.horzcat(*arc_vz)

    # base pose and velocity references (References.base_refs)
    R0 = quat_matrix_sx(q0[3:7] / ca.norm_2(q0[3:7]))
    yaw0 = matrix_yaw_sx(R0)
    roll0, pitch0 = _tilt(R0)
    t = m["t"]
    if c.approach_time is None:
        decay, rate = ca.SX.zeros(n1), ca.SX.zeros(n1)
    else:
        decay = ca.exp(-(t - t[0]) / c.approach_time)
        rate = decay / -c.approach_time
    cy, sy = ca.cos(yaw0), ca.sin(yaw0)
    bxy, bv = m["base_xy"], m["base_vel"]
    z_err = q0[2] - (m["base_height"] + m["ground_z"][0])
    conj0 = ca.vertcat(-q0[3:6], q0[6]) / ca.norm_2(q0[3:7])
    pose = ca.SX.zeros(n1, 6)
    pose[:, 0] = bxy[:, 0] * cy - bxy[:, 1] * sy
    pose[:, 1] = bxy[:, 0] * sy + bxy[:, 1] * cy
    pose[:, 2] = z_err * (decay - 1.0)
    for k in range(n1):
        q_ref = quat_from_rpy_sx(roll0 * decay[k], pitch0 * decay[k], yaw0 + m["base_yaw"][k])
        pose[k, 3:6] = quat_log_sx(quat_mul_sx(conj0, q_ref)).T
    ox, oy = m["velocity_offset"][0], m["velocity_offset"][1]
    lin_w = ca.horzcat((bv[:, 0] + ox) * cy - (bv[:, 1] + oy) * sy,
                       (bv[:, 0] + ox) * sy + (bv[:, 1] + oy) * cy,
                       bv[:, 2] + z_err * rate)
    ang = ca.mtimes(bv[:, 3:6], R0)
    vel_ref = ca.horzcat(ca.mtimes(lin_w, R0), ang[:, 0] + roll0 * rate,
                         ang[:, 1] + pitch0 * rate, ang[:, 2])

    # swing sole velocity references (world): shaped horizontal, the arc's vertical
    v_world_xy = ca.vertcat(cy * bv[0, 0] - sy * bv[0, 1], sy * bv[0, 0] + cy * bv[0, 1])
    foot_vel = ca.SX.zeros(rows, 6)
    for i in range(2):
        speed = c.swing_speed * (1.0 - contact[:rows, i]) * swing_xy_shape(
            m["swing_phase"][:rows, i])
        foot_vel[:, 3 * i] = speed * v_world_xy[0]
        foot_vel[:, 3 * i + 1] = speed * v_world_xy[1]
        foot_vel[:, 3 * i + 2] = (1.0 - contact[:rows, i]) * arc_vz[:rows, i]

    # SRB foot references (References.foot_pos_ref) on the SRB rows
    foot_pos = ca.SX.zeros(n1, 4)
    for k in range(n_wb, n1):
        for i in range(2):
            for j in range(2):
                foot_pos[k, 2 * i + j] = float(c.foot_nominal_xy[2 * i + j])
            if not c.walking:
                continue
            half = 0.5 * c.stance_time
            to_liftoff = m["time_to_touchdown"][k, i] - c.swing_time
            d = ca.if_else(contact[k, i] > 0.5, to_liftoff - half,
                           (2.0 * m["swing_phase"][k, i] - 1.0) * half)
            d = _clip(d, -half, half)
            for j in range(2):
                foot_pos[k, 2 * i + j] += d * bv[k, j]

    # sole yaw in the base frame (the WB foot_yaw cost): with a commanded yaw rate wz the base
    # turns over a standing foot, from +wz T_st/2 relative to it at touchdown to -wz T_st/2 at
    # lift-off, and a swing foot turns forward again linearly in its phase (0 at wz = 0)
    foot_yaw = ca.SX.zeros(n1, 2)
    if c.walking:
        half = 0.5 * c.stance_time
        for k in range(n1):
            for i in range(2):
                d = ca.if_else(contact[k, i] > 0.5,
                               m["time_to_touchdown"][k, i] - c.swing_time - half,
                               (2.0 * m["swing_phase"][k, i] - 1.0) * half)
                foot_yaw[k, i] = _clip(d, -half, half) * bv[k, 5]

    # joint velocity references: each leg's differential IK of the base and sole references
    joint_vel = ca.SX.zeros(rows, c.nv)
    for i, side in enumerate(SIDES):
        J, R = m[f"jc_{side}"], m[f"sole_rot_{side}"]
        cols = [int(j) for j in c.leg_cols[i]]
        rhs = -ca.mtimes(vel_ref[:rows, :], J[:, :6].T)
        rhs[:, :3] += ca.mtimes(foot_vel[:, 3 * i:3 * i + 3], R)
        sol = ca.solve(J[:, cols], rhs.T).T
        for a, col in enumerate(cols):
            joint_vel[:, col] = sol[:, a]

    outs = {"contact": m["contact"], "approach": m["approach"],
            "pose": pose, "vel_ref": vel_ref, "held_vals": held_vals,
            "foot_height_ref": contact * ca.horzcat(held_vals[:, 0], held_vals[:, 3])
            + (1.0 - contact) * arc_h,
            "joint_pos_ref": ca.DM(c.q_stand_joints) - q0[7:],
            "joint_vel_ref": joint_vel[:, 6:], "foot_vel_ref": foot_vel, "foot_pos_ref": foot_pos,
            "foot_yaw_ref": foot_yaw}
    f = ca.Function("cfmpc_tick_refs", syms, [sx_flat(outs[k]) for k in TICK_OUTPUTS],
                    list(TICK_INPUTS), list(TICK_OUTPUTS), {"cse": True})
    return f, [shapes[k] for k in TICK_INPUTS], [shapes[k] for k in TICK_OUTPUTS]
