"""The constant data of one joint of a Pinocchio model, as the symbolic kinematics walks it.

Supported: a free-flyer root (joint 1, child of the universe) and 1-DoF revolute joints
(``JointModelRX/RY/RZ``, ``JointModelRevoluteUnaligned``; an unaligned axis that is +-e_k is
taken as aligned); any other joint type raises :class:`cfmpc.errors.RobotError`.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from cfmpc.errors import RobotError
from cfmpc.kinematics.sx_lie import clean

__all__ = ["Joint"]

_REVOLUTE_ALIGNED = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}
_REVOLUTE_UNALIGNED = "JointModelRevoluteUnaligned"
_FREE_FLYER = "JointModelFreeFlyer"


class Joint:
    """Constant data of joint i: name, parent, placement (R, t in the parent joint's frame),
    kind ("free", "aligned" or "unaligned"), axis (coordinate index and sign, or a unit
    vector), and its indices iq in q and iv in v."""

    __slots__ = ("parent", "R", "t", "R_identity", "kind", "axis", "sign", "iq", "iv", "name")

    def __init__(self, model: pin.Model, i: int) -> None:
        jm = model.joints[i]
        kind = jm.shortname()
        self.name = model.names[i]
        self.parent = int(model.parents[i])
        M = model.jointPlacements[i]
        self.R, self.t = clean(M.rotation), clean(M.translation)
        self.R_identity = bool(np.array_equal(self.R, np.eye(3)))
        self.iq, self.iv = int(jm.idx_q), int(jm.idx_v)
        self.axis: int | np.ndarray | None = None
        self.sign = 1.0
        if i == 1:
            if kind != _FREE_FLYER or self.parent != 0:
                raise RobotError(
                    f"joint 1 ('{self.name}') must be a free flyer attached to the universe, got"
                    f" {kind}: cfmpc.kinematics needs a floating-base robot"
                )
            self.kind = "free"
            return
        if self.parent < 1:
            raise RobotError(f"joint '{self.name}' is attached to the universe, not to the base")
        if kind in _REVOLUTE_ALIGNED:
            self.kind, self.axis = "aligned", _REVOLUTE_ALIGNED[kind]
        elif kind == _REVOLUTE_UNALIGNED:
            a = np.asarray(jm.extract().axis, dtype=float)
            a = a / np.linalg.norm(a)
            k = int(np.argmax(np.abs(a)))
            if abs(abs(a[k]) - 1.0) < 1e-14:  # +-e_k given as an unaligned axis
                self.kind, self.axis, self.sign = "aligned", k, float(np.sign(a[k]))
            else:
                self.kind, self.axis = "unaligned", a
        else:
            raise RobotError(
                f"joint '{self.name}' has unsupported type {kind}: cfmpc.kinematics supports a"
                " free-flyer root and 1-DoF revolute joints (RX, RY, RZ, RevoluteUnaligned)"
            )
