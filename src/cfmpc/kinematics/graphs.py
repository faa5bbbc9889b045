"""Lazily built symbolic poses and velocities of one robot for one set of symbols.

A :class:`PoseGraph` holds, for one (dq, q0) symbol pair, the base pose and every joint and
frame pose relative to the base (built on first use, then shared by all quantities); a
:class:`VelocityGraph` holds, for one (dq, v, q0) triple, the joint and frame velocities
relative to the base. Both come from :meth:`SymbolicKinematics.pose_graph
<cfmpc.kinematics.SymbolicKinematics.pose_graph>` / ``velocity_graph``, which cache them.
Relative quantities are in base-frame coordinates; units m, rad, m/s, rad/s.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from cfmpc.kinematics.sx_lie import (
    axis_rotation_sx,
    const,
    half_angle_sx,
    matrix_yaw_sx,
    quat_matrix_of,
    roll_pitch_sx,
    unaligned_rotation_sx,
)

if TYPE_CHECKING:
    from cfmpc.kinematics.symbolic import SymbolicKinematics

__all__ = ["PoseGraph", "VelocityGraph"]

SX = ca.SX


class PoseGraph:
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
            sinc_h, cos_h = half_angle_sx(w)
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
                self.q0[0:3] + ca.mtimes(quat_matrix_of(*ca.vertsplit(self.q0[3:7])), self.dq[0:3])
            ),
        )

    def base(self) -> tuple[SX, SX]:
        """World rotation and position of the root-joint frame."""

        def build() -> tuple[SX, SX]:
            R = quat_matrix_of(*ca.vertsplit(self.quaternion()))
            p = self.q_position()
            j = self.kin.joint(1)
            if j.R_identity:
                return R, (p + const(j.t) if np.any(j.t) else p)
            Rj = const(j.R)
            return ca.mtimes(Rj, R), const(j.t) + ca.mtimes(Rj, p)

        return self._get("base", build)

    # chain -----------------------------------------------------------------------------------
    def joint_rel(self, i: int) -> tuple[SX, SX]:
        """Rotation and origin of joint frame i relative to the base, in the base frame."""
        if i in self._rel:
            return self._rel[i]
        j = self.kin.joint(i)
        R_par, p_par = self.joint_rel(j.parent)
        angle = self.q0[j.iq] + self.dq[j.iv]
        if j.kind == "aligned":
            Rq = axis_rotation_sx(j.axis, j.sign, angle)
        else:
            Rq = unaligned_rotation_sx(j.axis, angle)
        R_loc = Rq if j.R_identity else ca.mtimes(const(j.R), Rq)
        R = ca.mtimes(R_par, R_loc)
        p = (p_par + ca.mtimes(R_par, const(j.t))) if np.any(j.t) else p_par
        self._rel[i] = (R, p)
        return R, p

    def frame_rel(self, fid: int) -> tuple[SX, SX]:
        """Rotation and origin of frame fid relative to the base, in the base frame."""

        def build() -> tuple[SX, SX]:
            jid, R_f, t_f = self.kin.frame_placement(fid)
            R_j, p_j = self.joint_rel(jid)
            R = R_j if np.array_equal(R_f, np.eye(3)) else ca.mtimes(R_j, const(R_f))
            p = (p_j + ca.mtimes(R_j, const(t_f))) if np.any(t_f) else p_j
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
            return roll_pitch_sx(r[0], r[1], r[2])

        return self._get(("rp", fid), build)

    def yaw_body(self, fid: int) -> SX:
        """ZYX yaw of R_base^T R_frame."""

        def build() -> SX:
            return matrix_yaw_sx(self.frame_rel(fid)[0])

        return self._get(("yaw", fid), build)


class VelocityGraph:
    """Lazily built frame velocities for one (dq, v, q0) symbol triple."""

    def __init__(self, poses: PoseGraph, v: SX) -> None:
        self.poses, self.v = poses, v
        z = SX.zeros(3, 1)
        self._rel: dict[int, tuple[SX, SX]] = {1: (z, z)}  # (omega, v_origin) rel. to base
        self._memo: dict[Any, SX] = {}

    def joint_rel(self, i: int) -> tuple[SX, SX]:
        """Angular velocity and origin velocity of joint i relative to the base (base frame)."""
        if i in self._rel:
            return self._rel[i]
        j = self.poses.kin.joint(i)
        w_par, v_par = self.joint_rel(j.parent)
        R, p = self.poses.joint_rel(i)
        _, p_par = self.poses.joint_rel(j.parent)
        axis = j.sign * R[:, j.axis] if j.kind == "aligned" else ca.mtimes(R, const(j.axis))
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
            jid = self.poses.kin.frame_placement(fid)[0]
            lin, ang = self.point_velocity(jid, self.poses.frame_rel(fid)[1])
            R_b = self.poses.base()[0]
            self._memo[fid] = ca.vertcat(ca.mtimes(R_b, lin), ca.mtimes(R_b, ang))
        return self._memo[fid]
