"""The simulated plant of one run (:class:`Plant`): the robot's MuJoCo model edited by a
:class:`~cfmpc.sim.perturb.Perturbation` (mass, inertia, joints, actuators, ground, terrain),
the ground the loop judges falls on, and the sensor model between the true state and the
controller (state delay, noise). The nominal robot's model is copied, never changed; the
perturbation's meaning: :mod:`cfmpc.sim.perturb`.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from cfmpc.config import Config
from cfmpc.lie import integrate
from cfmpc.robot import Robot, mj_to_pin_q, mj_to_pin_v
from cfmpc.sim.perturb import Perturbation
from cfmpc.sim.terrain import add_terrain, check_fits, start_pose
from cfmpc.sim.types import SimError
from cfmpc.terrain import Terrain, TerrainError

__all__ = ["Plant", "plant_for"]

_MIN_MASS = 1e-4  # kg: a body lighter than this after a mass change is an error


# ---------------------------------------------------------------------------------------------
# model edits


def _quat_wxyz_to_matrix(q: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(q, dtype=float))
    return out.reshape(3, 3)


def _matrix_to_quat_wxyz(R: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.zeros(4)
    mujoco.mju_mat2Quat(out, np.ascontiguousarray(R, dtype=float).ravel())
    return out


def _body_inertia(m: mujoco.MjModel, b: int) -> NDArray[np.float64]:
    """Full inertia (kg m^2) of body b about its CoM, in the body frame."""
    R = _quat_wxyz_to_matrix(m.body_iquat[b])
    return R @ np.diag(m.body_inertia[b]) @ R.T


def _set_body_inertia(m: mujoco.MjModel, b: int, inertia: NDArray[np.float64], where: str) -> None:
    vals, vecs = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if vals[0] <= 0.0 or vals[0] + vals[1] < vals[2] * (1.0 - 1e-9):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
        raise SimError(f"{where}: body {name!r} gets a non-physical inertia {vals.tolist()}")
    if np.linalg.det(vecs) < 0.0:
        vecs[:, 0] = -vecs[:, 0]
    m.body_inertia[b] = vals
    m.body_iquat[b] = _matrix_to_quat_wxyz(vecs)


def _skew_inertia(d: NDArray[np.float64]) -> NDArray[np.float64]:
    """Parallel-axis term |d|^2 I - d d^T (m^2)."""
    return float(d @ d) * np.eye(3) - np.outer(d, d)


def _welded_to(m: mujoco.MjModel, base: int) -> list[int]:
    """The base body and every body rigidly attached to it (no joint in between)."""
    out = [base]
    for b in range(m.nbody):
        if b == base or m.body_jntnum[b] != 0:
            continue
        p = b
        while p not in (0, base) and m.body_jntnum[p] == 0:
            p = int(m.body_parentid[p])
        if p == base:
            out.append(b)
    return out


def _apply_payload(m: mujoco.MjModel, robot: Robot, p: Perturbation) -> None:
    dm = (p.payload_ratio - 1.0) * robot.mass
    if dm == 0.0:
        return
    base = robot.mj_base_body_id
    offset = np.asarray(p.payload_offset, dtype=float)
    if dm > 0.0:
        mb, cb = float(m.body_mass[base]), m.body_ipos[base].copy()
        mt = mb + dm
        c = (mb * cb + dm * offset) / mt
        inertia = _body_inertia(m, base) + mb * _skew_inertia(cb - c) + dm * _skew_inertia(
            offset - c
        )
        m.body_mass[base] = mt
        m.body_ipos[base] = c
        _set_body_inertia(m, base, inertia, "payload_ratio")
        return
    # lighter than modelled: remove |dm| from the base composite
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    bodies = _welded_to(m, base)
    Rb, pb = d.xmat[base].reshape(3, 3), d.xpos[base]
    masses = np.array([m.body_mass[b] for b in bodies])
    com = sum(mi * (Rb.T @ (d.xipos[b] - pb)) for mi, b in zip(masses, bodies, strict=True))
    mc = float(masses.sum())
    com = com / mc
    left = mc + dm
    if left < _MIN_MASS * len(bodies):
        raise SimError(
            f"payload_ratio: {p.payload_ratio!r} removes {-dm:.3f} kg, more than the base's "
            f"{mc:.3f} kg"
        )
    k = left / mc
    shift = -dm / left * (com - offset)  # base frame: the composite CoM moves away from it
    for b in bodies:
        m.body_mass[b] *= k
        m.body_inertia[b] *= k
        R_frame = d.xmat[b].reshape(3, 3)  # world from body frame
        m.body_ipos[b] += R_frame.T @ (Rb @ shift)


def _apply_link_error(m: mujoco.MjModel, p: Perturbation) -> None:
    if p.link_error == 0.0:
        return
    rng = np.random.default_rng([p.seed, 7177])
    e = p.link_error
    for b in range(1, m.nbody):
        if m.body_mass[b] <= 0.0:
            continue
        m.body_mass[b] *= rng.uniform(1.0 - e, 1.0 + e)
        m.body_inertia[b] *= rng.uniform(1.0 - e, 1.0 + e)


def _ids_by_name(m: mujoco.MjModel) -> dict[tuple[int, str], int]:
    out = {}
    for obj, n in (
        (mujoco.mjtObj.mjOBJ_BODY, m.nbody),
        (mujoco.mjtObj.mjOBJ_GEOM, m.ngeom),
        (mujoco.mjtObj.mjOBJ_SITE, m.nsite),
        (mujoco.mjtObj.mjOBJ_JOINT, m.njnt),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu),
        (mujoco.mjtObj.mjOBJ_KEY, m.nkey),
    ):
        for i in range(n):
            name = mujoco.mj_id2name(m, obj, i)
            if name:
                out[(int(obj), name)] = i
    return out


def _build_model(
    robot: Robot, p: Perturbation, terrain: Terrain, timestep: float
) -> tuple[mujoco.MjModel, list[int]]:
    """The perturbed MjModel on ``terrain`` and its ground geom ids (floor first)."""
    spec = robot.make_mj_spec()
    names = add_terrain(spec, terrain)
    if p.torque_delay > 0.0:
        n = math.ceil(p.torque_delay / timestep - 1e-9) + 2
        for act in spec.actuators:
            act.delay = float(p.torque_delay)
            act.nsample = int(n)
            act.interp = 0  # zero-order hold: the control that was set at t - delay
    try:
        m = spec.compile()
    except Exception as exc:  # pragma: no cover - the robot compiled before
        raise SimError(f"perturbation: the perturbed model does not compile: {exc}") from exc
    # every id the robot (and the loop) uses must be unchanged
    nominal = _ids_by_name(robot.mj_model)
    mine = _ids_by_name(m)
    moved = [k for k, i in nominal.items() if mine.get(k) != i]
    if moved:  # pragma: no cover - terrain sits in a new last body
        raise SimError(f"perturbation: building the plant moved the ids of {moved[:3]}")
    m.opt.timestep = timestep
    ground = [robot.mj_floor_geom_id] + [mine[(int(mujoco.mjtObj.mjOBJ_GEOM), n)] for n in names]
    for g in names:
        gid = mine[(int(mujoco.mjtObj.mjOBJ_GEOM), g)]
        m.geom_friction[gid] = m.geom_friction[robot.mj_floor_geom_id]
    _apply_payload(m, robot, p)
    _apply_link_error(m, p)
    scalar = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    joints = [j for j in range(m.njnt) if int(m.jnt_type[j]) in scalar]
    for j in joints:
        dof = int(m.jnt_dofadr[j])
        m.dof_damping[dof] += p.joint_damping
        m.dof_frictionloss[dof] += p.joint_friction
    if p.torque_scale != 1.0:
        m.actuator_gainprm[:, 0] *= p.torque_scale
    if p.friction is not None or p.floor_timeconst is not None or names:
        for gid in ground:
            m.geom_priority[gid] = 1
            if p.friction is not None:
                m.geom_friction[gid, 0] = p.friction
            if p.floor_timeconst is not None:
                m.geom_solref[gid] = (p.floor_timeconst, p.floor_dampratio)
    d = mujoco.MjData(m)
    mujoco.mj_setConst(m, d)
    for b in range(1, robot.mj_model.nbody):
        if m.body_mass[b] < _MIN_MASS and robot.mj_model.body_mass[b] >= _MIN_MASS:
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
            raise SimError(f"perturbation: body {name!r} ends with mass {m.body_mass[b]!r} kg")
    return m, ground


# ---------------------------------------------------------------------------------------------
# the plant


class Plant:
    """One run's simulated plant: the perturbed model, the ground and the sensor model.

    robot: the nominal robot (its model is copied, never changed); perturbation: what differs
    (its terrain specs become :attr:`terrain`, the scene placed at the robot's start pose);
    timestep: the physics step (s) the run uses (the state delay is a whole number of steps).
    The loop calls :meth:`reset` at the run start, :meth:`record` after every physics step
    when :attr:`per_step` is true, and :meth:`measure` at every tick.
    """

    def __init__(self, robot: Robot, perturbation: Perturbation, timestep: float) -> None:
        self.robot = robot
        self.perturbation = perturbation
        self.timestep = float(timestep)
        try:
            self.terrain = Terrain(perturbation.terrain, start_pose(robot))
        except TerrainError as exc:
            raise SimError(str(exc)) from None
        check_fits(robot, self.terrain)
        self.model, ground = _build_model(robot, perturbation, self.terrain, self.timestep)
        self.ground_geoms: tuple[int, ...] = tuple(ground)
        self.delay_steps = round(perturbation.state_delay / self.timestep)
        self.per_step = self.delay_steps > 0
        self._buffer: collections.deque[tuple[NDArray[np.float64], NDArray[np.float64]]] = (
            collections.deque(maxlen=self.delay_steps + 1)
        )
        self._noise = perturbation.noise
        self._rng = np.random.default_rng([perturbation.seed, 4242])

    def describe(self) -> dict[str, Any]:
        """The perturbation and the plant's resulting figures (JSON): total mass (kg), the
        ground geoms, the terrain scene (:meth:`cfmpc.terrain.Terrain.to_dict`; what a replay
        rebuilds the ground from)."""
        return {
            "perturbation": self.perturbation.to_dict(),
            "terrain": self.terrain.to_dict(),
            "mass_kg": float(np.sum(self.model.body_mass)),
            "nominal_mass_kg": float(self.robot.mass),
            "ground_geoms": list(self.ground_geoms),
            "state_delay_steps": self.delay_steps,
        }

    def ground_height(self, x: float, y: float) -> float:
        """Ground height (m) under world (x, y) (m)."""
        return float(self.terrain.height(x, y))

    def reset(self, data: mujoco.MjData) -> None:
        """Start of a run at ``data``'s state: empty the delay buffer, reseed the noise."""
        self._buffer.clear()
        self._buffer.append((data.qpos.copy(), data.qvel.copy()))
        self._rng = np.random.default_rng([self.perturbation.seed, 4242])

    def record(self, data: mujoco.MjData) -> None:
        """Keep the state after a physics step (only needed with a state delay)."""
        self._buffer.append((data.qpos.copy(), data.qvel.copy()))

    def measure(
        self, qpos: NDArray[np.float64], qvel: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The Pinocchio state (q, v) the controller receives now, from the true MuJoCo state
        (qpos, qvel): delayed by ``state_delay`` and with the sensor noise added."""
        if self.per_step and self._buffer:
            qpos, qvel = self._buffer[0]
        q, v = mj_to_pin_q(qpos), mj_to_pin_v(qpos, qvel)
        n = self._noise
        if not n.any:
            return q, v
        rng, nj = self._rng, self.robot.nj
        q = q.copy()
        v = v.copy()
        if n.base_rot > 0.0:  # R Exp(noise): a rotation in the base frame
            dq = np.zeros(6)
            dq[3:] = rng.normal(0.0, n.base_rot, 3)
            q[3:7] = integrate(q[:7], dq)[3:7]
        if n.joint_pos > 0.0:
            q[7:] += rng.normal(0.0, n.joint_pos, nj)
        if n.base_linvel > 0.0:
            v[0:3] += rng.normal(0.0, n.base_linvel, 3)
        if n.base_angvel > 0.0:
            v[3:6] += rng.normal(0.0, n.base_angvel, 3)
        if n.joint_vel > 0.0:
            v[6:] += rng.normal(0.0, n.joint_vel, nj)
        return q, v


def plant_for(
    robot: Robot, cfg: Config, perturbation: Perturbation | None = None
) -> Plant | None:
    """The plant of a run of ``cfg``: ``perturbation`` (default: the nominal plant) on the
    terrain of ``sim.terrain``, unless the perturbation names its own terrain (a terrain
    scenario of the robustness suite replaces it). None for the nominal plant on the flat
    floor (the loop then simulates the robot's own model)."""
    p = perturbation if perturbation is not None else Perturbation()
    if not p.terrain and cfg.sim.terrain:
        p = dataclasses.replace(p, terrain=tuple(cfg.sim.terrain))
    if perturbation is None and not p.terrain:
        return None
    return Plant(robot, p, cfg.sim.timestep)
