"""The terms of the cascaded-fidelity problem: one object per cost residual or constraint.

``WB_COSTS`` / ``WB_CONSTRAINTS`` (whole-body phase, eq. 6 and Sec. II-A) and ``SRB_COSTS`` /
``SRB_CONSTRAINTS`` (single-rigid-body phase, eqs. 9-13), the terms both use in
:mod:`~cfmpc.ocp.terms.shared`. The config's cost tables (:mod:`cfmpc.ocp.config`), the stage
models (:mod:`cfmpc.ocp.cascade`) and the controller's per-tick writing are derived from them.
"""

from cfmpc.ocp.terms.base import (
    JOINTS,
    Build,
    ConstraintDefinition,
    CostDefinition,
    WeightSpec,
    expand_weight,
    term_table,
)
from cfmpc.ocp.terms.srb import SRB_CONSTRAINTS, SRB_COSTS
from cfmpc.ocp.terms.wb import WB_CONSTRAINTS, WB_COSTS

__all__ = ["JOINTS", "Build", "ConstraintDefinition", "CostDefinition", "WeightSpec",
           "expand_weight", "term_table", "WB_COSTS", "WB_CONSTRAINTS", "SRB_COSTS",
           "SRB_CONSTRAINTS"]
