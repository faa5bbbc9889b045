"""The multi-phase acados solver on a two-phase toy with a 4 -> 2 transition, against IPOPT."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from toy_problems import PARAMS, X0, max_error, two_phase_toy

from cfmpc.errors import CfmpcError, SolverError
from cfmpc.ocp import solve_ipopt
from cfmpc.solver import Solver, SolverOptions
from cfmpc.solver.solver import ITER_COLUMNS

TIGHT = dict(
    max_iter=60,
    tol_stat=1e-8,
    tol_eq=1e-8,
    tol_ineq=1e-8,
    tol_comp=1e-8,
    qp_tol_stat=1e-10,
    qp_tol_eq=1e-10,
    qp_tol_ineq=1e-10,
    qp_tol_comp=1e-10,
)
PLAIN = SolverOptions(  # acados' own SQP (not glue-driven)
    adaptive_lm=False, qp_tol_strategy="FIXED", regularization="NO_REGULARIZE",
    mask_open_bounds=False, qp_warm_start_floor_sqp=0.1, **TIGHT
)


def ipopt(problem, x0=X0, params=PARAMS, data=None):
    ref = solve_ipopt(problem, x0, data, params=params)
    assert ref.success, ref.status
    return ref


def make(problem, options, cache_dir, params=PARAMS, x0=X0):
    s = Solver(problem, options, cache_dir=cache_dir)
    s.data.set_x0(x0)
    s.data.set_params(params)
    return s


@pytest.mark.parametrize(
    "kw",
    [
        {},  # Appendix B defaults: adaptive LM + adaptive QP tol + PROJECT (driven)
        dict(adaptive_lm=False, qp_tol_strategy="FIXED", regularization="NO_REGULARIZE",
             mask_open_bounds=False, qp_warm_start_floor_sqp=0.1),
        dict(adaptive_lm=False, qp_tol_strategy="FIXED", levenberg_marquardt=1e-3,
             mask_open_bounds=False, qp_warm_start_floor_sqp=0.1),
        dict(adaptive_lm=False),  # adaptive QP tolerance only
        dict(qp_tol_strategy="FIXED"),  # adaptive LM only
        dict(adaptive_lm=False, qp_tol_strategy="FIXED", globalization="merit_backtracking",
             projection="acados", mask_open_bounds=False, qp_warm_start_floor_sqp=0.1),
        dict(qp_warm_start=2, hpipm_mode="ROBUST"),
    ],
    ids=["defaults", "plain", "fixed_lm", "adaptive_qp_tol", "adaptive_lm", "merit", "robust"],
)
def test_matches_ipopt(toy, cache_dir, kw):
    ref = ipopt(toy)
    with make(toy, SolverOptions(**{**TIGHT, **kw}), cache_dir) as s:
        res = s.solve()
    assert res.status_name == "SUCCESS", res
    assert max_error(res, ref) < 1e-6
    assert res.cost == pytest.approx(ref.cost, rel=1e-7)
    assert [x.size for x in res.x] == [4] * 5 + [2] * 4
    assert [u.size for u in res.u] == [2] * 4 + [0] + [1] * 3 + [0]


def test_new_parameters_give_the_new_solution(toy, cache_dir):
    with make(toy, PLAIN, cache_dir) as s:
        first = s.solve()
        assert max_error(first, ipopt(toy)) < 1e-6
        new = {"a": np.array([[0.5], [1.0], [1.5], [2.0]]), "t": [1.2]}  # per stage in "a"
        s.data.set_params(new)
        s.data.set_x0([0.2, 0.0, -0.1, 0.1])
        res = s.solve()
        ref = ipopt(toy, x0=[0.2, 0.0, -0.1, 0.1], params=new)
        assert res.status == 0
        assert max_error(res, ref) < 1e-6
        assert max_error(res, first) > 1e-3


def test_x0_alone_is_sent_and_fixes_the_first_state(toy, cache_dir):
    # set_x0 marks only the x0 field changed (the glue's stage-0 x boxes), not lbx / ubx
    with make(toy, PLAIN, cache_dir) as s:
        s.solve()
        x0 = [0.3, -0.1, 0.05, 0.2]
        s.data.set_x0(x0)
        assert s.data.dirty == {"x0"}
        res = s.solve()
        assert res.status == 0
        np.testing.assert_array_equal(res.x[0], x0)
        assert max_error(res, ipopt(toy, x0=x0)) < 1e-6


def test_rti_converges_to_the_same_solution(toy, cache_dir):
    ref = ipopt(toy)
    for kw in (dict(adaptive_lm=False, qp_tol_strategy="FIXED"), {}):
        with make(toy, SolverOptions(nlp_solver="SQP_RTI", **kw), cache_dir) as s:
            for _ in range(40):
                res = s.solve()
                assert res.sqp_iter == 1
            assert max_error(res, ref) < 1e-6, kw
            assert res.residuals["stat"] < 1e-6


def test_two_interleaved_solvers_equal_each_alone(toy, cache_dir):
    other = two_phase_toy("toy2b", gain=0.9, n_a=3, n_b=4)
    opts = SolverOptions(max_iter=2)

    def run(solvers, order):
        out = {k: [] for k in solvers}
        for k in order:
            s, x0 = solvers[k]
            s.data.set_x0(x0)
            out[k].append(np.concatenate(s.solve().x))
            x0 += 0.01
        return out

    def fresh():
        return {
            "A": (make(toy, opts, cache_dir), X0.copy()),
            "B": (make(other, opts, cache_dir), X0[::-1].copy()),
        }

    alone_a = run(fresh(), ["A"] * 5)["A"]
    alone_b = run(fresh(), ["B"] * 5)["B"]
    mixed = run(fresh(), ["A", "B"] * 5)
    for a, b in zip(alone_a, mixed["A"], strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(alone_b, mixed["B"], strict=True):
        np.testing.assert_array_equal(a, b)


def test_adaptive_strategies_are_active(toy, cache_dir):
    ref = ipopt(toy)
    with make(toy, SolverOptions(**TIGHT), cache_dir) as s:
        res = s.solve()
    it = res.iterations
    assert res.status == 0 and max_error(res, ref) < 1e-6
    lm = it[:-1, 6]  # the converged last row solves no QP
    assert np.all(lm > 0) and lm[-1] < lm[0]
    qp_tol = it[:-1, 7]
    assert qp_tol[0] == pytest.approx(1e-2)  # min(0.1 * residual, qp_tol_max) on a far iterate
    assert qp_tol[-1] < qp_tol[0]


def test_weights_references_bounds_and_slacks_at_run_time(toy, cache_dir):
    data = toy.default_data()
    data.set_params("a", [1.0])
    data.set_params("t", [0.8])
    data.set_weight("a", "nl", 0.0)  # switch a term off
    data.set_weight("a", "track", [[1.0, 2.0]] * 4)
    data.set_yref("b", "track", 0.4, stages=[1, 2])
    data.set_h_bounds("b", "gnl", lower=-0.5, upper=0.5)
    data.set_bounds("a", "u", "f", lower=-0.6, upper=0.6, stages=[0])
    data.set_h_bounds("a", "soft", upper=-0.2)  # infeasible at stage 0 (x0 gives 0.2): slack
    data.set_slack_weights("a", "soft", l1=5.0, l2=2.0)
    ref = solve_ipopt(toy, X0, data)
    with make(toy, PLAIN, cache_dir) as s:
        s.data.set_weight("a", "nl", 0.0)
        s.data.set_weight("a", "track", [[1.0, 2.0]] * 4)
        s.data.set_yref("b", "track", 0.4, stages=[1, 2])
        s.data.set_constraint_bounds("b", "gnl", lower=-0.5, upper=0.5)
        s.data.set_bounds("a", "u", "f", lower=-0.6, upper=0.6, stages=[0])
        s.data.set_constraint_bounds("a", "soft", upper=-0.2)
        s.data.set_slack_weights("a", "soft", l1=5.0, l2=2.0)
        res = s.solve()
        su = s.get("su")
    assert res.status == 0
    assert max_error(res, ref) < 1e-6
    assert np.abs(res.u[0]).max() <= 0.6 + 1e-8
    assert su[0] == pytest.approx(ref.su[0][0], abs=1e-6) and su[0] > 0.3


def test_shift_and_warm_start(toy, cache_dir):
    with make(toy, PLAIN, cache_dir) as s:
        res = s.solve()
        s.shift()
        x = np.split(s.get("x"), np.cumsum([v.size for v in res.x])[:-1])
        u = np.split(s.get("u"), np.cumsum([v.size for v in res.u])[:-1])
        for k in range(3):  # within phase "a"
            np.testing.assert_array_equal(x[k], res.x[k + 1])
            np.testing.assert_array_equal(u[k], res.u[k + 1])
        np.testing.assert_array_equal(x[3], res.x[4])  # the transition stage has a's x layout
        np.testing.assert_array_equal(u[3], res.u[3])  # ... but no input: u keeps
        np.testing.assert_array_equal(x[4], res.x[4])  # transition keeps (next x is 2-D)
        np.testing.assert_array_equal(x[5], res.x[6])  # phase "b" shifts
        np.testing.assert_array_equal(x[7], res.x[8])  # last of "b" takes the terminal (same x)
        np.testing.assert_array_equal(x[8], res.x[8])  # terminal keeps
        s.data.set_x0(res.x[1])
        again = s.solve()
        assert again.status == 0 and again.sqp_iter <= res.sqp_iter
        s.warm_start(res.x, res.u)
        assert s.solve().status == 0


def test_max_iter_budget_and_clean_stdout(toy, cache_dir, capfd):
    opts = SolverOptions(adaptive_lm=False, qp_tol_strategy="FIXED", max_iter=3)
    with make(toy, opts, cache_dir) as s:
        s.set_max_iter(1)
        res = s.solve()
        assert res.status_name == "MAXITER" and res.sqp_iter == 1 and res.success
        with pytest.raises(SolverError, match="max_iter"):
            s.set_max_iter(4)
    out = capfd.readouterr()
    assert "maximum iterations" not in out.out + out.err


@pytest.mark.parametrize("driven", [True, False])
def test_stdout_without_the_redirect(toy, cache_dir, capfd, driven):
    """The glue-driven SQP prints nothing, so it runs without the stdout redirect; acados' own
    SQP prints on a max-iteration exit (what the redirect is for; shows capfd sees C prints)."""
    opts = SolverOptions(suppress_stdout=False, max_iter=1) if driven else dataclasses.replace(
        PLAIN, suppress_stdout=False, max_iter=1)
    assert opts.driven == driven
    with make(toy, opts, cache_dir) as s:
        capfd.readouterr()
        res = s.solve()
        out = capfd.readouterr().out
    assert res.status_name == "MAXITER"
    assert (out == "") == driven, out


def test_set_iterate_is_sent_with_the_solve_and_read_back(toy, cache_dir):
    """set_iterate's values wait for the next crossing (the solve's flush, or a read); a later
    immediate send (warm_start) replaces them; bad sizes and non-finite values raise."""
    with make(toy, PLAIN, cache_dir) as s, make(toy, PLAIN, cache_dir) as t:
        ref = s.solve()
        x, u = ref.x_flat * 0.9 + 0.01, ref.u_flat * 0.8
        s.set_iterate(x, u)
        x_in = x.copy()
        x[:] = 0.0  # the solver keeps its own copy
        np.testing.assert_array_equal(s.get("x"), x_in)
        np.testing.assert_array_equal(s.get("u"), u)
        s.set_iterate(x_in, u)
        t.solve()
        t.warm_start(np.split(x_in, np.cumsum([v.size for v in ref.x])[:-1]),
                     np.split(u, np.cumsum([v.size for v in ref.u])[:-1])[: len(ref.u)])
        a, b = s.solve(), t.solve()
        np.testing.assert_array_equal(a.x_flat, b.x_flat)
        np.testing.assert_array_equal(a.u_flat, b.u_flat)
        s.set_iterate(x_in + 1.0)
        s.warm_start(ref.x, ref.u)
        np.testing.assert_array_equal(s.get("x"), ref.x_flat)
        with pytest.raises(SolverError, match="iterate x needs"):
            s.set_iterate(np.zeros(x.size + 1))
        with pytest.raises(SolverError, match="iterate u needs"):
            s.set_iterate(x_in, np.full(u.size, np.nan))
        # written in place into the iterate buffers: the same as set_iterate
        np.copyto(s.iterate_buffer("x"), x_in)
        np.copyto(s.iterate_buffer("u"), u)
        s.use_iterate_buffers()
        np.testing.assert_array_equal(s.get("x"), x_in)
        np.testing.assert_array_equal(s.get("u"), u)
        s.set_iterate(x_in, u)  # pending, then spoilt in place: the bad value is not sent
        s.iterate_buffer("u")[0] = np.inf
        with pytest.raises(SolverError, match="iterate u needs"):
            s.use_iterate_buffers(x=False)
        assert np.isfinite(s.get("u")).all()
        with pytest.raises(SolverError, match="no iterate buffer 'lam'"):
            s.iterate_buffer("lam")


def test_cold_start_option(toy, cache_dir):
    ref = ipopt(toy)
    with make(toy, SolverOptions(warm_start=False, **TIGHT), cache_dir) as s:
        r1, r2 = s.solve(), s.solve()
    assert r1.sqp_iter == r2.sqp_iter and max_error(r2, ref) < 1e-6


def test_bad_inputs_raise_and_the_process_survives(toy, cache_dir):
    with make(toy, PLAIN, cache_dir) as s:
        bad = [
            lambda: s.data.set_x0([0.0, 1.0]),
            lambda: s.data.set_x0([0.0, np.nan, 0.0, 0.0]),
            lambda: s.data.set_x0([0.0, np.inf, 0.0, 0.0]),
            lambda: s.data.set_params("a", [np.nan]),
            lambda: s.data.set_params("a", [1.0, 2.0]),
            lambda: s.data.set_params("a", np.ones((3, 1))),  # 4 stages
            lambda: s.data.set_params("nope", [1.0]),
            lambda: s.data.set_params({"a": [1.0]}, [2.0]),
            lambda: s.data.set_params("a", {"zz": 1.0}),
            lambda: s.data.set_yref("a", "track", [1.0, 2.0, 3.0]),
            lambda: s.data.set_yref("a", "nothing", 1.0),
            lambda: s.data.set_weight("a", "track", [-1.0, 1.0]),
            lambda: s.data.set_weight("a", "track", np.eye(3), full=True),
            lambda: s.data.set_bounds("b", "x", "s", -1.0, 1.0),  # not bounded when compiled
            lambda: s.data.set_bounds("a", "u", "f", lower=[2.0, 2.0], upper=[1.0, 1.0]),
            lambda: s.data.set_constraint_bounds("a", "fmax", lower=2.0, upper=1.0),
            lambda: s.data.set_slack_weights("a", "fmax", l1=1.0),  # not slacked
            lambda: s.set_initial_guess(x=[np.zeros(4)] * 3),
            lambda: s.get("zz"),
        ]
        for call in bad:
            with pytest.raises(CfmpcError, match="problem 'toy2'"):
                call()
        assert s.solve().status == 0  # still usable
    with pytest.raises(SolverError, match="closed"):
        s.solve()
    for opts in (
        {"nlp_solver": "SQP_FOO"},
        {"max_iter": 0},
        {"no_such_option": 1},
        {"globalization": "MERIT_BACKTRACKING"},
        {"qp_warm_start": 3},
    ):
        with pytest.raises(SolverError, match="problem 'toy2'"):
            Solver(toy, opts, cache_dir=cache_dir)


@pytest.mark.parametrize("masked", [False, True], ids=["stand_in", "masked"])
def test_open_and_inactive_bounds(toy, cache_dir, masked):
    """An infinite side is open, both sides infinite make the rows inactive: the same solution
    as IPOPT with those bounds, with masked sides or with finite stand-ins."""
    data = toy.default_data()
    data.set_params("a", [1.0])
    data.set_params("t", [0.8])
    data.set_bounds("a", "u", "f", lower=-np.inf)
    data.set_constraint_bounds("a", "soft", lower=-np.inf, upper=np.inf, stages=[1, 2])
    ref = solve_ipopt(toy, X0, data)
    opts = PLAIN.replace(mask_open_bounds=masked)
    with make(toy, opts, cache_dir) as s:
        s.data.set_bounds("a", "u", "f", lower=-np.inf)
        s.data.set_constraint_bounds("a", "soft", lower=-np.inf, upper=np.inf, stages=[1, 2])
        res = s.solve()
    assert res.status == 0 and max_error(res, ref) < 1e-6


def test_full_weight_blocks(toy, cache_dir):
    block = np.array([[10.0, 3.0], [3.0, 5.0]])
    data = toy.default_data()
    data.set_params("a", [1.0])
    data.set_params("t", [0.8])
    data.set_weight("a", "track", block, full=True)
    ref = solve_ipopt(toy, X0, data)
    with make(toy, dataclasses.replace(PLAIN, cost_form="nls"), cache_dir) as s:
        s.data.set_weight("a", "track", block, full=True)
        res = s.solve()
        assert res.status == 0 and max_error(res, ref) < 1e-6
        s.data.set_weight("a", "track", [10.0, 5.0])  # back to diagonal: same as the default
        back = s.solve()
    assert max_error(back, ipopt(toy)) < 1e-6
    with make(toy, PLAIN, cache_dir) as s:  # the external cost form takes diagonals only
        s.data.set_weight("a", "track", block, full=True)
        with pytest.raises(SolverError, match="cost_form = 'nls'"):
            s.solve()


@pytest.mark.parametrize("kw", [{}, dict(hpipm_mode="SPEED_ABS", qp_warm_start=2,
                                         qp_warm_start_floor_sqp=0.1)],
                         ids=["defaults", "speed_abs"])
def test_external_cost_form_equals_nls(toy, cache_dir, kw):
    """The external cost form (yref, w in the parameters, the Gauss-Newton Hessian from
    CasADi) gives the NLS form's iterates, QP Hessians and statistics, also with changed
    weights and references."""
    outs = {}
    for form in ("nls", "external"):
        opts = SolverOptions(**{**TIGHT, "max_iter": 4, **kw}, cost_form=form)
        with make(toy, opts, cache_dir) as s:
            first = s.solve()
            s.data.set_weight("a", "track", [7.0, 2.0])
            s.data.set_yref("a", "track", [0.3, -0.2])
            second = s.solve()
            hess = [s.qp_hessian(i) for i in range(len(toy.stages))]
        outs[form] = (first, second, hess)
    for a, b in zip(outs["nls"][:2], outs["external"][:2], strict=True):
        assert max_error(a, b) < 1e-10
        assert a.sqp_iter == b.sqp_iter and a.qp_iter == b.qp_iter
        assert abs(a.cost - b.cost) <= 1e-12 * max(1.0, abs(a.cost))
    for ha, hb in zip(outs["nls"][2], outs["external"][2], strict=True):
        np.testing.assert_allclose(hb, ha, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("cond_n", [1, 2])
def test_external_cost_form_equals_nls_with_partial_condensing(toy, cache_dir, cond_n):
    """The external form's Hessian blocks carry their lower triangle only (the upper is zero):
    HPIPM's partial condensing reads the lower one too, so both forms give the same solves."""
    res = {}
    for form in ("nls", "external"):
        opts = SolverOptions(**{**TIGHT, "max_iter": 30}, cost_form=form, qp_cond_n=cond_n)
        with make(toy, opts, cache_dir) as s:
            res[form] = s.solve()
    a, b = res["nls"], res["external"]
    assert a.status == b.status == 0
    assert a.sqp_iter == b.sqp_iter and a.qp_iter == b.qp_iter
    assert max_error(a, b) < 1e-10
    assert max_error(b, ipopt(toy)) < 1e-6


