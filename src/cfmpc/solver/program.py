"""A tick program: the per-tick chain of generated functions and copies, the sends, the
solve and the results in one C crossing (csrc/cfmpc_program.c).

A program is built once from steps on arrays that outlive it (it keeps them alive):

* :class:`Call` a :class:`~cfmpc.solver.compiled.CompiledFunction` on its input buffers
  into its bound outputs (``bind`` first);
* :class:`Copy` ``dst[...] = src`` of float64 arrays whose last axis is contiguous, ``src`` of
  dst's shape or, for a 2-D dst, one row broadcast to every row (the two must not overlap);
* :class:`Check` that an array is finite (the message of the error otherwise).

:meth:`cfmpc.solver.Solver.run_program` runs it: the steps in order, then the sends of
``fields`` (data fields, ``x0``, and the iterate buffers ``x`` / ``u``), then the solve.
Nothing is checked per tick beyond the :class:`Check` steps; the shapes are checked here.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cfmpc.errors import SolverError
from cfmpc.solver.compiled import CompiledFunction

__all__ = ["Call", "Copy", "Check", "TickProgram"]

_OP_CALL, _OP_COPY, _OP_CHECK = 0, 1, 2


class _Op(ctypes.Structure):
    """cfmpc_op of csrc/cfmpc_glue.h."""

    _fields_ = [("op", ctypes.c_long), ("n", ctypes.c_long), ("rows", ctypes.c_long),
                ("dst_stride", ctypes.c_long), ("src_stride", ctypes.c_long),
                ("fn", ctypes.c_void_p), ("a", ctypes.c_void_p), ("b", ctypes.c_void_p),
                ("c", ctypes.c_void_p), ("d", ctypes.c_void_p)]


@dataclass(frozen=True)
class Call:
    """Evaluate ``fn`` (bound) on its input buffers; ``label`` names its time in the tick."""

    fn: CompiledFunction
    label: str = ""


@dataclass(frozen=True)
class Copy:
    """dst[...] = src (float64; see the module docstring for the shapes allowed)."""

    dst: np.ndarray
    src: np.ndarray


@dataclass(frozen=True)
class Check:
    """Fail the tick with ``message`` unless every entry of ``buf`` is finite."""

    buf: np.ndarray
    message: str


def _rows(a: np.ndarray, what: str) -> tuple[int, int, int]:
    """(rows, entries per row, row stride in doubles) of a float64 array, last axis
    contiguous."""
    if not isinstance(a, np.ndarray) or a.dtype != np.float64 or a.ndim not in (1, 2):
        raise SolverError(f"tick program: {what} must be a 1-D or 2-D float64 array, got "
                          f"{getattr(a, 'dtype', type(a).__name__)} {getattr(a, 'shape', '')}")
    if a.ndim == 1:
        if a.size > 1 and a.strides[0] != 8:
            raise SolverError(f"tick program: {what} must be contiguous")
        return 1, a.size, 0
    if (a.shape[1] > 1 and a.strides[1] != 8) or a.strides[0] % 8:
        raise SolverError(f"tick program: {what}'s rows must be contiguous")
    return a.shape[0], a.shape[1], a.strides[0] // 8


class TickProgram:
    """Steps and sends of a tick, compiled into the C op list (module docstring).

    ``fields`` are sent in order from ``arrays`` (name -> the flat array sent, which the
    program keeps: every send reads its current contents). ``op_s`` holds each step's wall
    time (s) after a run; :meth:`times` sums them.
    """

    def __init__(self, steps: Sequence[Call | Copy | Check], fields: Sequence[str],
                 arrays: Sequence[np.ndarray], field_ids: Sequence[int]) -> None:
        if not (len(fields) == len(arrays) == len(field_ids)):
            raise SolverError("tick program: fields, arrays and field ids differ in length")
        self.steps = tuple(steps)
        self.fields = tuple(fields)
        self._keep: list[object] = []
        ops = (_Op * max(1, len(self.steps)))()
        self._messages: list[str] = []
        for k, step in enumerate(self.steps):
            op = ops[k]
            if isinstance(step, Call):
                op.op = _OP_CALL
                op.fn, op.a, op.b, op.c, op.d = step.fn.bound_pointers()
                self._keep.append(step.fn)
                self._messages.append(f"function '{step.fn.name}': evaluation failed")
            elif isinstance(step, Copy):
                rows, n, dst_stride = _rows(step.dst, f"step {k}: the destination")
                if not step.dst.flags.writeable:
                    raise SolverError(f"tick program: step {k}: the destination is read-only")
                s_rows, s_n, src_stride = _rows(step.src, f"step {k}: the source")
                if s_n != n or (s_rows != rows and not (step.src.ndim == 1
                                                        and step.dst.ndim == 2)):
                    raise SolverError(f"tick program: step {k}: cannot copy shape "
                                      f"{step.src.shape} into {step.dst.shape}")
                op.op, op.n, op.rows = _OP_COPY, n, rows
                op.dst_stride, op.src_stride = dst_stride, src_stride
                op.a, op.b = step.dst.ctypes.data, step.src.ctypes.data
                self._keep += [step.dst, step.src]
                self._messages.append(f"copy step {k} failed")
            elif isinstance(step, Check):
                buf = step.buf
                if not (isinstance(buf, np.ndarray) and buf.dtype == np.float64
                        and buf.flags.c_contiguous):
                    raise SolverError(f"tick program: step {k}: the checked array must be a "
                                      "C-contiguous float64 array")
                op.op, op.n, op.a = _OP_CHECK, buf.size, buf.ctypes.data
                self._keep.append(step.buf)
                self._messages.append(step.message)
            else:
                raise SolverError(f"tick program: step {k} is not a Call, Copy or Check: "
                                  f"{type(step).__name__}")
        self._ops = ops
        self.op_s = np.zeros(max(1, len(self.steps)))
        kept = []
        for name, a in zip(fields, arrays, strict=True):
            if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 1
                    and a.flags.c_contiguous):
                raise SolverError(f"tick program: the array sent as '{name}' must be a "
                                  "contiguous 1-D float64 array")
            kept.append(a)
        self._arrays = kept
        n = len(kept)
        self._ids = (ctypes.c_int * max(1, n))(*field_ids)
        self._ptrs = (ctypes.c_void_p * max(1, n))(*[a.ctypes.data for a in kept])
        self._lens = (ctypes.c_long * max(1, n))(*[a.size for a in kept])
        self._label_at: dict[str, list[int]] = {}
        for k, step in enumerate(self.steps):
            if isinstance(step, Call) and step.label:
                self._label_at.setdefault(step.label, []).append(k)
        self.args = (ctypes.addressof(ops), len(self.steps), self.op_s.ctypes.data, n,
                     ctypes.addressof(self._ids), ctypes.addressof(self._ptrs),
                     ctypes.addressof(self._lens))
        #: set by the solver that builds the program (Solver.program): its crossing's
        #: arguments and that solver's identity
        self.call_args: tuple[int, ...] = ()
        self.solver_id: int | None = None

    def step_error(self, k: int) -> str:
        """The message of step k's failure."""
        return self._messages[k] if 0 <= k < len(self._messages) else f"step {k} failed"

    def times(self, label: str) -> tuple[float, float]:
        """(all steps, the calls labelled ``label``): wall times (s) of the last run."""
        at = self._label_at.get(label, ())
        ops = self.op_s.tolist()
        return sum(ops[: len(self.steps)]), sum(ops[k] for k in at)
