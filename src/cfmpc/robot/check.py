"""Figures of a robot and the worst MuJoCo-vs-Pinocchio disagreement over random states.

Used by `cfmpc check-robot`. All comparisons are made in Pinocchio's conventions, converting
MuJoCo quantities with `cfmpc.robot.conventions` (T = blkdiag(R, I3, I)).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from cfmpc.robot.conventions import mj_to_pin_a, mj_to_pin_q, mj_to_pin_v, velocity_transform
from cfmpc.robot.model import Robot

__all__ = [
    "RobotFigures",
    "robot_figures",
    "random_mj_states",
    "compare_with_mujoco",
    "mj_composite_inertia",
]


@dataclass(frozen=True)
class RobotFigures:
    """Headline numbers of a robot in its nominal posture (m, kg, rad)."""

    mass: float
    height: float  # top of the highest geom above the floor, nominal posture
    base_height: float  # base origin z, nominal posture
    sole_height_error: float  # max |z| of the soles, nominal posture
    sole_tilt_error: float  # max |roll|, |pitch| of the soles, nominal posture
    com_margin: float  # distance of the CoM ground projection inside the support box (>0: in)
    sole_in_base: dict[str, tuple[float, float, float]]  # sole centre in the base frame, m


def _geom_top(m: mujoco.MjModel, d: mujoco.MjData, robot_geoms: NDArray[np.intp]) -> float:
    top = -np.inf
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    for g in robot_geoms:
        c, h = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
        corners = c + signs * h
        world = d.geom_xpos[g] + corners @ d.geom_xmat[g].reshape(3, 3).T
        top = max(top, float(world[:, 2].max()))
    return top


def robot_figures(robot: Robot) -> RobotFigures:
    """Mass, standing height and base height, and how flat the soles are in the nominal pose."""
    m = robot.mj_model
    d = robot.make_mj_data()
    geoms = np.array([g for g in range(m.ngeom) if m.geom_bodyid[g] != 0])
    sole_z, tilt = 0.0, 0.0
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for s in robot.sides:
        sid = robot.mj_sole_site_ids[s]
        sole_z = max(sole_z, abs(float(d.site_xpos[sid, 2])))
        z_axis = d.site_xmat[sid].reshape(3, 3)[:, 2]
        tilt = max(tilt, float(np.arctan2(np.hypot(z_axis[0], z_axis[1]), z_axis[2])))
        for c in robot.mj_corner_site_ids[s]:
            lo = np.minimum(lo, d.site_xpos[c, :2])
            hi = np.maximum(hi, d.site_xpos[c, :2])
    bid = robot.mj_base_body_id
    r_b, p_b = d.xmat[bid].reshape(3, 3), d.xpos[bid]
    sole_in_base = {
        s: tuple(float(x) for x in r_b.T @ (d.site_xpos[robot.mj_sole_site_ids[s]] - p_b))
        for s in robot.sides
    }
    com = d.subtree_com[robot.mj_base_body_id, :2]
    margin = float(np.min(np.concatenate([com - lo, hi - com])))
    return RobotFigures(
        mass=float(np.sum(m.body_mass)),
        height=_geom_top(m, d, geoms),
        base_height=float(robot.qpos_stand[2]),
        sole_height_error=sole_z,
        sole_tilt_error=tilt,
        com_margin=margin,
        sole_in_base=sole_in_base,
    )


def random_mj_states(
    robot: Robot, n: int, seed: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Seeded random MuJoCo (qpos, qvel, qfrc) batches: any base pose, joints within range."""
    rng = np.random.default_rng(seed)
    qpos = np.empty((n, robot.mj_model.nq))
    qpos[:, 0:2] = rng.uniform(-1.0, 1.0, (n, 2))
    qpos[:, 2] = rng.uniform(0.5, 1.5, n)
    quat = rng.normal(size=(n, 4))
    qpos[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    qpos[:, 7:] = rng.uniform(robot.q_min, robot.q_max, (n, robot.nj))
    qvel = rng.normal(0.0, 1.0, (n, robot.nv))
    qfrc = rng.normal(0.0, 10.0, (n, robot.nv))
    return qpos, qvel, qfrc


def mj_composite_inertia(
    m: mujoco.MjModel, d: mujoco.MjData, base_body: int
) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """Mass, CoM (world) and inertia about the CoM (world axes) summed over MuJoCo's bodies."""
    mass = float(np.sum(m.body_mass[1:]))
    com = np.array(d.subtree_com[base_body])
    inertia = np.zeros((3, 3))
    for b in range(1, m.nbody):
        r_i = d.ximat[b].reshape(3, 3)
        r = d.xipos[b] - com
        inertia += r_i @ np.diag(m.body_inertia[b]) @ r_i.T
        inertia += m.body_mass[b] * (np.dot(r, r) * np.eye(3) - np.outer(r, r))
    return mass, com, inertia


def compare_with_mujoco(robot: Robot, n_samples: int = 20, seed: int = 0) -> dict[str, float]:
    """Worst absolute disagreement per quantity over seeded random states (Pinocchio units).

    Keys: mass, M, n, frame_pose (soles, corners, hips: position and rotation), jacobian
    (6D, LOCAL and LOCAL_WORLD_ALIGNED), forward_dynamics (aba vs MuJoCo qacc with random
    generalized forces, joint damping, no contacts or limits), com, srb_inertia (base frame).
    """
    m = robot.mj_model
    m_free = copy.copy(m)
    m_free.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    m_free.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    d = mujoco.MjData(m_free)
    model = robot.pin_model
    data = model.createData()
    worst = dict.fromkeys(
        ("mass", "M", "n", "frame_pose", "jacobian", "forward_dynamics", "com", "srb_inertia"),
        0.0,
    )

    def upd(key: str, err: float) -> None:
        worst[key] = max(worst[key], float(err))

    upd("mass", abs(robot.mass - float(np.sum(m.body_mass))))
    sites = [(robot.mj_sole_site_ids[s], robot.sole_frame_ids[s]) for s in robot.sides] + [
        (sid, fid)
        for s in robot.sides
        for sid, fid in zip(robot.mj_corner_site_ids[s], robot.corner_frame_ids[s], strict=True)
    ]
    hips = []
    for s in robot.sides:
        name = robot.desc.sides[s].hip
        sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)
        if sid >= 0:
            sites.append((sid, robot.hip_frame_ids[s]))
        else:
            hips.append(
                (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name), robot.hip_frame_ids[s])
            )
    m_full = np.zeros((m.nv, m.nv))
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    qpos_b, qvel_b, qfrc_b = random_mj_states(robot, n_samples, seed)
    for qpos, qvel, qfrc in zip(qpos_b, qvel_b, qfrc_b, strict=True):
        d.qpos[:], d.qvel[:], d.qfrc_applied[:] = qpos, qvel, qfrc
        d.ctrl[:] = 0.0
        mujoco.mj_forward(m_free, d)
        q = mj_to_pin_q(qpos)
        v = mj_to_pin_v(qpos, qvel)
        t = velocity_transform(q)
        r = t[0:3, 0:3]

        mujoco.mj_fullM(m_free, d, m_full)
        m_conv = t.T @ m_full @ t
        m_pin = pin.crba(model, data, q)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        upd("M", np.abs(m_pin - m_conv).max())

        corr = np.zeros(m.nv)
        corr[0:3] = r @ np.cross(v[3:6], v[0:3])
        n_conv = t.T @ (d.qfrc_bias + m_full @ corr)
        upd("n", np.abs(pin.nonLinearEffects(model, data, q, v) - n_conv).max())

        tau = t.T @ qfrc - model.damping * v
        a_pin = pin.aba(model, data, q, v, tau)
        upd("forward_dynamics", np.abs(a_pin - mj_to_pin_a(qpos, qvel, d.qacc)).max())

        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for sid, fid in sites:
            omf = data.oMf[fid]
            upd("frame_pose", np.abs(omf.translation - d.site_xpos[sid]).max())
            upd("frame_pose", np.abs(omf.rotation - d.site_xmat[sid].reshape(3, 3)).max())
            mujoco.mj_jacSite(m_free, d, jacp, jacr, sid)
            j_lwa = np.vstack([jacp, jacr]) @ t
            j_pin = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            upd("jacobian", np.abs(j_pin - j_lwa).max())
            rs = omf.rotation
            j_loc = np.vstack([rs.T @ j_lwa[0:3], rs.T @ j_lwa[3:6]])
            upd("jacobian", np.abs(pin.getFrameJacobian(model, data, fid, pin.LOCAL) - j_loc).max())
        for bid, fid in hips:
            omf = data.oMf[fid]
            upd("frame_pose", np.abs(omf.translation - d.xpos[bid]).max())
            upd("frame_pose", np.abs(omf.rotation - d.xmat[bid].reshape(3, 3)).max())

        mass, com, inertia = mj_composite_inertia(m_free, d, robot.mj_base_body_id)
        upd("com", np.abs(pin.centerOfMass(model, data, q) - com).max())
        srb = robot.srb_terms(q)
        rb = d.xmat[robot.mj_base_body_id].reshape(3, 3)
        upd("com", np.abs(srb.com_base - rb.T @ (com - d.xpos[robot.mj_base_body_id])).max())
        upd("mass", abs(srb.mass - mass))
        upd("srb_inertia", np.abs(srb.inertia_com_base - rb.T @ inertia @ rb).max())
    return worst
