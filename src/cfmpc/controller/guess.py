"""The warm start's re-expression: the previous plan's states moved from the chart around the
old linearization point to the chart around the new one, as one compiled function.

A state's base part (position m, rotation vector rad) and joint part are local coordinates
around q0 (:func:`cfmpc.lie.rechart` is the matrix-based reference); velocities, SRB feet and
inputs do not depend on the chart and are kept.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

from cfmpc.kinematics import quat_exp_sx, quat_log_sx, quat_matrix_sx, quat_mul_sx

__all__ = ["rechart_function"]


def rechart_function(n: int, nq: int, base_offsets: Sequence[int],
                     joint_offsets: Sequence[int]
                     ) -> tuple[ca.Function, list[tuple[int, ...]], list[tuple[int, ...]]]:
    """(function, input shapes, output shapes) of x -> x' for a concatenated state vector x
    (n,) whose stages have their base [dp, dtheta] at ``base_offsets`` and their nq - 7
    joint coordinates at ``joint_offsets``: x' describes around q_new (nq) the states x
    describes around q_old (nq)."""
    x = ca.SX.sym("x", n)
    q_old = ca.SX.sym("q_old", nq)
    q_new = ca.SX.sym("q_new", nq)
    quat_old = q_old[3:7] / ca.norm_2(q_old[3:7])
    quat_new = q_new[3:7] / ca.norm_2(q_new[3:7])
    R_old, R_new = quat_matrix_sx(quat_old), quat_matrix_sx(quat_new)
    r = quat_mul_sx(ca.vertcat(-q_new[3:6], q_new[6]), q_old[3:7])
    r = r / ca.norm_2(r)
    shift = q_old[:3] - q_new[:3]
    out = [x[i] for i in range(n)]
    for o in base_offsets:
        p = ca.mtimes(R_new.T, ca.mtimes(R_old, x[o:o + 3]) + shift)
        th = quat_log_sx(quat_mul_sx(r, quat_exp_sx(x[o + 3:o + 6])))
        for i in range(3):
            out[o + i], out[o + 3 + i] = p[i], th[i]
    nj = nq - 7
    for o in joint_offsets:
        for i in range(nj):
            out[o + i] = x[o + i] + (q_old[7 + i] - q_new[7 + i])
    f = ca.Function("cfmpc_rechart", [x, q_old, q_new], [ca.vertcat(*out)],
                    ["x", "q_old", "q_new"], ["x_new"], {"cse": True})
    return f, [(n,), (nq,), (nq,)], [(n,)]
