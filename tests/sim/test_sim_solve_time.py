"""Modelled solve times (``controller.solve_time_model``): the paper's model, and the realtime
loop driven by a modelled time (the torque's delay, the stretched period) instead of the
measured one."""

from __future__ import annotations

import numpy as np
import pytest
from sim_helpers import FakeClock, short

from cfmpc.controller import Controller
from cfmpc.controller.solve_time import (
    PAPER_BUDGET_S,
    PAPER_SQP_ITER,
    paper_iteration_s,
    paper_reference_nodes,
)
from cfmpc.errors import ConfigError
from cfmpc.ocp.cascade import build_models, build_problem
from cfmpc.sim import StandController, TickResult, simulate


class ReportingController:
    """A stand controller whose step takes ``wall_s`` on ``clock`` and reports ``solve_s``."""

    def __init__(self, inner: StandController, clock: FakeClock, wall_s: float,
                 solve_s: float) -> None:
        self.inner, self.clock, self.wall_s, self.solve_s = inner, clock, wall_s, solve_s

    def reset(self, t: float, q: np.ndarray, v: np.ndarray) -> None:
        self.inner.reset(t, q, v)

    def step(self, t: float, q: np.ndarray, v: np.ndarray) -> TickResult:
        res = self.inner.step(t, q, v)
        self.clock.now += self.wall_s
        res.solve_s = self.solve_s
        return res


def _paper(cfg, duration, **overrides):
    return short(cfg, duration, controller__realtime=True,
                 controller__solve_time_model="paper", **overrides)


# ------------------------------------------------------------------ the model


def test_paper_model_meets_the_budget_at_alpha_05_and_misses_it_at_06():
    """Fig. 3: 3 SQP iterations met the 10 ms budget with N_wb = 5 of N = 10, not with 6;
    Fig. 2: 4 iterations at N_wb = 5 would not (the paper kept 3)."""
    t5 = paper_iteration_s(paper_reference_nodes(5))
    t6 = paper_iteration_s(paper_reference_nodes(6))
    assert PAPER_SQP_ITER * t5 < PAPER_BUDGET_S < PAPER_SQP_ITER * t6
    assert 4 * t5 > PAPER_BUDGET_S
    assert PAPER_SQP_ITER * 0.5 * (t5 + t6) == pytest.approx(PAPER_BUDGET_S, rel=1e-12)
    times = [paper_iteration_s(paper_reference_nodes(n)) for n in range(1, 10)]
    steps = np.diff(times)
    assert np.all(steps > 0) and np.allclose(steps, steps[0])  # linear in alpha at fixed N


def test_paper_model_of_the_controllers_problem(robot, base_cfg):
    """heron has HyPer-2's 12 joints: its problem's nodes are the paper's, so the model gives
    the calibration's times; the step sizes do not enter (Fig. 4)."""
    for alpha, n_wb in ((0.5, 5), (0.6, 6)):
        for dt_wb in (0.01, 0.03):
            cfg = base_cfg.replace_dotted({"horizon.alpha": alpha, "horizon.dt_wb": dt_wb,
                                           "horizon.dt_srb": 5 * dt_wb})
            problem = build_problem(build_models(robot, cfg))
            nodes = [(st.nx, st.nu) for st in problem.stages]
            assert nodes == paper_reference_nodes(n_wb)
            assert paper_iteration_s(nodes) == paper_iteration_s(paper_reference_nodes(n_wb))


def test_solve_time_model_is_checked(base_cfg):
    with pytest.raises(ConfigError, match="controller.solve_time_model"):
        base_cfg.replace_dotted({"controller.solve_time_model": "fast"})


# ------------------------------------------------------------------ the loop


def test_modelled_solve_longer_than_the_period(robot, base_cfg, control_recorder):
    """A modelled 15 ms solve at 100 Hz: every torque acts 15 ms after its tick started,
    the previous one is held until then, and the ticks are 15 ms apart. The measured time
    (2 ms on the clock) plays no part."""
    clock = FakeClock()
    cfg = _paper(base_cfg, 0.1)
    ctrl = ReportingController(StandController(robot), clock, 0.002, 0.015)
    log = simulate(robot, ctrl, cfg, clock=clock)
    assert log.outcome == "completed"
    np.testing.assert_allclose(log.t, 0.015 * np.arange(7), atol=1e-12)
    np.testing.assert_allclose(log.t_apply, np.minimum(log.t + 0.015, 0.1), atol=1e-12)
    np.testing.assert_allclose(log.step_s, 0.002)
    np.testing.assert_allclose(log.solve_s, 0.015)
    for step in range(100):
        i = step // 15  # torque i acts from step 15 (i + 1)
        expected = log.ctrl[i - 1] if i else np.zeros(robot.nu)
        np.testing.assert_array_equal(control_recorder.ctrl[step], expected, err_msg=f"{step}")


