"""The compiled multi-phase acados solver: ``Solver(problem, options)``.

A control tick is a handful of crossings into C that move whole arrays::

    with Solver(problem, SolverOptions()) as solver:
        solver.data.set_x0(x_measured)
        solver.data.set_params({"wb": P_wb, "srb": P_srb})  # per phase (n_stages, np) or (np,)
        res = solver.solve()                            # x, u per stage, status, timings
        solver.shift()                                  # warm start for the next tick

Every run-time value lives in ``solver.data``, a :class:`~cfmpc.ocp.ProblemData` (one array
per phase and field); its setters check sizes against the layouts (SolverError naming problem,
phase, field, block), and ``solve()`` sends only the changed fields and the iterate of
``set_iterate``, all stages of all of them in one C call. Bounds are on the constraint
expressions and may be infinite (masked out of the QP).

Shift (``shift()``): within each phase x_k <- x_{k+1} and u_k <- u_{k+1}; the last stage of a
phase takes the first stage of the next phase when both models have equal x (resp. u) layouts,
and keeps its value otherwise (phase boundaries of different sizes, the transition stage, the
terminal stage). Multipliers are kept as they are.

Iterations: acados computes the NLP residuals at each linearisation point only, so the reported
residuals are those of the last linearisation point of the solve (before its last step).
"""

from __future__ import annotations

import ctypes
import time
import weakref
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from cfmpc.errors import SolverError
from cfmpc.ocp.data import ProblemData
from cfmpc.ocp.problem import Problem
from cfmpc.solver import _native, codegen
from cfmpc.solver.creation import create_glue_solver
from cfmpc.solver.iterate import IterateMixin
from cfmpc.solver.options import SolverOptions
from cfmpc.solver.program import Call, Check, Copy, TickProgram
from cfmpc.solver.result import ITER_COLUMNS, STATUS_NAMES, SolveResult, StageArrays, Timing

__all__ = ["Solver", "SolveResult", "StageArrays", "Timing", "STATUS_NAMES", "ITER_COLUMNS"]


def _destroy(lib: Any, handle: int) -> None:
    lib.cfmpc_solver_destroy(ctypes.c_void_p(handle))


