"""A CasADi function compiled to C and called on numpy arrays (one C crossing per call).

The function's inputs and outputs are dense column vectors holding C-order numpy arrays of
declared shapes (:func:`sx_array` and :func:`sx_flat` build them). A call copies each input
into a fixed buffer (converting to float64 on the way) and either returns fresh output arrays
(``__call__``) or writes into given ones (:meth:`CompiledFunction.call_into`). A producer /
consumer chain binds its arrays once (:meth:`CompiledFunction.bind`): the producer writes into
the consumer's input buffers (:attr:`CompiledFunction.inputs`) and :meth:`run_bound`
evaluates with no copy and no per-call checks.
"""

from __future__ import annotations

import ctypes
import math
import os
from collections.abc import Sequence

import casadi as ca
import numpy as np

from cfmpc.errors import SolverError
from cfmpc.solver.codegen import build_function

__all__ = ["CompiledFunction", "sx_array", "sx_flat"]

Shape = tuple[int, ...]


def sx_array(name: str, shape: Shape) -> tuple[ca.SX, ca.SX]:
    """(the input symbol, a column vector of prod(shape) entries; the matrix view of a
    C-order numpy array of ``shape``: (n, 1) for 1-D, (r, c) for 2-D)."""
    n = math.prod(shape)
    sym = ca.SX.sym(name, n)
    if len(shape) <= 1:
        return sym, sym
    if len(shape) != 2:
        raise ValueError(f"sx_array '{name}': 1-D or 2-D shapes only, got {shape}")
    r, c = shape
    return sym, ca.reshape(sym, c, r).T


def sx_flat(m: ca.SX) -> ca.SX:
    """A matrix (r, c) as the column vector of its C-order entries."""
    return ca.reshape(ca.SX(m).T, -1, 1)