def _qp_warm_starts(res):
    """The warm start of each QP of a solve (a converged last row has no QP)."""
    it = res.iterations
    return it[it[:, ITER_COLUMNS.index("qp_iter")] > 0, ITER_COLUMNS.index("qp_warm_start")]


def test_qp_warm_start_policy_after_creation_and_dual_reset(toy, cache_dir):
    """qp_warm_start = 2 starts from the primal only (1) while the duals are no valid interior
    point (after creation and after reset_duals), dual warm starts (2) afterwards; the first
    QP of a solve is capped by first_qp_warm_start."""
    opts = SolverOptions(**{**TIGHT, "max_iter": 4}, qp_warm_start=2, first_qp_warm_start=2)
    with make(toy, opts, cache_dir) as s:
        ws = _qp_warm_starts(s.solve())
        assert ws.size >= 2 and ws[0] == 1 and np.all(ws[1:] == 2), ws
        s.data.set_x0(X0 * 0.9)  # a new problem: the next solve needs a QP
        ws = _qp_warm_starts(s.solve())
        assert ws.size >= 1 and np.all(ws == 2), ws
        s.reset_duals()
        s.data.set_x0(X0)
        res = s.solve()
        ws = _qp_warm_starts(res)
        assert ws.size >= 2 and ws[0] == 1 and np.all(ws[1:] == 2), ws
        assert res.success and np.all(res.iterations[:, ITER_COLUMNS.index("qp_status")] == 0)
    for change, first in (({"first_qp_warm_start": 1}, 1), ({"warm_start_first_qp": False}, 0)):
        with make(toy, opts.replace(**change), cache_dir) as s:
            s.solve()
            s.data.set_x0(X0 * 0.9)
            ws = _qp_warm_starts(s.solve())
            assert ws[0] == first and np.all(ws[1:] == 2), (change, ws)


