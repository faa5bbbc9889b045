"""Writes a tick into the solver data: every term's writer compiled into one function.

Each phase of the cascade (``wb``, ``transition``, ``srb``, ``terminal``) is a block of gait
rows; for every term its model was built from, the term's reference, per-node weight and
per-tick bound writers (:mod:`cfmpc.ocp.terms`, CasADi expressions of the tick's fields,
:data:`~cfmpc.ocp.terms.base.TICK_FIELDS`) fill their columns of that phase's arrays. The
function outputs whole arrays (the model's defaults in the columns no term writes) and every
node's parameters (the phase's linearization with the node's contact), straight into the data's
buffers: one C call per tick. State-only constraints are inactive at the first node, whose state
x0 fixes.

The controller's path is bound (:meth:`TermWriter.bind`): the reference function and the
linearization write into this function's input buffers, its outputs are the data's arrays, and
:meth:`TermWriter.write_bound` runs it with no copy. :meth:`TermWriter.write` takes a tick
object and copies it in (tests, tools).
"""

from __future__ import annotations

import os
from types import SimpleNamespace

import casadi as ca
import numpy as np

from cfmpc.errors import SolverError
from cfmpc.ocp.blocks import KIND_FIELDS
from cfmpc.ocp.cascade import CascadeModels
from cfmpc.ocp.data import ProblemData
from cfmpc.ocp.problem import Problem
from cfmpc.ocp.terms.base import TICK_FIELDS, tick_field_shape
from cfmpc.solver.compiled import CompiledFunction, sx_array, sx_flat
from cfmpc.solver.program import Call, Copy

__all__ = ["TermWriter"]


_INF = np.inf


def _rows_of(default: np.ndarray, n: int) -> ca.SX:
    return ca.SX(ca.repmat(ca.DM(np.asarray(default, float).reshape(1, -1)), n, 1))


