"""Per-tick stage parameters: the linearization point and the fixed dynamics terms.

WB / transition nodes: q0 and eq. (3) at (q0, v0): A = M^-1 [B, J_l^T, J_r^T],
a0 = -M^-1 (n + D v0), the LOCAL sole Jacobians J_c (layout ``cfmpc.ocp.cascade.
wb_param_layout``). SRB / terminal nodes: q0, mass, I(q0)^-1, p_c(q0) (eq. 8).
"""

from __future__ import annotations

import numpy as np

from cfmpc.robot import Robot

__all__ = ["Linearization"]


class Linearization:
    """Computes the stage parameters of a tick (Pinocchio CRBA, NLE, sole Jacobians)."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.jc: list[np.ndarray] = []

    def wb_params(self, q0: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """p of the WB and transition nodes; keeps the sole Jacobians in ``jc``."""
        r = self.robot
        t = r.whole_body_terms(q0, v0)
        jl, jr = t.J_contact["left"], t.J_contact["right"]
        self.jc = [jl, jr]
        rhs = np.concatenate([t.B, jl.T, jr.T, (t.n + r.damping * v0)[:, None]], axis=1)
        sol = np.linalg.solve(t.M, rhs)
        return np.concatenate([q0, sol[:, :-1].ravel(order="F"), -sol[:, -1],
                               jl.ravel(order="F"), jr.ravel(order="F")])

    def wb_acceleration(self, q0: np.ndarray, v0: np.ndarray, tau: np.ndarray,
                        wrench: np.ndarray) -> np.ndarray:
        """a of eq. (3) at (q0, v0) for joint torques tau (N m) and the 12 contact wrenches
        (left, right; sole frames; N, N m) (m/s^2, rad/s^2)."""
        r = self.robot
        t = r.whole_body_terms(q0, v0)
        rhs = (t.B @ tau + t.J_contact["left"].T @ wrench[:6]
               + t.J_contact["right"].T @ wrench[6:] - t.n - r.damping * v0)
        return np.linalg.solve(t.M, rhs)

    def srb_params(self, q0: np.ndarray) -> np.ndarray:
        """p of the SRB and terminal nodes: q0, mass (kg), I(q0)^-1, p_c(q0) (m)."""
        t = self.robot.srb_terms(q0)
        inv = np.linalg.inv(t.inertia_com_base)
        return np.concatenate([q0, [t.mass], inv.ravel(order="F"), t.com_base])
