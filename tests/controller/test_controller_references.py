"""The per-tick references: base approach, differential IK, swing and SRB foot profiles."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from controller_parts import make_parts

from cfmpc.config import load_config
from cfmpc.controller import swing_xy_shape
from cfmpc.controller.reference_math import TICK_OUTPUTS


def _random_state(robot, rng):
    q = robot.q_stand.copy()
    q[7:] += rng.uniform(-0.2, 0.2, robot.nj)
    quat = pin.Quaternion(pin.exp3(rng.uniform(-0.3, 0.3, 3)))
    q[3:7] = quat.coeffs()
    return q, rng.normal(size=robot.nv)


def test_base_references_approach_the_targets_consistently(parts):
    """Height / roll / pitch references decay to the target with matching velocities, and
    are exactly the targets (zero velocity) at the target."""
    robot = parts.robot
    tau = parts.cfg.controller.approach_time
    assert tau is not None and tau > 0
    q = robot.q_stand.copy()
    q[2] += 0.02
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.03, -0.05, 0.2)).coeffs()
    tick, _ = parts.tick(1.0, q, np.zeros(robot.nv))
    ref, pose, vel = tick.gait, tick.pose, tick.vel_ref
    tk = ref.t - ref.t[0]
    target = ref.base_height[0]
    np.testing.assert_allclose(pose[:, 2], (target - q[2]) * (1.0 - np.exp(-tk / tau)),
                               atol=1e-12)
    R0 = pin.Quaternion(*q[[6, 3, 4, 5]]).matrix()  # Quaternion(w, x, y, z)
    vz_world = (vel[:, :3] @ R0.T)[:, 2]
    np.testing.assert_allclose(vz_world, (target - q[2]) / tau * np.exp(-tk / tau), atol=1e-12)
    # the reference rotation: yaw kept (plus the commanded yaw rate), tilt decaying
    for k in (0, 3, len(tk) - 1):
        R_ref = R0 @ pin.exp3(pose[k, 3:6])
        r, p, y = pin.rpy.matrixToRpy(R_ref)
        d = np.exp(-tk[k] / tau)
        assert (r, p) == pytest.approx((0.03 * d, -0.05 * d), abs=1e-9)
        assert y == pytest.approx(0.2 + ref.base_yaw[k], abs=1e-9)
    # planar velocity: the command, rotated into the base frame
    vx_world = (vel[:, :3] @ R0.T)[:, :2]
    cmd = ref.base_vel[:, :2] @ np.array([[np.cos(0.2), np.sin(0.2)],
                                          [-np.sin(0.2), np.cos(0.2)]])
    np.testing.assert_allclose(vx_world, cmd, atol=1e-12)
    # at the target: no correction
    q = robot.q_stand.copy()
    q[2] = target
    tick, _ = parts.tick(1.0, q, np.zeros(robot.nv))
    pose, vel = tick.pose, tick.vel_ref
    np.testing.assert_allclose(pose[:, 2:5], 0.0, atol=1e-12)
    np.testing.assert_allclose(vel[:, 2:5], 0.0, atol=1e-12)


def test_joint_velocity_reference_realises_the_base_and_foot_references(parts):
    """J_c(q0) [v_base_ref; v_joint_ref] = 0 for a standing sole and = the swing reference
    (no rotation) for a swinging one."""
    robot, m = parts.robot, parts.models
    rng = np.random.default_rng(4)
    for t in (0.05, 0.2, 0.37, 0.62):  # double support, left swing, left approach, right swing
        q, v = _random_state(robot, rng)
        tick, data = parts.tick(t, q, v)
        y = m.wb.y_layout
        terms = robot.whole_body_terms(q, v)
        pdata = robot.pin_model.createData()
        pin.framesForwardKinematics(robot.pin_model, pdata, q)
        yref = data.arrays["wb"]["yref"]
        for k in range(m.n_wb):
            vk = np.concatenate([yref[k, y.slice("base_vel")], yref[k, y.slice("joint_vel")]])
            fv = yref[k, y.slice("foot_vel")].reshape(2, 3)
            for i, s in enumerate(("left", "right")):
                R = pdata.oMf[robot.sole_frame_ids[s]].rotation
                want = np.zeros(6) if tick.contact[k, i] else np.r_[R.T @ fv[i], 0, 0, 0]
                np.testing.assert_allclose(terms.J_contact[s] @ vk, want, atol=1e-9)


def test_swing_xy_profile_keeps_the_step_and_lands_softly():
    s = np.linspace(0.0, 1.0, 100001)
    f = swing_xy_shape(s)
    assert np.trapezoid(f, s) == pytest.approx(1.0, abs=1e-9)
    assert f[0] == pytest.approx(0.0) and f[-1] == pytest.approx(0.0)
    assert f.max() == pytest.approx(1.25)


def test_srb_foot_reference_is_below_the_hip_at_mid_stance(parts, heron, heron_kin):
    """Stance: from +v T_st/2 ahead of the nominal point at touchdown back to -v T_st/2 at
    lift-off at the commanded speed; standing (v = 0): the nominal point."""
    cfg, tb, n_wb = parts.cfg, parts.references, parts.models.n_wb
    vx, half = cfg.target.vx, 0.5 * cfg.gait.stance_time
    nominal = tb.constants.foot_nominal_xy
    # left touches down at 0.4 s and lifts off at 0.9 s; sample its stance
    for t_node, expected in ((0.4, half), (0.65, 0.0), (0.9 - 1e-6, -half)):
        tick, _ = parts.tick(t_node - tb.sampler.horizon.node_times()[n_wb], heron.q_stand,
                             np.zeros(heron.nv))
        p = tick.foot_pos_ref[n_wb:n_wb + 1]
        assert tick.contact[n_wb, 0]
        assert p[0, 0] == pytest.approx(nominal[0] + vx * expected, abs=1e-6)
        assert p[0, 1] == pytest.approx(nominal[1], abs=1e-12)
    standing = make_parts(heron, cfg.replace_dotted({"gait.kind": "stand", "target.vx": 0.0}),
                          heron_kin)
    tick, _ = standing.tick(0.3, heron.q_stand, np.zeros(heron.nv))
    p = tick.foot_pos_ref[n_wb:]
    np.testing.assert_allclose(p, np.broadcast_to(nominal, p.shape))


def test_compiled_references_equal_their_casadi_expressions(parts):
    """The tick's compiled function gives CasADi's own evaluation of its expressions, on a
    random state and a mid-swing tick (every output, every entry)."""
    robot, tb = parts.robot, parts.references
    rng = np.random.default_rng(7)
    q, v = _random_state(robot, rng)
    parts.lin.update(q, v)
    tb.velocity_offset = np.array([0.02, -0.01])
    # a shifted gait clock and a sloped ground estimate (every input entry non-trivial)
    tb.gait_time = 0.33
    ground = {k: a.copy() for k, a in tb.ground.items()}
    tb.ground.update(support_z=np.array([0.01, -0.02]), liftoff_z=np.array([0.01, -0.02]),
                     landing=np.array([[0.03, 0.01, -0.05], [0.0, -0.01, 0.04]]),
                     ground_z=np.array([0.015]))
    try:
        args = list(tb._inputs(0.3, q, v, parts.lin.jc, parts.lin.sole_rot))
    finally:
        tb.gait_time = None
        tb.ground.update(ground)
    compiled = tb._compiled(*args)
    expected = tb.function(*[np.asarray(a, float).ravel() for a in args])
    assert len(compiled) == len(expected) == len(TICK_OUTPUTS)
    for name, c, e in zip(TICK_OUTPUTS, compiled, expected, strict=True):
        np.testing.assert_allclose(c.ravel(), np.asarray(e).ravel(), rtol=1e-12, atol=1e-12,
                                   err_msg=name)
        assert np.all(np.isfinite(c)), name


def test_zero_approach_time_gives_step_references(heron, heron_kin):
    """controller.approach_time = 0: the height reference is the target at every node and the
    velocity references carry no approach."""
    cfg = load_config().replace_dotted({"controller.approach_time": 0.0})
    step = make_parts(heron, cfg, heron_kin)
    q = heron.q_stand.copy()
    q[2] += 0.02
    tick, _ = step.tick(1.0, q, np.zeros(heron.nv))
    target = tick.gait.base_height[0]
    np.testing.assert_allclose(tick.pose[:, 2], target - q[2], atol=1e-12)
    np.testing.assert_allclose(tick.vel_ref[:, 2], 0.0, atol=1e-12)


def test_foot_yaw_reference_turns_the_base_over_the_stance_foot(heron, heron_kin):
    """With a yaw rate wz the stance sole's yaw in the base frame goes from +wz T_st/2 at
    touchdown to -wz T_st/2 at lift-off (the base turns over it), a swing sole's back up;
    without one it is 0 (the paper's reference)."""
    cfg = load_config().replace_dotted({"target.wz": 0.4})
    turning = make_parts(heron, cfg, heron_kin)
    half, wz = 0.5 * cfg.gait.stance_time, 0.4
    # left touches down at 0.4 s and lifts off at 0.9 s
    for t, expected in ((0.4, half), (0.65, 0.0), (0.9 - 1e-6, -half)):
        tick, data = turning.tick(t, heron.q_stand, np.zeros(heron.nv))
        assert tick.contact[0, 0]
        assert tick.foot_yaw_ref[0, 0] == pytest.approx(wz * expected, abs=1e-6)
        y = turning.models.wb.y_layout.slice("foot_yaw")
        np.testing.assert_allclose(data.arrays["wb"]["yref"][:, y], tick.foot_yaw_ref[:5],
                                   atol=1e-12)
    tick, _ = turning.tick(0.25, heron.q_stand, np.zeros(heron.nv))  # left in mid-swing
    assert not tick.contact[0, 0] and abs(tick.foot_yaw_ref[0, 0]) < wz * half
    straight, _ = make_parts(heron, load_config(), heron_kin).tick(0.25, heron.q_stand,
                                                                   np.zeros(heron.nv))
    np.testing.assert_array_equal(straight.foot_yaw_ref, 0.0)


@pytest.mark.parametrize("kind", ["walk", "stand"])
def test_compiled_gait_schedule_equals_the_numpy_sampler(heron, heron_kin, kind):
    """The schedule inside the compiled tick function (contact, approach; and through the
    swing references) equals HorizonSampler.sample at every tick time of 3 s, including the
    event instants (t0 + k dt hits every lift-off and touchdown)."""
    cfg = load_config().replace_dotted({"gait.kind": kind})
    p = make_parts(heron, cfg, heron_kin)
    tb = p.references
    q, v = heron.q_stand, np.zeros(heron.nv)
    p.lin.update(q, v)
    for t in np.round(np.arange(0.0, 3.0, 0.005), 12):
        tick = tb.tick(float(t), q, v, p.lin.jc, p.lin.sole_rot)
        ref = tb.sampler.sample(float(t))
        np.testing.assert_array_equal(tick.contact, ref.contact, err_msg=f"t = {t}")
        np.testing.assert_array_equal(tick.approach, ref.approach, err_msg=f"t = {t}")
        sym = {k: np.asarray(e) for k, e in
               zip(("contact", "approach", "swing_phase", "foot_height", "foot_vz",
                    "time_to_touchdown"), _gait_values(tb, ref.t), strict=True)}
        for name in ("swing_phase", "foot_height", "foot_vz", "time_to_touchdown"):
            np.testing.assert_array_equal(sym[name], getattr(ref, name),
                                          err_msg=f"{name}, t = {t}")


def _gait_values(tb, t_nodes):
    """The symbolic schedule evaluated at node times (CasADi's own evaluation)."""
    import casadi as ca

    t = ca.SX.sym("t", t_nodes.size)
    out = tb.sampler.sample_sx(t)
    names = ("contact", "approach", "swing_phase", "foot_height", "foot_vz",
             "time_to_touchdown")
    f = ca.Function("g", [t], [out[k] for k in names])
    return [np.asarray(f(t_nodes)[i]) for i in range(len(names))]
