"""The per-tick term writing: the contact schedule, approach weights, held support surfaces."""

from __future__ import annotations

import numpy as np
import pytest

from cfmpc.lie import integrate


def _rows(data, group, field, kind_layout, block):
    return data.arrays[group][field][:, kind_layout.slice(block)]


def test_node_data_follow_the_contact_schedule(parts):
    robot, m = parts.robot, parts.models
    t = 0.25  # left foot in swing (lift-off 0.1 s, touchdown 0.4 s), right foot standing
    tick, data = parts.tick(t, robot.q_stand, np.zeros(robot.nv))
    c = tick.contact
    n_wb = m.n_wb
    assert not c[0, 0] and c[0, 1]
    g = m.wb.g_layout
    lo, up = _rows(data, "wb", "lg", g, "no_slip"), _rows(data, "wb", "ug", g, "no_slip")
    for k in range(1, n_wb):
        # stance: zero sole twist; swing: inactive (both sides open)
        assert np.all(lo[k, 6:] == 0) and np.all(up[k, 6:] == 0)
        if not c[k, 0]:
            assert np.all(np.isneginf(lo[k, :6])) and np.all(np.isposinf(up[k, :6]))
    # node 0 is fixed by x0: its state-only rows are inactive
    assert np.all(np.isinf(lo[0])) and np.all(np.isinf(up[0]))
    # a foot in contact: 0 <= f_z <= f_max and its cone; in swing its wrench does not act (the
    # contact parameter of the dynamics is 0) and its rows are open (transition: no input)
    box_u = m.wb.kind_layout("box_u")
    fz_lo, fz_up = _rows(data, "wb", "lbu", box_u, "fz"), _rows(data, "wb", "ubu", box_u, "fz")
    np.testing.assert_array_equal(fz_up[:, 0], np.where(c[:n_wb, 0], m.geometry.fz_max, np.inf))
    np.testing.assert_array_equal(fz_lo[:, 0], np.where(c[:n_wb, 0], 0.0, -np.inf))
    np.testing.assert_array_equal(fz_up[:, 1], m.geometry.fz_max)
    cone_up = _rows(data, "wb", "ug", g, "cone")
    np.testing.assert_array_equal(cone_up[:, :16],
                                  np.where(c[:n_wb, :1], 0.0, np.inf).repeat(16, axis=1))
    np.testing.assert_array_equal(cone_up[:, 16:], 0.0)
    np.testing.assert_array_equal(_rows(data, "wb", "lg", g, "cone")[:, 16:],
                                  m.geometry.cone_floor)
    for group, rows in (("wb", slice(0, n_wb)), ("srb", slice(n_wb, n_wb + m.n_srb))):
        p = data.arrays[group]["p"]
        np.testing.assert_array_equal(p[:, getattr(m, group).p_layout.slice("contact")],
                                      c[rows])
    # foot-velocity weights: swing / approach / stance (0)
    fv = m.wb.y_layout.slice("foot_vel")
    w = m.weights["wb"]
    for k in range(n_wb):
        expected = (w["foot_vel_approach"][:3] if tick.approach[k, 0]
                    else w["foot_vel_swing"][:3] if not c[k, 0] else np.zeros(3))
        np.testing.assert_array_equal(data.arrays["wb"]["w"][k, fv][:3], expected)
    # swing height reference = the arc
    h = m.wb.y_layout.slice("foot_height")
    np.testing.assert_allclose(data.arrays["wb"]["yref"][:, h.start], tick.gait.foot_height[
        :n_wb, 0])
    # the SRB stance rows pin the standing foot: zero foot velocity
    sg = m.srb.g_layout
    srb_lo = _rows(data, "srb", "lg", sg, "no_slip")
    stance = c[n_wb:n_wb + m.n_srb, 1]
    np.testing.assert_array_equal(srb_lo[stance, 3:], 0.0)


def test_approach_rows_get_the_approach_weight(parts):
    robot = parts.robot
    tick, data = parts.tick(0.37, robot.q_stand, np.zeros(robot.nv))  # touchdown at 0.4 s
    assert tick.approach[:, 0].any()
    fv = parts.models.wb.y_layout.slice("foot_vel")
    k = int(np.flatnonzero(tick.approach[:, 0])[0])
    np.testing.assert_array_equal(data.arrays["wb"]["w"][k, fv][:3],
                                  parts.models.weights["wb"]["foot_vel_approach"][:3])


