"""The controller: fallbacks, bad states, reset; a closed-loop walk."""

import dataclasses

import numpy as np
import pytest

from cfmpc.config import load_config
from cfmpc.controller import Controller
from cfmpc.errors import SolverError
from cfmpc.robot import load_robot


@pytest.fixture(scope="module")
def robot():
    return load_robot("heron")


@pytest.fixture(scope="module")
def controller(robot):
    return Controller(robot, load_config())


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
    real_solve, real_run = ctl.solver.solve, ctl.solver.run_program

    def failing():
        return dataclasses.replace(real_solve(), status=4)

    def failing_program(prog):
        return dataclasses.replace(real_run(prog), status=4)

    ctl.solver.solve, ctl.solver.run_program = failing, failing_program
    try:
        bad = ctl.step(0.03, q, v)  # 30 ms after the plan: its WB stage 1 (dt_wb = 20 ms)
        assert not bad.ok and bad.fallback == "status 4"
        expected = np.clip(plan_u[1][: robot.nj], robot.tau_min, robot.tau_max)
        np.testing.assert_allclose(bad.tau, expected)
        again = ctl.step(0.04, q, v)  # the limit is the simulation loop's (tests/sim)
        assert not again.ok and ctl.failures == 2 and ctl.fallbacks == 2
    finally:
        ctl.solver.solve, ctl.solver.run_program = real_solve, real_run
    assert ctl.step(0.05, q, v).ok and ctl.failures == 0 and ctl.fallbacks == 2
    ctl.reset(0.0, q, v)
    assert ctl.failures == 0 and ctl.fallbacks == 0 and ctl._plan is None
    abort = Controller(robot, cfg.replace_dotted({"controller.fallback": "abort"}))
    abort.step(0.0, q, v)
    abort_solve, abort_run = abort.solver.solve, abort.solver.run_program
    abort.solver.solve = lambda: dataclasses.replace(abort_solve(), status=4)
    abort.solver.run_program = lambda prog: dataclasses.replace(abort_run(prog), status=4)
    with pytest.raises(SolverError, match="solve failed at t = 0.030"):
        abort.step(0.03, q, v)


@pytest.mark.slow
def test_walks_two_seconds(robot, tmp_path):
    """Closed loop in MuJoCo with the paper's settings: stays up and moves forward."""
    from cfmpc.sim.loop import simulate
    from cfmpc.sim.metrics import summarize

    cfg = load_config().replace_dotted({"sim.duration": 2.0})
    log = simulate(robot, Controller(robot, cfg), cfg, out_dir=tmp_path)
    s = summarize(log, cfg)
    assert not s["fell"], s["reason"]
    assert s["duration_s"] == pytest.approx(2.0)
    assert s["distance_m"] > 0.3  # 0.3 m/s after 0.1 s of double support
    assert np.all(np.abs(log.q[:, 2] - robot.q_stand[2]) < 0.10)
    assert s["fallbacks"] == 0


def test_set_command_reaches_the_references(robot):
    controller = Controller(robot, load_config())
    tb = controller.references
    cfg_target = controller.cfg.target
    n = controller.n_wb + controller.n_srb + 1
    controller.set_command(0.1, -0.05, 0.3)
    ref = tb.sampler.sample(0.25)
    np.testing.assert_array_equal(ref.base_vel[:, [0, 1, 5]], np.tile([0.1, -0.05, 0.3], (n, 1)))
    assert ref.base_yaw[-1] > 0
    lin = controller.linearization
    lin.wb_params(robot.q_stand, np.zeros(robot.nv))
    tick = tb.tick(0.25, robot.q_stand, np.zeros(robot.nv), lin.jc, lin.sole_rot)
    assert tick.gait.base_vel[0, 0] == 0.1
    controller.set_command(cfg_target.vx, cfg_target.vy, cfg_target.wz)
    ref = tb.sampler.sample(0.25)
    assert ref.base_vel[0, 0] == cfg_target.vx and ref.base_yaw[-1] == 0


