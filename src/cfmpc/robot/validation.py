"""The checks of a robot folder: robot.xml as the loader needs it, robot.toml's names against
robot.xml, and MuJoCo and Pinocchio agreeing on what they read (joints, mass, posture).

Each failed check raises RobotError("<file>: <item>: <problem>") naming the file to fix.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from cfmpc.errors import one_line
from cfmpc.lie import quat_matrix
from cfmpc.robot.description import FLOOR_NAME, SIDES, RobotDescription, robot_error

__all__ = ["check_xml", "check_mj", "check_pin", "frame_id"]

_TOL = 1e-9


def check_xml(xml: Path) -> None:
    """Check what the loader needs of robot.xml before MuJoCo reads it: a <mujoco> root, no
    <include>, no element named like the floor, an <inertial> in every body."""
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


def _mj_id(m: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    return int(mujoco.mj_name2id(m, obj, name))


def _body_of_site(m: mujoco.MjModel, sid: int) -> int:
    return int(m.site_bodyid[sid])


def check_mj(desc: RobotDescription, m: mujoco.MjModel) -> dict[str, Any]:
    """Check the description's names and the MJCF's structure; return MuJoCo ids and facts
    (base, actuator_joint, key, floor, and per side: foot, geom, sole, corners, corner_local,
    size, friction)."""
    toml, xml = desc.toml_path, desc.xml_path
    out: dict[str, Any] = {}
    body, geom = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_GEOM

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
        for key, value in _check_side(desc, m, side, floor_id).items():
            out[key][side] = value
    return out


def _check_side(desc: RobotDescription, m: mujoco.MjModel, side: str, floor_id: int
                ) -> dict[str, Any]:
    """Check one side's foot body, foot box, sole, corner and hip names and the corners'
    geometry; return its MuJoCo ids and facts (foot, geom, sole, corners, corner_local, size,
    friction)."""
    toml, xml = desc.toml_path, desc.xml_path
    body, site, geom = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_SITE, mujoco.mjtObj.mjOBJ_GEOM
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
    return {
        "foot": fid,
        "geom": gid,
        "sole": sids[0],
        "corners": tuple(sids[1:]),
        "corner_local": local,
        "size": (float(2 * a), float(2 * b)),
        "friction": float(max(m.geom_friction[gid, 0], m.geom_friction[floor_id, 0])),
    }


def check_pin(desc: RobotDescription, m: mujoco.MjModel, model: pin.Model,
              qpos_stand: NDArray[np.float64], q_stand: NDArray[np.float64]) -> None:
    """Check that Pinocchio's model of robot.xml is MuJoCo's: a free flyer and the
    description's 1-DoF joints in its order, the same mass, armature and damping, and the
    nominal keyframe (MuJoCo qpos_stand, Pinocchio q_stand) with a unit quaternion."""
    xml = desc.xml_path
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
    if not np.allclose(model.armature, m.dof_armature, atol=1e-12) or not np.allclose(
        model.damping, m.dof_damping, atol=1e-12
    ):
        raise robot_error(xml, "joints", "armature/damping differ between MuJoCo and Pinocchio")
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

def frame_id(
    desc: RobotDescription, model: pin.Model, item: str, name: str, types: tuple[pin.FrameType, ...]
) -> int:
    """The Pinocchio frame of ``name`` of the first of ``types`` it exists as (RobotError
    naming the robot.toml item otherwise)."""
    for t in types:
        if model.existFrame(name, t):
            return int(model.getFrameId(name, t))
    raise robot_error(
        desc.toml_path, item, f"no Pinocchio frame {name!r} built from {desc.xml_path.name}"
    )
