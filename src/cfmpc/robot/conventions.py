"""State conventions between MuJoCo and Pinocchio for a floating-base robot.

MuJoCo:    qpos = [p, qw, qx, qy, qz, joints], qvel = [v_lin (world), omega (body), joint rates].
Pinocchio: q    = [p, qx, qy, qz, qw, joints], v    = [v_lin (body),  omega (body), joint rates].

With R the base rotation (world from base) and T = blkdiag(R, I3, I_nj): qvel = T v.
Positions in m, quaternions unitless, velocities in m/s and rad/s, accelerations in m/s^2 and
rad/s^2. Every function accepts one state (shape (n,)) or a batch (shape (..., n)); quaternions
are reordered, not normalised, while rotation matrices use the normalised quaternion (as MuJoCo
does). Wrong sizes, NaN/inf and zero quaternions raise `StateError`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cfmpc.errors import RobotError
from cfmpc.lie import quat_matrix, quat_matrix_entries

__all__ = [
    "StateError",
    "mj_to_pin_q",
    "pin_to_mj_qpos",
    "mj_to_pin_v",
    "pin_to_mj_qvel",
    "mj_to_pin_a",
    "pin_to_mj_qacc",
    "velocity_transform",
    "quat_wxyz_to_rotation",
]

_NQ_BASE = 7
_NV_BASE = 6


class StateError(RobotError, ValueError):
    """A state array has the wrong size or holds NaN/inf (also a ValueError)."""


def _state(x: ArrayLike, func: str, name: str) -> NDArray[np.float64]:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0:
        raise StateError(f"{func}: {name}: expected an array, got a scalar")
    if not np.isfinite(a).all():
        raise StateError(f"{func}: {name}: contains NaN or inf")
    return a


def _q(x: ArrayLike, func: str, name: str) -> NDArray[np.float64]:
    a = _state(x, func, name)
    if a.shape[-1] < _NQ_BASE:
        raise StateError(
            f"{func}: {name}: expected last dimension >= {_NQ_BASE} (base position and "
            f"quaternion), got shape {a.shape}"
        )
    return a


def _qv(q: ArrayLike, v: ArrayLike, func: str, qname: str, vname: str):
    qa = _q(q, func, qname)
    va = _state(v, func, vname)
    if va.shape[:-1] != qa.shape[:-1] or va.shape[-1] != qa.shape[-1] - 1:
        raise StateError(
            f"{func}: {vname}: expected shape {qa.shape[:-1] + (qa.shape[-1] - 1,)} to match "
            f"{qname} of shape {qa.shape}, got {va.shape}"
        )
    return qa, va


def quat_wxyz_to_rotation(quat: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices (..., 3, 3) from quaternions (..., 4) in [w, x, y, z] order."""
    qa = _state(quat, "quat_wxyz_to_rotation", "quat")
    if qa.shape[-1] != 4:
        raise StateError(f"quat_wxyz_to_rotation: quat: expected last dimension 4, got {qa.shape}")
    return _rot(qa, "quat_wxyz_to_rotation", "quat")


def _rot(wxyz: NDArray[np.float64], func: str, name: str) -> NDArray[np.float64]:
    norm = np.linalg.norm(wxyz, axis=-1, keepdims=True)
    if np.any(norm < 1e-12):
        raise StateError(f"{func}: {name}: zero quaternion")
    return quat_matrix(wxyz, "wxyz")


def _rot_mj(qpos: NDArray[np.float64], func: str, name: str) -> NDArray[np.float64]:
    return _rot(qpos[..., 3:7], func, name)


def _rot_pin(q: NDArray[np.float64], func: str, name: str) -> NDArray[np.float64]:
    return _rot(q[..., [6, 3, 4, 5]], func, name)