def test_warm_start_is_the_previous_plan_moved_in_time(robot):
    cfg = load_config()
    for shift in (True, False):
        ctl = Controller(robot, cfg.replace_dotted({"controller.warm_start_shift": shift}))
        q, v = robot.q_stand.copy(), np.zeros(robot.nv)
        assert ctl.step(0.0, q, v).ok
        _, _, xs, us = ctl._plan
        x, u = ctl._time_shifted(0.01)  # 10 ms later: half a WB node, a tenth of an SRB node
        n_wb, n_srb = ctl.n_wb, ctl.n_srb
        f_wb, f_srb = (0.01 / ctl.models.dt_wb, 0.01 / ctl.models.dt_srb) if shift else (0, 0)
        views = {name: (flat, sl, rows) for name, flat, sl, rows in ctl._predicted_views}
        got = {name: {"x_flat": x, "u_flat": u}[flat][sl].reshape(rows, -1)
               for name, (flat, sl, rows) in views.items()}
        for k in range(n_wb):
            np.testing.assert_allclose(got["x_wb"][k], xs[k] + f_wb * (xs[k + 1] - xs[k]))
        np.testing.assert_array_equal(got["x_wb"][n_wb], xs[n_wb])  # a phase's last node keeps
        for k in range(n_wb - 1):
            np.testing.assert_allclose(got["u_wb"][k], us[k] + f_wb * (us[k + 1] - us[k]))
        s0 = n_wb + 1  # the SRB phase's first stage
        for j in range(n_srb):
            np.testing.assert_allclose(got["x_srb"][j],
                                       xs[s0 + j] + f_srb * (xs[s0 + j + 1] - xs[s0 + j]))
        np.testing.assert_array_equal(ctl._plan_x, np.concatenate(xs))  # the plan is untouched


def test_integral_action_moves_the_velocity_reference_toward_the_command(controller, robot):
    """offset += gain * period * (command - measured heading-frame velocity), clipped to
    velocity_offset_max + velocity_offset_fraction x the command; reset clears it."""
    cfg = controller.cfg.controller
    assert cfg.velocity_integral_gain > 0
    controller.reset(0.0, robot.q_stand, np.zeros(robot.nv))
    q = robot.q_stand.copy()
    yaw = 0.7
    q[3:7] = [0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)]  # base yawed: heading frame != world
    v = np.zeros(robot.nv)
    v[:2] = [0.1, 0.02]  # base frame = heading frame here (no tilt)
    cmd = np.array(controller.references.sampler.target[:2])
    controller._integrate_velocity(q, v)
    k = cfg.velocity_integral_gain * cfg.period
    np.testing.assert_allclose(controller.references.velocity_offset, k * (cmd - v[:2]),
                               atol=1e-12)
    for _ in range(10000):  # saturates
        controller._integrate_velocity(q, v)
    limit = cfg.velocity_offset_max + cfg.velocity_offset_fraction * np.abs(cmd)
    np.testing.assert_allclose(controller.references.velocity_offset,
                               np.sign(cmd - v[:2]) * limit, atol=1e-12)
    controller.reset(0.0, robot.q_stand, np.zeros(robot.nv))
    np.testing.assert_array_equal(controller.references.velocity_offset, 0.0)


def test_integral_action_measures_the_heading_frame_velocity_of_a_tilted_base(controller,
                                                                              robot):
    """The measured velocity is R v (world) turned into the heading frame (yaw of R), also for
    a tilted base and a quaternion that is not normalized."""
    from cfmpc.lie import quat_matrix

    cfg = controller.cfg.controller
    controller.reset(0.0, robot.q_stand, np.zeros(robot.nv))
    q = robot.q_stand.copy()
    quat = np.array([0.08, -0.12, 0.35, 0.92]) * 1.3
    q[3:7] = quat
    v = np.zeros(robot.nv)
    v[:3] = [0.2, -0.05, 0.04]
    R = quat_matrix(quat)
    yaw = np.arctan2(R[1, 0], R[0, 0])
    c, s = np.cos(yaw), np.sin(yaw)
    vw = R @ v[:3]
    meas = np.array([c * vw[0] + s * vw[1], -s * vw[0] + c * vw[1]])
    cmd = np.array(controller.references.sampler.target[:2])
    controller._integrate_velocity(q, v)
    k = cfg.velocity_integral_gain * cfg.period
    np.testing.assert_allclose(controller.references.velocity_offset, k * (cmd - meas),
                               atol=1e-14)


