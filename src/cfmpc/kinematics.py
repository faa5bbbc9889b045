"""Symbolic forward kinematics of a floating-base biped in CasADi SX, from a Pinocchio model.

Pinocchio's PyPI wheel has no CasADi scalar type, so this module walks Pinocchio's model tree
itself (``model.joints``, ``parents``, ``jointPlacements``, ``frames``) and builds CasADi SX
expressions. Supported: a free-flyer root (joint 1, child of the universe) and 1-DoF revolute
joints (``JointModelRX/RY/RZ``, ``JointModelRevoluteUnaligned``); any other joint type raises
:class:`cfmpc.errors.RobotError`.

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

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from cfmpc.errors import ProblemError, RobotError
from cfmpc.lie import SMALL_ANGLE, difference, integrate

__all__ = [
    "BASE_QUANTITIES",
    "SIDE_QUANTITIES",
    "SymbolicKinematics",
    "max_error_vs_pinocchio",
    "quat_matrix_sx",
    "quat_mul_sx",
    "quat_exp_sx",
    "quat_log_sx",
    "quat_from_rpy_sx",
]

#: Quantities of the whole robot: name -> (needs v, shape).
BASE_QUANTITIES: dict[str, tuple[bool, tuple[int, int]]] = {
    "base_position": (False, (3, 1)),
    "base_rotation": (False, (3, 3)),
}
#: Quantities per side: name -> (needs v, shape).
SIDE_QUANTITIES: dict[str, tuple[bool, tuple[int, int]]] = {
    "sole_position": (False, (3, 1)),
    "sole_rotation": (False, (3, 3)),
    "foot_height": (False, (1, 1)),
    "foot_roll": (False, (1, 1)),
    "foot_pitch": (False, (1, 1)),
    "foot_yaw": (False, (1, 1)),
    "foot_hip_y_distance": (False, (1, 1)),
    "sole_position_body": (False, (3, 1)),
    "hip_position": (False, (3, 1)),
    "foot_velocity": (True, (3, 1)),
    "sole_velocity": (True, (6, 1)),
}

_REVOLUTE_ALIGNED = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}
_REVOLUTE_UNALIGNED = "JointModelRevoluteUnaligned"
_FREE_FLYER = "JointModelFreeFlyer"
# Below |theta/2|^2 = 1e-4 the sinc/cos of the half angle use their Taylor series (error
# < h^8/8! ~ 1e-21); above it the closed forms have no cancellation.
_TAYLOR_H2 = 1e-4
_CACHE_SIZE = 32

SX = ca.SX


# --------------------------------------------------------------------------------------------
# SX helpers
# --------------------------------------------------------------------------------------------
def _clean(a: np.ndarray) -> np.ndarray:
    """Snap constants within 1e-14 of 0 or +-1 so that SX simplifies products with them."""
    a = np.array(a, dtype=float)
    for target in (0.0, 1.0, -1.0):
        a[np.abs(a - target) < 1e-14] = target
    return a


def _const(a: np.ndarray) -> SX:
    return SX(ca.sparsify(ca.DM(_clean(a))))


def quat_matrix_sx(quat: SX) -> SX:
    """Rotation matrix (3x3 SX) of a unit quaternion [x, y, z, w] (Pinocchio's order)."""
    return _sx_quat_matrix(*ca.vertsplit(quat))


def _sx_quat_matrix(x: SX, y: SX, z: SX, w: SX) -> SX:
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
    sinc, cos = _sx_half_angle(w)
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


def _sx_half_angle(w: SX) -> tuple[SX, SX]:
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


def _sx_axis_rotation(axis: int, sign: float, angle: SX) -> SX:
    """Structurally sparse rotation about a coordinate axis (sign = +-1)."""
    c, s = ca.cos(angle), sign * ca.sin(angle)
    R = SX(3, 3)
    i, j = (axis + 1) % 3, (axis + 2) % 3
    R[axis, axis] = 1
    R[i, i], R[j, j], R[i, j], R[j, i] = c, c, -s, s
    return R


def _sx_unaligned_rotation(a: np.ndarray, angle: SX) -> SX:
    """Rodrigues rotation about a constant unit axis a."""
    c, s = ca.cos(angle), ca.sin(angle)
    omc = 1 - c
    hat = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return c * SX.eye(3) + s * _const(hat) + omc * _const(np.outer(a, a))


def _key(*xs: SX) -> tuple[int, ...]:
    return tuple(x[i].element_hash() for x in xs for i in range(x.numel()))


# --------------------------------------------------------------------------------------------
# model parsing
# --------------------------------------------------------------------------------------------
class _Joint:
    """Constant data of one joint: parent, placement, axis (or None for the root), indices."""

    __slots__ = ("parent", "R", "t", "R_identity", "kind", "axis", "sign", "iq", "iv", "name")

    def __init__(self, model: pin.Model, i: int) -> None:
        jm = model.joints[i]
        kind = jm.shortname()
        self.name = model.names[i]
        self.parent = int(model.parents[i])
        M = model.jointPlacements[i]
        self.R, self.t = _clean(M.rotation), _clean(M.translation)
        self.R_identity = bool(np.array_equal(self.R, np.eye(3)))
        self.iq, self.iv = int(jm.idx_q), int(jm.idx_v)
        self.axis: int | np.ndarray | None = None
        self.sign = 1.0
        if i == 1:
            if kind != _FREE_FLYER or self.parent != 0:
                raise RobotError(
                    f"joint 1 ('{self.name}') must be a free flyer attached to the universe, got"
                    f" {kind}: cfmpc.kinematics needs a floating-base robot"
                )
            self.kind = "free"
            return
        if self.parent < 1:
            raise RobotError(f"joint '{self.name}' is attached to the universe, not to the base")
        if kind in _REVOLUTE_ALIGNED:
            self.kind, self.axis = "aligned", _REVOLUTE_ALIGNED[kind]
        elif kind == _REVOLUTE_UNALIGNED:
            a = np.asarray(jm.extract().axis, dtype=float)
            a = a / np.linalg.norm(a)
            k = int(np.argmax(np.abs(a)))
            if abs(abs(a[k]) - 1.0) < 1e-14:  # +-e_k given as an unaligned axis
                self.kind, self.axis, self.sign = "aligned", k, float(np.sign(a[k]))
            else:
                self.kind, self.axis = "unaligned", a
        else:
            raise RobotError(
                f"joint '{self.name}' has unsupported type {kind}: cfmpc.kinematics supports a"
                " free-flyer root and 1-DoF revolute joints (RX, RY, RZ, RevoluteUnaligned)"
            )


# --------------------------------------------------------------------------------------------
# per-symbol graphs
# --------------------------------------------------------------------------------------------
class _PoseGraph:
    """Lazily built poses for one (dq, q0) symbol pair; relative poses are in the base frame."""

    def __init__(self, kin: SymbolicKinematics, dq: SX, q0: SX) -> None:
        self.kin, self.dq, self.q0 = kin, dq, q0
        self._rel: dict[int, tuple[SX, SX]] = {1: (SX.eye(3), SX.zeros(3, 1))}
        self._memo: dict[Any, Any] = {}

    def _get(self, key: Any, build: Callable[[], Any]) -> Any:
        if key not in self._memo:
            self._memo[key] = build()
        return self._memo[key]

    # base ------------------------------------------------------------------------------------
    def quaternion(self) -> SX:
        """[x, y, z, w] of R = R0 Exp(dtheta)."""

        def build() -> SX:
            q0, w = self.q0, self.dq[3:6]
            sinc_h, cos_h = _sx_half_angle(w)
            ev, ew = (sinc_h / 2) * w, cos_h
            v0, w0 = q0[3:6], q0[6]
            vv = w0 * ev + ew * v0 + ca.cross(v0, ev)
            return ca.vertcat(vv, w0 * ew - ca.dot(v0, ev))

        return self._get("quat", build)

    def q_position(self) -> SX:
        """p = p0 + R0 dp."""
        return self._get(
            "p",
            lambda: (
                self.q0[0:3] + ca.mtimes(_sx_quat_matrix(*ca.vertsplit(self.q0[3:7])), self.dq[0:3])
            ),
        )

    def base(self) -> tuple[SX, SX]:
        """World rotation and position of the root-joint frame."""

        def build() -> tuple[SX, SX]:
            R = _sx_quat_matrix(*ca.vertsplit(self.quaternion()))
            p = self.q_position()
            j = self.kin._joints[1]
            if j.R_identity:
                return R, (p + _const(j.t) if np.any(j.t) else p)
            Rj = _const(j.R)
            return ca.mtimes(Rj, R), _const(j.t) + ca.mtimes(Rj, p)

        return self._get("base", build)

    # chain -----------------------------------------------------------------------------------
    def joint_rel(self, i: int) -> tuple[SX, SX]:
        """Rotation and origin of joint frame i relative to the base, in the base frame."""
        if i in self._rel:
            return self._rel[i]
        j = self.kin._joints[i]
        R_par, p_par = self.joint_rel(j.parent)
        angle = self.q0[j.iq] + self.dq[j.iv]
        if j.kind == "aligned":
            Rq = _sx_axis_rotation(j.axis, j.sign, angle)
        else:
            Rq = _sx_unaligned_rotation(j.axis, angle)
        R_loc = Rq if j.R_identity else ca.mtimes(_const(j.R), Rq)
        R = ca.mtimes(R_par, R_loc)
        p = (p_par + ca.mtimes(R_par, _const(j.t))) if np.any(j.t) else p_par
        self._rel[i] = (R, p)
        return R, p

    def frame_rel(self, fid: int) -> tuple[SX, SX]:
        """Rotation and origin of frame fid relative to the base, in the base frame."""

        def build() -> tuple[SX, SX]:
            jid, R_f, t_f = self.kin._frame(fid)
            R_j, p_j = self.joint_rel(jid)
            R = R_j if np.array_equal(R_f, np.eye(3)) else ca.mtimes(R_j, _const(R_f))
            p = (p_j + ca.mtimes(R_j, _const(t_f))) if np.any(t_f) else p_j
            return R, p

        return self._get(("frel", fid), build)

    def frame_position(self, fid: int) -> SX:
        def build() -> SX:
            R_b, p_b = self.base()
            return p_b + ca.mtimes(R_b, self.frame_rel(fid)[1])

        return self._get(("fpos", fid), build)

    def frame_rotation_row(self, fid: int, k: int) -> SX:
        """Row k (1x3) of the world rotation of frame fid."""
        return self._get(
            ("frow", fid, k), lambda: ca.mtimes(self.base()[0][k, :], self.frame_rel(fid)[0])
        )

    def frame_rotation(self, fid: int) -> SX:
        return self._get(
            ("frot", fid),
            lambda: ca.vertcat(*[self.frame_rotation_row(fid, k) for k in range(3)]),
        )

    def roll_pitch(self, fid: int) -> tuple[SX, SX]:
        """ZYX roll and pitch of frame fid in world, from the last row of its rotation."""

        def build() -> tuple[SX, SX]:
            r = self.frame_rotation_row(fid, 2)  # [R20, R21, R22]
            roll = ca.atan2(r[1], r[2])
            pitch = ca.atan2(-r[0], ca.sqrt(r[1] * r[1] + r[2] * r[2]))
            return roll, pitch

        return self._get(("rp", fid), build)

    def yaw_body(self, fid: int) -> SX:
        """ZYX yaw of R_base^T R_frame."""

        def build() -> SX:
            R = self.frame_rel(fid)[0]
            return ca.atan2(R[1, 0], R[0, 0])

        return self._get(("yaw", fid), build)


class _VelocityGraph:
    """Lazily built frame velocities for one (dq, v, q0) symbol triple."""

    def __init__(self, poses: _PoseGraph, v: SX) -> None:
        self.poses, self.v = poses, v
        z = SX.zeros(3, 1)
        self._rel: dict[int, tuple[SX, SX]] = {1: (z, z)}  # (omega, v_origin) rel. to base
        self._memo: dict[Any, SX] = {}

    def joint_rel(self, i: int) -> tuple[SX, SX]:
        """Angular velocity and origin velocity of joint i relative to the base (base frame)."""
        if i in self._rel:
            return self._rel[i]
        j = self.poses.kin._joints[i]
        w_par, v_par = self.joint_rel(j.parent)
        R, p = self.poses.joint_rel(i)
        _, p_par = self.poses.joint_rel(j.parent)
        axis = j.sign * R[:, j.axis] if j.kind == "aligned" else ca.mtimes(R, _const(j.axis))
        w = w_par + axis * self.v[j.iv]
        vel = (v_par + ca.cross(w_par, p - p_par)) if np.any(j.t) else v_par
        self._rel[i] = (w, vel)
        return w, vel

    def point_velocity(self, jid: int, p: SX) -> tuple[SX, SX]:
        """(linear velocity of the point p (base frame) fixed to joint jid's body, angular
        velocity of that body), both in base-frame coordinates."""
        w_j, v_j = self.joint_rel(jid)
        _, p_j = self.poses.joint_rel(jid)
        v_b, w_b = self.v[0:3], self.v[3:6]
        return v_b + ca.cross(w_b, p) + v_j + ca.cross(w_j, p - p_j), w_b + w_j

    def frame_velocity(self, fid: int) -> SX:
        """[linear; angular] world velocity of frame fid (LOCAL_WORLD_ALIGNED), 6x1."""
        if fid not in self._memo:
            jid = self.poses.kin._frame(fid)[0]
            lin, ang = self.point_velocity(jid, self.poses.frame_rel(fid)[1])
            R_b = self.poses.base()[0]
            self._memo[fid] = ca.vertcat(ca.mtimes(R_b, lin), ca.mtimes(R_b, ang))
        return self._memo[fid]


# --------------------------------------------------------------------------------------------
# public class
# --------------------------------------------------------------------------------------------
class SymbolicKinematics:
    """CasADi SX forward kinematics of a floating-base biped in local coordinates (dq, v; q0).

    Expression methods take CasADi symbols of the caller's own layout (``dq``: nv, ``v``: nv,
    ``q0``: nq parameter) and return SX expressions; the graph for one (dq, q0) pair is built
    once and shared by all quantities and sides (cache keyed on the symbols' node identity).
    MX arguments are routed through a compiled `casadi.Function`. Units: m, rad, m/s, rad/s.
    """

    def __init__(
        self,
        model: pin.Model,
        sole_frames: Mapping[str, str | int],
        hip_frames: Mapping[str, str | int],
        sides: Sequence[str] = ("left", "right"),
    ) -> None:
        if model.njoints < 2:
            raise RobotError("the Pinocchio model has no joints: need a free-flyer root")
        self._joints: dict[int, _Joint] = {i: _Joint(model, i) for i in range(1, model.njoints)}
        if model.nq != model.nv + 1:
            raise RobotError(f"expected nq = nv + 1, got nq = {model.nq}, nv = {model.nv}")
        self._model = model
        self.nq, self.nv = int(model.nq), int(model.nv)
        self.nj = self.nv - 6
        self.sides: tuple[str, ...] = tuple(sides)
        for what, frames in (("sole_frames", sole_frames), ("hip_frames", hip_frames)):
            missing = [s for s in self.sides if s not in frames]
            if missing:
                raise RobotError(f"{what} names no frame for side(s) {missing}")
        self._frames: dict[int, tuple[int, np.ndarray, np.ndarray]] = {}
        self._sole_id = {s: self.frame_id(sole_frames[s]) for s in self.sides}
        self._hip_id = {s: self.frame_id(hip_frames[s]) for s in self.sides}
        #: Frame names per side (from the model).
        self.sole_frames = {s: model.frames[i].name for s, i in self._sole_id.items()}
        self.hip_frames = {s: model.frames[i].name for s, i in self._hip_id.items()}
        self._pose_cache: OrderedDict[tuple[int, ...], _PoseGraph] = OrderedDict()
        self._vel_cache: OrderedDict[tuple[int, ...], _VelocityGraph] = OrderedDict()
        self._functions: dict[Any, ca.Function] = {}

    @classmethod
    def from_robot(cls, robot: Any) -> SymbolicKinematics:
        """Build from a `cfmpc.robot.Robot`: its Pinocchio model, sides, sole and hip frames."""
        return cls(
            robot.pin_model,
            sole_frames=dict(robot.sole_frame_ids),
            hip_frames=dict(robot.hip_frame_ids),
            sides=tuple(robot.sides),
        )

    # frames ----------------------------------------------------------------------------------
    def frame_id(self, frame: str | int) -> int:
        """Pinocchio frame index of a frame name (or index); RobotError if unknown or fixed."""
        if isinstance(frame, (int, np.integer)):
            if not 0 <= int(frame) < self._model.nframes:
                raise RobotError(
                    f"frame index {frame} out of range (nframes = {self._model.nframes})"
                )
            fid = int(frame)
        else:
            if not self._model.existFrame(frame):
                known = sorted({f.name for f in self._model.frames})
                raise RobotError(f"unknown frame '{frame}' in the Pinocchio model; frames: {known}")
            fid = int(self._model.getFrameId(frame))
        self._frame(fid)
        return fid

    def _frame(self, fid: int) -> tuple[int, np.ndarray, np.ndarray]:
        if fid not in self._frames:
            f = self._model.frames[fid]
            if f.parentJoint < 1:
                raise RobotError(f"frame '{f.name}' is fixed to the universe, not to the robot")
            self._frames[fid] = (
                int(f.parentJoint),
                _clean(f.placement.rotation),
                _clean(f.placement.translation),
            )
        return self._frames[fid]

    # graph caches ----------------------------------------------------------------------------
    def _vec(self, x: Any, n: int, name: str) -> SX:
        if isinstance(x, ca.MX):
            raise ProblemError(
                f"{name} is MX: frame_* methods take SX; use SymbolicKinematics.function for MX"
            )
        x = x if isinstance(x, SX) else SX(ca.DM(np.asarray(x, dtype=float)))
        if x.numel() != n:
            raise ProblemError(f"{name} must have {n} elements, got shape {x.shape}")
        return ca.vec(x)

    def _poses(self, dq: Any, q0: Any) -> _PoseGraph:
        dq, q0 = self._vec(dq, self.nv, "dq"), self._vec(q0, self.nq, "q0")
        key = _key(dq, q0)
        g = self._pose_cache.get(key)
        if g is None:
            g = _PoseGraph(self, dq, q0)
            self._pose_cache[key] = g
            if len(self._pose_cache) > _CACHE_SIZE:
                self._pose_cache.popitem(last=False)
        return g

    def _velocities(self, dq: Any, v: Any, q0: Any) -> _VelocityGraph:
        poses = self._poses(dq, q0)
        v = self._vec(v, self.nv, "v")
        key = (*_key(poses.dq, poses.q0), -1, *_key(v))
        g = self._vel_cache.get(key)
        if g is None:
            g = _VelocityGraph(poses, v)
            self._vel_cache[key] = g
            if len(self._vel_cache) > _CACHE_SIZE:
                self._vel_cache.popitem(last=False)
        return g

    def _side(self, side: str) -> None:
        if side not in self.sides:
            raise ProblemError(f"unknown side '{side}'; sides are {list(self.sides)}")

    def _eval(self, quantity: str, side: str | None, dq: Any, v: Any, q0: Any) -> Any:
        """Side check, MX routing through a Function, else the (cached) SX expression."""
        if side is not None:
            self._side(side)
        if any(isinstance(x, ca.MX) for x in (dq, v, q0)):
            out = quantity if side is None else f"{quantity}_{side}"
            fun = self.function([quantity], sides=[side] if side else (), name=f"kin_{out}")
            return fun(dq, ca.DM.zeros(self.nv) if v is None else v, q0)
        g = self._poses(dq, q0)
        if quantity == "base_position":
            return g.base()[1]
        if quantity == "base_rotation":
            return g.base()[0]
        assert side is not None
        sole, hip = self._sole_id[side], self._hip_id[side]
        if quantity == "sole_position":
            return g.frame_position(sole)
        if quantity == "sole_rotation":
            return g.frame_rotation(sole)
        if quantity == "foot_height":
            return g.frame_position(sole)[2]
        if quantity in ("foot_roll", "foot_pitch"):
            return g.roll_pitch(sole)[quantity == "foot_pitch"]
        if quantity == "foot_yaw":
            return g.yaw_body(sole)
        if quantity == "foot_hip_y_distance":
            return g.frame_rel(sole)[1][1] - g.frame_rel(hip)[1][1]
        if quantity == "sole_position_body":
            return g.frame_rel(sole)[1]
        if quantity == "hip_position":
            return g.frame_position(hip)
        vel = self._velocities(dq, v, q0).frame_velocity(sole)
        return vel if quantity == "sole_velocity" else vel[0:3]

    # expression API: base --------------------------------------------------------------------
    def configuration(self, dq: SX, q0: SX) -> SX:
        """Pinocchio configuration q = q0 (+) dq (nq), quaternion [x, y, z, w]."""
        g = self._poses(dq, q0)
        return ca.vertcat(g.q_position(), g.quaternion(), g.q0[7:] + g.dq[6:])

    def base_position(self, dq: SX, q0: SX) -> SX:
        """World position (m) of the base (root-joint) frame, 3x1."""
        return self._eval("base_position", None, dq, None, q0)

    def base_rotation(self, dq: SX, q0: SX) -> SX:
        """World rotation of the base (root-joint) frame, 3x3 (world from base)."""
        return self._eval("base_rotation", None, dq, None, q0)

    # expression API: generic frames (SX only) ------------------------------------------------
    def frame_position(self, dq: SX, q0: SX, frame: str) -> SX:
        """World position (m) of a named Pinocchio frame, 3x1."""
        return self._poses(dq, q0).frame_position(self.frame_id(frame))

    def frame_rotation(self, dq: SX, q0: SX, frame: str) -> SX:
        """World rotation of a named Pinocchio frame, 3x3."""
        return self._poses(dq, q0).frame_rotation(self.frame_id(frame))

    def frame_velocity(self, dq: SX, v: SX, q0: SX, frame: str) -> SX:
        """[linear (m/s); angular (rad/s)] world velocity of a named frame (LOCAL_WORLD_ALIGNED)."""
        return self._velocities(dq, v, q0).frame_velocity(self.frame_id(frame))

    # expression API: per side ----------------------------------------------------------------
    def sole_position(self, dq: SX, q0: SX, side: str) -> SX:
        """World position (m) of the sole frame, 3x1."""
        return self._eval("sole_position", side, dq, None, q0)

    def sole_rotation(self, dq: SX, q0: SX, side: str) -> SX:
        """World rotation of the sole frame, 3x3 (world from sole)."""
        return self._eval("sole_rotation", side, dq, None, q0)

    def foot_height(self, dq: SX, q0: SX, side: str) -> SX:
        """Sole height h_i (m) above the ground plane z = 0."""
        return self._eval("foot_height", side, dq, None, q0)

    def foot_roll(self, dq: SX, q0: SX, side: str) -> SX:
        """Roll phi_i (rad) of the sole frame in world (ZYX Euler)."""
        return self._eval("foot_roll", side, dq, None, q0)

    def foot_pitch(self, dq: SX, q0: SX, side: str) -> SX:
        """Pitch theta_i (rad) of the sole frame in world (ZYX Euler), in [-pi/2, pi/2]."""
        return self._eval("foot_pitch", side, dq, None, q0)

    def foot_yaw(self, dq: SX, q0: SX, side: str) -> SX:
        """Yaw psi_i (rad) of the sole in BODY coordinates: ZYX yaw of R_base^T R_sole."""
        return self._eval("foot_yaw", side, dq, None, q0)

    def foot_hip_y_distance(self, dq: SX, q0: SX, side: str) -> SX:
        """y_dis_i (m) = e_y^T R_base^T (p_sole - p_hip): foot-hip offset along the body y axis."""
        return self._eval("foot_hip_y_distance", side, dq, None, q0)

    def sole_position_body(self, dq: SX, q0: SX, side: str) -> SX:
        """Sole position (m) in the base frame, R_base^T (p_sole - p_base), 3x1 (paper eq. 14)."""
        return self._eval("sole_position_body", side, dq, None, q0)

    def hip_position(self, dq: SX, q0: SX, side: str) -> SX:
        """World position (m) of the hip frame, 3x1."""
        return self._eval("hip_position", side, dq, None, q0)

    def sole_velocity(self, dq: SX, v: SX, q0: SX, side: str) -> SX:
        """6D sole velocity [linear (m/s); angular (rad/s)] in LOCAL_WORLD_ALIGNED, 6x1."""
        return self._eval("sole_velocity", side, dq, v, q0)

    def foot_velocity(self, dq: SX, v: SX, q0: SX, side: str) -> SX:
        """Cartesian foot velocity p_dot_i = J(q) v (m/s): world linear velocity of the sole."""
        return self._eval("foot_velocity", side, dq, v, q0)

    # functions -------------------------------------------------------------------------------
    def expression(self, quantity: str, dq: SX, v: SX, q0: SX, side: str | None = None) -> SX:
        """Any quantity of BASE_QUANTITIES / SIDE_QUANTITIES by name (side only for the latter)."""
        if quantity in BASE_QUANTITIES:
            return self._eval(quantity, None, dq, None, q0)
        if quantity not in SIDE_QUANTITIES:
            raise ProblemError(
                f"unknown kinematic quantity '{quantity}'; known:"
                f" {sorted(BASE_QUANTITIES) + sorted(SIDE_QUANTITIES)}"
            )
        if side is None:
            raise ProblemError(f"quantity '{quantity}' needs a side, one of {list(self.sides)}")
        return self._eval(quantity, side, dq, v, q0)

    def function(
        self,
        quantities: Sequence[str] | None = None,
        sides: Sequence[str] | None = None,
        name: str = "kinematics",
    ) -> ca.Function:
        """Compiled `casadi.Function` (dq, v, q0) -> named outputs ``<quantity>[_<side>]``.

        Default: every quantity for every side. Base quantities get no side suffix.
        """
        quantities = (
            tuple(quantities) if quantities is not None else (*BASE_QUANTITIES, *SIDE_QUANTITIES)
        )
        sides = tuple(sides) if sides is not None else self.sides
        key = (quantities, sides, name)
        if key not in self._functions:
            dq, v, q0 = SX.sym("dq", self.nv), SX.sym("v", self.nv), SX.sym("q0", self.nq)
            names, outs = [], []
            for qty in quantities:
                if qty in BASE_QUANTITIES:
                    names.append(qty)
                    outs.append(self.expression(qty, dq, v, q0))
                else:
                    for s in sides:
                        names.append(f"{qty}_{s}")
                        outs.append(self.expression(qty, dq, v, q0, s))
            self._functions[key] = ca.Function(name, [dq, v, q0], outs, ["dq", "v", "q0"], names)
        return self._functions[key]

    def evaluate(self, q0: Any, dq: Any, v: Any | None = None) -> dict[str, np.ndarray]:
        """Numeric values of every quantity at (q0, dq, v): arrays, scalars as shape ()."""
        f = self.function()
        v = np.zeros(self.nv) if v is None else v
        res = f.call([ca.DM(np.asarray(x, dtype=float)) for x in (dq, v, q0)])
        out = {}
        for k, val in zip(f.name_out(), res, strict=True):
            a = val.full()
            out[k] = a.reshape(()) if a.size == 1 else (a.reshape(-1) if a.shape[1] == 1 else a)
        return out

    # validation ------------------------------------------------------------------------------
    def random_state(
        self, rng: np.random.Generator, rot_scale: float = 1.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Random (q0, dq, v): unit quaternion, joints in limits, |dtheta_i| <= rot_scale (rad)."""
        m = self._model
        lo, hi = m.lowerPositionLimit[7:], m.upperPositionLimit[7:]
        ok = np.isfinite(lo) & np.isfinite(hi) & (np.abs(lo) < 1e3) & (np.abs(hi) < 1e3)
        lo, hi = np.where(ok, lo, -np.pi), np.where(ok, hi, np.pi)
        quat = rng.normal(size=4)
        q0 = np.concatenate(
            [rng.uniform(-1, 1, 3), quat / np.linalg.norm(quat), rng.uniform(lo, hi)]
        )
        dq = np.concatenate(
            [
                rng.uniform(-0.5, 0.5, 3),
                rng.uniform(-rot_scale, rot_scale, 3),
                rng.uniform(-0.3, 0.3, self.nj),
            ]
        )
        return q0, dq, rng.uniform(-2.0, 2.0, self.nv)

    def max_error_vs_pinocchio(self, n_samples: int = 20, seed: int = 0) -> dict[str, float]:
        """Worst absolute disagreement of every quantity with Pinocchio over random states.

        Keys: every quantity name, plus ``sole_jacobian`` (d sole_velocity / dv vs
        getFrameJacobian LOCAL_WORLD_ALIGNED), ``integrate`` (vs pinocchio.exp3 / Quaternion)
        and ``difference`` (round trip). Angles are compared modulo 2 pi.
        """
        m = self._model
        data = m.createData()
        rng = np.random.default_rng(seed)
        err: dict[str, float] = {k: 0.0 for k in (*BASE_QUANTITIES, *SIDE_QUANTITIES)}
        err.update(sole_jacobian=0.0, integrate=0.0, difference=0.0)
        jac = self._jacobian_function()
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        # rotation scales: exactly 0, inside the Taylor branch, at its edge, then large
        scales = [0.0, 1e-6, 1e-3, 2e-2] + [1.0] * max(0, n_samples - 4)
        for k in range(n_samples):
            q0, dq, v = self.random_state(rng, rot_scale=scales[k] if k < len(scales) else 1.0)
            q = integrate(q0, dq)
            R0 = pin.Quaternion(*q0[[6, 3, 4, 5]]).matrix()  # Quaternion(w, x, y, z)
            R_ref = R0 @ pin.exp3(dq[3:6])
            p_ref = q0[:3] + R0 @ dq[:3]
            R_q = pin.Quaternion(*q[[6, 3, 4, 5]]).matrix()
            _upd(
                err,
                "integrate",
                max(
                    np.abs(R_q - R_ref).max(),
                    np.abs(q[:3] - p_ref).max(),
                    abs(np.linalg.norm(q[3:7]) - 1.0),
                ),
            )
            _upd(err, "difference", np.abs(difference(q0, q) - dq).max())

            pin.forwardKinematics(m, data, q, v)
            pin.updateFramePlacements(m, data)
            pin.computeJointJacobians(m, data, q)
            got = self.evaluate(q0, dq, v)
            J = jac.call([dq, v, q0])  # a list even for one side
            base = data.oMi[1]
            _upd(err, "base_position", np.abs(got["base_position"] - base.translation).max())
            _upd(err, "base_rotation", np.abs(got["base_rotation"] - base.rotation).max())
            for si, s in enumerate(self.sides):
                fid, hid = self._sole_id[s], self._hip_id[s]
                M, H = data.oMf[fid], data.oMf[hid]
                rpy = pin.rpy.matrixToRpy(M.rotation)
                yaw = pin.rpy.matrixToRpy(base.rotation.T @ M.rotation)[2]
                body = base.rotation.T @ (M.translation - base.translation)
                ydis = (base.rotation.T @ (M.translation - H.translation))[1]
                vel = pin.getFrameVelocity(m, data, fid, lwa).vector
                Jf = pin.getFrameJacobian(m, data, fid, lwa)
                ref = {
                    "sole_position": M.translation,
                    "sole_rotation": M.rotation,
                    "foot_height": M.translation[2],
                    "foot_hip_y_distance": ydis,
                    "sole_position_body": body,
                    "hip_position": H.translation,
                    "foot_velocity": vel[:3],
                    "sole_velocity": vel,
                }
                for name, r in ref.items():
                    _upd(err, name, np.abs(got[f"{name}_{s}"] - r).max())
                for name, r in (("foot_roll", rpy[0]), ("foot_pitch", rpy[1]), ("foot_yaw", yaw)):
                    d = float(got[f"{name}_{s}"]) - r
                    _upd(err, name, abs(math.atan2(math.sin(d), math.cos(d))))
                _upd(err, "sole_jacobian", np.abs(np.asarray(J[si]) - Jf).max())
        return err

    def _jacobian_function(self) -> ca.Function:
        key = "_sole_jacobians"
        if key not in self._functions:
            dq, v, q0 = SX.sym("dq", self.nv), SX.sym("v", self.nv), SX.sym("q0", self.nq)
            outs = [ca.jacobian(self.sole_velocity(dq, v, q0, s), v) for s in self.sides]
            self._functions[key] = ca.Function("sole_jacobians", [dq, v, q0], outs)
        return self._functions[key]


def _upd(err: dict[str, float], key: str, value: float) -> None:
    err[key] = max(err[key], float(value))


def max_error_vs_pinocchio(robot: Any, n_samples: int = 20, seed: int = 0) -> dict[str, float]:
    """Worst disagreement of every kinematic quantity with Pinocchio over random states.

    `robot` is a `cfmpc.robot.Robot`; see `SymbolicKinematics.max_error_vs_pinocchio` for keys.
    Values are absolute errors in m, rad, m/s or rad/s.
    """
    return SymbolicKinematics.from_robot(robot).max_error_vs_pinocchio(n_samples, seed)
