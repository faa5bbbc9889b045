"""Solver timing on a problem of the paper's size (a script, not a test).

Problem (synthetic models with the paper's structure and sizes, Sec. II):
  5 WB stages (x 36 = dq 18 + v 18, u 24 = tau 12 + 2 wrenches, p 685 = q0 19 + the fixed
  dynamics terms A 18x24, a0 18 and two 6x18 contact Jacobians), a transition 36 -> 18
  (nu = 0), 5 SRB stages (x 18, u 18, p 32), terminal. WB dynamics v+ = v + dt (A u + a0);
  a 6-joint sin/cos chain per leg stands in for the foot kinematics (nonlinear cost terms and
  12 nonlinear h rows: foot height, foot roll/pitch, foot linear velocity); SRB dynamics with
  the cross products of eq. (8). Optional --cone adds the 2 x 16 one-sided wrench-cone rows.

Each configuration runs --solves MPC-like solves (x0 and parameters perturbed every tick,
warm started by shift()) after --warmup solves, and prints median / p99 of ms per SQP
iteration and the split (linearisation, QP, regularisation, acados total, glue beyond acados,
Python beyond the glue).

    python benchmarks/bench_solver.py [--solves 300] [--max-iter 3] [--cone]
"""

from __future__ import annotations

import argparse
import time

import casadi as ca
import numpy as np

from cfmpc.ocp import Layout, Phase, Problem, SlackSpec, StageModel
from cfmpc.solver import Solver, SolverOptions

NJ = 12
NQ, NV, NU_WB = NJ + 7, NJ + 6, NJ + 12
SIDES = ("l", "r")
LINKS = np.array([0.05, 0.02, 0.2, 0.22, 0.04, 0.03])
#: finite lower bound of the (one-sided) cone rows with --cone
CONE_FLOOR = -3000.0


def _rot_rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = ca.cos(r), ca.sin(r), ca.cos(p), ca.sin(p), ca.cos(y), ca.sin(y)
    return ca.vertcat(
        ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        ca.horzcat(-sp, cp * sr, cp * cr),
    )


def _leg(dq, q0, side: int):
    """Surrogate foot kinematics of one leg: position in base (3), roll, pitch, yaw."""
    th = q0[7 + 6 * side : 13 + 6 * side] + dq[6 + 6 * side : 12 + 6 * side]
    hip_y = 0.1 if side == 0 else -0.1
    acc = th[0]
    x, y, z = 0.0, hip_y + LINKS[0] * ca.sin(th[1]), 0.0
    for k in range(2, 6):
        acc = acc + th[k]
        x = x + LINKS[k] * ca.sin(acc)
        z = z - LINKS[k] * ca.cos(acc)
    roll = th[1] + 0.1 * ca.sin(th[5])
    pitch = acc
    yaw = th[0] + 0.05 * ca.sin(th[2])
    return ca.vertcat(x, y, z), roll, pitch, yaw


def _world_foot(dq, q0, side):
    p_b, roll, pitch, yaw = _leg(dq, q0, side)
    base = dq[0:3] + q0[0:3]
    R = _rot_rpy(dq[3], dq[4], dq[5])
    return base + R @ p_b, roll + dq[3], pitch + dq[4], yaw + dq[5], p_b


