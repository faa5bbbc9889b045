"""Writes a tick into the solver data, term by term, with whole-phase array assignments.

Each phase of the cascade (``wb``, ``transition``, ``srb``, ``terminal``) is a block of gait
rows; for every term its model was built from, the writer puts the term's reference, per-node
weights and per-tick bounds (:mod:`cfmpc.ocp.terms`) into that phase's arrays. State-only
constraints are inactive at the first node, whose state x0 fixes.
"""

from __future__ import annotations

import numpy as np

from cfmpc.ocp.cascade import CascadeModels
from cfmpc.ocp.data import ProblemData
from cfmpc.ocp.model import KIND_FIELDS
from cfmpc.ocp.problem import Problem

__all__ = ["TermWriter"]


class TermWriter:
    """Prepared per phase: gait rows, the model's columns of every term, the terms' writers."""

    def __init__(self, problem: Problem, models: CascadeModels) -> None:
        self.problem = problem
        n_wb, n_srb = models.n_wb, models.n_srb
        rows = {"wb": slice(0, n_wb), "transition": slice(n_wb, n_wb + 1)}
        phase_of = {"wb": "wb", "transition": "wb"}
        if models.srb is not None:
            rows.update(srb=slice(n_wb, n_wb + n_srb), terminal=slice(n_wb + n_srb,
                                                                       n_wb + n_srb + 1))
            phase_of.update(srb="srb", terminal="srb")
        self._plan = []
        for group in problem.group_names:
            _, _, model = problem.group(group)
            costs, cons = models.terms[model.name]
            weights = models.weights[phase_of[model.name]]
            refs, node_w, bounds = [], [], []
            for spec in costs:
                cols = model.y_layout.slice(spec.name)
                if spec.reference is not None:
                    refs.append((cols, spec.reference))
                if spec.node_weight is not None:
                    keys = {w.key: weights.get(w.key) for w in spec.weights}
                    node_w.append((cols, spec.node_weight, keys))
            for spec in cons:
                block = model.constraint(spec.name)
                f_lo, f_up = KIND_FIELDS[block.kind]
                cols = model.kind_layout(block.kind).slice(spec.name)
                if spec.bounds_writer is not None:
                    bounds.append((f_lo, f_up, cols, spec.bounds_writer))
            self._plan.append((group, rows[model.name], refs, node_w, bounds))
        # state-only constraint rows of the first node: inactive (x0 fixes the state)
        first = problem.stages[0].model
        self._first_group = problem.stages[0].group
        self._first_inactive = []
        for kind in ("linear", "nonlinear"):
            lay = first.kind_layout(kind)
            idx = [lay.indices(c.name) for c in first.blocks_of(kind)
                   if c.name in {s.name for s in models.terms[first.name][1] if not s.inputs}]
            if idx:
                self._first_inactive.append((*KIND_FIELDS[kind], np.concatenate(idx)))

    def write(self, data: ProblemData, tick, wb_params: np.ndarray,
              srb_params: np.ndarray | None) -> None:
        """References, weights, bounds and parameters of every phase for ``tick``."""
        arrays = data.arrays
        for group, rows, refs, node_w, bounds in self._plan:
            a = arrays[group]
            a["p"][:] = wb_params if group in ("wb", "transition") else srb_params
            y, w = a["yref"], a["w"]
            for cols, fn in refs:
                y[:, cols] = fn(tick, rows)
            for cols, fn, keys in node_w:
                w[:, cols] = fn(tick, rows, keys)
            for f_lo, f_up, cols, fn in bounds:
                lo, up = fn(tick, rows)
                a[f_lo][:, cols] = lo
                a[f_up][:, cols] = up
        a0 = arrays[self._first_group]
        for f_lo, f_up, idx in self._first_inactive:
            a0[f_lo][0, idx] = -np.inf
            a0[f_up][0, idx] = np.inf
        data.touch("p", "yref", "w", "lbu", "ubu", "lbx", "ubx", "lg", "ug", "lh", "uh")
