"""Creation of a glue solver for a problem: its stage dimensions, index sets, time steps and
generated functions, and the validated :class:`~cfmpc.solver.SolverOptions` as the glue's
integer and floating-point option arrays (csrc/cfmpc_glue.h names both lists)."""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np

from cfmpc.errors import SolverError
from cfmpc.ocp.problem import Problem
from cfmpc.solver import _native
from cfmpc.solver.codegen import CompiledProblem
from cfmpc.solver.options import SolverOptions

__all__ = ["c_double_ptr", "create_glue_solver"]

_HPIPM = {"BALANCE": 0, "SPEED": 1, "ROBUST": 2, "SPEED_ABS": 3}


def c_double_ptr(arr: np.ndarray) -> Any:
    """A ctypes double pointer to ``arr``'s data."""
    return arr.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def create_glue_solver(lib: Any, tab: Any, problem: Problem, options: SolverOptions,
                       compiled: CompiledProblem) -> int:
    """The handle of a new glue solver (``cfmpc_solver_create``) of ``problem`` on its
    compiled functions; ``tab``: the glue's name tables (:func:`cfmpc.solver._native.tables`).
    Raises SolverError with the glue's message."""
    p, o = problem, options
    stages = p.stages
    dim_of = {
        "nx": lambda st: st.nx, "nu": lambda st: st.nu, "np": lambda st: st.np,
        "ny": lambda st: st.ny, "nbx": lambda st: st.nbx, "nbu": lambda st: st.nbu,
        "ng": lambda st: st.ng, "nh": lambda st: st.nh, "nsbx": lambda st: st.idxsbx.size,
        "nsbu": lambda st: st.idxsbu.size, "nsg": lambda st: st.idxsg.size,
        "nsh": lambda st: st.idxsh.size,
    }
    order = sorted(tab["dims"], key=tab["dims"].get)
    dims = np.array([[dim_of[d](st) for d in order] for st in stages], dtype=np.intc)
    idx_parts = []
    for st in stages:
        idx_parts += [st.idxbx, st.idxbu, st.idxsbu, st.idxsbx, st.idxsg, st.idxsh]
    idx = np.ascontiguousarray(np.concatenate(idx_parts + [np.zeros(1)]).astype(np.intc))
    ts = np.array([st.dt for st in stages], dtype=float)
    model_names = list(compiled.fun_names)
    stage_model = np.array([model_names.index(st.model.name) for st in stages], dtype=np.intc)
    names = [n.encode() for m in model_names for n in compiled.fun_names[m]]
    c_names = (ctypes.c_char_p * len(names))(*names)
    driven = o.nlp_solver == "SQP_RTI" or o.driven
    vals_i = {
        "nlp_solver": int(o.nlp_solver == "SQP_RTI"),
        "driven": int(driven),
        "max_iter": o.max_iter,
        "hpipm_mode": _HPIPM[o.hpipm_mode],
        "qp_cond_n": min(o.qp_cond_n, p.N),
        "qp_warm_start": o.qp_warm_start,
        "first_qp_warm_start": o.first_qp_warm_start,
        "warm_start_first_qp": int(o.warm_start_first_qp),
        "adaptive_lm": int(o.adaptive_lm),
        "regularize": (0 if o.regularization != "PROJECT" else 2 if o.cfmpc_projection
                       else 1),
        "globalization": int(o.globalization == "merit_backtracking"),
        "adaptive_qp_tol": int(o.qp_tol_strategy == "ADAPTIVE_CURRENT_RES_JOINT"),
        "qp_iter_max": o.qp_iter_max,
        "print_level": o.print_level,
        "suppress_stdout": int(o.suppress_stdout),
        "mask_bounds": int(o.mask_open_bounds),
        "cost_external": int(o.cost_form == "external"),
        "qp_itref": o.qp_iter_refinement,
        "cost_scaling": int(o.cost_scaling == "time_steps"),
    }
    vals_d = {
        "lm": o.levenberg_marquardt,
        "lm_mu0": o.adaptive_lm_mu0,
        "lm_mu_min": o.adaptive_lm_mu_min,
        "lm_lam": o.adaptive_lm_lam,
        "lm_obj_scalar": o.adaptive_lm_obj_scalar,
        "reg_eps": o.reg_epsilon,
        "qptol_red": o.qp_tol_reduction_factor,
        "qptol_safety": o.qp_tol_safety_factor,
        "qptol_max": o.qp_tol_max,
        "tol_stat": o.tol_stat,
        "tol_eq": o.tol_eq,
        "tol_ineq": o.tol_ineq,
        "tol_comp": o.tol_comp,
        "qp_tol_stat": o.qp_tol_stat,
        "qp_tol_eq": o.qp_tol_eq,
        "qp_tol_ineq": o.qp_tol_ineq,
        "qp_tol_comp": o.qp_tol_comp,
        "qp_mu0": o.qp_mu0,
        "stand_in": o.one_sided_margin,
        "qp_ws_floor": o.qp_warm_start_floor,
        "qp_ws_floor_sqp": o.qp_warm_start_floor_sqp,
    }
    iopt = np.zeros(len(tab["int_options"]), dtype=np.intc)
    dopt = np.zeros(len(tab["dbl_options"]))
    for k, v in vals_i.items():
        iopt[tab["int_options"][k]] = v
    for k, v in vals_d.items():
        dopt[tab["dbl_options"][k]] = v
    err = ctypes.create_string_buffer(_native.ERRLEN)
    ip = ctypes.POINTER(ctypes.c_int)
    handle = lib.cfmpc_solver_create(
        str(compiled.path).encode(),
        p.N,
        dims.ctypes.data_as(ip),
        idx.ctypes.data_as(ip),
        c_double_ptr(ts),
        stage_model.ctypes.data_as(ip),
        len(model_names),
        c_names,
        iopt.ctypes.data_as(ip),
        c_double_ptr(dopt),
        err,
        _native.ERRLEN,
    )
    if not handle:
        raise SolverError(f"problem '{p.name}': {err.value.decode(errors='replace')}")
    return int(handle)

