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

import os
from dataclasses import dataclass, field

import numpy as np

from cfmpc.config import Config
from cfmpc.controller.reference_math import (
    TICK_INPUTS,
    TICK_OUTPUTS,
    ReferenceConstants,
    swing_xy_shape,
    tick_function,
)
from cfmpc.errors import RobotError
from cfmpc.gait.reference import GaitReference, HorizonSampler
from cfmpc.kinematics import SymbolicKinematics
from cfmpc.robot import SIDES, Robot
from cfmpc.solver.compiled import CompiledFunction
from cfmpc.solver.program import Call

__all__ = ["Tick", "References", "swing_xy_shape"]


#: Positions in TICK_INPUTS of what References.load_commanded writes, in its order.
_COMMANDED_AT = tuple(TICK_INPUTS.index(n) for n in (
    "t", "base_vel", "base_height", "base_xy", "base_yaw", "velocity_offset"))
#: Positions in TICK_INPUTS of the gait clock's node times and the ground estimate.
_GROUND_AT = tuple(TICK_INPUTS.index(n) for n in (
    "tau", "support_z", "liftoff_z", "landing", "ground_z"))


@dataclass
class Tick:
    """The quantities the term writers read for one tick (rows: horizon gait rows 0..n).

    t (s), q0, v0 (Pinocchio state); gait: the GaitReference of t (sampled in numpy on first
    access; the tick's own schedule values come from the compiled function); contact,
    approach (n+1, 2) bool; pose, vel_ref (n+1, 6): base pose residual and base-frame velocity
    references; foot_height_ref (n+1, 2) (m); held_vals (n+1, 6): held support height,
    roll, pitch of each foot (0 where not held); joint_pos_ref (nj,); joint_vel_ref (n_wb+1,
    nj); foot_vel_ref (n_wb+1, 6) world sole velocities (m/s); foot_pos_ref (n+1, 4): SRB foot
    xy references in the base frame (SRB rows); foot_yaw_ref (n+1, 2): sole yaw in the base frame
    (rad); h_max (m), fz_max (N).
    """

    t: float
    q0: np.ndarray
    v0: np.ndarray
    sampler: HorizonSampler = field(repr=False)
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
    foot_yaw_ref: np.ndarray
    h_max: float
    fz_max: float

    @property
    def gait(self) -> GaitReference:
        """The sampled GaitReference of this tick's time (numpy; not used by the tick)."""
        return self.sampler.sample(self.t)


