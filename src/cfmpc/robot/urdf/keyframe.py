"""The standing keyframe: base upright, soles flat on z = 0, knees bent, CoM over the soles."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from cfmpc.robot.description import SIDES
from cfmpc.robot.urdf.common import urdf_error
from cfmpc.robot.urdf.structure import joint_axis

__all__ = ["solve_stance", "hip_sites"]

SOLVE_TOL = 1e-12


def knee_index(path: Path, model: pin.Model, chain: list[int]) -> int:
    """The knee: the chain joint whose axis is along y with the largest upper limit travel."""
    best, best_span = -1, -1.0
    for j in chain[1:-1]:
        ax = joint_axis(model, j)
        if abs(ax[1]) > 0.9:
            iq = model.idx_qs[j]
            lo, hi = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
            span = max(hi, -lo)
            if abs(lo) < 0.2 or abs(hi) < 0.2:  # knees bend one way only
                span += 10.0
            if span > best_span:
                best, best_span = j, span
    if best < 0:
        raise urdf_error(path, "legs", "no knee (a pitch joint between hip and ankle) found")
    return best


def solve_stance(
    path: Path,
    model: pin.Model,
    legs: dict[str, list[int]],
    soles: dict[str, pin.SE3],
    knee_bend: float,
    spread: float,
) -> NDArray[np.float64]:
    """Pinocchio q with both soles flat on z = 0, knees at knee_bend, CoM over the soles."""
    data = model.createData()
    q0 = pin.neutral(model)
    pin.forwardKinematics(model, data, q0)
    y_target = {}
    for s in SIDES:
        y = float((data.oMi[legs[s][-1]] * soles[s]).translation[1])
        y_target[s] = y + math.copysign(spread, y)
    knees = {s: knee_index(path, model, legs[s]) for s in SIDES}
    sign = {}
    for s in SIDES:
        iq = model.idx_qs[knees[s]]
        sign[s] = 1.0 if model.upperPositionLimit[iq] > -model.lowerPositionLimit[iq] else -1.0
    leg_q = np.array([model.idx_qs[j] for s in SIDES for j in legs[s]])

    # unknowns: base height h, sole x (shared), 12 leg joints
    def q_of(x: NDArray[np.float64]) -> NDArray[np.float64]:
        q = q0.copy()
        q[2] = x[0]
        q[leg_q] = x[2:]
        return q

    def residual(x: NDArray[np.float64]) -> NDArray[np.float64]:
        q = q_of(x)
        pin.forwardKinematics(model, data, q)
        res = []
        for s in SIDES:
            m = data.oMi[legs[s][-1]] * soles[s]
            res.append(m.translation - np.array([x[1], y_target[s], 0.0]))
            res.append(pin.log3(m.rotation))
        bend = sum(sign[s] * q[model.idx_qs[knees[s]]] for s in SIDES) / 2
        res.append([bend - knee_bend])
        com = pin.centerOfMass(model, data, q)
        res.append([com[0] - x[1]])
        return np.concatenate([np.ravel(r) for r in res])

    x = np.zeros(2 + len(leg_q))
    pin.forwardKinematics(model, data, q0)
    x[0] = -min(float((data.oMi[legs[s][-1]] * soles[s]).translation[2]) for s in SIDES)
    for s in SIDES:  # start from a bent-knee guess: hip and ankle pitch share the knee angle
        iq = model.idx_qs[knees[s]]
        x[2 + list(leg_q).index(iq)] = sign[s] * knee_bend
    for _ in range(100):
        r = residual(x)
        if np.max(np.abs(r)) < SOLVE_TOL:
            break
        jac = np.empty((r.size, x.size))
        eps = 1e-7
        for i in range(x.size):
            dx = np.zeros(x.size)
            dx[i] = eps
            jac[:, i] = (residual(x + dx) - residual(x - dx)) / (2 * eps)
        step = np.linalg.lstsq(jac, -r, rcond=None)[0]
        x = x + step
    r = residual(x)
    if np.max(np.abs(r)) > 1e-10:
        raise urdf_error(path, "standing keyframe", f"not found (residual {np.max(np.abs(r)):.1e})")
    q = q_of(x)
    for j in range(2, model.njoints):
        iq = model.idx_qs[j]
        if not model.lowerPositionLimit[iq] <= q[iq] <= model.upperPositionLimit[iq]:
            raise urdf_error(
                path,
                "standing keyframe",
                f"joint {model.names[j]!r} = {q[iq]:.3f} rad is out of range (try another "
                "--knee-bend)",
            )
    return q


def hip_sites(model: pin.Model, legs: dict[str, list[int]], soles: dict[str, pin.SE3],
              q_stand: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
    """Hip sites in the base frame: above each standing sole (``soles``: in the foot body's
    frame), at the height of the leg's first joint."""
    data = model.createData()
    pin.forwardKinematics(model, data, q_stand)
    base_m = data.oMi[1]
    hips: dict[str, NDArray[np.float64]] = {}
    for s in SIDES:
        sole_w = data.oMi[legs[s][-1]] * soles[s]
        first = base_m.inverse() * data.oMi[legs[s][0]]
        hip_b = base_m.inverse().act(sole_w.translation)
        hips[s] = np.array([hip_b[0], hip_b[1], first.translation[2]])
    return hips