def test_modelled_solve_shorter_than_the_period(robot, base_cfg, control_recorder):
    """A modelled 6.2 ms solve: the torque acts 7 physics steps late, the ticks stay 10 ms
    apart."""
    clock = FakeClock()
    cfg = _paper(base_cfg, 0.1)
    ctrl = ReportingController(StandController(robot), clock, 0.0137, 0.0062)
    log = simulate(robot, ctrl, cfg, clock=clock)
    np.testing.assert_allclose(log.t, 0.01 * np.arange(10), atol=1e-12)
    np.testing.assert_allclose(log.t_apply, log.t + 0.007, atol=1e-12)
    for step in range(100):
        i, phase = divmod(step, 10)
        expected = log.ctrl[i] if phase >= 7 else (log.ctrl[i - 1] if i else np.zeros(robot.nu))
        np.testing.assert_array_equal(control_recorder.ctrl[step], expected, err_msg=f"{step}")


def test_measured_model_times_the_step_on_the_clock(robot, base_cfg):
    """solve_time_model = "measured": the delay is the clock's 3.7 ms, whatever the controller
    reports."""
    clock = FakeClock()
    cfg = short(base_cfg, 0.1, controller__realtime=True)
    log = simulate(robot, ReportingController(StandController(robot), clock, 0.0037, 0.015),
                   cfg, clock=clock)
    np.testing.assert_allclose(log.t, 0.01 * np.arange(10), atol=1e-12)
    np.testing.assert_allclose(log.t_apply, log.t + 0.004, atol=1e-12)


@pytest.mark.parametrize("reported", [float("nan"), -0.001])
def test_a_modelled_solve_time_must_be_a_time(robot, base_cfg, reported):
    clock = FakeClock()
    log = simulate(robot, ReportingController(StandController(robot), clock, 0.001, reported),
                   _paper(base_cfg, 0.1), clock=clock)
    assert log.outcome == "error" and log.n_ticks == 0  # stopped before it was logged
    assert "controller.solve_time_model = 'paper'" in log.reason, log.reason


# ------------------------------------------------------------------ the controller


@pytest.fixture(scope="module")
def paper_controller(robot, base_cfg):
    return Controller(robot, _paper(base_cfg, 0.2))


def test_the_controller_reports_the_modelled_time(robot, base_cfg, paper_controller):
    """Each tick's solve_s is its SQP iterations times the model's time per iteration; at
    alpha = 0.5 three iterations take 9.4 ms: the torque acts 10 ms late, ticks stay 10 ms
    apart. Two runs give the same log bit for bit (no wall time enters)."""
    cfg = _paper(base_cfg, 0.2)
    per_iter = paper_iteration_s(paper_reference_nodes(5))
    logs = [simulate(robot, paper_controller, cfg) for _ in range(2)]
    log = logs[0]
    assert log.outcome == "completed" and log.n_ticks == 20
    np.testing.assert_allclose(log.solve_s, log.sqp_iter * per_iter, rtol=1e-12)
    assert np.all(log.sqp_iter == 3)
    np.testing.assert_allclose(log.t, 0.01 * np.arange(20), atol=1e-12)
    np.testing.assert_allclose(log.t_apply, log.t + 0.010, atol=1e-12)
    for name in ("tau", "qpos", "qvel", "solve_s"):
        np.testing.assert_array_equal(getattr(logs[1], name), getattr(log, name), err_msg=name)


def test_paused_runs_do_not_depend_on_the_model(robot, base_cfg):
    """With the simulation paused the model changes the reported solve time only: the same
    torques and states bit for bit."""
    logs = {}
    for model in ("measured", "paper"):
        cfg = short(base_cfg, 0.2, controller__solve_time_model=model)
        logs[model] = simulate(robot, Controller(robot, cfg), cfg)
    for name in ("tau", "qpos", "qvel", "t", "t_apply"):
        np.testing.assert_array_equal(getattr(logs["paper"], name),
                                      getattr(logs["measured"], name), err_msg=name)
    per_iter = paper_iteration_s(paper_reference_nodes(5))
    np.testing.assert_allclose(logs["paper"].solve_s, logs["paper"].sqp_iter * per_iter)
    assert not np.allclose(logs["measured"].solve_s, logs["paper"].solve_s)


def test_no_delay_compensation_plans_from_the_measured_state(robot, base_cfg,
                                                           paper_controller):
    """controller.delay_ema = 0: a realtime controller solves from the measured state, tick
    for tick as a paused one; with the default weight it plans from a predicted state."""
    states = [(robot.q_stand.copy(), np.full(robot.nv, 0.01 * k)) for k in range(4)]
    off = Controller(robot, _paper(base_cfg, 0.2, controller__delay_ema=0.0))
    paused = Controller(robot, short(base_cfg, 0.2))
    paper_controller.reset(0.0, robot.q_stand, np.zeros(robot.nv))
    for k, (q, v) in enumerate(states):
        a, b, c = (ctl.step(0.01 * k, q, v) for ctl in (off, paused, paper_controller))
        assert a.ok and b.ok and c.ok
        np.testing.assert_array_equal(a.tau, b.tau)
        if k:  # the first tick has no plan to predict with
            assert not np.array_equal(c.tau, b.tau)
    with pytest.raises(ConfigError, match="controller.delay_ema"):
        base_cfg.replace_dotted({"controller.delay_ema": -0.1})
