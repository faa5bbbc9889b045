"""solver.cost_scaling: "time_steps" multiplies the cost of every stage but the terminal one by
its time step (acados' "scaling" of the cost module, what acados' Python interface sets by
default), "none" leaves every stage's cost as written.

What acados v0.2.2 scales (NONLINEAR_LS and EXTERNAL alike): the cost value, its gradient with
the slack part (z, Z s), the Gauss-Newton Hessian and the QP's slack Hessian Z. Here: the
reported cost against a cost evaluated in Python at the returned iterate, the QP Hessians of
both settings at the same linearisation point, and the solution of the scaled problem against
the unscaled solver (and IPOPT) with every stage's weights and slack penalties multiplied by
its time step.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from toy_problems import PARAMS, X0, max_error, two_phase_toy

from cfmpc.config import load_config
from cfmpc.configlib import FieldValueError
from cfmpc.errors import ConfigError
from cfmpc.ocp import Phase, Problem, solve_ipopt
from cfmpc.solver import Solver, SolverOptions

TIGHT = dict(max_iter=60, tol_stat=1e-9, tol_eq=1e-9, tol_ineq=1e-9, tol_comp=1e-9,
             qp_tol_stat=1e-11, qp_tol_eq=1e-11, qp_tol_ineq=1e-11, qp_tol_comp=1e-11)
#: acados' own SQP without LM and regularization: the QP Hessian is the cost's alone
PLAIN = dict(adaptive_lm=False, qp_tol_strategy="FIXED", regularization="NO_REGULARIZE",
             mask_open_bounds=False, qp_warm_start_floor_sqp=0.1)
COST_FIELDS = ("w", "zl", "zu", "Zl", "Zu")


def base_data(problem):
    """The default data with the soft constraint of phase "a" tightened: its slacks are
    active at the solution (x0 violates it already)."""
    data = problem.default_data()
    data.set_constraint_bounds("a", "soft", upper=0.0)
    return data


def make(problem, cache_dir, data=None, **kw):
    s = Solver(problem, SolverOptions(**kw), cache_dir=cache_dir)
    s.data = (data if data is not None else base_data(problem)).copy()
    s.data.set_x0(X0)
    s.data.set_params(PARAMS)
    return s


def factors(problem, scaling):
    """The factor acados applies to each stage's cost."""
    return [1.0 if scaling == "none" or st.terminal else st.dt for st in problem.stages]


def scaled_data(problem):
    """The problem's default data with every stage's weights and slack penalties multiplied
    by that stage's factor under "time_steps"."""
    data = base_data(problem)
    for st, f in zip(problem.stages, factors(problem, "time_steps"), strict=True):
        for field in COST_FIELDS:
            data.stage(field, st.index)[:] *= f
    data.touch(*COST_FIELDS)
    return data


def stage_costs(solver):
    """Each stage's cost 0.5 sum w (y - yref)^2 + zl sl + zu su + 0.5 (Zl sl^2 + Zu su^2)
    at the solver's iterate, evaluated here (the data's own weights, no factor)."""
    problem, d = solver.problem, solver.data
    x = np.split(solver.get("x"), np.cumsum([st.nx for st in problem.stages])[:-1])
    u = np.split(solver.get("u"), np.cumsum([st.nu for st in problem.stages])[:-1])
    sl, su = solver.get("sl"), solver.get("su")
    slacks = {f: d.flat(f) for f in ("zl", "zu", "Zl", "Zu")}
    costs, off = [], 0
    for st in problem.stages:
        m = st.model
        y = ca.Function("y", [m.x, m.u, m.p], [m.y_expr()])
        r = np.asarray(y(x[st.index], u[st.index], d.stage("p", st.index))).ravel()
        r = r - d.stage("yref", st.index)
        c = 0.5 * float(np.sum(d.stage("w", st.index) * r * r))
        s = slice(off, off + st.ns)
        off += st.ns
        c += float(slacks["zl"][s] @ sl[s] + slacks["zu"][s] @ su[s])
        c += 0.5 * float(slacks["Zl"][s] @ sl[s] ** 2 + slacks["Zu"][s] @ su[s] ** 2)
        costs.append(c)
    assert off == sl.size
    return np.array(costs)


@pytest.mark.parametrize("cost_form", ["external", "nls"])
def test_reported_cost_is_the_stage_costs_times_their_time_steps(toy, cache_dir, cost_form):
    for scaling in ("none", "time_steps"):
        with make(toy, cache_dir, cost_form=cost_form, cost_scaling=scaling, **TIGHT) as s:
            res = s.solve()
            assert res.status_name == "SUCCESS"
            costs = stage_costs(s)
            assert np.abs(np.concatenate([s.get("sl"), s.get("su")])).max() > 1e-3  # slack on
        want = float(np.dot(factors(toy, scaling), costs))
        assert res.cost == pytest.approx(want, rel=1e-12), scaling
        if scaling == "time_steps":  # the factors matter on this toy
            assert abs(res.cost - costs.sum()) > 0.1 * res.cost


