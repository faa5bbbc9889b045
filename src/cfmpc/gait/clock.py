"""The event-driven gait clock: the phase state the controller advances, so that the contact
schedule follows the measured touchdowns instead of time alone.

The schedule (:class:`~cfmpc.gait.schedule.ContactSchedule`) is evaluated at the gait time
``tau = t + offset``; ``offset`` changes only at events, so without events the schedule is the
periodic clock of time ``t`` exactly. At each tick, with the foot contact measured (after the
detector's hysteresis, :mod:`cfmpc.controller.contact`):

* early touchdown: a foot the schedule swings, past ``min_swing_phase`` of its swing and
  off the ground earlier in this swing, is measured in contact more than ``tolerance`` before
  its scheduled touchdown: ``tau`` jumps forward to that touchdown (the foot is stance from
  this tick on, and the whole schedule moves with it);
* late touchdown: the scheduled touchdown of a swinging foot arrives and the foot is still
  not in contact ``tolerance`` after it: ``tau`` goes back to just before that touchdown and
  waits there (the foot stays a swing foot, its landing
  height reference sinks, :attr:`GaitClock.descent`) for at most ``max_delay``; a contact
  ends the wait, and so does the bound (the schedule then goes on as planned).

Events are counted and the last one is kept for the log (:attr:`GaitClock.last_event`).
"""

from __future__ import annotations

import numpy as np

from cfmpc.gait.schedule import ContactSchedule

__all__ = ["GaitClock", "EVENT_NONE", "EVENT_EARLY", "EVENT_LATE", "EVENT_ON_TIME",
           "EVENT_TIMEOUT", "HOLD_MARGIN"]

#: Event codes of :attr:`GaitClock.last_event` per foot.
EVENT_NONE, EVENT_ON_TIME, EVENT_EARLY, EVENT_LATE, EVENT_TIMEOUT = 0, 1, 2, 3, 4
#: How far before a touchdown the clock waits (s): more than the schedule's event snapping,
#: so the foot is still in swing at the waiting time.
HOLD_MARGIN = 1e-6


class GaitClock:
    """The gait time of a :class:`ContactSchedule` advanced by the measured contact (s).

    min_swing_phase: a touchdown counts only after this fraction of the swing (-);
    tolerance: an early touchdown closer than this to its schedule keeps it (s); max_delay:
    the longest wait for a late touchdown (s).
    """

    def __init__(self, schedule: ContactSchedule, *, min_swing_phase: float, tolerance: float,
                 max_delay: float) -> None:
        self.schedule = schedule
        self.min_swing_phase = float(min_swing_phase)
        self.tolerance = float(tolerance)
        self.max_delay = float(max_delay)
        self.reset()

    def reset(self) -> None:
        """Back to the periodic clock: no offset, no wait, nothing logged."""
        self.offset = 0.0
        """Gait time minus time (s): > 0 after early touchdowns, < 0 after waits."""
        self.waiting = -1
        """The foot whose late touchdown the clock waits for, -1 = none."""
        self.wait_time = 0.0
        """How long the clock has waited for it (s)."""
        self._wait_start = 0.0  # time (s) the wait began
        self._wait_tau = 0.0  # the touchdown's gait time (s)
        self._lifted = np.zeros(2, dtype=bool)  # off the ground since this swing began
        self._prev_td: np.ndarray | None = None  # last tick's touchdown gait time, inf standing
        self._due = np.full(2, np.inf)  # scheduled touchdowns not measured yet (gait time)
        self.last_event = np.zeros(2, dtype=np.int8)
        """Event of each foot at the last :meth:`advance` (EVENT_*)."""
        self.events = np.zeros(5, dtype=np.int64)
        """Count of each event code since the reset."""

    def tau(self, t: float) -> float:
        """The gait time at time t (s) without a new event."""
        return t + self.offset

    @property
    def descent(self) -> float:
        """How long the landing reference has been sinking (s): the wait so far."""
        return self.wait_time if self.waiting >= 0 else 0.0

    def _event(self, i: int, code: int) -> None:
        self.last_event[i] = code
        self.events[code] += 1

    def _remember(self, tau: float) -> float:
        """Keep the scheduled touchdowns seen at gait time tau for the next tick; tau."""
        st = self.schedule.state(tau)
        self._prev_td = np.where(st.contact, np.inf, tau + st.time_to_touchdown)
        return tau

    def advance(self, t: float, contact: np.ndarray) -> float:
        """The gait time of the tick at time t (s) with the measured contact (2,) bool; updates
        the offset, the wait and the events."""
        self.last_event[:] = EVENT_NONE
        sched = self.schedule
        if not sched.walking:
            return t + self.offset
        contact = np.asarray(contact, dtype=bool)
        if self.waiting >= 0:
            i = self.waiting
            self.wait_time = t - self._wait_start
            if not (contact[i] or self.wait_time >= self.max_delay - 1e-12):
                return self._wait_tau - HOLD_MARGIN
            # the wait ends: the foot touches down now
            self.offset = self._wait_tau - t
            self._event(i, EVENT_LATE if contact[i] else EVENT_TIMEOUT)
            self.waiting, self.wait_time = -1, 0.0
            self._lifted[i] = False
            return self._remember(t + self.offset)
        tau = t + self.offset
        st = sched.state(tau)
        swing = ~st.contact
        # touchdowns the schedule made since the last tick: on time, or late (wait)
        if self._prev_td is not None:
            for i in range(2):
                if np.isfinite(self._prev_td[i]) and self._prev_td[i] <= tau + 1e-12:
                    self._due[i] = self._prev_td[i]  # the schedule put the foot down
        for i in range(2):
            td = float(self._due[i])
            if not np.isfinite(td):
                continue
            if contact[i] or not self._lifted[i]:
                self._event(i, EVENT_ON_TIME)
                self._lifted[i], self._due[i] = False, np.inf
                continue
            if tau - td < self.tolerance - 1e-12:
                continue  # within the tolerance: the schedule's touchdown stands
            # late: wait just before the touchdown, counted from the scheduled one
            self._due[i] = np.inf
            self.waiting, self._wait_start, self._wait_tau = i, t - (tau - td), td
            self.wait_time = tau - td
            self._prev_td = None
            return td - HOLD_MARGIN
        self._lifted |= swing & ~contact
        self._lifted &= swing | np.isfinite(self._due)
        for i in range(2):
            if not swing[i]:
                continue
            ttd = float(st.time_to_touchdown[i])
            if (contact[i] and self._lifted[i] and st.swing_phase[i] >= self.min_swing_phase
                    and ttd > self.tolerance):
                self.offset += ttd
                self._event(i, EVENT_EARLY)
                self._lifted[i] = False
                return self._remember(t + self.offset)
        return self._remember(tau)
