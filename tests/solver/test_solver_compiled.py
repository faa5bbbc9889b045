"""A CasADi function compiled to C and called on numpy arrays: same values as CasADi's own
evaluation, C-order shapes both ways, cached, and clear errors for bad calls."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from cfmpc.errors import SolverError
from cfmpc.solver.compiled import CompiledFunction, sx_array, sx_flat


def _toy():
    a_sym, a = sx_array("a", (2, 3))
    b_sym, b = sx_array("b", (3,))
    out1 = ca.mtimes(a, b)  # (2, 1)
    out2 = ca.sin(a).T * 2.0 + ca.repmat(b, 1, 2)  # (3, 2)
    f = ca.Function("cfmpc_test_toy", [a_sym, b_sym], [sx_flat(out1), sx_flat(out2)])
    return f, [(2, 3), (3,)], [(2,), (3, 2)]


def test_compiled_equals_casadi_and_numpy(tmp_path, capfd):
    f, ins, outs = _toy()
    cf = CompiledFunction(f, ins, outs, tmp_path)
    assert "compiled function 'cfmpc_test_toy'" in capfd.readouterr().err
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(2, 3)), rng.normal(size=3)
    y1, y2 = cf(a, b)
    assert y1.shape == (2,) and y2.shape == (3, 2)
    np.testing.assert_allclose(y1, a @ b, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(y2, 2.0 * np.sin(a).T + b[:, None], rtol=1e-14, atol=1e-14)
    ref = f(a.ravel(), b)
    np.testing.assert_array_equal(y1, np.asarray(ref[0]).ravel())
    # Fortran-ordered, bool and int inputs are converted, fresh outputs every call
    z1, _ = cf(np.asfortranarray(a), b.astype(int).astype(float))
    assert z1 is not y1
    np.testing.assert_allclose(z1, a @ b.astype(int), rtol=1e-14, atol=1e-14)
    again = CompiledFunction(f, ins, outs, tmp_path)  # from the cache
    assert again.path == cf.path and capfd.readouterr().err == ""


def test_bad_calls_and_declarations_name_the_function(tmp_path):
    f, ins, outs = _toy()
    cf = CompiledFunction(f, ins, outs, tmp_path)
    with pytest.raises(SolverError, match="cfmpc_test_toy.*input 1 has shape \\(4,\\)"):
        cf(np.zeros((2, 3)), np.zeros(4))
    with pytest.raises(SolverError, match="2 inputs expected, got 1"):
        cf(np.zeros((2, 3)))
    with pytest.raises(SolverError, match="output 1 is 6 x 1.*shape \\(2, 2\\)"):
        CompiledFunction(f, ins, [(2,), (2, 2)], tmp_path)
    x = ca.SX.sym("x", 2)
    sparse_out = ca.SX(ca.Sparsity.triplet(2, 1, [0], [0]))
    sparse_out[0] = x[0]
    sparse = ca.Function("cfmpc_test_sparse", [x], [sparse_out])
    with pytest.raises(SolverError, match="sparse"):
        CompiledFunction(sparse, [(2,)], [(2,)], tmp_path)


def test_call_into_writes_the_given_arrays(tmp_path):
    f, ins, outs = _toy()
    cf = CompiledFunction(f, ins, outs, tmp_path)
    a, b = np.arange(6.0).reshape(2, 3), np.array([1.0, -1.0, 0.5])
    y1, y2 = np.zeros(2), np.zeros((3, 2))
    cf.call_into([a, b], [y1, y2])
    ref1, ref2 = cf(a, b)
    np.testing.assert_array_equal(y1, ref1)
    np.testing.assert_array_equal(y2, ref2)
    cf.call_into([2 * a, b], [y1, y2])  # the same arrays again (kept addresses)
    np.testing.assert_array_equal(y1, cf(2 * a, b)[0])
    with pytest.raises(SolverError, match="output 1 must be a C-contiguous float64"):
        cf.call_into([a, b], [y1, np.zeros((3, 2), order="F")])
    with pytest.raises(SolverError, match="2 outputs expected"):
        cf.call_into([a, b], [y1])


def test_bound_outputs_read_the_input_buffers_in_place(tmp_path):
    f, ins, outs = _toy()
    cf = CompiledFunction(f, ins, outs, tmp_path)
    with pytest.raises(SolverError, match="run_bound before bind"):
        cf.run_bound()
    with pytest.raises(SolverError, match="output 0 must be a C-contiguous float64"):
        cf.bind([np.zeros(3), np.zeros((3, 2))])
    y1, y2 = np.zeros(2), np.zeros((3, 2))
    cf.bind([y1, y2])
    a_buf, b_buf = cf.inputs
    a, b = np.arange(6.0).reshape(2, 3), np.array([1.0, -1.0, 0.5])
    a_buf[...], b_buf[...] = a, b  # a producer writes in place
    cf.run_bound()
    ref1, ref2 = cf(a, b)  # a plain call in between does not move the bound outputs
    np.testing.assert_array_equal(y1, ref1)
    np.testing.assert_array_equal(y2, ref2)
    b_buf[0] = 3.0
    cf.run_bound()
    np.testing.assert_array_equal(y1, cf(a, np.array([3.0, -1.0, 0.5]))[0])


def test_a_function_that_calls_a_mapped_one(tmp_path):
    # an MX function calling others (a map over columns) needs casadi's sz_arg / sz_res
    # pointer slots, more than its own inputs / outputs: bound and fresh calls both
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 3)
    col = ca.Function("cfmpc_test_col", [x, y], [ca.sin(x) * y + ca.dot(x, y)])
    a, b = ca.MX.sym("a", 3), ca.MX.sym("b", 12)
    cols = ca.reshape(b, 3, 4)  # column k: row k of the (4, 3) C-order input
    f = ca.Function("cfmpc_test_mapped", [a, b],
                    [ca.vec(col.map(4)(a, cols)), ca.vertcat(ca.sumsqr(b), a)])
    assert f.sz_arg() > f.n_in() and f.sz_res() > f.n_out()
    cf = CompiledFunction(f, [(3,), (4, 3)], [(12,), (4,)], tmp_path)
    rng = np.random.default_rng(1)
    av, bv = rng.normal(size=3), rng.normal(size=(4, 3))  # C order: row k is column k of b
    ref = [np.asarray(o).ravel() for o in f(av, bv.ravel())]
    got = cf(av, bv)
    np.testing.assert_allclose(got[0], ref[0], rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(got[1], ref[1], rtol=1e-14, atol=1e-14)
    outs = [np.zeros(12), np.zeros(4)]
    cf.bind(outs)
    cf.load_inputs((av, bv))
    cf.run_bound()
    np.testing.assert_array_equal(outs[0], got[0])
    np.testing.assert_array_equal(outs[1], got[1])
