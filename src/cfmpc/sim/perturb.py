"""The simulated plant when it differs from the controller's nominal model: a :class:`Plant`.

A :class:`Perturbation` names what differs; :class:`Plant` builds it for one run. Everything
happens in the simulator: the MuJoCo model is a modified copy of the robot's, the measurement
the controller receives passes through a sensor model, and the controller (built from the
nominal robot) is never touched.

* Model mismatch (the compiled MjModel is edited, then ``mj_setConst``):

  - ``payload_ratio`` r: the robot's total mass becomes r M (M the nominal mass). The payload
    is a point mass (r - 1) M at ``payload_offset`` (m, base frame). r > 1 adds it to the base
    body (parallel-axis inertia); r < 1 removes |r - 1| M from the base and the bodies welded
    to it (their masses and inertias scaled by the same factor, their centres of mass shifted
    so that the composite's moves as if the point mass had been taken away at the offset).
  - ``link_error`` e: every body's mass and (separately) its principal inertias are scaled by
    seeded factors uniform in [1 - e, 1 + e] (seed ``seed``).
  - ``joint_damping`` (N m s/rad) and ``joint_friction`` (N m, MuJoCo ``frictionloss``) are
    added to every joint; ``torque_scale`` multiplies every actuator's gain (applied torque =
    scale x commanded; a torque-constant error).
* Latency and noise (the measurement; :meth:`Plant.measure`):

  - ``state_delay`` (s): the controller receives the state of that long ago (a ring buffer of
    physics-step states; the run's initial state before that much history exists).
  - ``torque_delay`` (s): MuJoCo's actuator delay (``actuator_delay``, zero-order hold of the
    control history): a torque acts that long after it was commanded.
  - ``noise`` (:class:`SensorNoise`): white Gaussian noise, fresh at every tick, on the joint
    positions and velocities and the base orientation (a rotation in the base frame), angular
    velocity (base frame) and linear velocity (base frame); seeded by ``seed``.
* Contact (ground geoms get ``priority`` 1, so their parameters govern every contact):

  - ``friction``: sliding friction coefficient of the ground (-);
  - ``terrain`` (:class:`Terrain`): a slope or a step starting ``start_x`` ahead of the
    origin; the rest of the ground stays at z = 0;
  - ``floor_timeconst`` (s) / ``floor_dampratio`` (-): the ground's ``solref`` (a soft floor;
    MuJoCo's default is 0.02 s, 1).

The plant also tells the loop which geoms are ground (:attr:`Plant.ground_geoms`) and the
ground height under a point (:meth:`Plant.ground_height`), so falls are judged on any terrain.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from cfmpc.config import from_mapping, to_dict
from cfmpc.robot import Robot, mj_to_pin_q, mj_to_pin_v
from cfmpc.sim.types import SimError

__all__ = [
    "SensorNoise",
    "NOMINAL_NOISE",
    "NOISE_SOURCES",
    "Terrain",
    "Perturbation",
    "Plant",
    "perturbation_from_mapping",
]

_MIN_MASS = 1e-4  # kg: a body lighter than this after a mass change is an error
_TERRAIN_LENGTH = 8.0  # m: how far a slope or step extends beyond start_x
_TERRAIN_WIDTH = 8.0  # m
_THICK = 0.5  # m: thickness of the terrain boxes


@dataclasses.dataclass(frozen=True, slots=True)
class SensorNoise:
    """Standard deviations of white Gaussian measurement noise, drawn anew at every tick.

    joint_pos (rad), joint_vel (rad/s), base_rot (rad, per axis of a rotation vector in the
    base frame), base_angvel (rad/s, base frame), base_linvel (m/s, base frame).
    """

    joint_pos: float = 0.0
    joint_vel: float = 0.0
    base_rot: float = 0.0
    base_angvel: float = 0.0
    base_linvel: float = 0.0

    def validate(self) -> None:
        """Every standard deviation >= 0."""
        for f in dataclasses.fields(self):
            if getattr(self, f.name) < 0.0:
                raise ValueError(f"{f.name}: must be >= 0, got {getattr(self, f.name)!r}")

    def __post_init__(self) -> None:
        self.validate()

    def scaled(self, k: float) -> SensorNoise:
        """Every level times k (-)."""
        return SensorNoise(*(k * getattr(self, f.name) for f in dataclasses.fields(self)))

    @property
    def any(self) -> bool:
        """Whether any level is non-zero."""
        return any(getattr(self, f.name) > 0.0 for f in dataclasses.fields(self))


#: IMU / estimator-like noise levels (1 sigma, white, per 10 ms tick); see NOISE_SOURCES.
NOMINAL_NOISE = SensorNoise(
    joint_pos=5e-4, joint_vel=0.02, base_rot=3.5e-3, base_angvel=0.01, base_linvel=0.02
)

#: Where each level of :data:`NOMINAL_NOISE` comes from (orders of magnitude of common parts).
NOISE_SOURCES: dict[str, str] = {
    "joint_pos": "5e-4 rad: about 2 counts of a 14-bit absolute joint encoder "
    "(2 pi / 2^14 = 3.8e-4 rad per count)",
    "joint_vel": "0.02 rad/s: encoder positions differentiated at 1 kHz and low-pass filtered "
    "(~100 Hz), as motor drivers report them",
    "base_rot": "3.5e-3 rad (0.2 deg): the dynamic roll/pitch accuracy class of industrial "
    "MEMS attitude filters (e.g. Xsens MTi-600 series datasheets: 0.2 deg RMS)",
    "base_angvel": "0.01 rad/s: MEMS gyro noise density ~0.014 deg/s/sqrt(Hz) (Bosch BMI088 "
    "datasheet) over a ~500 Hz bandwidth, 0.3 deg/s = 0.005 rad/s, doubled for vibration",
    "base_linvel": "0.02 m/s: the velocity error of kinematic-inertial legged-robot "
    "estimators (leg odometry fused with an IMU; a few cm/s, e.g. Bloesch et al., RSS 2012)",
}


@dataclasses.dataclass(frozen=True, slots=True)
class Terrain:
    """Uneven ground ahead of the robot: flat at z = 0 for x < ``start_x`` (m), then a
    ``slope`` (rad, positive = uphill along +x) or a ``step`` (m, positive = up), not both."""

    slope: float = 0.0
    step: float = 0.0
    start_x: float = 0.3

    def validate(self) -> None:
        """|slope| < 0.5 rad, |step| <= 0.2 m, not both, start_x > 0."""
        if abs(self.slope) >= 0.5:
            raise ValueError(f"slope: must be in (-0.5, 0.5) rad, got {self.slope!r}")
        if abs(self.step) > 0.2:
            raise ValueError(f"step: must be in [-0.2, 0.2] m, got {self.step!r}")
        if self.slope != 0.0 and self.step != 0.0:
            raise ValueError("step: give a slope or a step, not both")
        if self.start_x <= 0.0:
            raise ValueError(f"start_x: must be > 0 m, got {self.start_x!r}")

    def __post_init__(self) -> None:
        self.validate()

    @property
    def flat(self) -> bool:
        """No slope and no step."""
        return self.slope == 0.0 and self.step == 0.0

    def height(self, x: float, y: float = 0.0) -> float:
        """Ground height (m) at world (x, y) (m)."""
        if x < self.start_x or self.flat:
            return 0.0
        if self.step != 0.0:
            return self.step
        return (min(x, self.start_x + _TERRAIN_LENGTH) - self.start_x) * math.tan(self.slope)


@dataclasses.dataclass(frozen=True, slots=True)
class Perturbation:
    """What makes the simulated plant differ from the nominal model (see the module doc).

    Defaults are the nominal plant. Units: payload_offset m (base frame), joint_damping
    N m s/rad, joint_friction N m, state_delay / torque_delay / floor_timeconst s; ratios and
    coefficients dimensionless; ``friction`` None keeps the robot's own.
    """

    payload_ratio: float = 1.0
    payload_offset: tuple[float, float, float] = (0.05, 0.0, 0.1)
    link_error: float = 0.0
    joint_damping: float = 0.0
    joint_friction: float = 0.0
    torque_scale: float = 1.0
    state_delay: float = 0.0
    torque_delay: float = 0.0
    noise: SensorNoise = dataclasses.field(default_factory=SensorNoise)
    friction: float | None = None
    terrain: Terrain = dataclasses.field(default_factory=Terrain)
    floor_timeconst: float | None = None
    floor_dampratio: float = 1.0
    seed: int = 0

    def validate(self) -> None:
        """Ranges: positive ratios and scales, non-negative delays, damping and friction."""
        checks = (
            (self.payload_ratio > 0.0, "payload_ratio", "must be > 0"),
            (0.0 <= self.link_error < 1.0, "link_error", "must be in [0, 1)"),
            (self.joint_damping >= 0.0, "joint_damping", "must be >= 0 N m s/rad"),
            (self.joint_friction >= 0.0, "joint_friction", "must be >= 0 N m"),
            (self.torque_scale > 0.0, "torque_scale", "must be > 0"),
            (0.0 <= self.state_delay <= 1.0, "state_delay", "must be in [0, 1] s"),
            (0.0 <= self.torque_delay <= 1.0, "torque_delay", "must be in [0, 1] s"),
            (self.friction is None or self.friction > 0.0, "friction", "must be > 0"),
            (
                self.floor_timeconst is None or self.floor_timeconst > 0.0,
                "floor_timeconst",
                "must be > 0 s",
            ),
            (self.floor_dampratio > 0.0, "floor_dampratio", "must be > 0"),
            (self.seed >= 0, "seed", "must be >= 0"),
        )
        for ok, name, text in checks:
            if not ok:
                raise ValueError(f"{name}: {text}, got {getattr(self, name)!r}")

    def __post_init__(self) -> None:
        self.validate()

    @property
    def nominal(self) -> bool:
        """Whether nothing is perturbed."""
        return self == Perturbation(seed=self.seed)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON), readable by :func:`perturbation_from_mapping`."""
        return to_dict(self)


