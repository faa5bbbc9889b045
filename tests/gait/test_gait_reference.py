"""Horizon references on the paper's non-uniform node times; approach flags; base refs."""

from __future__ import annotations

import numpy as np
import pytest

from cfmpc.config import Config, HorizonConfig, TargetConfig
from cfmpc.errors import ConfigError
from cfmpc.gait import ContactSchedule, HorizonSampler, NodeKind, swing_arc

PAPER_OFFSETS = [0.0, 0.02, 0.04, 0.06, 0.08, 0.10, 0.2, 0.3, 0.4, 0.5, 0.6]
STAND = 0.72  # standing base height used when target.base_height is None (m)


def _sampler(cfg, **kw):
    return HorizonSampler.from_config(cfg.gait, cfg.horizon, cfg.target, **kw)


@pytest.fixture(scope="module")
def cfg() -> Config:
    return Config()


@pytest.fixture(scope="module")
def sampler(cfg: Config) -> HorizonSampler:
    return _sampler(cfg, standing_height=STAND)


def test_paper_node_times_and_kinds(sampler: HorizonSampler) -> None:
    ref = sampler.sample(1.234)
    np.testing.assert_allclose(ref.t, 1.234 + np.array(PAPER_OFFSETS), atol=1e-12)
    np.testing.assert_allclose(ref.dt, [0.02] * 5 + [0.1] * 5 + [0.0])
    kinds = [NodeKind.WB] * 5 + [NodeKind.TRANSITION] + [NodeKind.SRB] * 4 + [NodeKind.TERMINAL]
    assert ref.kind.tolist() == kinds
    for a in (ref.contact, ref.approach, ref.foot_height, ref.foot_vz, ref.swing_phase):
        assert a.shape == (11, 2)
    assert ref.base_vel.shape == (11, 6) and ref.base_height.shape == (11,)


def test_contact_is_the_schedule_at_node_start_times(cfg: Config, sampler: HorizonSampler) -> None:
    sched = ContactSchedule.from_config(cfg.gait)
    for t0 in np.arange(0.0, 2.0, 0.01):
        ref = sampler.sample(t0)
        np.testing.assert_array_equal(ref.contact, sched.contact(ref.t))
        h, vz = swing_arc(sched.swing_phase(ref.t), cfg.gait.swing_height, sched.swing_time)
        np.testing.assert_array_equal(ref.foot_height, h)
        np.testing.assert_array_equal(ref.foot_vz, vz)
        assert np.all(ref.foot_height[ref.contact] == 0) and np.all(ref.foot_vz[ref.contact] == 0)


def test_known_tick_t0_zero(sampler: HorizonSampler) -> None:
    ref = sampler.sample(0.0)
    # left lifts off at 0.1 s (row 5 starts exactly there: swing), touches down at 0.4 s
    assert ref.contact[:, 0].tolist() == [1, 1, 1, 1, 1, 0, 0, 0, 1, 1, 1]
    assert ref.contact[:, 1].tolist() == [1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0]
    assert not ref.approach.any()  # no touchdown within the WB rows
    np.testing.assert_allclose(ref.foot_height[6:8, 0], 64 * 0.03 * (1 / 3 * 2 / 3) ** 3)


def test_approach_exactly_one_wb_step_before_touchdown(
    cfg: Config, sampler: HorizonSampler
) -> None:
    sched = ContactSchedule.from_config(cfg.gait)
    dt_wb, n_wb = cfg.horizon.dt_wb, cfg.horizon.n_wb
    seen = 0
    for t0 in np.arange(0.0, 1.6, 0.001):
        ref = sampler.sample(t0)
        wb = slice(0, n_wb + 1)
        swing_now = ~ref.contact[wb]
        down_next = sched.contact(ref.t[wb] + dt_wb)
        np.testing.assert_array_equal(ref.approach[wb], swing_now & down_next)
        assert not ref.approach[n_wb + 1 :].any()  # SRB rows: never
        assert ref.approach.sum(axis=0).max() <= 1  # one approach node per foot and touchdown
        assert np.all(ref.time_to_touchdown[ref.approach] <= dt_wb + 1e-9)
        seen += int(ref.approach.any())
    assert seen > 0


def test_approach_at_exact_grid(sampler: HorizonSampler) -> None:
    ref = sampler.sample(0.3)  # WB nodes 0.30 .. 0.40, left touchdown at 0.40
    assert ref.approach[:, 0].tolist() == [0, 0, 0, 0, 1] + [0] * 6
    assert ref.contact[5, 0] and not ref.contact[4, 0]
    assert sampler.sample(0.38).approach[0, 0]
    assert not sampler.sample(0.3799).approach[0, 0]  # two WB steps ahead: still swing
    assert not sampler.sample(0.4).approach.any()  # touchdown instant: contact


