"""The controller's per-tick parts for tests: heron's cascade and a helper that writes one tick."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cfmpc.config import Config
from cfmpc.controller import Linearization, References, TermWriter
from cfmpc.kinematics import SymbolicKinematics
from cfmpc.ocp.cascade import build_models, build_problem


@dataclass
class Parts:
    """The controller's per-tick parts for one configuration (no solver)."""

    robot: Any
    cfg: Config
    kin: SymbolicKinematics
    models: Any
    problem: Any
    references: References
    lin: Linearization
    writer: TermWriter

    def tick(self, t: float, q: np.ndarray, v: np.ndarray):
        """(tick, data) of the tick at t from state (q, v)."""
        wb, srb = self.lin.update(q, v, srb=self.models.srb is not None)
        tick = self.references.tick(t, q, v, self.lin.jc, self.lin.sole_rot)
        data = self.problem.default_data()
        self.writer.write(data, tick, wb, srb)
        return tick, data


def make_parts(robot, cfg: Config, kin: SymbolicKinematics) -> Parts:
    models = build_models(robot, cfg, kin)
    problem = build_problem(models)
    values = kin.evaluate(robot.q_stand, np.zeros(robot.nv))
    nominal = np.concatenate([values[f"sole_position_body_{s}"][:2] for s in ("left", "right")])
    refs = References(robot, cfg, models.n_wb, models.dt_wb, models.geometry.fz_max, nominal,
                      kin=kin)
    return Parts(robot, cfg, kin, models, problem, refs, Linearization(robot),
                 TermWriter(problem, models))
