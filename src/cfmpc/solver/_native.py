"""Loads the installed acados glue (libcfmpc_acados.so) with ctypes and declares its C API.

The glue's lists (options, stage dimensions, data fields, statistics, iteration columns) are
written once, in csrc/cfmpc_glue.h; :func:`glue` reads their names from the library and the
index tables here are built from them, after checking that every name Python uses exists.
"""

from __future__ import annotations

import ctypes
from functools import lru_cache
from pathlib import Path
from types import MappingProxyType

from cfmpc.errors import SolverError

__all__ = ["lib_dir", "glue", "tables", "ERRLEN", "FUN_KINDS"]

_GLUE_ABI_VERSION = 10
_GLUE_NAME = "libcfmpc_acados.so"
ERRLEN = 512
#: Function kinds per model, in the glue's order (FUN_DYN .. FUN_BND).
FUN_KINDS = ("dyn_fun", "dyn_fun_jac", "y_fun", "y_fun_jac", "h_fun", "h_fun_jac", "bnd_fun")

#: The lists of cfmpc_glue.h, in the kind order of cfmpc_enum_name.
_LISTS = ("int_options", "dbl_options", "dims", "fields", "stats", "iter_cols")
#: Names the Python side relies on, per list (the C side may have more).
_NEEDED = {
    "int_options": ("nlp_solver", "driven", "max_iter", "hpipm_mode", "qp_cond_n",
                    "qp_warm_start", "first_qp_warm_start", "warm_start_first_qp", "adaptive_lm",
                    "regularize",
                    "globalization", "adaptive_qp_tol", "qp_iter_max", "print_level",
                    "suppress_stdout", "mask_bounds", "cost_external", "cost_scaling"),
    "dbl_options": ("lm", "lm_mu0", "lm_mu_min", "lm_lam", "lm_obj_scalar", "reg_eps",
                    "qptol_red", "qptol_safety", "qptol_max", "tol_stat", "tol_eq", "tol_ineq",
                    "tol_comp", "qp_tol_stat", "qp_tol_eq", "qp_tol_ineq", "qp_tol_comp",
                    "qp_mu0", "stand_in", "qp_ws_floor", "qp_ws_floor_sqp"),
    "dims": ("nx", "nu", "np", "ny", "nbx", "nbu", "ng", "nh", "nsbx", "nsbu", "nsg", "nsh"),
    "fields": ("p", "yref", "W", "lbx", "ubx", "lbu", "ubu", "lg", "ug", "lh", "uh", "zl",
               "zu", "Zl", "Zu", "x0", "x", "u", "pi", "sl", "su", "lam", "t"),
    "stats": ("status", "sqp_iter", "qp_iter", "cost", "res_stat", "res_eq", "res_ineq",
              "res_comp", "time_tot", "time_lin", "time_qp", "time_qp_solver", "time_reg",
              "time_glue", "lm", "qp_tol", "qp_status", "rows"),
    "iter_cols": ("res_stat", "res_eq", "res_ineq", "res_comp", "qp_status", "qp_iter", "lm",
                  "qp_tol", "qp_warm_start"),
}

_dp = ctypes.POINTER(ctypes.c_double)
_ip = ctypes.POINTER(ctypes.c_int)


def lib_dir() -> Path:
    """Folder of the installed glue and the bundled acados libraries."""
    import cfmpc.solver

    # An editable install spreads the package over the source tree and site-packages.
    for entry in cfmpc.solver.__path__:
        candidate = Path(entry) / "_lib"
        if (candidate / _GLUE_NAME).exists():
            return candidate
    raise SolverError(
        f"{_GLUE_NAME} not found under {list(cfmpc.solver.__path__)}: cfmpc was not installed "
        "with its compiled part (install with `pip install .`, not by putting src/ on the path)"
    )