@pytest.mark.parametrize("cost_form", ["external", "nls"])
def test_qp_hessians_are_scaled_by_the_time_steps_terminal_not(toy, cache_dir, cost_form):
    # one iteration from the same start: both QPs are built at the same linearisation point
    H = {}
    for scaling in ("none", "time_steps"):
        with make(toy, cache_dir, cost_form=cost_form, cost_scaling=scaling, max_iter=1,
                  **PLAIN) as s:
            s.solve()
            H[scaling] = [s.qp_hessian(st.index) for st in toy.stages]
    for st, f, a, b in zip(toy.stages, factors(toy, "time_steps"), H["none"], H["time_steps"],
                           strict=True):
        assert np.abs(a).max() > 0
        np.testing.assert_allclose(b, f * a, rtol=1e-15, atol=0, err_msg=f"stage {st.index}")
    assert toy.stages[-1].terminal and factors(toy, "time_steps")[-1] == 1.0
    assert any(st.dt != 1.0 for st in toy.stages[:-1])


@pytest.mark.parametrize("kw", [PLAIN, {}], ids=["plain", "defaults"])
def test_scaling_equals_weights_and_slack_penalties_times_the_time_steps(toy, cache_dir, kw):
    # cost value, gradient (slack part included), Gauss-Newton Hessian and the slack Hessian
    # Z all carry the factor: the scaled problem is the unscaled one with scaled data
    data = scaled_data(toy)
    with make(toy, cache_dir, cost_scaling="time_steps", **TIGHT, **kw) as a, \
            make(toy, cache_dir, data=data, cost_scaling="none", **TIGHT, **kw) as b:
        ra, rb = a.solve(), b.solve()
        assert ra.status_name == rb.status_name == "SUCCESS"
        assert max_error(ra, rb) < 1e-9
        assert ra.cost == pytest.approx(rb.cost, rel=1e-10)
        for field in ("sl", "su", "lam", "pi"):
            np.testing.assert_allclose(a.get(field), b.get(field), rtol=0, atol=1e-7,
                                       err_msg=field)
    ref = solve_ipopt(toy, X0, data, params=PARAMS)
    assert ref.success and max_error(ra, ref) < 1e-6
    assert ra.cost == pytest.approx(ref.cost, rel=1e-7)
    unscaled = solve_ipopt(toy, X0, base_data(toy), params=PARAMS)
    assert max_error(ra, unscaled) > 1e-2  # a different problem


def test_none_with_unit_time_steps_is_time_steps_bit_for_bit(cache_dir):
    # with every time step 1 the two settings run the same arithmetic: "none" changes the
    # factor only (acados' cost modules take 1, their default, without the setting)
    base = two_phase_toy("toy_unit_dt")
    unit = Problem("toy_unit_dt", [Phase(ph.model, ph.n_stages, 1.0, ph.name)
                                   for ph in base.phases], base.terminal)
    results = {}
    for scaling in ("none", "time_steps"):
        with make(unit, cache_dir, cost_scaling=scaling) as s:
            results[scaling] = [s.solve() for _ in range(3)]
    for a, b in zip(results["none"], results["time_steps"], strict=True):
        np.testing.assert_array_equal(a.x_flat, b.x_flat)
        np.testing.assert_array_equal(a.u_flat, b.u_flat)
        assert a.cost == b.cost


def test_bad_cost_scaling_is_a_one_line_error_naming_the_key(tmp_path: Path):
    with pytest.raises(FieldValueError, match="cost_scaling"):
        SolverOptions(cost_scaling="dt").validate()  # type: ignore[arg-type]
    path = tmp_path / "run.toml"
    path.write_text("[solver]\ncost_scaling = 'dt'\n")
    with pytest.raises(ConfigError, match=rf"^{path}: solver\.cost_scaling: .*'time_steps'"
                       ) as info:
        load_config(path)
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match=r"^overrides: solver\.cost_scaling: "):
        load_config().replace_dotted({"solver.cost_scaling": "both"})
    run = subprocess.run([sys.executable, "-m", "cfmpc", "walk", "--set",
                          "solver.cost_scaling=dt", "--duration", "0.1", "--no-plots"],
                         capture_output=True, text=True, check=False)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "solver.cost_scaling" in lines[0], run.stderr
    assert "Traceback" not in run.stderr


def test_config_passes_cost_scaling_to_the_solver():
    for scaling in ("none", "time_steps"):
        cfg = load_config().replace_dotted({"solver.cost_scaling": scaling})
        assert cfg.solver.cost_scaling == scaling
