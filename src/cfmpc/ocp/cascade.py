"""The paper's cascaded-fidelity problem (Sec. II, eqs. 1-14) as named CasADi stage models.

Node layout for N = N_wb + N_srb intervals (``alpha`` = N_wb / N):

* ``wb``: N_wb whole-body stages, x = [dq, v] (36), u = [tau, w_l, w_r] (24), dt_wb;
* ``transition``: one node holding x_wb,N_wb (cost L_t, constraints h_t: the WB terms without
  inputs) whose "dynamics" is the map f_t of eq. (14) into the SRB state (18); no input;
* ``srb``: N_srb single-rigid-body stages, x = [dq_b, v_b, p_l, p_r], u = [w_l, w_r, pd_l, pd_r];
* ``terminal``: x_srb,N_srb with L_f (the SRB terms without inputs) and h_f.

With alpha = 1 (whole-body only) the transition node is the terminal node of the WB phase.

Everything that changes from tick to tick enters as parameters (linearization point q0 and the
fixed dynamics terms of eq. 3, SRB inertia and CoM of eq. 8, each node's contact), references,
weights and bounds (contact schedule, swing arcs, approach weights): one compiled problem
serves every tick.

Contact: a swing foot's wrench is multiplied by the node's contact parameter (0) in the
dynamics and its cone and f_z rows are open, instead of pinning it to 0 with the equality box
0 <= f_z <= 0 (whose multipliers grow without bound in HPIPM and ruin every dual warm start).
The optimum is the same (the swing wrench acts nowhere); the value of that free variable is
meaningless: the controller reports and warm-starts contact x wrench.

Conventions: WB contact wrenches are expressed in each sole frame (the Jacobians are Pinocchio
LOCAL sole-frame Jacobians at q0), so the rectangular wrench cone applies in closed form; SRB
quantities are in the base frame at q0 (eq. 8). Joint damping of the model is part of the fixed
bias term: a0 = -M^-1 (n + D v0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import casadi as ca
import numpy as np

from cfmpc.errors import ConfigError
from cfmpc.gait.config import HorizonConfig
from cfmpc.kinematics import SymbolicKinematics, quat_matrix_sx
from cfmpc.ocp.blocks import SlackSpec
from cfmpc.ocp.config import ConstraintsConfig, CostConfig
from cfmpc.ocp.layout import Layout
from cfmpc.ocp.model import StageModel
from cfmpc.ocp.problem import Phase, Problem
from cfmpc.ocp.terms import (
    SRB_CONSTRAINTS,
    SRB_COSTS,
    WB_CONSTRAINTS,
    WB_COSTS,
    Build,
    ConstraintDefinition,
    CostDefinition,
    expand_weight,
)
from cfmpc.ocp.wrench_cone import wrench_cone_matrix
from cfmpc.robot import SIDES, Robot

__all__ = [
    "CascadeModels",
    "ContactGeometry",
    "build_models",
    "build_problem",
    "contact_geometry",
    "wb_param_layout",
    "srb_param_layout",
]


class CascadeSettings(Protocol):
    """The sections the cascade is built from (the run's :class:`cfmpc.config.Config` has
    them)."""

    @property
    def horizon(self) -> HorizonConfig: ...

    @property
    def cost(self) -> CostConfig: ...

    @property
    def constraints(self) -> ConstraintsConfig: ...


@dataclass(frozen=True)
class ContactGeometry:
    """Wrench-cone data shared by both phases.

    mu: friction coefficient (-); half_length, half_width: usable sole half sizes (m, the CoP
    margin applied); fz_max: maximal normal force per foot (N); cone: (16, 6) matrix A with
    A w <= 0; cone_floor: finite lower bound of every cone row (N or N m), never active.
    """

    mu: float
    half_length: float
    half_width: float
    fz_max: float
    cone: np.ndarray
    cone_floor: float


def contact_geometry(robot: Robot, cfg: CascadeSettings) -> ContactGeometry:
    """Wrench-cone geometry from the robot's foot size and the constraint config."""
    c = cfg.constraints
    sizes = {tuple(robot.foot_size[s]) for s in SIDES}
    if len(sizes) != 1:
        raise ConfigError(f"robot '{robot.name}': left and right feet differ in size: {sizes}")
    length, width = sizes.pop()
    X, Y = 0.5 * length * c.cop_margin, 0.5 * width * c.cop_margin
    fz_max = c.fz_max * robot.mass * float(np.linalg.norm(robot.gravity))
    A = wrench_cone_matrix(c.mu, X, Y)
    # |row . w| <= (sum of |row|) * max(|f|, |m|) <= (sum |row|) * (1 + mu) fz for w in the cone
    floor = -float(np.abs(A).sum(axis=1).max() * (1.0 + c.mu) * fz_max) * 2.0
    return ContactGeometry(c.mu, X, Y, fz_max, A, floor)


