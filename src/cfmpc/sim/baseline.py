"""Simple controllers for tests and baselines (they satisfy :class:`ControllerLike`).

:class:`StandController` holds the standing keyframe with a joint PD plus gravity
compensation: at each tick the generalized gravity g(q) (Pinocchio ``nle`` at v = 0) is split
into minimum-norm sole wrenches w that balance its base rows, J_b^T w = g_b, and the joints get
tau_ff = g_j - J_j^T w. :class:`ZeroTorqueController` applies no torque (the robot collapses).
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from cfmpc.robot import Robot
from cfmpc.sim.types import TickResult

__all__ = ["StandController", "ZeroTorqueController"]


class StandController:
    """Joint PD to ``q_ref`` (rad) with gravity compensation; torques clipped to the limits.

    kp: stiffness (N m/rad); kd: damping (N m s/rad); q_ref: joint targets (nj,), default the
    standing keyframe; gravity_compensation: add the static feed-forward tau_ff (N m).
    """

    def __init__(
        self,
        robot: Robot,
        kp: float = 300.0,
        kd: float = 8.0,
        q_ref: NDArray[np.float64] | None = None,
        gravity_compensation: bool = True,
    ) -> None:
        self.robot = robot
        self.kp = float(kp)
        self.kd = float(kd)
        self.q_ref = np.array(robot.q_stand[7:] if q_ref is None else q_ref, dtype=float)
        self.gravity_compensation = gravity_compensation
        self._v0 = np.zeros(robot.nv)
        self._ws = robot.dynamics_data()

    def reset(self, t: float, q: np.ndarray, v: np.ndarray) -> None:
        """Nothing to prepare (t in s)."""

    def feedforward(self, q: np.ndarray) -> NDArray[np.float64]:
        """Gravity-compensating joint torques at q (N m), both feet sharing the load."""
        r = self.robot
        wb = r.whole_body_terms(q, self._v0, data=self._ws)
        jt = np.hstack([wb.J_contact[s].T for s in r.sides])  # nv x 12
        w = np.linalg.lstsq(jt[:6], wb.n[:6], rcond=None)[0]
        return wb.n[6:] - jt[6:] @ w

    def step(self, t: float, q: np.ndarray, v: np.ndarray) -> TickResult:
        """PD + feed-forward torques for the state (q, v) at time t (s)."""
        t0 = time.perf_counter()
        r = self.robot
        tau = self.kp * (self.q_ref - q[7:]) - self.kd * v[6:]
        t1 = time.perf_counter()
        if self.gravity_compensation:
            tau = tau + self.feedforward(q)
        tau = np.clip(tau, r.tau_min, r.tau_max)
        t2 = time.perf_counter()
        return TickResult(
            tau=tau,
            solve_s=t2 - t0,
            timing={"pd": t1 - t0, "gravity": t2 - t1},
        )


class ZeroTorqueController:
    """Applies zero joint torque every tick (the robot collapses)."""

    def __init__(self, robot: Robot) -> None:
        self.nj = robot.nj

    def reset(self, t: float, q: np.ndarray, v: np.ndarray) -> None:
        """Nothing to prepare (t in s)."""

    def step(self, t: float, q: np.ndarray, v: np.ndarray) -> TickResult:
        """Zero torques (N m)."""
        return TickResult(tau=np.zeros(self.nj), solve_s=0.0)
