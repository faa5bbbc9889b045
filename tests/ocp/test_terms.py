"""Every cost and constraint term of the cascade, alone: its CasADi Jacobian against central
finite differences at random states, inputs and realistic parameters, and its declared
solver form."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from cfmpc.config import load_config
from cfmpc.controller import Linearization
from cfmpc.kinematics import SymbolicKinematics
from cfmpc.ocp.cascade import build_models
from cfmpc.ocp.terms import SRB_CONSTRAINTS, SRB_COSTS, WB_CONSTRAINTS, WB_COSTS
from cfmpc.robot import load_robot


@pytest.fixture(scope="module")
def setup():
    robot = load_robot("heron")
    cfg = load_config()
    kin = SymbolicKinematics.from_robot(robot)
    return robot, cfg, build_models(robot, cfg, kin)


def _params(robot, model, rng):
    q = robot.q_stand.copy()
    q[7:] += rng.uniform(-0.2, 0.2, robot.nj)
    q[3:7] = pin.Quaternion(pin.exp3(rng.uniform(-0.3, 0.3, 3))).coeffs()
    v = rng.normal(size=robot.nv)
    lin = Linearization(robot)
    return lin.wb_params(q, v) if model.np > 100 else lin.srb_params(q)


def _check(model, expr, name, p, rng, tol=1e-6):
    ux = ca.vertcat(model.u, model.x)
    f = ca.Function("f", [ux, model.p], [expr])
    jac = ca.Function("j", [ux, model.p], [ca.jacobian(expr, ux)])
    for _ in range(3):
        z = rng.normal(scale=0.1, size=ux.numel())
        J = np.array(jac(z, p))
        h = 1e-6
        fd = np.zeros_like(J)
        for k in range(z.size):
            e = np.zeros_like(z)
            e[k] = h
            fd[:, k] = (np.array(f(z + e, p)) - np.array(f(z - e, p))).ravel() / (2 * h)
        scale = max(1.0, np.abs(J).max())
        assert np.abs(J - fd).max() <= tol * scale, name


@pytest.mark.parametrize("group", ["wb", "transition", "srb", "terminal"])
def test_each_term_matches_finite_differences(setup, group):
    robot, cfg, models = setup
    model = getattr(models, group)
    costs, cons = models.terms[group]
    rng = np.random.default_rng(7)
    p = _params(robot, model, rng)
    y = model.y_layout
    for spec in costs:
        term = next(t for t in model.cost_terms if t.name == spec.name)
        assert term.dim == y.block_size(spec.name)
        _check(model, term.residual, f"{group} cost {spec.name}", p, rng)
    for spec in cons:
        block = model.constraint(spec.name)
        _check(model, block.expr, f"{group} constraint {spec.name}", p, rng)


def test_terms_take_their_cheapest_forms(setup):
    _, _, models = setup
    kinds = {(g, c.name): c.kind for g in ("wb", "srb") for c in getattr(models, g).constraints}
    expected = {
        ("wb", "cone"): "linear", ("wb", "fz"): "box_u", ("wb", "torque_limits"): "box_u",
        ("wb", "no_slip"): "linear", ("wb", "foot_height"): "nonlinear",
        ("wb", "foot_flat"): "nonlinear", ("wb", "joint_position"): "box_x",
        ("wb", "joint_velocity"): "box_x", ("srb", "cone"): "linear", ("srb", "fz"): "box_u",
        ("srb", "no_slip"): "linear", ("srb", "foot_height"): "linear",
        ("srb", "reach"): "box_x",
    }  # fmt: skip
    assert kinds == expected
    # every term of the registry is in the phase's model (the paper's config enables all)
    assert {c.name for c in models.wb.cost_terms} == {c.name for c in WB_COSTS}
    assert {c.name for c in models.srb.cost_terms} == {c.name for c in SRB_COSTS}
    assert {c.name for c in models.wb.constraints} == {c.name for c in WB_CONSTRAINTS}
    assert {c.name for c in models.srb.constraints} == {c.name for c in SRB_CONSTRAINTS}
    # transition / terminal: the state-only terms
    assert {c.name for c in models.transition.cost_terms} == {c.name for c in WB_COSTS
                                                              if not c.inputs}
    assert {c.name for c in models.terminal.constraints} == {c.name for c in SRB_CONSTRAINTS
                                                             if not c.inputs}
