"""Per-tick stage parameters: the linearization point and the fixed dynamics terms.

WB / transition nodes: q0 and eq. (3) at (q0, v0): A = M^-1 [B, J_l^T, J_r^T],
a0 = -M^-1 (n + D v0), the LOCAL sole Jacobians J_c, contact (layout ``cfmpc.ocp.cascade.
wb_param_layout``). SRB / terminal nodes: q0, mass, I(q0)^-1, p_c(q0) (eq. 8), contact. The
contact entries are 1.0 here; the term writer sets each node's.
:meth:`Linearization.update` computes them with Pinocchio (CRBA, NLE, joint Jacobians; the
reference), :meth:`Linearization.update_bound` (the controller's tick) with one compiled
function of :class:`cfmpc.rigid_body.RigidBodyDynamics` (the same terms to round-off).
"""

from __future__ import annotations

import os

import casadi as ca
import numpy as np
import pinocchio as pin

from cfmpc.errors import CfmpcError
from cfmpc.kinematics import SymbolicKinematics
from cfmpc.rigid_body import RigidBodyDynamics, cholesky_factor, column_solve_function
from cfmpc.robot import SIDES, Robot
from cfmpc.solver.compiled import CompiledFunction
from cfmpc.solver.program import Call

__all__ = ["Linearization"]

_LOCAL = pin.ReferenceFrame.LOCAL


def _inv3(a: np.ndarray) -> np.ndarray:
    """Inverse of a 3 x 3 matrix (adjugate / determinant)."""
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = a.tolist()
    adj = np.array([[b1 * c2 - b2 * c1, a2 * c1 - a1 * c2, a1 * b2 - a2 * b1],
                    [b2 * c0 - b0 * c2, a0 * c2 - a2 * c0, a2 * b0 - a0 * b2],
                    [b0 * c1 - b1 * c0, a1 * c0 - a0 * c1, a0 * b1 - a1 * b0]])
    return adj / (a0 * adj[0, 0] + a1 * adj[1, 0] + a2 * adj[2, 0])