@pytest.mark.parametrize("cost_form", ["external", "nls"])
def test_adaptive_lm_term_is_scaled_by_the_cost_of_the_iterate(toy, cache_dir, cost_form):
    """lm_0 = obj_scalar * cost(iterate) * mu_0: a one-iteration solve started where the
    previous one ended uses the cost that solve reported for its end point (external form:
    the value the linearisation computed with the cost's derivatives; nls: acados' cost
    evaluation)."""
    opts = SolverOptions(**{**TIGHT, "max_iter": 1, "cost_form": cost_form})
    with make(toy, opts, cache_dir) as s:
        first = s.solve()
        second = s.solve()
    lm0 = second.iterations[0, ITER_COLUMNS.index("lm")]
    assert first.cost > 0
    assert lm0 == pytest.approx(opts.adaptive_lm_obj_scalar * opts.adaptive_lm_mu0 * first.cost,
                                rel=1e-12)


def test_uncondensed_qp_path_equals_acados_partial_condensing(toy, cache_dir):
    """With a condensing horizon of N the driven SQP hands HPIPM the reduced QP itself instead
    of partial condensing's copy of it: the same iterates, multipliers and HPIPM iterations,
    over solves with dual warm starts and a dual reset."""
    opts = SolverOptions(**{**TIGHT, "max_iter": 4}, qp_warm_start=2, first_qp_warm_start=2)
    runs = []
    for direct in (1, 0):
        with make(toy, opts, cache_dir) as s:
            assert s._lib.cfmpc_set_qp_uncondensed(s._h(), direct) == 0
            out = []
            for k, scale in enumerate((1.0, 0.9, 0.8, 1.0)):
                if k == 3:
                    s.reset_duals()
                s.data.set_x0(X0 * scale)
                res = s.solve()
                out.append((res, s.get("lam"), s.get("pi")))
            runs.append(out)
    for (a, lam_a, pi_a), (b, lam_b, pi_b) in zip(*runs, strict=True):
        assert a.status == b.status and a.sqp_iter == b.sqp_iter and a.qp_iter == b.qp_iter
        assert max_error(a, b) < 1e-12
        np.testing.assert_allclose(lam_a, lam_b, rtol=0, atol=1e-10)
        np.testing.assert_allclose(pi_a, pi_b, rtol=0, atol=1e-10)
    with make(toy, opts.replace(qp_cond_n=1), cache_dir) as s:
        assert s._lib.cfmpc_set_qp_uncondensed(s._h(), 1) == -2  # only without condensing