def wb_param_layout(nq: int, nv: int, nu: int) -> Layout:
    """Parameters of a WB / transition node: q0, the fixed dynamics of eq. (3), the node's
    contact.

    A (nv x nu, column-major) and a0 (nv) give the acceleration a = A diag(1, c) u + a0 with
    A = M^-1 [B, J_l^T, J_r^T], a0 = -M^-1 (n + D v0); Jc_<side> (6 x nv, column-major) are the
    sole Jacobians at q0 (for no-slip); contact (left, right): 1.0 in contact, 0.0 in swing
    (a swing foot's wrench does not act).
    """
    return Layout(
        [("q0", nq), ("A", nv * nu), ("a0", nv), ("Jc_left", 6 * nv), ("Jc_right", 6 * nv),
         ("contact", 2)],
        name="p_wb",
    )


def srb_param_layout(nq: int) -> Layout:
    """Parameters of an SRB node: q0, mass (kg), I(q0)^-1 (3x3, column-major), p_c(q0) (m),
    contact (left, right: 1.0 in contact, 0.0 in swing; a swing foot's wrench does not act)."""
    return Layout([("q0", nq), ("mass", 1), ("inertia_inv", 9), ("com", 3), ("contact", 2)],
                  name="p_srb")


@dataclass
class CascadeModels:
    """The stage models of one configuration, with the sizes the controller needs.

    terms: per model name, the cost and constraint terms it was built from (in model order);
    weights: per phase ("wb", "srb"), every enabled weight entry expanded to its residual
    (the per-node weight writers start from these).
    """

    wb: StageModel
    transition: StageModel
    srb: StageModel | None
    terminal: StageModel | None
    n_wb: int
    n_srb: int
    dt_wb: float
    dt_srb: float
    geometry: ContactGeometry
    terms: dict[str, tuple[tuple[CostDefinition, ...], tuple[ConstraintDefinition, ...]]]
    weights: dict[str, dict[str, np.ndarray]]


def _add_terms(m: StageModel, build: Build, costs: tuple[CostDefinition, ...],
               constraints: tuple[ConstraintDefinition, ...], table: Any, prefix: str,
               cfg: CascadeSettings, weights: dict[str, np.ndarray], *, inputs: bool
               ) -> tuple[tuple[CostDefinition, ...], tuple[ConstraintDefinition, ...]]:
    """Add the enabled terms of a phase to a model (``inputs=False``: the state-only ones)."""
    nj = build.robot.nj
    used_c: list[CostDefinition] = []
    for spec in costs:
        if spec.inputs and not inputs:
            continue
        keys = [w.key for w in spec.weights if table.enabled(w.key)]
        if not keys:
            continue
        res = spec.residual(build)
        block = int(res.numel()) // (2 if spec.per_foot else 1)
        for w in spec.weights:
            if table.enabled(w.key):
                try:
                    weights[w.key] = expand_weight(getattr(table, w.key).weight, w, block,
                                                   spec.per_foot, nj, f"{prefix}.{w.key}")
                except ValueError as exc:
                    raise ConfigError(f"robot '{build.robot.name}': {exc}") from None
        m.add_cost(spec.name, res, weight=weights[keys[0]])
        used_c.append(spec)
    used_g: list[ConstraintDefinition] = []
    for spec in constraints:
        if (spec.inputs and not inputs) or (spec.enabled and not spec.enabled(cfg.constraints)):
            continue
        slack = spec.slack(cfg.constraints) if spec.slack else None
        if cfg.constraints.is_hard(prefix.removeprefix("cost."), spec.name):  # "wb" / "srb"
            slack = None
        lo, up = spec.bounds(build)
        m.add_constraint(spec.name, spec.expr(build), lo, up,
                         SlackSpec(*slack) if slack else None)
        used_g.append(spec)
    return tuple(used_c), tuple(used_g)


def _wb_model(name: str, robot: Robot, kin: SymbolicKinematics, cfg: CascadeSettings,
              geo: ContactGeometry, weights: dict[str, np.ndarray], *, inputs: bool
              ) -> tuple[StageModel, Any]:
    nj, nv, nq = robot.nj, robot.nv, robot.nq
    x = Layout([("dq_base", 6), ("dq_joints", nj), ("v_base", 6), ("v_joints", nj)], name="x_wb")
    u = Layout([("tau", nj), ("w_left", 6), ("w_right", 6)], name="u_wb")
    p = wb_param_layout(nq, nv, u.size)
    m = StageModel(name, x, u if inputs else None, p, forms=cfg.constraints.forms)
    dq = ca.vertcat(m.X["dq_base"], m.X["dq_joints"])
    v = ca.vertcat(m.X["v_base"], m.X["v_joints"])
    q0 = m.P["q0"]
    build = Build(m, robot, kin, cfg.constraints, geo,
                  {"dq": dq, "v": v, "q0": q0, "R0": quat_matrix_sx(q0[3:7])})
    terms = _add_terms(m, build, WB_COSTS, WB_CONSTRAINTS, cfg.cost.wb, "cost.wb", cfg,
                       weights, inputs=inputs)
    if inputs:
        # the contact schedule enters as a parameter: a swing foot's wrench is multiplied by 0
        c = m.P["contact"]
        acting = ca.vertcat(m.U["tau"], c[0] * m.U["w_left"], c[1] * m.U["w_right"])
        a = ca.reshape(m.P["A"], nv, u.size) @ acting + m.P["a0"]
        dt = cfg.horizon.dt_wb
        # eq. (2); the x layout [dq_base, dq_joints, v_base, v_joints] is [dq, v]
        m.set_dynamics(ca.vertcat(dq + dt * v, v + dt * a))
    return m, terms


