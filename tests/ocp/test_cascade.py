"""The paper's stage models: WB dynamics vs Pinocchio, SRB dynamics vs finite differences,
the transition map vs the kinematics, and the cascade NLP solved by IPOPT."""

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from cfmpc.config import load_config
from cfmpc.controller import Linearization, References, TermWriter
from cfmpc.kinematics import SymbolicKinematics
from cfmpc.ocp import solve_ipopt
from cfmpc.ocp.cascade import build_models, build_problem
from cfmpc.robot import load_robot


@pytest.fixture(scope="module")
def setup():
    robot = load_robot("heron")
    cfg = load_config()
    kin = SymbolicKinematics.from_robot(robot)
    models = build_models(robot, cfg, kin)
    return robot, cfg, kin, models, Linearization(robot)


def _random_state(robot, rng):
    q = robot.q_stand.copy()
    q[7:] += rng.uniform(-0.2, 0.2, robot.nj)
    quat = pin.Quaternion(pin.exp3(rng.uniform(-0.3, 0.3, 3)))
    q[3:7] = quat.coeffs()
    return q, rng.normal(size=robot.nv)


def test_wb_dynamics_match_pinocchio_forward_dynamics(setup):
    robot, cfg, _, models, tb = setup
    rng = np.random.default_rng(0)
    f = models.wb.functions()["dyn_fun"]
    dt = cfg.horizon.dt_wb
    for _ in range(5):
        q0, v0 = _random_state(robot, rng)
        p = tb.wb_params(q0, v0)
        u = rng.normal(size=models.wb.nu) * 10
        x = np.concatenate([np.zeros(robot.nv), v0])
        x_next = np.asarray(f(x, u, p)).ravel()
        terms = robot.whole_body_terms(q0, v0)
        tau = robot.B @ u[:12] + terms.J_contact["left"].T @ u[12:18]
        tau += terms.J_contact["right"].T @ u[18:24] - robot.damping * v0
        a = pin.aba(robot.pin_model, pin.Data(robot.pin_model), q0, v0, tau)
        np.testing.assert_allclose(x_next[:18], dt * v0, atol=1e-12)
        np.testing.assert_allclose(x_next[18:], v0 + dt * a, rtol=1e-9, atol=1e-9)


def _set_contact(models, name, p, contact):
    p = p.copy()
    p[getattr(models, name).p_layout.slice("contact")] = contact
    return p


def test_a_swing_foot_wrench_does_not_act(setup):
    """Contact parameter 0: that foot's wrench leaves the WB and SRB dynamics unchanged (and
    the other foot's still acts); 1: the wrench acts as above."""
    robot, _, _, models, tb = setup
    rng = np.random.default_rng(3)
    q0, v0 = _random_state(robot, rng)
    cases = (("wb", tb.wb_params(q0, v0), np.concatenate([np.zeros(robot.nv), v0]),
              {"left": slice(12, 18), "right": slice(18, 24)}),
             ("srb", tb.srb_params(q0), rng.normal(size=18) * 0.1,
              {"left": slice(0, 6), "right": slice(6, 12)}))
    for name, p, x, cols in cases:
        f = getattr(models, name).functions()["dyn_fun"]
        u = rng.normal(size=getattr(models, name).nu) * 20
        for k, side in enumerate(("left", "right")):
            contact = np.ones(2)
            contact[k] = 0.0
            pc = _set_contact(models, name, p, contact)
            u_zero = u.copy()
            u_zero[cols[side]] = 0.0
            np.testing.assert_allclose(np.asarray(f(x, u, pc)).ravel(),
                                       np.asarray(f(x, u_zero, p)).ravel(), rtol=0, atol=1e-12)
            other = "right" if side == "left" else "left"
            u_other = u.copy()
            u_other[cols[other]] *= 2.0
            assert not np.allclose(np.asarray(f(x, u_other, pc)), np.asarray(f(x, u, pc)))


def test_srb_dynamics_jacobian_against_finite_differences(setup):
    robot, _, _, models, tb = setup
    rng = np.random.default_rng(1)
    fns = models.srb.functions()
    f, fj = fns["dyn_fun"], fns["dyn_fun_jac"]
    q0, _ = _random_state(robot, rng)
    p = tb.srb_params(q0)
    x, u = rng.normal(size=18) * 0.1, rng.normal(size=18) * 20
    _, jac_t = fj(x, u, p)
    jac = np.asarray(jac_t).T  # d phi / d [u; x]
    z = np.concatenate([u, x])
    h = 1e-6  # central differences: truncation ~h^2 |f'''| + rounding ~eps |f| / h, both < 1e-7
    fd = np.empty_like(jac)
    for i in range(z.size):
        e = np.zeros(z.size)
        e[i] = h
        up = np.asarray(f((z + e)[18:], (z + e)[:18], p)).ravel()
        dn = np.asarray(f((z - e)[18:], (z - e)[:18], p)).ravel()
        fd[:, i] = (up - dn) / (2 * h)
    np.testing.assert_allclose(jac, fd, atol=1e-6 * (1 + np.abs(jac).max()))


def test_srb_dynamics_balance_gravity(setup):
    robot, cfg, _, models, tb = setup
    f = models.srb.functions()["dyn_fun"]
    q0 = robot.q_stand
    p = tb.srb_params(q0)
    terms = robot.srb_terms(q0)
    mg = robot.mass * 9.81
    feet = [np.array([terms.com_base[0], y, -0.7]) for y in (0.09, -0.09)]
    x = np.concatenate([np.zeros(12), *feet])
    u = np.zeros(18)
    u[2] = u[8] = mg / 2  # equal vertical forces straight under the CoM's x
    x_next = np.asarray(f(x, u, p)).ravel()
    np.testing.assert_allclose(x_next[6:12], 0.0, atol=1e-9 * mg)