def test_base_references(cfg: Config, sampler: HorizonSampler) -> None:
    ref = sampler.sample(0.5)
    np.testing.assert_array_equal(ref.base_vel, np.tile([0.3, 0, 0, 0, 0, 0], (11, 1)))
    np.testing.assert_array_equal(ref.base_height, np.full(11, STAND))
    np.testing.assert_allclose(ref.base_xy[:, 0], 0.3 * np.array(PAPER_OFFSETS))
    assert not ref.base_vel.flags.writeable and not ref.kind.flags.writeable
    own = _sampler(cfg.replace_dotted({"target.base_height": 0.65}))
    np.testing.assert_array_equal(own.sample(0.0).base_height, np.full(11, 0.65))
    with pytest.raises(ConfigError, match="target.base_height"):
        _sampler(cfg)


def test_turning_base_references(cfg: Config) -> None:
    target = TargetConfig(vx=0.3, vy=0.1, wz=0.5, base_height=0.7)
    s = HorizonSampler(
        ContactSchedule.from_config(cfg.gait), cfg.horizon, target, swing_height=0.03
    )
    ref = s.sample(0.0)
    tau = np.array(PAPER_OFFSETS)
    np.testing.assert_allclose(ref.base_yaw, 0.5 * tau)
    # the planar path's velocity is the body velocity rotated by the yaw
    eps = 1e-6
    t2 = HorizonSampler(
        ContactSchedule(),
        HorizonConfig(dt_wb=0.02 + eps, dt_srb=0.1 + 5 * eps),
        target,
        swing_height=0.03,
    ).sample(0.0)
    vel = (t2.base_xy[1:5] - ref.base_xy[1:5]) / (eps * np.arange(1, 5))[:, None]
    c, s_ = np.cos(0.5 * tau[1:5]), np.sin(0.5 * tau[1:5])
    np.testing.assert_allclose(vel[:, 0], 0.3 * c - 0.1 * s_, atol=1e-5)
    np.testing.assert_allclose(vel[:, 1], 0.3 * s_ + 0.1 * c, atol=1e-5)


def test_whole_body_only_and_standing(cfg: Config) -> None:
    wb = _sampler(cfg.replace_dotted({"horizon.alpha": 1.0}), standing_height=STAND)
    ref = wb.sample(0.0)
    assert ref.kind.tolist() == [NodeKind.WB] * 10 + [NodeKind.TRANSITION]
    np.testing.assert_allclose(ref.t, 0.02 * np.arange(11), atol=1e-15)
    stand = _sampler(cfg.replace_dotted({"gait.kind": "stand"}), standing_height=STAND)
    ref = stand.sample(3.0)
    assert ref.contact.all() and not ref.approach.any() and not ref.foot_height.any()


def test_alpha_sweep_node_counts(cfg: Config) -> None:
    for k in range(1, 11):
        c = cfg.replace_dotted({"horizon.alpha": k / 10})
        ref = _sampler(c, standing_height=STAND).sample(0.0)
        assert ref.t.shape == (11,)
        assert (ref.kind == NodeKind.WB).sum() == k
        assert ref.t[-1] == pytest.approx(k * 0.02 + (10 - k) * 0.1)


def test_set_target_equals_a_sampler_built_with_that_target(cfg: Config) -> None:
    target = TargetConfig(vx=0.2, vy=-0.1, wz=0.4, base_height=0.7)
    built = HorizonSampler(
        ContactSchedule.from_config(cfg.gait), cfg.horizon, target, swing_height=0.03
    )
    changed = HorizonSampler(
        ContactSchedule.from_config(cfg.gait),
        cfg.horizon,
        TargetConfig(base_height=0.7),
        swing_height=0.03,
    )
    before = changed.sample(0.37)
    changed.set_target(0.2, -0.1, 0.4)
    assert changed.target == (0.2, -0.1, 0.4)
    a, b = built.sample(0.37), changed.sample(0.37)
    for name in ("base_vel", "base_yaw", "base_xy", "base_height", "contact", "foot_height"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert not np.array_equal(before.base_vel, b.base_vel)
    assert not b.base_xy.flags.writeable
    with pytest.raises(ConfigError, match="target.wz"):
        changed.set_target(0.1, 0.0, float("nan"))
    assert changed.target == (0.2, -0.1, 0.4)  # a refused command changes nothing
