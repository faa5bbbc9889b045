"""Per-tick references of the cascade: the gait sampled on the horizon turned into the targets
every term writer reads (:class:`Tick`).

The paper fixes the targets (commanded velocity, base height, swing arcs); the references
between them are ours and documented here and in ``configs/paper.toml``: base height / roll /
pitch approach their targets along exp(-t / tau) with matching velocity references; the joint
part of v_ref is the differential IK of the base and foot references; the swing sole's
horizontal velocity starts and ends at 0; the SRB foot reference is below the hip at
mid-stance and moves with the gait; stance feet hold the support surface of node 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from cfmpc.config import Config
from cfmpc.errors import RobotError
from cfmpc.gait.reference import GaitReference, HorizonSampler
from cfmpc.lie import integrate, quat_from_rpy, quat_log, quat_matrix, quat_mul
from cfmpc.robot import Robot

__all__ = ["Tick", "References", "swing_xy_shape", "APPROACH_TIME"]

SIDES = ("left", "right")
#: Largest support-surface height (m) and tilt (rad) read from a standing foot.
_GROUND_HEIGHT = 0.01
_GROUND_ANGLE = 0.1
#: Sole height below which a foot counts as resting on the floor (m).
_TOUCH_HEIGHT = 5e-4
#: Time constant (s) of the height / roll / pitch approach references (ours, see
#: References.base_refs); None gives step references.
APPROACH_TIME: float | None = 0.3


def swing_xy_shape(s: np.ndarray) -> np.ndarray:
    """Profile of the swing foot's horizontal velocity reference over the swing phase s in
    [0, 1]: 1.25 (1 - (2 s - 1)^4), mean 1 (the foot covers the full step), 0 at lift-off and
    touchdown (like the vertical arc's velocity: a controlled touchdown), flat in between
    (peak 1.25 x the mean speed)."""
    return 1.25 * (1.0 - (2.0 * s - 1.0) ** 4)


@dataclass
class Tick:
    """The quantities the term writers read for one tick (rows: horizon gait rows 0..n).

    t (s), q0, v0 (Pinocchio state), R0; gait: the sampled GaitReference; contact, approach
    (n+1, 2) bool; pose, vel_ref (n+1, 6): base pose residual and base-frame velocity
    references; foot_height_ref (n+1, 2) (m); held_vals (n+1, 2, 3): held support height,
    roll, pitch of each foot (0 where not held); joint_pos_ref (nj,); joint_vel_ref (n_wb+1,
    nj); foot_vel_ref (n_wb+1, 6) world sole velocities (m/s); foot_pos_ref (n+1, 4): SRB foot
    xy references in the base frame (SRB rows); h_max (m), fz_max (N).
    """

    t: float
    q0: np.ndarray
    v0: np.ndarray
    R0: np.ndarray
    gait: GaitReference
    contact: np.ndarray
    approach: np.ndarray
    pose: np.ndarray
    vel_ref: np.ndarray
    foot_height_ref: np.ndarray
    held_vals: np.ndarray
    joint_pos_ref: np.ndarray
    joint_vel_ref: np.ndarray
    foot_vel_ref: np.ndarray
    foot_pos_ref: np.ndarray
    h_max: float
    fz_max: float


class References:
    """Computes a :class:`Tick` from the measured state, vectorised over the horizon's nodes.

    Everything fixed by the robot and the gait is prepared once here (nominal foot placement,
    leg joint columns, gait timing).
    """

    def __init__(self, robot: Robot, cfg: Config, n_wb: int, dt_wb: float, fz_max: float,
                 foot_nominal_xy: np.ndarray) -> None:
        self.robot = robot
        standing = float(robot.q_stand[2])
        self.sampler = HorizonSampler.from_config(cfg.gait, cfg.horizon, cfg.target,
                                                  standing_height=standing)
        self._pin_data = robot.pin_model.createData()
        self._sole_ids = [robot.sole_frame_ids[s] for s in SIDES]
        self.n_wb = n_wb
        gait = cfg.gait
        self._walking = gait.kind == "walk"
        self._swing_speed = gait.cycle_time / gait.swing_time if self._walking else 0.0
        self._stance_time = gait.stance_time
        self._swing_time = gait.swing_time
        self._dt_wb = dt_wb
        self._h_max = cfg.constraints.h_max
        self._fz_max = fz_max
        self._q_stand_joints = robot.q_stand[7:].copy()
        self._foot_nominal_xy = np.asarray(foot_nominal_xy, float)
        #: added to the commanded planar velocity (heading frame, m/s) in the base velocity
        #: reference (the controller's integral action); 0 = the command
        self.velocity_offset = np.zeros(2)
        # leg joint columns of v per side (the columns a sole Jacobian depends on)
        t_stand = robot.whole_body_terms(robot.q_stand, np.zeros(robot.nv))
        self._leg_cols = []
        for s in SIDES:
            cols = np.flatnonzero(np.abs(t_stand.J_contact[s][:, 6:]).sum(axis=0) > 1e-12) + 6
            if cols.size != 6:
                raise RobotError(f"robot '{robot.name}': the {s} sole depends on {cols.size} "
                                 "joints, the controller expects a 6-joint leg")
            self._leg_cols.append(cols)

    # ------------------------------------------------------------------ pieces
    def base_refs(self, q0: np.ndarray, R0: np.ndarray, ref: GaitReference
                  ) -> tuple[np.ndarray, np.ndarray]:
        """Base pose and velocity references of every node, ((n+1, 6), (n+1, 6)).

        Pose: the residual [R0 dp, dtheta] (world-frame displacement from q0, m; rotation in
        the chart around q0, rad) to the reference pose; velocity: base frame (m/s, rad/s).
        The planar motion is the commanded one (x, y, yaw: unicycle integration of vx, vy,
        wz from the base at t0). Height, roll and pitch approach their targets (height target,
        upright) along e^(-t/tau) from the measured values with the matching velocity
        references, so that the pose and velocity terms of eqs. (6), (13) agree; with a step in
        the pose reference and zero velocity references the velocity terms oppose every
        correction and, in the short WB horizon, defer it to the SRB phase, which the applied
        first input never executes (tau = APPROACH_TIME; None: step references)."""
        yaw0 = math.atan2(R0[1, 0], R0[0, 0])
        pitch0 = math.atan2(-R0[2, 0], math.hypot(R0[2, 1], R0[2, 2]))
        roll0 = math.atan2(R0[2, 1], R0[2, 2])
        tau = APPROACH_TIME
        n = ref.t.size
        if tau is None:
            decay, rate = np.zeros(n), np.zeros(n)
        else:
            decay = np.exp(-(ref.t - ref.t[0]) / tau)
            rate = decay / -tau
        c, s = math.cos(yaw0), math.sin(yaw0)
        pose = np.empty((n, 6))
        pose[:, 0] = ref.base_xy[:, 0] * c - ref.base_xy[:, 1] * s
        pose[:, 1] = ref.base_xy[:, 0] * s + ref.base_xy[:, 1] * c
        z_err = q0[2] - ref.base_height
        pose[:, 2] = z_err * (decay - 1.0)
        # rotation of the reference Rz(yaw0 + psi) Ry(pitch0 d) Rx(roll0 d) in the chart at
        # q0: log(q0^-1 q_ref)
        q_ref = quat_from_rpy(roll0 * decay, pitch0 * decay, yaw0 + ref.base_yaw)
        conj0 = q0[3:7] * np.array([-1.0, -1.0, -1.0, 1.0]) / np.linalg.norm(q0[3:7])
        pose[:, 3:6] = quat_log(quat_mul(conj0, q_ref))
        # velocity: commanded heading-frame (vx, vy) plus the height approach, world -> base
        bv = ref.base_vel
        ox, oy = self.velocity_offset
        lin_w = np.empty((n, 3))
        lin_w[:, 0] = (bv[:, 0] + ox) * c - (bv[:, 1] + oy) * s
        lin_w[:, 1] = (bv[:, 0] + ox) * s + (bv[:, 1] + oy) * c
        lin_w[:, 2] = bv[:, 2] + z_err * rate
        vel = np.empty((n, 6))
        vel[:, 0:3] = lin_w @ R0
        # angular: yaw rate (world z) in the base frame, plus the tilt approach (small tilts:
        # ZYX roll / pitch rates ~ body rates)
        vel[:, 3:6] = bv[:, 3:6] @ R0
        vel[:, 3] += roll0 * rate
        vel[:, 4] += pitch0 * rate
        return pose, vel

    def foot_pos_ref(self, ref: GaitReference, rows: slice) -> np.ndarray:
        """SRB foot position references in the base frame (xy, left then right), (rows, 4).

        Below the hip at mid-stance: each foot follows the body-frame path of a steady gait at
        the commanded planar velocity v: in stance it moves back from +v T_st/2 (touchdown) to
        -v T_st/2 (lift-off) around the nominal below-hip point, in swing it moves forward
        again linearly in the swing phase. With v = 0 (or standing) this is the fixed below-hip
        point; a constant below-hip reference would instead charge the stance foot's backward
        drift, v t, against the commanded speed. (The yaw rate is not accounted for.)"""
        nominal = np.broadcast_to(self._foot_nominal_xy, (ref.t[rows].size, 4))
        if not self._walking:
            return nominal.copy()
        c = ref.contact[rows]
        half = 0.5 * self._stance_time
        to_liftoff = ref.time_to_touchdown[rows] - self._swing_time
        d = np.where(c, to_liftoff - half, (2.0 * ref.swing_phase[rows] - 1.0) * half)
        d = np.clip(d, -half, half)  # (rows, 2); the start's standing feet
        v = ref.base_vel[rows, :2]
        off = d[:, :, None] * v[:, None, :]  # (rows, 2 feet, xy)
        return nominal + off.reshape(-1, 4)

    def sole_state(self, q0: np.ndarray, v0: np.ndarray | None = None,
                   sole_rot: list[np.ndarray] | None = None
                   ) -> tuple[np.ndarray, list[np.ndarray]]:
        """Support surface under each sole, (2, 3), and the sole rotations at q0 (world from
        sole; given as ``sole_rot`` when known, else computed).

        Surface: height (m, in [-_GROUND_HEIGHT, 0]), roll and pitch (rad, +-_GROUND_ANGLE;
        0 unless the sole rests on the floor), read at the configuration of node 1,
        q1 = q0 (+) dt_wb v0 (forward Euler, eq. 2), which x0 fixes like node 0: holding the
        sole pose of q0 instead would leave a constant, uncontrollable violation (the sole's
        measured velocity moves it by node 1) on every stance row of the horizon.
        v0 = None: at q0."""
        model, data = self.robot.pin_model, self._pin_data
        if sole_rot is None or v0 is None:
            pin.forwardKinematics(model, data, q0)
            rots = [pin.updateFramePlacement(model, data, fid).rotation.copy()
                    for fid in self._sole_ids]
        if sole_rot is not None:
            rots = sole_rot
        if v0 is not None:
            R0 = quat_matrix(q0[3:7])
            q1 = integrate(q0, self._dt_wb * np.asarray(v0), R0)
            pin.forwardKinematics(model, data, q1)
        out = np.empty((2, 3))
        for i, fid in enumerate(self._sole_ids):
            M = pin.updateFramePlacement(model, data, fid)
            R = M.rotation
            out[i, 0] = M.translation[2]
            out[i, 1] = math.atan2(R[2, 1], R[2, 2])
            out[i, 2] = math.atan2(-R[2, 0], math.hypot(R[2, 1], R[2, 2]))
        # a sole above the floor is not resting on it: its target is the floor, 0
        touching = out[:, 0] <= _TOUCH_HEIGHT
        out[:, 0] = np.clip(out[:, 0], -_GROUND_HEIGHT, 0.0)
        out[:, 1:] = np.where(touching[:, None],
                              np.clip(out[:, 1:], -_GROUND_ANGLE, _GROUND_ANGLE), 0.0)
        return out, rots

    def joint_vel_ref(self, base_vel: np.ndarray, foot_vel: np.ndarray,
                      sole_rot: list[np.ndarray], jc: list[np.ndarray]) -> np.ndarray:
        """Joint velocity references (rows, nj): the joint rates that realise the base velocity
        reference (rows, 6; base frame) with each sole at its reference velocity (rows, 2, 3;
        world; 0 = standing; no sole rotation), by each leg's 6x6 block of the sole Jacobian
        jc (Pinocchio LOCAL, at q0). sole_rot: world-from-sole rotations. Table I's
        joint-velocity weight then regularises deviations from the commanded motion instead of
        charging the motion itself (a zero reference drags the swing foot and the stance leg's
        rotation over the foot)."""
        out = np.zeros((base_vel.shape[0], self.robot.nv))
        for i in range(2):
            J, cols = jc[i], self._leg_cols[i]
            rhs = base_vel @ -J[:, :6].T
            rhs[:, :3] += foot_vel[:, i] @ sole_rot[i]  # world -> sole frame
            out[:, cols] = np.linalg.solve(J[:, cols], rhs.T).T
        return out[:, 6:]

    # ------------------------------------------------------------------ the tick
    def tick(self, t: float, q0: np.ndarray, v0: np.ndarray, jc: list[np.ndarray],
             sole_rot: list[np.ndarray] | None = None) -> Tick:
        """All references of the tick at time t (s) from the state (q0, v0); jc: the LOCAL
        sole Jacobians at q0 (left, right); sole_rot: their rotations (world from sole), when
        known.

        Contact kinematics (eqs. 4, 5, 10): a foot standing at t keeps, until it lifts off, the
        height, roll and pitch it has at node 1 (the soft-contact penetration and tilt MuJoCo
        shows; the paper's 0 assumes a rigid floor); after a touchdown in the horizon the
        targets are the flat ground, 0."""
        ref = self.sampler.sample(t)
        rows = self.n_wb + 1
        c = ref.contact
        n1 = c.shape[0]
        ground, sole_rot = self.sole_state(q0, v0, sole_rot)
        swing_any = ~c
        first_swing = np.where(swing_any.any(axis=0), np.argmax(swing_any, axis=0), n1)
        held = c[0] & (np.arange(n1)[:, None] < first_swing)  # (n+1, 2)
        held_vals = np.where(held[:, :, None], ground, 0.0)  # (n+1, 2, 3): h, roll, pitch
        R0 = quat_matrix(q0[3:7])
        pose, vel_ref = self.base_refs(q0, R0, ref)
        yaw0 = math.atan2(R0[1, 0], R0[0, 0])
        cy, sy = math.cos(yaw0), math.sin(yaw0)
        bv = ref.base_vel[0]
        v_world_xy = np.array([cy * bv[0] - sy * bv[1], sy * bv[0] + cy * bv[1]])
        swing = ~c[:rows]
        foot_vel = np.zeros((rows, 2, 3))
        speed = self._swing_speed * swing * swing_xy_shape(ref.swing_phase[:rows])
        foot_vel[:, :, :2] = speed[:, :, None] * v_world_xy
        foot_vel[:, :, 2] = ref.foot_vz[:rows]
        foot_pos = np.zeros((n1, 4))
        srb = slice(self.n_wb, n1)
        foot_pos[srb] = self.foot_pos_ref(ref, srb)
        return Tick(
            t=t, q0=q0, v0=v0, R0=R0, gait=ref, contact=c, approach=ref.approach, pose=pose,
            vel_ref=vel_ref, foot_height_ref=ref.foot_height + held_vals[:, :, 0],
            held_vals=held_vals, joint_pos_ref=self._q_stand_joints - q0[7:],
            joint_vel_ref=self.joint_vel_ref(vel_ref[:rows], foot_vel, sole_rot, jc),
            foot_vel_ref=foot_vel.reshape(rows, 6), foot_pos_ref=foot_pos, h_max=self._h_max,
            fz_max=self._fz_max,
        )
