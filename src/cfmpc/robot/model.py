"""Load a robot folder into one `Robot`: description, MuJoCo model (with floor), Pinocchio model.

The MJCF `robot.xml` holds the robot only (checked by :mod:`cfmpc.robot.validation`). The
MuJoCo model gets a plane geom named "floor" (contype 1, conaffinity 1, MuJoCo's default
friction) and a directional light added through `mujoco.MjSpec`; Pinocchio reads the
unmodified file with `pinocchio.buildModelFromMJCF(path)`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from cfmpc.errors import one_line
from cfmpc.robot import dynamics as _dyn
from cfmpc.robot.conventions import mj_to_pin_q
from cfmpc.robot.description import (
    FLOOR_NAME,
    SIDES,
    RobotDescription,
    bundled_robots,
    parse_description,
    resolve_robot_folder,
    robot_error,
    robots_dir,
)
from cfmpc.robot.validation import check_mj, check_pin, check_xml, frame_id

__all__ = [
    "FLOOR_NAME",
    "Robot",
    "bundled_robots",
    "load_robot",
    "robots_dir",
    "resolve_robot_folder",
]



def _ro(a: ArrayLike) -> NDArray[np.float64]:
    out = np.array(a, dtype=np.float64)
    out.setflags(write=False)
    return out


def _freeze_map(d: dict[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType(dict(d))


@dataclass(frozen=True, eq=False)
class Robot:
    """A loaded robot. Vectors indexed by joint have length nj in `joint_names` order.

    Pinocchio conventions throughout (q: nq = 7 + nj, v: nv = 6 + nj); see
    `cfmpc.robot.conventions` for MuJoCo. `mj_model` includes the floor. Immutable: the
    evaluations take the caller's workspace (:meth:`dynamics_data`; a new one when omitted).
    """

    desc: RobotDescription
    mj_model: mujoco.MjModel
    pin_model: pin.Model
    nq: int
    nv: int
    nj: int
    nu: int
    mass: float  # kg
    gravity: NDArray[np.float64]  # world, m/s^2
    sides: tuple[str, str]
    joint_names: tuple[str, ...]
    actuator_names: tuple[str, ...]
    B: NDArray[np.float64]  # nv x nu: generalized force = B @ ctrl
    q_min: NDArray[np.float64]  # rad
    q_max: NDArray[np.float64]  # rad
    v_max: NDArray[np.float64]  # rad/s
    tau_min: NDArray[np.float64]  # N m
    tau_max: NDArray[np.float64]  # N m
    ctrl_min: NDArray[np.float64]  # per actuator
    ctrl_max: NDArray[np.float64]
    armature: NDArray[np.float64]  # nv, kg m^2 (0 on the base)
    damping: NDArray[np.float64]  # nv, N m s/rad (0 on the base): passive force -damping * v
    q_stand: NDArray[np.float64]  # Pinocchio q of the nominal keyframe
    qpos_stand: NDArray[np.float64]  # MuJoCo qpos of the nominal keyframe
    base_frame_id: int
    sole_frame_ids: Mapping[str, int]
    hip_frame_ids: Mapping[str, int]
    corner_frame_ids: Mapping[str, tuple[int, ...]]
    foot_frame_ids: Mapping[str, int]
    sole_corners: Mapping[str, NDArray[np.float64]]  # 4 x 3, in the sole frame (z = 0), m
    foot_size: Mapping[str, tuple[float, float]]  # (length along x, width along y), m
    foot_friction: Mapping[str, float]  # sliding coefficient of the foot-floor contact
    mj_base_body_id: int
    mj_floor_geom_id: int
    mj_foot_body_ids: Mapping[str, int]
    mj_foot_geom_ids: Mapping[str, int]
    mj_sole_site_ids: Mapping[str, int]
    mj_corner_site_ids: Mapping[str, tuple[int, ...]]
    mj_stand_key_id: int

    @property
    def name(self) -> str:
        """Robot name (its folder name)."""
        return self.desc.name

    def whole_body_terms(
        self, q0: ArrayLike, v0: ArrayLike, frame: str | pin.ReferenceFrame = "local",
        data: _dyn.DynamicsData | None = None,
    ) -> _dyn.WholeBodyTerms:
        """M, n, B and sole Jacobians at (q0, v0); see `cfmpc.robot.dynamics.whole_body_terms`."""
        return _dyn.whole_body_terms(self, q0, v0, frame, data)

    def srb_terms(self, q0: ArrayLike, data: _dyn.DynamicsData | None = None) -> _dyn.SrbTerms:
        """Mass, CoM, composite inertia, gravity in the base frame; see `dynamics.srb_terms`."""
        return _dyn.srb_terms(self, q0, data)

    def dynamics_data(self) -> _dyn.DynamicsData:
        """A new workspace for repeated :meth:`whole_body_terms` / :meth:`srb_terms` calls."""
        return _dyn.DynamicsData(self)

    def make_mj_spec(self) -> mujoco.MjSpec:
        """A fresh MjSpec of robot.xml with the floor and light added (to extend, then compile)."""
        return _mj_spec(self.desc.xml_path)

    def make_mj_data(self, key: str | None = None) -> mujoco.MjData:
        """MjData reset to keyframe `key` (default: the nominal posture), after mj_forward."""
        data = mujoco.MjData(self.mj_model)
        name = self.desc.nominal_posture if key is None else key
        kid = mujoco.mj_name2id(self.mj_model, mujoco.mjtObj.mjOBJ_KEY, name)
        if kid < 0:
            raise robot_error(self.desc.xml_path, f"keyframe {name!r}", "not found")
        mujoco.mj_resetDataKeyframe(self.mj_model, data, kid)
        mujoco.mj_forward(self.mj_model, data)
        return data


# ----------------------------------------------------------------------------------------------
# model building


def _mj_spec(xml: Path) -> mujoco.MjSpec:
    try:
        spec = mujoco.MjSpec.from_file(str(xml))
    except Exception as exc:  # mujoco raises ValueError with its own message
        raise robot_error(xml, "MuJoCo", one_line(exc, sep="; ")) from None
    floor = spec.worldbody.add_geom()
    floor.name = FLOOR_NAME
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [0.0, 0.0, 0.05]
    floor.contype = 1
    floor.conaffinity = 1
    floor.rgba = [0.8, 0.8, 0.8, 1.0]
    light = spec.worldbody.add_light()
    light.name = "sun"
    light.pos = [0.0, 0.0, 4.0]
    light.dir = [0.0, 0.0, -1.0]
    return spec


def _pin_model(desc: RobotDescription) -> pin.Model:
    """Pinocchio's model of robot.xml, as it reads the file."""
    try:
        model = pin.buildModelFromMJCF(str(desc.xml_path))
    except Exception as exc:  # Pinocchio raises ValueError/RuntimeError with its own message
        raise robot_error(desc.xml_path, "Pinocchio", one_line(exc, sep="; ")) from None
    if isinstance(model, tuple):  # defensive: some versions return (model, constraints)
        model = model[0]
    return model