def test_transition_map_matches_kinematics(setup):
    robot, _, kin, models, tb = setup
    rng = np.random.default_rng(2)
    f = models.transition.functions()["dyn_fun"]
    for _ in range(3):
        q0, v0 = _random_state(robot, rng)
        dq = rng.normal(size=18) * 0.1
        x = np.concatenate([dq, v0])
        out = np.asarray(f(x, np.zeros(0), tb.wb_params(q0, v0))).ravel()
        vals = kin.evaluate(q0, dq, v0)
        np.testing.assert_allclose(out[:6], dq[:6], atol=1e-15)
        np.testing.assert_allclose(out[6:12], v0[:6], atol=1e-15)
        np.testing.assert_allclose(out[12:15], vals["sole_position_body_left"], atol=1e-12)
        np.testing.assert_allclose(out[15:18], vals["sole_position_body_right"], atol=1e-12)


def test_standing_plan_with_ipopt_is_static(setup):
    robot, cfg, kin, _, _ = setup
    cfg = cfg.replace_dotted({"gait.kind": "stand", "target.vx": 0.0})
    models = build_models(robot, cfg, kin)
    prob = build_problem(models)
    data = prob.default_data()
    q, v = robot.q_stand.copy(), np.zeros(robot.nv)
    vals = kin.evaluate(q, np.zeros(18))
    nominal = np.concatenate([vals[f"sole_position_body_{s}"][:2] for s in ("left", "right")])
    refs = References(robot, cfg, models.n_wb, models.dt_wb, models.geometry.fz_max, nominal,
                      kin=kin)
    lin = Linearization(robot)
    wb = lin.wb_params(q, v)
    TermWriter(prob, models).write(data, refs.tick(0.0, q, v, lin.jc, lin.sole_rot), wb,
                                   lin.srb_params(q))
    x0 = np.concatenate([np.zeros(18), v])
    data.set_x0(x0)
    xs = np.concatenate([np.zeros(12), vals["sole_position_body_left"],
                         vals["sole_position_body_right"]])
    res = solve_ipopt(prob, x0, data, x_init=[x0] * 6 + [xs] * 6, tol=1e-8, max_iter=200)
    assert res.success, res.status
    mg = robot.mass * np.linalg.norm(robot.gravity)
    for k in range(models.n_wb):
        fz = res.u[k][14] + res.u[k][20]
        assert fz == pytest.approx(mg, rel=0.05)
    for x in res.x:
        assert np.max(np.abs(x[:6])) < 5e-3  # the base stays where it is
    assert ca.DM(res.cost).is_regular()


@pytest.mark.slow
def test_default_walk_stays_up_on_its_feet_at_the_commanded_speed(tmp_path):
    """configs/paper.toml, 5 s at 0.3 m/s: stays up, height within 10 cm of the target at
    every tick, only the feet touch the floor (else the loop reports a fall), speed within
    0.05 m/s over the last 3 s."""
    from cfmpc.controller import Controller
    from cfmpc.sim.loop import simulate
    from cfmpc.sim.metrics import summarize

    robot = load_robot("heron")
    cfg = load_config()
    log = simulate(robot, Controller(robot, cfg), cfg, out_dir=tmp_path)
    s = summarize(log, cfg)
    assert not s["fell"] and s["outcome"] == "completed", s["reason"]
    assert s["duration_s"] == pytest.approx(cfg.sim.duration)
    assert np.all(np.abs(log.qpos[:, 2] - log.meta["target_base_height"]) < 0.10)
    assert abs(s["mean_speed_mps"] - cfg.target.vx) < 0.05
    assert s["fallbacks"] == 0


def test_external_cost_hessian_is_the_lower_triangle_of_gauss_newton(setup):
    # the external cost form's y_fun_jac returns J^T diag(w) J's lower triangle only (HPIPM and
    # the projections read that); mirrored it is the Gauss-Newton Hessian of the nls form's J
    robot, _, _, models, _ = setup
    rng = np.random.default_rng(5)
    for m in (models.wb, models.transition, models.srb):
        ext = m.functions(cost_form="external")["y_fun_jac"]
        nls = m.functions(cost_form="nls")["y_fun_jac"]
        ny = m.y_layout.size
        assert ext.sparsity_out(2).is_tril(), m.name
        x, u = rng.normal(size=m.nx) * 0.1, rng.normal(size=m.nu)
        p = rng.normal(size=m.np) * 0.1
        yref, w = rng.normal(size=ny), rng.uniform(0.5, 2.0, ny)
        h = np.asarray(ca.densify(ext(x, u, ca.DM(0, 1), np.concatenate([p, yref, w]))[2]))
        jac_t = np.asarray(ca.densify(nls(x, u, ca.DM(0, 1), p)[1]))  # (nu + nx, ny)
        gn = jac_t @ np.diag(w) @ jac_t.T
        np.testing.assert_array_equal(np.triu(h, 1), 0.0)
        full = np.tril(h) + np.tril(h, -1).T
        np.testing.assert_allclose(full, gn, rtol=1e-10, atol=1e-10 * max(1.0, np.abs(gn).max()))
