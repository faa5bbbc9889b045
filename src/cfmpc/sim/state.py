"""The MuJoCo state of a run: where it starts (the standing keyframe, seeded noise), the base
height it is judged against, and the floor forces on the feet the loop measures every tick."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from cfmpc.config import Config
from cfmpc.robot import Robot

__all__ = ["target_base_height", "initial_state", "foot_contact_forces"]


def target_base_height(robot: Robot, cfg: Config) -> float:
    """Base height reference (m): ``target.base_height``, else the standing keyframe's."""
    h = cfg.target.base_height
    return float(robot.qpos_stand[2] if h is None else h)


def initial_state(
    robot: Robot, model: mujoco.MjModel, cfg: Config
) -> tuple[mujoco.MjData, dict[str, Any]]:
    """MjData at the standing keyframe, perturbed by seeded Gaussian noise (``cfg.sim``).

    ``init_q_std`` (rad) perturbs the joint angles only (clipped to their ranges); the base is
    then shifted vertically so the lowest sole corner touches z = 0 (feet neither float nor
    penetrate). ``init_v_std`` (m/s, rad/s) perturbs all of qvel (base and joints).
    Returns the data (after ``mj_forward``) and a dict of the perturbation applied.
    """
    sim = cfg.sim
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, robot.mj_stand_key_id)
    rng = np.random.default_rng(sim.seed)
    dq = np.zeros(robot.nj)
    dv = np.zeros(robot.nv)
    if sim.init_q_std > 0.0:
        dq = rng.normal(0.0, sim.init_q_std, robot.nj)
        joints = np.clip(d.qpos[7:] + dq, robot.q_min, robot.q_max)
        dq = joints - d.qpos[7:]
        d.qpos[7:] = joints
        mujoco.mj_kinematics(model, d)
        corners = [c for s in robot.sides for c in robot.mj_corner_site_ids[s]]
        d.qpos[2] -= float(np.min(d.site_xpos[corners, 2]))
    if sim.init_v_std > 0.0:
        dv = rng.normal(0.0, sim.init_v_std, robot.nv)
        d.qvel[:] += dv
    mujoco.mj_forward(model, d)
    return d, {"seed": sim.seed, "dq_joints": dq.tolist(), "dv": dv.tolist()}


def foot_contact_forces(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    floor: int | Sequence[int],
    feet: Sequence[int],
) -> NDArray[np.float64]:
    """Ground force on each foot geom, world frame (N), shape (len(feet), 3).

    floor: the ground geom id, or several (terrain). Sum over the ground contacts of each
    foot of ``mj_contactForce`` (normal + tangential, in the contact frame) rotated to the
    world; the sign makes it the force ON the foot.
    """
    out = np.zeros((len(feet), 3))
    ncon = data.ncon
    if ncon == 0:
        return out
    ground = (floor,) if isinstance(floor, int | np.integer) else tuple(floor)
    contact = data.contact
    foot_of = {int(g): j for j, g in enumerate(feet)}
    rows, signs, foot = [], [], []
    for i, (a, b) in enumerate(zip(contact.geom1.tolist(), contact.geom2.tolist(),
                                   strict=True)):
        if a in ground:
            other, sign = b, 1.0  # the normal points from geom1 (floor) to geom2 (foot)
        elif b in ground:
            other, sign = a, -1.0
        else:
            continue
        j = foot_of.get(other)
        if j is not None:
            rows.append(i)
            signs.append(sign)
            foot.append(j)
    if not rows:
        return out
    f6 = np.empty((len(rows), 6))
    for k, i in enumerate(rows):
        mujoco.mj_contactForce(model, data, i, f6[k])
    # each contact's force in the world: R^T f (the frame's rows are the contact axes)
    frames = contact.frame[rows].reshape(-1, 3, 3)
    world = np.matmul(frames.transpose(0, 2, 1), f6[:, :3, None])[:, :, 0]
    np.add.at(out, foot, world * np.asarray(signs)[:, None])  # in contact order, as a loop
    return out
