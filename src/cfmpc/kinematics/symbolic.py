"""The symbolic kinematics of a floating-base biped: :class:`SymbolicKinematics`.

Conventions (local coordinates, base, world, foot angles): :mod:`cfmpc.kinematics`.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from cfmpc.errors import ProblemError, RobotError
from cfmpc.kinematics.graphs import PoseGraph, VelocityGraph
from cfmpc.kinematics.joints import Joint
from cfmpc.kinematics.sx_lie import clean
from cfmpc.robot.description import SIDES

__all__ = ["BASE_QUANTITIES", "SIDE_QUANTITIES", "SymbolicKinematics"]

#: Quantities of the whole robot: name -> (needs v, shape).
BASE_QUANTITIES: dict[str, tuple[bool, tuple[int, int]]] = {
    "base_position": (False, (3, 1)),
    "base_rotation": (False, (3, 3)),
}
#: Quantities per side: name -> (needs v, shape).
SIDE_QUANTITIES: dict[str, tuple[bool, tuple[int, int]]] = {
    "sole_position": (False, (3, 1)),
    "sole_rotation": (False, (3, 3)),
    "foot_height": (False, (1, 1)),
    "foot_roll": (False, (1, 1)),
    "foot_pitch": (False, (1, 1)),
    "foot_yaw": (False, (1, 1)),
    "foot_hip_y_distance": (False, (1, 1)),
    "sole_position_body": (False, (3, 1)),
    "hip_position": (False, (3, 1)),
    "foot_velocity": (True, (3, 1)),
    "sole_velocity": (True, (6, 1)),
}

_CACHE_SIZE = 32

SX = ca.SX


def _key(*xs: SX) -> tuple[int, ...]:
    return tuple(x[i].element_hash() for x in xs for i in range(x.numel()))


class SymbolicKinematics:
    """CasADi SX forward kinematics of a floating-base biped in local coordinates (dq, v; q0).

    Expression methods take CasADi symbols of the caller's own layout (``dq``: nv, ``v``: nv,
    ``q0``: nq parameter) and return SX expressions; the graph for one (dq, q0) pair is built
    once and shared by all quantities and sides (cache keyed on the symbols' node identity).
    MX arguments are routed through a compiled `casadi.Function`. Units: m, rad, m/s, rad/s.
    """

    def __init__(
        self,
        model: pin.Model,
        sole_frames: Mapping[str, str | int],
        hip_frames: Mapping[str, str | int],
        sides: Sequence[str] = SIDES,
    ) -> None:
        if model.njoints < 2:
            raise RobotError("the Pinocchio model has no joints: need a free-flyer root")
        self._joints: dict[int, Joint] = {i: Joint(model, i) for i in range(1, model.njoints)}
        if model.nq != model.nv + 1:
            raise RobotError(f"expected nq = nv + 1, got nq = {model.nq}, nv = {model.nv}")
        #: The Pinocchio model the expressions are built from.
        self.model = model
        self.nq, self.nv = int(model.nq), int(model.nv)
        self.nj = self.nv - 6
        self.sides: tuple[str, ...] = tuple(sides)
        for what, frames in (("sole_frames", sole_frames), ("hip_frames", hip_frames)):
            missing = [s for s in self.sides if s not in frames]
            if missing:
                raise RobotError(f"{what} names no frame for side(s) {missing}")
        self._frames: dict[int, tuple[int, np.ndarray, np.ndarray]] = {}
        #: Pinocchio frame indices per side.
        self.sole_frame_ids = {s: self.frame_id(sole_frames[s]) for s in self.sides}
        self.hip_frame_ids = {s: self.frame_id(hip_frames[s]) for s in self.sides}
        #: Frame names per side (from the model).
        self.sole_frames = {s: model.frames[i].name for s, i in self.sole_frame_ids.items()}
        self.hip_frames = {s: model.frames[i].name for s, i in self.hip_frame_ids.items()}
        self._pose_cache: OrderedDict[tuple[int, ...], PoseGraph] = OrderedDict()
        self._vel_cache: OrderedDict[tuple[int, ...], VelocityGraph] = OrderedDict()
        self._functions: dict[Any, ca.Function] = {}

    @classmethod
    def from_robot(cls, robot: Any) -> SymbolicKinematics:
        """Build from a `cfmpc.robot.Robot`: its Pinocchio model, sides, sole and hip frames."""
        return cls(
            robot.pin_model,
            sole_frames=dict(robot.sole_frame_ids),
            hip_frames=dict(robot.hip_frame_ids),
            sides=tuple(robot.sides),
        )

    # frames ----------------------------------------------------------------------------------
    def frame_id(self, frame: str | int) -> int:
        """Pinocchio frame index of a frame name (or index); RobotError if unknown or fixed."""
        if isinstance(frame, (int, np.integer)):
            if not 0 <= int(frame) < self.model.nframes:
                raise RobotError(
                    f"frame index {frame} out of range (nframes = {self.model.nframes})"
                )
            fid = int(frame)
        else:
            if not self.model.existFrame(frame):
                known = sorted({f.name for f in self.model.frames})
                raise RobotError(f"unknown frame '{frame}' in the Pinocchio model; frames: {known}")
            fid = int(self.model.getFrameId(frame))
        self.frame_placement(fid)
        return fid

    def frame_placement(self, fid: int) -> tuple[int, np.ndarray, np.ndarray]:
        """(parent joint, rotation, translation) of frame fid in its parent joint's frame."""
        if fid not in self._frames:
            f = self.model.frames[fid]
            if f.parentJoint < 1:
                raise RobotError(f"frame '{f.name}' is fixed to the universe, not to the robot")
            self._frames[fid] = (
                int(f.parentJoint),
                clean(f.placement.rotation),
                clean(f.placement.translation),
            )
        return self._frames[fid]

    def joint(self, i: int) -> Joint:
        """The constant data of joint i (1: the free-flyer root, 2.. the revolute joints)."""
        return self._joints[i]

    # graph caches ----------------------------------------------------------------------------
    def _vec(self, x: Any, n: int, name: str) -> SX:
        if isinstance(x, ca.MX):
            raise ProblemError(
                f"{name} is MX: frame_* methods take SX; use SymbolicKinematics.function for MX"
            )
        x = x if isinstance(x, SX) else SX(ca.DM(np.asarray(x, dtype=float)))
        if x.numel() != n:
            raise ProblemError(f"{name} must have {n} elements, got shape {x.shape}")
        return ca.vec(x)

    def pose_graph(self, dq: Any, q0: Any) -> PoseGraph:
        """The (cached) pose graph of the SX symbols or constants (dq, q0)."""
        dq, q0 = self._vec(dq, self.nv, "dq"), self._vec(q0, self.nq, "q0")
        key = _key(dq, q0)
        g = self._pose_cache.get(key)
        if g is None:
            g = PoseGraph(self, dq, q0)
            self._pose_cache[key] = g
            if len(self._pose_cache) > _CACHE_SIZE:
                self._pose_cache.popitem(last=False)
        return g

    def velocity_graph(self, dq: Any, v: Any, q0: Any) -> VelocityGraph:
        """The (cached) velocity graph of the SX symbols or constants (dq, v, q0)."""
        poses = self.pose_graph(dq, q0)
        v = self._vec(v, self.nv, "v")
        key = (*_key(poses.dq, poses.q0), -1, *_key(v))
        g = self._vel_cache.get(key)
        if g is None:
            g = VelocityGraph(poses, v)
            self._vel_cache[key] = g
            if len(self._vel_cache) > _CACHE_SIZE:
                self._vel_cache.popitem(last=False)
        return g

    def _side(self, side: str) -> None:
        if side not in self.sides:
            raise ProblemError(f"unknown side '{side}'; sides are {list(self.sides)}")

    def _eval(self, quantity: str, side: str | None, dq: Any, v: Any, q0: Any) -> Any:
        """Side check, MX routing through a Function, else the (cached) SX expression."""
        if side is not None:
            self._side(side)
        if any(isinstance(x, ca.MX) for x in (dq, v, q0)):
            out = quantity if side is None else f"{quantity}_{side}"
            fun = self.function([quantity], sides=[side] if side else (), name=f"kin_{out}")
            return fun(dq, ca.DM.zeros(self.nv) if v is None else v, q0)
        g = self.pose_graph(dq, q0)
        if quantity == "base_position":
            return g.base()[1]
        if quantity == "base_rotation":
            return g.base()[0]
        assert side is not None
        sole, hip = self.sole_frame_ids[side], self.hip_frame_ids[side]
        if quantity == "sole_position":
            return g.frame_position(sole)
        if quantity == "sole_rotation":
            return g.frame_rotation(sole)
        if quantity == "foot_height":
            return g.frame_position(sole)[2]
        if quantity in ("foot_roll", "foot_pitch"):
            return g.roll_pitch(sole)[quantity == "foot_pitch"]
        if quantity == "foot_yaw":
            return g.yaw_body(sole)
        if quantity == "foot_hip_y_distance":
            return g.frame_rel(sole)[1][1] - g.frame_rel(hip)[1][1]
        if quantity == "sole_position_body":
            return g.frame_rel(sole)[1]
        if quantity == "hip_position":
            return g.frame_position(hip)
        vel = self.velocity_graph(dq, v, q0).frame_velocity(sole)
        return vel if quantity == "sole_velocity" else vel[0:3]

    # expression API: base --------------------------------------------------------------------
    def configuration(self, dq: SX, q0: SX) -> SX:
        """Pinocchio configuration q = q0 (+) dq (nq), quaternion [x, y, z, w]."""
        g = self.pose_graph(dq, q0)
        return ca.vertcat(g.q_position(), g.quaternion(), g.q0[7:] + g.dq[6:])

    def base_position(self, dq: SX, q0: SX) -> SX:
        """World position (m) of the base (root-joint) frame, 3x1."""
        return self._eval("base_position", None, dq, None, q0)

    def base_rotation(self, dq: SX, q0: SX) -> SX:
        """World rotation of the base (root-joint) frame, 3x3 (world from base)."""
        return self._eval("base_rotation", None, dq, None, q0)

    # expression API: generic frames (SX only) ------------------------------------------------
    def frame_position(self, dq: SX, q0: SX, frame: str) -> SX:
        """World position (m) of a named Pinocchio frame, 3x1."""
        return self.pose_graph(dq, q0).frame_position(self.frame_id(frame))

    def frame_rotation(self, dq: SX, q0: SX, frame: str) -> SX:
        """World rotation of a named Pinocchio frame, 3x3."""
        return self.pose_graph(dq, q0).frame_rotation(self.frame_id(frame))

    def frame_velocity(self, dq: SX, v: SX, q0: SX, frame: str) -> SX:
        """[linear (m/s); angular (rad/s)] world velocity of a named frame (LOCAL_WORLD_ALIGNED)."""
        return self.velocity_graph(dq, v, q0).frame_velocity(self.frame_id(frame))

    # expression API: per side ----------------------------------------------------------------
    def sole_position(self, dq: SX, q0: SX, side: str) -> SX:
        """World position (m) of the sole frame, 3x1."""
        return self._eval("sole_position", side, dq, None, q0)

    def sole_rotation(self, dq: SX, q0: SX, side: str) -> SX:
        """World rotation of the sole frame, 3x3 (world from sole)."""
        return self._eval("sole_rotation", side, dq, None, q0)

    def foot_height(self, dq: SX, q0: SX, side: str) -> SX:
        """Sole height h_i (m) above the ground plane z = 0."""
        return self._eval("foot_height", side, dq, None, q0)

    def foot_roll(self, dq: SX, q0: SX, side: str) -> SX:
        """Roll phi_i (rad) of the sole frame in world (ZYX Euler)."""
        return self._eval("foot_roll", side, dq, None, q0)

    def foot_pitch(self, dq: SX, q0: SX, side: str) -> SX:
        """Pitch theta_i (rad) of the sole frame in world (ZYX Euler), in [-pi/2, pi/2]."""
        return self._eval("foot_pitch", side, dq, None, q0)

    def foot_yaw(self, dq: SX, q0: SX, side: str) -> SX:
        """Yaw psi_i (rad) of the sole in BODY coordinates: ZYX yaw of R_base^T R_sole."""
        return self._eval("foot_yaw", side, dq, None, q0)

    def foot_hip_y_distance(self, dq: SX, q0: SX, side: str) -> SX:
        """y_dis_i (m) = e_y^T R_base^T (p_sole - p_hip): foot-hip offset along the body y axis."""
        return self._eval("foot_hip_y_distance", side, dq, None, q0)

    def sole_position_body(self, dq: SX, q0: SX, side: str) -> SX:
        """Sole position (m) in the base frame, R_base^T (p_sole - p_base), 3x1 (paper eq. 14)."""
        return self._eval("sole_position_body", side, dq, None, q0)

    def hip_position(self, dq: SX, q0: SX, side: str) -> SX:
        """World position (m) of the hip frame, 3x1."""
        return self._eval("hip_position", side, dq, None, q0)

    def sole_velocity(self, dq: SX, v: SX, q0: SX, side: str) -> SX:
        """6D sole velocity [linear (m/s); angular (rad/s)] in LOCAL_WORLD_ALIGNED, 6x1."""
        return self._eval("sole_velocity", side, dq, v, q0)

    def foot_velocity(self, dq: SX, v: SX, q0: SX, side: str) -> SX:
        """Cartesian foot velocity p_dot_i = J(q) v (m/s): world linear velocity of the sole."""
        return self._eval("foot_velocity", side, dq, v, q0)

    # functions -------------------------------------------------------------------------------
    def expression(self, quantity: str, dq: SX, v: SX, q0: SX, side: str | None = None) -> SX:
        """Any quantity of BASE_QUANTITIES / SIDE_QUANTITIES by name (side only for the latter)."""
        if quantity in BASE_QUANTITIES:
            return self._eval(quantity, None, dq, None, q0)
        if quantity not in SIDE_QUANTITIES:
            raise ProblemError(
                f"unknown kinematic quantity '{quantity}'; known:"
                f" {sorted(BASE_QUANTITIES) + sorted(SIDE_QUANTITIES)}"
            )
        if side is None:
            raise ProblemError(f"quantity '{quantity}' needs a side, one of {list(self.sides)}")
        return self._eval(quantity, side, dq, v, q0)

    def function(
        self,
        quantities: Sequence[str] | None = None,
        sides: Sequence[str] | None = None,
        name: str = "kinematics",
    ) -> ca.Function:
        """Compiled `casadi.Function` (dq, v, q0) -> named outputs ``<quantity>[_<side>]``.

        Default: every quantity for every side. Base quantities get no side suffix.
        """
        quantities = (
            tuple(quantities) if quantities is not None else (*BASE_QUANTITIES, *SIDE_QUANTITIES)
        )
        sides = tuple(sides) if sides is not None else self.sides
        key = (quantities, sides, name)
        if key not in self._functions:
            dq, v, q0 = SX.sym("dq", self.nv), SX.sym("v", self.nv), SX.sym("q0", self.nq)
            names, outs = [], []
            for qty in quantities:
                if qty in BASE_QUANTITIES:
                    names.append(qty)
                    outs.append(self.expression(qty, dq, v, q0))
                else:
                    for s in sides:
                        names.append(f"{qty}_{s}")
                        outs.append(self.expression(qty, dq, v, q0, s))
            self._functions[key] = ca.Function(name, [dq, v, q0], outs, ["dq", "v", "q0"], names)
        return self._functions[key]

    def evaluate(self, q0: Any, dq: Any, v: Any | None = None) -> dict[str, np.ndarray]:
        """Numeric values of every quantity at (q0, dq, v): arrays, scalars as shape ()."""
        f = self.function()
        v = np.zeros(self.nv) if v is None else v
        res = f.call([ca.DM(np.asarray(x, dtype=float)) for x in (dq, v, q0)])
        out = {}
        for k, val in zip(f.name_out(), res, strict=True):
            a = val.full()
            out[k] = a.reshape(()) if a.size == 1 else (a.reshape(-1) if a.shape[1] == 1 else a)
        return out
