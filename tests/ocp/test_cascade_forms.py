"""The cheapest solver forms (boxes, linear rows) pose the same problem as nonlinear rows:
on a recorded walking state both take the same SQP step."""

from __future__ import annotations

import numpy as np
import pytest

from cfmpc.config import load_config
from cfmpc.controller import Controller
from cfmpc.robot import load_robot

# the same QP step: one SQP iteration from the same iterate, its QP solved to a tight
# tolerance from a cold start (the QP is strictly convex after PROJECT, so the step is unique;
# over several SQP iterations its ill-conditioning lets round-off grow beyond 1e-6); HPIPM
# from acados' default barrier start (qp_mu0 = 1): from the walk's 10, a cold QP solved to 1e-8
# can end in a min-step on such a state
TIGHT = {"solver.qp_mu0": 1.0,
    "solver.max_iter": 1, "solver.qp_tol_strategy": "FIXED", "solver.qp_iter_max": 200,
    "solver.qp_tol_stat": 1e-8, "solver.qp_tol_eq": 1e-8, "solver.qp_tol_ineq": 1e-8,
    "solver.qp_tol_comp": 1e-8, "solver.qp_warm_start": 0, "solver.first_qp_warm_start": 0,
}


@pytest.fixture(scope="module")
def recorded():
    """The state of a walk at t = 0.2 s (right foot standing, left foot swinging)."""
    from cfmpc.sim.loop import simulate

    robot = load_robot("heron")
    cfg = load_config().replace_dotted({"sim.duration": 0.21})
    log = simulate(robot, Controller(robot, cfg), cfg)
    return robot, float(log.t[-1]), log.q[-1], log.v[-1]


def test_box_and_linear_forms_give_the_nonlinear_solution(recorded):
    robot, t, q, v = recorded
    results = {}
    for forms in ("cheapest", "nonlinear"):
        cfg = load_config().replace_dotted({**TIGHT, "constraints.forms": forms})
        ctl = Controller(robot, cfg)
        kinds = {c.kind for c in ctl.models.wb.constraints}
        assert kinds == ({"box_u", "box_x", "linear", "nonlinear"} if forms == "cheapest"
                         else {"nonlinear"})
        res = ctl.step(t, q, v)
        assert res.ok and res.sqp_iter == 1, (forms, res.status, res.sqp_iter)
        results[forms] = (ctl.solver.get("x"), ctl.solver.get("u"))
    (xa, ua), (xb, ub) = results["cheapest"], results["nonlinear"]
    assert np.max(np.abs(xa - xb)) < 1e-6
    assert np.max(np.abs(ua - ub)) / max(1.0, np.max(np.abs(ub))) < 1e-6
