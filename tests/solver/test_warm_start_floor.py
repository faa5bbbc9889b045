"""The glue's start of HPIPM's QPs (csrc/cfmpc_init_var.c): the dual warm start's floor
(solver.qp_warm_start_floor, qp_warm_start_floor_sqp) against HPIPM's own code."""

from __future__ import annotations

import ctypes

import numpy as np
from toy_problems import PARAMS, X0

from cfmpc.solver import Solver, SolverOptions
from cfmpc.solver._native import glue
from cfmpc.solver.solver import ITER_COLUMNS

TIGHT = dict(max_iter=6, tol_stat=1e-9, tol_eq=1e-9, tol_ineq=1e-9, tol_comp=1e-9,
             qp_tol_strategy="FIXED", qp_tol_stat=1e-10, qp_tol_eq=1e-10, qp_tol_ineq=1e-10,
             qp_tol_comp=1e-10)
_QP_ITER = ITER_COLUMNS.index("qp_iter")


def _lib() -> ctypes.CDLL:
    g = glue()
    g.cfmpc_init_var_calls.restype = ctypes.c_long
    g.cfmpc_init_var_delegate.argtypes = [ctypes.c_int]
    g.cfmpc_init_var_delegate.restype = None
    return g


def _mpc_run(toy, cache_dir, opts, n=12):
    """n solves with x0 moving along a line (an MPC-like sequence of warm-started solves):
    each solve's x, u and per-iteration HPIPM iterations."""
    out = []
    with Solver(toy, opts, cache_dir=cache_dir) as s:
        s.data.set_params(PARAMS)
        for k in range(n):
            s.data.set_x0(X0 * (1.0 - 0.03 * k))
            res = s.solve()
            assert res.status_name in ("SUCCESS", "MAXITER"), res.status_name
            out.append((res.x_flat, res.u_flat, res.iterations[:, _QP_ITER].copy()))
    return out


def test_hpipm_starts_its_qps_through_the_glue(toy, cache_dir):
    g = _lib()
    before = g.cfmpc_init_var_calls()
    _mpc_run(toy, cache_dir, SolverOptions(**TIGHT), n=2)
    assert g.cfmpc_init_var_calls() > before


def test_hpipm_floor_equals_hpipm_own_start_bit_for_bit(toy, cache_dir):
    """Both floors at HPIPM's 0.1: the glue's start of a dual warm start is HPIPM's own."""
    g = _lib()
    opts = SolverOptions(**{**TIGHT, "qp_tol_strategy": "ADAPTIVE_CURRENT_RES_JOINT"},
                         qp_warm_start_floor=0.1, qp_warm_start_floor_sqp=0.1)
    ours = _mpc_run(toy, cache_dir, opts)
    g.cfmpc_init_var_delegate(1)
    try:
        theirs = _mpc_run(toy, cache_dir, opts)
    finally:
        g.cfmpc_init_var_delegate(0)
    for (xa, ua, ia), (xb, ub, ib) in zip(ours, theirs, strict=True):
        assert np.array_equal(xa, xb) and np.array_equal(ua, ub) and np.array_equal(ia, ib)


def test_a_smaller_floor_changes_the_path_not_the_solution(toy, cache_dir):
    """With tight QP and NLP tolerances every floor converges to the same solutions; the floor
    only changes HPIPM's iterations."""
    runs = {f: _mpc_run(toy, cache_dir, SolverOptions(**TIGHT, qp_warm_start_floor=f,
                                                      qp_warm_start_floor_sqp=f))
            for f in (0.1, 1e-4)}
    iters = {f: sum(int(r[2].sum()) for r in v) for f, v in runs.items()}
    assert iters[0.1] != iters[1e-4]  # the floor reached HPIPM
    for (xa, ua, _), (xb, ub, _) in zip(runs[0.1], runs[1e-4], strict=True):
        np.testing.assert_allclose(xb, xa, atol=1e-6)
        np.testing.assert_allclose(ub, ua, atol=1e-6)


def test_later_qps_of_a_tick_need_fewer_hpipm_iterations(heron_walk):
    """On the walk, the tick's QPs 2 and 3 start from the QP before: the paper.toml floor
    (1e-4) needs fewer HPIPM iterations there than HPIPM's 0.1, and the first QP of a tick
    (floor 0.1 in both) about as many."""
    from cfmpc.config import load_config
    from cfmpc.controller import Controller

    robot, log = heron_walk
    per = {}
    for floor in (0.1, 1e-4):
        cfg = load_config().replace_dotted({"solver.qp_warm_start_floor_sqp": floor})
        ctl = Controller(robot, cfg)
        ctl.reset(float(log.t[0]), log.q[0], log.v[0])
        rows = [ctl.step(float(t), q, v).stats["qp_iter"]
                for t, q, v in zip(log.t, log.q, log.v, strict=True)]
        per[floor] = np.asarray(rows[3:], dtype=float)
    assert per[1e-4][:, 1:].mean() < per[0.1][:, 1:].mean() - 0.5, per
    assert abs(per[1e-4][:, 0].mean() - per[0.1][:, 0].mean()) < 1.0, per
