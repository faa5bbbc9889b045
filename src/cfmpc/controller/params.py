"""Per-tick stage parameters: the linearization point and the fixed dynamics terms.

WB / transition nodes: q0 and eq. (3) at (q0, v0): A = M^-1 [B, J_l^T, J_r^T],
a0 = -M^-1 (n + D v0), the LOCAL sole Jacobians J_c (layout ``cfmpc.ocp.cascade.
wb_param_layout``). SRB / terminal nodes: q0, mass, I(q0)^-1, p_c(q0) (eq. 8).
One pass of Pinocchio (CRBA, NLE, joint Jacobians) on this object's own data serves both.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from cfmpc.robot import Robot

__all__ = ["Linearization"]

SIDES = ("left", "right")
_LOCAL = pin.ReferenceFrame.LOCAL


class Linearization:
    """Computes the stage parameters of a tick; keeps the sole Jacobians (``jc``) and the
    sole rotations (``sole_rot``, world from sole) at q0 of the last :meth:`update`."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self._model = robot.pin_model
        self._data = self._model.createData()
        self._ids = [robot.sole_frame_ids[s] for s in SIDES]
        self._lower = np.tril(np.ones((robot.nv, robot.nv), dtype=bool), -1)
        self._rhs = np.zeros((robot.nv, robot.B.shape[1] + 12 + 1))
        self._rhs[:, : robot.B.shape[1]] = robot.B
        self.jc: list[np.ndarray] = []
        self.sole_rot: list[np.ndarray] = []
        self._ws = robot.dynamics_data()  # for the occasional terms outside update()

    def update(self, q0: np.ndarray, v0: np.ndarray, srb: bool = True
               ) -> tuple[np.ndarray, np.ndarray | None]:
        """(p of the WB / transition nodes, p of the SRB / terminal nodes or None)."""
        model, data, r = self._model, self._data, self.robot
        pin.crba(model, data, q0)
        M = data.M  # crba fills the upper triangle
        M[self._lower] = M.T[self._lower]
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
        sol = np.linalg.solve(M, rhs)
        wb = np.concatenate([q0, sol[:, :-1].ravel(order="F"), -sol[:, -1],
                             jl.ravel(order="F"), jr.ravel(order="F")])
        if not srb:
            return wb, None
        y = data.Ycrb[1]  # composite inertia of the free-flyer subtree, base frame
        inv = np.linalg.inv(y.inertia)
        return wb, np.concatenate([q0, [y.mass], inv.ravel(order="F"), y.lever])

    def wb_params(self, q0: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """p of the WB and transition nodes; keeps the sole Jacobians in ``jc``."""
        return self.update(q0, v0, srb=False)[0]

    def srb_params(self, q0: np.ndarray) -> np.ndarray:
        """p of the SRB and terminal nodes: q0, mass (kg), I(q0)^-1, p_c(q0) (m)."""
        t = self.robot.srb_terms(q0, self._ws)
        inv = np.linalg.inv(t.inertia_com_base)
        return np.concatenate([q0, [t.mass], inv.ravel(order="F"), t.com_base])

    def wb_acceleration(self, q0: np.ndarray, v0: np.ndarray, tau: np.ndarray,
                        wrench: np.ndarray) -> np.ndarray:
        """a of eq. (3) at (q0, v0) for joint torques tau (N m) and the 12 contact wrenches
        (left, right; sole frames; N, N m) (m/s^2, rad/s^2)."""
        r = self.robot
        t = r.whole_body_terms(q0, v0, data=self._ws)
        rhs = (t.B @ tau + t.J_contact["left"].T @ wrench[:6]
               + t.J_contact["right"].T @ wrench[6:] - t.n - r.damping * v0)
        return np.linalg.solve(t.M, rhs)