class Linearization:
    """Computes the stage parameters of a tick; keeps the sole Jacobians (``jc``) and the
    sole rotations (``sole_rot``, world from sole) at q0 of the last :meth:`update`."""

    def __init__(self, robot: Robot, *, kin: SymbolicKinematics | None = None,
                 cache_dir: str | os.PathLike[str] | None = None) -> None:
        self.robot = robot
        self._kin = kin
        self._cache_dir = cache_dir
        self._compiled: CompiledFunction | None = None  # built and bound by bind()
        self._model = robot.pin_model
        self._data = self._model.createData()
        self._ids = [robot.sole_frame_ids[s] for s in SIDES]
        self._rhs = np.zeros((robot.nv, robot.B.shape[1] + 12 + 1))
        self._rhs[:, : robot.B.shape[1]] = robot.B
        self._sol = np.empty_like(self._rhs)
        nq, nv = robot.nq, robot.nv
        self._sizes = (nq + nv * (self._rhs.shape[1] - 1) + nv + 12 * nv + 2, nq + 15)
        self.jc: list[np.ndarray] = []
        self.sole_rot: list[np.ndarray] = []
        self._ws = robot.dynamics_data()  # for the occasional terms outside update()

    def update(self, q0: np.ndarray, v0: np.ndarray, srb: bool = True
               ) -> tuple[np.ndarray, np.ndarray | None]:
        """(p of the WB / transition nodes, p of the SRB / terminal nodes or None), fresh
        arrays."""
        wb = np.empty(self._sizes[0])
        out = np.empty(self._sizes[1]) if srb else None
        self._compute(q0, v0, self._views(wb, out))
        return wb, out

    def bind(self, wb_out: np.ndarray, srb_out: np.ndarray | None = None) -> None:
        """Make :meth:`update_bound` write the WB (and SRB) parameters into these arrays
        (float64, of the layouts' sizes), e.g. the term writer's input buffers."""
        for name, a, size in (("wb", wb_out, self._sizes[0]), ("srb", srb_out, self._sizes[1])):
            if a is not None and (a.shape != (size,) or a.dtype != np.float64
                                  or not a.flags.c_contiguous):
                raise CfmpcError(f"Linearization.bind: {name}_out must be a C-contiguous "
                                 f"float64 array of shape ({size},), got {a.dtype} {a.shape}")
        if self._compiled is None:
            self._compiled = self._build()
        nv = self.robot.nv
        self._jc_buf = [np.zeros((6, nv)), np.zeros((6, nv))]
        self._rot_buf = [np.eye(3), np.eye(3)]
        srb = srb_out if srb_out is not None else np.zeros(self._sizes[1])
        self._compiled.bind([wb_out, srb, *self._jc_buf, *self._rot_buf])
        self.jc, self.sole_rot = self._jc_buf, self._rot_buf

    @property
    def inputs(self) -> tuple[np.ndarray, np.ndarray]:
        """The (q0, v0) buffers the compiled function reads (:meth:`bind` first): a tick
        program's producer writes them in place."""
        if self._compiled is None:
            raise CfmpcError("Linearization.inputs before bind")
        q0, v0 = self._compiled.inputs
        return q0, v0

    def program_step(self) -> Call:
        """:meth:`update_bound`'s evaluation as a tick program step (cfmpc.solver.program),
        on :attr:`inputs`, into the bound arrays and :attr:`jc` / :attr:`sole_rot`."""
        if self._compiled is None:
            raise CfmpcError("Linearization.program_step before bind")
        return Call(self._compiled, "linearization")

    def update_bound(self, q0: np.ndarray, v0: np.ndarray) -> None:
        """The parameters of :meth:`update`, from the compiled rigid-body function, into the
        bound arrays (:meth:`bind`); ``jc`` and ``sole_rot`` are then this object's buffers
        (overwritten by the next call)."""
        if self._compiled is None:
            raise CfmpcError("Linearization.update_bound before bind")
        self._compiled.load_inputs((q0, v0))
        self._compiled.run_bound()
        self.jc, self.sole_rot = self._jc_buf, self._rot_buf

    def _build(self) -> CompiledFunction:
        """The compiled (q0, v0) -> (wb p, srb p, J_l, J_r, R_l, R_r) of update_bound.

        The rigid-body terms and the Cholesky factor of M are one SX function; the solves
        M^-1 [B, J_l^T, J_r^T, n + D v0] are one column's solve mapped over the columns, so
        the generated code loops over them instead of spelling each out (half the function's
        code, which is what it costs once per tick: docs/results/speed)."""
        r = self.robot
        kin = self._kin if self._kin is not None else SymbolicKinematics.from_robot(r)
        rb = RigidBodyDynamics(kin)
        q0, v0 = ca.SX.sym("q0", r.nq), ca.SX.sym("v0", r.nv)
        t = rb.terms(q0, v0)
        jac = [rb.frame_jacobian_local(q0, fid) for fid in self._ids]
        rot = [rb.frame_rotation(q0, fid) for fid in self._ids]
        rhs = ca.densify(ca.horzcat(ca.DM(r.B), jac[0].T, jac[1].T,
                                    t["n"] + ca.DM(r.damping) * v0))
        L = cholesky_factor(t["M"])
        ones = ca.DM.ones(2)
        srb = ca.vertcat(q0, t["mass"], ca.vec(ca.inv_minor(t["inertia_com"])), t["com"], ones)
        pieces = [L, rhs, ca.densify(ca.vertcat(ca.vec(jac[0]), ca.vec(jac[1]))),
                  *(ca.densify(o) for o in (srb, *(ca.vec(j.T) for j in jac),
                                            *(ca.vec(R.T) for R in rot)))]
        terms = ca.Function("cfmpc_linearization_terms", [q0, v0], pieces, {"cse": True})
        solve = column_solve_function(L.sparsity(), "cfmpc_linearization_solve")
        mq, mv = ca.MX.sym("q0", r.nq), ca.MX.sym("v0", r.nv)
        m_L, m_rhs, m_jac, *rest = terms(mq, mv)
        sol = solve.map(rhs.shape[1])(m_L, m_rhs)  # (nv, columns): one loop in C
        wb = ca.vertcat(mq, ca.vec(sol[:, :-1]), -sol[:, -1], m_jac, ones)
        fn = ca.Function("cfmpc_linearization", [mq, mv], [wb, *rest], ["q0", "v0"],
                         ["wb", "srb", "jl", "jr", "rl", "rr"])
        shapes = [(self._sizes[0],), (self._sizes[1],), (6, r.nv), (6, r.nv), (3, 3), (3, 3)]
        return CompiledFunction(fn, [(r.nq,), (r.nv,)], shapes, self._cache_dir)

    def _views(self, wb: np.ndarray, srb: np.ndarray | None) -> tuple:
        """Views of the parameter vectors' blocks: wb [q0, A (columns), -a0, J_l, J_r (column
        order), contact]; srb [q0, mass, I^-1 (column order), p_c, contact] or None."""
        nq, nv = self.robot.nq, self.robot.nv
        ncol = self._rhs.shape[1] - 1
        k = nq + ncol * nv
        wbv = (wb, wb[:nq], wb[nq:k].reshape(ncol, nv), wb[k:k + nv],
               wb[k + nv:k + 7 * nv].reshape(nv, 6), wb[k + 7 * nv:k + 13 * nv].reshape(nv, 6),
               wb[-2:])
        if srb is None:
            return wbv, None
        return wbv, (srb, srb[:nq], srb[nq:nq + 1], srb[nq + 1:nq + 10].reshape(3, 3),
                     srb[nq + 10:nq + 13], srb[nq + 13:])

    def _compute(self, q0: np.ndarray, v0: np.ndarray, views: tuple) -> None:
        model, data, r = self._model, self._data, self.robot
        pin.crba(model, data, q0)  # fills M's upper triangle, which the Cholesky reads
        n = pin.nonLinearEffects(model, data, q0, v0)
        pin.computeJointJacobians(model, data, q0)
        jl, jr = (pin.getFrameJacobian(model, data, fid, _LOCAL) for fid in self._ids)
        self.jc = [jl, jr]
        self.sole_rot = [pin.updateFramePlacement(model, data, fid).rotation.copy()
                         for fid in self._ids]
        nu = r.B.shape[1]
        rhs = self._rhs
        rhs[:, nu:nu + 6] = jl.T
        rhs[:, nu + 6:nu + 12] = jr.T
        rhs[:, -1] = n + r.damping * v0
        pin.cholesky.decompose(model, data)
        sol = np.matmul(pin.cholesky.computeMinv(model, data), rhs, out=self._sol)
        (_, wq, wa, wa0, wjl, wjr, wc), srb = views
        wq[:] = q0
        wa[:] = sol[:, :-1].T
        np.negative(sol[:, -1], out=wa0)
        wjl[:] = jl.T
        wjr[:] = jr.T
        wc[:] = 1.0  # contact; the writer sets each node's
        if srb is None:
            return
        _, sq, sm, sinv, sp, sc = srb
        y = data.Ycrb[1]  # composite inertia of the free-flyer subtree, base frame
        sq[:] = q0
        sm[0] = y.mass
        sinv[:] = _inv3(y.inertia).T
        sp[:] = y.lever
        sc[:] = 1.0  # contact; the writer sets each node's

    def wb_params(self, q0: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """p of the WB and transition nodes; keeps the sole Jacobians in ``jc``."""
        return self.update(q0, v0, srb=False)[0]

    def srb_params(self, q0: np.ndarray) -> np.ndarray:
        """p of the SRB and terminal nodes: q0, mass (kg), I(q0)^-1, p_c(q0) (m), contact
        (both feet: 1.0)."""
        t = self.robot.srb_terms(q0, self._ws)
        inv = _inv3(t.inertia_com_base)
        return np.concatenate([q0, [t.mass], inv.ravel(order="F"), t.com_base, [1.0, 1.0]])

    def wb_acceleration(self, q0: np.ndarray, v0: np.ndarray, tau: np.ndarray,
                        wrench: np.ndarray) -> np.ndarray:
        """a of eq. (3) at (q0, v0) for joint torques tau (N m) and the 12 contact wrenches
        (left, right; sole frames; N, N m) (m/s^2, rad/s^2)."""
        r = self.robot
        t = r.whole_body_terms(q0, v0, data=self._ws)
        rhs = (t.B @ tau + t.J_contact["left"].T @ wrench[:6]
               + t.J_contact["right"].T @ wrench[6:] - t.n - r.damping * v0)
        return np.linalg.solve(t.M, rhs)