def wb_model(name: str, *, inputs: bool, cone: bool, dt: float) -> StageModel:
    x = Layout([("dq", NV), ("v", NV)], name="x_wb")
    u = Layout([("tau", NJ), ("w_l", 6), ("w_r", 6)], name="u_wb") if inputs else Layout()
    p = Layout(
        [("q0", NQ), ("A", NV * NU_WB), ("a0", NV), ("Jc_l", 6 * NV), ("Jc_r", 6 * NV)], name="p_wb"
    )
    m = StageModel(name, x=x, u=u, p=p)
    dq, v, P = m.X["dq"], m.X["v"], m.P
    feet = [_world_foot(dq, P["q0"], s) for s in range(2)]
    jv = [ca.reshape(P[f"Jc_{s}"], 6, NV)[0:3, :] @ v for s in SIDES]
    if inputs:
        a = ca.reshape(P["A"], NV, NU_WB) @ m.u + P["a0"]
        m.set_dynamics(ca.vertcat(dq + dt * v, v + dt * a))
    m.add_cost("base_pose", dq[0:6], weight=[0, 0, 50, 10, 10, 1])
    m.add_cost("joint_pos", dq[6:], weight=1e-3)
    m.add_cost("base_vel", v[0:6], weight=[40, 40, 10, 10, 10, 1])
    m.add_cost("joint_vel", v[6:], weight=0.05)
    m.add_cost("foot_height", ca.vertcat(*[f[0][2] for f in feet]), weight=10.0)
    m.add_cost(
        "foot_rpy",
        ca.vertcat(*[ca.vertcat(f[1], f[2], f[3]) for f in feet]),
        weight=[30, 30, 60] * 2,
    )
    m.add_cost(
        "foot_hip_y",
        ca.vertcat(*[f[4][1] - (0.1 if s == 0 else -0.1) for s, f in enumerate(feet)]),
        weight=10.0,
    )
    m.add_cost("foot_vel", ca.vertcat(*jv), weight=1.0)
    if inputs:
        m.add_cost("torque", m.U["tau"], weight=1e-3)
        m.add_cost("wrench", ca.vertcat(m.U["w_l"], m.U["w_r"]), weight=1e-4)
        m.add_bounds("u", "tau", -60.0, 60.0)
        for s in SIDES:
            m.add_bounds("u", f"w_{s}", [-300, -300, 0, -40, -40, -20], [300, 300, 600, 40, 40, 20])
        if cone:
            A = np.zeros((16, 6))
            mu, X, Y = 0.7, 0.1, 0.05
            A[:4, :3] = [[1, 0, -mu], [-1, 0, -mu], [0, 1, -mu], [0, -1, -mu]]
            A[4:8] = [
                [0, 0, -Y, 1, 0, 0],
                [0, 0, -Y, -1, 0, 0],
                [0, 0, -X, 0, 1, 0],
                [0, 0, -X, 0, -1, 0],
            ]
            A[8:, 2] = -mu * (X + Y)
            A[8:, 5] = np.tile([1.0, -1.0], 4)
            A[8:, 3] = np.repeat([1.0, -1.0], 4) * 0.2
            for s in SIDES:
                m.add_constraint(f"cone_{s}", ca.DM(A) @ m.U[f"w_{s}"], CONE_FLOOR, 0.0)
    soft = SlackSpec(l1=100.0, l2=100.0)
    m.add_constraint("foot_height_h", ca.vertcat(*[f[0][2] for f in feet]), 0.0, 0.08, slack=soft)
    m.add_constraint(
        "foot_flat", ca.vertcat(*[ca.vertcat(f[1], f[2]) for f in feet]), -1.5, 1.5, slack=soft
    )
    m.add_constraint("no_slip", ca.vertcat(*jv), -20.0, 20.0, slack=soft)
    m.add_bounds(
        "x",
        "dq",
        np.r_[np.full(6, -10.0), np.full(NJ, -2.5)],
        np.r_[np.full(6, 10.0), np.full(NJ, 2.5)],
    )
    return m


