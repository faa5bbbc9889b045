"""Rotations and the project's local coordinates, numeric (numpy): the one home of this maths.

Quaternions are stored ``[x, y, z, w]`` (Pinocchio's order) unless a function takes
``order="wxyz"`` (MuJoCo's order). Batched functions take leading dimensions (..., 4) or
(..., 3); 1-D inputs take scalar fast paths where a per-tick call needs them. The symbolic
(CasADi SX) twins live in :mod:`cfmpc.kinematics.sx_lie`.

Local coordinates (see :mod:`cfmpc.kinematics`): q = q0 (+) dq with base position
p0 + R0 dp, base rotation R0 Exp(dtheta) and joints qj0 + dqj. Each MPC tick moves q0, so
the previous solution's dq (kept as warm start) is re-expressed around the new q0 with
:func:`rechart`. All angles in rad.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from cfmpc.errors import ProblemError

__all__ = [
    "hat",
    "so3_exp",
    "so3_log",
    "quat_matrix",
    "quat_matrix_entries",
    "quat_mul",
    "quat_exp",
    "quat_log",
    "quat_from_rpy",
    "matrix_quat",
    "yaw",
    "matrix_yaw",
    "heading_xy",
    "integrate",
    "difference",
    "rechart",
    "SMALL_ANGLE",
]

#: Rotation angle (rad) below which exp / log use their series.
SMALL_ANGLE = 1e-8
_XYZW_OF_WXYZ = (1, 2, 3, 0)
_WXYZ_OF_XYZW = (3, 0, 1, 2)


def hat(w: np.ndarray) -> np.ndarray:
    """Skew matrices (..., 3, 3) of vectors w (..., 3): hat(w) @ v = w x v."""
    w = np.asarray(w, dtype=float)
    z = np.zeros(w.shape[:-1])
    return np.stack(
        [
            np.stack([z, -w[..., 2], w[..., 1]], -1),
            np.stack([w[..., 2], z, -w[..., 0]], -1),
            np.stack([-w[..., 1], w[..., 0], z], -1),
        ],
        -2,
    )


def so3_exp(w: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of rotation vectors w (..., 3) (rad)."""
    w = np.asarray(w, dtype=float)
    th = np.linalg.norm(w, axis=-1)[..., None, None]
    K = hat(w)
    small = th < SMALL_ANGLE
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    return np.eye(3) + a * K + b * (K @ K)


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) (rad) of rotation matrices R (..., 3, 3), angle in [0, pi]."""
    R = np.asarray(R, dtype=float)
    cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    th = np.arccos(cos)
    vee = 0.5 * np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]],
        -1,
    )
    small = th < SMALL_ANGLE
    s = np.sin(np.where(small, 1.0, th))
    w = np.where(small[..., None], vee, vee * (th / s)[..., None])
    # near pi, sin(th) -> 0: recover the axis from the symmetric part instead
    near_pi = th > np.pi - 1e-4
    if np.any(near_pi):
        Rp = R[near_pi]
        B = (Rp + np.swapaxes(Rp, -1, -2)) / 2.0 - np.eye(3) * cos[near_pi][:, None, None]
        axis = np.empty((len(Rp), 3))
        for i, Bi in enumerate(B):
            j = int(np.argmax(np.diag(Bi)))
            col = Bi[:, j] / np.sqrt(max(Bi[j, j], SMALL_ANGLE))
            sign = np.sign(col @ vee[near_pi][i]) or 1.0
            axis[i] = sign * col / np.linalg.norm(col)
        w[near_pi] = axis * th[near_pi][:, None]
    return w


def _xyzw(quat: Any, order: str) -> np.ndarray:
    q = np.asarray(quat, dtype=float)
    if order == "xyzw":
        return q
    if order == "wxyz":
        return q[..., _XYZW_OF_WXYZ]
    raise ValueError(f"quaternion order must be 'xyzw' or 'wxyz', got {order!r}")


def _from_xyzw(q: np.ndarray, order: str) -> np.ndarray:
    if order == "xyzw":
        return q
    if order == "wxyz":
        return q[..., _WXYZ_OF_XYZW]
    raise ValueError(f"quaternion order must be 'xyzw' or 'wxyz', got {order!r}")


def quat_matrix_entries(x: float, y: float, z: float, w: float) -> tuple[float, ...]:
    """The 9 entries (row by row) of quat_matrix of one quaternion [x, y, z, w], as floats:
    the same operations in the same order as the batched quat_matrix."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


