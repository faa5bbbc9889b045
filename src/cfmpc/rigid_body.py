"""CasADi SX rigid-body dynamics of a floating-base robot, in Pinocchio's conventions.

For a configuration q0 (nq, quaternion [x, y, z, w]) and velocity v0 (nv; the base's linear
and angular velocity in the base frame, then the joint rates), as SX expressions of the
caller's symbols:

* M: the joint-space inertia matrix (nv x nv; kg, kg m, kg m^2), armature on its diagonal
  (``pinocchio.crba``);
* n: the nonlinear effects, Coriolis / centrifugal and gravity (nv; N, N m)
  (``pinocchio.nonLinearEffects``);
* the composite rigid body of the whole robot in the base frame: mass (kg), CoM minus the
  base origin (m), rotational inertia about the CoM (kg m^2) (``data.Ycrb[1]`` after crba);
* a frame's LOCAL Jacobian (6 x nv: [linear; angular] velocity in the frame) and its world
  rotation.

M and n come from Kane's equations with v as the generalized speeds: with the partial
velocities Jv_i = d V_i / d v, Jw_i = d W_i / d v of each body's CoM velocity V_i and angular
velocity W_i (base-frame coordinates, from the kinematics' velocity graph),
M = sum m_i Jv_i^T Jv_i + Jw_i^T I_i Jw_i and
n = sum Jv_i^T m_i (a_i - g) + Jw_i^T (I_i alpha_i + W_i x I_i W_i), where a_i, alpha_i are
the accelerations at v-dot = 0 (the base frame's rotation included) and g the gravity in the
base frame. Body poses come from :class:`cfmpc.kinematics.SymbolicKinematics`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
from casadi import SX

from cfmpc.kinematics import SymbolicKinematics

__all__ = ["RigidBodyDynamics", "cholesky_factor", "cholesky_solve", "column_solve_function"]


class RigidBodyDynamics:
    """Symbolic M, n, composite inertia and frame Jacobians of ``kin``'s Pinocchio model."""

    def __init__(self, kin: SymbolicKinematics) -> None:
        self.kin = kin
        model: pin.Model = kin.model
        self._model = model
        self._inertias = []
        for i in range(1, model.njoints):
            y = model.inertias[i]
            self._inertias.append((i, float(y.mass), np.array(y.lever, dtype=float),
                                   np.array(y.inertia, dtype=float)))
        self._armature = np.array(model.armature, dtype=float)
        self._gravity = np.array(model.gravity.linear, dtype=float)

    # ------------------------------------------------------------------ terms
    def terms(self, q0: SX, v0: SX) -> dict[str, SX]:
        """M, n, mass, com, inertia_com (see the module docstring) at (q0, v0)."""
        kin, nv = self.kin, self.kin.nv
        vs = SX.sym("v", nv)  # for the partial velocities (the terms are linear in v)
        vel = kin.velocity_graph(SX.zeros(nv), vs, q0)
        g = vel.poses
        R_b, _ = g.base()
        grav = ca.mtimes(R_b.T, SX(ca.DM(self._gravity)))
        w_b = v0[3:6]
        # joint rates as the direction of q0 (the bodies' relative poses depend on the angles)
        qdot = SX.zeros(kin.nq)
        for j in range(2, self._model.njoints):
            jt = kin.joint(j)
            qdot[jt.iq] = v0[jt.iv]
        M = SX(ca.DM(np.diag(self._armature)))
        n = SX.zeros(nv)
        mass, first = 0.0, SX.zeros(3)
        bodies = []
        for i, m, c, inertia in self._inertias:
            R_i, p_i = g.joint_rel(i)
            r = p_i + ca.mtimes(R_i, SX(ca.DM(c)))
            Iw = ca.mtimes([R_i, SX(ca.DM(inertia)), R_i.T])
            V, W = vel.point_velocity(i, r)
            Jv, Jw = ca.jacobian(V, vs), ca.jacobian(W, vs)
            V0, W0 = ca.mtimes(Jv, v0), ca.mtimes(Jw, v0)
            a = ca.jtimes(V0, q0, qdot) + ca.cross(w_b, V0)
            alpha = ca.jtimes(W0, q0, qdot) + ca.cross(w_b, W0)
            M = M + m * ca.mtimes(Jv.T, Jv) + ca.mtimes([Jw.T, Iw, Jw])
            n = n + ca.mtimes(Jv.T, m * (a - grav)) + ca.mtimes(
                Jw.T, ca.mtimes(Iw, alpha) + ca.cross(W0, ca.mtimes(Iw, W0)))
            mass += m
            first = first + m * r
            bodies.append((m, r, Iw))
        com = first / mass
        inertia_com = SX.zeros(3, 3)
        for m, r, Iw in bodies:
            d = r - com
            inertia_com = inertia_com + Iw + m * (ca.dot(d, d) * SX.eye(3) - ca.mtimes(d, d.T))
        return {"M": M, "n": n, "mass": SX(mass), "com": com, "inertia_com": inertia_com}

    def frame_jacobian_local(self, q0: SX, fid: int) -> SX:
        """LOCAL 6 x nv Jacobian of frame ``fid`` (``pinocchio.getFrameJacobian``, LOCAL)."""
        kin, nv = self.kin, self.kin.nv
        vs = SX.sym("v", nv)
        vel = kin.velocity_graph(SX.zeros(nv), vs, q0)
        R_f, p_f = vel.poses.frame_rel(fid)
        lin, ang = vel.point_velocity(kin.frame_placement(fid)[0], p_f)
        return ca.jacobian(ca.vertcat(ca.mtimes(R_f.T, lin), ca.mtimes(R_f.T, ang)), vs)

    def frame_rotation(self, q0: SX, fid: int) -> SX:
        """World rotation of frame ``fid`` (3 x 3)."""
        return self.kin.pose_graph(SX.zeros(self.kin.nv), q0).frame_rotation(fid)


