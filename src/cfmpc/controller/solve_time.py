"""Modelled solve times (``controller.solve_time_model``): the time a tick would take on the
paper's computer, instead of the time it takes on this one.

``"measured"``: a tick's solve time is its wall time (:class:`~cfmpc.controller.Controller`
reports it as ``TickResult.solve_s``). ``"paper"``: it is modelled from the problem's size and
the tick's SQP iterations,

    T = sqp_iter * c * sum over the horizon's nodes of (nx_k + nu_k)^3,

and ``TickResult.solve_s`` (with ``controller.realtime``: the delay of the torque and the start
of the next tick, :mod:`cfmpc.sim.loop`) is T. The model rests on what Sec. III of the paper
states about its solve times, no more:

* linear in the SQP iterations, no fixed part (Fig. 2: "increases linearly with the number of
  iterations"; 3 iterations meet the 10 ms budget at alpha = 0.5, so 4 would not: 10 / 4 <
  T / 3 < 10 / 3 ms per iteration, which the calibration below meets with 3.14 ms);
* independent of the step sizes (Fig. 4: "only a minor influence on the solve time");
* growing with N_wb at fixed N (Fig. 3) through the nodes' sizes: a node's share is the cube
  of its QP variables nx + nu, the order of the Riccati recursion's work per node in HPIPM
  (an assumption: the paper gives no per-stage figures);
* calibrated on the paper's own problem (HyPer-2, 12 actuated joints: WB nodes nx = 36, nu =
  24; the transition node 36 / 0; SRB nodes 18 / 18; the terminal node 18 / 0) so that with
  N = 10 and 3 iterations T = 10 ms halfway between N_wb = 5 and N_wb = 6 (Fig. 3: alpha =
  0.5 met the 10 ms budget, alpha = 0.6 did not).

The problem modelled is the controller's own (its nodes' nx, nu), so for a 12-joint robot the
paper's figures come out: alpha 0.1 .. 0.9 -> 4.8 .. 14.1 ms, 0.5 -> 9.4 ms, 0.6 -> 10.6 ms,
alpha = 1 (10 WB nodes) 15.2 ms. A failed solve that reports no iterations counts
``solver.max_iter``. The model is deterministic: a realtime run under it does not depend on
the machine or its load.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = [
    "PAPER_BUDGET_S",
    "PAPER_SQP_ITER",
    "node_weight",
    "paper_iteration_s",
    "paper_reference_nodes",
]

#: The paper's solve-time budget at 100 Hz (s), Sec. III.
PAPER_BUDGET_S = 0.010
#: SQP iterations per tick of the paper's budget figure (Sec. III, Fig. 2).
PAPER_SQP_ITER = 3
#: The paper's horizon N (Fig. 3) and the whole-body node counts that met (5) and missed (6)
#: the budget there.
PAPER_N = 10
PAPER_N_WB_MET, PAPER_N_WB_MISSED = 5, 6
#: HyPer-2's actuated joints (Sec. III).
PAPER_NJ = 12


def node_weight(nx: int, nu: int) -> float:
    """One node's share of an SQP iteration's work: (nx + nu)^3."""
    return float(nx + nu) ** 3


def paper_reference_nodes(n_wb: int, n: int = PAPER_N, nj: int = PAPER_NJ
                          ) -> list[tuple[int, int]]:
    """(nx, nu) of every node of the paper's problem with ``n_wb`` WB stages out of ``n``:
    WB stages, the transition node, the SRB stages, the terminal node."""
    nv = nj + 6
    wb, transition, srb, terminal = (2 * nv, nj + 12), (2 * nv, 0), (18, 18), (18, 0)
    return [wb] * n_wb + [transition] + [srb] * (n - n_wb) + [terminal]


def _weight(nodes: Iterable[tuple[int, int]]) -> float:
    return sum(node_weight(nx, nu) for nx, nu in nodes)


def paper_iteration_s(nodes: Iterable[tuple[int, int]]) -> float:
    """Modelled time of one SQP iteration (s) on the problem with nodes ``nodes`` ((nx, nu)
    each, in horizon order): c times the nodes' weights, c from the paper's calibration."""
    ref = 0.5 * (_weight(paper_reference_nodes(PAPER_N_WB_MET))
                 + _weight(paper_reference_nodes(PAPER_N_WB_MISSED)))
    return PAPER_BUDGET_S / PAPER_SQP_ITER * _weight(nodes) / ref
