"""What a controller and the simulation that runs it agree on: :class:`TickResult` (one tick's
output), :class:`ContactReading` (what the feet's force sensors measure) and
:class:`ControllerLike` (``reset`` / ``step``).

States are in Pinocchio's conventions (q: nq = 7 + nj with the base quaternion [x, y, z, w],
v: nv = 6 + nj with the base twist in the base frame). The controller (producer) and the
simulation (consumer) both import this bottom-layer module; it imports numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = ["TickResult", "ContactReading", "ControllerLike"]


def _both_down() -> NDArray[np.bool_]:
    return np.ones(2, dtype=bool)


@dataclass(frozen=True)
class ContactReading:
    """One tick's foot force sensor readings, what a robot measures at its soles.

    normal_force: (2,) normal force on each sole (left, right), along the sole's normal (N),
    positive pushing the foot up; NaN for a foot without a reading (its contact is then
    judged from the kinematics alone).
    """

    normal_force: NDArray[np.float64]

    def __post_init__(self) -> None:
        f = np.asarray(self.normal_force, dtype=float)
        if f.shape != (2,):
            raise ValueError(f"ContactReading.normal_force: expected shape (2,), got {f.shape}")
        object.__setattr__(self, "normal_force", f)


@dataclass
class TickResult:
    """What a controller returns for one tick.

    tau: joint torques (nj,), joint order of the robot (N m); ok: False when a fallback
    produced tau; status: solver status code (-); sqp_iter: SQP iterations run (-);
    cost: NLP cost (-); solve_s: wall time of the whole step (s); timing: named parts of
    solve_s (s); fallback: reason when a fallback was used, else None; predicted: predicted
    trajectories, e.g. "x_wb" (n_wb + 1, 36), "x_srb" (n_srb + 1, 18), "u_wb", "u_srb" (any
    arrays; all are logged); contact_plan: planned contact now, (2,) bool (left, right);
    stats: solver statistics of fixed shape (e.g. "qp_iter": HPIPM iterations of each SQP
    iteration, NaN where none ran), logged.
    """

    tau: NDArray[np.float64]
    ok: bool = True
    status: int = 0
    sqp_iter: int = 0
    cost: float = math.nan
    solve_s: float = math.nan
    timing: dict[str, float] = field(default_factory=dict)
    fallback: str | None = None
    predicted: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    contact_plan: NDArray[np.bool_] = field(default_factory=_both_down)
    stats: dict[str, NDArray[np.float64]] = field(default_factory=dict)


@runtime_checkable
class ControllerLike(Protocol):
    """A torque controller: reset once, then one ``step`` per control tick.

    t: simulated time (s); q (nq,), v (nv,): measured Pinocchio state (m, rad, m/s, rad/s).
    A controller whose ``step`` also takes a ``contact`` keyword (a :class:`ContactReading`,
    default None) receives the foot force readings of the tick from the simulation.
    """

    def reset(self, t: float, q: np.ndarray, v: np.ndarray) -> None:
        """Prepare for a run starting at time t (s) in state (q, v)."""
        ...

    def step(self, t: float, q: np.ndarray, v: np.ndarray) -> TickResult:
        """Compute the torques for the tick starting at time t (s)."""
        ...