def cholesky_factor(M: SX) -> SX:
    """The lower Cholesky factor L (M = L L^T) of a symmetric positive definite SX matrix M,
    by columns (matrix operations, so structural zeros of M stay out of the expressions)."""
    n = M.shape[0]
    L = SX(n, n)
    for j in range(n):
        row = L[j, :j]
        d = ca.sqrt(M[j, j] - ca.mtimes(row, row.T))
        L[j, j] = d
        if j + 1 < n:
            L[j + 1:, j] = (M[j + 1:, j] - ca.mtimes(L[j + 1:, :j], row.T)) / d
    return L


def _triangular_solves(L: SX, rhs: SX) -> SX:
    """L^-T L^-1 rhs for a lower triangular L (forward, then back substitution)."""
    n = L.shape[0]
    y = SX(n, rhs.shape[1])
    for i in range(n):
        y[i, :] = (rhs[i, :] - ca.mtimes(L[i, :i], y[:i, :])) / L[i, i]
    x = SX(n, rhs.shape[1])
    for i in reversed(range(n)):
        x[i, :] = (y[i, :] - ca.mtimes(L[i + 1:, i].T, x[i + 1:, :])) / L[i, i]
    return x


def cholesky_solve(M: SX, rhs: SX) -> SX:
    """M^-1 rhs for a symmetric positive definite SX matrix M: a dense Cholesky M = L L^T by
    columns, then the two triangular solves for all columns of rhs at once (matrix
    operations, so structural zeros of M stay out of the expressions)."""
    return _triangular_solves(cholesky_factor(M), rhs)


def column_solve_function(L_pattern: ca.Sparsity, name: str = "cfmpc_column_solve"
                          ) -> ca.Function:
    """(L, b) -> L^-T L^-1 b for ONE column b, L lower triangular of nonzero pattern
    ``L_pattern`` (its structural zeros stay out): mapped over the columns of a right-hand
    side (``Function.map``), its generated code is one loop over the columns instead of the
    solves of every column written out (code size, not arithmetic, is what a compiled
    function called once per control tick costs: docs/results/speed)."""
    n = L_pattern.size1()
    L, b = SX.sym("L", L_pattern), SX.sym("b", n)
    return ca.Function(name, [L, b], [_triangular_solves(L, b)], ["L", "b"], ["x"],
                       {"cse": True})
