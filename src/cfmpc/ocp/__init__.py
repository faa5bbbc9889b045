"""Multi-phase optimal-control problem descriptions (pure CasADi, no acados).

Build stage models with named layouts, cost terms and constraint blocks (each in the cheapest
solver form its expression allows), chain them into phases and a terminal stage, and hand the
:class:`Problem` to :class:`cfmpc.solver.Solver` (acados) or solve it with IPOPT via
:func:`solve_ipopt` for reference.
"""

from cfmpc.ocp.blocks import KINDS, ConstraintBlock, ResidualBlock, SlackSpec
from cfmpc.ocp.data import FIELDS, ProblemData
from cfmpc.ocp.ipopt import IpoptResult, solve_ipopt
from cfmpc.ocp.layout import Layout
from cfmpc.ocp.model import StageModel
from cfmpc.ocp.problem import Phase, Problem, StageInfo

__all__ = [
    "Layout",
    "ResidualBlock",
    "SlackSpec",
    "ConstraintBlock",
    "KINDS",
    "StageModel",
    "Phase",
    "Problem",
    "ProblemData",
    "StageInfo",
    "IpoptResult",
    "solve_ipopt",
    "FIELDS",
]
