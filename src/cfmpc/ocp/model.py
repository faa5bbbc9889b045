"""Stage models: state/input/parameter layouts, discrete dynamics, named cost terms and constraints.

A :class:`StageModel` owns the symbols of one stage (x, u, p as CasADi SX column vectors laid
out by :class:`~cfmpc.ocp.layout.Layout`) and collects, by name,

- the discrete dynamics ``x_next = f(x, u, p)`` (the next stage's state, which may belong to
  another model: a transition such as x_wb(36) -> x_srb(18) with an empty input),
- nonlinear least-squares cost terms ``ResidualBlock(name, residual, weight)``: the stage cost
  is ``0.5 * sum_t (r_t - ref_t)^T W_t (r_t - ref_t)`` (acados' NONLINEAR_LS convention,
  Gauss-Newton Hessian); the stage residual y is the concatenation of the terms, W the block
  diagonal,
- constraint blocks ``ConstraintBlock(name, expr, lower, upper, slack)``:
  ``lower <= expr(x, u, p) <= upper`` (equality when lower == upper; an infinite side is
  open), optionally softened by L1/L2-penalised slacks (:class:`SlackSpec`) so that the solver
  keeps going when a constraint cannot be met (the blocks: :mod:`cfmpc.ocp.blocks`). Each
  block gets the cheapest solver form its expression allows (:func:`detect_kind`): a box on u
  or x (acados idxbu / idxbx), linear rows C(p) x + D(p) u (acados C, D, lg, ug) or nonlinear
  rows (acados h). Bounds always apply to the expression; offsets that depend on p are moved
  into the solver's bounds by the glue.

Weights, references, constraint bounds, box bounds and slack weights given here are DEFAULTS:
the solver can change all of them at run time without recompiling; expressions cannot. The
model's CasADi functions: :mod:`cfmpc.ocp.functions`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

import casadi as ca
import numpy as np

from cfmpc.errors import ProblemError
from cfmpc.ocp.blocks import (
    KINDS,
    ConstraintBlock,
    ResidualBlock,
    SlackSpec,
    as_column,
    detect_kind,
)
from cfmpc.ocp.functions import stage_functions
from cfmpc.ocp.layout import Layout

__all__ = ["StageModel"]


@dataclass
class _Dynamics:
    expr: Any
    target: Layout | None



class StageModel:
    """Symbols and expressions of one kind of stage (e.g. whole-body, transition, terminal).

    ``StageModel(name, x=Layout(...), u=Layout(...), p=Layout(...))`` creates SX symbols
    ``model.x``, ``model.u``, ``model.p`` (or takes ``x_sym``/``u_sym``/``p_sym``) and their
    named blocks ``model.X["q"]``, ``model.U[...]``, ``model.P[...]``. All stages of a phase
    share one model, hence one set of compiled functions; stage-dependent data goes through p.

    forms: "cheapest" gives every constraint block the cheapest solver form its expression
    allows (box on u, box on x, linear, nonlinear; :func:`detect_kind`); "nonlinear" makes
    every block a nonlinear row (the same constraints, for comparison).
    """

    def __init__(
        self,
        name: str,
        x: Layout,
        u: Layout | None = None,
        p: Layout | None = None,
        *,
        x_sym: Any = None,
        u_sym: Any = None,
        p_sym: Any = None,
        forms: Literal["cheapest", "nonlinear"] = "cheapest",
    ) -> None:
        if not isinstance(name, str) or not name.isidentifier():
            raise ProblemError(f"stage model name {name!r} is not an identifier")
        if forms not in ("cheapest", "nonlinear"):
            raise ProblemError(f"model '{name}': forms must be 'cheapest' or 'nonlinear'")
        self.name = name
        self.forms = forms
        layouts = {"x": x, "u": u or Layout(name=f"{name}.u"), "p": p or Layout(name=f"{name}.p")}
        syms = {"x": x_sym, "u": u_sym, "p": p_sym}
        for key, lay in layouts.items():
            if not isinstance(lay, Layout):
                raise ProblemError(
                    f"model '{name}': {key} must be a Layout, got {type(lay).__name__}"
                )
            sym = syms[key]
            if sym is None:
                sym = ca.SX.sym(f"{name}_{key}", lay.size)
            elif not isinstance(sym, ca.SX) or not sym.is_valid_input():
                raise ProblemError(f"model '{name}': {key}_sym must be a purely symbolic SX")
            elif sym.numel() != lay.size:
                raise ProblemError(
                    f"model '{name}': {key}_sym has {sym.numel()} elements, "
                    f"layout '{lay.name}' declares {lay.size}"
                )
            syms[key] = as_column(sym, f"model '{name}' {key}")
        self.x_layout: Layout = layouts["x"]
        self.u_layout: Layout = layouts["u"]
        self.p_layout: Layout = layouts["p"]
        self.x = syms["x"]
        self.u = syms["u"]
        self.p = syms["p"]
        self.X: dict[str, Any] = self.x_layout.split(self.x)
        self.U: dict[str, Any] = self.u_layout.split(self.u)
        self.P: dict[str, Any] = self.p_layout.split(self.p)
        self._dynamics: _Dynamics | None = None
        self._costs: dict[str, ResidualBlock] = {}
        self._constraints: dict[str, ConstraintBlock] = {}

    # ------------------------------------------------------------------ sizes
    @property
    def nx(self) -> int:
        """State size."""
        return self.x_layout.size

    @property
    def nu(self) -> int:
        """Input size (0 for transition and terminal models)."""
        return self.u_layout.size

    # ------------------------------------------------------------------ building
    def set_dynamics(self, x_next: Any, target: Layout | None = None) -> None:
        """Discrete dynamics: ``x_next(x, u, p)`` is the NEXT stage's state.

        target: layout of the next state when it differs from this model's x (a transition);
        checked against the next stage's model when the problem is built.
        """
        expr = as_column(x_next, f"model '{self.name}' dynamics")
        expected = (target or self.x_layout).size
        if expr.numel() != expected:
            raise ProblemError(
                f"model '{self.name}': dynamics has {expr.numel()} elements, target layout "
                f"'{(target or self.x_layout).name}' has {expected}"
            )
        self._dynamics = _Dynamics(expr, target)

    def add_cost(
        self,
        name: str | ResidualBlock,
        residual: Any = None,
        weight: Any = 1.0,
        reference: Any = 0.0,
        size: int | None = None,
    ) -> ResidualBlock:
        """Add a cost term (or a ready :class:`ResidualBlock`); names are unique per model."""
        term = (
            name
            if isinstance(name, ResidualBlock)
            else ResidualBlock(name, residual, weight, reference, size)
        )
        if term.name in self._costs:
            raise ProblemError(f"model '{self.name}': cost term '{term.name}' added twice")
        self._costs[term.name] = term
        return term

    def add_constraint(
        self,
        name: str,
        expr: Any,
        lower: Any = -np.inf,
        upper: Any = 0.0,
        slack: SlackSpec | None = None,
        size: int | None = None,
    ) -> ConstraintBlock:
        """Add ``lower <= expr(x, u, p) <= upper`` in its cheapest solver form (``forms``).

        A box block may not bound an element that another box block bounds already (it is
        then made a linear block). Bounds are defaults; the solver data can change them.
        """
        if name in self._constraints:
            raise ProblemError(f"model '{self.name}': constraint block '{name}' added twice")
        block = ConstraintBlock(name, expr, lower, upper, slack, size)
        self._check_symbols(block.expr, f"constraint block '{name}'")
        kind, elements = ("nonlinear", None)
        if self.forms == "cheapest":
            kind, elements = detect_kind(block.expr, self.x, self.u)
            if kind in ("box_x", "box_u"):
                taken = np.concatenate(
                    [c.elements for c in self._constraints.values() if c.kind == kind]
                    + [np.zeros(0, dtype=int)]
                )
                if np.intersect1d(taken, elements).size:
                    kind, elements = "linear", None
        block = dataclasses.replace(block, kind=kind, elements=elements)
        self._constraints[name] = block
        return block

    def add_bounds(self, var: Literal["x", "u"], block: str, lower: Any, upper: Any,
                   slack: SlackSpec | None = None) -> ConstraintBlock:
        """Box ``lower <= var[block] <= upper``: a constraint block named ``<var>_<block>``."""
        if var not in ("x", "u"):
            raise ProblemError(f"model '{self.name}': bounds apply to 'x' or 'u', got {var!r}")
        blocks = self.X if var == "x" else self.U
        if block not in blocks:
            lay = self.x_layout if var == "x" else self.u_layout
            raise ProblemError(
                f"model '{self.name}': layout '{lay.name}' has no block '{block}' "
                f"(blocks: {list(lay)})"
            )
        return self.add_constraint(f"{var}_{block}", blocks[block], lower, upper, slack)

    def _check_symbols(self, expr: Any, what: str) -> None:
        own = ca.vertcat(self.x, self.u, self.p)
        free = [v for v in ca.symvar(expr) if not ca.depends_on(own, v)]
        if free:
            raise ProblemError(
                f"model '{self.name}': {what} depends on symbols that are not this model's x, "
                f"u or p ({', '.join(v.name() for v in free[:3])})"
            )

    # ------------------------------------------------------------------ views
    @property
    def dynamics(self) -> Any:
        """The next-state expression, or None (terminal model)."""
        return None if self._dynamics is None else self._dynamics.expr

    @property
    def dynamics_target(self) -> Layout | None:
        """Declared layout of the next state (None: this model's x layout)."""
        return None if self._dynamics is None else self._dynamics.target

    @property
    def cost_terms(self) -> tuple[ResidualBlock, ...]:
        """Cost terms in insertion order."""
        return tuple(self._costs.values())

    @property
    def constraints(self) -> tuple[ConstraintBlock, ...]:
        """Constraint blocks in insertion order."""
        return tuple(self._constraints.values())

    def constraint(self, name: str) -> ConstraintBlock:
        """One constraint block by name."""
        try:
            return self._constraints[name]
        except KeyError:
            raise ProblemError(
                f"model '{self.name}' has no constraint block '{name}' "
                f"(blocks: {list(self._constraints)})"
            ) from None

    def blocks_of(self, kind: str) -> tuple[ConstraintBlock, ...]:
        """Constraint blocks of one kind, in insertion order."""
        return tuple(c for c in self._constraints.values() if c.kind == kind)

    @property
    def y_layout(self) -> Layout:
        """Layout of the stacked cost residual y (one block per cost term)."""
        return Layout([(t.name, t.dim) for t in self._costs.values()], name=f"{self.name}.y")

    def kind_layout(self, kind: str) -> Layout:
        """Layout of the rows of one constraint kind (one block per constraint block)."""
        return Layout([(c.name, c.dim) for c in self.blocks_of(kind)], name=f"{self.name}.{kind}")

    @property
    def h_layout(self) -> Layout:
        """Layout of the nonlinear rows h."""
        return self.kind_layout("nonlinear")

    @property
    def g_layout(self) -> Layout:
        """Layout of the linear rows g."""
        return self.kind_layout("linear")

    def box_elements(self, var: Literal["x", "u"]) -> np.ndarray:
        """The bounded elements of x (or u), in the order of the box blocks."""
        blocks = self.blocks_of("box_x" if var == "x" else "box_u")
        return np.concatenate([c.elements for c in blocks] + [np.zeros(0, dtype=int)]).astype(
            int
        )

    @property
    def slack_layout(self) -> Layout:
        """Layout of the slacks, in acados' order: softened u boxes, x boxes, linear rows,
        nonlinear rows (one block per softened constraint block)."""
        items = [(c.name, c.dim) for kind in KINDS for c in self.blocks_of(kind)
                 if c.slack is not None]
        return Layout(items, name=f"{self.name}.s")

    def y_expr(self) -> Any:
        """Stacked residual expression."""
        return (
            ca.vertcat(*[t.residual for t in self._costs.values()])
            if self._costs
            else self._empty()
        )

    def kind_expr(self, kind: str) -> Any:
        """Stacked expression of the rows of one constraint kind."""
        blocks = self.blocks_of(kind)
        return ca.vertcat(*[c.expr for c in blocks]) if blocks else self._empty()

    def _empty(self) -> Any:
        return ca.SX(0, 1)

    def default_weight(self) -> np.ndarray:
        """Block-diagonal default W (ny x ny)."""
        ny = self.y_layout.size
        w = np.zeros((ny, ny))
        for t in self._costs.values():
            sl = self.y_layout.slice(t.name)
            w[sl, sl] = t.weight_matrix()
        return w

    def default_yref(self) -> np.ndarray:
        """Stacked default references."""
        return (
            np.concatenate([t.reference for t in self._costs.values()])
            if self._costs
            else np.zeros(0)
        )

    def default_bounds(self, kind: str) -> tuple[np.ndarray, np.ndarray]:
        """Stacked default (lower, upper) of the blocks of one kind (on their expressions)."""
        blocks = self.blocks_of(kind)
        if not blocks:
            return np.zeros(0), np.zeros(0)
        return (np.concatenate([c.lower for c in blocks]),
                np.concatenate([c.upper for c in blocks]))

    def default_slack_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """(l1, l2) of the slacks in :attr:`slack_layout` order."""
        l1s, l2s = [np.zeros(0)], [np.zeros(0)]
        for kind in KINDS:
            for c in self.blocks_of(kind):
                if c.slack is not None:
                    l1, l2 = c.slack.weights(c.dim, f"model '{self.name}' constraint '{c.name}'")
                    l1s.append(l1)
                    l2s.append(l2)
        return np.concatenate(l1s), np.concatenate(l2s)

    def soft_rows(self, kind: str) -> np.ndarray:
        """Row indices (within the kind's rows) of the softened rows of one kind."""
        lay = self.kind_layout(kind)
        parts = [lay.indices(c.name) for c in self.blocks_of(kind) if c.slack is not None]
        return np.concatenate(parts + [np.zeros(0, dtype=int)]).astype(int)

    # ------------------------------------------------------------------ functions
    def functions(self, prefix: str = "", cost_form: str = "nls") -> dict[str, ca.Function]:
        """CasADi functions in acados' calling convention:
        :func:`cfmpc.ocp.functions.stage_functions`."""
        return stage_functions(self, prefix, cost_form)

    # defined last: inside the class body the name would shadow numpy in default arguments
    @property
    def np(self) -> int:  # noqa: F811
        """Parameter size."""
        return self.p_layout.size

    def __repr__(self) -> str:
        sizes = ", ".join(f"n{k}={self.kind_layout(k).size}" for k in KINDS)
        return (
            f"StageModel({self.name}: nx={self.nx}, nu={self.nu}, np={self.np}, "
            f"ny={self.y_layout.size}, {sizes})"
        )
