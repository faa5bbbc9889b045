"""Solver options (the paper's Appendix B), validated in Python before anything reaches acados.

acados v0.2.2 calls exit(1) on an unknown option name and silently accepts unknown values of
some options, so every name and value is checked here; the glue sets them in a safe order
(HPIPM mode, then NLP tolerances, then QP tolerances; SQP_RTI never gets max_iter / tol_*).

Plain types only (str literals, int, float, bool) so that the TOML config can nest this
dataclass and a generic loader can build it. Defaults follow Appendix B: SQP with a
Gauss-Newton Hessian, 3 iterations (Sec. III), PARTIAL_CONDENSING_HPIPM in BALANCE mode,
warm starts on the NLP and QP levels including the first QP, adaptive Levenberg-Marquardt,
PROJECT regularisation, fixed-step globalisation, ADAPTIVE_CURRENT_RES_JOINT QP tolerances.

The two adaptive strategies are not in acados v0.2.2; the glue runs them itself (see
``cfmpc.solver`` and the README section "Adaptive strategies"):

- adaptive LM (acados-master rule): at SQP iteration k of a solve,
  ``mu_0 = adaptive_lm_mu0``; for k > 0 with a full step ``mu_k = max(mu_min, mu_bar / lam)``,
  ``mu_bar = mu_{k-1}`` (otherwise ``mu_k = min(lam * mu_{k-1}, 1)``);
  ``lm_k = adaptive_lm_obj_scalar * cost(iterate_k) * mu_k`` is added to the Hessian diagonal
  of stage i times Ts_i (times 1 at the terminal stage), like the fixed ``levenberg_marquardt``.
- ADAPTIVE_CURRENT_RES_JOINT (acados-master rule): before the QP of iteration k, with the NLP
  residuals r_* of the current iterate, ``joint = max_* min(qp_tol_reduction_factor * r_*,
  qp_tol_max)`` and ``qp_tol_* = max(joint, qp_tol_safety_factor * tol_*)``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any, Literal

from cfmpc.configlib import FieldValueError, Section, check_fields, nonnegative, positive, require

__all__ = ["HPIPM_WARM_START_FLOOR", "SolverOptions"]

#: HPIPM v0.2.2's floor of the dual warm start's multipliers and slacks (fixed in its source).
HPIPM_WARM_START_FLOOR = 0.1


#: Options that must be > 0.
_POSITIVE = (
    "adaptive_lm_mu0", "adaptive_lm_lam", "adaptive_lm_obj_scalar", "reg_epsilon",
    "qp_tol_reduction_factor", "qp_tol_max", "tol_stat", "tol_eq", "tol_ineq", "tol_comp",
    "qp_tol_stat", "qp_tol_eq", "qp_tol_ineq", "qp_tol_comp", "qp_mu0", "one_sided_margin",
)


@dataclass(frozen=True)
class SolverOptions(Section):
    """Options of :class:`cfmpc.solver.Solver`; invalid values raise ValueError naming the field.

    nlp_solver: "SQP" (up to max_iter iterations, stops at tol_*) or "SQP_RTI" (one iteration
        per solve; max_iter and tol_* are not used).
    max_iter: SQP iteration budget per solve (paper: 3).
    hessian_approx: only "GAUSS_NEWTON".
    qp_solver: only "PARTIAL_CONDENSING_HPIPM".
    hpipm_mode: HPIPM preset; it resets QP tolerances, so qp_tol_* are applied after it.
    qp_cond_n: horizon of the partially condensed QP; 0 = N (the number of shooting intervals).
    warm_start: start each solve from the previous solution (False: from the initial guess).
    qp_warm_start: HPIPM warm start 0 = cold, 1 = primal, 2 = primal and dual. With 2, the
        glue starts from the primal only (1) after a reset or a failed QP, and solves a QP that
        fails from its dual warm start (HPIPM min-step) again from the primal one.
    first_qp_warm_start: the first QP of a solve uses at most this warm start (its duals are the
        previous solve's, whose constraints moved with the new state). On the walk, with
        open bounds masked and swing wrenches free, 2 needs 10.0 HPIPM iterations per tick, 1
        needs 12.6 (docs/results/speed/README.md).
    warm_start_first_qp: warm start also the first QP of a solve (from the previous solution).
    qp_warm_start_floor: with the dual warm start (2), the first QP of a solve starts from the
        previous multipliers and slacks raised to at least this (HPIPM v0.2.2: 0.1, fixed in
        its source; the glue's own start, csrc/cfmpc_init_var.c, makes it an option).
    qp_warm_start_floor_sqp: the same for the QPs after the first in a solve (SQP iterations
        2, 3, ...), which start from the solution of a QP that differs little. On the walk,
        1e-4 instead of 0.1 needs 7.3 HPIPM iterations per tick instead of 9.8
        (docs/results/speed/README.md). Both floors other than 0.1 need the glue-driven SQP;
        with hpipm_mode SPEED_ABS both must be >= 0.1.
    levenberg_marquardt: fixed LM term (used when adaptive_lm is False), scaled by Ts per stage.
    adaptive_lm, adaptive_lm_mu0, adaptive_lm_mu_min, adaptive_lm_lam, adaptive_lm_obj_scalar:
        adaptive Levenberg-Marquardt (rule above).
    regularization: "PROJECT" (eigenvalue projection of every stage Hessian) or "NO_REGULARIZE".
    projection: who computes PROJECT: "cfmpc" (the glue's exact projection on the connected
        blocks of each Hessian, csrc/cfmpc_project.c; the glue then drives the SQP) or
        "acados" (acados' dense eigen-decomposition of every stage block).
    reg_epsilon: smallest eigenvalue after PROJECT.
    globalization: "fixed_step" or "merit_backtracking" (the adaptive strategies need
        fixed_step).
    qp_tol_strategy: "ADAPTIVE_CURRENT_RES_JOINT" or "FIXED" (qp_tol_* as given).
    qp_tol_reduction_factor, qp_tol_safety_factor, qp_tol_max: adaptive QP tolerance rule.
    tol_stat, tol_eq, tol_ineq, tol_comp: NLP stopping tolerances (inf-norms).
    qp_tol_stat, qp_tol_eq, qp_tol_ineq, qp_tol_comp: QP tolerances (FIXED; the adaptive rule's
        starting values are the same rule applied to the first iterate).
    qp_iter_max: HPIPM iteration limit per QP.
    qp_iter_refinement: HPIPM's iterative refinement of each IPM iteration's corrector step
        (its itref_corr_max: refinement steps at most); -1: the hpipm_mode's own (BALANCE 2,
        ROBUST 4, SPEED and SPEED_ABS 0, in acados v0.2.2's HPIPM). 0 (ours): configs/paper.toml
        says what it changes.
    print_level: acados print level (0 = silent).
    suppress_stdout: redirect C stdout to /dev/null during solves (acados' SQP prints
        "maximum iterations reached" on every budget-limited solve); the SQP the glue drives
        (:attr:`driven`) calls nothing that prints and is not redirected.
    qp_mu0: HPIPM's initial barrier parameter (acados' default 1; 10 needs fewer iterations on
        the walk, see configs/paper.toml).
    mask_open_bounds: mask the infinite side of a bound out of the QP (HPIPM d_mask) instead
        of constraining it by its finite stand-in (the glue then drives the SQP, to leave the
        masked entries out of the NLP inequality residual). A stand-in's slack is large, and
        HPIPM's dual warm start lifts its multiplier to 0.1: their product then dominates the
        starting complementarity.
    cost_form: how acados gets the least-squares cost: "external" (acados' EXTERNAL cost with
        the Gauss-Newton Hessian J^T W J generated with the residual Jacobian's sparsity;
        yref and the diagonal W travel in the stage parameters; a full W is not possible) or
        "nls" (acados' NONLINEAR_LS: acados forms J^T W J densely; any W). The same cost,
        gradient and Hessian either way.
    cost_scaling: "time_steps": the cost of every stage but the terminal one is multiplied by
        its time step (``Phase.dt``), as acados' Python interface does by default (its
        template sets the cost module's "scaling" to the time step of each stage i < N, 1 at
        the terminal stage); acados v0.2.2 then scales that stage's cost value, gradient,
        Gauss-Newton Hessian and slack penalties (z, Z) alike. "none": every stage's cost as
        written (the weights act unscaled; the default: on the paper's setup "time_steps"
        walks with twice the height error, docs/results/paper/README.md). The
        Levenberg-Marquardt term is scaled by the time steps either way.
    one_sided_margin: acados v0.2.2 cannot take infinite bounds; the glue gives acados a
        finite stand-in for an infinite side, the other side -/+ one_sided_margin
        (+-one_sided_margin when both sides are open): a real, loose bound unless
        mask_open_bounds (then only acados' NLP residuals see it). Without masks, large
        values make HPIPM slow (toy: 1e9 -> QP failures / 50 iterations, 1e5 -> 4.3, 1e1..1e3
        -> 3.3 per QP), so keep it moderate, in the units of the constrained quantity.
    """

    nlp_solver: Literal["SQP", "SQP_RTI"] = "SQP"
    max_iter: int = 3
    hessian_approx: Literal["GAUSS_NEWTON"] = "GAUSS_NEWTON"
    qp_solver: Literal["PARTIAL_CONDENSING_HPIPM"] = "PARTIAL_CONDENSING_HPIPM"
    hpipm_mode: Literal["BALANCE", "SPEED", "ROBUST", "SPEED_ABS"] = "BALANCE"
    qp_cond_n: int = 0
    warm_start: bool = True
    qp_warm_start: int = 2
    first_qp_warm_start: int = 2
    warm_start_first_qp: bool = True
    qp_warm_start_floor: float = 0.1
    qp_warm_start_floor_sqp: float = 1e-4
    levenberg_marquardt: float = 0.0
    adaptive_lm: bool = True
    adaptive_lm_mu0: float = 1e-3
    adaptive_lm_mu_min: float = 1e-16
    adaptive_lm_lam: float = 5.0
    adaptive_lm_obj_scalar: float = 2.0
    regularization: Literal["PROJECT", "NO_REGULARIZE"] = "PROJECT"
    projection: Literal["cfmpc", "acados"] = "cfmpc"
    reg_epsilon: float = 1e-4
    globalization: Literal["fixed_step", "merit_backtracking"] = "fixed_step"
    qp_tol_strategy: Literal["ADAPTIVE_CURRENT_RES_JOINT", "FIXED"] = "ADAPTIVE_CURRENT_RES_JOINT"
    qp_tol_reduction_factor: float = 0.1
    qp_tol_safety_factor: float = 0.1
    qp_tol_max: float = 1e-2
    tol_stat: float = 1e-6
    tol_eq: float = 1e-6
    tol_ineq: float = 1e-6
    tol_comp: float = 1e-6
    qp_tol_stat: float = 1e-8
    qp_tol_eq: float = 1e-8
    qp_tol_ineq: float = 1e-8
    qp_tol_comp: float = 1e-8
    qp_iter_max: int = 50
    qp_iter_refinement: int = 0
    qp_mu0: float = 10.0
    mask_open_bounds: bool = True
    print_level: int = 0
    suppress_stdout: bool = True
    one_sided_margin: float = 1e3
    cost_form: Literal["external", "nls"] = "external"
    cost_scaling: Literal["time_steps", "none"] = "none"

    # ------------------------------------------------------------------ checks
    def validate(self) -> None:
        """Raise :class:`~cfmpc.configlib.FieldValueError` (a ValueError) naming the first
        invalid field (type, allowed value or range)."""
        check_fields(self)
        for name in _POSITIVE:
            positive(getattr(self, name), name)
        for name in ("levenberg_marquardt", "adaptive_lm_mu_min", "qp_tol_safety_factor"):
            nonnegative(getattr(self, name), name)
        require(self.adaptive_lm_lam > 1.0, "adaptive_lm_lam",
                f"must be > 1, got {self.adaptive_lm_lam}")
        require(1 <= self.max_iter <= 1000, "max_iter", f"must be in 1..1000, got {self.max_iter}")
        require(self.qp_cond_n >= 0, "qp_cond_n", f"must be >= 0 (0 = N), got {self.qp_cond_n}")
        for name in ("qp_warm_start", "first_qp_warm_start"):
            require(getattr(self, name) in (0, 1, 2), name,
                    f"must be 0, 1 or 2, got {getattr(self, name)}")
        for name in ("qp_warm_start_floor", "qp_warm_start_floor_sqp"):
            v = getattr(self, name)
            require(0.0 < v <= 1.0, name, f"must be in (0, 1], got {v}")
            # SPEED_ABS stops on the complementarity alone: a start with every lam t >= v^2
            # below the QP tolerance ends the QP there, with the zero step (measured: the
            # walk's QPs 2 and 3 took 0.1 and 0 iterations with 1e-4)
            require(self.hpipm_mode != "SPEED_ABS" or v >= HPIPM_WARM_START_FLOOR, name,
                    f"must be >= {HPIPM_WARM_START_FLOOR} with hpipm_mode = 'SPEED_ABS' (its "
                    "absolute formulation stops on the complementarity alone, which a smaller "
                    f"floor puts below the QP tolerance at the start), got {v}")
        require(1 <= self.qp_iter_max <= 10000, "qp_iter_max",
                f"must be in 1..10000, got {self.qp_iter_max}")
        require(-1 <= self.qp_iter_refinement <= 100, "qp_iter_refinement",
                f"must be -1 (the hpipm_mode's own) or 0..100, got {self.qp_iter_refinement}")
        nonnegative(self.print_level, "print_level")
        if self.globalization != "fixed_step" and self.driven:
            which = ("adaptive_lm" if self.adaptive_lm else "mask_open_bounds"
                     if self.mask_open_bounds else "projection" if self.cfmpc_projection
                     else "qp_tol_strategy" if self.qp_tol_strategy != "FIXED"
                     else "qp_warm_start_floor"
                     if self.qp_warm_start_floor != HPIPM_WARM_START_FLOOR
                     else "qp_warm_start_floor_sqp")
            raise FieldValueError(
                which, "runs in the glue-driven SQP, which takes full steps: it needs "
                "globalization='fixed_step' (or projection='acados', qp_tol_strategy='FIXED', "
                "adaptive_lm=false, mask_open_bounds=false and both qp_warm_start_floor "
                "options 0.1 for merit_backtracking)"
            )

    # ------------------------------------------------------------------ helpers
    @property
    def driven(self) -> bool:
        """True when the glue drives the SQP iteration by iteration (an adaptive strategy, the
        bound masks or the glue's projection are on)."""
        return (self.adaptive_lm or self.qp_tol_strategy == "ADAPTIVE_CURRENT_RES_JOINT"
                or self.mask_open_bounds or self.cfmpc_projection
                or self.qp_warm_start_floor != HPIPM_WARM_START_FLOOR
                or self.qp_warm_start_floor_sqp != HPIPM_WARM_START_FLOOR)

    @property
    def cfmpc_projection(self) -> bool:
        """True when PROJECT is computed by the glue (projection = "cfmpc")."""
        return self.regularization == "PROJECT" and self.projection == "cfmpc"

    def replace(self, **changes: Any) -> SolverOptions:
        """A validated copy with some fields changed (unknown names raise ValueError)."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ValueError(f"SolverOptions: unknown option(s) {unknown}")
        return SolverOptions(**{**asdict(self), **changes})

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> SolverOptions:
        """Build from a mapping; unknown keys raise ValueError naming them."""
        return cls().replace(**values)
