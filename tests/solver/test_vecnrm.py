"""The glue's blasfeo_dvecnrm_inf (csrc/cfmpc_vecnrm.c) against BLASFEO's own, and the
check that HPIPM's calls resolve to it."""

from __future__ import annotations

import ctypes
import struct

import numpy as np
import pytest
from toy_problems import PARAMS, X0

from cfmpc.solver import Solver, SolverOptions
from cfmpc.solver._native import glue, lib_dir


class _Dvec(ctypes.Structure):
    # struct blasfeo_dvec of BLASFEO's high-performance build: mem, pa, m, pm, memsize
    _fields_ = [("mem", ctypes.c_void_p), ("pa", ctypes.c_void_p), ("m", ctypes.c_int),
                ("pm", ctypes.c_int), ("memsize", ctypes.c_int)]


def _norm_fn(lib: ctypes.CDLL):
    fn = lib.blasfeo_dvecnrm_inf
    fn.restype = None
    fn.argtypes = [ctypes.c_int, ctypes.POINTER(_Dvec), ctypes.c_int,
                   ctypes.POINTER(ctypes.c_double)]
    return fn


def _call(fn, x: np.ndarray, m: int, xi: int) -> bytes:
    vec = _Dvec(None, x.ctypes.data, x.size, x.size, 0)
    out = ctypes.c_double(-1.0)
    fn(m, ctypes.byref(vec), xi, ctypes.byref(out))
    return struct.pack("<d", out.value)


@pytest.fixture(scope="module")
def norms():
    ours = _norm_fn(glue())
    # dlsym on libblasfeo's own handle finds the definition inside that library
    theirs = _norm_fn(ctypes.CDLL(str(lib_dir() / "libblasfeo.so")))
    assert ctypes.cast(ours, ctypes.c_void_p).value != ctypes.cast(theirs, ctypes.c_void_p).value
    return ours, theirs


def _cases():
    rng = np.random.default_rng(7)
    for n in (0, 1, 3, 4, 7, 8, 9, 16, 33, 1000, 4997):
        yield rng.standard_normal(n) * 10.0 ** rng.integers(-8, 8, n)
    yield np.array([-0.0, 0.0, -0.0, -0.0, 0.0])
    yield np.array([1.0, -np.inf, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0])
    for pos in (0, 3, 4, 8, 12):  # NaN in a vector lane, in the tail, alone
        x = rng.standard_normal(13)
        x[pos] = np.nan
        yield x
    x = rng.standard_normal(20)
    x[5] = np.inf
    x[17] = np.nan
    yield x
    yield np.full(9, 5e-324)  # subnormals


@pytest.mark.parametrize("k", range(len(list(_cases()))))
def test_bit_identical_to_blasfeo(norms, k):
    x = list(_cases())[k]
    ours, theirs = norms
    for xi, m in ((0, x.size), (min(1, x.size), max(x.size - 1, 0)), (0, 0), (0, -3)):
        assert _call(ours, x, m, xi) == _call(theirs, x, m, xi), (k, xi, m)


def test_nan_and_inf_results(norms):
    ours, _ = norms
    x = np.array([1.0, np.nan, -np.inf, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
    assert np.isnan(struct.unpack("<d", _call(ours, x, x.size, 0))[0])
    assert struct.unpack("<d", _call(ours, x, x.size - 2, 2))[0] == np.inf
    assert struct.unpack("<d", _call(ours, np.array([-3.0, 2.0]), 2, 0))[0] == 3.0


def test_hpipm_calls_resolve_to_the_glue(toy, cache_dir):
    g = glue()
    g.cfmpc_vecnrm_calls.restype = ctypes.c_long
    before = g.cfmpc_vecnrm_calls()
    with Solver(toy, SolverOptions(hpipm_mode="BALANCE", max_iter=60), cache_dir=cache_dir) as s:
        s.data.set_x0(X0)
        s.data.set_params(PARAMS)
        assert s.solve().status_name == "SUCCESS"
    assert g.cfmpc_vecnrm_calls() > before