class References:
    """Computes a :class:`Tick` from the measured state: one call of the compiled reference
    function (:mod:`cfmpc.controller.reference_math`) for every array of the horizon's nodes,
    the gait schedule at the node times included (HorizonSampler.sample_sx).

    What the robot and the gait fix (nominal foot placement, leg joint columns, gait timing)
    is a constant of the compiled function; the command, the integral action's
    ``velocity_offset`` and the state are its inputs.
    """

    def __init__(self, robot: Robot, cfg: Config, n_wb: int, dt_wb: float, fz_max: float,
                 foot_nominal_xy: np.ndarray, *, kin: SymbolicKinematics | None = None,
                 cache_dir: str | os.PathLike[str] | None = None) -> None:
        self.robot = robot
        standing = float(robot.q_stand[2])
        self.sampler = HorizonSampler.from_config(cfg.gait, cfg.horizon, cfg.target,
                                                  standing_height=standing)
        self.n_wb = n_wb
        self._h_max = cfg.constraints.h_max
        self._fz_max = fz_max
        #: added to the commanded planar velocity (heading frame, m/s) in the base velocity
        #: reference (the controller's integral action); 0 = the command
        self.velocity_offset = np.zeros(2)
        #: the gait clock's time of the tick (s; cfmpc.gait.clock), None = the tick's time
        self.gait_time: float | None = None
        #: the ground estimate the references follow (cfmpc.controller.terrain; m, rad):
        #: support_z (2,) under each standing sole, liftoff_z (2,) and landing (2, 3) (height,
        #: roll, pitch) of each foot's swing, ground_z (1,) under the base; 0 = the flat floor
        self.ground = {"support_z": np.zeros(2), "liftoff_z": np.zeros(2),
                       "landing": np.zeros((2, 3)), "ground_z": np.zeros(1)}
        # leg joint columns of v per side (the columns a sole Jacobian depends on)
        t_stand = robot.whole_body_terms(robot.q_stand, np.zeros(robot.nv))
        leg_cols = []
        for s in SIDES:
            cols = np.flatnonzero(np.abs(t_stand.J_contact[s][:, 6:]).sum(axis=0) > 1e-12) + 6
            if cols.size != 6:
                raise RobotError(f"robot '{robot.name}': the {s} sole depends on {cols.size} "
                                 "joints, the controller expects a 6-joint leg")
            leg_cols.append(cols)
        gait, ctl = cfg.gait, cfg.controller
        walking = gait.kind == "walk"
        self.constants = ReferenceConstants(
            n1=cfg.horizon.n + 1, n_wb=n_wb, nq=robot.nq, nv=robot.nv, dt_wb=dt_wb,
            walking=walking, swing_speed=gait.cycle_time / gait.swing_time if walking else 0.0,
            stance_time=gait.stance_time, swing_time=gait.swing_time,
            approach_time=ctl.approach_time or None, q_stand_joints=robot.q_stand[7:].copy(),
            foot_nominal_xy=np.asarray(foot_nominal_xy, float).reshape(4),
            leg_cols=(leg_cols[0], leg_cols[1]), ground_height=ctl.support_depth_max,
            ground_angle=ctl.support_tilt_max, touch_height=ctl.touch_height,
            swing_height=gait.swing_height)
        kin = kin or SymbolicKinematics.from_robot(robot)
        self.function, ins, outs = tick_function(kin, self.constants, self.sampler.sample_sx)
        self._compiled = CompiledFunction(self.function, ins, outs, cache_dir)
        self._commanded_last: list[np.ndarray] | None = None  # what load_commanded wrote

    def tick(self, t: float, q0: np.ndarray, v0: np.ndarray, jc: list[np.ndarray],
             sole_rot: list[np.ndarray]) -> Tick:
        """All references of the tick at time t (s) from the state (q0, v0); jc: the LOCAL sole
        Jacobians at q0 (left, right); sole_rot: their rotations (world from sole).

        Base (eqs. 6, 13): the planar motion is the commanded one (unicycle integration of
        vx, vy, wz from the base at t0); height, roll and pitch approach their targets along
        e^(-t/tau) from the measured values with the matching velocity references (with a
        step in the pose reference and zero velocity references the velocity terms oppose
        every correction and, in the short WB horizon, defer it to the SRB phase, which the
        applied first input never executes; tau = controller.approach_time). Joint
        velocities: the rates that realise the base velocity reference with each sole at its
        reference velocity (each leg's 6x6 block of the sole Jacobian), so Table I's joint-
        velocity weight regularises deviations from the commanded motion. Swing soles:
        horizontal velocity ``swing_speed * swing_xy_shape(s)`` times the commanded world
        velocity, vertical the arc's. Sole yaw in the base frame (the foot_yaw cost): the base
        turns over a standing sole from +wz T_st/2 at touchdown to -wz T_st/2 at lift-off, a
        swing sole turns back (0 without a yaw rate). SRB feet (base frame): below the hip at
        mid-stance, moving back by v T_st over a stance and forward again over a swing (the yaw
        rate is not accounted for).

        Contact kinematics (eqs. 4, 5, 10): a foot standing at t keeps, until it lifts off,
        the height, roll and pitch it has at node 1, q1 = q0 (+) dt_wb v0 (the soft-contact
        penetration and tilt MuJoCo shows, within controller.support_depth_max /
        support_tilt_max; 0 for a sole above controller.touch_height; holding the pose of q0
        would leave an uncontrollable violation on every stance row); after a touchdown in
        the horizon the targets are the flat ground, 0."""
        out = dict(zip(TICK_OUTPUTS, self._compiled(*self._inputs(t, q0, v0, jc, sole_rot)),
                       strict=True))
        out["contact"] = out["contact"] > 0.5
        out["approach"] = out["approach"] > 0.5
        return Tick(t=t, q0=q0, v0=v0, sampler=self.sampler, h_max=self._h_max,
                    fz_max=self._fz_max, **out)

    def _inputs(self, t, q0, v0, jc, sole_rot) -> tuple:
        nodes, base_vel, base_height, base_xy, base_yaw = self.sampler.commanded(t)
        g = self.ground
        return (q0, v0, jc[0], jc[1], sole_rot[0], sole_rot[1], nodes, base_vel, base_height,
                base_xy, base_yaw, self.velocity_offset, self._gait_nodes(t, nodes),
                g["support_z"], g["liftoff_z"], g["landing"], g["ground_z"])

    def _gait_nodes(self, t: float, nodes: np.ndarray) -> np.ndarray:
        """The gait clock's node times of a tick at t (s) with node times ``nodes``."""
        return nodes if self.gait_time is None else self.sampler.node_times(self.gait_time)

    def bind(self, fields: dict[str, np.ndarray]) -> None:
        """Write the tick's fields (the arrays of a :class:`Tick`, contact and approach as
        1.0 / 0.0) into ``fields`` (name -> array, e.g. the term writer's input buffers) on
        every :meth:`tick_bound`; h_max and fz_max, constants, are written now."""
        self._compiled.bind([fields[name] for name in TICK_OUTPUTS])
        for name, value in (("h_max", self._h_max), ("fz_max", self._fz_max)):
            if name in fields:
                fields[name][...] = value

    @property
    def inputs(self) -> dict[str, np.ndarray]:
        """The compiled function's input buffers by name (TICK_INPUTS), for a tick program's
        producers to write in place."""
        return dict(zip(TICK_INPUTS, self._compiled.inputs, strict=True))

    def program_step(self) -> Call:
        """:meth:`tick_bound`'s evaluation as a tick program step (cfmpc.solver.program): it
        reads :attr:`inputs`, which :meth:`load_commanded` and the program's copies fill."""
        return Call(self._compiled, "references")

    def load_commanded(self, t: float) -> None:
        """Write the inputs a tick program does not: the node times, the commanded base
        motion from time t (s) (rewritten only after the command changed) and the velocity
        offset."""
        ins = self._compiled.inputs
        nodes, *motion = self.sampler.commanded(t)
        ins[_COMMANDED_AT[0]][...] = nodes
        last = self._commanded_last
        if last is None or any(a is not b for a, b in zip(motion, last, strict=True)):
            for k, value in zip(_COMMANDED_AT[1:5], motion, strict=True):
                ins[k][...] = value
            self._commanded_last = motion
        ins[_COMMANDED_AT[5]][...] = self.velocity_offset
        ins[_GROUND_AT[0]][...] = self._gait_nodes(t, nodes)
        for k, name in zip(_GROUND_AT[1:], ("support_z", "liftoff_z", "landing", "ground_z"),
                           strict=True):
            ins[k][...] = self.ground[name]

    def tick_bound(self, t: float, q0: np.ndarray, v0: np.ndarray, jc: list[np.ndarray],
                   sole_rot: list[np.ndarray]) -> None:
        """:meth:`tick` into the bound arrays (:meth:`bind`)."""
        self._compiled.load_inputs(self._inputs(t, q0, v0, jc, sole_rot))
        self._compiled.run_bound()
