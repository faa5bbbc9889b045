"""The iterate of a :class:`cfmpc.solver.Solver`: initial guesses, warm starts, the per-tick
iterate buffers and the MPC shift (the module docstring of :mod:`cfmpc.solver.solver`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from cfmpc.errors import SolverError

if TYPE_CHECKING:
    from cfmpc.ocp.data import ProblemData
    from cfmpc.ocp.problem import Problem

__all__ = ["IterateMixin"]


class IterateMixin:
    """The iterate methods of :class:`~cfmpc.solver.Solver`, which provides the attributes
    below, the glue (``_lib``, ``_h()``) and the sends (``_send``, ``_send_pending``)."""

    problem: Problem
    data: ProblemData
    _lib: Any
    _F: Mapping[str, int]
    _nx: np.ndarray  # x / u sizes per stage
    _nu: np.ndarray
    _x_split: np.ndarray  # split points of the concatenated x / u
    _u_split: np.ndarray
    _x_buf: np.ndarray  # the last solve's x / u (all stages)
    _u_buf: np.ndarray
    _next: dict[str, np.ndarray]  # the iterate buffers
    _pending: dict[str, np.ndarray]  # iterate fields to send with the next crossing
    _guess_x: list[np.ndarray] | None
    _guess_u: list[np.ndarray] | None
    _needs_guess: bool

    def _check_traj(
        self, traj: Sequence[Any] | None, sizes: np.ndarray, what: str
    ) -> list[np.ndarray] | None:
        if traj is None:
            return None
        n = len(sizes)
        if len(traj) not in (n, n - 1) or (what == "x" and len(traj) != n):
            raise SolverError(
                f"problem '{self.problem.name}': initial guess '{what}' needs "
                f"{n if what == 'x' else f'{n} or {n - 1}'} stages, got {len(traj)}"
            )
        out = []
        for i, size in enumerate(sizes[: len(traj)]):
            arr = np.asarray(traj[i], dtype=float).reshape(-1)
            if arr.size != size or not np.isfinite(arr).all():
                raise SolverError(
                    f"problem '{self.problem.name}': initial guess '{what}' at "
                    f"stage {i} needs {size} finite values, got {arr.size}"
                )
            out.append(arr)
        while len(out) < n:
            out.append(np.zeros(int(sizes[len(out)])))
        return out

    def set_initial_guess(
        self, x: Sequence[Any] | None = None, u: Sequence[Any] | None = None
    ) -> None:
        """Set the iterate (per-stage lists) now; with ``warm_start=False`` it is also the start
        of every solve. Omitted: x0 on the stages whose model has x0's layout, zeros else."""
        gx = self._check_traj(x, self._nx, "x")
        gu = self._check_traj(u, self._nu, "u")
        self._guess_x, self._guess_u = gx, gu
        if self.data.x0_set or gx is not None:
            self._apply_guess()
            self._needs_guess = False

    def _default_guess_x(self) -> list[np.ndarray]:
        x0 = self.data.x0
        lay0 = self.problem.stages[0].model.x_layout
        return [
            x0.copy() if st.model.x_layout == lay0 else np.zeros(st.nx)
            for st in self.problem.stages
        ]

    def _apply_guess(self) -> None:
        gx = self._guess_x if self._guess_x is not None else self._default_guess_x()
        gu = self._guess_u if self._guess_u is not None else [np.zeros(n) for n in self._nu]
        self._send("x", np.concatenate(gx))
        self._send("u", np.concatenate(gu) if gu else np.zeros(0))

    def warm_start(self, x: Sequence[Any], u: Sequence[Any] | None = None) -> None:
        """Set the iterate for the next solve (alias of set_initial_guess for one solve)."""
        gx = self._check_traj(x, self._nx, "x")
        gu = self._check_traj(u, self._nu, "u") if u is not None else None
        self._send("x", np.concatenate(gx))
        if gu is not None:
            self._send("u", np.concatenate(gu))

    def set_iterate(self, x: np.ndarray, u: np.ndarray | None = None) -> None:
        """Set the iterate from concatenated arrays (the per-tick fast path of
        :meth:`warm_start`): x of all stages, u of all stages or None (keep the solver's)."""
        for name, a in (("x", x), ("u", u)):
            if a is None:
                continue
            a = np.asarray(a, dtype=float)
            buf = self._next[name]
            if a.size != buf.size or not np.isfinite(a).all():
                raise SolverError(f"problem '{self.problem.name}': iterate {name} needs "
                                  f"{buf.size} finite values, got {a.size}")
            np.copyto(buf, a.reshape(-1))
            self._pending[name] = buf
        self._needs_guess = False

    def iterate_buffer(self, field: str) -> np.ndarray:
        """The array :meth:`set_iterate` copies ``field`` ("x" or "u", all stages
        concatenated) into: a producer may write the next iterate there in place, then call
        :meth:`use_iterate_buffers` (never rebind or resize it)."""
        if field not in self._next:
            raise SolverError(f"problem '{self.problem.name}': no iterate buffer {field!r} "
                              "(x or u)")
        return self._next[field]

    def use_iterate_buffers(self, x: bool = True, u: bool = True) -> None:
        """Take what was written into :meth:`iterate_buffer` ("x" and / or "u") as the
        iterate, as :meth:`set_iterate` does with its arguments; non-finite values raise."""
        for name, use in (("x", x), ("u", u)):
            if not use:
                continue
            buf = self._next[name]
            if not np.isfinite(buf).all():
                self._pending.pop(name, None)  # the buffer no longer holds a valid iterate
                raise SolverError(f"problem '{self.problem.name}': iterate {name} needs "
                                  f"{buf.size} finite values (iterate buffer)")
            self._pending[name] = buf
        self._needs_guess = False

    def reset_duals(self) -> None:
        """Zero the multipliers, the QP slacks and the soft constraints' slack values (sl,
        su), and reset the QP memory: the next solve from a given iterate is a new solver's."""
        self._lib.cfmpc_reset_duals(self._h())

    @property
    def last_u(self) -> np.ndarray:
        """All stages' inputs of the last solve, concatenated (a view; read-only use)."""
        return self._u_buf

    def shift(self) -> None:
        """Shift the current iterate one stage forward for the next MPC tick (module doc)."""
        self._send_pending()
        h = self._h()
        self._lib.cfmpc_get(h, self._F["x"], self._x_buf.ctypes.data, self._x_buf.size)
        self._lib.cfmpc_get(h, self._F["u"], self._u_buf.ctypes.data, self._u_buf.size)
        xs = np.split(self._x_buf.copy(), self._x_split)
        us = np.split(self._u_buf.copy(), self._u_split)
        stages = self.problem.stages
        for i in range(len(stages) - 1):
            a, b = stages[i].model, stages[i + 1].model
            if stages[i].terminal:
                continue
            if a is b or a.x_layout == b.x_layout:
                xs[i] = xs[i + 1]
            if (a is b or a.u_layout == b.u_layout) and stages[i].nu:
                us[i] = us[i + 1]
        self._send("x", np.concatenate(xs))
        self._send("u", np.concatenate(us))