class TermWriter:
    """The compiled writer of one problem: per phase, the arrays its terms write."""

    def __init__(self, problem: Problem, models: CascadeModels, *, open_cone_floor: bool = False,
                 cache_dir: str | os.PathLike[str] | None = None) -> None:
        """open_cone_floor: write the wrench cone's lower side (never active) open, -inf,
        instead of the geometry's finite floor: for a solver that masks open sides
        (``solver.mask_open_bounds``), which then leaves those rows out of the QP."""
        self.problem = problem
        n_wb, n_srb = models.n_wb, models.n_srb
        rows = {"wb": slice(0, n_wb), "transition": slice(n_wb, n_wb + 1)}
        phase_of = {"wb": "wb", "transition": "wb"}
        if models.srb is not None:
            rows.update(srb=slice(n_wb, n_wb + n_srb), terminal=slice(n_wb + n_srb,
                                                                       n_wb + n_srb + 1))
            phase_of.update(srb="srb", terminal="srb")
        #: the gait rows (of the tick's arrays) of each model's stages
        self.gait_rows: dict[str, slice] = rows
        dq_joints = models.wb.x_layout.slice("dq_joints")
        n1, rows_wb, nj = n_wb + n_srb + 1, n_wb + 1, dq_joints.stop - dq_joints.start
        syms, in_shapes, tick = [], [], SimpleNamespace()
        for name in TICK_FIELDS:
            shape = tick_field_shape(name, n1, rows_wb, nj)
            sym, mat = sx_array(name, shape)
            syms.append(sym)
            in_shapes.append(shape)
            setattr(tick, name, mat)
        tick.cone_floor = -np.inf if open_cone_floor else models.geometry.cone_floor
        self._inputs = tuple(TICK_FIELDS)
        self._outputs: list[tuple[str, str]] = []
        # state-only constraint rows of the first node: inactive (x0 fixes the state)
        first = problem.stages[0].model
        self._first_group = problem.stages[0].group
        first_inactive = []
        for kind in ("linear", "nonlinear"):
            lay = first.kind_layout(kind)
            idx = [lay.indices(c.name) for c in first.blocks_of(kind)
                   if c.name in {s.name for s in models.terms[first.name][1] if not s.inputs}]
            if idx:
                first_inactive.append((*KIND_FIELDS[kind], np.concatenate(idx)))
        exprs, out_shapes = [], []
        # per group: its phase's linearization, its gait rows, the columns of its contact
        self._p_groups: list[tuple[str, str, slice, slice]] = []
        for group in problem.group_names:
            _, n, model = problem.group(group)
            self._p_groups.append((group, phase_of[model.name], rows[model.name],
                                   model.p_layout.slice("contact")))
            costs, cons = models.terms[model.name]
            weights = models.weights[phase_of[model.name]]
            r = rows[model.name]
            full: dict[str, ca.SX] = {}
            for spec in costs:
                cols = model.y_layout.slice(spec.name)
                if spec.reference is not None:
                    full.setdefault("yref", _rows_of(model.default_yref(), n))
                    full["yref"][:, cols] = spec.reference(tick, r)
                if spec.node_weight is not None:
                    full.setdefault("w", _rows_of(np.diag(model.default_weight()), n))
                    keys = {w.key: weights.get(w.key) for w in spec.weights}
                    full["w"][:, cols] = spec.node_weight(tick, r, keys)
            for spec in cons:
                if spec.bounds_writer is None:
                    continue
                block = model.constraint(spec.name)
                cols = model.kind_layout(block.kind).slice(spec.name)
                lo, up = spec.bounds_writer(tick, r)
                for f, default, value in zip(KIND_FIELDS[block.kind],
                                             model.default_bounds(block.kind), (lo, up),
                                             strict=True):
                    full.setdefault(f, _rows_of(default, n))
                    full[f][:, cols] = value
            if group == self._first_group:
                for f_lo, f_up, idx in first_inactive:
                    for f, side in ((f_lo, -_INF), (f_up, _INF)):
                        if f in full:
                            full[f][0, idx.tolist()] = side
            for f, expr in full.items():
                self._outputs.append((group, f))
                exprs.append(sx_flat(expr))
                out_shapes.append(expr.shape)
        fn = ca.Function(f"cfmpc_write_{problem.name}", syms, exprs,
                         list(self._inputs), [f"{g}_{f}" for g, f in self._outputs],
                         {"cse": True})
        self._fn = CompiledFunction(fn, in_shapes, out_shapes, cache_dir)
        # the first node's inactive rows of fields the function does not write: set by
        # _finish (nothing else writes them)
        written = {f for g, f in self._outputs if g == self._first_group}
        self._first_inactive = [(lo, up, idx) for lo, up, idx in first_inactive
                                if lo not in written or up not in written]
        self._touched = tuple(sorted({"p", *(f for _, f in self._outputs),
                                      *(f for lo_up in self._first_inactive for f in lo_up[:2])}))
        self._bound_data: ProblemData | None = None

    def write(self, data: ProblemData, tick, wb_params: np.ndarray,
              srb_params: np.ndarray | None) -> None:
        """References, weights, bounds and parameters of every phase for ``tick`` (an object
        with the fields of TICK_FIELDS as arrays, e.g. a controller Tick): every node gets
        the phase's parameters (wb_params, srb_params: Linearization.update) with its own
        contact (tick.contact)."""
        arrays = data.arrays
        self._fn.call_into([getattr(tick, name) for name in self._inputs],
                           [arrays[g][f] for g, f in self._outputs])
        pars = {"wb": wb_params, "srb": srb_params}
        for group, phase, rows, cols in self._p_groups:
            p = arrays[group]["p"]
            p[:] = pars[phase]
            p[:, cols] = tick.contact[rows]
        self._finish(data)

    def bind(self, data: ProblemData) -> dict[str, np.ndarray]:
        """Binds ``data``'s arrays as the outputs of :meth:`write_bound`; returns the input
        buffers by name (the fields of TICK_FIELDS, and ``wb_params`` / ``srb_params``: the
        phases' linearizations) for the producers to fill in place."""
        self._fn.bind([data.arrays[g][f] for g, f in self._outputs])
        fields = dict(zip(self._inputs, self._fn.inputs, strict=True))
        # p has one flat buffer, the groups' rows in group order (ProblemData): each phase's
        # groups are consecutive, so one (nodes, np) view per phase; its gait rows are
        # consecutive too
        flat = data.flat("p")
        start = dict(zip(self.problem.group_names, np.cumsum(
            [0] + [data.arrays[g]["p"].size for g in self.problem.group_names]).tolist(),
            strict=False))
        self._p_phases = []
        for phase in dict.fromkeys(ph for _, ph, _, _ in self._p_groups):
            groups = [(g, r, c) for g, ph, r, c in self._p_groups if ph == phase]
            names = [g for g, _, _ in groups]
            np_ = data.arrays[names[0]]["p"].shape[1]
            stop = start[names[-1]] + data.arrays[names[-1]]["p"].size
            consecutive = all(
                start[b] == start[a] + data.arrays[a]["p"].size and rb.start == ra.stop
                and data.arrays[b]["p"].shape[1] == np_
                for (a, ra, _), (b, rb, _) in zip(groups, groups[1:], strict=False))
            rows = slice(groups[0][1].start, groups[-1][1].stop)
            if not consecutive or stop - start[names[0]] != (rows.stop - rows.start) * np_:
                raise SolverError(f"term writer of '{self.problem.name}': the {phase} phase's "
                                  "parameters are not one block of consecutive nodes")
            view = flat[start[names[0]]:stop].reshape(-1, np_)
            fields[f"{phase}_params"] = np.zeros(np_)
            self._p_phases.append((view, fields[f"{phase}_params"], groups[0][2],
                                   fields["contact"][rows]))
        self._bound_data = data
        return fields

    def write_bound(self) -> None:
        """:meth:`write` from the bound input buffers into the bound data."""
        data = self._bound_data
        if data is None:
            raise SolverError(f"term writer of '{self.problem.name}': write_bound before bind")
        self._fn.run_bound()
        for view, params, cols, contact in self._p_phases:
            view[:] = params
            view[:, cols] = contact
        self._finish(data)

    def program_steps(self) -> tuple[list[Call | Copy], tuple[str, ...]]:
        """:meth:`write_bound` as tick program steps (cfmpc.solver.program), and the data
        fields it changes (for the program to send). The first node's constant inactive rows
        are written now (nothing else writes them)."""
        data = self._bound_data
        if data is None:
            raise SolverError(f"term writer of '{self.problem.name}': program_steps before "
                              "bind")
        steps: list[Call | Copy] = [Call(self._fn, "writer")]
        for view, params, cols, contact in self._p_phases:
            if not isinstance(cols, slice) or cols.step not in (None, 1):
                raise SolverError(f"term writer of '{self.problem.name}': the contact columns "
                                  "of a phase's parameters are not one block")
            steps += [Copy(view, params), Copy(view[:, cols], contact)]
        self._write_first_inactive(data)
        return steps, self._touched

    def _write_first_inactive(self, data: ProblemData) -> None:
        a0 = data.arrays[self._first_group]
        for f_lo, f_up, idx in self._first_inactive:
            a0[f_lo][0, idx] = -np.inf
            a0[f_up][0, idx] = np.inf

    def _finish(self, data: ProblemData) -> None:
        self._write_first_inactive(data)
        data.touch(*self._touched)
