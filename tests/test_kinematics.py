"""cfmpc.kinematics against Pinocchio, finite differences and the local-coordinate convention."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from cfmpc.errors import ProblemError, RobotError
from cfmpc.kinematics import (
    BASE_QUANTITIES,
    SIDE_QUANTITIES,
    SymbolicKinematics,
    errors_vs_pinocchio,
    max_error_vs_pinocchio,
    random_state,
)
from cfmpc.lie import difference, integrate

if TYPE_CHECKING:
    from cfmpc.robot import Robot

FIXTURE = Path(__file__).parent / "fixtures" / "biped.xml"
HERON = Path(__file__).resolve().parents[1] / "robots" / "heron" / "robot.xml"
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
ANGLES = ("foot_roll", "foot_pitch", "foot_yaw")
TOL = 1e-9


def _fixture_kin() -> SymbolicKinematics:
    model = pin.buildModelFromMJCF(str(FIXTURE))
    return SymbolicKinematics(
        model,
        sole_frames={"left": "left_sole", "right": "right_sole"},
        hip_frames={"left": "left_hip", "right": "right_hip"},
    )


def _heron_robot() -> Robot:
    from cfmpc.robot import load_robot

    return load_robot("heron")


@pytest.fixture(scope="module", params=["fixture", "heron"])
def kin(request: pytest.FixtureRequest) -> SymbolicKinematics:
    if request.param == "fixture":
        return _fixture_kin()
    return SymbolicKinematics.from_robot(_heron_robot())


def _states(kin: SymbolicKinematics, n: int, seed: int) -> list[tuple[np.ndarray, ...]]:
    """Random states; rotation scales 0 / Taylor branch / branch edge / large."""
    rng = np.random.default_rng(seed)
    scales = [0.0, 1e-7, 2e-2, 1.0, 2.0] + [1.0] * n
    return [random_state(kin, rng, rot_scale=scales[k]) for k in range(n)]


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(a), np.cos(a))


# --------------------------------------------------------------------------------------------
# against Pinocchio
# --------------------------------------------------------------------------------------------
def test_every_quantity_matches_pinocchio(kin: SymbolicKinematics) -> None:
    model = kin.model
    data = model.createData()
    for q0, dq, v in _states(kin, 12, seed=1):
        q = integrate(q0, dq)
        pin.forwardKinematics(model, data, q, v)
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, q)
        got = kin.evaluate(q0, dq, v)
        B = data.oMi[1]
        assert np.allclose(got["base_position"], B.translation, atol=TOL, rtol=0)
        assert np.allclose(got["base_rotation"], B.rotation, atol=TOL, rtol=0)
        for side in kin.sides:
            S = data.oMf[model.getFrameId(kin.sole_frames[side])]
            H = data.oMf[model.getFrameId(kin.hip_frames[side])]
            fid = model.getFrameId(kin.sole_frames[side])
            twist = pin.getFrameVelocity(model, data, fid, LWA).vector
            J = pin.getFrameJacobian(model, data, fid, LWA)
            assert np.allclose(J @ v, twist, atol=1e-12)
            # ZYX Euler from the rotation matrix: R = Rz(yaw) Ry(pitch) Rx(roll)
            R = S.rotation
            R_rel = B.rotation.T @ R
            ref = {
                "sole_position": S.translation,
                "sole_rotation": R,
                "foot_height": S.translation[2],
                "foot_roll": math.atan2(R[2, 1], R[2, 2]),
                "foot_pitch": math.asin(-R[2, 0]),
                "foot_yaw": math.atan2(R_rel[1, 0], R_rel[0, 0]),
                "foot_hip_y_distance": (B.rotation.T @ (S.translation - H.translation))[1],
                "sole_position_body": B.rotation.T @ (S.translation - B.translation),
                "hip_position": H.translation,
                "foot_velocity": J[:3] @ v,
                "sole_velocity": twist,
            }
            assert set(ref) == set(SIDE_QUANTITIES)
            assert np.allclose(pin.rpy.matrixToRpy(R)[:2], [ref["foot_roll"], ref["foot_pitch"]])
            for name, r in ref.items():
                diff = np.asarray(got[f"{name}_{side}"]) - r
                if name in ANGLES:
                    diff = _wrap(diff)
                assert np.abs(diff).max() < TOL, (name, side, np.abs(diff).max())


def test_max_error_vs_pinocchio(kin: SymbolicKinematics) -> None:
    err = errors_vs_pinocchio(kin, n_samples=20, seed=0)
    expected = {*BASE_QUANTITIES, *SIDE_QUANTITIES, "sole_jacobian", "integrate", "difference"}
    assert set(err) == expected
    assert all(e < TOL for e in err.values()), err


def test_max_error_vs_pinocchio_on_robot() -> None:
    err = max_error_vs_pinocchio(_heron_robot(), n_samples=5, seed=3)
    assert max(err.values()) < TOL, err


def test_position_jacobian_at_dq_zero_is_pinocchio_jacobian(kin: SymbolicKinematics) -> None:
    """At dq = 0, d(sole position)/d(dq) and d(sole rotation)/d(dq) are J_LWA (q0)."""
    model = kin.model
    data = model.createData()
    dq, q0 = ca.SX.sym("dq", kin.nv), ca.SX.sym("q0", kin.nq)
    side = kin.sides[0]
    p = kin.sole_position(dq, q0, side)
    R = kin.sole_rotation(dq, q0, side)
    # angular part: omega^ = dR R^T, read off as vee of (dR/d dq_k) R^T at dq = 0
    f = ca.Function("f", [dq, q0], [ca.jacobian(p, dq), ca.jacobian(ca.vec(R), dq), R])
    fid = model.getFrameId(kin.sole_frames[side])
    for q0n, _, _ in _states(kin, 4, seed=2):
        Jp, JR, Rn = (np.asarray(a) for a in f(np.zeros(kin.nv), q0n))
        pin.computeJointJacobians(model, data, q0n)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, fid, LWA)
        assert np.allclose(Jp, J[:3], atol=TOL, rtol=0)
        Jw = np.empty((3, kin.nv))
        for k in range(kin.nv):
            W = JR[:, k].reshape(3, 3, order="F") @ Rn.T  # casadi vec is column-major
            Jw[:, k] = [W[2, 1], W[0, 2], W[1, 0]]
        assert np.allclose(Jw, J[3:], atol=TOL, rtol=0)


# --------------------------------------------------------------------------------------------
# derivatives against central finite differences
# --------------------------------------------------------------------------------------------
def test_jacobians_match_central_differences(kin: SymbolicKinematics) -> None:
    """d/d(dq, v) of every output against central differences with h = 1e-6.

    Central-difference error <= h^2/6 |f'''| + eps |f| / h. Here |f| <= ~10 (m, rad, m/s) and
    |f'''| <= ~L (n_chain |v| + 1)^3 ~ 1e3 for L ~ 1 m, 6 joints, |v| <= 2, so the error is
    <= ~2e-10 + ~2e-9: a tolerance of 1e-6 (1 + |J|) leaves two to three orders of margin while
    still catching any wrong derivative entry (those are O(1e-2) or larger).
    """
    h = 1e-6
    dq, v, q0 = ca.SX.sym("dq", kin.nv), ca.SX.sym("v", kin.nv), ca.SX.sym("q0", kin.nq)
    x = ca.vertcat(dq, v)
    names, outs = [], []
    for qty in (*BASE_QUANTITIES, *SIDE_QUANTITIES):
        for side in (None,) if qty in BASE_QUANTITIES else kin.sides:
            e = ca.vec(kin.expression(qty, dq, v, q0, side))
            names += [qty] * e.numel()
            outs.append(e)
    y = ca.vertcat(*outs)
    is_angle = np.array([n in ANGLES for n in names])
    f = ca.Function("f", [x, q0], [y])
    fj = ca.Function("fj", [x, q0], [ca.jacobian(y, x)])
    for q0n, dqn, vn in _states(kin, 4, seed=4):
        x0 = np.concatenate([dqn, vn])
        J = np.asarray(fj(x0, q0n))
        J_fd = np.empty_like(J)
        for k in range(x0.size):
            e = np.zeros_like(x0)
            e[k] = h
            d = np.asarray(f(x0 + e, q0n) - f(x0 - e, q0n)).ravel()
            d[is_angle] = _wrap(d[is_angle])
            J_fd[:, k] = d / (2 * h)
        bad = np.abs(J_fd - J) > 1e-6 * (1 + np.abs(J))
        assert not bad.any(), [names[i] for i in np.nonzero(bad.any(axis=1))[0]]
        assert np.isfinite(J).all()


def test_derivatives_are_finite_at_dq_zero(kin: SymbolicKinematics) -> None:
    """dq = 0 is the MPC's usual linearization point: first and second derivatives of each
    quantity on its own (so CasADi picks reverse mode for few outputs) must be NaN-free."""
    dq, v, q0 = ca.SX.sym("dq", kin.nv), ca.SX.sym("v", kin.nv), ca.SX.sym("q0", kin.nq)
    x = ca.vertcat(dq, v)
    q0n, _, vn = _states(kin, 1, seed=11)[0]
    x0 = np.concatenate([np.zeros(kin.nv), vn])
    for qty in (*BASE_QUANTITIES, *SIDE_QUANTITIES):
        e = ca.vec(kin.expression(qty, dq, v, q0, None if qty in BASE_QUANTITIES else "left"))
        H, _ = ca.hessian(ca.dot(ca.DM(np.linspace(1, 2, e.numel())), e), x)
        f = ca.Function("f", [x, q0], [ca.jacobian(e, x), H])
        for out in f(x0, q0n):
            assert np.isfinite(np.asarray(out)).all(), qty


# --------------------------------------------------------------------------------------------
# the local-coordinate map
# --------------------------------------------------------------------------------------------
def test_integrate_matches_definition_and_difference_inverts_it(kin: SymbolicKinematics) -> None:
    for q0, dq, _ in _states(kin, 10, seed=5):
        q = integrate(q0, dq)
        R0 = pin.Quaternion(q0[6], *q0[3:6]).matrix()  # Quaternion(w, x, y, z)
        R = pin.Quaternion(q[6], *q[3:6]).matrix()
        assert np.allclose(q[:3], q0[:3] + R0 @ dq[:3], atol=1e-12)
        assert np.allclose(R, R0 @ pin.exp3(dq[3:6]), atol=1e-12)
        assert np.allclose(q[7:], q0[7:] + dq[6:], atol=0)
        assert abs(np.linalg.norm(q[3:7]) - 1) < 1e-14
        assert np.allclose(difference(q0, q), dq, atol=1e-12)
        # the other way round: integrate(q0, difference(q0, q1)) is q1 up to the quaternion sign
        q1 = pin.randomConfiguration(kin.model)
        q1[:3] = np.random.default_rng(0).uniform(-1, 1, 3)
        back = integrate(q0, difference(q0, q1))
        sign = np.sign(back[3:7] @ q1[3:7])
        assert np.allclose(back[:3], q1[:3], atol=1e-12)
        assert np.allclose(sign * back[3:7], q1[3:7], atol=1e-12)
        assert np.allclose(back[7:], q1[7:], atol=1e-12)
    q0 = _states(kin, 1, seed=6)[0][0]
    assert np.array_equal(integrate(q0, np.zeros(kin.nv)), q0)
    assert np.array_equal(difference(q0, q0), np.zeros(kin.nv))


def test_symbolic_configuration_matches_integrate(kin: SymbolicKinematics) -> None:
    dq, q0 = ca.SX.sym("dq", kin.nv), ca.SX.sym("q0", kin.nq)
    f = ca.Function("f", [dq, q0], [kin.configuration(dq, q0)])
    for q0n, dqn, _ in _states(kin, 5, seed=7):
        assert np.allclose(np.asarray(f(dqn, q0n)).ravel(), integrate(q0n, dqn), atol=1e-14)


def test_rate_of_q0_plus_tv_is_pinocchio_velocity(kin: SymbolicKinematics) -> None:
    """d/dt q0 (+) (t v) at t = 0 is v in Pinocchio's sense (central differences, h = 1e-5:
    error ~ h^2 |v|^3 ~ 1e-9 plus eps / h ~ 1e-11)."""
    model = kin.model
    data = model.createData()
    h = 1e-5
    for q0, _, v in _states(kin, 5, seed=8):
        plus, minus = integrate(q0, h * v), integrate(q0, -h * v)
        rate = (pin.difference(model, q0, plus) - pin.difference(model, q0, minus)) / (2 * h)
        assert np.allclose(rate, v, atol=1e-8)
        # and the sole moves with Pinocchio's frame velocity
        pin.forwardKinematics(model, data, q0, v)
        pin.updateFramePlacements(model, data)
        side = kin.sides[-1]
        fid = model.getFrameId(kin.sole_frames[side])
        vel = pin.getFrameVelocity(model, data, fid, LWA).linear
        pp = kin.evaluate(q0, h * v)[f"sole_position_{side}"]
        pm = kin.evaluate(q0, -h * v)[f"sole_position_{side}"]
        assert np.allclose((pp - pm) / (2 * h), vel, atol=1e-8)
        assert np.allclose(kin.evaluate(q0, np.zeros(kin.nv), v)[f"foot_velocity_{side}"], vel)


# --------------------------------------------------------------------------------------------
# graph construction, caching, MX
# --------------------------------------------------------------------------------------------
def test_graph_is_cached_per_symbols_and_shared_between_sides() -> None:
    kin = _fixture_kin()
    x, q0 = ca.SX.sym("x", 2 * kin.nv), ca.SX.sym("q0", kin.nq)
    dq, v = x[: kin.nv], x[kin.nv :]
    a = kin.foot_height(dq, q0, "left")
    b = kin.foot_height(x[: kin.nv], q0, "left")  # a new SX object over the same nodes
    assert a.element_hash() == b.element_hash()
    pitch = kin.foot_pitch(dq, q0, "left")
    roll = kin.foot_roll(dq, q0, "left")
    assert pitch.element_hash() != roll.element_hash()
    one = ca.Function("one", [x, q0], [kin.foot_velocity(dq, v, q0, "left")]).n_instructions()
    both = ca.Function(
        "both", [x, q0], [kin.foot_velocity(dq, v, q0, s) for s in kin.sides]
    ).n_instructions()
    assert both < 2 * one  # the base pose and rotation are built once


def test_mx_arguments_go_through_a_function() -> None:
    kin = _fixture_kin()
    q0n, dqn, vn = _states(kin, 1, seed=9)[0]
    dq, v, q0 = ca.MX.sym("dq", kin.nv), ca.MX.sym("v", kin.nv), ca.MX.sym("q0", kin.nq)
    e = kin.foot_velocity(dq, v, q0, "right")
    assert isinstance(e, ca.MX)
    got = np.asarray(ca.Function("g", [dq, v, q0], [e])(dqn, vn, q0n)).ravel()
    assert np.allclose(got, kin.evaluate(q0n, dqn, vn)["foot_velocity_right"], atol=1e-15)
    with pytest.raises(ProblemError, match="MX"):
        kin.frame_position(dq, q0, "imu")


def test_function_outputs_and_numeric_arguments() -> None:
    kin = _fixture_kin()
    f = kin.function(["foot_height", "base_position"], sides=["left"])
    assert f.name_out() == ["foot_height_left", "base_position"]
    assert f.name_in() == ["dq", "v", "q0"]
    q0n, dqn, _ = _states(kin, 1, seed=10)[0]
    const = kin.foot_height(dqn, q0n, "left")  # numeric in, constant SX out
    assert float(ca.evalf(const)) == pytest.approx(
        float(kin.evaluate(q0n, dqn)["foot_height_left"])
    )


# --------------------------------------------------------------------------------------------
# errors
# --------------------------------------------------------------------------------------------
def _model_with(joint: pin.JointModel) -> pin.Model:
    model = pin.Model()
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    model.appendBodyToJoint(root, pin.Inertia.Random(), pin.SE3.Identity())
    j = model.addJoint(root, joint, pin.SE3.Random(), "odd")
    model.appendBodyToJoint(j, pin.Inertia.Random(), pin.SE3.Identity())
    model.addFrame(pin.Frame("sole", j, pin.SE3.Random(), pin.FrameType.OP_FRAME))
    return model


SOLE = {"left": "sole"}


@pytest.mark.parametrize(
    "joint",
    [pin.JointModelPX(), pin.JointModelSpherical(), pin.JointModelRUBZ()],
    ids=["prismatic", "spherical", "unbounded-revolute"],
)
def test_unsupported_joint_type_raises(joint: pin.JointModel) -> None:
    with pytest.raises(RobotError, match="unsupported type"):
        SymbolicKinematics(_model_with(joint), SOLE, SOLE, sides=("left",))


def test_supported_hand_built_model_matches_pinocchio() -> None:
    axis = np.array([0.3, -0.5, 0.8])
    model = _model_with(pin.JointModelRevoluteUnaligned(axis / np.linalg.norm(axis)))
    kin = SymbolicKinematics(model, SOLE, SOLE, sides=("left",))
    assert max(errors_vs_pinocchio(kin, n_samples=8).values()) < TOL


def test_fixed_base_model_raises() -> None:
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRX(), pin.SE3.Identity(), "hinge")
    model.addFrame(pin.Frame("sole", j, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    with pytest.raises(RobotError, match="free flyer"):
        SymbolicKinematics(model, SOLE, SOLE, sides=("left",))


def test_unknown_frame_and_side_and_sizes_raise() -> None:
    model = pin.buildModelFromMJCF(str(FIXTURE))
    with pytest.raises(RobotError, match="unknown frame 'left_toe'"):
        SymbolicKinematics(
            model,
            {"left": "left_toe", "right": "right_sole"},
            {"left": "left_hip", "right": "right_hip"},
        )
    with pytest.raises(RobotError, match="right"):
        SymbolicKinematics(model, {"left": "left_sole"}, {"left": "left_hip", "right": "x"})
    kin = _fixture_kin()
    dq, q0 = ca.SX.sym("dq", kin.nv), ca.SX.sym("q0", kin.nq)
    with pytest.raises(RobotError, match="unknown frame"):
        kin.frame_position(dq, q0, "nope")
    with pytest.raises(RobotError, match="universe"):
        kin.frame_position(dq, q0, "universe")
    with pytest.raises(ProblemError, match="unknown side"):
        kin.foot_height(dq, q0, "middle")
    with pytest.raises(ProblemError, match="dq must have 18"):
        kin.foot_height(ca.SX.sym("dq", 17), q0, "left")
    with pytest.raises(ProblemError, match="unknown kinematic quantity"):
        kin.expression("knee_angle", dq, dq, q0, "left")
    with pytest.raises(ProblemError):
        integrate(np.zeros(19), np.zeros(17))
    with pytest.raises(ProblemError):
        difference(np.zeros(19), np.zeros(18))
