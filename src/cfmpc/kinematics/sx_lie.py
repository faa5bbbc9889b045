"""The symbolic (CasADi SX) twins of :mod:`cfmpc.lie`, and the rotations the kinematics needs.

Quaternions are ``[x, y, z, w]`` (Pinocchio's order), angles in rad. Each ``*_sx`` function
is the same formula as its numeric twin in :mod:`cfmpc.lie` (named in its docstring);
:func:`half_angle_sx` keeps Exp smooth and NaN-free at the identity, also in derivatives.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from cfmpc.lie import SMALL_ANGLE

__all__ = [
    "clean",
    "const",
    "quat_matrix_sx",
    "quat_matrix_of",
    "quat_mul_sx",
    "quat_exp_sx",
    "quat_log_sx",
    "quat_from_rpy_sx",
    "half_angle_sx",
    "axis_rotation_sx",
    "unaligned_rotation_sx",
    "roll_pitch_sx",
    "matrix_yaw_sx",
]

SX = ca.SX
# Below |theta/2|^2 = 1e-4 the sinc/cos of the half angle use their Taylor series (error
# < h^8/8! ~ 1e-21); above it the closed forms have no cancellation.
_TAYLOR_H2 = 1e-4


def clean(a: np.ndarray) -> np.ndarray:
    """Snap constants within 1e-14 of 0 or +-1 so that SX simplifies products with them."""
    a = np.array(a, dtype=float)
    for target in (0.0, 1.0, -1.0):
        a[np.abs(a - target) < 1e-14] = target
    return a


def const(a: np.ndarray) -> SX:
    """A constant SX matrix of ``a`` (cleaned, structural zeros dropped)."""
    return SX(ca.sparsify(ca.DM(clean(a))))


def quat_matrix_sx(quat: SX) -> SX:
    """Rotation matrix (3x3 SX) of a unit quaternion [x, y, z, w] (Pinocchio's order)."""
    return quat_matrix_of(*ca.vertsplit(quat))


def quat_matrix_of(x: SX, y: SX, z: SX, w: SX) -> SX:
    """Rotation matrix (3x3 SX) of the unit quaternion with components x, y, z, w."""
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return ca.vertcat(
        ca.horzcat(1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)),
        ca.horzcat(2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)),
        ca.horzcat(2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)),
    )


def quat_mul_sx(a: SX, b: SX) -> SX:
    """Hamilton product a b (4x1 SX) of quaternions [x, y, z, w] (cfmpc.lie.quat_mul)."""
    x1, y1, z1, w1 = ca.vertsplit(a)
    x2, y2, z2, w2 = ca.vertsplit(b)
    return ca.vertcat((w1 * x2 + w2 * x1) + (y1 * z2 - z1 * y2),
                      (w1 * y2 + w2 * y1) + (z1 * x2 - x1 * z2),
                      (w1 * z2 + w2 * z1) + (x1 * y2 - y1 * x2),
                      w1 * w2 - (x1 * x2 + y1 * y2 + z1 * z2))


def quat_exp_sx(w: SX) -> SX:
    """Unit quaternion [x, y, z, w] (4x1 SX) of Exp(w), w a rotation vector (rad)
    (cfmpc.lie.quat_exp)."""
    sinc, cos = half_angle_sx(w)
    return ca.vertcat(0.5 * sinc * w, cos)


def quat_log_sx(q: SX) -> SX:
    """Rotation vector (3x1 SX, rad, angle in [0, pi]) of a unit quaternion [x, y, z, w]
    (cfmpc.lie.quat_log; not for derivatives at the identity)."""
    v, w = q[0:3], q[3]
    n = ca.norm_2(v)
    aw = ca.fabs(w)
    small = n < SMALL_ANGLE
    f = ca.if_else(small, 2.0 / ca.if_else(aw > 0.0, aw, 1.0),
                   2.0 * ca.atan2(n, aw) / ca.if_else(small, 1.0, n))
    return ca.copysign(f, w) * v


def quat_from_rpy_sx(roll: SX, pitch: SX, yaw: SX) -> SX:
    """Unit quaternion [x, y, z, w] (4x1 SX) of Rz(yaw) Ry(pitch) Rx(roll) (rad)
    (cfmpc.lie.quat_from_rpy)."""
    cx, sx = ca.cos(0.5 * roll), ca.sin(0.5 * roll)
    cy, sy = ca.cos(0.5 * pitch), ca.sin(0.5 * pitch)
    cz, sz = ca.cos(0.5 * yaw), ca.sin(0.5 * yaw)
    return ca.vertcat(cz * cy * sx - sz * sy * cx, cz * sy * cx + sz * cy * sx,
                      sz * cy * cx - cz * sy * sx, cz * cy * cx + sz * sy * sx)


def half_angle_sx(w: SX) -> tuple[SX, SX]:
    """(sin(h)/h, cos(h)) with h = |w|/2, smooth and NaN-free at w = 0 (also in derivatives)."""
    t2 = ca.dot(w, w)
    h2 = t2 / 4
    small = h2 < _TAYLOR_H2
    # The closed forms see a safe argument where the series is used: otherwise reverse-mode AD
    # multiplies the masked adjoint 0 by d sqrt(t2)/d t2 = inf at w = 0 and returns NaN.
    h = ca.sqrt(ca.if_else(small, 1.0, t2)) / 2
    sinc_series = 1 - h2 / 6 * (1 - h2 / 20 * (1 - h2 / 42))
    cos_series = 1 - h2 / 2 * (1 - h2 / 12 * (1 - h2 / 30))
    return ca.if_else(small, sinc_series, ca.sin(h) / h), ca.if_else(small, cos_series, ca.cos(h))


def axis_rotation_sx(axis: int, sign: float, angle: SX) -> SX:
    """Structurally sparse rotation about a coordinate axis (sign = +-1)."""
    c, s = ca.cos(angle), sign * ca.sin(angle)
    R = SX(3, 3)
    i, j = (axis + 1) % 3, (axis + 2) % 3
    R[axis, axis] = 1
    R[i, i], R[j, j], R[i, j], R[j, i] = c, c, -s, s
    return R


def unaligned_rotation_sx(a: np.ndarray, angle: SX) -> SX:
    """Rodrigues rotation about a constant unit axis a."""
    c, s = ca.cos(angle), ca.sin(angle)
    omc = 1 - c
    hat = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return c * SX.eye(3) + s * const(hat) + omc * const(np.outer(a, a))


def roll_pitch_sx(r20: SX, r21: SX, r22: SX) -> tuple[SX, SX]:
    """ZYX roll and pitch (rad) of a rotation matrix from its last row [R20, R21, R22], as
    ``pinocchio.rpy.matrixToRpy``: roll = atan2(R21, R22), pitch = atan2(-R20,
    sqrt(R21^2 + R22^2))."""
    return ca.atan2(r21, r22), ca.atan2(-r20, ca.sqrt(r21 * r21 + r22 * r22))


def matrix_yaw_sx(R: SX) -> SX:
    """ZYX yaw (rad) of a rotation matrix, atan2(R10, R00) (cfmpc.lie.matrix_yaw)."""
    return ca.atan2(R[1, 0], R[0, 0])