def perturbation_from_mapping(data: Any, where: str = "perturbation") -> Perturbation:
    """A :class:`Perturbation` from a mapping; unknown keys, wrong types and out-of-range
    values raise :class:`~cfmpc.errors.ConfigError` naming ``where`` and the key."""
    return from_mapping(Perturbation, data, where)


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


def _ground_box(
    body: Any, name: str, center: NDArray[np.float64], half: tuple[float, float, float],
    quat: NDArray[np.float64] | None = None,
) -> None:
    g = body.add_geom()
    g.name = name
    g.type = mujoco.mjtGeom.mjGEOM_BOX
    g.size = list(half)
    g.pos = [float(x) for x in center]
    if quat is not None:
        g.quat = [float(x) for x in quat]
    g.contype = 1
    g.conaffinity = 1
    g.rgba = [0.72, 0.72, 0.68, 1.0]


def _add_terrain(spec: Any, t: Terrain) -> tuple[list[str], float]:
    """Terrain boxes (in a new static body, last, so no existing id moves) and the floor
    plane's height (m)."""
    if t.flat:
        return [], 0.0
    body = spec.worldbody.add_body()
    body.name = "cfmpc_terrain"
    names: list[str] = []
    w = 0.5 * _TERRAIN_WIDTH
    x0, length = t.start_x, _TERRAIN_LENGTH
    if t.step != 0.0:
        h = t.step
        if h > 0.0:  # a raised block from start_x on; the floor plane stays at 0
            _ground_box(body, "cfmpc_step", np.array([x0 + 0.5 * length, 0.0, 0.5 * (h - _THICK)]),
                        (0.5 * length, w, 0.5 * (h + _THICK)))
            names.append("cfmpc_step")
            return names, 0.0
        # a step down: a platform with its top at 0 up to start_x, the floor plane at h
        _ground_box(body, "cfmpc_platform", np.array([x0 - 0.5 * length, 0.0, -0.5 * _THICK]),
                    (0.5 * length, w, 0.5 * _THICK))
        names.append("cfmpc_platform")
        return names, h
    th = t.slope
    R = np.array([[math.cos(th), 0.0, -math.sin(th)], [0.0, 1.0, 0.0],
                  [math.sin(th), 0.0, math.cos(th)]])  # local x -> (cos th, 0, sin th)
    quat = _matrix_to_quat_wxyz(R)
    edge = np.array([x0, 0.0, 0.0])  # top face's rear edge
    center = edge + R @ np.array([0.5 * length, 0.0, -0.5 * _THICK])
    _ground_box(body, "cfmpc_ramp", center, (0.5 * length, w, 0.5 * _THICK), quat)
    names.append("cfmpc_ramp")
    if th > 0.0:
        return names, 0.0
    _ground_box(body, "cfmpc_platform", np.array([x0 - 0.5 * length, 0.0, -0.5 * _THICK]),
                (0.5 * length, w, 0.5 * _THICK))
    names.append("cfmpc_platform")
    return names, length * math.tan(th) - 0.05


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
    robot: Robot, p: Perturbation, timestep: float
) -> tuple[mujoco.MjModel, list[int]]:
    """The perturbed MjModel and its ground geom ids (floor first)."""
    spec = robot.make_mj_spec()
    names, floor_z = _add_terrain(spec, p.terrain)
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
    m.geom_pos[robot.mj_floor_geom_id, 2] = floor_z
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


