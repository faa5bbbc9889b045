"""Dynamics terms frozen at a linearisation point (q0, v0), in Pinocchio's conventions.

Whole-body phase (paper eq. 3): a = M^-1 (B tau - n - D v + sum_i J_i^T w_i), with
M = crba (armature included), n = nle (Coriolis/centrifugal + gravity, joint damping D not
included; D is `Robot.damping`), B from the MJCF actuators, J_i the 6D sole-frame Jacobians.
Single-rigid-body phase (eq. 8): total mass, CoM and composite inertia about the CoM, all in
the base frame, and gravity in the base frame.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from cfmpc.lie import quat_matrix
from cfmpc.robot.conventions import StateError

if TYPE_CHECKING:
    from cfmpc.robot.model import Robot

__all__ = ["DynamicsData", "WholeBodyTerms", "SrbTerms", "whole_body_terms", "srb_terms"]


@dataclass(frozen=True, eq=False)
class WholeBodyTerms:
    """M (nv x nv, kg and kg m^2), n (nv, N and N m), B (nv x nu), J_contact side -> 6 x nv.

    J_contact[side] maps v to the sole twist [linear (m/s); angular (rad/s)] in `frame`
    ("local": sole frame, so a wrench w = [f; m] in the sole frame enters as J^T w;
    "local_world_aligned": sole origin, world axes).
    """

    M: NDArray[np.float64]
    n: NDArray[np.float64]
    B: NDArray[np.float64]
    J_contact: Mapping[str, NDArray[np.float64]]
    frame: str


@dataclass(frozen=True, eq=False)
class SrbTerms:
    """Single-rigid-body terms at q0, all in the base frame.

    mass (kg); com_base: CoM minus base origin (m); inertia_com_base: composite rigid-body
    inertia about the CoM (kg m^2, 3 x 3); gravity_base: R^T g (m/s^2).
    """

    mass: float
    com_base: NDArray[np.float64]
    inertia_com_base: NDArray[np.float64]
    gravity_base: NDArray[np.float64]


_FRAMES = {
    "local": pin.ReferenceFrame.LOCAL,
    "local_world_aligned": pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
}
_FRAME_NAMES = {v: k for k, v in _FRAMES.items()}


def _check_state(robot: Robot, x: ArrayLike, n: int, func: str, name: str) -> NDArray[np.float64]:
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (n,):
        raise StateError(f"{func}: {name}: expected shape ({n},), got {a.shape}")
    # one dot product (NaN/inf propagate) instead of np.isfinite; exact check only on failure
    if not math.isfinite(a @ a) and not np.isfinite(a).all():
        raise StateError(f"{func}: {name}: contains NaN or inf")
    return a


def _check_q(robot: Robot, q0: ArrayLike, func: str) -> NDArray[np.float64]:
    q = _check_state(robot, q0, robot.nq, func, "q0")
    quat = q[3:7]
    norm2 = float(quat @ quat)
    if abs(norm2 - 1.0) > 1e-6:
        raise StateError(f"{func}: q0: base quaternion norm^2 is {norm2}, not 1")
    return q


class DynamicsData:
    """A caller's workspace for :func:`whole_body_terms` / :func:`srb_terms` (Pinocchio's Model /
    Data split): the Robot is an immutable model; each user that evaluates it repeatedly (a
    controller, a thread) owns one of these."""

    __slots__ = ("pin_data", "lower")

    def __init__(self, robot: Robot) -> None:
        self.pin_data = robot.pin_model.createData()
        self.lower = np.tri(robot.nv, k=-1, dtype=bool)  # strictly lower triangle of nv x nv


def whole_body_terms(
    robot: Robot, q0: ArrayLike, v0: ArrayLike, frame: str | pin.ReferenceFrame = "local",
    data: DynamicsData | None = None,
) -> WholeBodyTerms:
    """M(q0) (crba with armature, full symmetric), n(q0, v0) (nle), B, 6D sole Jacobians.

    `frame`: "local" (sole frame; default) or "local_world_aligned". `data`: the caller's
    workspace (a new one per call when None); only the outputs are allocated.
    """
    q = _check_q(robot, q0, "whole_body_terms")
    v = _check_state(robot, v0, robot.nv, "whole_body_terms", "v0")
    rf = _FRAMES.get(frame) if isinstance(frame, str) else frame
    if rf not in _FRAME_NAMES:
        raise StateError(f"whole_body_terms: frame: expected one of {list(_FRAMES)}, got {frame!r}")
    ws = data if data is not None else DynamicsData(robot)
    model, data_ = robot.pin_model, ws.pin_data
    pin.crba(model, data_, q)
    mass_matrix = data_.M.copy()  # crba fills the upper triangle; the lower one holds junk
    np.copyto(mass_matrix, data_.M.T, where=ws.lower)
    n = pin.nonLinearEffects(model, data_, q, v).copy()
    pin.computeJointJacobians(model, data_, q)
    jac = {s: pin.getFrameJacobian(model, data_, robot.sole_frame_ids[s], rf) for s in robot.sides}
    return WholeBodyTerms(
        M=mass_matrix, n=n, B=robot.B, J_contact=MappingProxyType(jac), frame=_FRAME_NAMES[rf]
    )


def srb_terms(robot: Robot, q0: ArrayLike, data: DynamicsData | None = None) -> SrbTerms:
    """Total mass, CoM and composite inertia about the CoM in the base frame, R^T g.

    Read from the composite rigid-body inertia of the free-flyer subtree (`data.Ycrb[1]` after
    crba, LOCAL convention), which Pinocchio expresses in the base frame. `data`: the caller's
    workspace (a new one per call when None).
    """
    q = _check_q(robot, q0, "srb_terms")
    ws = data if data is not None else DynamicsData(robot)
    model, data_ = robot.pin_model, ws.pin_data
    pin.crba(model, data_, q)
    y = data_.Ycrb[1]
    g_base = quat_matrix(q[3:7]).T @ robot.gravity
    return SrbTerms(
        mass=float(y.mass),
        com_base=np.array(y.lever),
        inertia_com_base=np.array(y.inertia),
        gravity_base=g_base,
    )