def srb_model(name: str, *, inputs: bool, dt: float) -> StageModel:
    x = Layout([("dq_b", 6), ("v_b", 6), ("p_l", 3), ("p_r", 3)], name="x_srb")
    u = (
        Layout([("w_l", 6), ("w_r", 6), ("pd_l", 3), ("pd_r", 3)], name="u_srb")
        if inputs
        else Layout()
    )
    p = Layout([("q0", NQ), ("mass", 1), ("inertia_inv", 9), ("com", 3)], name="p_srb")
    m = StageModel(name, x=x, u=u, p=p)
    X, U, P = m.X, m.U, m.P
    R0 = _rot_rpy(P["q0"][3], P["q0"][4], P["q0"][5])
    if inputs:
        f = U["w_l"][0:3] + U["w_r"][0:3]
        tau = sum(
            ca.cross(X[f"p_{s}"] - P["com"], U[f"w_{s}"][0:3]) + U[f"w_{s}"][3:6] for s in SIDES
        )
        acc = ca.vertcat(
            f / P["mass"] - R0.T @ ca.DM([0, 0, 9.81]), ca.reshape(P["inertia_inv"], 3, 3) @ tau
        )
        m.set_dynamics(
            ca.vertcat(
                X["dq_b"] + dt * X["v_b"],
                X["v_b"] + dt * acc,
                X["p_l"] + dt * U["pd_l"],
                X["p_r"] + dt * U["pd_r"],
            )
        )
        m.add_cost("wrench", ca.vertcat(U["w_l"], U["w_r"]), weight=1e-4)
        m.add_cost("foot_vel", ca.vertcat(U["pd_l"], U["pd_r"]), weight=2.0)
        for s in SIDES:
            m.add_bounds("u", f"w_{s}", [-300, -300, 0, -40, -40, -20], [300, 300, 600, 40, 40, 20])
    foot_z = ca.vertcat(*[(X["dq_b"][0:3] + P["q0"][0:3] + R0 @ X[f"p_{s}"])[2] for s in SIDES])
    m.add_cost("base_pose", X["dq_b"], weight=[0, 0, 50, 10, 10, 1])
    m.add_cost("base_vel", X["v_b"], weight=[40, 40, 10, 10, 10, 1])
    m.add_cost(
        "foot_xy",
        ca.vertcat(X["p_l"][0:2] - ca.DM([0, 0.1]), X["p_r"][0:2] - ca.DM([0, -0.1])),
        weight=100.0,
    )
    m.add_cost("foot_height", foot_z, weight=10.0)
    soft = SlackSpec(l1=100.0, l2=100.0)
    m.add_constraint("foot_height_h", foot_z, 0.0, 0.08, slack=soft)
    if inputs:
        m.add_constraint(
            "no_slip",
            ca.vertcat(*[X["v_b"][0:3] + U[f"pd_{s}"] for s in SIDES]),
            -20.0,
            20.0,
            slack=soft,
        )
    m.add_bounds("x", "p_l", [-0.4, 0.02, -1.0], [0.4, 0.4, -0.3])
    m.add_bounds("x", "p_r", [-0.4, -0.4, -1.0], [0.4, -0.02, -0.3])
    return m


def transition_model(cone: bool) -> StageModel:
    m = wb_model("trans", inputs=False, cone=cone, dt=0.0)
    dq, v, q0 = m.X["dq"], m.X["v"], m.P["q0"]
    target = Layout([("dq_b", 6), ("v_b", 6), ("p_l", 3), ("p_r", 3)], name="x_srb")
    m.set_dynamics(
        ca.vertcat(dq[0:6], v[0:6], _leg(dq, q0, 0)[0], _leg(dq, q0, 1)[0]), target=target
    )
    return m


def padded(m: StageModel, nx: int = 2 * NV, nu: int = NU_WB) -> StageModel:
    """The same model on x (36) / u (nu): extra states and inputs are dummies (weighted 1e-3,
    padded states constant; the transition maps into [x_srb; 0])."""
    ex, eu = nx - m.nx, nu - m.nu
    x = m.x_layout.concat(Layout([("pad_x", ex)])) if ex else m.x_layout
    u = m.u_layout.concat(Layout([("pad_u", eu)])) if eu else m.u_layout
    px, pu = ca.SX.sym(f"{m.name}_px", ex), ca.SX.sym(f"{m.name}_pu", eu)
    pm = StageModel(
        m.name + "_pad",
        x=x,
        u=u,
        p=m.p_layout,
        x_sym=ca.vertcat(m.x, px),
        u_sym=ca.vertcat(m.u, pu),
        p_sym=m.p,
    )
    for t in m.cost_terms:
        pm.add_cost(t.name, t.residual, weight=t.weight)
    if ex:
        pm.add_cost("pad_x", px, weight=1e-3)
    if eu:
        pm.add_cost("pad_u", pu, weight=1e-3)
    for c in m.constraints:  # boxes stay boxes: their elements keep their indices
        pm.add_constraint(c.name, c.expr, c.lower, c.upper, c.slack)
    if m.dynamics is not None:
        pad_next = nx - m.dynamics.numel()
        if pad_next == 0:
            pm.set_dynamics(m.dynamics)
        elif pad_next == ex:
            pm.set_dynamics(ca.vertcat(m.dynamics, px))
        else:
            pm.set_dynamics(ca.vertcat(m.dynamics, ca.SX.zeros(pad_next)))
    return pm