def quat_matrix(quat: Any, order: str = "xyzw") -> np.ndarray:
    """Rotation matrices (..., 3, 3) of quaternions (..., 4), normalized first (not zero).
    The norm is a sum in a fixed order, so a batch gives exactly the one-by-one results."""
    q = _xyzw(quat, order)
    if q.ndim == 1:
        return np.array(quat_matrix_entries(*(float(a) for a in q))).reshape(3, 3)
    x, y, z, w = np.moveaxis(q, -1, 0)
    n = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def _left(r: np.ndarray) -> np.ndarray:
    """4 x 4 matrix L with r e = L e for quaternions [x, y, z, w]."""
    x, y, z, w = (float(c) for c in r)
    return np.array([[w, -z, y, x], [z, w, -x, y], [-y, x, w, z], [-x, -y, -z, w]])


def _right(r: np.ndarray) -> np.ndarray:
    """4 x 4 matrix R with a r = R a for quaternions [x, y, z, w]."""
    x, y, z, w = (float(c) for c in r)
    return np.array([[w, z, -y, x], [-z, w, x, y], [y, -x, w, z], [-x, -y, -z, w]])


def quat_mul(a: Any, b: Any, order: str = "xyzw") -> np.ndarray:
    """Hamilton products a b (..., 4) of quaternions (broadcast), in and out in ``order``."""
    if order != "xyzw":
        return _from_xyzw(quat_mul(_xyzw(a, order), _xyzw(b, order)), order)
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.ndim == 1 and b.ndim == 1:
        x1, y1, z1, w1 = (float(c) for c in a)
        x2, y2, z2, w2 = (float(c) for c in b)
        # grouped as w1 v2 + w2 v1 + v1 x v2: a conj(a) is exactly the identity
        return np.array([(w1 * x2 + w2 * x1) + (y1 * z2 - z1 * y2),
                         (w1 * y2 + w2 * y1) + (z1 * x2 - x1 * z2),
                         (w1 * z2 + w2 * z1) + (x1 * y2 - y1 * x2),
                         w1 * w2 - (x1 * x2 + y1 * y2 + z1 * z2)])
    if a.ndim == 1:
        return b @ _left(a).T
    if b.ndim == 1:
        return a @ _right(b).T
    x1, y1, z1, w1 = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    x2, y2, z2, w2 = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = (w1 * x2 + w2 * x1) + (y1 * z2 - z1 * y2)
    out[..., 1] = (w1 * y2 + w2 * y1) + (z1 * x2 - x1 * z2)
    out[..., 2] = (w1 * z2 + w2 * z1) + (x1 * y2 - y1 * x2)
    out[..., 3] = w1 * w2 - (x1 * x2 + y1 * y2 + z1 * z2)
    return out


def quat_exp(w: Any, order: str = "xyzw") -> np.ndarray:
    """Unit quaternions (..., 4) in ``order`` of Exp(w) for rotation vectors w (..., 3) (rad)."""
    if order != "xyzw":
        return _from_xyzw(quat_exp(w), order)
    w = np.asarray(w, dtype=float)
    th = np.sqrt(np.einsum("...i,...i->...", w, w))
    small = th < SMALL_ANGLE
    k = np.where(small, 0.5 - th * th / 48.0, np.sin(0.5 * th) / np.where(small, 1.0, th))
    out = np.empty(w.shape[:-1] + (4,))
    out[..., :3] = k[..., None] * w
    out[..., 3] = np.cos(0.5 * th)
    return out


def quat_log(quat: Any) -> np.ndarray:
    """Rotation vectors (..., 3) (rad, angle in [0, pi]) of unit quaternions [x, y, z, w]."""
    q = np.asarray(quat, dtype=float)
    v, w = q[..., :3], q[..., 3]
    n = np.sqrt(np.einsum("...i,...i->...", v, v))
    aw = np.abs(w)
    small = n < SMALL_ANGLE
    # angle / n = 2 atan2(n, |w|) / n; for tiny n its series 2/|w| (1 - n^2/(3 w^2)) is 2/|w|;
    # q and -q are the same rotation: the sign of w picks the angle in [0, pi]
    f = np.where(small, 2.0 / np.where(aw > 0.0, aw, 1.0),
                 2.0 * np.arctan2(n, aw) / np.where(small, 1.0, n))
    return (np.copysign(f, w))[..., None] * v


