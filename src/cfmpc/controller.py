"""The cascaded-fidelity MPC controller: state -> parameters / references -> solve -> torques.

Each tick (one call of :meth:`Controller.step`):

1. the measured Pinocchio state (q, v) becomes the linearization point q0 = q, v0 = v and the
   initial state x0 = [dq = 0, v] (realtime mode: the state predicted for the time the torque
   will arrive, see :meth:`Controller._predict`);
2. the fixed dynamics terms of eq. (3) (M, n, B, J_c at q0) and the SRB terms of eq. (8)
   (mass, I(q0), p_c(q0)) become the stage parameters;
3. the gait sampled on the horizon's node times gives, as whole arrays, every node's
   references, weights (swing / approach foot-velocity weights) and bounds (contact schedule);
   the references that the paper leaves open are ours (:class:`TickBuilder`): base height /
   roll / pitch approach their targets with matching velocity references, the joint part of
   v_ref is the differential IK of the base and foot references, the swing foot's horizontal
   velocity starts and ends at 0, the SRB foot reference is below the hip at mid-stance and
   moves with the gait, stance feet hold the support surface of node 1;
4. the previous solution, re-expressed around the new q0, is the warm start;
5. the SQP runs and the first torque is returned. A failed or non-finite solve falls back to
   the previous plan (documented in :class:`Fallback`), counted and logged.

Nodes of the horizon (acados stages): ``0 .. n_wb-1`` whole-body, ``n_wb`` transition, then
SRB stages and the terminal node. Gait row of node j: j up to the transition, j - 1 after it
(the transition node and the first SRB node share a time).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from cfmpc.config import Config
from cfmpc.errors import ProblemError, RobotError
from cfmpc.gait.reference import GaitReference, HorizonSampler
from cfmpc.kinematics import SymbolicKinematics
from cfmpc.lie import quat_xyzw_to_matrix, rechart_rotations
from cfmpc.ocp.cascade import FREE_FOOT_ANGLE, FREE_FOOT_VELOCITY, CascadeModels
from cfmpc.ocp.layout import Layout
from cfmpc.ocp.model import StageModel
from cfmpc.ocp.problem import Problem, ProblemData
from cfmpc.robot import Robot

__all__ = ["Controller", "DataWriter", "NodeArrays", "TickBuilder", "group_rows", "make_controller"]

SIDES = ("left", "right")
#: Bound of the foot-height rows of node 0, whose state is fixed (m).
_FREE_HEIGHT = 1.0
#: Largest support-surface height (m) and tilt (rad) read from a standing foot.
_GROUND_HEIGHT = 0.01
_GROUND_ANGLE = 0.1
#: Sole height below which a foot counts as resting on the floor (m).
_TOUCH_HEIGHT = 5e-4


@dataclass
class NodeArrays:
    """Per-node data of one model kind for one tick; row r is the r-th node of that kind.

    p: parameters (rows, np); yref, w: references and weight diagonals (rows, ny);
    lh, uh: constraint bounds (rows, nh); lbu, ubu: input bounds (rows, nu), +-inf = none.
    """

    p: np.ndarray
    yref: np.ndarray
    w: np.ndarray
    lh: np.ndarray
    uh: np.ndarray
    lbu: np.ndarray
    ubu: np.ndarray


def _cols(sub: Layout, full: Layout) -> np.ndarray:
    """Columns of ``full`` holding the blocks of ``sub`` (same names, same sizes)."""
    for name in sub.names:
        if full.block_size(name) != sub.block_size(name):
            raise ProblemError(f"block '{name}' differs between {sub.name} and {full.name}")
    return full.indices(*sub.names)


#: Time constant (s) of the height / roll / pitch approach references (ours, see
#: TickBuilder.base_refs); None gives step references.
_APPROACH_TIME: float | None = 0.3
#: Weight of the newest step time in the realtime delay estimate (ours).
_DELAY_EMA = 0.2


def swing_xy_shape(s: np.ndarray) -> np.ndarray:
    """Profile of the swing foot's horizontal velocity reference over the swing phase s in
    [0, 1]: 1.25 (1 - (2 s - 1)^4), mean 1 (the foot covers the full step), 0 at lift-off and
    touchdown (like the vertical arc's velocity: a controlled touchdown), flat in between
    (peak 1.25 x the mean speed)."""
    return 1.25 * (1.0 - (2.0 * s - 1.0) ** 4)


def integrate_q(q0: np.ndarray, R0: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """q0 (+) dq (cfmpc.kinematics.integrate) for a q0 with rotation matrix R0, written out
    in scalars (about 10x faster than the general one for this one call per tick)."""
    wx, wy, wz = float(dq[3]), float(dq[4]), float(dq[5])
    th = math.sqrt(wx * wx + wy * wy + wz * wz)
    h = 0.5 * th
    k = 0.5 if th < 1e-8 else math.sin(h) / th  # sin(th/2) / th: Exp(w) = (k w, cos(th/2))
    ex, ey, ez, ew = k * wx, k * wy, k * wz, math.cos(h)
    x, y, z, w = (float(a) for a in q0[3:7])
    q = np.empty_like(q0)
    q[:3] = q0[:3] + R0 @ dq[:3]
    q[3] = w * ex + x * ew + y * ez - z * ey
    q[4] = w * ey - x * ez + y * ew + z * ex
    q[5] = w * ez + x * ey - y * ex + z * ew
    q[6] = w * ew - x * ex - y * ey - z * ez
    q[7:] = q0[7:] + dq[6:]
    return q


class TickBuilder:
    """Builds every node's parameters, references, weights and bounds for one tick, vectorised.

    Everything that does not change from tick to tick is laid out once here: default arrays
    per phase, the columns of the contact-dependent rows (no-slip, foot height, foot flat, the
    f_z bound) per foot, and the stance values they take. A tick then fills whole arrays with
    a handful of masked assignments (no loop over stages).
    """

    def __init__(self, robot: Robot, cfg: Config, models: CascadeModels,
                 kin: SymbolicKinematics) -> None:
        self.robot, self.cfg, self.models = robot, cfg, models
        standing = float(robot.q_stand[2])
        self.sampler = HorizonSampler.from_config(cfg, standing_height=standing)
        self._pin_data = robot.pin_model.createData()
        self._sole_ids = [robot.sole_frame_ids[s] for s in SIDES]
        self.n_wb, self.n_srb = models.n_wb, models.n_srb
        gait = cfg.gait
        self._walking = gait.kind == "walk"
        self._swing_speed = gait.cycle_time / gait.swing_time if self._walking else 0.0
        self._stance_time = gait.stance_time
        self._swing_time = gait.swing_time
        self._dt_wb = models.dt_wb
        self._h_max = cfg.constraints.h_max
        self._fz_max = models.geometry.fz_max
        self._q_stand_joints = robot.q_stand[7:].copy()
        wcfg = cfg.cost.wb
        w_swing = wcfg.vector("foot_vel_swing", 3) if wcfg.foot_vel_swing.enabled else np.zeros(3)
        w_app = (wcfg.vector("foot_vel_approach", 3) if wcfg.foot_vel_approach.enabled
                 else w_swing)
        self._w_swing, self._w_app = np.asarray(w_swing, float), np.asarray(w_app, float)

        wb, tr = models.wb, models.transition
        rows = self.n_wb + 1
        self._tr_y = _cols(tr.y_layout, wb.y_layout)
        self._tr_h = _cols(tr.h_layout, wb.h_layout)
        self._wb0 = self._defaults(wb, rows)
        self._wb_y = {n: wb.y_layout.slice(n) for n in wb.y_layout.names}
        self._foot_vel_cols = (wb.y_layout.indices("foot_vel") if "foot_vel" in wb.y_layout
                               else None)
        # contact-dependent h rows per foot: no-slip (6), height, roll, pitch
        hl = wb.h_layout
        slip, fh, ff = hl.slice("no_slip").start, hl.slice("foot_height").start, \
            hl.slice("foot_flat").start
        self._wb_ccols = np.concatenate(
            [np.r_[slip + 6 * i + np.arange(6), fh + i, ff + 2 * i, ff + 2 * i + 1]
             for i in range(2)])
        self._wb_cside = np.repeat([0, 1], 9)
        self._wb_held_cols = np.array([6, 7, 8, 15, 16, 17])  # height, roll, pitch per foot
        relax = np.concatenate([np.arange(hl.slice(n).start, hl.slice(n).stop)
                                for n in ("no_slip", "foot_height", "foot_flat")])
        bound = np.concatenate([np.full(hl.block_size("no_slip"), FREE_FOOT_VELOCITY),
                                np.full(hl.block_size("foot_height"), _FREE_HEIGHT),
                                np.full(hl.block_size("foot_flat"), FREE_FOOT_ANGLE)])
        self._wb_relax, self._wb_relax_bound = relax, bound
        self._wb_fz = np.array([wb.u_layout.index(f"w_{s}", 2) for s in SIDES])
        # leg joint columns of v per side (the columns a sole Jacobian depends on)
        t_stand = robot.whole_body_terms(robot.q_stand, np.zeros(robot.nv))
        self._leg_cols = []
        for s in SIDES:
            cols = np.flatnonzero(np.abs(t_stand.J_contact[s][:, 6:]).sum(axis=0) > 1e-12) + 6
            if cols.size != 6:
                raise RobotError(f"robot '{robot.name}': the {s} sole depends on {cols.size} "
                                 "joints, the controller expects a 6-joint leg")
            self._leg_cols.append(cols)
        self._jc: list[np.ndarray] = []
        if models.srb is not None:
            srb, term = models.srb, models.terminal
            srows = self.n_srb + 1
            self._term_y = _cols(term.y_layout, srb.y_layout)
            self._term_h = _cols(term.h_layout, srb.h_layout)
            self._srb0 = self._defaults(srb, srows)
            self._srb_y = {n: srb.y_layout.slice(n) for n in srb.y_layout.names}
            hl = srb.h_layout
            slip, fh = hl.slice("no_slip").start, hl.slice("foot_height").start
            self._srb_ccols = np.concatenate(
                [np.r_[slip + 3 * i + np.arange(3), fh + i] for i in range(2)])
            self._srb_cside = np.repeat([0, 1], 4)
            self._srb_held_cols = np.array([3, 7])
            self._srb_fz = np.array([srb.u_layout.index(f"w_{s}", 2) for s in SIDES])
            # nominal below-hip foot placement: sole positions in the base frame at q_stand
            values = kin.evaluate(robot.q_stand, np.zeros(robot.nv))
            self._foot_nominal_xy = np.concatenate(
                [values[f"sole_position_body_{s}"][:2] for s in SIDES])

    # ------------------------------------------------------------------ setup helpers
    @staticmethod
    def _defaults(m: StageModel, rows: int) -> dict[str, np.ndarray]:
        """Default per-node arrays of a model, (rows, size) each."""
        lh, uh = m.default_h_bounds()
        lbu, ubu = m.default_box("u")
        arrays = {"w": np.diag(m.default_weight()), "yref": m.default_yref(),
                  "lh": lh, "uh": uh, "lbu": lbu, "ubu": ubu}
        return {k: np.tile(v, (rows, 1)) for k, v in arrays.items()}

    # ------------------------------------------------------------------ per tick
    def wb_params(self, q0: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """p of the WB and transition nodes: q0, A = M^-1 [B, J^T], a0 = -M^-1 (n + D v0)."""
        r = self.robot
        t = r.whole_body_terms(q0, v0)
        jl, jr = t.J_contact["left"], t.J_contact["right"]
        self._jc = [jl, jr]
        rhs = np.concatenate([t.B, jl.T, jr.T, (t.n + r.damping * v0)[:, None]], axis=1)
        sol = np.linalg.solve(t.M, rhs)
        return np.concatenate([q0, sol[:, :-1].ravel(order="F"), -sol[:, -1],
                               jl.ravel(order="F"), jr.ravel(order="F")])

    def wb_acceleration(self, q0: np.ndarray, v0: np.ndarray, tau: np.ndarray,
                        wrench: np.ndarray) -> np.ndarray:
        """a of eq. (3) at (q0, v0) for joint torques tau and the 12 contact wrenches (left,
        right; sole frames)."""
        r = self.robot
        t = r.whole_body_terms(q0, v0)
        rhs = (t.B @ tau + t.J_contact["left"].T @ wrench[:6]
               + t.J_contact["right"].T @ wrench[6:] - t.n - r.damping * v0)
        return np.linalg.solve(t.M, rhs)

    def srb_params(self, q0: np.ndarray) -> np.ndarray:
        """p of the SRB and terminal nodes: q0, mass, I(q0)^-1, p_c(q0)."""
        t = self.robot.srb_terms(q0)
        inv = np.linalg.inv(t.inertia_com_base)
        return np.concatenate([q0, [t.mass], inv.ravel(order="F"), t.com_base])

    def base_refs(self, q0: np.ndarray, ref: GaitReference) -> tuple[np.ndarray, np.ndarray]:
        """Base pose and velocity references of every node, ((n+1, 6), (n+1, 6)).

        Pose: the residual [R0 dp, dtheta] (world-frame displacement from q0, m; rotation in
        the chart around q0, rad) to the reference pose; velocity: base frame (m/s, rad/s).
        The planar motion is the commanded one (x, y, yaw: unicycle integration of vx, vy,
        wz from the base at t0). Height, roll and pitch approach their targets (height target,
        upright) along e^(-t/tau) from the measured values with the matching velocity
        references, so that the pose and velocity terms of eqs. (6), (13) agree; with a step in
        the pose reference and zero velocity references the velocity terms oppose every
        correction and, in the short WB horizon, defer it to the SRB phase, which the applied
        first input never executes (tau = _APPROACH_TIME; None: step references)."""
        R0 = quat_xyzw_to_matrix(q0[3:7])
        yaw0 = math.atan2(R0[1, 0], R0[0, 0])
        pitch0 = math.atan2(-R0[2, 0], math.hypot(R0[2, 1], R0[2, 2]))
        roll0 = math.atan2(R0[2, 1], R0[2, 2])
        tau = _APPROACH_TIME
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
        # rotation of the reference Rz(yaw0 + psi) Ry(pitch0 d) Rx(roll0 d) in the chart at q0:
        # log(q0^-1 * q_ref) with quaternions (w, x, y, z), elementwise over the nodes
        hz, hy, hx = 0.5 * (yaw0 + ref.base_yaw), 0.5 * pitch0 * decay, 0.5 * roll0 * decay
        cz, sz, cy, sy, cx, sx = np.cos(hz), np.sin(hz), np.cos(hy), np.sin(hy), \
            np.cos(hx), np.sin(hx)
        rw = cz * cy * cx + sz * sy * sx
        rx = cz * cy * sx - sz * sy * cx
        ry = cz * sy * cx + sz * cy * sx
        rz = sz * cy * cx - cz * sy * sx
        x0, y0, zq, w0 = (float(a) for a in q0[3:7] / np.linalg.norm(q0[3:7]))
        # conj(q0) * q_ref
        ew = w0 * rw + x0 * rx + y0 * ry + zq * rz
        ex = w0 * rx - x0 * rw - y0 * rz + zq * ry
        ey = w0 * ry + x0 * rz - y0 * rw - zq * rx
        ez = w0 * rz - x0 * ry + y0 * rx - zq * rw
        sign = np.where(ew < 0.0, -1.0, 1.0)
        vn = np.sqrt(ex * ex + ey * ey + ez * ez)
        k = np.where(vn < 1e-12, 2.0 / np.maximum(np.abs(ew), 1e-300),
                     2.0 * np.arctan2(vn, np.abs(ew)) / np.maximum(vn, 1e-300)) * sign
        pose[:, 3], pose[:, 4], pose[:, 5] = k * ex, k * ey, k * ez
        # velocity: commanded heading-frame (vx, vy) plus the height approach, world -> base
        bv = ref.base_vel
        lin_w = np.empty((n, 3))
        lin_w[:, 0] = bv[:, 0] * c - bv[:, 1] * s
        lin_w[:, 1] = bv[:, 0] * s + bv[:, 1] * c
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

    def sole_state(self, q0: np.ndarray, v0: np.ndarray | None = None
                   ) -> tuple[np.ndarray, list[np.ndarray]]:
        """Support surface under each sole, (2, 3), and the sole rotations at q0 (world from
        sole).

        Surface: height (m, in [-_GROUND_HEIGHT, 0]), roll and pitch (rad, +-_GROUND_ANGLE;
        0 unless the sole rests on the floor), read at the configuration of node 1,
        q1 = q0 (+) dt_wb v0 (forward Euler, eq. 2), which x0 fixes like node 0: holding the
        sole pose of q0 instead would leave a constant, uncontrollable violation (the sole's
        measured velocity moves it by node 1) on every stance row of the horizon.
        v0 = None: at q0."""
        model, data = self.robot.pin_model, self._pin_data
        pin.forwardKinematics(model, data, q0)
        rots = [pin.updateFramePlacement(model, data, fid).rotation.copy()
                for fid in self._sole_ids]
        if v0 is not None:
            R0 = quat_xyzw_to_matrix(q0[3:7])
            q1 = integrate_q(q0, R0, self._dt_wb * np.asarray(v0))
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

    def measure_ground(self, q0: np.ndarray, v0: np.ndarray | None = None) -> np.ndarray:
        """The support surface of :meth:`sole_state`, (2, 3)."""
        return self.sole_state(q0, v0)[0]

    def joint_vel_ref(self, base_vel: np.ndarray, foot_vel: np.ndarray,
                      sole_rot: list[np.ndarray]) -> np.ndarray:
        """Joint velocity references (rows, nj): the joint rates that realise the base velocity
        reference (rows, 6; base frame) with each sole at its reference velocity (rows, 2, 3;
        world; 0 = standing; no sole rotation), by each leg's 6x6 block of the sole Jacobian at
        q0 (Pinocchio LOCAL, set by :meth:`wb_params`). sole_rot: world-from-sole rotations.
        Table I's joint-velocity weight then regularises deviations from the commanded motion
        instead of charging the motion itself (a zero reference drags the swing foot and the
        stance leg's rotation over the foot)."""
        out = np.zeros((base_vel.shape[0], self.robot.nv))
        for i in range(2):
            J, cols = self._jc[i], self._leg_cols[i]
            rhs = base_vel @ -J[:, :6].T
            rhs[:, :3] += foot_vel[:, i] @ sole_rot[i]  # world -> sole frame
            out[:, cols] = np.linalg.solve(J[:, cols], rhs.T).T
        return out[:, 6:]

    def build(self, t: float, q0: np.ndarray, v0: np.ndarray
              ) -> tuple[GaitReference, NodeArrays, NodeArrays | None]:
        """Node arrays of the tick at time t (s): WB rows 0..n_wb (the last is the transition
        node, in the WB layouts) and SRB rows 0..n_srb (the last is the terminal node).

        Contact kinematics (eqs. 4, 5, 10): a foot standing at t keeps, until it lifts off, the
        height, roll and pitch it has at node 1 (the soft-contact penetration and tilt MuJoCo
        shows; the paper's 0 assumes a rigid floor); after a touchdown in the horizon the
        targets are the flat ground, 0."""
        ref = self.sampler.sample(t)
        n_wb = self.n_wb
        rows = n_wb + 1
        c = ref.contact
        n1 = c.shape[0]
        ground, sole_rot = self.sole_state(q0, v0)
        swing_any = ~c
        first_swing = np.where(swing_any.any(axis=0), np.argmax(swing_any, axis=0), n1)
        held = c[0] & (np.arange(n1)[:, None] < first_swing)  # (n+1, 2)
        held_vals = np.where(held[:, :, None], ground, 0.0)  # (n+1, 2, 3): h, roll, pitch
        foot_height_ref = ref.foot_height + held_vals[:, :, 0]
        pose, vel_ref = self.base_refs(q0, ref)
        R0 = quat_xyzw_to_matrix(q0[3:7])
        yaw0 = math.atan2(R0[1, 0], R0[0, 0])
        cy, sy = math.cos(yaw0), math.sin(yaw0)
        bv = ref.base_vel[0]
        v_world_xy = np.array([cy * bv[0] - sy * bv[1], sy * bv[0] + cy * bv[1]])
        wb_par = self.wb_params(q0, v0)

        # ---- WB nodes 0..n_wb
        d = self._wb0
        y, w = d["yref"].copy(), d["w"].copy()
        lh, uh, ubu = d["lh"].copy(), d["uh"].copy(), d["ubu"].copy()
        b = self._wb_y
        cw = c[:rows]
        y[:, b["base_pose"]] = pose[:rows]
        y[:, b["base_vel"]] = vel_ref[:rows]
        if "joint_pos" in b:
            y[:, b["joint_pos"]] = self._q_stand_joints - q0[7:]
        if "foot_height" in b:
            y[:, b["foot_height"]] = foot_height_ref[:rows]
        swing = ~cw
        foot_vel = np.zeros((rows, 2, 3))
        speed = self._swing_speed * swing * swing_xy_shape(ref.swing_phase[:rows])
        foot_vel[:, :, :2] = speed[:, :, None] * v_world_xy
        foot_vel[:, :, 2] = ref.foot_vz[:rows]
        if self._foot_vel_cols is not None:
            y[:, self._foot_vel_cols] = foot_vel.reshape(rows, 6)
            weight = np.where(ref.approach[:rows, :, None], self._w_app,
                              np.where(swing[:, :, None], self._w_swing, 0.0))
            w[:, self._foot_vel_cols] = weight.reshape(rows, 6)
        if "joint_vel" in b:
            y[:, b["joint_vel"]] = self.joint_vel_ref(vel_ref[:rows], foot_vel, sole_rot)
        # contact rows: stance = 0 velocity / held or flat-ground pose, swing = the defaults
        cols = self._wb_ccols
        stance_vals = np.zeros((rows, 18))
        stance_vals[:, self._wb_held_cols] = held_vals[:rows].reshape(rows, 6)
        mask = cw[:, self._wb_cside]
        lh[:, cols] = np.where(mask, stance_vals, lh[:, cols])
        uh[:, cols] = np.where(mask, stance_vals, uh[:, cols])
        # node 0 has its state fixed: its state-only rows carry no information
        lh[0, self._wb_relax] = -self._wb_relax_bound
        uh[0, self._wb_relax] = self._wb_relax_bound
        ubu[:, self._wb_fz] = np.where(cw, self._fz_max, 0.0)
        wb = NodeArrays(np.broadcast_to(wb_par, (rows, wb_par.size)), y, w, lh, uh,
                        d["lbu"], ubu)
        if self.models.srb is None:
            return ref, wb, None

        # ---- SRB nodes 0..n_srb (gait rows n_wb..n)
        srows = self.n_srb + 1
        g = slice(n_wb, n_wb + srows)
        d = self._srb0
        y = d["yref"].copy()
        lh, uh, ubu = d["lh"].copy(), d["uh"].copy(), d["ubu"].copy()
        b = self._srb_y
        cs = c[g]
        if "base_pose" in b:
            y[:, b["base_pose"]] = pose[g]
        if "base_vel" in b:
            y[:, b["base_vel"]] = vel_ref[g]
        if "foot_pos_xy" in b:
            y[:, b["foot_pos_xy"]] = self.foot_pos_ref(ref, g)
        if "foot_height" in b:
            y[:, b["foot_height"]] = foot_height_ref[g]
        cols = self._srb_ccols
        stance_vals = np.zeros((srows, 8))
        stance_vals[:, self._srb_held_cols] = held_vals[g, :, 0]
        mask = cs[:, self._srb_cside]
        lh[:, cols] = np.where(mask, stance_vals, lh[:, cols])
        uh[:, cols] = np.where(mask, stance_vals, uh[:, cols])
        ubu[:, self._srb_fz] = np.where(cs, self._fz_max, 0.0)
        sp = self.srb_params(q0)
        srb = NodeArrays(np.broadcast_to(sp, (srows, sp.size)), y, d["w"], lh, uh,
                         d["lbu"], ubu)
        return ref, wb, srb

    def transition_columns(self) -> tuple[np.ndarray, np.ndarray]:
        """Columns of the WB y and h layouts that form the transition node's y and h."""
        return self._tr_y, self._tr_h

    def terminal_columns(self) -> tuple[np.ndarray, np.ndarray]:
        """Columns of the SRB y and h layouts that form the terminal node's y and h."""
        return self._term_y, self._term_h


def group_rows(data: ProblemData, field: str, group: str) -> np.ndarray:
    """(n_stages, size) view of one phase's part of a ProblemData field (stages share sizes)."""
    start, n, _ = data.problem.group(group)
    off = data.offsets[field]
    return data.arrays[field][off[start]:off[start + n]].reshape(n, -1)


class DataWriter:
    """Writes a tick's :class:`NodeArrays` into a ProblemData with whole-array assignments."""

    def __init__(self, problem: Problem, builder: TickBuilder) -> None:
        self.problem, self.builder = problem, builder
        self.has_srb = builder.models.srb is not None
        self._idxbu = {g: problem.stages[problem.group(g)[0]].idxbu
                       for g in problem.group_names}
        self._diag = {g: np.arange(problem.stages[problem.group(g)[0]].ny)
                      * (problem.stages[problem.group(g)[0]].ny + 1)
                      for g in problem.group_names}

    def _put(self, data: ProblemData, group: str, arrays: NodeArrays, rows: slice,
             ycols: np.ndarray | None = None, hcols: np.ndarray | None = None,
             inputs: bool = True) -> None:
        yc = slice(None) if ycols is None else ycols
        hc = slice(None) if hcols is None else hcols
        group_rows(data, "p", group)[:] = arrays.p[rows]
        group_rows(data, "yref", group)[:] = arrays.yref[rows][:, yc]
        group_rows(data, "W", group)[:, self._diag[group]] = arrays.w[rows][:, yc]
        group_rows(data, "lh", group)[:] = arrays.lh[rows][:, hc]
        group_rows(data, "uh", group)[:] = arrays.uh[rows][:, hc]
        if inputs:
            idx = self._idxbu[group]
            group_rows(data, "lbu", group)[:] = arrays.lbu[rows][:, idx]
            group_rows(data, "ubu", group)[:] = arrays.ubu[rows][:, idx]

    def write(self, data: ProblemData, wb: NodeArrays, srb: NodeArrays | None) -> None:
        """All per-tick fields except x0 (set with ``data.set_x0``)."""
        b = self.builder
        n_wb = b.n_wb
        ty, th = b.transition_columns()
        self._put(data, "wb", wb, slice(0, n_wb))
        self._put(data, "transition", wb, slice(n_wb, n_wb + 1), ty, th, inputs=False)
        if srb is not None:
            my, mh = b.terminal_columns()
            self._put(data, "srb", srb, slice(0, b.n_srb))
            self._put(data, "terminal", srb, slice(b.n_srb, b.n_srb + 1), my, mh, inputs=False)
        data.dirty.update(("p", "yref", "W", "lh", "uh", "lbu", "ubu"))


class Controller:
    """The cascaded-fidelity MPC of the paper: one compiled problem serves every tick.

    Fallback (``controller.fallback``): when the solve fails (acados status other than success
    or max-iterations) or returns non-finite values, "previous_plan" plays the previous
    successful plan's input for the current time (its whole-body stage that covers it),
    "hold" repeats the last applied torque, "damping" applies -D_fb v on the joints, "abort"
    raises SolverError. Each fallback is counted and reported in the tick result; after
    ``max_consecutive_failures`` in a row the controller raises SolverError (the run stops
    with its log kept).

    Warm start: the previous solution, re-expressed around the new q0 (``cfmpc.lie.rechart``,
    batched) without a time shift, is the initial guess of the next solve.

    Realtime mode (``controller.realtime``): the torque of a tick acts only once its solve is
    done, so the tick solves from the state predicted for that moment (t + the running mean of
    the step time; :meth:`_predict`) instead of the measured one.
    """

    def __init__(self, robot: Robot, cfg: Config, *, cache_dir: str | None = None,
                 kin: SymbolicKinematics | None = None) -> None:
        from cfmpc.ocp.cascade import build_models, build_problem
        from cfmpc.solver import Solver

        self.robot, self.cfg = robot, cfg
        self.kin = kin or SymbolicKinematics.from_robot(robot)
        self.models = build_models(robot, cfg, self.kin)
        self.problem = build_problem(self.models)
        self.builder = TickBuilder(robot, cfg, self.models, self.kin)
        self.writer = DataWriter(self.problem, self.builder)
        self.solver = Solver(self.problem, cfg.solver, cache_dir=cache_dir)
        self.data = self.solver.data
        self.rate_hz = cfg.controller.rate_hz
        self.n_wb, self.n_srb = self.models.n_wb, self.models.n_srb
        self._sole_body = self.kin.function(["sole_position_body"], name="sole_body")
        self.failures = 0
        self.fallbacks = 0
        self._plan: tuple[float, np.ndarray, list[np.ndarray], list[np.ndarray]] | None = None
        self._plan_x = np.zeros(0)
        self._last_tau = np.zeros(robot.nj)
        self._solved = False  # the solver's own iterate u holds the last plan's inputs
        self._realtime = bool(cfg.controller.realtime)
        self._step_ema: float | None = None
        self._delay = 0.0  # predicted torque delay (s), realtime mode only
        # where each stage's base position / rotation and joint coordinates sit in the
        # concatenated x (WB layout: [dq_base, dq_joints, v]; SRB: [dq_base, v_base, p_l, p_r])
        nv, nj = robot.nv, robot.nj
        offs = np.cumsum([0] + [st.nx for st in self.problem.stages])
        self._x_split = offs[1:-1]
        self._x_pos = np.array([o + np.arange(3) for o in offs[:-1]])
        self._x_rot = self._x_pos + 3
        self._x_joints = np.array([o + 6 + np.arange(nj) for o, st in
                                   zip(offs[:-1], self.problem.stages, strict=False)
                                   if st.nx == 2 * nv]).reshape(-1, nj)

    # ------------------------------------------------------------------ helpers
    def _initial_guess(self, q: np.ndarray, v: np.ndarray) -> tuple[list, list]:
        x_wb = np.concatenate([np.zeros(self.robot.nv), v])
        xs, us = [], []
        for st in self.problem.stages:
            if st.nx == x_wb.size:
                xs.append(x_wb.copy())
            else:
                out = self._sole_body(dq=np.zeros(self.robot.nv), v=v, q0=q)
                feet = [np.asarray(out[f"sole_position_body_{s}"]).ravel() for s in SIDES]
                xs.append(np.concatenate([np.zeros(6), v[:6], *feet]))
            us.append(np.zeros(st.nu))
        return xs, us

    def _recharted_guess(self, q: np.ndarray) -> list[np.ndarray]:
        """The previous plan's states re-expressed around q (cfmpc.lie.rechart, batched over
        the stages): per-stage views of one array."""
        assert self._plan is not None
        _, q_old, xs, _ = self._plan
        x = self._plan_x.copy()
        R_old, R_new = quat_xyzw_to_matrix(q_old[3:7]), quat_xyzw_to_matrix(q[3:7])
        pos, rot = self._x_pos, self._x_rot
        x[pos] = (x[pos] @ R_old.T + (q_old[:3] - q[:3])) @ R_new
        x[rot] = rechart_rotations(q_old[3:7], q[3:7], x[rot])
        x[self._x_joints] += q_old[7:] - q[7:]
        return np.split(x, self._x_split)

    def _update_delay(self, step_s: float) -> None:
        """Realtime mode: the expected delay of the next torque, the running mean of the step
        time (EMA, weight _DELAY_EMA) rounded up to the simulation step and capped at two
        control periods (the loop applies a torque after ceil(step / timestep) steps)."""
        ema = step_s if self._step_ema is None else (
            (1.0 - _DELAY_EMA) * self._step_ema + _DELAY_EMA * step_s)
        self._step_ema = ema
        ts = self.cfg.sim.timestep
        self._delay = min(math.ceil(ema / ts - 1e-9) * ts, 2.0 * self.cfg.controller.period)

    def _predict(self, t: float, q: np.ndarray, v: np.ndarray, delay: float
                 ) -> tuple[float, np.ndarray, np.ndarray]:
        """Delay compensation (realtime mode, ours): the state at t + delay, when the torque of
        this tick will start to act, predicted from the measured one with the WB model of eq.
        (3) at (q, v) under the torque now applied and the previous plan's contact wrenches
        for that time, one forward-Euler step (eq. 2)."""
        assert self._plan is not None
        t_plan, _, _, us = self._plan
        k = int(np.clip(np.floor((t - t_plan) / self.models.dt_wb + 1e-9), 0, self.n_wb - 1))
        nj = self.robot.nj
        a = self.builder.wb_acceleration(q, v, self._last_tau, us[k][nj:nj + 12])
        q1 = integrate_q(q, quat_xyzw_to_matrix(q[3:7]), delay * v)
        return t + delay, q1, v + delay * a

    def _fallback_tau(self, t: float, v: np.ndarray) -> np.ndarray:
        policy = self.cfg.controller.fallback
        if policy == "previous_plan" and self._plan is not None:
            t_plan, _, _, us = self._plan
            k = int(np.clip(np.floor((t - t_plan) / self.models.dt_wb + 1e-9), 0, self.n_wb - 1))
            return us[k][: self.robot.nj].copy()
        if policy == "damping":
            return -self.robot.damping[6:] * v[6:]
        return self._last_tau.copy()

    # ------------------------------------------------------------------ interface
    def reset(self, t: float, q: np.ndarray, v: np.ndarray) -> None:
        """Forget the previous plan; the next solve starts from a standing guess at (q, v)."""
        self._plan = None
        self._solved = False
        self._step_ema, self._delay = None, 0.0
        self.failures = 0
        self._last_tau = np.zeros(self.robot.nj)

    def set_command(self, vx: float, vy: float, wz: float) -> None:
        """Command the base velocity (vx, vy in m/s, base frame; wz in rad/s) from the next
        tick on (the config's ``target`` is the initial command)."""
        self.builder.sampler.set_target(vx, vy, wz)

    def step(self, t: float, q: np.ndarray, v: np.ndarray):
        """One control tick at time t (s) from the measured Pinocchio state: a TickResult."""
        import time

        from cfmpc.errors import SolverError
        from cfmpc.sim.types import TickResult

        t_start = time.perf_counter()
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            raise SolverError("controller: the measured state contains NaN or inf")
        t_meas = t
        if self._delay > 0.0 and self._plan is not None:
            t, q, v = self._predict(t, q, v, self._delay)
        ref, wb, srb = self.builder.build(t, q, v)
        self.writer.write(self.data, wb, srb)
        self.solver.set_x0(np.concatenate([np.zeros(self.robot.nv), v]))
        if self._plan is None:
            self.solver.warm_start(*self._initial_guess(q, v))
        else:
            # the solver's iterate u is the last solution's (sent again after a failed solve)
            self.solver.warm_start(self._recharted_guess(q),
                                   None if self._solved else self._plan[3])
        t_prep = time.perf_counter()
        res = self.solver.solve()
        t_solve = time.perf_counter()
        ok = res.status in (0, 2) and all(np.all(np.isfinite(u)) for u in res.u)
        self._solved = ok
        fallback = None
        if ok:
            tau = np.asarray(res.u[0][: self.robot.nj], dtype=float).copy()
            self._plan_x = np.concatenate(res.x)
            self._plan = (t, q.copy(), np.split(self._plan_x, self._x_split),
                          [u.copy() for u in res.u])
            self.failures = 0
        else:
            self.failures += 1
            self.fallbacks += 1
            fallback = f"status {res.status}" if res.status not in (0, 2) else "non-finite"
            if self.cfg.controller.fallback == "abort":
                raise SolverError(f"controller: solve failed at t = {t:.3f} s ({fallback})")
            if self.failures > self.cfg.controller.max_consecutive_failures:
                raise SolverError(
                    f"controller: {self.failures} consecutive failed solves (last: {fallback})")
            tau = self._fallback_tau(t_meas, v)
        tau = np.clip(tau, self.robot.tau_min, self.robot.tau_max)
        self._last_tau = tau
        t_end = time.perf_counter()
        if self._realtime:
            self._update_delay(t_end - t_start)
        timing = {f"solver_{k}": v for k, v in dataclasses.asdict(res.timing).items()}
        timing.update(prepare=t_prep - t_start, solve_call=t_solve - t_prep,
                      finish=t_end - t_solve)
        nwb = self.n_wb
        predicted = {"x_wb": np.stack(res.x[: nwb + 1]), "u_wb": np.stack(res.u[:nwb])}
        if self.n_srb:
            predicted["x_srb"] = np.stack(res.x[nwb + 1:])
            predicted["u_srb"] = np.stack(res.u[nwb + 1: -1])
        return TickResult(
            tau=tau, ok=ok, status=int(res.status), sqp_iter=int(res.sqp_iter),
            cost=float(res.cost), solve_s=t_end - t_start, timing=timing, fallback=fallback,
            predicted=predicted, contact_plan=ref.contact[0].copy(),
        )


def make_controller(robot: Robot, cfg: Config) -> Controller:
    """The controller `cfmpc walk` and the experiments use."""
    return Controller(robot, cfg)