def build_problem(uniform: bool, cone: bool) -> Problem:
    wb = wb_model("wb", inputs=True, cone=cone, dt=0.02)
    tr = transition_model(cone)
    srb = srb_model("srb", inputs=True, dt=0.1)
    term = srb_model("srbf", inputs=False, dt=0.1)
    if not uniform:
        return Problem(
            "bench_mp" + ("_cone" if cone else ""),
            [Phase(wb, 5, 0.02), Phase(tr, 1, 1.0), Phase(srb, 5, 0.1)],
            term,
        )
    tr_p, srb_p, term_p = padded(tr), padded(srb), padded(term, nu=0)
    return Problem(
        "bench_uniform" + ("_cone" if cone else ""),
        [Phase(wb, 5, 0.02), Phase(tr_p, 1, 1.0, name="trans"), Phase(srb_p, 5, 0.1, name="srb")],
        term_p,
    )


def nominal_params(rng: np.random.Generator) -> dict[str, np.ndarray]:
    q0 = np.zeros(NQ)
    q0[2] = 0.48  # feet at ~0 height with the nominal joint angles
    q0[6] = 1.0
    q0[7:] = np.tile([0.0, 0.0, -0.3, 0.6, -0.3, 0.0], 2)
    M = np.eye(NV) * 2.0 + 0.1 * rng.standard_normal((NV, NV))
    M = M @ M.T / NV + np.eye(NV)
    B = np.vstack([np.zeros((6, NJ)), np.eye(NJ)])
    Jl, Jr = rng.standard_normal((6, NV)) * 0.3, rng.standard_normal((6, NV)) * 0.3
    Minv = np.linalg.inv(M)
    A = Minv @ np.hstack([B, Jl.T, Jr.T])
    a0 = -Minv @ np.r_[0, 0, 9.81 * 22.0, np.zeros(NV - 3)] * 0.1
    p_wb = np.r_[
        q0, A.reshape(-1, order="F"), a0, Jl.reshape(-1, order="F"), Jr.reshape(-1, order="F")
    ]
    p_srb = np.r_[q0, 22.0, (np.eye(3) / 0.8).reshape(-1), [0.0, 0.0, 0.05]]
    return {"wb": p_wb, "trans": p_wb, "srb": p_srb, "terminal": p_srb}


