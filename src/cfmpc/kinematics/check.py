"""The symbolic kinematics checked against Pinocchio over random states (``cfmpc
check-robot``'s kinematics check and the tests)."""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from cfmpc.kinematics.symbolic import BASE_QUANTITIES, SIDE_QUANTITIES, SymbolicKinematics
from cfmpc.lie import difference, integrate

__all__ = ["random_state", "errors_vs_pinocchio", "max_error_vs_pinocchio"]

SX = ca.SX


def random_state(
    kin: SymbolicKinematics, rng: np.random.Generator, rot_scale: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random (q0, dq, v): unit quaternion, joints in limits, |dtheta_i| <= rot_scale (rad)."""
    m = kin.model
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
            rng.uniform(-0.3, 0.3, kin.nj),
        ]
    )
    return q0, dq, rng.uniform(-2.0, 2.0, kin.nv)


def errors_vs_pinocchio(kin: SymbolicKinematics, n_samples: int = 20, seed: int = 0
                        ) -> dict[str, float]:
    """Worst absolute disagreement of every quantity with Pinocchio over random states.

    Keys: every quantity name, plus ``sole_jacobian`` (d sole_velocity / dv vs
    getFrameJacobian LOCAL_WORLD_ALIGNED), ``integrate`` (vs pinocchio.exp3 / Quaternion)
    and ``difference`` (round trip). Angles are compared modulo 2 pi.
    """
    m = kin.model
    data = m.createData()
    rng = np.random.default_rng(seed)
    err: dict[str, float] = {k: 0.0 for k in (*BASE_QUANTITIES, *SIDE_QUANTITIES)}
    err.update(sole_jacobian=0.0, integrate=0.0, difference=0.0)
    jac = _jacobian_function(kin)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    # rotation scales: exactly 0, inside the Taylor branch, at its edge, then large
    scales = [0.0, 1e-6, 1e-3, 2e-2] + [1.0] * max(0, n_samples - 4)
    for k in range(n_samples):
        q0, dq, v = random_state(kin, rng, rot_scale=scales[k] if k < len(scales) else 1.0)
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
        got = kin.evaluate(q0, dq, v)
        J = jac.call([dq, v, q0])  # a list even for one side
        base = data.oMi[1]
        _upd(err, "base_position", np.abs(got["base_position"] - base.translation).max())
        _upd(err, "base_rotation", np.abs(got["base_rotation"] - base.rotation).max())
        for si, s in enumerate(kin.sides):
            fid, hid = kin.sole_frame_ids[s], kin.hip_frame_ids[s]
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


def _jacobian_function(kin: SymbolicKinematics) -> ca.Function:
    dq, v, q0 = SX.sym("dq", kin.nv), SX.sym("v", kin.nv), SX.sym("q0", kin.nq)
    outs = [ca.jacobian(kin.sole_velocity(dq, v, q0, s), v) for s in kin.sides]
    return ca.Function("sole_jacobians", [dq, v, q0], outs)


def _upd(err: dict[str, float], key: str, value: float) -> None:
    err[key] = max(err[key], float(value))


def max_error_vs_pinocchio(robot: Any, n_samples: int = 20, seed: int = 0) -> dict[str, float]:
    """Worst disagreement of every kinematic quantity with Pinocchio over random states.

    `robot` is a `cfmpc.robot.Robot`; see :func:`errors_vs_pinocchio` for the keys.
    Values are absolute errors in m, rad, m/s or rad/s.
    """
    return errors_vs_pinocchio(SymbolicKinematics.from_robot(robot), n_samples, seed)
