"""Injected solver failures in the closed loop: every fallback policy, k failures in a row.

The controller is the real one; only its solver is wrapped from outside (no controller code
is changed): at chosen ticks the wrapper raises SolverError, reports a failed status, or
returns a non-finite solution. A failure falls back, is logged and never crashes the run.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sim_helpers import short

from cfmpc.controller import Controller
from cfmpc.errors import SolverError
from cfmpc.sim import simulate


class FlakySolver:
    """Wraps the controller's solver; the solves numbered in ``fail_at`` fail as ``mode``:
    "raise" (SolverError), "status" (acados status 4, QP failure) or "nan" (a solution with
    NaN inputs)."""

    def __init__(self, inner, fail_at: set[int], mode: str) -> None:
        self.inner, self.fail_at, self.mode = inner, set(fail_at), mode
        self.calls = 0
        self._nan = False

    def __getattr__(self, name):
        return getattr(self.inner, name)

    @property
    def last_u(self) -> np.ndarray:
        u = self.inner.last_u
        return np.full_like(u, np.nan) if self._nan else u

    def solve(self):
        return self._wrapped(self.inner.solve)

    def run_program(self, program):  # the controller's warm-started ticks (tick_program)
        return self._wrapped(lambda: self.inner.run_program(program))

    def _wrapped(self, call):
        i, self.calls = self.calls, self.calls + 1
        self._nan = False
        res = call()
        if i not in self.fail_at:
            return res
        if self.mode == "raise":
            raise SolverError(f"injected failure of solve {i}")
        if self.mode == "status":
            return dataclasses.replace(res, status=4)
        self._nan = True
        return dataclasses.replace(res, u=[np.full_like(u, np.nan) for u in res.u])


@pytest.fixture(scope="module")
def controller(robot, base_cfg):
    return Controller(robot, base_cfg)


FIRST = 20  # the first failing tick


def _run(robot, controller, base_cfg, *, policy: str, k: int, mode: str, max_fail: int = 10):
    cfg = short(base_cfg, 0.5, controller__fallback=policy,
                controller__max_consecutive_failures=max_fail)
    controller.cfg = cfg  # the policy is read from the controller's config at every tick
    real = controller.solver
    controller.solver = FlakySolver(real, set(range(FIRST, FIRST + k)), mode)
    try:
        return simulate(robot, controller, cfg)
    finally:
        controller.solver = real


@pytest.mark.parametrize("mode", ["raise", "status", "nan"])
def test_previous_plan_plays_the_last_plan_through_k_failures(robot, controller, base_cfg, mode):
    k = 4
    log = _run(robot, controller, base_cfg, policy="previous_plan", k=k, mode=mode)
    assert log.outcome == "completed", log.reason
    failed = np.flatnonzero(~log.ok)
    np.testing.assert_array_equal(failed, np.arange(FIRST, FIRST + k))
    texts = set(log.fallback[failed])
    want = {"raise": "solver error: injected failure", "status": "status 4",
            "nan": "non-finite"}[mode]
    assert all(t.startswith(want) for t in texts), texts
    # the plan of the last good tick, stage by stage (dt_wb = 20 ms, ticks 10 ms apart)
    plan = log.predicted["u_wb"][FIRST - 1]
    nj = robot.nj
    for j in range(k):
        stage = min(int(np.floor((j + 1) * 0.01 / 0.02 + 1e-9)), plan.shape[0] - 1)
        want_tau = np.clip(plan[stage, :nj], robot.tau_min, robot.tau_max)
        np.testing.assert_allclose(log.tau_cmd[FIRST + j], want_tau, atol=1e-12)
    assert np.all(log.ok[FIRST + k:]) and log.meta["outcome"] == "completed"


def test_hold_repeats_the_last_torque(robot, controller, base_cfg):
    log = _run(robot, controller, base_cfg, policy="hold", k=3, mode="status")
    assert log.outcome == "completed"
    for j in range(3):
        np.testing.assert_array_equal(log.tau_cmd[FIRST + j], log.tau_cmd[FIRST - 1])


def test_damping_applies_joint_damping_on_the_measured_velocity(robot, controller, base_cfg):
    log = _run(robot, controller, base_cfg, policy="damping", k=2, mode="raise")
    assert log.outcome == "completed"
    for i in (FIRST, FIRST + 1):
        want = np.clip(-robot.damping[6:] * log.v[i, 6:], robot.tau_min, robot.tau_max)
        np.testing.assert_allclose(log.tau_cmd[i], want, atol=1e-12)


def test_abort_stops_the_run_with_one_line_and_keeps_the_log(robot, controller, base_cfg):
    log = _run(robot, controller, base_cfg, policy="abort", k=1, mode="status")
    assert log.outcome == "error" and log.n_ticks == FIRST
    assert log.reason.startswith("controller.step raised SolverError: controller: solve "
                                 "failed at t = 0.200 s (status 4)")
    assert "\n" not in log.reason


@pytest.mark.parametrize(("k", "outcome"), [(3, "completed"), (4, "failed")])
def test_k_failures_in_a_row_against_max_consecutive_failures(robot, controller, base_cfg, k,
                                                              outcome):
    log = _run(robot, controller, base_cfg, policy="previous_plan", k=k, mode="nan",
               max_fail=4)
    assert log.outcome == outcome
    if outcome == "failed":
        assert log.reason == ("4 consecutive failed solves (controller.max_consecutive_failures"
                              f" = 4) at t = {0.01 * (FIRST + 3):.3f} s")
        assert log.n_ticks == FIRST + 4 and not np.any(log.ok[FIRST:])
    else:
        assert int(np.count_nonzero(~log.ok)) == 3


def test_failures_that_are_not_in_a_row_never_stop_the_run(robot, controller, base_cfg):
    cfg = short(base_cfg, 0.5, controller__max_consecutive_failures=2)
    controller.cfg = cfg
    real = controller.solver
    controller.solver = FlakySolver(real, {5, 7, 9, 11, 13, 15}, "raise")
    try:
        log = simulate(robot, controller, cfg)
    finally:
        controller.solver = real
    assert log.outcome == "completed" and int(np.count_nonzero(~log.ok)) == 6
