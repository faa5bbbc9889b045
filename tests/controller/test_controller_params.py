"""Per-tick stage parameters: one Pinocchio pass gives the same terms as the robot's own
(independent) whole-body and SRB term functions."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from cfmpc.controller import Linearization
from cfmpc.errors import CfmpcError
from cfmpc.robot import load_robot


def test_update_matches_the_robots_terms(heron):
    robot = heron
    lin = Linearization(robot)
    rng = np.random.default_rng(11)
    nq, nv = robot.nq, robot.nv
    for _ in range(3):
        q = robot.q_stand.copy()
        q[7:] += rng.uniform(-0.3, 0.3, robot.nj)
        q[3:7] = pin.Quaternion(pin.exp3(rng.uniform(-0.4, 0.4, 3))).coeffs()
        v = rng.normal(size=nv)
        wb, srb = lin.update(q, v)
        t = robot.whole_body_terms(q, v)
        jl, jr = t.J_contact["left"], t.J_contact["right"]
        A = np.linalg.solve(t.M, np.hstack([t.B, jl.T, jr.T]))
        a0 = -np.linalg.solve(t.M, t.n + robot.damping * v)
        na = A.size
        np.testing.assert_array_equal(wb[:nq], q)
        np.testing.assert_allclose(wb[nq:nq + na], A.ravel(order="F"), atol=1e-9)
        np.testing.assert_allclose(wb[nq + na:nq + na + nv], a0, atol=1e-8)
        np.testing.assert_allclose(wb[nq + na + nv:-2], np.concatenate(
            [jl.ravel(order="F"), jr.ravel(order="F")]), atol=1e-12)
        np.testing.assert_array_equal(wb[-2:], 1.0)  # contact: the writer sets each node's
        np.testing.assert_array_equal(srb[-2:], 1.0)
        np.testing.assert_allclose(srb, lin.srb_params(q), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(srb[nq + 1:nq + 10].reshape(3, 3, order="F"),
                                   np.linalg.inv(robot.srb_terms(q).inertia_com_base),
                                   rtol=1e-10)


def test_bind_checks_the_buffers_and_update_bound_writes_them(heron):
    lin = Linearization(heron)
    wb, srb = lin.update(heron.q_stand, np.zeros(heron.nv))
    with pytest.raises(CfmpcError, match="update_bound before bind"):
        lin.update_bound(heron.q_stand, np.zeros(heron.nv))
    with pytest.raises(CfmpcError, match=r"srb_out must be a C-contiguous float64 array of "):
        lin.bind(np.zeros(wb.size), np.zeros(srb.size + 1))
    with pytest.raises(CfmpcError, match=r"wb_out must be a C-contiguous float64 array of "):
        lin.bind(np.zeros(2 * wb.size)[::2], np.zeros(srb.size))
    out_wb, out_srb = np.full(wb.size, np.nan), np.full(srb.size, np.nan)
    lin.bind(out_wb, out_srb)
    lin.update_bound(heron.q_stand, np.zeros(heron.nv))
    # the compiled rigid-body terms against Pinocchio's (update): equal to round-off
    np.testing.assert_allclose(out_wb, wb, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(out_srb, srb, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("name", ["heron", "g1", "talos"])
def test_compiled_linearization_equals_pinocchio(name):
    """update_bound (one compiled function of cfmpc.rigid_body) against update (Pinocchio's
    CRBA, NLE, Jacobians, composite inertia) at random configurations and velocities: the
    WB and SRB parameters, the sole Jacobians and rotations."""
    robot = load_robot(name)
    lin = Linearization(robot)
    nq, nv = robot.nq, robot.nv
    wb0, srb0 = lin.update(robot.q_stand, np.zeros(nv))
    out_wb, out_srb = np.zeros(wb0.size), np.zeros(srb0.size)
    lin.bind(out_wb, out_srb)
    rng = np.random.default_rng(3)
    model = robot.pin_model
    for k in range(4):
        q = robot.q_stand.copy() if k == 0 else pin.randomConfiguration(
            model, np.maximum(model.lowerPositionLimit, -3.0),
            np.minimum(model.upperPositionLimit, 3.0))
        v = rng.normal(scale=1.0, size=nv)
        wb, srb = lin.update(q, v)
        jc, rot = [a.copy() for a in lin.jc], [a.copy() for a in lin.sole_rot]
        lin.update_bound(q, v)
        scale = np.abs(wb).max()
        np.testing.assert_allclose(out_wb, wb, rtol=1e-9, atol=1e-12 * scale)
        np.testing.assert_allclose(out_srb, srb, rtol=1e-9, atol=1e-12)
        for a, b in zip(lin.jc + lin.sole_rot, jc + rot, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
        assert np.array_equal(out_wb[:nq], q) and np.array_equal(out_srb[:nq], q)
