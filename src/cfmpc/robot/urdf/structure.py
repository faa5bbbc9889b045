"""The reduced model (kept joints only) and its two legs."""

from __future__ import annotations

import fnmatch
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from cfmpc.errors import RobotError
from cfmpc.robot.urdf.common import ImportOptions, urdf_error
from cfmpc.robot.urdf.parse import UrdfData

__all__ = ["reduce_model", "leg_chains", "joint_axis"]


def match(name: str, patterns: Sequence[str]) -> bool:
    """Whether a joint name matches one of the shell-style patterns."""
    return any(fnmatch.fnmatchcase(name, p) for p in patterns)


def reduce_model(opts: ImportOptions, urdf: UrdfData) -> tuple[pin.Model, tuple[str, ...]]:
    """The Pinocchio model of the kept joints (the others locked at their nominal value, 0
    clamped into their range, their bodies' inertia merged into the parent) and the locked
    joints' names."""
    try:
        full = pin.buildModelFromXML(urdf.xml_text, pin.JointModelFreeFlyer())
    except Exception as exc:  # Pinocchio raises ValueError/RuntimeError with its own message
        raise urdf_error(opts.urdf, "Pinocchio", " ".join(str(exc).split())) from None
    if isinstance(full, tuple):
        full = full[0]
    names = list(full.names)[2:]
    if opts.keep:
        kept = [n for n in names if match(n, opts.keep)]
    else:
        kept = [n for n in names if not match(n, opts.lock)]
    for n in names:
        if opts.keep and opts.lock and match(n, opts.keep) and match(n, opts.lock):
            raise urdf_error(opts.urdf, f"joint {n!r}", "matches both --keep and --lock")
    for pattern in opts.keep:
        if not any(fnmatch.fnmatchcase(n, pattern) for n in names):
            raise urdf_error(opts.urdf, f"--keep {pattern!r}", "matches no joint")
    for pattern in opts.lock:
        if not any(fnmatch.fnmatchcase(n, pattern) for n in names):
            raise urdf_error(opts.urdf, f"--lock {pattern!r}", "matches no joint")
    locked = [n for n in names if n not in kept]
    q_ref = pin.neutral(full)
    for n in locked:
        j = full.getJointId(n)
        iq, nq = full.idx_qs[j], full.nqs[j]
        if nq == 1:
            lo, hi = full.lowerPositionLimit[iq], full.upperPositionLimit[iq]
            q_ref[iq] = min(max(0.0, lo), hi) if lo <= hi else 0.0
    for n in kept:
        j = full.getJointId(n)
        if full.nqs[j] != 1 or full.nvs[j] != 1 or "Prismatic" in full.joints[j].shortname():
            raise urdf_error(opts.urdf, f"joint {n!r}", "kept joints must be revolute with limits")
    lock_ids = [full.getJointId(n) for n in locked]
    reduced = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full.copy()
    if isinstance(reduced, tuple):
        reduced = reduced[0]
    return reduced, tuple(locked)


def leg_chains(path: Path, model: pin.Model) -> dict[str, list[int]]:
    """The two serial chains of kept joints from the base (joint indices, base first) by side:
    the one ending at positive y is the left leg."""
    children: dict[int, list[int]] = {j: [] for j in range(model.njoints)}
    for j in range(2, model.njoints):
        children[int(model.parents[j])].append(j)
    chains: list[list[int]] = []
    for start in children[1]:
        chain = [start]
        while children[chain[-1]]:
            if len(children[chain[-1]]) != 1:
                raise urdf_error(path, f"joint {model.names[chain[-1]]!r}", "a kept leg branches")
            chain.append(children[chain[-1]][0])
        chains.append(chain)
    if len(chains) != 2:
        raise urdf_error(
            path,
            "kept joints",
            f"expected two legs from the base, got {len(chains)} chains: "
            f"{[[model.names[j] for j in c] for c in chains]}",
        )
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    ys = [float(data.oMi[c[-1]].translation[1]) for c in chains]
    if ys[0] * ys[1] >= 0:
        raise urdf_error(
            path,
            "kept joints",
            f"the two chains end at y = {ys[0]:.3f} and {ys[1]:.3f} m: expected one leg on "
            "each side of the base",
        )
    left, right = (chains[0], chains[1]) if ys[0] > ys[1] else (chains[1], chains[0])
    return {"left": left, "right": right}


def joint_axis(model: pin.Model, j: int) -> NDArray[np.float64]:
    """The unit rotation axis of revolute joint j in its own frame."""
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    s = np.asarray(data.joints[j].S).reshape(6)
    axis = s[3:6]
    if np.linalg.norm(s[0:3]) > 1e-12 or abs(np.linalg.norm(axis) - 1.0) > 1e-9:
        raise RobotError(f"joint {model.names[j]!r}: not a revolute joint")
    return axis
