"""The event-driven gait clock: early touchdowns shift the schedule forward, late ones make
it wait (bounded), touchdowns on time leave it the periodic clock."""

import numpy as np
import pytest

from cfmpc.gait.clock import (
    EVENT_EARLY,
    EVENT_LATE,
    EVENT_ON_TIME,
    EVENT_TIMEOUT,
    HOLD_MARGIN,
    GaitClock,
)
from cfmpc.gait.schedule import LEFT, ContactSchedule

DT = 0.01


@pytest.fixture
def sched():
    # swing 0.3 s, cycle 0.8 s; the left foot lifts off at 0.1 s and is due down at 0.4 s
    return ContactSchedule(0.5, 0.1, initial_double_support_time=0.1)


def _clock(sched, max_delay=0.1):
    return GaitClock(sched, min_swing_phase=0.5, tolerance=0.02, max_delay=max_delay)


def _run(clock, sched, t_end, measured_of_t):
    """tau at every tick from 0 to t_end (s) with the measured contact of a function."""
    out = []
    for k in range(round(t_end / DT) + 1):
        t = k * DT
        out.append((t, clock.advance(t, measured_of_t(t, out)), clock.last_event.copy()))
    return out


def test_touchdowns_on_time_keep_the_periodic_clock(sched):
    clock = _clock(sched)
    ticks = _run(clock, sched, 2.0, lambda t, _: sched.contact(t))
    assert all(tau == t for t, tau, _ in ticks)  # bit for bit: tau is t itself
    assert clock.events[EVENT_ON_TIME] >= 4
    assert clock.events[EVENT_EARLY] == clock.events[EVENT_LATE] == 0


def test_an_early_touchdown_jumps_to_the_scheduled_one(sched):
    clock = _clock(sched)
    # the left foot lands at 0.33 s (phase 0.77), 0.07 s before its schedule
    def measured(t, _):
        c = sched.contact(t)
        if 0.33 - 1e-9 <= t < 0.4:
            c[LEFT] = True
        return c
    ticks = _run(clock, sched, 0.5, measured)
    t, tau, ev = ticks[33]
    assert ev[LEFT] == EVENT_EARLY
    assert tau == pytest.approx(0.4)  # the scheduled touchdown
    assert sched.contact(tau)[LEFT]  # stance from this tick on
    assert clock.offset == pytest.approx(0.07)
    # the schedule goes on shifted: the right foot lifts off 0.07 s earlier
    assert all(tau == pytest.approx(t + 0.07) for t, tau, _ in ticks[34:])


def test_a_touchdown_too_early_in_the_swing_is_not_accepted(sched):
    clock = _clock(sched)
    # a scuff at 0.15 s (phase 0.17) is before min_swing_phase
    def measured(t, _):
        c = sched.contact(t)
        if 0.15 - 1e-9 <= t < 0.17:
            c[LEFT] = True
        return c
    ticks = _run(clock, sched, 0.5, measured)
    assert clock.events[EVENT_EARLY] == 0 and all(tau == t for t, tau, _ in ticks)


def test_a_late_touchdown_holds_the_clock_until_contact(sched):
    clock = _clock(sched)
    # the left foot lands at 0.45 s, 0.05 s late
    def measured(t, _):
        c = sched.contact(t)
        if 0.4 - 1e-9 <= t < 0.45 - 1e-9:
            c[LEFT] = False
        return c
    ticks = _run(clock, sched, 0.6, measured)
    assert all(tau == t for t, tau, _ in ticks[40:42])  # within the tolerance: as scheduled
    for _t, tau, _ in ticks[42:45]:  # then waiting just before the touchdown, the foot in swing
        assert tau == pytest.approx(0.4 - HOLD_MARGIN, abs=1e-12)
        assert not sched.contact(tau)[LEFT]
    assert clock.events[EVENT_LATE] == 1 and ticks[45][2][LEFT] == EVENT_LATE
    assert ticks[45][1] == pytest.approx(0.4)
    assert clock.offset == pytest.approx(-0.05)
    assert all(tau == pytest.approx(t - 0.05) for t, tau, _ in ticks[46:])


def test_the_wait_for_a_late_touchdown_is_bounded(sched):
    clock = _clock(sched, max_delay=0.08)
    waits = []

    def measured(t, _):
        waits.append(clock.descent)
        c = sched.contact(t)
        c[LEFT] = c[LEFT] and t < 0.1  # the left foot never lands again
        return c
    ticks = _run(clock, sched, 0.6, measured)
    assert clock.events[EVENT_TIMEOUT] == 1
    assert ticks[48][2][LEFT] == EVENT_TIMEOUT  # 0.08 s after the scheduled 0.4 s
    assert max(waits) <= 0.08 + 1e-9
    assert clock.offset == pytest.approx(-0.08)
    assert sched.contact(ticks[48][1])[LEFT]  # then the schedule goes on: planned stance


def test_a_standing_gait_never_shifts():
    sched = ContactSchedule(0.5, 0.1, walking=False)
    clock = _clock(sched)
    assert all(tau == t for t, tau, _ in _run(clock, sched, 0.5, lambda t, _: np.zeros(2, bool)))
