"""The touchdown / lift-off detector on force traces (on time, early, late; hysteresis) and
its kinematic cues; the ground plane estimate from footholds."""

import math

import numpy as np
import pytest

from cfmpc.controller.contact import ContactDetector
from cfmpc.controller.terrain import TerrainEstimate
from cfmpc.gait.clock import EVENT_EARLY, EVENT_LATE, EVENT_ON_TIME, GaitClock
from cfmpc.gait.schedule import LEFT, ContactSchedule

WEIGHT = 300.0  # m g (N)
DT = 0.01


def _detector():
    return ContactDetector(WEIGHT, touchdown_force=0.1, liftoff_force=0.03,
                           touchdown_height=0.01, touchdown_speed=0.2)


def _no_kin():
    return np.zeros(2), np.zeros(2)


def _trace(t_lift, t_land, t_end=0.7, noise=0.0, seed=0):
    """A left-foot normal force trace (N): loaded, unloading over 20 ms to 0 at t_lift, in
    the air, loading over 30 ms from t_land, with noise; the right foot loaded."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, t_end + 1e-9, DT)
    f = np.full_like(t, 0.5 * WEIGHT)
    f = np.where(t >= t_lift - 0.02, np.clip((t_lift - t) / 0.02, 0, 1) * 0.5 * WEIGHT, f)
    f = np.where(t >= t_land, np.clip((t - t_land) / 0.03, 0, 1) * 0.5 * WEIGHT, f)
    f = f + noise * rng.standard_normal(t.size)
    return t, np.stack([f, np.full_like(f, 0.5 * WEIGHT)], axis=1)


def test_hysteresis_keeps_a_noisy_contact():
    det = _detector()
    # force noise around 20 N: above the lift-off threshold (9 N), below touchdown (30 N)
    flips = 0
    last = True
    for f in 20.0 + 8.0 * np.random.default_rng(1).uniform(-1, 1, 200):
        c = det.update(np.array([f, 150.0]), _no_kin)[0]
        flips += c != last
        last = c
    assert flips == 0 and last
    assert not det.update(np.array([5.0, 150.0]), _no_kin)[0]  # below 3 % m g: lifted off
    assert not det.update(np.array([25.0, 150.0]), _no_kin)[0]  # below 10 %: still in the air
    assert det.update(np.array([35.0, 150.0]), _no_kin)[0]  # touchdown


def test_a_rising_sole_is_not_a_touchdown():
    det = _detector()
    det.update(np.array([0.0, 150.0]), _no_kin)
    rising = lambda: (np.zeros(2), np.array([0.5, 0.0]))  # noqa: E731
    assert not det.update(np.array([100.0, 150.0]), rising)[0]
    assert det.update(np.array([100.0, 150.0]), _no_kin)[0]


def test_without_a_reading_the_kinematics_decide():
    det = _detector()
    nan = np.array([np.nan, 150.0])
    assert det.update(nan, lambda: (np.array([0.015, 0.0]), np.zeros(2)))[0]  # < 2 x 1 cm
    assert not det.update(nan, lambda: (np.array([0.03, 0.0]), np.zeros(2)))[0]
    assert not det.update(nan, lambda: (np.array([0.015, 0.0]), np.zeros(2)))[0]  # > 1 cm
    assert not det.update(nan, lambda: (np.array([0.005, 0.0]), np.array([0.4, 0])))[0]
    assert det.update(nan, lambda: (np.array([0.005, 0.0]), np.array([-0.1, 0])))[0]


@pytest.mark.parametrize(("t_land", "event", "shift"), [
    (0.40, EVENT_ON_TIME, 0.0),    # lands when scheduled
    (0.34, EVENT_EARLY, 0.05),     # 60 ms early: detected at the 0.35 s tick (force 50 N)
    (0.46, EVENT_LATE, -0.06),     # 60 ms late: detected at 0.46 s + the force ramp
])
def test_detector_and_clock_on_force_traces(t_land, event, shift):
    """A left step lifting off at 0.1 s (scheduled: 0.1 .. 0.4 s) landing at t_land: the
    detector's touchdown, the clock's event and its shift."""
    sched = ContactSchedule(0.5, 0.1, initial_double_support_time=0.1)
    clock = GaitClock(sched, min_swing_phase=0.5, tolerance=0.02, max_delay=0.1)
    det = _detector()
    t, f = _trace(0.1, t_land, noise=2.0)
    events, lifted_at, landed_at = [], None, None
    for k in range(t.size):
        c = det.update(f[k], _no_kin)
        if lifted_at is None and not c[LEFT]:
            lifted_at = t[k]
        if lifted_at is not None and landed_at is None and c[LEFT]:
            landed_at = t[k]
        clock.advance(t[k], c)
        if clock.last_event[LEFT]:
            events.append(clock.last_event[LEFT])
    assert lifted_at == pytest.approx(0.1)  # below 3 % of m g only once unloaded
    assert landed_at == pytest.approx(t_land + 0.01, abs=1e-9)  # 10 % of m g: one tick in
    assert events[0] == event
    expected = {EVENT_ON_TIME: 0.0, EVENT_EARLY: 0.4 - landed_at,
                EVENT_LATE: 0.4 - landed_at}[event]
    assert clock.offset == pytest.approx(expected, abs=1e-9)
    assert math.copysign(1.0, clock.offset or 1.0) == math.copysign(1.0, shift or 1.0)


def _estimate(**kw):
    args = dict(footholds=6, filter=1.0, tilt_max=0.3, tilt_min=0.02, depth=0.01)
    args.update(kw)
    return TerrainEstimate(**args)


def test_the_estimate_recovers_a_known_plane():
    """Footholds of a walk up a plane z = 0.02 + 0.08 x - 0.03 y with 1 mm noise."""
    a, b, c = 0.02, 0.08, -0.03
    rng = np.random.default_rng(5)
    est = _estimate(filter=0.5)
    for k in range(12):
        x, y = 0.15 * k, 0.1 if k % 2 else -0.1
        est.add(np.array([x, y, a + b * x + c * y + 0.001 * rng.standard_normal()]))
    assert est.plane[1:] == pytest.approx([b, c], abs=0.01)
    x, y = 1.9, 0.0  # the next step ahead
    assert est.raw_height(x, y) == pytest.approx(a + b * x + c * y, abs=0.003)
    roll, pitch = est.tilt(0.0)
    assert pitch == pytest.approx(-math.atan(b), abs=0.01)
    assert roll == pytest.approx(math.atan(c), abs=0.01)


def test_height_only_with_too_few_or_collinear_footholds():
    est = _estimate()
    est.add(np.array([0.0, 0.1, 0.03]))
    est.add(np.array([0.2, -0.1, 0.05]))
    assert est.plane[1:] == pytest.approx([0.0, 0.0])  # two points: a height
    assert 0.03 < est.raw_height(0.0, 0.0) < 0.05
    line = _estimate()
    for k in range(5):  # on one line (x axis): no slope across it is knowable
        line.add(np.array([0.1 * k, 0.0, 0.01 * k]))
    assert line.plane[1:] == pytest.approx([0.0, 0.0])


def test_the_floor_band_and_the_tilt_limits():
    est = _estimate(tilt_max=0.1)
    for k in range(4):
        est.add(np.array([0.1 * k, 0.1 * (-1) ** k, -0.004]))  # soles 4 mm in a flat floor
    assert est.height(0.5, 0.0) == 0.0  # the soft-contact band is the floor
    assert est.tilt(0.3) == (0.0, 0.0)
    steep = _estimate(tilt_max=0.1)
    for k in range(4):
        steep.add(np.array([0.1 * k, 0.1 * (-1) ** k, 0.5 * 0.1 * k]))
    assert math.hypot(*steep.plane[1:]) == pytest.approx(math.tan(0.1))
    deep = _estimate()
    deep.add(np.array([0.0, 0.0, -0.03]))
    assert deep.height(0.0, 0.0) == pytest.approx(-0.02)  # below the band: its depth off
