"""Stage models: state/input/parameter layouts, discrete dynamics, named cost terms and constraints.

A :class:`StageModel` owns the symbols of one stage (x, u, p as CasADi SX column vectors laid
out by :class:`~cfmpc.ocp.layout.Layout`) and collects, by name,

- the discrete dynamics ``x_next = f(x, u, p)`` (the next stage's state, which may belong to
  another model: a transition such as x_wb(36) -> x_srb(18) with an empty input),
- nonlinear least-squares cost terms ``ResidualBlock(name, residual, weight)``: the stage cost is
  ``0.5 * sum_t (r_t - ref_t)^T W_t (r_t - ref_t)`` (acados' NONLINEAR_LS convention, Gauss-Newton
  Hessian); the stage residual y is the concatenation of the terms, W the block diagonal,
- constraint blocks ``ConstraintBlock(name, expr, lower, upper, slack)``:
  ``lower <= expr(x, u, p) <= upper`` (equality when lower == upper; an infinite side is
  open), optionally softened by L1/L2-penalised slacks (:class:`SlackSpec`) so that the solver
  keeps going when a constraint cannot be met. Each block gets the cheapest solver form its
  expression allows (:func:`detect_kind`): a box on u or x (acados idxbu / idxbx), linear rows
  C(p) x + D(p) u (acados C, D, lg, ug) or nonlinear rows (acados h). Bounds always apply to
  the expression; offsets that depend on p are moved into the solver's bounds by the glue.

Weights, references, constraint bounds, box bounds and slack weights given here are DEFAULTS:
the solver can change all of them at run time without recompiling; expressions cannot.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

import casadi as ca
import numpy as np

from cfmpc.errors import ProblemError
from cfmpc.ocp.layout import Layout

__all__ = ["ResidualBlock", "SlackSpec", "ConstraintBlock", "KINDS", "KIND_FIELDS", "StageModel",
           "detect_kind"]


def _as_column(expr: Any, what: str) -> ca.SX | ca.MX:
    if isinstance(expr, (int, float, np.ndarray, list, tuple, ca.DM)):
        expr = ca.SX(ca.DM(expr))
    if not isinstance(expr, (ca.SX, ca.MX)):
        raise ProblemError(f"{what}: expected a CasADi SX/MX expression, got {type(expr).__name__}")
    if expr.numel() == 0:
        return ca.SX(0, 1) if isinstance(expr, ca.SX) else ca.MX(0, 1)
    if expr.shape[1] != 1:
        if expr.shape[0] == 1:
            return expr.T
        raise ProblemError(
            f"{what}: expected a vector, got a {expr.shape[0]}x{expr.shape[1]} matrix"
        )
    return expr


def _vector(value: Any, n: int, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.size == 1:
        return np.full(n, float(arr[0]))
    if arr.size != n:
        raise ProblemError(f"{what}: expected a scalar or {n} values, got {arr.size}")
    return arr.copy()


@dataclass(frozen=True)
class ResidualBlock:
    """One named block of a stage's stacked least-squares residual y: a cost term as the stage
    model compiles it.

    residual: CasADi column expression of the model's x, u, p.
    weight: default weight W_t: a scalar, a vector (the diagonal, one per residual element) or a
        full symmetric PSD matrix. reference: default ref_t (scalar or vector).
    size: optional declared residual size; checked against the expression at build time.
    """

    name: str
    residual: Any
    weight: Any = 1.0
    reference: Any = 0.0
    size: int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ProblemError(f"cost term name {self.name!r} is not an identifier")
        res = _as_column(self.residual, f"cost term '{self.name}'")
        object.__setattr__(self, "residual", res)
        n = int(res.numel())
        if self.size is not None and self.size != n:
            raise ProblemError(
                f"cost term '{self.name}': declared size {self.size}, residual has {n} elements"
            )
        self.weight_matrix()  # validates
        object.__setattr__(
            self, "reference", _vector(self.reference, n, f"cost term '{self.name}' reference")
        )

    @property
    def dim(self) -> int:
        """Number of residual elements."""
        return int(self.residual.numel())

    def weight_matrix(self) -> np.ndarray:
        """The default weight as a (dim, dim) matrix."""
        n = self.dim
        w = np.asarray(self.weight, dtype=float)
        if w.ndim == 2:
            if w.shape != (n, n):
                raise ProblemError(
                    f"cost term '{self.name}': weight matrix must be {n}x{n}, got {w.shape}"
                )
            if not np.allclose(w, w.T):
                raise ProblemError(f"cost term '{self.name}': weight matrix is not symmetric")
            mat = w.copy()
        else:
            mat = np.diag(_vector(w, n, f"cost term '{self.name}' weight"))
        if not np.all(np.isfinite(mat)):
            raise ProblemError(f"cost term '{self.name}': weight has non-finite entries")
        if n and np.linalg.eigvalsh(mat).min() < -1e-12 * max(1.0, np.abs(mat).max()):
            raise ProblemError(f"cost term '{self.name}': weight is not positive semidefinite")
        return mat


@dataclass(frozen=True)
class SlackSpec:
    """Soft-constraint penalty of a constraint block: ``l1 * s + 0.5 * l2 * s^2`` per slack s >= 0.

    l1, l2: scalars or one value per row (>= 0, at least one > 0 everywhere). The same weights
    apply to the lower and the upper side.
    """

    l1: Any = 0.0
    l2: Any = 0.0

    def weights(self, n: int, what: str) -> tuple[np.ndarray, np.ndarray]:
        """(l1, l2) as vectors of length n, validated."""
        l1 = _vector(self.l1, n, f"{what} slack l1")
        l2 = _vector(self.l2, n, f"{what} slack l2")
        if not (np.all(np.isfinite(l1)) and np.all(np.isfinite(l2))):
            raise ProblemError(f"{what}: slack weights must be finite")
        if np.any(l1 < 0) or np.any(l2 < 0):
            raise ProblemError(f"{what}: slack weights must be >= 0")
        if np.any((l1 == 0) & (l2 == 0)):
            raise ProblemError(f"{what}: every slacked row needs l1 > 0 or l2 > 0")
        return l1, l2


#: Solver forms of a constraint block, cheapest first (see :meth:`StageModel.add_constraint`).
KINDS = ("box_u", "box_x", "linear", "nonlinear")


@dataclass(frozen=True)
class ConstraintBlock:
    """A named block of constraints ``lower <= expr(x, u, p) <= upper``.

    lower/upper: scalars or one value per row; +-inf marks an open side; both sides infinite is
    allowed (the row is inactive until the bounds are set at run time); lower == upper makes an
    equality. slack: None (hard) or a :class:`SlackSpec`. size: optional declared number of
    rows, checked against the expression. kind and elements are filled in by
    :meth:`StageModel.add_constraint` (the solver form, and for boxes the x / u elements).
    """

    name: str
    expr: Any
    lower: Any = -np.inf
    upper: Any = 0.0
    slack: SlackSpec | None = None
    size: int | None = None
    kind: str = "nonlinear"
    elements: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ProblemError(f"constraint block name {self.name!r} is not an identifier")
        what = f"constraint block '{self.name}'"
        ex = _as_column(self.expr, what)
        object.__setattr__(self, "expr", ex)
        n = int(ex.numel())
        if self.size is not None and self.size != n:
            raise ProblemError(f"{what}: declared size {self.size}, expression has {n} rows")
        lo = _vector(self.lower, n, f"{what} lower")
        up = _vector(self.upper, n, f"{what} upper")
        if np.any(np.isnan(lo)) or np.any(np.isnan(up)):
            raise ProblemError(f"{what}: bounds contain NaN")
        if np.any(lo > up):
            raise ProblemError(f"{what}: lower > upper at rows {np.flatnonzero(lo > up).tolist()}")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", up)
        if self.kind not in KINDS:
            raise ProblemError(f"{what}: kind must be one of {KINDS}, got {self.kind!r}")
        if self.slack is not None:
            if not isinstance(self.slack, SlackSpec):
                raise ProblemError(f"{what}: slack must be a SlackSpec or None")
            self.slack.weights(n, what)

    @property
    def dim(self) -> int:
        """Number of rows."""
        return int(self.expr.numel())


def detect_kind(expr: Any, x: Any, u: Any) -> tuple[str, np.ndarray | None]:
    """The cheapest acados form of ``lower <= expr(x, u, p) <= upper`` and, for boxes, the
    bounded x or u elements.

    box_x / box_u: every row is one element of x (or of u) with coefficient 1 plus an offset
    that may depend on p (the glue moves the offset into the bounds); linear: expr = C(p) x +
    D(p) u + g0(p); nonlinear otherwise.
    """
    ux = ca.vertcat(u, x)
    if expr.numel() == 0:
        return "linear", None
    jac = ca.jacobian(expr, ux)
    if ca.depends_on(jac, ux):
        return "nonlinear", None
    nu = int(u.numel())
    if jac.is_constant():
        dense = np.array(ca.DM(jac))
        rows_ok = np.all(np.count_nonzero(dense, axis=1) == 1) and np.all(
            dense[dense != 0] == 1.0
        )
        if rows_ok:
            cols = np.argmax(dense != 0, axis=1)
            if np.unique(cols).size == cols.size:
                if np.all(cols < nu):
                    return "box_u", cols.astype(int)
                if np.all(cols >= nu):
                    return "box_x", (cols - nu).astype(int)
    return "linear", None


@dataclass
class _Dynamics:
    expr: Any
    target: Layout | None


#: Field names of the four constraint kinds (lower, upper), as the solver data names them.
KIND_FIELDS = {"box_u": ("lbu", "ubu"), "box_x": ("lbx", "ubx"), "linear": ("lg", "ug"),
               "nonlinear": ("lh", "uh")}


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
            syms[key] = _as_column(sym, f"model '{name}' {key}")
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
        expr = _as_column(x_next, f"model '{self.name}' dynamics")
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
        """CasADi functions in acados' calling convention (p is the last input, z is empty).

        dyn_fun (x,u,p)->phi; dyn_fun_jac (x,u,p)->(phi, (dphi/d[u;x])^T);
        y_fun (x,u,z,p)->y; y_fun_jac (x,u,z,p)->(y, (dy/d[u;x])^T, dy/dz);
        h_fun (x,u,z,p)->h; h_fun_jac (x,u,z,p)->(h, (dh/d[u;x])^T, (dh/dz)^T) (nonlinear rows);
        bnd_fun (p)->(bx0, bu0, g0, C, D): the offsets of the x / u box expressions and of the
        linear rows at x = 0, u = 0, and the linear rows' dense C (ng x nx), D (ng x nu).
        dyn_* are omitted without dynamics (terminal), h_* without nonlinear rows; y_* and
        bnd_fun always exist.

        cost_form "external" (acados' EXTERNAL cost; the same cost, gradient and Gauss-Newton
        Hessian as "nls", the Hessian J^T diag(w) J built with J's sparsity): every function
        but bnd_fun takes pe = [p; yref; w] (np + 2 ny) in place of p, and the y_* slots hold
        y_fun (x,u,z,pe)->f = 0.5 sum w (y - yref)^2 and y_fun_jac (x,u,z,pe)->(f,
        df/d[u;x], J^T diag(w) J, d2f/dz2, d2f/dz d[u;x]), acados' ext_cost_fun and
        ext_cost_fun_jac_hess. The Hessian output is its lower triangle only (acados zeroes
        the rest): HPIPM and both projections read the lower triangle of the QP's Hessian
        blocks (acados' PROJECT mirrors it first), and the upper one was ~30 % of the WB
        cost function's code.
        """
        if cost_form not in ("nls", "external"):
            raise ProblemError(f"model '{self.name}': cost_form must be 'nls' or 'external', "
                               f"got {cost_form!r}")
        x, u, p = self.x, self.u, self.p
        z = self._empty()
        ux = ca.vertcat(u, x)
        name = prefix + self.name
        out: dict[str, ca.Function] = {}
        ny = self.y_layout.size
        if cost_form == "external":
            pe = ca.SX.sym("pe", self.np + 2 * ny)
            p_of_pe = pe[: self.np]
        else:
            pe = p

        def make(kind: str, inputs: list, names: list[str], outputs: list, onames: list[str]):
            fname = f"{name}_{kind}"
            try:
                out[kind] = ca.Function(fname, inputs, outputs, names, onames)
            except RuntimeError as exc:
                msg = str(exc).splitlines()[-1] if str(exc) else repr(exc)
                raise ProblemError(
                    f"model '{self.name}': cannot build {kind} ({msg}); expressions may only "
                    "depend on this model's x, u and p"
                ) from None

        def in_pe(exprs: list) -> list:
            """The expressions of p rewritten in pe (external cost form)."""
            if pe is p:
                return exprs
            return ca.substitute(exprs, [p], [p_of_pe])

        if self._dynamics is not None:
            phi = self._dynamics.expr
            jac_t = ca.jacobian(phi, ux).T
            phi, jac_t = in_pe([phi, jac_t])
            make("dyn_fun", [x, u, pe], ["x", "u", "p"], [phi], ["phi"])
            make("dyn_fun_jac", [x, u, pe], ["x", "u", "p"], [phi, jac_t], ["phi", "jac_ux_t"])
        # always present: acados' cost modules evaluate them even for ny = 0
        y = self.y_expr()
        if cost_form == "nls":
            make("y_fun", [x, u, z, p], ["x", "u", "z", "p"], [y], ["y"])
            make(
                "y_fun_jac",
                [x, u, z, p],
                ["x", "u", "z", "p"],
                [y, ca.jacobian(y, ux).T, ca.jacobian(y, z)],
                ["y", "jac_ux_t", "jac_z"],
            )
        else:
            jac = ca.jacobian(y, ux)
            y, jac = in_pe([y, jac])
            yref, w = pe[self.np:self.np + ny], pe[self.np + ny:]
            r = y - yref
            f = 0.5 * ca.sum1(w * r * r) if ny else ca.SX(1, 1)
            grad = ca.mtimes(jac.T, w * r) if ny else ca.SX(ux.numel(), 1)
            # J^T diag(w) J, with the sparsity of J (rows scaled, then one sparse product);
            # its lower triangle (the docstring)
            hess = (ca.tril(ca.mtimes(jac.T, ca.mtimes(ca.diag(w), jac))) if ny
                    else ca.SX(ux.numel(), ux.numel()))
            make("y_fun", [x, u, z, pe], ["x", "u", "z", "p"], [f], ["f"])
            make(
                "y_fun_jac",
                [x, u, z, pe],
                ["x", "u", "z", "p"],
                [f, grad, hess, ca.SX(0, 0), ca.SX(0, ux.numel())],
                ["f", "grad_ux", "hess_ux", "hess_z", "hess_z_ux"],
            )
        if self.blocks_of("nonlinear"):
            h = self.kind_expr("nonlinear")
            h, h_jac_t = in_pe([h, ca.jacobian(h, ux).T])
            make("h_fun", [x, u, z, pe], ["x", "u", "z", "p"], [h], ["h"])
            make(
                "h_fun_jac",
                [x, u, z, pe],
                ["x", "u", "z", "p"],
                [h, h_jac_t, ca.jacobian(h, z).T],
                ["h", "jac_ux_t", "jac_z_t"],
            )
        def at_zero(e: Any) -> Any:
            if not e.numel():
                return e
            return ca.substitute([e], [x, u], [ca.SX.zeros(x.shape), ca.SX.zeros(u.shape)])[0]

        g = self.kind_expr("linear")
        outs = [ca.densify(e) for e in (at_zero(self.kind_expr("box_x")),
                                          at_zero(self.kind_expr("box_u")), at_zero(g),
                                          ca.jacobian(g, x), ca.jacobian(g, u))]
        make("bnd_fun", [p], ["p"], outs, ["bx0", "bu0", "g0", "C", "D"])
        return out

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