def quat_from_rpy(roll: Any, pitch: Any, yaw: Any) -> np.ndarray:
    """Unit quaternions [x, y, z, w] (..., 4) of R = Rz(yaw) Ry(pitch) Rx(roll) (ZYX Euler
    angles, rad, broadcast), as ``pinocchio.rpy.rpyToMatrix``."""
    hx, hy, hz = (0.5 * np.asarray(a, dtype=float) for a in (roll, pitch, yaw))
    cx, sx, cy, sy, cz, sz = np.cos(hx), np.sin(hx), np.cos(hy), np.sin(hy), np.cos(hz), \
        np.sin(hz)
    out = np.empty(np.broadcast_shapes(hx.shape, hy.shape, hz.shape) + (4,))
    out[..., 0] = cz * cy * sx - sz * sy * cx
    out[..., 1] = cz * sy * cx + sz * cy * sx
    out[..., 2] = sz * cy * cx - cz * sy * sx
    out[..., 3] = cz * cy * cx + sz * sy * sx
    return out


def matrix_quat(R: Any, order: str = "xyzw") -> np.ndarray:
    """Unit quaternions (..., 4) in ``order`` of rotation matrices R (..., 3, 3).

    The component of largest magnitude is taken from the diagonal (w when the trace is
    positive, else the largest of x, y, z), the others from the off-diagonal sums and
    differences, then the result is normalized: as MuJoCo's ``mju_mat2Quat``, sign included
    (w >= 0 on the trace branch, else the chosen component > 0)."""
    R = np.asarray(R, dtype=float)
    m = R.reshape(R.shape[:-2] + (9,))
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = np.moveaxis(m, -1, 0)
    out = np.zeros(R.shape[:-2] + (4,))  # [w, x, y, z]; each entry set by one branch
    trace = r00 + r11 + r22
    bx = (trace <= 0) & (r00 > r11) & (r00 > r22)
    by = (trace <= 0) & ~bx & (r11 > r22)
    bz = (trace <= 0) & ~bx & ~by
    bw = trace > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        # each branch: the chosen component c = 0.5 sqrt(1 + ...), the others (...) / (4 c)
        branches = (
            (bw, 0.5 * np.sqrt(1 + trace), (0, 1, 2, 3), (r21 - r12, r02 - r20, r10 - r01)),
            (bx, 0.5 * np.sqrt(1 + r00 - r11 - r22), (1, 0, 2, 3),
             (r21 - r12, r01 + r10, r02 + r20)),
            (by, 0.5 * np.sqrt(1 - r00 + r11 - r22), (2, 0, 1, 3),
             (r02 - r20, r01 + r10, r12 + r21)),
            (bz, 0.5 * np.sqrt(1 - r00 - r11 + r22), (3, 0, 1, 2),
             (r10 - r01, r02 + r20, r12 + r21)),
        )
        for mask, c, (i, j, k, ll), (a, b, d) in branches:
            out[..., i] = np.where(mask, c, out[..., i])
            out[..., j] = np.where(mask, 0.25 * a / c, out[..., j])
            out[..., k] = np.where(mask, 0.25 * b / c, out[..., k])
            out[..., ll] = np.where(mask, 0.25 * d / c, out[..., ll])
    out /= np.linalg.norm(out, axis=-1, keepdims=True)
    return _from_xyzw(_xyzw(out, "wxyz"), order)


def yaw(quat: Any, order: str = "xyzw") -> np.ndarray:
    """ZYX yaw (rad) of quaternions (..., 4), any norm: the heading of the rotated x axis."""
    x, y, z, w = np.moveaxis(_xyzw(quat, order), -1, 0)
    return np.arctan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)


def matrix_yaw(R: Any) -> np.ndarray:
    """ZYX yaw (rad) of rotation matrices (..., 3, 3): atan2(R10, R00), the heading of the
    rotated x axis."""
    R = np.asarray(R, dtype=float)
    return np.arctan2(R[..., 1, 0], R[..., 0, 0])


