"""Tick programs (cfmpc.solver.program): steps, sends and solve in one crossing, on the toy."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from test_solver_toy import PLAIN, make
from toy_problems import X0

from cfmpc.errors import SolverError
from cfmpc.solver.compiled import CompiledFunction
from cfmpc.solver.program import Call, Check, Copy


@pytest.fixture(scope="module")
def scale(cache_dir):
    """s -> (2 s, 3 s) compiled, bound to an output array."""
    s = ca.SX.sym("s")
    fn = CompiledFunction(ca.Function("cfmpc_test_prog_scale", [s], [ca.vertcat(2 * s, 3 * s)]),
                          [(1,)], [(2,)], cache_dir)
    out = np.zeros(2)
    fn.bind([out])
    return fn, out


def _program(solver, scale, x0_src, gx, gu):
    fn, out = scale
    d = solver.data
    steps = [Call(fn, "scale"),
             Copy(d.arrays["a"]["p"], out[0:1]),  # one row broadcast to the 4 stages
             Copy(d.arrays["t"]["p"], out[1:2]),
             Copy(d.x0, x0_src),
             Copy(solver.iterate_buffer("x"), gx), Copy(solver.iterate_buffer("u"), gu),
             Check(solver.iterate_buffer("x"), "the guess x is not finite")]
    return solver.program(steps, ["p", "x0", "x", "u"])


def test_a_program_solves_what_the_same_sends_solve(toy, cache_dir, scale):
    fn, _ = scale
    x0_src = np.array(X0)
    with make(toy, PLAIN, cache_dir) as a, make(toy, PLAIN, cache_dir) as b:
        gx = np.full(a.iterate_buffer("x").size, 0.05)
        gu = np.full(a.iterate_buffer("u").size, -0.02)
        prog = _program(a, scale, x0_src, gx, gu)
        for s_val, x0 in ((0.6, X0), (0.4, [0.2, 0.0, -0.1, 0.1])):
            fn.inputs[0][...] = s_val
            x0_src[...] = x0
            got = a.run_program(prog)
            b.data.set_params({"a": [2 * s_val], "t": [3 * s_val]})
            b.data.set_x0(x0)
            b.set_iterate(gx, gu)
            ref = b.solve()
            assert got.status == ref.status == 0
            assert got.sqp_iter == ref.sqp_iter and got.qp_iter == ref.qp_iter
            np.testing.assert_array_equal(got.x_flat, ref.x_flat)
            np.testing.assert_array_equal(got.u_flat, ref.u_flat)
            np.testing.assert_array_equal(a.data.arrays["a"]["p"], np.full((4, 1), 2 * s_val))
            np.testing.assert_array_equal(got.x[0], x0)
            total, scale_s = prog.times("scale")
            assert total >= scale_s > 0.0
            assert got.timing.python >= 0.0


def test_a_failed_check_solves_nothing_and_the_solver_goes_on(toy, cache_dir, scale):
    x0_src = np.array(X0)
    with make(toy, PLAIN, cache_dir) as s:
        gx = np.zeros(s.iterate_buffer("x").size)
        gu = np.zeros(s.iterate_buffer("u").size)
        prog = _program(s, scale, x0_src, gx, gu)
        scale[0].inputs[0][...] = 0.5
        first = s.run_program(prog)
        gx[3] = np.nan
        with pytest.raises(SolverError, match="tick program: the guess x is not finite"):
            s.run_program(prog)
        np.testing.assert_array_equal(s.get("x"), first.x_flat)  # no solve ran
        gx[3] = 0.0
        assert s.run_program(prog).status == 0
        gx[3] = np.inf
        with pytest.raises(SolverError, match="not finite"):
            s.run_program(prog)


def test_copies_with_strides_and_broadcast(toy, cache_dir):
    with make(toy, PLAIN, cache_dir) as s:
        dst = np.zeros((4, 6))
        src = np.arange(12.0).reshape(4, 3)
        row = np.array([7.0, 8.0])
        vec = np.zeros(3)
        prog = s.program([Copy(dst[:, 1:4], src), Copy(dst[:, 4:6], row), Copy(vec, src[2])],
                         ["x0"])
        assert s.run_program(prog).status == 0
        want = np.zeros((4, 6))
        want[:, 1:4] = src
        want[:, 4:6] = row
        np.testing.assert_array_equal(dst, want)
        np.testing.assert_array_equal(vec, src[2])


def test_bad_programs_are_refused_at_build(toy, cache_dir, scale):
    with make(toy, PLAIN, cache_dir) as s:
        a = np.zeros((3, 4))
        cases = [
            ([Copy(a, np.zeros((2, 4)))], ["x0"], "cannot copy shape"),
            ([Copy(a, np.zeros(3))], ["x0"], "cannot copy shape"),
            ([Copy(np.zeros(3, dtype=int), np.zeros(3))], ["x0"], "float64"),
            ([Copy(a[:, ::2], np.zeros((3, 2)))], ["x0"], "rows must be contiguous"),
            ([Copy(np.zeros(6)[::2], np.zeros(3))], ["x0"], "must be contiguous"),
            ([Copy(np.frombuffer(bytes(24)), np.zeros(3))], ["x0"], "read-only"),
            (["not a step"], ["x0"], "not a Call, Copy or Check"),
            ([Check(np.zeros((3, 4))[:, ::2], "m")], ["x0"], "C-contiguous"),
            ([Check(np.zeros(3, dtype=np.float32), "m")], ["x0"], "C-contiguous float64"),
            ([], ["lam"], "cannot send 'lam'"),
            ([], ["W"], "cannot send 'W'"),
            ([], ["nope"], "cannot send 'nope'"),
            ([], ["lbx"], "no flat buffer"),
        ]
        for steps, fields, match in cases:
            with pytest.raises(SolverError, match=match):
                s.program(steps, fields)
        s_ = ca.SX.sym("s")
        unbound = CompiledFunction(ca.Function("cfmpc_test_prog_unbound", [s_], [s_]), [(1,)],
                                   [(1,)], cache_dir)
        with pytest.raises(SolverError, match="bound_pointers before bind"):
            s.program([Call(unbound)], ["x0"])


def test_a_full_weight_matrix_needs_solve(toy, cache_dir):
    with make(toy, PLAIN, cache_dir) as s:
        prog = s.program([], ["x0"])
        s.data.set_weight("a", "track", np.array([[10.0, 3.0], [3.0, 5.0]]), full=True)
        with pytest.raises(SolverError, match="full W needs solve"):
            s.run_program(prog)


def test_a_program_runs_only_on_its_own_open_solver(toy, cache_dir):
    with make(toy, PLAIN, cache_dir) as a, make(toy, PLAIN, cache_dir) as b:
        prog = a.program([], ["x0"])
        with pytest.raises(SolverError, match="built by another solver"):
            b.run_program(prog)
        assert a.run_program(prog).status == 0
    with pytest.raises(SolverError, match="closed"):
        a.run_program(prog)
