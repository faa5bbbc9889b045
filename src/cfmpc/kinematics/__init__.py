"""Symbolic forward kinematics of a floating-base biped in CasADi SX, from a Pinocchio model.

Pinocchio's PyPI wheel has no CasADi scalar type, so this module walks Pinocchio's model tree
itself (``model.joints``, ``parents``, ``jointPlacements``, ``frames``) and builds CasADi SX
expressions. Supported: a free-flyer root (joint 1, child of the universe) and 1-DoF revolute
joints (``JointModelRX/RY/RZ``, ``JointModelRevoluteUnaligned``); any other joint type raises
:class:`cfmpc.errors.RobotError`.

Modules: :mod:`~cfmpc.kinematics.symbolic` (:class:`SymbolicKinematics`, the quantities by
name), :mod:`~cfmpc.kinematics.graphs` (the per-symbol pose and velocity graphs),
:mod:`~cfmpc.kinematics.joints` (one joint's constant data), :mod:`~cfmpc.kinematics.sx_lie`
(the SX twins of :mod:`cfmpc.lie`), :mod:`~cfmpc.kinematics.check` (against Pinocchio).

Local coordinates (fixed project convention)
--------------------------------------------
``q0`` (nq = 7 + nj) is a Pinocchio configuration ``[p0 (m), qx, qy, qz, qw, qj0 (rad)]``,
passed as a *parameter* (its quaternion must be unit). ``dq`` (nv = 6 + nj) =
``[dp (m), dtheta (rad), dqj (rad)]`` defines ``q = q0 (+) dq`` by

* base position   ``p  = p0 + R0 dp``      (dp expressed in the q0 base frame),
* base rotation   ``R  = R0 Exp(dtheta)``  (dtheta in the body-side tangent space of SO(3)),
* joints          ``qj = qj0 + dqj``.

This is the SO(3) x R^3 map, not ``pinocchio.integrate`` (SE(3) exponential); the two agree to
first order at dq = 0. ``v`` (nv) is Pinocchio's generalized velocity: base linear (m/s) and
angular (rad/s) velocity in the base frame, then joint rates (rad/s). So d/dt of
``q0 (+) (t v)`` at t = 0 is v in Pinocchio's sense (p' = R0 v_lin, R' = R0 [omega]x). Away from
dq = 0 the exact rate of dq is not v for the base (d(dp)/dt = Exp(dtheta) v_lin,
d(dtheta)/dt = Jr(dtheta)^-1 omega); the MPC's Euler step dq+ = dq + dt v (paper eq. 2)
accepts that.

"Base" is the root-joint frame (Pinocchio's ``data.oMi[1]``, the frame of the base part of v).
It equals (p, R) of q when ``model.jointPlacements[1]`` is the identity, as for an MJCF body
that holds a ``<freejoint>`` and has no rotation.

World: z up, flat ground at z = 0, so the foot height is the sole z (m). Sole roll phi and
pitch theta are ZYX Euler angles of the sole rotation in world, R = Rz(psi) Ry(theta) Rx(phi)
(as ``pinocchio.rpy.matrixToRpy``): phi = atan2(R21, R22), theta = atan2(-R20,
sqrt(R21^2 + R22^2)). The foot yaw psi is the ZYX yaw of R_base^T R_sole (body coordinates):
atan2(Rrel10, Rrel00). All angles in rad.

Usage::

    kin = SymbolicKinematics.from_robot(robot)          # or SymbolicKinematics(pin_model, ...)
    x, q0 = ca.SX.sym("x", 2 * kin.nv), ca.SX.sym("q0", kin.nq)
    dq, v = x[: kin.nv], x[kin.nv :]
    h = kin.foot_height(dq, q0, "left")                 # SX, shares one FK graph per (dq, q0)
    f = kin.function()                                  # casadi.Function (dq, v, q0) -> all
    kin.evaluate(q0_num, dq_num, v_num)["foot_velocity_left"]
"""

from cfmpc.kinematics.check import errors_vs_pinocchio, max_error_vs_pinocchio, random_state
from cfmpc.kinematics.graphs import PoseGraph, VelocityGraph
from cfmpc.kinematics.joints import Joint
from cfmpc.kinematics.sx_lie import (
    quat_exp_sx,
    quat_from_rpy_sx,
    quat_log_sx,
    quat_matrix_sx,
    quat_mul_sx,
)
from cfmpc.kinematics.symbolic import BASE_QUANTITIES, SIDE_QUANTITIES, SymbolicKinematics

__all__ = [
    "BASE_QUANTITIES",
    "SIDE_QUANTITIES",
    "SymbolicKinematics",
    "PoseGraph",
    "VelocityGraph",
    "Joint",
    "errors_vs_pinocchio",
    "max_error_vs_pinocchio",
    "random_state",
    "quat_matrix_sx",
    "quat_mul_sx",
    "quat_exp_sx",
    "quat_log_sx",
    "quat_from_rpy_sx",
]
