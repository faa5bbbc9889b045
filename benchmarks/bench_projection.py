"""Timing of the glue's exact PSD projection against acados' own ``acados_project`` (a script).

Both are called through ctypes on the same inputs (the input is copied into the call buffer
before each timed call, outside the timer); the table gives the median and p90 in µs over
--reps calls, including the ctypes call overhead (shown on the last line, a call with n = 0).
Cases:
  dense n    a dense random PSD matrix (random eigenvectors) with 3 eigenvalues below eps
             (0, 1e-13, -1e-14) and the others log-uniform in [1e-2, 1e2];
  gn n/c     a Gauss-Newton block J^T W J + lm I (lm = 1e-8, weights 1e-13 .. 1e2) whose
             nonzero pattern splits into one component of c variables (4 eigenvalues below
             eps) plus n - c 1x1 components with tiny or ordinary weights, randomly permuted;
  gn* n/c    the same with all weights log-uniform in 1e-13 .. 1e2 (a stress case: about
             half of the component's eigenvalues below eps, spread over 1e-13 .. 1e-4).
Also checks that both results agree to 1e-10 relative (max-norm).

    .venv/bin/python benchmarks/bench_projection.py [--reps 2000] [--eps 1e-4]
"""

from __future__ import annotations

import argparse
import ctypes
import time

import numpy as np

from cfmpc.solver._native import lib_dir
from cfmpc.solver.projection import lib, work_buffer


def dense_case(n: int, rng: np.random.Generator) -> np.ndarray:
    """Dense PSD matrix with three eigenvalues below 1e-4 (one slightly negative)."""
    q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    lam = 10.0 ** rng.uniform(-2.0, 2.0, n)
    lam[:3] = (0.0, 1e-13, -1e-14)[: min(3, n)]
    h = (q * lam) @ q.T
    return 0.5 * (h + h.T)


def gn_case(n: int, c: int, rng: np.random.Generator, wide: bool = False) -> np.ndarray:
    """Gauss-Newton block: one c-variable component plus n - c 1x1 ones, permuted.

    The component has c - 3 residual rows (3 zero eigenvalues) with weights in [1e-2, 1e2]
    and one weight 1e-13 (a 4th tiny eigenvalue); ``wide`` draws all weights log-uniformly
    from 1e-13 .. 1e2 instead (about half of the component's eigenvalues below eps).
    60 % of the 1x1 components have a tiny weight (1e-13 or 1e-8).
    """
    h = np.zeros((n, n))
    rows = c - 3
    jac = rng.standard_normal((rows, c)) * 10.0 ** rng.uniform(-1.0, 1.0, (rows, 1))
    if wide:
        weights = 10.0 ** rng.uniform(-13.0, 2.0, rows)
    else:
        weights = 10.0 ** rng.uniform(-2.0, 2.0, rows)
        weights[0] = 1e-13
    h[:c, :c] = jac.T @ (weights[:, None] * jac)
    diag = rng.choice([1e-13, 1e-8, 1e-2, 1.0, 1e2], n - c, p=[0.3, 0.3, 0.14, 0.13, 0.13])
    h[c:, c:] = np.diag(diag)
    h += 1e-8 * np.eye(n)
    perm = rng.permutation(n)
    return h[np.ix_(perm, perm)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=2000)
    ap.add_argument("--eps", type=float, default=1e-4)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)

    ours = lib()
    acados = ctypes.CDLL(str(lib_dir() / "libacados.so"))
    acados.acados_project.restype = None
    vp = ctypes.c_void_p
    acados.acados_project.argtypes = [ctypes.c_int, vp, vp, vp, vp, ctypes.c_double]
    project = ours.cfmpc_project_psd

    cases = [(f"dense {n}", dense_case(n, rng)) for n in (12, 18, 30, 36, 60)]
    cases += [("gn 36/30", gn_case(36, 30, rng))]
    cases += [(f"gn 60/{c}", gn_case(60, c, rng)) for c in (18, 24, 30, 36)]
    cases += [("gn* 60/30", gn_case(60, 30, rng, wide=True))]

    n_max = max(h.shape[0] for _, h in cases)
    work = work_buffer(n_max)
    wp = work.ctypes.data
    print(f"eps = {args.eps:g}, {args.reps} calls per case, median / p90 in µs")
    print(
        f"{'case':10s} {'lifted':>6s} {'ours':>14s} {'acados_project':>16s} "
        f"{'speed-up':>8s} {'max|diff|/max(1,|H|)':>21s}"
    )
    for name, h in cases:
        n = h.shape[0]
        buf = np.empty((n, n), order="F")
        v, d, e = np.empty(n * n), np.empty(n), np.empty(n)
        bp, vp_, dp, ep = buf.ctypes.data, v.ctypes.data, d.ctypes.data, e.ctypes.data
        t_ours, t_ac = np.empty(args.reps), np.empty(args.reps)
        for r in range(args.reps):
            buf[...] = h
            t0 = time.perf_counter_ns()
            lifted = project(n, bp, n, args.eps, wp)
            t_ours[r] = time.perf_counter_ns() - t0
        res_ours = buf.copy()
        for r in range(args.reps):
            buf[...] = h
            t0 = time.perf_counter_ns()
            acados.acados_project(n, bp, vp_, dp, ep, args.eps)
            t_ac[r] = time.perf_counter_ns() - t0
        res_ac = buf.copy()
        err = np.abs(res_ours - res_ac).max() / max(1.0, np.abs(h).max())
        mo, ma = np.median(t_ours) / 1e3, np.median(t_ac) / 1e3
        po, pa = np.percentile(t_ours, 90) / 1e3, np.percentile(t_ac, 90) / 1e3
        flag = "" if err <= 1e-10 else "  MISMATCH"
        print(
            f"{name:10s} {lifted:6d} {mo:7.1f} /{po:6.1f} {ma:8.1f} /{pa:7.1f} "
            f"{ma / mo:7.1f}x {err:21.2e}{flag}"
        )
    t_null = np.empty(args.reps)
    for r in range(args.reps):
        t0 = time.perf_counter_ns()
        project(0, None, 1, args.eps, wp)
        t_null[r] = time.perf_counter_ns() - t0
    print(f"ctypes call overhead (n = 0): {np.median(t_null) / 1e3:.2f} µs median")


if __name__ == "__main__":
    main()
