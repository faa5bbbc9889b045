"""The blocks of a stage model: a least-squares residual (:class:`ResidualBlock`), a
constraint block (:class:`ConstraintBlock`, optionally softened by a :class:`SlackSpec`) and
its solver form (:func:`detect_kind`, :data:`KINDS`).

Each block validates itself on construction (names, sizes, bounds, weights) and raises
:class:`~cfmpc.errors.ProblemError` naming the block. Weights, references and bounds are the
stage model's defaults (see :mod:`cfmpc.ocp.model`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from cfmpc.errors import ProblemError

__all__ = ["ResidualBlock", "SlackSpec", "ConstraintBlock", "KINDS", "KIND_FIELDS", "detect_kind",
           "as_column"]


def as_column(expr: Any, what: str) -> ca.SX | ca.MX:
    """A CasADi column vector of ``expr`` (numbers become SX constants, a row is transposed)."""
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
        res = as_column(self.residual, f"cost term '{self.name}'")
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
        ex = as_column(self.expr, what)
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


#: Field names of the four constraint kinds (lower, upper), as the solver data names them.
KIND_FIELDS = {"box_u": ("lbu", "ubu"), "box_x": ("lbx", "ubx"), "linear": ("lg", "ug"),
               "nonlinear": ("lh", "uh")}
