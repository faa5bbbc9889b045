"""The outcome of one solve of :class:`cfmpc.solver.Solver`: status names, wall times, the
per-stage arrays and the per-iteration statistics' columns."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["ITER_COLUMNS", "STATUS_NAMES", "SolveResult", "StageArrays", "Timing"]

STATUS_NAMES = {
    0: "SUCCESS",
    1: "NAN_DETECTED",
    2: "MAXITER",
    3: "MINSTEP",
    4: "QP_FAILURE",
    5: "READY",
    -3: "BOUNDS_INCONSISTENT",
    -4: "BND_FUN_FAILED",
    -6: "INIT_VAR_BYPASSED",
}
#: Columns of SolveResult.iterations (the glue's per-iteration statistics).
ITER_COLUMNS = ("res_stat", "res_eq", "res_ineq", "res_comp", "qp_status", "qp_iter", "lm",
                "qp_tol", "qp_warm_start", "reg_lifted")


@dataclass(frozen=True)
class Timing:
    """Wall times of one solve in seconds.

    acados: acados' time_tot summed over its calls; lin / qp / reg: its linearisation, QP
    (incl. condensing) and regularisation parts; qp_solver: the HPIPM call alone; glue: C glue
    time beyond acados' time_tot (stdout redirect, cost evaluation, driving); python: Python
    time beyond the glue call (flushing changed data, reading the solution); total: the whole
    ``solve()`` call.
    """

    total: float
    acados: float
    lin: float
    qp: float
    qp_solver: float
    reg: float
    glue: float
    python: float


class StageArrays(Sequence[np.ndarray]):
    """The per-stage arrays of a concatenated one: views of it, made on access."""

    __slots__ = ("_flat", "_slices")

    def __init__(self, flat: np.ndarray, slices: Sequence[slice]) -> None:
        self._flat, self._slices = flat, slices

    def __len__(self) -> int:
        return len(self._slices)

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, slice):
            return [self._flat[sl] for sl in self._slices[i]]
        return self._flat[self._slices[i]]

    def __repr__(self) -> str:
        return f"StageArrays({[self._flat[sl] for sl in self._slices]!r})"


@dataclass(frozen=True)
class SolveResult:
    """Outcome of one solve.

    status: acados status (0 SUCCESS, 1 NAN_DETECTED, 2 MAXITER, 4 QP_FAILURE); status_name;
    sqp_iter: SQP iterations (QPs solved); qp_iter: HPIPM iterations summed; cost: objective at
    the returned iterate; residuals: inf-norms {"stat", "eq", "ineq", "comp"} at the last
    linearisation point; iterations: (rows, len(ITER_COLUMNS)) per-iteration statistics
    (:data:`ITER_COLUMNS`: residuals, QP status and HPIPM iterations, LM term, QP tolerance,
    QP warm start used, eigenvalues lifted by the projection); x, u: per-stage arrays (u of
    size 0 where nu = 0; the terminal stage has no u; a :class:`StageArrays`), views of x_flat,
    u_flat (all stages concatenated).
    """

    status: int
    status_name: str
    sqp_iter: int
    qp_iter: int
    cost: float
    residuals: dict[str, float]
    timing: Timing
    iterations: np.ndarray
    x: Sequence[np.ndarray]
    u: Sequence[np.ndarray]
    x_flat: np.ndarray
    u_flat: np.ndarray

    @property
    def success(self) -> bool:
        """True for SUCCESS and for MAXITER (a budget-limited solve is a normal MPC outcome)."""
        return self.status in (0, 2)

    @property
    def converged(self) -> bool:
        """True when the NLP tolerances were met."""
        return self.status == 0
