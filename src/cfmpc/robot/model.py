"""Load a robot folder into one `Robot`: description, MuJoCo model (with floor), Pinocchio model.

The MJCF `robot.xml` holds the robot only. The MuJoCo model gets a plane geom named "floor"
(contype 1, conaffinity 1, MuJoCo's default friction) and a directional light added through
`mujoco.MjSpec`; Pinocchio reads the unmodified file with `pinocchio.buildModelFromMJCF(path)`.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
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
from cfmpc.lie import quat_matrix
from cfmpc.robot import dynamics as _dyn
from cfmpc.robot.conventions import mj_to_pin_q
from cfmpc.robot.description import (
    SIDES,
    RobotDescription,
    bundled_robots,
    parse_description,
    resolve_robot_folder,
    robot_error,
    robots_dir,
)

__all__ = [
    "FLOOR_NAME",
    "Robot",
    "bundled_robots",
    "load_robot",
    "robots_dir",
    "resolve_robot_folder",
]

FLOOR_NAME = "floor"
_TOL = 1e-9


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
# MJCF checks and model building


def _check_xml(xml: Path) -> None:
    try:
        root = ET.parse(xml).getroot()
    except ET.ParseError as exc:
        raise robot_error(xml, "syntax", one_line(exc, sep="; ")) from None
    if root.tag != "mujoco":
        raise robot_error(xml, f"<{root.tag}>", "root element must be <mujoco>")
    for el in root.iter():
        if el.tag == "include":
            raise robot_error(xml, "<include>", "not supported: keep the robot in one file")
        if el.get("name") == FLOOR_NAME:
            raise robot_error(
                xml,
                f"<{el.tag} name={FLOOR_NAME!r}>",
                "the name is reserved: the loader adds the floor itself",
            )
    for i, body in enumerate(root.iter("body")):
        if body.find("inertial") is None:
            name = body.get("name") or f"#{i + 1} (unnamed)"
            raise robot_error(
                xml,
                f"body {name!r}",
                "no <inertial> (Pinocchio does not infer inertia from geoms)",
            )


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


def _mj_id(m: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    return int(mujoco.mj_name2id(m, obj, name))


def _body_of_site(m: mujoco.MjModel, sid: int) -> int:
    return int(m.site_bodyid[sid])


def _check_mj(desc: RobotDescription, m: mujoco.MjModel) -> dict[str, Any]:
    """Check the description's names and the MJCF's structure; return MuJoCo ids and facts."""
    toml, xml = desc.toml_path, desc.xml_path
    out: dict[str, Any] = {}
    body, site, geom = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_SITE, mujoco.mjtObj.mjOBJ_GEOM

    # base and free joint
    bid = _mj_id(m, body, desc.base)
    if bid < 0:
        raise robot_error(toml, "base", f"body {desc.base!r} not found in {xml.name}")
    if m.body_parentid[bid] != 0:
        raise robot_error(toml, "base", f"body {desc.base!r} is not a child of <worldbody>")
    free = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    if len(free) != 1 or m.jnt_bodyid[free[0]] != bid or m.body_jntnum[bid] != 1:
        raise robot_error(xml, f"body {desc.base!r}", "must carry the one and only <freejoint>")
    if free[0] != 0:
        raise robot_error(xml, "<freejoint>", "must be the first joint")
    out["base"] = bid

    # joints: all hinges, same set and order as the description
    mj_joints: list[str] = []
    for j in range(1, m.njnt):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}"
        if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise robot_error(xml, f"joint {name!r}", "only hinge joints are supported")
        mj_joints.append(name)
    for name in mj_joints:
        if name not in desc.joints:
            raise robot_error(toml, "joints", f"joint {name!r} of {xml.name} is missing")
    for i, name in enumerate(desc.joints):
        if name not in mj_joints:
            raise robot_error(toml, f"joints[{i}]", f"joint {name!r} not found in {xml.name}")
    if tuple(mj_joints) != desc.joints:
        raise robot_error(toml, "joints", f"order differs from {xml.name}: {mj_joints}")
    for j, name in enumerate(mj_joints, start=1):
        if not m.jnt_limited[j]:
            raise robot_error(xml, f"joint {name!r}", "needs a range (position limits)")
        if not m.jnt_actfrclimited[j]:
            raise robot_error(
                xml,
                f"joint {name!r}",
                'needs actuatorfrclimited="true" and actuatorfrcrange (torque limits)',
            )

    # actuators: gear-g joint motors whose ctrlrange * gear equals the joint's torque range
    if m.nu == 0:
        raise robot_error(xml, "<actuator>", "no actuators")
    joint_of: list[int] = []
    for a in range(m.nu):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"#{a}"
        item = f"actuator {name!r}"
        if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            raise robot_error(xml, item, "only joint transmissions are supported")
        j = int(m.actuator_trnid[a, 0])
        if j == 0:
            raise robot_error(xml, item, "must not drive the free joint")
        motor = (
            m.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
            and m.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
            and m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
            and m.actuator_gainprm[a, 0] == 1.0
        )
        if not motor:
            raise robot_error(xml, item, "must be a <motor> (torque control)")
        if not m.actuator_ctrllimited[a]:
            raise robot_error(xml, item, "needs a ctrlrange")
        gear = float(m.actuator_gear[a, 0])
        if gear == 0.0:
            raise robot_error(xml, item, "gear is zero")
        lim = np.sort(m.actuator_ctrlrange[a] * gear)
        if not np.allclose(lim, m.jnt_actfrcrange[j], rtol=0, atol=1e-9):
            raise robot_error(
                xml,
                item,
                f"ctrlrange * gear {lim.tolist()} differs from the actuatorfrcrange "
                f"{m.jnt_actfrcrange[j].tolist()} of joint {mj_joints[j - 1]!r}",
            )
        joint_of.append(j)
    for j, name in enumerate(mj_joints, start=1):
        if j not in joint_of:
            raise robot_error(xml, f"joint {name!r}", "has no actuator")
    out["actuator_joint"] = joint_of

    # nominal posture
    kid = _mj_id(m, mujoco.mjtObj.mjOBJ_KEY, desc.nominal_posture)
    if kid < 0:
        keys = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_KEY, k) for k in range(m.nkey)]
        raise robot_error(
            toml,
            "nominal_posture",
            f"keyframe {desc.nominal_posture!r} not found in {xml.name} (keyframes: {keys})",
        )
    out["key"] = kid

    # sides
    out.update(
        foot=dict(),
        geom=dict(),
        sole=dict(),
        corners=dict(),
        size=dict(),
        corner_local=dict(),
        friction=dict(),
    )
    floor_id = _mj_id(m, geom, FLOOR_NAME)
    out["floor"] = floor_id
    for side in SIDES:
        sd = desc.sides[side]
        where = f"sides.{side}"
        fid = _mj_id(m, body, sd.foot)
        if fid < 0:
            raise robot_error(toml, f"{where}.foot", f"body {sd.foot!r} not found in {xml.name}")
        gid = _mj_id(m, geom, sd.foot_geom)
        if gid < 0:
            raise robot_error(
                toml, f"{where}.foot_geom", f"geom {sd.foot_geom!r} not found in {xml.name}"
            )
        if m.geom_bodyid[gid] != fid:
            raise robot_error(
                toml,
                f"{where}.foot_geom",
                f"geom {sd.foot_geom!r} is not on the foot body {sd.foot!r}",
            )
        if m.geom_type[gid] != mujoco.mjtGeom.mjGEOM_BOX:
            raise robot_error(toml, f"{where}.foot_geom", f"geom {sd.foot_geom!r} is not a box")
        if not (
            m.geom_contype[gid] & m.geom_conaffinity[floor_id]
            or m.geom_conaffinity[gid] & m.geom_contype[floor_id]
        ):
            raise robot_error(
                xml,
                f"geom {sd.foot_geom!r}",
                "does not collide with the floor (contype 1, "
                "conaffinity 1): set contype or conaffinity bit 1",
            )
        sids: list[int] = []
        for key, sname in [("sole", sd.sole)] + [
            (f"corners[{i}]", c) for i, c in enumerate(sd.corners)
        ]:
            sid = _mj_id(m, site, sname)
            if sid < 0:
                raise robot_error(toml, f"{where}.{key}", f"site {sname!r} not found in {xml.name}")
            if _body_of_site(m, sid) != fid:
                raise robot_error(
                    toml, f"{where}.{key}", f"site {sname!r} is not on the foot body {sd.foot!r}"
                )
            sids.append(sid)
        hip_ok = _mj_id(m, site, sd.hip) >= 0 or _mj_id(m, body, sd.hip) >= 0
        if not hip_ok:
            raise robot_error(toml, f"{where}.hip", f"no site or body {sd.hip!r} in {xml.name}")

        # geometry: corners form a rectangle centred on the sole, on the foot box's bottom face
        r_s = quat_matrix(m.site_quat[sids[0]], "wxyz")
        p_s = m.site_pos[sids[0]]
        local = np.array([r_s.T @ (m.site_pos[s] - p_s) for s in sids[1:]])
        a, b = np.abs(local[0, 0]), np.abs(local[0, 1])
        signs = {(bool(x > 0), bool(y > 0)) for x, y in local[:, :2]}
        rect = (
            a > _TOL
            and b > _TOL
            and len(signs) == 4
            and np.allclose(np.abs(local[:, 0]), a, atol=_TOL, rtol=0)
            and np.allclose(np.abs(local[:, 1]), b, atol=_TOL, rtol=0)
            and np.allclose(local[:, 2], 0.0, atol=_TOL, rtol=0)
        )
        if not rect:
            raise robot_error(
                toml,
                f"{where}.corners",
                "the four sites must be the corners (+-a, +-b, 0) of "
                f"a rectangle centred on the sole site {sd.sole!r}, in its frame",
            )
        r_g = quat_matrix(m.geom_quat[gid], "wxyz")
        size = m.geom_size[gid]
        pts = np.array([r_g.T @ (m.site_pos[s] - m.geom_pos[gid]) for s in sids])
        on_face = (
            np.allclose(pts[:, 2], -size[2], atol=1e-6, rtol=0)
            and np.all(np.abs(pts[:, :2]) <= size[:2] + 1e-6)
            and np.allclose(r_g.T @ r_s[:, 2], [0.0, 0.0, 1.0], atol=1e-9, rtol=0)
        )
        if not on_face:
            raise robot_error(
                xml,
                f"site {sd.sole!r}",
                f"the sole and corner sites must lie on the bottom "
                f"face of geom {sd.foot_geom!r}, with z along the geom's z axis",
            )
        out["foot"][side] = fid
        out["geom"][side] = gid
        out["sole"][side] = sids[0]
        out["corners"][side] = tuple(sids[1:])
        out["corner_local"][side] = local
        out["size"][side] = (float(2 * a), float(2 * b))
        out["friction"][side] = float(max(m.geom_friction[gid, 0], m.geom_friction[floor_id, 0]))
    return out


def _pin_model(desc: RobotDescription) -> pin.Model:
    try:
        model = pin.buildModelFromMJCF(str(desc.xml_path))
    except Exception as exc:  # Pinocchio raises ValueError/RuntimeError with its own message
        raise robot_error(desc.xml_path, "Pinocchio", one_line(exc, sep="; ")) from None
    if isinstance(model, tuple):  # defensive: some versions return (model, constraints)
        model = model[0]
    return model


def _frame_id(
    desc: RobotDescription, model: pin.Model, item: str, name: str, types: tuple[pin.FrameType, ...]
) -> int:
    for t in types:
        if model.existFrame(name, t):
            return int(model.getFrameId(name, t))
    raise robot_error(
        desc.toml_path, item, f"no Pinocchio frame {name!r} built from {desc.xml_path.name}"
    )


def load_robot(name_or_path: str | Path) -> Robot:
    """Load a bundled robot by name (see `bundled_robots()`) or a robot folder (robot.toml + xml).

    Validates robot.toml against robot.xml, builds `mujoco.MjModel` (with floor) and
    `pinocchio.Model`, and checks they agree on joints, mass and the nominal posture.
    Raises RobotError("<file>: <item>: <problem>").
    """
    folder = resolve_robot_folder(name_or_path)
    desc = parse_description(folder)
    xml = desc.xml_path
    _check_xml(xml)
    spec = _mj_spec(xml)
    try:
        m = spec.compile()
    except Exception as exc:
        raise robot_error(xml, "MuJoCo", one_line(exc, sep="; ")) from None
    ids = _check_mj(desc, m)

    model = _pin_model(desc)
    nj = len(desc.joints)
    if model.njoints != nj + 2 or model.nq != 7 + nj or model.nv != 6 + nj:
        raise robot_error(
            xml,
            "Pinocchio",
            f"expected a free flyer and {nj} revolute joints, got nq={model.nq}, nv={model.nv}",
        )
    if tuple(model.names[2:]) != desc.joints:
        raise robot_error(
            xml, "Pinocchio", f"joint order {list(model.names[2:])} differs from the description"
        )
    for j in range(2, model.njoints):
        if model.joints[j].nq != 1 or model.joints[j].nv != 1:
            raise robot_error(xml, f"joint {model.names[j]!r}", "not a 1-DoF joint in Pinocchio")
    mass_mj = float(np.sum(m.body_mass))
    mass_pin = float(sum(model.inertias[j].mass for j in range(model.njoints)))
    if not math.isclose(mass_mj, mass_pin, rel_tol=0, abs_tol=1e-9):
        raise robot_error(
            xml, "inertials", f"MuJoCo mass {mass_mj} kg differs from Pinocchio's {mass_pin} kg"
        )

    # MJCF <option gravity> is the source of gravity for both
    model.gravity = pin.Motion(np.concatenate([m.opt.gravity, np.zeros(3)]))

    # Joint data (MuJoCo and Pinocchio read the same MJCF; take MuJoCo's arrays)
    jr = slice(1, nj + 1)
    dofs = slice(6, 6 + nj)
    v_max = np.array(desc.joint_max_velocity)
    model.velocityLimit[dofs] = v_max
    if not np.allclose(model.armature, m.dof_armature, atol=1e-12) or not np.allclose(
        model.damping, m.dof_damping, atol=1e-12
    ):
        raise robot_error(xml, "joints", "armature/damping differ between MuJoCo and Pinocchio")

    b = np.zeros((model.nv, m.nu))
    for a, j in enumerate(ids["actuator_joint"]):
        b[6 + (j - 1), a] = m.actuator_gear[a, 0]

    kid = ids["key"]
    qpos_stand = np.array(m.key_qpos[kid])
    q_stand = mj_to_pin_q(qpos_stand)
    if desc.nominal_posture in model.referenceConfigurations:
        ref = np.array(model.referenceConfigurations[desc.nominal_posture])
        if not np.allclose(ref, q_stand, atol=1e-12, rtol=0):
            raise robot_error(
                xml,
                f"keyframe {desc.nominal_posture!r}",
                "Pinocchio reads a different configuration",
            )
    quat_norm = np.linalg.norm(qpos_stand[3:7])
    if abs(quat_norm - 1.0) > 1e-9:
        raise robot_error(
            xml, f"keyframe {desc.nominal_posture!r}", f"base quaternion norm {quat_norm} is not 1"
        )

    side_frames = {
        s: _frame_id(desc, model, f"sides.{s}.sole", desc.sides[s].sole, (pin.FrameType.OP_FRAME,))
        for s in SIDES
    }
    hip_frames = {
        s: _frame_id(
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
            _frame_id(desc, model, f"sides.{s}.corners[{i}]", c, (pin.FrameType.OP_FRAME,))
            for i, c in enumerate(desc.sides[s].corners)
        )
        for s in SIDES
    }
    foot_frames = {
        s: _frame_id(desc, model, f"sides.{s}.foot", desc.sides[s].foot, (pin.FrameType.BODY,))
        for s in SIDES
    }
    base_frame = _frame_id(desc, model, "base", desc.base, (pin.FrameType.BODY,))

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
        mass=mass_pin,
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
