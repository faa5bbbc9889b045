"""Periodic biped contact schedule, vectorised over arrays of times.

Timing (reading of the paper's "per-foot stance time 0.5 s, double support 0.1 s"): each foot is
in contact for ``stance_time`` per cycle, and that stance spans the foot's own single support
plus BOTH neighbouring double supports. So, with ``ds = double_support_time``::

    swing time  = single support = stance_time - 2 ds          (0.3 s)
    cycle       = 2 (single support + ds) = stance + swing     (0.8 s)

The run starts in double support for ``initial_double_support_time`` (``t_init``); then, with
``tau`` the time since the first lift-off, modulo the cycle::

    tau in [0, swing)                  first swing foot in the air
    tau in [swing, swing + ds)         double support
    tau in [cycle/2, cycle/2 + swing)  other foot in the air
    tau in [cycle/2 + swing, cycle)    double support

Intervals are half-open: at the lift-off instant the foot is already in swing, at the touchdown
instant it is already in contact. Times within 1e-9 s of an event are snapped to it, so stage
times built as ``t0 + k dt`` give exact flags. Feet are indexed 0 = left, 1 = right.
"""

from __future__ import annotations

from typing import Literal

import casadi as ca
import numpy as np

from cfmpc.gait.config import GaitConfig

__all__ = ["LEFT", "RIGHT", "EVENT_TOL", "ContactSchedule", "ScheduleState"]

LEFT = 0
RIGHT = 1
#: Event snapping tolerance (s).
EVENT_TOL = 1e-9


class ScheduleState:
    """Everything the schedule knows at times ``t`` (shape ``(...)``); arrays are ``(..., 2)``."""

    __slots__ = ("contact", "swing_phase", "time_to_touchdown", "time_since_liftoff")

    def __init__(
        self,
        contact: np.ndarray,
        swing_phase: np.ndarray,
        time_to_touchdown: np.ndarray,
        time_since_liftoff: np.ndarray,
    ) -> None:
        self.contact = contact
        """Foot in contact (bool)."""
        self.swing_phase = swing_phase
        """Phase in swing s in [0, 1] (0 at lift-off, 1 at touchdown); 0 for feet in contact."""
        self.time_to_touchdown = time_to_touchdown
        """Time until the foot's next touchdown (s); inf when standing."""
        self.time_since_liftoff = time_since_liftoff
        """Time since the foot's last lift-off (s); inf before its first lift-off."""


