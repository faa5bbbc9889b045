"""The plan overlays: world coordinates of the predictions (checked against the OCP's own
kinematics and a real walk's log), drawing into an mjvScene, the text line's velocities."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from cfmpc.kinematics import SymbolicKinematics
from cfmpc.lie import so3_exp
from cfmpc.sim import load_log
from cfmpc.sim.metrics import heading_velocity
from cfmpc.viz.overlay import (
    OverlayStyle,
    PlanGeometry,
    PlanOverlay,
    draw_plan,
    srb_world,
    status_text,
)

SIDES = ("left", "right")


@pytest.fixture(scope="module")
def kin(robot):
    return SymbolicKinematics.from_robot(robot)


@pytest.fixture(scope="module")
def overlay(robot, base_cfg):
    return PlanOverlay(robot, base_cfg)


def _q0(robot, rng):
    """A configuration far from identity: yaw 2 rad, some roll and pitch, bent joints."""
    rot = so3_exp(np.array([0.2, -0.15, 2.0]))
    from scipy.spatial.transform import Rotation

    quat = Rotation.from_matrix(rot).as_quat()  # x, y, z, w
    q0 = robot.q_stand.copy()
    q0[:3] = [1.5, -0.7, 0.75]
    q0[3:7] = quat
    q0[7:] += rng.uniform(-0.2, 0.2, robot.nj)
    return q0


def test_wb_world_is_the_ocp_kinematics(robot, kin, overlay):
    rng = np.random.default_rng(3)
    q0 = _q0(robot, rng)
    nv = robot.nv
    dqs = rng.uniform(-0.2, 0.2, (4, nv))
    x_wb = np.hstack([dqs, rng.normal(size=(4, nv))])
    base, soles = overlay.wb_world(q0, x_wb)
    for k, dq in enumerate(dqs):
        ref = kin.evaluate(q0, dq)
        np.testing.assert_allclose(base[k], ref["base_position"], atol=1e-9)
        for s, side in enumerate(SIDES):
            np.testing.assert_allclose(soles[k, s], ref[f"sole_position_{side}"], atol=1e-9)


def test_srb_world_is_eq11_of_the_transition_map(robot, kin):
    """x_srb from the transition map (eq. 14: [dq_base, v_base, sole positions in the base
    frame]) with dtheta = 0 (then R = R0 and eq. 11 is exact) gives the world soles."""
    rng = np.random.default_rng(4)
    q0 = _q0(robot, rng)
    dq = np.concatenate([[0.05, -0.03, 0.02], np.zeros(3), rng.uniform(-0.2, 0.2, robot.nj)])
    ref = kin.evaluate(q0, dq)
    x_srb = np.concatenate([dq[:6], rng.normal(size=6), ref["sole_position_body_left"],
                            ref["sole_position_body_right"]])
    base, feet = srb_world(q0, x_srb[None])
    np.testing.assert_allclose(base[0], ref["base_position"], atol=1e-9)
    for s, side in enumerate(SIDES):
        np.testing.assert_allclose(feet[0, s], ref[f"sole_position_{side}"], atol=1e-9)


@pytest.mark.slow  # a 2 s walk with its video
def test_a_walk_log_starts_at_the_measured_soles(walk_video, robot, overlay):
    """Node 0 of the WB prediction is the measured state (the soles are MuJoCo's sole sites);
    the SRB phase starts where the WB phase ends, up to the rotation eq. 11 linearises."""
    log = load_log(walk_video.out)
    model, data = robot.mj_model, mujoco.MjData(robot.mj_model)
    sites = [robot.mj_sole_site_ids[s] for s in SIDES]
    n_wb = overlay.n_wb
    for i in range(0, log.n_ticks, 7):
        geo = overlay.from_log(log, i)
        data.qpos[:] = log.qpos[i]
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(geo.wb_soles[0], data.site_xpos[sites], atol=1e-9)
        np.testing.assert_allclose(geo.soles, data.site_xpos[sites], atol=1e-9)
        np.testing.assert_allclose(geo.base_path[0], log.qpos[i, :3], atol=1e-12)
        # world SRB foot (eq. 11) - WB foot (FK) = R0 (I - Exp(dtheta)) p
        x_srb = log.predicted["x_srb"][i][0]
        bound = np.linalg.norm(x_srb[3:6]) * np.linalg.norm(x_srb[12:18].reshape(2, 3), axis=1)
        gap = np.linalg.norm(geo.srb_feet[0] - geo.wb_soles[n_wb], axis=1)
        assert np.all(gap <= bound + 1e-6), (i, gap, bound)
        np.testing.assert_allclose(geo.base_path[n_wb], srb_world(log.q[i], x_srb)[0][0],
                                   atol=1e-6)
        assert geo.base_path.shape == (overlay.n_wb + overlay.n_srb + 1, 3)
        # the planned contact of the first SRB node is the gait's at the transition time
        t_tr = log.t[i] + n_wb * overlay.cfg.horizon.dt_wb
        np.testing.assert_array_equal(geo.srb_contact[0], overlay.schedule.contact(t_tr))


@pytest.mark.slow  # a 2 s walk with its video
def test_predicted_base_path_follows_the_measured_base(walk_video, overlay):
    log = load_log(walk_video.out)
    dt = overlay.cfg.horizon.dt_wb
    k = overlay.n_wb  # 0.1 s ahead: 10 ticks later
    steps = round(k * dt / overlay.cfg.controller.period)
    err = [np.linalg.norm(overlay.from_log(log, i).base_path[k] - log.qpos[i + steps, :3])
           for i in range(20, log.n_ticks - steps, 5)]
    assert max(err) < 0.02  # 2 cm after 0.1 s; a wrong chart (e.g. dp in world) is not


def _geometry() -> PlanGeometry:
    path = np.stack([np.linspace(0, 0.3, 11), np.zeros(11), np.full(11, 0.7)], axis=1)
    soles = np.zeros((6, 2, 3))
    soles[:, 1, 1] = -0.2
    soles[:, 0, 0] = np.linspace(0, 0.05, 6)
    feet = np.zeros((6, 2, 3))
    feet[:, 0, 0] = np.linspace(0.05, 0.3, 6)
    feet[:, 1, 1] = -0.2
    contact = np.array([[0, 1], [0, 1], [1, 1], [1, 0], [1, 0], [0, 0]], dtype=bool)
    return PlanGeometry(
        base_path=path, wb_soles=soles, srb_feet=feet, srb_contact=contact,
        srb_yaw=np.zeros(6), foot_size=np.array([[0.2, 0.1], [0.2, 0.1]]),
        soles=soles[0], contact_force=np.array([[0.0, 0.0, 100.0], [0.0, 0.0, 0.5]]),
        base=path[0], push_force=np.array([50.0, 0.0, 0.0]),
    )  # fmt: skip


def test_draw_plan_adds_the_expected_geoms(robot):
    scn = mujoco.MjvScene(robot.mj_model, maxgeom=500)
    n = draw_plan(scn, _geometry(), push_preview=np.array([0.0, 30.0, 0.0]))
    # base path 11 points + 10 segments and its floor track 11 + 10; left foot WB 6 + 5,
    # SRB 6 + 5; the right foot stands still (6 + 6 points, no zero-length segments);
    # footholds: one contact run per foot; one force (the 0.5 N one is below min_force);
    # the push and the preview
    assert n == 42 + 22 + 12 + 2 + 1 + 2 and scn.ngeom == n
    types = [int(scn.geoms[i].type) for i in range(n)]
    assert types.count(int(mujoco.mjtGeom.mjGEOM_BOX)) == 2
    assert types.count(int(mujoco.mjtGeom.mjGEOM_ARROW)) == 3
    boxes = [scn.geoms[i] for i in range(n) if types[i] == int(mujoco.mjtGeom.mjGEOM_BOX)]
    right, left = sorted(boxes, key=lambda g: g.pos[1])  # the right foot is at y = -0.2
    np.testing.assert_allclose(right.size, [0.1, 0.05, 0.002])
    np.testing.assert_allclose(right.pos[:2], [0.0, -0.2])
    np.testing.assert_allclose(left.pos[:2], [0.2, 0.0])  # mean of its contact nodes 2..4
    colours = {tuple(np.round(scn.geoms[i].rgba, 3)) for i in range(n)}
    style = OverlayStyle()
    assert tuple(np.round(np.float32(style.wb), 3)) in colours
    assert tuple(np.round(np.float32(style.srb), 3)) in colours


def test_draw_plan_stops_at_maxgeom(robot):
    scn = mujoco.MjvScene(robot.mj_model, maxgeom=10)
    assert draw_plan(scn, _geometry()) == 10 and scn.ngeom == 10


def test_plan_without_predictions_draws_only_measurements(robot, overlay):
    geo = overlay.geometry(0.0, robot.q_stand, {}, np.array([[0, 0, 100.0], [0, 0, 100.0]]))
    assert geo.base_path.shape == (0, 3) and geo.srb_feet.shape == (0, 2, 3)
    scn = mujoco.MjvScene(robot.mj_model, maxgeom=50)
    assert draw_plan(scn, geo) == 2  # the two contact-force arrows
    nan = {"x_wb": np.full((6, 2 * robot.nv), np.nan), "x_srb": np.zeros((6, 18))}
    assert overlay.geometry(0.0, robot.q_stand, nan).base_path.shape == (0, 3)


def test_heading_velocity_and_status_text():
    yaw = 0.8
    qpos = np.zeros(19)
    qpos[3], qpos[6] = math.cos(yaw / 2), math.sin(yaw / 2)
    qvel = np.zeros(18)
    qvel[:2] = 0.3 * np.array([math.cos(yaw), math.sin(yaw)]) + 0.1 * np.array(
        [-math.sin(yaw), math.cos(yaw)])
    qvel[5] = 0.25  # body z = world z for a pure yaw
    np.testing.assert_allclose(heading_velocity(qpos, qvel), [0.3, 0.1, 0.25], atol=1e-12)
    np.testing.assert_allclose(heading_velocity(qpos[None], qvel[None]), [[0.3, 0.1, 0.25]],
                               atol=1e-12)
    text = status_text(1.234, [0.3, 0, 0.1], [0.28, 0.01, 0.09], 12.34, 2)
    assert "t  1.23 s" in text and "cmd vx +0.30" in text and "meas vx +0.28" in text
    assert "solve  12.3 ms" in text and "fallbacks 2" in text
    assert "solve n/a" in status_text(0.0, [0, 0, 0], [0, 0, 0], math.nan, 0)