@pytest.mark.parametrize("mode, value, want", [("BALANCE", -1, 2), ("BALANCE", 0, 0),
                                               ("ROBUST", -1, 4), ("BALANCE", 3, 3)])
def test_qp_iter_refinement_reaches_hpipm(toy, cache_dir, mode, value, want):
    opts = dataclasses.replace(PLAIN, hpipm_mode=mode, qp_iter_refinement=value)
    with make(toy, opts, cache_dir) as s:
        assert s._lib.cfmpc_hpipm_itref(s._h()) == want
        res = s.solve()
        assert s._lib.cfmpc_hpipm_itref(s._h()) == want  # not reset by the solve
    assert res.status == 0 and max_error(res, ipopt(toy)) < 1e-6


def test_qp_iter_refinement_is_checked():
    with pytest.raises(CfmpcError, match="qp_iter_refinement"):
        SolverOptions(qp_iter_refinement=-2)


def test_a_dual_reset_makes_the_next_solve_a_new_solvers(toy, cache_dir):
    """After reset_duals a solve from a given iterate is the one a new solver makes: the
    soft constraint's slack values (sl, su, part of the primal that no iterate setter
    writes) are zeroed with the multipliers, not carried over from the previous solve."""
    opts = SolverOptions(**{**TIGHT, "max_iter": 2})
    x_guess = np.zeros(sum(st.nx for st in toy.stages))
    with make(toy, opts, cache_dir) as new:
        new.set_iterate(x_guess)
        want = new.solve()
    with make(toy, opts, cache_dir, x0=X0 * 2.0) as used:  # the soft row active
        used.solve()
        assert np.abs(used.get("su")).max() > 0.1
        used.reset_duals()
        for field in ("sl", "su", "lam", "t", "pi"):
            assert not used.get(field).any(), field
        used.data.set_x0(X0)
        used.set_iterate(x_guess, np.zeros(sum(st.nu for st in toy.stages)))
        got = used.solve()
    assert got.status == want.status and got.qp_iter == want.qp_iter
    np.testing.assert_array_equal(got.x_flat, want.x_flat)
    np.testing.assert_array_equal(got.u_flat, want.u_flat)