def _quat_mul_xyzw(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ])


def _exp_xyzw(w: NDArray[np.float64]) -> NDArray[np.float64]:
    th = float(np.linalg.norm(w))
    k = 0.5 if th < 1e-12 else math.sin(0.5 * th) / th
    return np.array([k * w[0], k * w[1], k * w[2], math.cos(0.5 * th)])


class Plant:
    """One run's simulated plant: the perturbed model, the ground and the sensor model.

    robot: the nominal robot (its model is copied, never changed); perturbation: what differs;
    timestep: the physics step (s) the run uses (the state delay is a whole number of steps).
    The loop calls :meth:`reset` at the run start, :meth:`record` after every physics step
    when :attr:`per_step` is true, and :meth:`measure` at every tick.
    """

    def __init__(self, robot: Robot, perturbation: Perturbation, timestep: float) -> None:
        self.robot = robot
        self.perturbation = perturbation
        self.timestep = float(timestep)
        self.model, ground = _build_model(robot, perturbation, self.timestep)
        self.ground_geoms: tuple[int, ...] = tuple(ground)
        self.terrain = perturbation.terrain
        self.delay_steps = round(perturbation.state_delay / self.timestep)
        self.per_step = self.delay_steps > 0
        self._buffer: collections.deque[tuple[NDArray[np.float64], NDArray[np.float64]]] = (
            collections.deque(maxlen=self.delay_steps + 1)
        )
        self._noise = perturbation.noise
        self._rng = np.random.default_rng([perturbation.seed, 4242])

    def describe(self) -> dict[str, Any]:
        """The perturbation and the plant's resulting figures (JSON): total mass (kg)."""
        return {
            "perturbation": self.perturbation.to_dict(),
            "mass_kg": float(np.sum(self.model.body_mass)),
            "nominal_mass_kg": float(self.robot.mass),
            "ground_geoms": list(self.ground_geoms),
            "state_delay_steps": self.delay_steps,
        }

    def ground_height(self, x: float, y: float) -> float:
        """Ground height (m) under world (x, y) (m)."""
        return self.terrain.height(x, y)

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
        if n.base_rot > 0.0:
            q[3:7] = _quat_mul_xyzw(q[3:7], _exp_xyzw(rng.normal(0.0, n.base_rot, 3)))
        if n.joint_pos > 0.0:
            q[7:] += rng.normal(0.0, n.joint_pos, nj)
        if n.base_linvel > 0.0:
            v[0:3] += rng.normal(0.0, n.base_linvel, 3)
        if n.base_angvel > 0.0:
            v[3:6] += rng.normal(0.0, n.base_angvel, 3)
        if n.joint_vel > 0.0:
            v[6:] += rng.normal(0.0, n.joint_vel, nj)
        return q, v