def test_plan_and_log_carry_the_acting_wrenches(robot):
    """A swing foot's wrench does not act (contact parameter 0 in the dynamics): the plan, the
    logged prediction and the next warm start carry 0 there and the solution elsewhere."""
    ctl = Controller(robot, load_config())
    q, v = robot.q_stand.copy(), np.zeros(robot.nv)
    ctl.step(0.0, q, v)
    res = ctl.step(0.25, q, v)  # left foot in swing at the first WB nodes
    assert res.ok
    nj, nu = robot.nj, ctl.models.wb.nu
    contact = ctl.references.tick(0.25, q, v, ctl.linearization.jc,
                                  ctl.linearization.sole_rot).contact
    assert not contact[0, 0] and contact[0, 1]
    solved = ctl.solver.last_u[: ctl.n_wb * nu].reshape(ctl.n_wb, nu)
    warm = ctl._plan_u[: ctl.n_wb * nu].reshape(ctl.n_wb, nu)
    for k in range(ctl.n_wb):
        for side in range(2):
            cols = slice(nj + 6 * side, nj + 6 * side + 6)
            want = solved[k, cols] if contact[k, side] else np.zeros(6)
            np.testing.assert_array_equal(res.predicted["u_wb"][k, cols], want)
            np.testing.assert_array_equal(ctl._plan[3][k][cols], want)
            np.testing.assert_array_equal(warm[k, cols], want)
    assert np.any(solved[~contact[: ctl.n_wb, 0], nj:nj + 6] != 0.0)  # free in the solve


def test_uncondensed_qp_path_keeps_the_cascade_ticks(robot):
    """The cascade's ticks with HPIPM on the reduced QP directly equal those through acados'
    partial condensing: torques, HPIPM iterations."""
    q, v = robot.q_stand.copy(), np.zeros(robot.nv)
    out = []
    for direct in (1, 0):
        ctl = Controller(robot, load_config())
        assert ctl.solver._lib.cfmpc_set_qp_uncondensed(ctl.solver._h(), direct) == 0
        out.append([ctl.step(0.01 * k, q, v) for k in range(6)])
    for a, b in zip(*out, strict=True):
        assert a.ok and b.ok
        np.testing.assert_array_equal(a.stats["qp_iter"], b.stats["qp_iter"])
        np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-9)


def test_the_tick_program_gives_the_python_path_ticks(robot):
    """controller.tick_program (one C crossing per warm-started tick) against the step-by-step
    Python path: the same torques, plans, costs and HPIPM iterations, bit for bit."""
    ctls = [Controller(robot, load_config().replace_dotted({"controller.tick_program": on}))
            for on in (True, False)]
    assert ctls[0]._program is not None and ctls[1]._program is None
    rng = np.random.default_rng(3)
    q = robot.q_stand.copy()
    for k in range(8):
        v = 0.05 * rng.standard_normal(robot.nv)
        q[:3] += 0.003 * rng.standard_normal(3)
        a, b = (c.step(0.01 * k, q, v) for c in ctls)
        assert a.ok and b.ok
        np.testing.assert_array_equal(a.tau, b.tau)
        np.testing.assert_array_equal(a.stats["qp_iter"], b.stats["qp_iter"])
        assert a.cost == b.cost
        for name, arr in a.predicted.items():
            np.testing.assert_array_equal(arr, b.predicted[name])
        if k:  # the program ran: its steps' times are part of the tick's preparation
            total, lin = ctls[0]._program.times("linearization")
            assert total >= lin > 0.0 and a.timing["prepare"] >= total
    ctls[0].set_command(0.2, 0.1, 0.3)  # a new command reaches the program's inputs
    ctls[1].set_command(0.2, 0.1, 0.3)
    for k in range(8, 11):
        a, b = (c.step(0.01 * k, q, v) for c in ctls)
        np.testing.assert_array_equal(a.tau, b.tau)
    ctls[0].reset(0.0, robot.q_stand, np.zeros(robot.nv))  # no plan: the Python path again
    assert ctls[0].step(0.0, robot.q_stand, np.zeros(robot.nv)).ok


def test_the_tick_program_with_the_realtime_delay_prediction(robot):
    """Realtime mode solves from the predicted state: the program gets it as the Python path
    does (the delay, measured in real runs, is fixed here)."""
    ctls = [Controller(robot, load_config().replace_dotted(
        {"controller.tick_program": on, "controller.realtime": True})) for on in (True, False)]
    q, v = robot.q_stand.copy(), np.zeros(robot.nv)
    for k in range(5):
        for c in ctls:
            c._delay = 0.004  # what _update_delay sets from the measured step times
        a, b = (c.step(0.01 * k, q, v) for c in ctls)
        assert a.ok and b.ok
        np.testing.assert_array_equal(a.tau, b.tau)
        v = v + 0.01