# r x and r^T x as elementwise products and sums in a fixed order: a batch gives exactly the
# one-by-one results (einsum's kernels differ between batched and single calls on some CPUs)
def _apply(r: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    return (r[..., :, 0] * x[..., None, 0] + r[..., :, 1] * x[..., None, 1]
            + r[..., :, 2] * x[..., None, 2])


def _apply_t(r: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    return (r[..., 0, :] * x[..., 0, None] + r[..., 1, :] * x[..., 1, None]
            + r[..., 2, :] * x[..., 2, None])


def mj_to_pin_q(qpos: ArrayLike) -> NDArray[np.float64]:
    """Pinocchio q from MuJoCo qpos: quaternion [w, x, y, z] -> [x, y, z, w]."""
    a = _q(qpos, "mj_to_pin_q", "qpos")
    out = a.copy()
    out[..., 3:7] = a[..., [4, 5, 6, 3]]
    return out


def pin_to_mj_qpos(q: ArrayLike) -> NDArray[np.float64]:
    """MuJoCo qpos from Pinocchio q: quaternion [x, y, z, w] -> [w, x, y, z]."""
    a = _q(q, "pin_to_mj_qpos", "q")
    out = a.copy()
    out[..., 3:7] = a[..., [6, 3, 4, 5]]
    return out


def mj_to_pin_v(qpos: ArrayLike, qvel: ArrayLike) -> NDArray[np.float64]:
    """Pinocchio v from MuJoCo (qpos, qvel): v = [R^T qvel[0:3], qvel[3:6], qvel[6:]]."""
    qa, va = _qv(qpos, qvel, "mj_to_pin_v", "qpos", "qvel")
    out = va.copy()
    if qa.ndim == 1:  # one state: the batch's operations in the same order, on floats
        w, x, y, z = qa[3:7].tolist()
        if math.sqrt(w * w + x * x + y * y + z * z) < 1e-12:
            raise StateError("mj_to_pin_v: qpos: zero quaternion")
        r = quat_matrix_entries(x, y, z, w)
        v0, v1, v2 = va[0:3].tolist()
        out[0:3] = (r[0] * v0 + r[3] * v1 + r[6] * v2, r[1] * v0 + r[4] * v1 + r[7] * v2,
                    r[2] * v0 + r[5] * v1 + r[8] * v2)
        return out
    out[..., 0:3] = _apply_t(_rot_mj(qa, "mj_to_pin_v", "qpos"), va[..., 0:3])
    return out


def pin_to_mj_qvel(q: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
    """MuJoCo qvel from Pinocchio (q, v): qvel = [R v[0:3], v[3:6], v[6:]]."""
    qa, va = _qv(q, v, "pin_to_mj_qvel", "q", "v")
    out = va.copy()
    out[..., 0:3] = _apply(_rot_pin(qa, "pin_to_mj_qvel", "q"), va[..., 0:3])
    return out


def mj_to_pin_a(qpos: ArrayLike, qvel: ArrayLike, qacc: ArrayLike) -> NDArray[np.float64]:
    """Pinocchio a (dv/dt) from MuJoCo (qpos, qvel, qacc).

    qacc = [R (a_lin + omega x v_lin); a_ang; a_joints], with v_lin, a_lin in the base frame.
    """
    qa, va = _qv(qpos, qvel, "mj_to_pin_a", "qpos", "qvel")
    _, aa = _qv(qpos, qacc, "mj_to_pin_a", "qpos", "qacc")
    r = _rot_mj(qa, "mj_to_pin_a", "qpos")
    v_lin = _apply_t(r, va[..., 0:3])
    out = aa.copy()
    out[..., 0:3] = _apply_t(r, aa[..., 0:3]) - np.cross(va[..., 3:6], v_lin)
    return out


def pin_to_mj_qacc(q: ArrayLike, v: ArrayLike, a: ArrayLike) -> NDArray[np.float64]:
    """MuJoCo qacc from Pinocchio (q, v, a): qacc[0:3] = R (a_lin + omega x v_lin)."""
    qa, va = _qv(q, v, "pin_to_mj_qacc", "q", "v")
    _, aa = _qv(q, a, "pin_to_mj_qacc", "q", "a")
    r = _rot_pin(qa, "pin_to_mj_qacc", "q")
    out = aa.copy()
    out[..., 0:3] = _apply(r, aa[..., 0:3] + np.cross(va[..., 3:6], va[..., 0:3]))
    return out


def velocity_transform(q: ArrayLike) -> NDArray[np.float64]:
    """T = blkdiag(R, I3, I_nj) (shape (..., nv, nv)) with qvel = T v, from Pinocchio q.

    Also M_pin = T^T M_mj T and J_pin (LOCAL_WORLD_ALIGNED) = [jacp; jacr]_mj T.
    """
    qa = _q(q, "velocity_transform", "q")
    nv = qa.shape[-1] - 1
    t = np.zeros(qa.shape[:-1] + (nv, nv))
    idx = np.arange(_NV_BASE // 2, nv)
    t[..., idx, idx] = 1.0
    t[..., 0:3, 0:3] = _rot_pin(qa, "velocity_transform", "q")
    return t
