"""The controller: per-tick node data from the gait, fallbacks, bad states; a closed-loop walk."""

import dataclasses

import numpy as np
import pytest

from cfmpc.config import load_config
from cfmpc.controller import Controller, TickBuilder
from cfmpc.errors import SolverError
from cfmpc.ocp.cascade import FREE_FOOT_VELOCITY
from cfmpc.robot import load_robot


@pytest.fixture(scope="module")
def robot():
    return load_robot("heron")


@pytest.fixture(scope="module")
def controller(robot):
    return Controller(robot, load_config())


def test_node_data_follow_the_contact_schedule(controller):
    tb: TickBuilder = controller.builder
    robot = controller.robot
    t = 0.25  # left foot in swing (lift-off 0.1 s, touchdown 0.4 s), right foot standing
    ref, wb, srb = tb.build(t, robot.q_stand, np.zeros(robot.nv))
    wbm = controller.models.wb
    c = ref.contact
    assert not c[0, 0] and c[0, 1]
    slip = wbm.h_layout.slice("no_slip")
    rows = np.arange(1, tb.n_wb + 1)
    for k in rows:
        left, right = slice(slip.start, slip.start + 6), slice(slip.start + 6, slip.stop)
        if c[k, 1]:
            assert np.all(wb.lh[k, right] == 0) and np.all(wb.uh[k, right] == 0)
        if not c[k, 0]:
            assert np.all(wb.uh[k, left] == FREE_FOOT_VELOCITY)
    # the swing foot cannot push: f_z <= c f_max
    fz_left = wbm.u_layout.index("w_left", 2)
    fz_max = controller.models.geometry.fz_max
    np.testing.assert_array_equal(wb.ubu[:, fz_left], np.where(c[: tb.n_wb + 1, 0], fz_max, 0))
    # foot-velocity weights: swing / approach / stance(0)
    fv = wbm.y_layout.indices("foot_vel")[:3]
    cfg = controller.cfg.cost.wb
    for k in range(tb.n_wb + 1):
        expected = (cfg.vector("foot_vel_approach", 3) if ref.approach[k, 0]
                    else cfg.vector("foot_vel_swing", 3) if not c[k, 0] else np.zeros(3))
        np.testing.assert_array_equal(wb.w[k, fv], expected)
    # swing height reference = the arc; SRB stance rows pin the foot to the ground
    h = wbm.y_layout.slice("foot_height")
    np.testing.assert_allclose(wb.yref[:, h.start], ref.foot_height[: tb.n_wb + 1, 0])
    assert srb is not None and srb.p.shape[0] == tb.n_srb + 1


def test_approach_rows_get_the_approach_weight(controller):
    tb = controller.builder
    robot = controller.robot
    ref, wb, _ = tb.build(0.37, robot.q_stand, np.zeros(robot.nv))  # touchdown at 0.4 s
    assert ref.approach[:, 0].any()
    fv = controller.models.wb.y_layout.indices("foot_vel")[:3]
    k = int(np.flatnonzero(ref.approach[:, 0])[0])
    expected = controller.cfg.cost.wb.vector("foot_vel_approach", 3)
    np.testing.assert_array_equal(wb.w[k, fv], expected)


def test_nan_state_is_refused(controller, robot):
    q = robot.q_stand.copy()
    q[2] = np.nan
    with pytest.raises(SolverError, match="NaN"):
        controller.step(0.0, q, np.zeros(robot.nv))


def test_failed_solve_falls_back_to_the_previous_plan(robot):
    cfg = load_config().replace_dotted({"controller.max_consecutive_failures": 2})
    ctl = Controller(robot, cfg)
    q, v = robot.q_stand.copy(), np.zeros(robot.nv)
    good = ctl.step(0.0, q, v)
    assert good.ok and good.fallback is None
    plan_u = [u.copy() for u in ctl._plan[3]]
    real_solve = ctl.solver.solve

    def failing():
        return dataclasses.replace(real_solve(), status=4)

    ctl.solver.solve = failing
    try:
        bad = ctl.step(0.03, q, v)  # 30 ms after the plan: its WB stage 1 (dt_wb = 20 ms)
        assert not bad.ok and bad.fallback == "status 4"
        expected = np.clip(plan_u[1][: robot.nj], robot.tau_min, robot.tau_max)
        np.testing.assert_allclose(bad.tau, expected)
        ctl.step(0.04, q, v)
        with pytest.raises(SolverError, match="consecutive"):
            ctl.step(0.05, q, v)
    finally:
        ctl.solver.solve = real_solve
    assert ctl.fallbacks == 3


def test_walks_two_seconds(robot, tmp_path):
    """Closed loop in MuJoCo with the paper's settings: stays up and moves forward."""
    from cfmpc.experiments.metrics import summarize
    from cfmpc.sim.loop import simulate

    cfg = load_config().replace_dotted({"sim.duration": 2.0})
    log = simulate(robot, Controller(robot, cfg), cfg, out_dir=tmp_path)
    s = summarize(log, cfg)
    assert not s["fell"], s["reason"]
    assert s["duration_s"] == pytest.approx(2.0)
    assert s["distance_m"] > 0.3  # 0.3 m/s after 0.1 s of double support
    assert np.all(np.abs(log.q[:, 2] - robot.q_stand[2]) < 0.10)
    assert s["fallbacks"] == 0


def test_set_command_reaches_the_references(controller):
    robot, tb = controller.robot, controller.builder
    cfg_target = controller.cfg.target
    try:
        controller.set_command(0.1, -0.05, 0.3)
        ref, _, _ = tb.build(0.25, robot.q_stand, np.zeros(robot.nv))
        np.testing.assert_array_equal(ref.base_vel[:, [0, 1, 5]],
                                      np.tile([0.1, -0.05, 0.3], (tb.n_wb + tb.n_srb + 1, 1)))
        assert ref.base_yaw[-1] > 0
    finally:
        controller.set_command(cfg_target.vx, cfg_target.vy, cfg_target.wz)
    ref, _, _ = tb.build(0.25, robot.q_stand, np.zeros(robot.nv))
    assert ref.base_vel[0, 0] == cfg_target.vx and ref.base_yaw[-1] == 0