def heading_xy(quat: Any, vec: Any) -> tuple[float, float]:
    """(forward, lateral): the horizontal part of R vec (world) for one quaternion
    [x, y, z, w] of any norm (its rotation R, world from body) and one body-frame 3-vector,
    in the heading frame (world turned by the ZYX yaw of R). Plain floats, for per-tick use."""
    qx, qy, qz, qw = np.asarray(quat, dtype=float).tolist()
    s2 = 2.0 / (qx * qx + qy * qy + qz * qz + qw * qw)
    # the first two rows of R (the quaternion normalized through s2)
    r00 = 1.0 - s2 * (qy * qy + qz * qz)
    r01, r02 = s2 * (qx * qy - qw * qz), s2 * (qx * qz + qw * qy)
    r10, r12 = s2 * (qx * qy + qw * qz), s2 * (qy * qz - qw * qx)
    r11 = 1.0 - s2 * (qx * qx + qz * qz)
    v0, v1, v2 = np.asarray(vec, dtype=float).tolist()
    vw0 = r00 * v0 + r01 * v1 + r02 * v2
    vw1 = r10 * v0 + r11 * v1 + r12 * v2
    psi = math.atan2(r10, r00)
    c, s = math.cos(psi), math.sin(psi)
    return c * vw0 + s * vw1, -s * vw0 + c * vw1


def _check_sizes(q0: Any, dq: Any, dq_name: str, offset: int) -> tuple[np.ndarray, np.ndarray]:
    q0 = np.asarray(q0, dtype=float).reshape(-1)
    dq = np.asarray(dq, dtype=float).reshape(-1)
    if q0.size < 7 or dq.size != q0.size - offset:
        raise ProblemError(
            f"expected q0 of size 7 + nj and {dq_name} of size {'6' if offset else '7'}"
            f" + nj, got sizes {q0.size} and {dq.size}"
        )
    return q0, dq


def integrate(q0: Any, dq: Any, R0: np.ndarray | None = None) -> np.ndarray:
    """q = q0 (+) dq in local coordinates; q0 (nq), dq (nv); R0: q0's rotation if known."""
    q0, dq = _check_sizes(q0, dq, "dq", 1)
    if R0 is None:
        R0 = quat_matrix(q0[3:7])
    wx, wy, wz = float(dq[3]), float(dq[4]), float(dq[5])
    th = math.sqrt(wx * wx + wy * wy + wz * wz)
    k = 0.5 - th * th / 48.0 if th < SMALL_ANGLE else math.sin(0.5 * th) / th
    ex, ey, ez, ew = k * wx, k * wy, k * wz, math.cos(0.5 * th)
    x, y, z, w = (float(a) for a in q0[3:7])
    q = np.empty_like(q0)
    q[:3] = q0[:3] + R0 @ dq[:3]
    q[3] = w * ex + x * ew + y * ez - z * ey
    q[4] = w * ey - x * ez + y * ew + z * ex
    q[5] = w * ez + x * ey - y * ex + z * ew
    q[6] = w * ew - x * ex - y * ey - z * ez
    q[7:] = q0[7:] + dq[6:]
    return q


def difference(q0: Any, q: Any) -> np.ndarray:
    """dq with q = q0 (+) dq (inverse of :func:`integrate`), angle in [0, pi]; nq, nq -> nv."""
    q0, q = _check_sizes(q0, q, "q", 0)
    rel = quat_mul(q0[3:7] * np.array([-1.0, -1.0, -1.0, 1.0]), q[3:7])
    return np.concatenate([quat_matrix(q0[3:7]).T @ (q[:3] - q0[:3]), quat_log(rel),
                           q[7:] - q0[7:]])


def rechart(q0_old: np.ndarray, q0_new: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """Re-express local coordinates dq (K, 6 + nj) or base-only (K, 6) around q0_new.

    Each row describes the configuration q0_old (+) dq[k]; the result describes the same
    configuration as q0_new (+) result[k]. The matrix-based reference of the controller's
    compiled warm start (cfmpc.controller.guess).
    """
    dq = np.atleast_2d(np.asarray(dq, dtype=float))
    R_old = quat_matrix(q0_old[3:7])
    R_new = quat_matrix(q0_new[3:7])
    out = np.empty_like(dq)
    p_world = q0_old[:3] + dq[:, :3] @ R_old.T
    out[:, :3] = (p_world - q0_new[:3]) @ R_new
    R_k = R_old @ so3_exp(dq[:, 3:6])
    out[:, 3:6] = so3_log(R_new.T @ R_k)
    if dq.shape[1] > 6:
        out[:, 6:] = dq[:, 6:] + (q0_old[7:] - q0_new[7:])
    return out
