"""IPOPT reference solution of a :class:`~cfmpc.ocp.problem.Problem` (casadi nlpsol).

The same NLP as the compiled solver: NLS stage costs, slack penalties, dynamics, and every
constraint block on its expression whatever its solver form (stage 0: x fixed by x0, x-box
blocks left out; rows with both bounds infinite are inactive).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from cfmpc.errors import SolverError
from cfmpc.ocp.blocks import KIND_FIELDS, KINDS

if TYPE_CHECKING:
    from cfmpc.ocp.data import ProblemData
    from cfmpc.ocp.problem import Problem, StageInfo

__all__ = ["IpoptResult", "solve_ipopt"]


@dataclass
class IpoptResult:
    """IPOPT reference solution: x, u per stage (u empty where nu = 0), objective, status,
    and per stage the lower / upper slacks (slack order of the stage)."""

    x: list[np.ndarray]
    u: list[np.ndarray]
    cost: float
    success: bool
    status: str
    sl: list[np.ndarray] = field(default_factory=list)
    su: list[np.ndarray] = field(default_factory=list)


def _stage_blocks(st: StageInfo) -> list[tuple[str, Any]]:
    """(kind, block) of the constraint blocks applied at a stage, in slack order."""
    out = []
    for kind in KINDS:
        if kind == "box_x" and not st.applies_x_boxes:
            continue
        out += [(kind, c) for c in st.model.blocks_of(kind)]
    return out


def _bounds(data: ProblemData, st: StageInfo, kind: str, block: Any) -> tuple[np.ndarray, ...]:
    m = st.model
    sl = m.kind_layout(kind).slice(block.name)
    f_lo, f_up = KIND_FIELDS[kind]
    return data.stage(f_lo, st.index)[sl], data.stage(f_up, st.index)[sl]


def solve_ipopt(
    problem: Problem,
    x0: Any,
    data: ProblemData | None = None,
    *,
    params: Mapping[str, Any] | None = None,
    x_init: Sequence[Any] | None = None,
    u_init: Sequence[Any] | None = None,
    tol: float = 1e-12,
    max_iter: int = 500,
    print_level: int = 0,
) -> IpoptResult:
    """Solve the full NLP with IPOPT for reference.

    data: run-time values (default: the models' defaults); params: {phase: array} applied on
    top (as :meth:`ProblemData.set_params`). x_init/u_init: per-stage initial guesses
    (default x0 on the first phase's stages, zeros elsewhere).
    """
    data = data.copy() if data is not None else problem.default_data()
    for g, val in (params or {}).items():
        data.set_params(g, val)
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if x0.size != problem.stages[0].nx or not np.all(np.isfinite(x0)):
        raise SolverError(f"problem '{problem.name}': x0 needs {problem.stages[0].nx} finite "
                          "values")
    w_parts, g_parts, lbg, ubg, lbw, ubw, w0, obj = [], [], [], [], [], [], [], 0
    var: list[tuple[Any, Any, Any, Any]] = []
    for st in problem.stages:
        i = st.index
        x, u = ca.SX.sym(f"x{i}", st.nx), ca.SX.sym(f"u{i}", st.nu)
        s_l, s_u = ca.SX.sym(f"sl{i}", st.ns), ca.SX.sym(f"su{i}", st.ns)
        var.append((x, u, s_l, s_u))
        w_parts += [x, u, s_l, s_u]
        lbw.append(x0 if i == 0 else np.full(st.nx, -np.inf))
        ubw.append(x0 if i == 0 else np.full(st.nx, np.inf))
        lbw += [np.full(st.nu, -np.inf), np.zeros(2 * st.ns)]
        ubw += [np.full(st.nu, np.inf), np.full(2 * st.ns, np.inf)]
        if x_init is not None:
            w0.append(np.asarray(x_init[i], dtype=float).reshape(-1))
        else:
            w0.append(x0 if st.group == problem.stages[0].group else np.zeros(st.nx))
        w0.append(np.asarray(u_init[i], dtype=float).reshape(-1) if (u_init is not None
                                                                     and st.nu) else
                  np.zeros(st.nu))
        w0.append(np.zeros(2 * st.ns))
    for st in problem.stages:
        i = st.index
        x, u, s_l, s_u = var[i]
        m = st.model
        p = data.stage("p", i)
        if st.ny:
            r = ca.substitute([m.y_expr()], [m.x, m.u, m.p], [x, u, ca.DM(p)])[0]
            r = r - data.stage("yref", i)
            obj += 0.5 * ca.dot(r, ca.mtimes(ca.DM(data.weight_matrix(i)), r))
        if not st.terminal:
            nxt = ca.substitute([m.dynamics], [m.x, m.u, m.p], [x, u, ca.DM(p)])[0]
            g_parts.append(nxt - var[i + 1][0])
            lbg.append(np.zeros(nxt.numel()))
            ubg.append(np.zeros(nxt.numel()))
        k = 0
        slack_cols = {c.name: m.slack_layout.slice(c.name) for c in m.constraints
                      if c.slack is not None}
        for kind, c in _stage_blocks(st):
            lo, up = _bounds(data, st, kind, c)
            e = ca.substitute([c.expr], [m.x, m.u, m.p], [x, u, ca.DM(p)])[0]
            if c.slack is None:
                g_parts.append(e)
                lbg.append(lo)
                ubg.append(up)
                continue
            n = c.dim
            sl, su = s_l[k:k + n], s_u[k:k + n]
            cols = slack_cols[c.name]
            zl, zu = data.stage("zl", i)[cols], data.stage("zu", i)[cols]
            Zl, Zu = data.stage("Zl", i)[cols], data.stage("Zu", i)[cols]
            obj += ca.dot(zl, sl) + ca.dot(zu, su)
            obj += 0.5 * (ca.dot(Zl * sl, sl) + ca.dot(Zu * su, su))
            g_parts += [e + sl, e - su]
            lbg += [lo, np.full(n, -np.inf)]
            ubg += [np.full(n, np.inf), up]
            k += n
    nlp = {"x": ca.vertcat(*w_parts), "f": obj,
           "g": ca.vertcat(*g_parts) if g_parts else ca.SX(0, 1)}
    opts = {"ipopt.tol": tol, "ipopt.max_iter": max_iter, "ipopt.print_level": print_level,
            "print_time": False, "ipopt.sb": "yes", "ipopt.bound_relax_factor": 0.0}
    solver = ca.nlpsol(f"{problem.name}_ipopt", "ipopt", nlp, opts)
    cat = np.concatenate
    sol = solver(x0=cat(w0), lbx=cat(lbw), ubx=cat(ubw),
                 lbg=cat(lbg) if lbg else np.zeros(0), ubg=cat(ubg) if ubg else np.zeros(0))
    stats = solver.stats()
    w = np.asarray(sol["x"]).reshape(-1)
    xs, us, sls, sus = [], [], [], []
    o = 0
    for st in problem.stages:
        for out, n in ((xs, st.nx), (us, st.nu), (sls, st.ns), (sus, st.ns)):
            out.append(w[o:o + n].copy())
            o += n
    return IpoptResult(xs, us, float(sol["f"]), bool(stats.get("success", False)),
                       str(stats.get("return_status", "")), sls, sus)
