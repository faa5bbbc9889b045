"""The controller's contact-event tick (cfmpc.controller.events): late touchdowns on ground
the plan does not expect."""

from __future__ import annotations

import numpy as np
import pytest

from cfmpc.config import load_config
from cfmpc.controller.events import ContactEvents
from cfmpc.controller.references import References
from cfmpc.gait.clock import EVENT_LATE, EVENT_TIMEOUT
from cfmpc.interfaces import ContactReading


@pytest.fixture(scope="module")
def events(heron, heron_kin) -> ContactEvents:
    cfg = load_config(overrides={"controller.contact_events": True})
    refs = References(heron, cfg, 4, 0.01, 1e3, np.zeros(4), kin=heron_kin)
    return ContactEvents(heron, cfg, refs, heron_kin)


def _walk_left_late(events: ContactEvents, heron, q: np.ndarray, t_end: float) -> list:
    """Ticks 0.80 .. t_end s with the left foot reading no force from its lift-off on (the
    left foot swings 0.9 .. 1.2 s); the (t, events) of each tick."""
    sched = events.references.sampler.schedule
    events.reset(heron.q_stand, np.zeros(heron.nv))
    out = []
    for k in range(80, int(round(t_end * 100)) + 1):
        t = 0.01 * k
        f = np.where(sched.contact(t), 150.0, 0.0)
        f[0] = 0.0 if t >= 0.9 - 1e-9 else f[0]
        events.tick(t, q, np.zeros(heron.nv), ContactReading(f))
        out.append((t, events.last[1].copy()))
    return out


def test_a_sole_held_above_its_sinking_landing_reference_touches_down(events, heron):
    """A swing foot that stands on the ground during the wait for its late touchdown (no
    force: the plan gives a swing foot none) is down once its sole stays touchdown_height
    above the sinking landing reference: a late touchdown, not a timeout, and a foothold."""
    cfg = events.cfg.controller
    q = heron.q_stand.copy()
    q[2] += 0.012  # the soles 12 mm up: the ground is higher than the estimate
    log = _walk_left_late(events, heron, q, 1.40)
    late = [t for t, e in log if e[0] == EVENT_LATE]
    assert not [t for t, e in log if e[0] == EVENT_TIMEOUT]
    # the wait starts touchdown_tolerance after 1.2 s; the reference sinks from 0 and the
    # sole (12 mm up) lags it by touchdown_height 10 mm at once
    assert len(late) == 1 and 1.2 + cfg.touchdown_tolerance - 1e-9 <= late[0] < 1.26
    assert events.foothold[0, 2] == pytest.approx(0.012, abs=1e-3)
    assert events.terrain.points[-1, 2] == pytest.approx(0.012, abs=1e-3)


def test_a_timed_out_wait_adds_the_foothold(events, heron):
    """A sole that follows its sinking landing reference down without a reading of force
    waits max_touchdown_delay; the timeout leaves the foot where it is, a foothold."""
    cfg = events.cfg.controller
    sched = events.references.sampler.schedule
    events.reset(heron.q_stand, np.zeros(heron.nv))
    q = heron.q_stand.copy()
    timeouts = []
    n = len(events.terrain.points)
    for k in range(80, 141):
        t = 0.01 * k
        f = np.where(sched.contact(t), 150.0, 0.0)
        f[0] = 0.0 if t >= 0.9 - 1e-9 else f[0]
        # the sole keeps to the landing reference (as low as the plan asks)
        q[2] = heron.q_stand[2] + events.references.ground["landing"][0, 0]
        events.tick(t, q, np.zeros(heron.nv), ContactReading(f))
        if events.last[1][0] == EVENT_TIMEOUT:
            timeouts.append(t)
    assert len(timeouts) == 1
    assert timeouts[0] == pytest.approx(1.2 + cfg.max_touchdown_delay, abs=0.011)
    assert len(events.terrain.points) > n
    assert events.foothold[0, 2] < -0.01  # the sole sank with the reference


def test_a_tilted_sole_touches_the_ground_at_its_lowest_corner(events, heron):
    """A sole pitched toe-down against the estimated ground (a landing on a lower level)
    touches it at its toe: the foothold is that corner, half a foot length ahead and below the
    sole's centre; a level sole on the flat floor's plane rests at its centre."""
    q = heron.q_stand.copy()
    a = 0.1
    q[3:7] = [0.0, np.sin(a / 2), 0.0, np.cos(a / 2)]  # base pitch +0.1 rad: toes down
    p, _ = events.sole_kinematics(q, np.zeros(heron.nv))
    events.reset(heron.q_stand, np.zeros(heron.nv))  # the flat floor's plane
    np.testing.assert_array_equal(events.contact_point(heron.q_stand, 0, p[0]), p[0])
    c = events.contact_point(q, 0, p[0])
    half = 0.5 * heron.foot_size["left"][0]
    assert c[2] == pytest.approx(p[0, 2] - half * np.sin(a), abs=2e-3)
    assert c[0] > p[0, 0] + 0.9 * half * np.cos(a)
