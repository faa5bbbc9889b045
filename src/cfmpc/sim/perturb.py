"""What makes the simulated plant differ from the controller's nominal model: a
:class:`Perturbation`.

A :class:`Perturbation` names what differs; :class:`cfmpc.sim.plant.Plant` builds it for one
run. Everything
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
* Latency and noise (the measurement; ``Plant.measure``):

  - ``state_delay`` (s): the controller receives the state of that long ago (a ring buffer of
    physics-step states; the run's initial state before that much history exists).
  - ``torque_delay`` (s): MuJoCo's actuator delay (``actuator_delay``, zero-order hold of the
    control history): a torque acts that long after it was commanded.
  - ``noise`` (:class:`SensorNoise`): white Gaussian noise, fresh at every tick, on the joint
    positions and velocities and the base orientation (a rotation in the base frame), angular
    velocity (base frame) and linear velocity (base frame); seeded by ``seed``.
* Contact (ground geoms get ``priority`` 1, so their parameters govern every contact):

  - ``friction``: sliding friction coefficient of the ground (-);
  - ``terrain``: terrain specs (:mod:`cfmpc.terrain.spec`, e.g. ``("slope:5,0.55",)``),
    the scene :class:`cfmpc.terrain.Terrain` placed at the robot's start (none: the flat
    floor);
  - ``floor_timeconst`` (s) / ``floor_dampratio`` (-): the ground's ``solref`` (a soft floor;
    MuJoCo's default is 0.02 s, 1).

The plant also tells the loop which geoms are ground (``Plant.ground_geoms``) and the ground
height under a point (``Plant.ground_height``), so falls are judged on any terrain.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from cfmpc.config import from_mapping, to_dict
from cfmpc.terrain import TerrainError, parse_specs

__all__ = [
    "SensorNoise",
    "NOMINAL_NOISE",
    "NOISE_SOURCES",
    "Perturbation",
    "perturbation_from_mapping",
]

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
class Perturbation:
    """What makes the simulated plant differ from the nominal model (see the module doc).

    Defaults are the nominal plant. Units: payload_offset m (base frame), joint_damping
    N m s/rad, joint_friction N m, state_delay / torque_delay / floor_timeconst s; ratios and
    coefficients dimensionless; ``friction`` None keeps the robot's own; ``terrain``: specs.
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
    terrain: tuple[str, ...] = ()
    floor_timeconst: float | None = None
    floor_dampratio: float = 1.0
    seed: int = 0

    def validate(self) -> None:
        """Ranges: positive ratios and scales, non-negative delays, damping and friction;
        well-formed terrain specs."""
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
        try:
            parse_specs(self.terrain)
        except TerrainError as exc:
            raise ValueError(f"terrain: {exc}") from None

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