class ContactSchedule:
    """Periodic two-foot contact schedule starting in double support (times in s)."""

    def __init__(
        self,
        stance_time: float = 0.5,
        double_support_time: float = 0.1,
        *,
        initial_double_support_time: float = 0.1,
        first_swing_foot: Literal["left", "right"] = "left",
        walking: bool = True,
    ) -> None:
        swing = stance_time - 2.0 * double_support_time
        if not (swing > 0.0 and double_support_time >= 0.0 and initial_double_support_time >= 0.0):
            raise ValueError(
                f"need stance_time > 2 double_support_time >= 0 and initial double support >= 0, "
                f"got {stance_time}, {double_support_time}, {initial_double_support_time} s"
            )
        self.stance_time = float(stance_time)
        self.double_support_time = float(double_support_time)
        self.initial_double_support_time = float(initial_double_support_time)
        self.first_swing_foot = first_swing_foot
        self.walking = bool(walking)
        self.swing_time = float(swing)
        """Swing (= single-support) duration (s)."""
        self.cycle_time = self.stance_time + self.swing_time
        """Gait period (s)."""
        first = LEFT if first_swing_foot == "left" else RIGHT
        shift = np.empty(2)
        shift[first] = 0.0
        shift[1 - first] = 0.5 * self.cycle_time
        self._liftoff0 = shift + self.initial_double_support_time
        """First lift-off time of each foot (s)."""

    @classmethod
    def from_config(cls, gait: GaitConfig) -> ContactSchedule:
        """The schedule of a :class:`~cfmpc.gait.config.GaitConfig`."""
        return cls(
            gait.stance_time,
            gait.double_support_time,
            initial_double_support_time=gait.initial_double_support_time,
            first_swing_foot=gait.first_swing_foot,
            walking=gait.kind == "walk",
        )

    def first_liftoff(self) -> np.ndarray:
        """First lift-off time of each foot (s), shape (2,)."""
        return self._liftoff0.copy()

    def state(self, t: float | np.ndarray) -> ScheduleState:
        """Contact, swing phase and event timing at times ``t`` (s); arrays ``(..., 2)``."""
        t = np.asarray(t, dtype=float)
        shape = (*t.shape, 2)
        if not self.walking:
            inf = np.full(shape, np.inf)
            return ScheduleState(np.ones(shape, bool), np.zeros(shape), inf, inf.copy())
        u = t[..., None] - self._liftoff0  # time since the first lift-off of each foot
        started = u >= -EVENT_TOL
        tau = np.mod(u + EVENT_TOL, self.cycle_time) - EVENT_TOL  # in [-tol, cycle - tol)
        swing = started & (tau < self.swing_time - EVENT_TOL)
        tau0 = np.maximum(tau, 0.0)
        phase = np.where(swing, np.minimum(tau0 / self.swing_time, 1.0), 0.0)
        to_liftoff = np.where(started, self.cycle_time - tau0, -u)
        to_touchdown = np.where(swing, self.swing_time - tau0, to_liftoff + self.swing_time)
        since_liftoff = np.where(started, tau0, np.inf)
        return ScheduleState(~swing, phase, to_touchdown, since_liftoff)

    def state_sx(self, t: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """:meth:`state` of a column of symbolic times ``t`` (n x 1): (contact as 1.0 / 0.0,
        swing phase, time to touchdown), each n x 2, the same operations as :meth:`state`
        (for u >= -EVENT_TOL, where it is used, C's fmod is numpy's mod)."""
        n = t.shape[0]
        cols: list[list[ca.SX]] = [[], [], []]
        for foot in (LEFT, RIGHT):
            if not self.walking:
                cols[0].append(ca.SX.ones(n, 1))
                cols[1].append(ca.SX.zeros(n, 1))
                cols[2].append(ca.SX(ca.DM.inf(n, 1)))
                continue
            u = t - float(self._liftoff0[foot])
            started = u >= -EVENT_TOL
            tau = ca.fmod(u + EVENT_TOL, self.cycle_time) - EVENT_TOL
            swing = ca.logic_and(started, tau < self.swing_time - EVENT_TOL)
            tau0 = ca.fmax(tau, 0.0)
            phase = ca.if_else(swing, ca.fmin(tau0 / self.swing_time, 1.0), 0.0)
            to_liftoff = ca.if_else(started, self.cycle_time - tau0, -u)
            to_touchdown = ca.if_else(swing, self.swing_time - tau0, to_liftoff + self.swing_time)
            cols[0].append(ca.if_else(swing, 0.0, 1.0))
            cols[1].append(phase)
            cols[2].append(to_touchdown)
        return tuple(ca.horzcat(*c) for c in cols)  # type: ignore[return-value]

    def contact(self, t: float | np.ndarray) -> np.ndarray:
        """Contact flags at times ``t`` (s): bool array ``(..., 2)`` (left, right)."""
        return self.state(t).contact

    def swing_phase(self, t: float | np.ndarray) -> np.ndarray:
        """Phase in swing s in [0, 1] at ``t`` (s), ``(..., 2)``; 0 for feet in contact."""
        return self.state(t).swing_phase

    def time_to_touchdown(self, t: float | np.ndarray) -> np.ndarray:
        """Time until each foot's next touchdown (s), ``(..., 2)``."""
        return self.state(t).time_to_touchdown

    def time_since_liftoff(self, t: float | np.ndarray) -> np.ndarray:
        """Time since each foot's last lift-off (s), ``(..., 2)``; inf before the first one."""
        return self.state(t).time_since_liftoff