class Solver(IterateMixin):
    """acados SQP / SQP_RTI solver of a :class:`~cfmpc.ocp.Problem` (codegen + C glue).

    options: :class:`SolverOptions` (validated); cache_dir: compiled-problem cache (default
    ``$CFMPC_CACHE_DIR`` or ``~/.cache/cfmpc``); cc, cflags: compiler and flags for the
    generated code. Several solvers (of the same or different problems) can live in one
    process; each owns its C memory, released by ``close()``, the context manager or the
    finalizer.
    """

    def __init__(
        self,
        problem: Problem,
        options: SolverOptions | Mapping[str, Any] | None = None,
        *,
        cache_dir: str | Path | None = None,
        cc: str = "gcc",
        cflags: tuple[str, ...] = codegen.DEFAULT_CFLAGS,
    ) -> None:
        if not isinstance(problem, Problem):
            raise SolverError("Solver needs a cfmpc.ocp.Problem")
        options = options if options is not None else SolverOptions()
        try:
            if isinstance(options, Mapping):
                options = SolverOptions.from_dict(dict(options))
            elif not isinstance(options, SolverOptions):
                raise ValueError("options must be a SolverOptions or a mapping of option names")
            options.validate()
        except (ValueError, TypeError) as exc:
            raise SolverError(f"problem '{problem.name}': {exc}") from None
        self.problem = problem
        self.options = options
        self._lib = _native.glue()
        self.compiled = codegen.build(problem, cache_dir, cc=cc, cflags=cflags,
                                      cost_form=options.cost_form)
        self.data: ProblemData = problem.default_data()
        self._tab = _native.tables()
        self._F = self._tab["fields"]
        self._send_cache: dict[tuple[str, ...], tuple] = {}
        self._bad = ctypes.c_int(-1)
        self._handle: int | None = None
        self._create()
        self._finalizer = weakref.finalize(self, _destroy, self._lib, self._handle)
        stages = problem.stages
        self._nx = np.array([st.nx for st in stages])
        self._nu = np.array([st.nu for st in stages])
        self._x_split = np.cumsum(self._nx)[:-1]
        self._u_split = np.cumsum(self._nu)[:-1]
        xo, uo = np.concatenate([[0], np.cumsum(self._nx)]), np.concatenate([[0], np.cumsum(
            self._nu)])
        self._x_slices = [slice(int(a), int(b)) for a, b in zip(xo[:-1], xo[1:], strict=True)]
        self._u_slices = [slice(int(a), int(b)) for a, b in zip(uo[:-1], uo[1:], strict=True)]
        self._x_buf = np.zeros(int(self._nx.sum()))
        self._u_buf = np.zeros(int(self._nu.sum()))
        # set_iterate's values, sent with the next flush's crossing (or before any read)
        self._next = {"x": np.zeros_like(self._x_buf), "u": np.zeros_like(self._u_buf)}
        self._pending: dict[str, np.ndarray] = {}
        self._stats = np.zeros(len(self._tab["stats"]))
        self._stats_ptr = self._stats.ctypes.data
        S = self._tab["stats"]
        self._S_rows = S["rows"]
        # the stats entries solve() reports, as positions in the stats array
        self._S_timing = [S[k] for k in ("time_tot", "time_lin", "time_qp", "time_qp_solver",
                                         "time_reg", "time_glue")]
        self._S_result = [S[k] for k in ("sqp_iter", "qp_iter", "cost", "res_stat", "res_eq",
                                         "res_ineq", "res_comp")]
        self._iter_buf = np.zeros((options.max_iter, len(self._tab["iter_cols"])))
        self._where = (ctypes.c_int * 2)()
        self._result_ptrs = (self._x_buf.ctypes.data, self._x_buf.size, self._u_buf.ctypes.data,
                             self._u_buf.size, self._iter_buf.ctypes.data)
        self._iter_cols = np.array([self._tab["iter_cols"][c] for c in ITER_COLUMNS
                                    if c in self._tab["iter_cols"]], dtype=np.intp)
        self._guess_x: list[np.ndarray] | None = None
        self._guess_u: list[np.ndarray] | None = None
        self._needs_guess = True
        self._max_iter = options.max_iter

    # ------------------------------------------------------------------ creation
    def _create(self) -> None:
        self._handle = create_glue_solver(self._lib, self._tab, self.problem, self.options,
                                          self.compiled)

    def close(self) -> None:
        """Free the C solver (idempotent)."""
        if self._handle is not None:
            self._finalizer()
            self._handle = None

    def __enter__(self) -> Solver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _h(self) -> int:
        if self._handle is None:
            raise SolverError(f"problem '{self.problem.name}': solver is closed")
        return self._handle

    # ------------------------------------------------------------------ data
    def set_max_iter(self, max_iter: int) -> None:
        """Change the SQP iteration budget (1 .. options.max_iter, the size allocated)."""
        if (
            not isinstance(max_iter, (int, np.integer))
            or not 1 <= max_iter <= self.options.max_iter
        ):
            raise SolverError(
                f"problem '{self.problem.name}': max_iter must be in 1.."
                f"{self.options.max_iter}, got {max_iter!r}"
            )
        self._lib.cfmpc_set_max_iter(self._h(), int(max_iter))
        self._max_iter = int(max_iter)

    # ------------------------------------------------------------------ solve
    def qp_hessian(self, stage: int) -> np.ndarray:
        """Stage ``stage``'s QP Hessian block ((nu + nx) square, [u; x] order) as the last QP
        saw it: Gauss-Newton, plus the Levenberg-Marquardt term, regularized."""
        st = self.problem.stages[stage]
        out = np.zeros((st.nu + st.nx, st.nu + st.nx), order="F")
        if self._lib.cfmpc_qp_hessian(self._h(), int(stage), out.ctypes.data) != 0:
            raise SolverError(f"problem '{self.problem.name}': no stage {stage}")
        return out

    def _send(self, field: str, arr: np.ndarray) -> None:
        self._pending.pop(field, None)  # sent now: a pending value of the field is stale
        self._send_many([field], [arr])

    def _send_pending(self) -> None:
        if self._pending:
            names = list(self._pending)
            self._send_many(names, [self._pending[f] for f in names])
            self._pending.clear()

    def _send_many(self, fields: list[str], arrs: list[np.ndarray]) -> None:
        # one crossing for all fields; the data's flat buffers are sent every tick, so the
        # address arrays are kept per field list (with the arrays, so that they stay valid)
        key = tuple(fields)
        cached = self._send_cache.get(key)
        if cached is None or any(a is not b for a, b in zip(arrs, cached[0], strict=True)):
            if len(self._send_cache) > 32:
                self._send_cache.clear()
            kept = [np.ascontiguousarray(a, dtype=float) for a in arrs]
            n = len(kept)
            cached = (list(arrs), kept, (ctypes.c_int * n)(*[self._F[f] for f in fields]),
                      (ctypes.c_void_p * n)(*[a.ctypes.data for a in kept]),
                      (ctypes.c_long * n)(*[a.size for a in kept]))
            self._send_cache[key] = cached
        _, _, ids, ptrs, lens = cached
        bad = self._bad
        rc = self._lib.cfmpc_set_many(self._h(), len(fields), ctypes.addressof(ids),
                                      ctypes.addressof(ptrs), ctypes.addressof(lens),
                                      ctypes.addressof(bad))
        if rc != 0:
            self._raise_send_error(rc, fields[bad.value])

    def _raise_send_error(self, rc: int, field: str) -> None:
        """The error of a failed send of ``field`` (cfmpc_set's code rc)."""
        if rc == -5:
            raise SolverError(f"problem '{self.problem.name}': a full (non-diagonal) weight "
                              "matrix W needs solver.cost_form = 'nls' (the external cost form "
                              "takes the diagonal only)")
        raise SolverError(f"problem '{self.problem.name}': setting '{field}' failed ({rc})")

    def _flush(self) -> None:
        # every changed data field and the pending iterate in one crossing
        d = self.data
        dirty, pending = d.dirty, self._pending
        if not dirty and not pending:
            return
        fields = sorted(f for f in dirty if f not in ("W", "w"))
        if "W" in dirty or ("w" in dirty and d.full_w):
            fields.append("W")
        elif "w" in dirty:
            fields.append("w")
        arrs = [d.flat(f) for f in fields]
        fields += pending
        arrs += pending.values()
        if fields:
            self._send_many(fields, arrs)
        dirty.clear()
        pending.clear()

    def solve(self) -> SolveResult:
        """Run one solve (SQP up to max_iter iterations, or one RTI iteration)."""
        t0 = time.perf_counter()
        if not self.data.x0_set:
            raise SolverError(f"problem '{self.problem.name}': data.set_x0 before solve")
        self._flush()
        if self._needs_guess or not self.options.warm_start:
            self._apply_guess()
            self._needs_guess = False
            if not self.options.warm_start:
                self._lib.cfmpc_reset_duals(self._h())
        h = self._h()
        status = int(self._lib.cfmpc_solve(h, self._stats_ptr))
        st = self._stats.tolist()
        rows = int(st[self._S_rows])
        self._lib.cfmpc_results(h, *self._result_ptrs, rows)
        return self._result(t0, status, st, 0.0)

    def program(self, steps: Sequence[Call | Copy | Check], fields: Sequence[str]
                ) -> TickProgram:
        """A :class:`~cfmpc.solver.program.TickProgram` of ``steps`` that then sends
        ``fields`` (data fields with a flat buffer, ``x0``, and ``x`` / ``u``: the iterate
        buffers, see :meth:`iterate_buffer`) and solves, for :meth:`run_program`. The
        weights are sent as ``w`` (a full W set later makes :meth:`run_program` refuse)."""
        arrays = []
        for f in fields:
            if f not in self._F or f in ("W", "pi", "sl", "su", "lam", "t"):
                raise SolverError(f"problem '{self.problem.name}': a tick program cannot "
                                  f"send '{f}'")
            if f in ("x", "u"):
                arrays.append(self._next[f])
            elif self.data.has_buffer(f):
                arrays.append(self.data.flat(f))
            else:
                raise SolverError(f"problem '{self.problem.name}': field '{f}' has no flat "
                                  "buffer a tick program could send")
        prog = TickProgram(steps, fields, arrays, [self._F[f] for f in fields])
        # the whole argument list of its crossing, fixed while this solver is open
        prog.call_args = (self._h(), *prog.args, self._stats_ptr, *self._result_ptrs,
                          ctypes.addressof(self._where))
        prog.solver_id = id(self)
        return prog

    def run_program(self, program: TickProgram) -> SolveResult:
        """Run a tick program (:meth:`program`): its steps, its sends and a solve, in one
        crossing, after any other changed data (:meth:`solve` otherwise)."""
        t0 = time.perf_counter()
        if self.data.full_w:
            raise SolverError(f"problem '{self.problem.name}': a tick program sends the "
                              "diagonal weights; a full W needs solve()")
        if not self.data.x0_set:
            raise SolverError(f"problem '{self.problem.name}': data.set_x0 before solve")
        if program.solver_id != id(self):
            raise SolverError(f"problem '{self.problem.name}': the tick program was built by "
                              "another solver")
        self._h()  # open
        self._flush()
        self._needs_guess = False
        where = self._where
        status = self._lib.cfmpc_tick(*program.call_args)
        if where[0] == 0:
            raise SolverError(f"problem '{self.problem.name}': tick program: "
                              f"{program.step_error(where[1])}")
        if where[0] == 1:
            self._raise_send_error(status, program.fields[where[1]])
        return self._result(t0, status, self._stats.tolist(), program.times("")[0])

    def _result(self, t0: float, status: int, st: list[float], steps_s: float
                ) -> SolveResult:
        rows = int(st[self._S_rows])
        xc, uc = self._x_buf.copy(), self._u_buf.copy()
        x, u = StageArrays(xc, self._x_slices), StageArrays(uc, self._u_slices)
        t3 = time.perf_counter()
        tot, lin, qp, qp_solver, reg, glue = (st[i] for i in self._S_timing)
        timing = Timing(total=t3 - t0, acados=tot, lin=lin, qp=qp, qp_solver=qp_solver,
                        reg=reg, glue=glue - tot, python=(t3 - t0) - glue - steps_s)
        if status == -3:
            raise SolverError(f"problem '{self.problem.name}': a lower bound exceeds its upper "
                              "bound once the expressions' offsets are applied")
        if status == -6:
            raise SolverError(
                f"problem '{self.problem.name}': solver.qp_warm_start_floor(_sqp) could not take "
                "effect: HPIPM started its QP without the glue's d_ocp_qp_init_var (a libhpipm "
                "loaded before cfmpc's glue with RTLD_GLOBAL resolves it); set both floors to "
                "0.1, HPIPM's own value")
        sqp_iter, qp_iter, cost, r_stat, r_eq, r_ineq, r_comp = (st[i] for i in self._S_result)
        return SolveResult(
            status=status,
            status_name=STATUS_NAMES.get(status, str(status)),
            sqp_iter=int(sqp_iter),
            qp_iter=int(qp_iter),
            cost=cost,
            residuals={"stat": r_stat, "eq": r_eq, "ineq": r_ineq, "comp": r_comp},
            timing=timing,
            iterations=self._iter_buf[:rows, self._iter_cols],
            x=x,
            u=u,
            x_flat=xc,
            u_flat=uc,
        )

    def get(self, field: Literal["x", "u", "pi", "sl", "su", "lam", "t"]) -> np.ndarray:
        """A concatenated copy of one field of the current iterate."""
        if field not in ("x", "u", "pi", "sl", "su", "lam", "t"):
            raise SolverError(f"problem '{self.problem.name}': unknown iterate field {field!r}")
        self._send_pending()
        h = self._h()
        n = int(self._lib.cfmpc_field_len(h, self._F[field]))
        out = np.zeros(n)
        self._lib.cfmpc_get(h, self._F[field], out.ctypes.data, n)
        return out

    def __repr__(self) -> str:
        state = "closed" if self._handle is None else "open"
        return f"Solver({self.problem!r}, {self.options.nlp_solver}, {state})"