def load_robot(name_or_path: str | Path) -> Robot:
    """Load a bundled robot by name (see `bundled_robots()`) or a robot folder (robot.toml + xml).

    Validates robot.toml against robot.xml, builds `mujoco.MjModel` (with floor) and
    `pinocchio.Model`, and checks they agree on joints, mass and the nominal posture.
    Raises RobotError("<file>: <item>: <problem>").
    """
    folder = resolve_robot_folder(name_or_path)
    desc = parse_description(folder)
    xml = desc.xml_path
    check_xml(xml)
    spec = _mj_spec(xml)
    try:
        m = spec.compile()
    except Exception as exc:
        raise robot_error(xml, "MuJoCo", one_line(exc, sep="; ")) from None
    ids = check_mj(desc, m)

    model = _pin_model(desc)
    kid = ids["key"]
    qpos_stand = np.array(m.key_qpos[kid])
    q_stand = mj_to_pin_q(qpos_stand)
    check_pin(desc, m, model, qpos_stand, q_stand)
    nj = len(desc.joints)
    # MJCF <option gravity> is the source of gravity for both
    model.gravity = pin.Motion(np.concatenate([m.opt.gravity, np.zeros(3)]))

    # Joint data (MuJoCo and Pinocchio read the same MJCF; take MuJoCo's arrays)
    jr = slice(1, nj + 1)
    dofs = slice(6, 6 + nj)
    v_max = np.array(desc.joint_max_velocity)
    model.velocityLimit[dofs] = v_max

    b = np.zeros((model.nv, m.nu))
    for a, j in enumerate(ids["actuator_joint"]):
        b[6 + (j - 1), a] = m.actuator_gear[a, 0]

    side_frames = {
        s: frame_id(desc, model, f"sides.{s}.sole", desc.sides[s].sole, (pin.FrameType.OP_FRAME,))
        for s in SIDES
    }
    hip_frames = {
        s: frame_id(
            desc,
            model,
            f"sides.{s}.hip",
            desc.sides[s].hip,
            (pin.FrameType.OP_FRAME, pin.FrameType.BODY),
        )
        for s in SIDES
    }
    corner_frames = {
        s: tuple(
            frame_id(desc, model, f"sides.{s}.corners[{i}]", c, (pin.FrameType.OP_FRAME,))
            for i, c in enumerate(desc.sides[s].corners)
        )
        for s in SIDES
    }
    foot_frames = {
        s: frame_id(desc, model, f"sides.{s}.foot", desc.sides[s].foot, (pin.FrameType.BODY,))
        for s in SIDES
    }
    base_frame = frame_id(desc, model, "base", desc.base, (pin.FrameType.BODY,))

    actuator_names = tuple(
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"#{a}" for a in range(m.nu)
    )
    return Robot(
        desc=desc,
        mj_model=m,
        pin_model=model,
        nq=model.nq,
        nv=model.nv,
        nj=nj,
        nu=m.nu,
        mass=float(sum(model.inertias[j].mass for j in range(model.njoints))),
        gravity=_ro(model.gravity.linear),
        sides=SIDES,
        joint_names=desc.joints,
        actuator_names=actuator_names,
        B=_ro(b),
        q_min=_ro(m.jnt_range[jr, 0]),
        q_max=_ro(m.jnt_range[jr, 1]),
        v_max=_ro(v_max),
        tau_min=_ro(m.jnt_actfrcrange[jr, 0]),
        tau_max=_ro(m.jnt_actfrcrange[jr, 1]),
        ctrl_min=_ro(m.actuator_ctrlrange[:, 0]),
        ctrl_max=_ro(m.actuator_ctrlrange[:, 1]),
        armature=_ro(model.armature),
        damping=_ro(model.damping),
        q_stand=_ro(q_stand),
        qpos_stand=_ro(qpos_stand),
        base_frame_id=base_frame,
        sole_frame_ids=_freeze_map(side_frames),
        hip_frame_ids=_freeze_map(hip_frames),
        corner_frame_ids=_freeze_map(corner_frames),
        foot_frame_ids=_freeze_map(foot_frames),
        sole_corners=_freeze_map({s: _ro(ids["corner_local"][s]) for s in SIDES}),
        foot_size=_freeze_map(ids["size"]),
        foot_friction=_freeze_map(ids["friction"]),
        mj_base_body_id=ids["base"],
        mj_floor_geom_id=ids["floor"],
        mj_foot_body_ids=_freeze_map(ids["foot"]),
        mj_foot_geom_ids=_freeze_map(ids["geom"]),
        mj_sole_site_ids=_freeze_map(ids["sole"]),
        mj_corner_site_ids=_freeze_map(ids["corners"]),
        mj_stand_key_id=kid,
    )