def _read_tables(lib: ctypes.CDLL, path: Path) -> dict[str, MappingProxyType[str, int]]:
    lib.cfmpc_enum_name.restype = ctypes.c_char_p
    lib.cfmpc_enum_name.argtypes = [ctypes.c_int, ctypes.c_int]
    out = {}
    for kind, name in enumerate(_LISTS):
        names = []
        while (entry := lib.cfmpc_enum_name(kind, len(names))) is not None:
            names.append(entry.decode())
        missing = [n for n in _NEEDED[name] if n not in names]
        if missing:
            raise SolverError(f"{path}: the glue's {name} lack {missing}; rebuild cfmpc")
        out[name] = MappingProxyType({n: i for i, n in enumerate(names)})
    return out


@lru_cache(maxsize=1)
def _load() -> tuple[ctypes.CDLL, dict[str, MappingProxyType[str, int]]]:
    path = lib_dir() / _GLUE_NAME
    lib = ctypes.CDLL(str(path))
    lib.cfmpc_glue_abi_version.restype = ctypes.c_int
    found = lib.cfmpc_glue_abi_version()
    if found != _GLUE_ABI_VERSION:
        raise SolverError(
            f"{path} has glue ABI {found}, this Python code expects {_GLUE_ABI_VERSION}: "
            "rebuild with `pip install -e . --no-deps`"
        )
    tabs = _read_tables(lib, path)
    vp = ctypes.c_void_p
    lib.cfmpc_solver_create.restype = vp
    lib.cfmpc_solver_create.argtypes = [ctypes.c_char_p, ctypes.c_int, _ip, _ip, _dp, _ip,
                                        ctypes.c_int, ctypes.POINTER(ctypes.c_char_p), _ip, _dp,
                                        ctypes.c_char_p, ctypes.c_int]
    lib.cfmpc_solver_destroy.restype = None
    lib.cfmpc_solver_destroy.argtypes = [vp]
    # per-tick calls take array addresses as plain integers (arr.ctypes.data): no pointer objects
    for fn in ("cfmpc_set", "cfmpc_get"):
        getattr(lib, fn).restype = ctypes.c_int
        getattr(lib, fn).argtypes = [vp, ctypes.c_int, vp, ctypes.c_long]
    lib.cfmpc_set_many.restype = ctypes.c_int
    lib.cfmpc_set_many.argtypes = [vp, ctypes.c_int, vp, vp, vp, vp]
    lib.cfmpc_results.restype = ctypes.c_int
    lib.cfmpc_results.argtypes = [vp, vp, ctypes.c_long, vp, ctypes.c_long, vp, ctypes.c_int]
    lib.cfmpc_field_len.restype = ctypes.c_long
    lib.cfmpc_field_len.argtypes = [vp, ctypes.c_int]
    lib.cfmpc_solve.restype = ctypes.c_int
    lib.cfmpc_tick.restype = ctypes.c_int
    lib.cfmpc_tick.argtypes = [vp, vp, ctypes.c_int, vp, ctypes.c_int, vp, vp, vp, vp,
                               vp, ctypes.c_long, vp, ctypes.c_long, vp, vp]
    lib.cfmpc_solve.argtypes = [vp, vp]
    lib.cfmpc_iter_stats.restype = ctypes.c_int
    lib.cfmpc_iter_stats.argtypes = [vp, vp, ctypes.c_int]
    lib.cfmpc_set_max_iter.restype = ctypes.c_int
    lib.cfmpc_set_max_iter.argtypes = [vp, ctypes.c_int]
    lib.cfmpc_qp_hessian.restype = ctypes.c_int
    lib.cfmpc_qp_hessian.argtypes = [vp, ctypes.c_int, vp]
    lib.cfmpc_set_qp_uncondensed.restype = ctypes.c_int
    lib.cfmpc_set_qp_uncondensed.argtypes = [vp, ctypes.c_int]
    lib.cfmpc_hpipm_itref.restype = ctypes.c_int
    lib.cfmpc_hpipm_itref.argtypes = [vp]
    lib.cfmpc_reset_duals.restype = None
    lib.cfmpc_reset_duals.argtypes = [vp]
    return lib, tabs


def glue() -> ctypes.CDLL:
    """The glue library, loaded once per process; its rpath finds the bundled acados."""
    return _load()[0]


def tables() -> dict[str, MappingProxyType[str, int]]:
    """Name -> index tables of the glue's lists (int_options, dbl_options, dims, fields,
    stats, iter_cols), read from the library."""
    return _load()[1]
