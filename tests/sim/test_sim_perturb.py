"""The perturbed plant: model edits, terrain, delays and noise, all in the simulator only."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from sim_helpers import short

from cfmpc.errors import ConfigError
from cfmpc.robot import mj_to_pin_q, mj_to_pin_v
from cfmpc.sim import StandController, TickResult, simulate
from cfmpc.sim.perturb import (
    NOISE_SOURCES,
    NOMINAL_NOISE,
    Perturbation,
    SensorNoise,
    perturbation_from_mapping,
)
from cfmpc.sim.plant import Plant


def _plant(robot, **kw) -> Plant:
    return Plant(robot, Perturbation(**kw), 0.001)


def test_nominal_plant_is_the_robots_model(robot):
    plant = _plant(robot)
    m, m0 = plant.model, robot.mj_model
    assert m is not m0 and plant.ground_geoms == (robot.mj_floor_geom_id,)
    for name in ("body_mass", "body_inertia", "body_ipos", "dof_damping", "geom_friction",
                 "actuator_gainprm", "geom_solref"):
        np.testing.assert_array_equal(getattr(m, name), getattr(m0, name), err_msg=name)
    assert Perturbation().nominal and not Perturbation(joint_damping=1.0).nominal


def _composite_com(m, bodies) -> tuple[float, np.ndarray]:
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    mass = sum(m.body_mass[b] for b in bodies)
    com = sum(m.body_mass[b] * d.xipos[b] for b in bodies) / mass
    return mass, com


@pytest.mark.parametrize("ratio", [0.85, 1.25])
def test_payload_changes_the_total_mass_and_moves_the_com_as_a_point_mass(robot, ratio):
    offset = np.array([0.05, 0.0, 0.1])
    plant = _plant(robot, payload_ratio=ratio, payload_offset=tuple(offset))
    m, m0 = plant.model, robot.mj_model
    assert np.sum(m.body_mass) == pytest.approx(ratio * robot.mass, rel=1e-12)
    assert plant.describe()["mass_kg"] == pytest.approx(ratio * robot.mass)
    # the robot's CoM moves as if the point mass (ratio - 1) M were added at the offset
    everything = list(range(1, m.nbody))
    M0, c0 = _composite_com(m0, everything)
    M1, c1 = _composite_com(m, everything)
    d0 = mujoco.MjData(m0)
    mujoco.mj_kinematics(m0, d0)
    base = robot.mj_base_body_id
    point = d0.xpos[base] + d0.xmat[base].reshape(3, 3) @ offset
    dm = M1 - M0
    np.testing.assert_allclose(M1 * c1, M0 * c0 + dm * point, atol=1e-12)
    # legs untouched
    legs = [b for b in everything if m0.body_jntnum[b] > 0 and b != base]
    np.testing.assert_array_equal(m.body_mass[legs], m0.body_mass[legs])
    assert np.all(m.body_inertia[base] > 0)


def test_payload_larger_than_the_base_is_an_error(robot):
    from cfmpc.sim import SimError

    with pytest.raises(SimError, match="payload_ratio"):
        _plant(robot, payload_ratio=0.2)


def test_link_errors_are_seeded_and_bounded(robot):
    a = _plant(robot, link_error=0.2, seed=3).model
    b = _plant(robot, link_error=0.2, seed=3).model
    c = _plant(robot, link_error=0.2, seed=4).model
    m0 = robot.mj_model
    np.testing.assert_array_equal(a.body_mass, b.body_mass)
    assert not np.array_equal(a.body_mass, c.body_mass)
    ratio = a.body_mass[1:] / m0.body_mass[1:]
    assert np.all((ratio >= 0.8 - 1e-12) & (ratio <= 1.2 + 1e-12)) and np.ptp(ratio) > 0.05
    iratio = a.body_inertia[1:] / m0.body_inertia[1:]
    assert np.all((iratio >= 0.8 - 1e-12) & (iratio <= 1.2 + 1e-12))
    assert not np.allclose(iratio[:, 0], ratio)  # inertia errors drawn apart from mass errors


def test_damping_friction_torque_constant_and_contact_parameters(robot):
    p = _plant(robot, joint_damping=0.5, joint_friction=0.25, torque_scale=0.9, friction=0.4,
               floor_timeconst=0.08, floor_dampratio=0.7)
    m, m0 = p.model, robot.mj_model
    np.testing.assert_allclose(m.dof_damping[6:], m0.dof_damping[6:] + 0.5)
    np.testing.assert_array_equal(m.dof_damping[:6], 0.0)
    np.testing.assert_allclose(m.dof_frictionloss[6:], m0.dof_frictionloss[6:] + 0.25)
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], 0.9 * m0.actuator_gainprm[:, 0])
    floor = robot.mj_floor_geom_id
    assert m.geom_friction[floor, 0] == 0.4 and m.geom_priority[floor] == 1
    np.testing.assert_allclose(m.geom_solref[floor], (0.08, 0.7))
    foot = robot.mj_foot_geom_ids["left"]
    np.testing.assert_array_equal(m.geom_friction[foot], m0.geom_friction[foot])


def test_torque_delay_is_mujocos_actuator_delay(robot):
    m = _plant(robot, torque_delay=0.004).model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, robot.mj_stand_key_id)
    d.ctrl[:] = 0.0
    mujoco.mj_step(m, d)
    d.ctrl[0] = 5.0
    forces = []
    for _ in range(7):
        mujoco.mj_step(m, d)
        forces.append(float(d.actuator_force[0]))
    assert forces[:3] == [0.0, 0.0, 0.0] and forces[4:] == [5.0, 5.0, 5.0]


@pytest.mark.parametrize(
    "terrain", [("slope:5,0.3",), ("slope:-3,0.3",), ("step:2,0.3",), ("step:-3,0.3",),
                ("rough:2",)]
)
def test_terrain_heights_match_the_model_and_keep_every_id(robot, terrain):
    plant = _plant(robot, terrain=terrain)
    m = plant.model
    assert len(plant.ground_geoms) >= 2 and plant.ground_geoms[0] == robot.mj_floor_geom_id
    assert m.nbody == robot.mj_model.nbody + 1  # one static terrain body, appended
    for gid in robot.mj_foot_geom_ids.values():
        assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, gid) == mujoco.mj_id2name(
            robot.mj_model, mujoco.mjtObj.mjOBJ_GEOM, gid)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    geom = np.zeros(1, np.int32)
    for x in (-0.5, 0.0, 0.29, 0.31, 1.0, 4.0):
        dist = mujoco.mj_ray(m, d, np.array([x, 0.3, 3.0]), np.array([0.0, 0.0, -1.0]), None, 1,
                             -1, geom)
        assert 3.0 - dist == pytest.approx(plant.ground_height(x, 0.3), abs=1e-9), x
        assert int(geom[0]) in plant.ground_geoms


def test_falls_are_judged_against_the_ground_under_the_base(robot, base_cfg):
    class Raised(Plant):
        def ground_height(self, x: float, y: float) -> float:
            return 0.2

    cfg = short(base_cfg, 0.2)
    ok = simulate(robot, StandController(robot), cfg, plant=_plant(robot))
    assert ok.outcome == "completed"
    fell = simulate(robot, StandController(robot), cfg,
                    plant=Raised(robot, Perturbation(), 0.001))
    assert fell.outcome == "fell" and "above the ground" in fell.reason and fell.n_ticks == 0


class _Recorder:
    """Stand controller that keeps the states it receives."""

    def __init__(self, robot) -> None:
        self.inner = StandController(robot)
        self.q: list[np.ndarray] = []
        self.v: list[np.ndarray] = []

    def reset(self, t, q, v) -> None:
        self.inner.reset(t, q, v)

    def step(self, t, q, v) -> TickResult:
        self.q.append(q.copy())
        self.v.append(v.copy())
        return self.inner.step(t, q, v)


def test_state_delay_hands_the_controller_an_older_state(robot, base_cfg):
    cfg = short(base_cfg, 0.3, sim__init_v_std=0.3, sim__seed=2)  # so the state moves
    rec = _Recorder(robot)
    log = simulate(robot, rec, cfg, plant=_plant(robot, state_delay=0.02))
    true_q = mj_to_pin_q(log.qpos)
    true_v = mj_to_pin_v(log.qpos, log.qvel)
    q = np.array(rec.q)
    # 20 ms = two ticks: tick i sees the true state of tick i - 2 (the initial one before)
    np.testing.assert_array_equal(q[2:], true_q[:-2])
    np.testing.assert_array_equal(np.array(rec.v)[2:], true_v[:-2])
    np.testing.assert_array_equal(q[0], true_q[0])
    np.testing.assert_array_equal(log.q, q)  # the log keeps what the controller received
    assert not np.allclose(true_q[5], true_q[3])


def test_noise_has_the_stated_levels_and_is_seeded(robot, base_cfg):
    cfg = short(base_cfg, 2.0)
    noise = SensorNoise(0.01, 0.1, 0.02, 0.05, 0.03)
    runs = [simulate(robot, StandController(robot), cfg, plant=_plant(robot, noise=noise,
                                                                        seed=s))
            for s in (1, 1, 2)]
    np.testing.assert_array_equal(runs[0].q, runs[1].q)
    assert not np.array_equal(runs[0].q, runs[2].q)
    log = runs[0]
    dq = log.q[:, 7:] - mj_to_pin_q(log.qpos)[:, 7:]
    dv = log.v - mj_to_pin_v(log.qpos, log.qvel)
    n = log.n_ticks
    assert n == 200
    for got, want in ((dq.std(), 0.01), (dv[:, 6:].std(), 0.1), (dv[:, 3:6].std(), 0.05),
                      (dv[:, 0:3].std(), 0.03)):
        assert got == pytest.approx(want, rel=0.15)
    np.testing.assert_allclose(np.linalg.norm(log.q[:, 3:7], axis=1), 1.0, atol=1e-12)
    # the rotation error is the stated angle per axis: |angle| has mean 2 sigma sqrt(2/pi)
    true = mj_to_pin_q(log.qpos)[:, 3:7]
    dots = np.abs(np.sum(true * log.q[:, 3:7], axis=1))
    angle = 2.0 * np.arccos(np.clip(dots, -1, 1))
    mean_norm = 0.02 * math.sqrt(8.0 / math.pi)  # mean of a 3-D Gaussian vector's norm
    assert float(angle.mean()) == pytest.approx(mean_norm, rel=0.15)
    assert log.outcome == "completed"


def test_nominal_noise_levels_have_sources():
    assert set(NOISE_SOURCES) == {"joint_pos", "joint_vel", "base_rot", "base_angvel",
                                  "base_linvel"}
    assert NOMINAL_NOISE.any and NOMINAL_NOISE.scaled(0.0) == SensorNoise()


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        ({"state_delay": -0.01}, "perturbation: state_delay: must be in [0, 1] s"),
        ({"payload_ratio": 0}, "payload_ratio: must be > 0"),
        ({"noise": {"joint_pos": -1}}, "noise.joint_pos: must be >= 0"),
        ({"terrain": ["slope:0.1,0.3", "step:1,0.3"]},
         "terrain: step:1,0.3: X0: 0.3 m is not beyond"),
        ({"frction": 0.5}, "frction: unknown key (did you mean 'friction'?)"),
        ({"friction": "low"}, "friction: expected"),
    ],
)
def test_malformed_perturbations_name_the_key(data, needle):
    with pytest.raises(ConfigError) as info:
        perturbation_from_mapping(data)
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_a_non_finite_measurement_stops_the_run_naming_the_tick(robot, base_cfg, tmp_path):
    class BrokenSensor(Plant):
        """An estimator that outputs NaN for a joint from its fourth tick on."""

        ticks = 0

        def measure(self, qpos, qvel):
            q, v = super().measure(qpos, qvel)
            self.ticks += 1
            if self.ticks > 3:
                q = q.copy()
                q[9] = np.nan
            return q, v

    rec = _Recorder(robot)
    log = simulate(robot, rec, short(base_cfg, 1.0), out_dir=tmp_path,
                   plant=BrokenSensor(robot, Perturbation(), 0.001))
    assert log.outcome == "error" and log.n_ticks == 3 and len(rec.q) == 3
    assert log.reason == ("measured state at tick 3 (t = 0.030 s): q[9] = nan is not finite; "
                          "the controller was not called")
    from cfmpc.sim import load_log

    assert load_log(tmp_path).reason == log.reason