def test_stance_feet_hold_the_surface_of_node_one(parts):
    """x0 fixes node 1 (dq1 = dt v0): stance rows hold the sole pose there, not at q0."""
    robot, m, kin = parts.robot, parts.models, parts.kin
    rng = np.random.default_rng(3)
    q, v = robot.q_stand.copy(), 0.05 * rng.normal(size=robot.nv)
    t = 0.25  # left foot in swing, right foot standing until its lift-off at 0.5 s
    tick, data = parts.tick(t, q, v)
    q1 = integrate(q, m.dt_wb * v)
    vals = kin.evaluate(q1, np.zeros(robot.nv))
    h = m.wb.h_layout
    fh, ff = h.slice("foot_height").start + 1, h.slice("foot_flat").start + 2
    expected_h = np.clip(vals["foot_height_right"], -0.01, 0.0)
    lh, uh = data.arrays["wb"]["lh"], data.arrays["wb"]["uh"]
    for k in range(1, m.n_wb):
        assert tick.contact[k, 1]
        assert lh[k, fh] == uh[k, fh] == pytest.approx(expected_h, abs=1e-12)
        np.testing.assert_allclose(lh[k, ff:ff + 2],
                                   [vals["foot_roll_right"], vals["foot_pitch_right"]],
                                   atol=1e-12)
    assert np.isinf(lh[0, fh]) and np.isinf(uh[0, fh])  # node 0: free


def test_columns_no_term_writes_keep_the_model_defaults(parts):
    """The compiled writer outputs whole arrays: every column without a writer (e.g. the
    torque limits, the foot roll / pitch reference) stays at the default data; the written
    columns change with the tick."""
    robot, m, prob = parts.robot, parts.models, parts.problem
    default = prob.default_data()
    for t in (0.05, 0.25):
        _, data = parts.tick(t, robot.q_stand, np.zeros(robot.nv))
        u = m.wb.kind_layout("box_u")
        for f in ("lbu", "ubu"):
            np.testing.assert_array_equal(_rows(data, "wb", f, u, "torque_limits"),
                                          _rows(default, "wb", f, u, "torque_limits"))
        y = m.wb.y_layout
        for block in ("foot_roll_pitch", "foot_hip_y", "torque"):
            np.testing.assert_array_equal(data.arrays["wb"]["yref"][:, y.slice(block)],
                                          default.arrays["wb"]["yref"][:, y.slice(block)])
            np.testing.assert_array_equal(data.arrays["wb"]["w"][:, y.slice(block)],
                                          default.arrays["wb"]["w"][:, y.slice(block)])
        # a written column: the base velocity reference is the command, not the default 0
        assert np.any(data.arrays["wb"]["yref"][:, y.slice("base_vel")] != 0.0)


def test_open_cone_floor_writes_the_never_active_side_open(parts):
    """For a solver that masks open sides: the stance cone rows' lower side is -inf."""
    from cfmpc.controller import TermWriter

    robot, m = parts.robot, parts.models
    writer = TermWriter(parts.problem, m, open_cone_floor=True)
    wb, srb = parts.lin.update(robot.q_stand, np.zeros(robot.nv))
    tick = parts.references.tick(0.25, robot.q_stand, np.zeros(robot.nv), parts.lin.jc,
                                 parts.lin.sole_rot)
    data = parts.problem.default_data()
    writer.write(data, tick, wb, srb)
    g = m.wb.g_layout
    assert tick.contact[:m.n_wb, 1].all()
    assert np.isneginf(_rows(data, "wb", "lg", g, "cone")).all()
    np.testing.assert_array_equal(_rows(data, "wb", "ug", g, "cone")[:, 16:], 0.0)


@pytest.mark.parametrize("t", [0.05, 0.25, 0.37, 0.61])
def test_the_bound_chain_writes_what_the_tick_path_writes(parts, t):
    """Linearization.update_bound -> References.tick_bound -> TermWriter.write_bound (the
    controller's path, in place) gives the data of update -> tick -> write: entry for entry
    from the same stage parameters (the compiled linearization's), and to round-off from
    Pinocchio's (update; test_controller_params compares the two linearizations)."""
    robot = parts.robot
    rng = np.random.default_rng(int(t * 100))
    q = integrate(robot.q_stand, 0.02 * rng.standard_normal(robot.nv))
    v = 0.1 * rng.standard_normal(robot.nv)
    _, pin_ref = parts.tick(t, q, v)
    data = parts.problem.default_data()
    fields = parts.writer.bind(data)
    parts.lin.bind(fields["wb_params"], fields.get("srb_params"))
    parts.references.bind(fields)
    parts.lin.update_bound(q, v)
    wb, srb = fields["wb_params"].copy(), fields.get("srb_params")
    jc, rot = [a.copy() for a in parts.lin.jc], [a.copy() for a in parts.lin.sole_rot]
    parts.references.tick_bound(t, q, v, parts.lin.jc, parts.lin.sole_rot)
    parts.writer.write_bound()
    tick = parts.references.tick(t, q, v, jc, rot)
    ref = parts.problem.default_data()
    parts.writer.write(ref, tick, wb, None if srb is None else srb.copy())
    for group, arrays in pin_ref.arrays.items():
        for f, a in arrays.items():
            np.testing.assert_allclose(data.arrays[group][f], a, rtol=1e-9, atol=1e-9,
                                       err_msg=f"{group}.{f}")
    for group, arrays in ref.arrays.items():
        for f, a in arrays.items():
            np.testing.assert_array_equal(data.arrays[group][f], a, err_msg=f"{group}.{f}")
    np.testing.assert_array_equal(fields["contact"], tick.contact.astype(float))
    assert data.dirty >= set(ref.dirty)