def run(problem: Problem, options: SolverOptions, n: int, warmup: int, seed: int = 0) -> dict:
    """Closed-loop-like ticks: x0 = the previous prediction of x_1 plus noise, parameters a
    random walk around the nominal ones, warm start by shift()."""
    rng = np.random.default_rng(seed)
    params = nominal_params(np.random.default_rng(42))
    xk = np.zeros(problem.stages[0].nx)
    stats = []
    with Solver(problem, options) as s:
        for k in range(n + warmup):
            s.data.set_x0(xk)
            s.data.set_params(params)
            res = s.solve()
            s.shift()
            if k >= warmup:
                stats.append(res)
            xk = res.x[1] + 1e-3 * rng.standard_normal(xk.size)
            params = {g: v * (1.0 + 1e-3 * rng.standard_normal(v.size)) for g, v in params.items()}
    it = np.array([max(r.sqp_iter, 1) for r in stats], dtype=float)

    def per_iter(vals):
        v = np.asarray(vals) / it * 1e3
        return float(np.median(v)), float(np.percentile(v, 99))

    t = [r.timing for r in stats]
    return {
        "iter": (float(np.mean(it)), float(np.mean([r.qp_iter for r in stats]) / np.mean(it))),
        "status": {
            k: sum(1 for r in stats if r.status_name == k)
            for k in sorted({r.status_name for r in stats})
        },
        "tot": per_iter([x.acados for x in t]),
        "lin": per_iter([x.lin for x in t]),
        "qp": per_iter([x.qp for x in t]),
        "reg": per_iter([x.reg for x in t]),
        "glue": per_iter([x.glue for x in t]),
        "python": per_iter([x.python for x in t]),
        "wall": (
            float(np.median([x.total for x in t]) * 1e3),
            float(np.percentile([x.total for x in t], 99) * 1e3),
        ),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solves", type=int, default=300)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--max-iter", type=int, default=3)
    ap.add_argument("--cone", action="store_true", help="add the 2x16 one-sided cone rows")
    ap.add_argument("--only", default="", help="comma-separated config labels to run")
    args = ap.parse_args()
    t0 = time.perf_counter()
    mp = build_problem(False, args.cone)
    uni = build_problem(True, args.cone)
    print(f"# built problems in {time.perf_counter() - t0:.1f} s: {mp}; {uni}")
    print(
        f"# stages (nx, nu, np, ny, nh): {[(s.nx, s.nu, s.np, s.ny, s.nh) for s in mp.stages[4:7]]}"
    )
    base = dict(max_iter=args.max_iter)
    plain = dict(adaptive_lm=False, qp_tol_strategy="FIXED", levenberg_marquardt=1e-4)
    configs = [
        ("mp  appB (adaptive LM+QPtol, PROJECT)", mp, dict(base)),
        ("mp  appB, NO_REGULARIZE", mp, dict(base, regularization="NO_REGULARIZE")),
        ("mp  plain SQP, PROJECT", mp, dict(base, **plain)),
        ("mp  plain SQP, NO_REGULARIZE", mp, dict(base, **plain, regularization="NO_REGULARIZE")),
        (
            "mp  SQP_RTI appB, NO_REGULARIZE",
            mp,
            dict(nlp_solver="SQP_RTI", regularization="NO_REGULARIZE"),
        ),
        ("uni appB (adaptive LM+QPtol, PROJECT)", uni, dict(base)),
        ("uni appB, NO_REGULARIZE", uni, dict(base, regularization="NO_REGULARIZE")),
        ("uni plain SQP, PROJECT", uni, dict(base, **plain)),
        ("uni plain SQP, NO_REGULARIZE", uni, dict(base, **plain, regularization="NO_REGULARIZE")),
    ]
    only = [s.strip() for s in args.only.split(",") if s.strip()]
    hdr = (
        f"{'configuration':40s} {'it/solve':>8s} {'qp_it/it':>8s} | ms per SQP iteration "
        f"median (p99): {'total':>13s} {'lin':>13s} {'qp':>13s} {'reg':>13s} "
        f"{'glue':>13s} {'python':>13s} | wall ms/solve | status"
    )
    print(hdr)
    for label, prob, kw in configs:
        if only and not any(o in label for o in only):
            continue
        r = run(prob, SolverOptions(**kw), args.solves, args.warmup)

        def f(key, r=r):
            return f"{r[key][0]:6.3f} ({r[key][1]:5.3f})"

        print(
            f"{label:40s} {r['iter'][0]:8.2f} {r['iter'][1]:8.2f} | {'':27s}"
            f"{f('tot')} {f('lin')} {f('qp')} {f('reg')} {f('glue')} {f('python')} | "
            f"{r['wall'][0]:6.2f} ({r['wall'][1]:5.2f}) | {r['status']}",
            flush=True,
        )


if __name__ == "__main__":
    main()