class CompiledFunction:
    """``f`` (inputs / outputs: column vectors) compiled once into the problem cache and
    called with numpy arrays of ``in_shapes``; returns arrays of ``out_shapes``."""

    def __init__(self, f: ca.Function, in_shapes: Sequence[Shape],
                 out_shapes: Sequence[Shape],
                 cache_dir: str | os.PathLike[str] | None = None) -> None:
        self.name = f.name()
        self.in_shapes = [tuple(s) for s in in_shapes]
        self.out_shapes = [tuple(s) for s in out_shapes]
        for kind, shapes, n_fun, sizes in (
                ("inputs", self.in_shapes, f.n_in(), [f.sparsity_in(i) for i in range(f.n_in())]),
                ("outputs", self.out_shapes, f.n_out(),
                 [f.sparsity_out(i) for i in range(f.n_out())])):
            if len(shapes) != n_fun:
                raise SolverError(f"function '{self.name}': {n_fun} {kind}, {len(shapes)} shapes")
            for i, (shape, sp) in enumerate(zip(shapes, sizes, strict=True)):
                if not sp.is_dense() or sp.size2() != 1 or sp.size1() != math.prod(shape):
                    raise SolverError(
                        f"function '{self.name}': {kind[:-1]} {i} is {sp.size1()} x {sp.size2()}"
                        f"{'' if sp.is_dense() else ' (sparse)'}, expected a dense column of "
                        f"{math.prod(shape)} for shape {shape}")
        self.path = build_function(f, cache_dir)
        try:
            self._lib = ctypes.CDLL(str(self.path))
            fn = getattr(self._lib, self.name)
        except (OSError, AttributeError) as exc:
            raise SolverError(f"function '{self.name}': cannot load {self.path}: {exc}") from None
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
        self._fn = fn
        # inputs are copied into buffers whose addresses the argument array holds; outputs
        # are views of one fresh buffer per call
        self._in = [np.empty(s) for s in self.in_shapes]
        # casadi's calling convention: arg / res hold sz_arg / sz_res pointers (more than the
        # inputs / outputs when the function calls others, e.g. a mapped one), the rest scratch
        self._n_arg, self._n_res = max(1, f.n_in(), f.sz_arg()), max(1, f.n_out(), f.sz_res())
        self._arg = (ctypes.c_void_p * self._n_arg)(*[b.ctypes.data for b in self._in])
        self._res = (ctypes.c_void_p * self._n_res)()
        sizes = [math.prod(s) for s in self.out_shapes]
        self._out_offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int).tolist()
        self._out_size = self._out_offsets[-1]
        self._out_cache: list[tuple[np.ndarray, int] | None] = [None] * len(self.out_shapes)
        self._iw = np.zeros(max(1, f.sz_iw()), dtype=np.intc)
        self._w = np.zeros(max(1, f.sz_w()))
        self._ptrs = (ctypes.addressof(self._arg), ctypes.addressof(self._res),
                      self._iw.ctypes.data, self._w.ctypes.data)
        self._bound: list[np.ndarray] | None = None
        self._bound_ptrs: tuple[int, ...] | None = None

    @property
    def inputs(self) -> list[np.ndarray]:
        """The input buffers (float64, of ``in_shapes``): what :meth:`run_bound` reads; a
        producer may write into them in place (never rebind or resize them)."""
        return self._in

    def bind(self, outputs: Sequence[np.ndarray]) -> None:
        """Keep ``outputs`` (C-contiguous float64 arrays of ``out_shapes``) as the arrays
        :meth:`run_bound` writes (this object keeps them alive)."""
        self._check_outputs(outputs)
        self._bound = list(outputs)
        res = (ctypes.c_void_p * self._n_res)(*[o.ctypes.data for o in outputs])
        self._bound_res = res
        self._bound_ptrs = (ctypes.addressof(self._arg), ctypes.addressof(res),
                            self._iw.ctypes.data, self._w.ctypes.data)

    def run_bound(self) -> None:
        """Evaluate on the current contents of :attr:`inputs` into the bound outputs."""
        if self._bound_ptrs is None:
            raise SolverError(f"function '{self.name}': run_bound before bind")
        self._run(self._bound_ptrs)

    def bound_pointers(self) -> tuple[int, int, int, int, int]:
        """(function, arg, res, iw, w) addresses of a :meth:`run_bound` call, for a caller in
        C (cfmpc.solver.program); valid while this object lives."""
        if self._bound_ptrs is None:
            raise SolverError(f"function '{self.name}': bound_pointers before bind")
        fn = ctypes.cast(self._fn, ctypes.c_void_p).value
        return (fn, *self._bound_ptrs)

    def _check_count(self, outputs: Sequence[np.ndarray]) -> None:
        if len(outputs) != len(self.out_shapes):
            raise SolverError(f"function '{self.name}': {len(self.out_shapes)} outputs "
                              f"expected, got {len(outputs)}")

    def _check_outputs(self, outputs: Sequence[np.ndarray]) -> None:
        self._check_count(outputs)
        for i, o in enumerate(outputs):
            self._check_output(i, o)

    def _check_output(self, i: int, o: np.ndarray) -> None:
        if (not isinstance(o, np.ndarray) or o.dtype != np.float64
                or not o.flags.c_contiguous or o.shape != self.out_shapes[i]):
            raise SolverError(
                f"function '{self.name}': output {i} must be a C-contiguous float64 "
                f"array of shape {self.out_shapes[i]}, got {getattr(o, 'shape', o)}")

    def load_inputs(self, inputs: Sequence[np.ndarray]) -> None:
        """Copy ``inputs`` (arrays of ``in_shapes``; converted to float64) into the input
        buffers."""
        if len(inputs) != len(self._in):
            raise SolverError(f"function '{self.name}': {len(self._in)} inputs expected, "
                              f"got {len(inputs)}")
        for i, (a, buf) in enumerate(zip(inputs, self._in, strict=True)):
            shape = a.shape if isinstance(a, np.ndarray) else np.shape(a)
            if shape != buf.shape:
                raise SolverError(f"function '{self.name}': input {i} has shape "
                                  f"{shape}, expected {buf.shape}")
            buf[...] = a

    def _run(self, ptrs: tuple[int, ...] | None = None) -> None:
        if self._fn(*(self._ptrs if ptrs is None else ptrs), 0) != 0:
            raise SolverError(f"function '{self.name}': evaluation failed")

    def __call__(self, *inputs: np.ndarray) -> list[np.ndarray]:
        """Outputs (fresh arrays) for inputs of the declared shapes (converted to float64)."""
        self.load_inputs(inputs)
        out = np.empty(max(1, self._out_size))
        base, offs, res = out.ctypes.data, self._out_offsets, self._res
        for i in range(len(self.out_shapes)):
            res[i] = base + 8 * offs[i]
        self._run()
        return [out[offs[i]:offs[i + 1]].reshape(s) for i, s in enumerate(self.out_shapes)]

    def call_into(self, inputs: Sequence[np.ndarray], outputs: Sequence[np.ndarray]) -> None:
        """Evaluate into existing arrays (float64, C-contiguous, of the declared shapes; their
        addresses are kept between calls with the same arrays)."""
        self.load_inputs(inputs)
        self._check_count(outputs)
        res, cache = self._res, self._out_cache
        for i, o in enumerate(outputs):
            hit = cache[i]
            if hit is None or hit[0] is not o:
                self._check_output(i, o)
                hit = cache[i] = (o, o.ctypes.data)
            res[i] = hit[1]
        self._run()
