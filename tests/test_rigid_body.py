"""cfmpc.rigid_body against Pinocchio: M (armature included), the nonlinear effects, the
composite rigid body, LOCAL frame Jacobians and rotations, and the Cholesky solve."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from cfmpc.kinematics import SymbolicKinematics
from cfmpc.rigid_body import RigidBodyDynamics, cholesky_solve
from cfmpc.robot import load_robot


@pytest.fixture(scope="module", params=["heron", "g1", "talos"])
def setup(request):
    robot = load_robot(request.param)
    kin = SymbolicKinematics.from_robot(robot)
    rb = RigidBodyDynamics(kin)
    q0, v0 = ca.SX.sym("q0", robot.nq), ca.SX.sym("v0", robot.nv)
    t = rb.terms(q0, v0)
    fids = [robot.sole_frame_ids[s] for s in robot.sides]
    outs = [t["M"], t["n"], t["mass"], t["com"], t["inertia_com"]]
    outs += [rb.frame_jacobian_local(q0, f) for f in fids]
    outs += [rb.frame_rotation(q0, f) for f in fids]
    return robot, fids, ca.Function("rb", [q0, v0], outs)


def _states(robot, n=4, seed=5):
    model, rng = robot.pin_model, np.random.default_rng(seed)
    yield robot.q_stand.copy(), np.zeros(robot.nv)
    for _ in range(n):
        q = pin.randomConfiguration(model, np.maximum(model.lowerPositionLimit, -3.0),
                                    np.minimum(model.upperPositionLimit, 3.0))
        yield q, rng.normal(scale=2.0, size=robot.nv)


def test_terms_equal_pinocchio(setup):
    robot, fids, fn = setup
    model = robot.pin_model
    data = model.createData()
    for q, v in _states(robot):
        M, n, mass, com, inertia, *rest = (np.array(a) for a in fn(q, v))
        M_ref = pin.crba(model, data, q)
        M_ref = np.triu(M_ref) + np.triu(M_ref, 1).T
        n_ref = pin.nonLinearEffects(model, data, q, v)
        y = data.Ycrb[1]  # after crba: the whole robot in the base frame
        np.testing.assert_allclose(M, M_ref, rtol=1e-12, atol=1e-12 * np.abs(M_ref).max())
        np.testing.assert_allclose(n.ravel(), n_ref, rtol=1e-10, atol=1e-11 * np.abs(n_ref).max())
        assert float(mass.ravel()[0]) == pytest.approx(y.mass, rel=1e-14)
        np.testing.assert_allclose(com.ravel(), y.lever, atol=1e-13)
        np.testing.assert_allclose(inertia, y.inertia, atol=1e-12)
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        for k, fid in enumerate(fids):
            J_ref = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL)
            np.testing.assert_allclose(rest[k], J_ref, atol=1e-12)
            np.testing.assert_allclose(rest[len(fids) + k], data.oMf[fid].rotation, atol=1e-13)


def test_gravity_only_at_rest_and_velocity_terms_quadratic(setup):
    """n(q, 0) is the gravity term (Pinocchio's computeGeneralizedGravity); n(q, v) - g(q)
    is quadratic in v (n(q, 2v) - g = 4 (n(q, v) - g))."""
    robot, _, fn = setup
    model = robot.pin_model
    data = model.createData()
    for q, v in _states(robot, n=2, seed=9):
        g_ref = pin.computeGeneralizedGravity(model, data, q)
        g = np.array(fn(q, np.zeros(robot.nv))[1]).ravel()
        np.testing.assert_allclose(g, g_ref, atol=1e-10 * max(1.0, np.abs(g_ref).max()))
        n1 = np.array(fn(q, v)[1]).ravel() - g
        n2 = np.array(fn(q, 2.0 * v)[1]).ravel() - g
        np.testing.assert_allclose(n2, 4.0 * n1, rtol=1e-9, atol=1e-9 * np.abs(n2).max())


def test_cholesky_solve_against_numpy():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(7, 7))
    spd = a @ a.T + 7.0 * np.eye(7)
    rhs = rng.normal(size=(7, 3))
    m, b = ca.SX.sym("m", 7, 7), ca.SX.sym("b", 7, 3)
    f = ca.Function("s", [m, b], [cholesky_solve(m, b)])
    np.testing.assert_allclose(np.array(f(spd, rhs)), np.linalg.solve(spd, rhs), rtol=1e-12,
                               atol=1e-13)


def test_hand_built_chain_with_an_unaligned_axis():
    """A free flyer carrying RevoluteUnaligned -> RX -> RY bodies at random placements, with
    random inertias and armature: every term against Pinocchio."""
    pin.seed(7)
    model = pin.Model()
    parent = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
    axis = np.array([0.3, -0.5, 0.8])
    for k, joint in enumerate([pin.JointModelRevoluteUnaligned(axis / np.linalg.norm(axis)),
                               pin.JointModelRX(), pin.JointModelRY()]):
        parent = model.addJoint(parent, joint, pin.SE3.Random(), f"j{k}")
        model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
    fid = model.addFrame(pin.Frame("sole", parent, pin.SE3.Random(), pin.FrameType.OP_FRAME))
    model.armature = np.concatenate([np.zeros(6), [0.02, 0.03, 0.01]])
    kin = SymbolicKinematics(model, {"left": "sole"}, {"left": "sole"}, sides=("left",))
    rb = RigidBodyDynamics(kin)
    q0, v0 = ca.SX.sym("q0", model.nq), ca.SX.sym("v0", model.nv)
    t = rb.terms(q0, v0)
    fn = ca.Function("rb", [q0, v0], [t["M"], t["n"], t["com"], t["inertia_com"],
                                      rb.frame_jacobian_local(q0, fid)])
    data = model.createData()
    rng = np.random.default_rng(2)
    for _ in range(4):
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        v = rng.normal(size=model.nv)
        M, n, com, inertia, J = (np.array(a) for a in fn(q, v))
        M_ref = pin.crba(model, data, q)
        np.testing.assert_allclose(M, np.triu(M_ref) + np.triu(M_ref, 1).T, atol=1e-12)
        np.testing.assert_allclose(n.ravel(), pin.nonLinearEffects(model, data, q, v),
                                   atol=1e-11)
        np.testing.assert_allclose(com.ravel(), data.Ycrb[1].lever, atol=1e-13)
        np.testing.assert_allclose(inertia, data.Ycrb[1].inertia, atol=1e-12)
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        np.testing.assert_allclose(J, pin.getFrameJacobian(model, data, fid,
                                                           pin.ReferenceFrame.LOCAL), atol=1e-12)
