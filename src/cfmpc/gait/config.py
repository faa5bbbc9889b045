"""The gait layer's config sections: the horizon's node grid, the gait, the commanded motion."""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np

from cfmpc.configlib import INT_TOL, Section, nonnegative, positive, require

__all__ = ["HorizonConfig", "GaitConfig", "TargetConfig"]


@dataclasses.dataclass(frozen=True, slots=True)
class HorizonConfig(Section):
    """Two-phase prediction horizon: ``n_wb`` whole-body steps, then ``n_srb`` SRB steps.

    ``alpha = n_wb / n`` (paper Sec. III). The split is ``n_wb = round(alpha * n)`` and
    ``alpha * n`` must BE an integer (within 1e-9): an alpha that does not hit an integer split is
    an error instead of being rounded silently, so the alpha reported by a sweep is the one run.
    ``n_wb >= 1`` always (the WB phase holds the measured state); ``alpha = 1`` means whole-body
    only (``n_srb = 0``). Paper: n = 10, alpha = 0.5 -> 5 WB + 5 SRB steps.

    Node times relative to the tick (s), ``n + 1`` distinct nodes: WB nodes
    ``k * dt_wb`` for ``k = 0..n_wb``, then SRB nodes ``n_wb * dt_wb + j * dt_srb`` for
    ``j = 1..n_srb``. Node ``n_wb`` is both the WB terminal (transition) node ``x_wb,N_wb`` and
    the SRB initial node ``x_srb,0 = f_t(x_wb,N_wb)`` (same time instant).
    """

    n: int = 10
    """Total number of shooting intervals ``N = n_wb + n_srb`` (-)."""
    alpha: float = 0.5
    """Whole-body fraction ``n_wb / n`` in (0, 1] (-)."""
    dt_wb: float = 0.02
    """Whole-body discretization step (s); at least ``sim.timestep`` (checked by
    :class:`cfmpc.config.Config`)."""
    dt_srb: float = 0.1
    """Single-rigid-body discretization step (s); at least ``sim.timestep`` when there are SRB
    stages."""

    def validate(self) -> None:
        """Check n >= 1, alpha in (0, 1] with an integer split, positive steps."""
        require(self.n >= 1, "n", f"must be >= 1, got {self.n}")
        require(0.0 < self.alpha <= 1.0, "alpha", f"must be in (0, 1], got {self.alpha!r}")
        split = self.alpha * self.n
        require(
            abs(split - round(split)) <= INT_TOL * self.n,
            "alpha",
            f"alpha * n = {self.alpha!r} * {self.n} = {split!r} is not an integer number of "
            "whole-body steps",
        )
        require(round(split) >= 1, "alpha", f"gives n_wb = {round(split)}, need >= 1")
        positive(self.dt_wb, "dt_wb")
        positive(self.dt_srb, "dt_srb")

    @property
    def n_wb(self) -> int:
        """Number of whole-body intervals (-)."""
        return round(self.alpha * self.n)

    @property
    def n_srb(self) -> int:
        """Number of single-rigid-body intervals (-); 0 when alpha = 1."""
        return self.n - self.n_wb

    @property
    def duration(self) -> float:
        """Prediction horizon ``T = n_wb dt_wb + n_srb dt_srb`` (s)."""
        return self.n_wb * self.dt_wb + self.n_srb * self.dt_srb

    def node_times(self) -> np.ndarray:
        """The ``n + 1`` node times relative to the tick (s), shape ``(n + 1,)``."""
        t_wb = self.dt_wb * np.arange(self.n_wb + 1)
        t_srb = self.n_wb * self.dt_wb + self.dt_srb * np.arange(1, self.n_srb + 1)
        return np.concatenate([t_wb, t_srb])

    def node_dt(self) -> np.ndarray:
        """Length of the interval starting at each node (s), shape ``(n + 1,)``; 0 at the last."""
        return np.concatenate(
            [np.full(self.n_wb, self.dt_wb), np.full(self.n_srb, self.dt_srb), [0.0]]
        )


@dataclasses.dataclass(frozen=True, slots=True)
class GaitConfig(Section):
    """Periodic walking gait (see :class:`cfmpc.gait.ContactSchedule` for the exact timing).

    Reading of the paper's "per-foot stance time 0.5 s, double support 0.1 s": each foot is on
    the ground for ``stance_time`` per cycle, which spans its own single support and BOTH
    adjacent double supports. Hence swing = single support = ``stance_time - 2 ds`` (0.3 s) and
    cycle = stance + swing = ``2 (single support + ds)`` (0.8 s).
    """

    kind: Literal["walk", "stand"] = "walk"
    """``walk``: the periodic schedule; ``stand``: both feet always in contact."""
    stance_time: float = 0.5
    """Time each foot is in contact per gait cycle, both double supports included (s)."""
    double_support_time: float = 0.1
    """Duration of each double-support period (s); two per cycle."""
    initial_double_support_time: float = 0.1
    """The gait starts at t = 0 in double support for this long before the first lift-off (s)."""
    first_swing_foot: Literal["left", "right"] = "left"
    """The foot that lifts off first."""
    swing_height: float = 0.03
    """Apex clearance of the swing-foot height arc (m), reached at mid-swing."""
    approach_steps: int = 1
    """Swing stages within this many WB steps before touchdown are 'approach' stages (-)."""

    def validate(self) -> None:
        """Check positive times, a positive swing time and a non-negative clearance."""
        positive(self.stance_time, "stance_time")
        nonnegative(self.double_support_time, "double_support_time")
        nonnegative(self.initial_double_support_time, "initial_double_support_time")
        require(
            self.swing_time > 0.0,
            "double_support_time",
            f"swing time = stance_time - 2 * double_support_time = {self.swing_time!r} s, "
            "must be > 0",
        )
        nonnegative(self.swing_height, "swing_height")
        require(
            self.approach_steps >= 0,
            "approach_steps",
            f"must be >= 0, got {self.approach_steps}",
        )

    @property
    def swing_time(self) -> float:
        """Swing duration of one foot = single-support duration (s)."""
        return self.stance_time - 2.0 * self.double_support_time

    @property
    def cycle_time(self) -> float:
        """Gait period: two steps (s)."""
        return self.stance_time + self.swing_time


@dataclasses.dataclass(frozen=True, slots=True)
class TargetConfig(Section):
    """Walking command. Velocities are in the base (heading) frame; a walking gait must be able
    to reach them within the feet's reachability boxes (checked by :class:`cfmpc.config.Config`:
    a standing foot's travel relative to the base during ``gait.stance_time`` fits in
    ``constraints.reach_<side>``)."""

    vx: float = 0.3
    """Forward base velocity (m/s)."""
    vy: float = 0.0
    """Lateral base velocity (m/s)."""
    wz: float = 0.0
    """Yaw rate (rad/s)."""
    base_height: float | None = None
    """Base height reference (m); None: the robot's standing keyframe height."""

    def validate(self) -> None:
        """Check a positive base height when one is given."""
        if self.base_height is not None:
            positive(self.base_height, "base_height")