def test_a_non_finite_warm_start_falls_back(robot):
    """A plan that is not finite fails the tick's warm start: a fallback, not a crash."""
    for on in (True, False):
        ctl = Controller(robot, load_config().replace_dotted({"controller.tick_program": on}))
        q, v = robot.q_stand.copy(), np.zeros(robot.nv)
        assert ctl.step(0.0, q, v).ok
        ctl._plan_u[0] = np.nan  # what both paths' warm start reads
        bad = ctl.step(0.01, q, v)
        assert not bad.ok and "finite" in bad.fallback, bad.fallback
        assert ctl.fallbacks == 1


def test_a_reset_controller_ticks_as_a_new_one(robot):
    """reset() forgets everything a run leaves behind (plan, duals, the soft constraints'
    slack values, integral action): the same states then give a new controller's ticks bit
    for bit."""
    cfg = load_config()
    rng = np.random.default_rng(5)
    q0 = robot.q_stand.copy()
    states = []
    for _ in range(6):
        q0[:3] += 0.003 * rng.standard_normal(3)
        states.append((q0.copy(), 0.05 * rng.standard_normal(robot.nv)))
    used, new = Controller(robot, cfg), Controller(robot, cfg)
    for k, (q, v) in enumerate(states[::-1]):  # a different run first
        used.step(0.01 * k, q, v + 0.1)
    used.reset(0.0, robot.q_stand, np.zeros(robot.nv))
    for k, (q, v) in enumerate(states):
        a, b = used.step(0.01 * k, q, v), new.step(0.01 * k, q, v)
        assert a.ok and b.ok
        np.testing.assert_array_equal(a.tau, b.tau)
        np.testing.assert_array_equal(a.stats["qp_iter"], b.stats["qp_iter"])


def test_contact_readings_that_agree_with_the_clock_change_no_torque(robot):
    """Force readings that agree with the periodic schedule (a lift-off and a touchdown in
    the 0.45 s) give the torques of contact=None bit for bit, and log no shift; a foot
    measured down early in its swing is accepted and shifts the schedule."""
    from cfmpc.gait.clock import EVENT_EARLY
    from cfmpc.interfaces import ContactReading

    cfg = load_config(overrides={"controller.contact_events": True})
    ctls = [Controller(robot, cfg) for _ in range(2)]
    sched = ctls[0].references.sampler.schedule
    rng = np.random.default_rng(3)
    q = robot.q_stand.copy()
    for k in range(45):
        v = 0.05 * rng.standard_normal(robot.nv)
        q[:3] += 0.001 * rng.standard_normal(3)
        t = 0.01 * k
        reading = ContactReading(np.where(sched.contact(t), 150.0, 0.0))
        a, b = ctls[0].step(t, q, v), ctls[1].step(t, q, v, contact=reading)
        np.testing.assert_array_equal(a.tau, b.tau)
        assert b.stats["gait_shift"][0] == 0.0 and np.isnan(a.stats["contact_measured"]).all()
        np.testing.assert_array_equal(b.stats["contact_measured"], sched.contact(t))
    # the left foot (in swing 0.9 .. 1.2 s) measured down at 1.1 s: 0.1 s early
    ctl = ctls[1]
    ctl.reset(0.0, robot.q_stand, np.zeros(robot.nv))
    for k in range(80, 111):
        t = 0.01 * k
        f = np.where(sched.contact(t), 150.0, 0.0)
        f[0] = 150.0 if t >= 1.1 - 1e-9 else f[0]
        res = ctl.step(t, robot.q_stand, np.zeros(robot.nv), contact=ContactReading(f))
    assert res.stats["contact_event"][0] == EVENT_EARLY
    assert res.stats["gait_shift"][0] == pytest.approx(0.1)
    assert res.contact_plan.all()  # the left foot is stance from this tick on


def test_paper_config_ignores_contact_readings(robot):
    """configs/paper.toml keeps the paper's prescribed schedule (controller.contact_events
    false): a reading that contradicts the clock (both feet measured down through a swing)
    changes no torque and shifts nothing."""
    from cfmpc.interfaces import ContactReading

    cfg = load_config()
    assert not cfg.controller.contact_events
    ctls = [Controller(robot, cfg) for _ in range(2)]
    for k in range(80, 100):
        t = 0.01 * k
        a = ctls[0].step(t, robot.q_stand, np.zeros(robot.nv))
        b = ctls[1].step(t, robot.q_stand, np.zeros(robot.nv),
                         contact=ContactReading(np.array([150.0, 150.0])))
        np.testing.assert_array_equal(a.tau, b.tau)
        assert b.stats["gait_shift"][0] == 0.0