def _srb_layouts(nq: int) -> tuple[Layout, Layout, Layout]:
    x = Layout([("dq_base", 6), ("v_base", 6), ("p_left", 3), ("p_right", 3)], name="x_srb")
    u = Layout([("w_left", 6), ("w_right", 6), ("pd_left", 3), ("pd_right", 3)], name="u_srb")
    return x, u, srb_param_layout(nq)


def _srb_model(name: str, robot: Robot, cfg: CascadeSettings, geo: ContactGeometry,
               weights: dict[str, np.ndarray], *, inputs: bool) -> tuple[StageModel, Any]:
    x, u, p = _srb_layouts(robot.nq)
    m = StageModel(name, x, u if inputs else None, p, forms=cfg.constraints.forms)
    X, P = m.X, m.P
    R0 = quat_matrix_sx(P["q0"][3:7])
    build = Build(m, robot, None, cfg.constraints, geo, {"q0": P["q0"], "R0": R0})
    terms = _add_terms(m, build, SRB_COSTS, SRB_CONSTRAINTS, cfg.cost.srb, "cost.srb", cfg,
                       weights, inputs=inputs)
    if inputs:
        U = m.U
        # acting wrenches: a swing foot's (contact parameter 0) does not act
        w = {s: P["contact"][k] * U[f"w_{s}"] for k, s in enumerate(SIDES)}
        g_base = R0.T @ ca.DM(robot.gravity)
        a_lin = (w["left"][0:3] + w["right"][0:3]) / P["mass"] + g_base  # eq. (8); gravity
        # (0, 0, -g) in world
        moment = sum(
            (ca.cross(X[f"p_{s}"] - P["com"], w[s][0:3]) + w[s][3:6] for s in SIDES),
            ca.SX.zeros(3),
        )
        a_ang = ca.reshape(P["inertia_inv"], 3, 3) @ moment
        dt = cfg.horizon.dt_srb
        m.set_dynamics(ca.vertcat(
            X["dq_base"] + dt * X["v_base"],
            X["v_base"] + dt * ca.vertcat(a_lin, a_ang),
            X["p_left"] + dt * U["pd_left"],
            X["p_right"] + dt * U["pd_right"],
        ))
    return m, terms


def build_models(robot: Robot, cfg: CascadeSettings, kin: SymbolicKinematics | None = None
                 ) -> CascadeModels:
    """The WB, transition, SRB and terminal stage models of ``cfg`` for ``robot``."""
    kin = kin or SymbolicKinematics.from_robot(robot)
    geo = contact_geometry(robot, cfg)
    h = cfg.horizon
    weights: dict[str, dict[str, np.ndarray]] = {"wb": {}, "srb": {}}
    wb, t_wb = _wb_model("wb", robot, kin, cfg, geo, weights["wb"], inputs=True)
    transition, t_tr = _wb_model("transition", robot, kin, cfg, geo, weights["wb"],
                                 inputs=False)
    terms = {"wb": t_wb, "transition": t_tr}
    srb = terminal = None
    if h.n_srb > 0:
        srb, terms["srb"] = _srb_model("srb", robot, cfg, geo, weights["srb"], inputs=True)
        terminal, terms["terminal"] = _srb_model("terminal", robot, cfg, geo, weights["srb"],
                                                 inputs=False)
        dq = ca.vertcat(transition.X["dq_base"], transition.X["dq_joints"])
        feet = [kin.sole_position_body(dq, transition.P["q0"], s) for s in SIDES]
        transition.set_dynamics(  # eq. (14)
            ca.vertcat(transition.X["dq_base"], transition.X["v_base"], *feet),
            target=srb.x_layout,
        )
    return CascadeModels(wb, transition, srb, terminal, h.n_wb, h.n_srb, h.dt_wb, h.dt_srb, geo,
                         terms, weights)


def build_problem(models: CascadeModels, name: str = "cascade") -> Problem:
    """The multi-phase problem: N_wb WB stages, the transition node, N_srb SRB stages, terminal.

    With N_srb = 0 the transition model (no dynamics then) is the terminal node. The transition
    node's Ts is dt_wb (it only scales the Levenberg-Marquardt term there).
    """
    phases = [Phase(models.wb, models.n_wb, models.dt_wb)]
    if models.srb is None:
        return Problem(name, phases, models.transition, terminal_name="transition")
    phases += [Phase(models.transition, 1, models.dt_wb),
               Phase(models.srb, models.n_srb, models.dt_srb)]
    return Problem(name, phases, models.terminal)
