"""Batched SO(3) maps and chart changes against Pinocchio."""

import numpy as np
import pinocchio as pin
import pytest

from cfmpc.errors import ProblemError
from cfmpc.lie import (
    difference,
    hat,
    heading_xy,
    integrate,
    matrix_quat,
    matrix_yaw,
    quat_exp,
    quat_from_rpy,
    quat_log,
    quat_matrix,
    quat_mul,
    rechart,
    so3_exp,
    so3_log,
    yaw,
)


def _random_q(rng, nj=12):
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    return np.concatenate([rng.normal(size=3), quat, rng.uniform(-1, 1, nj)])


def test_exp_log_against_pinocchio():
    rng = np.random.default_rng(1)
    w = rng.normal(size=(50, 3)) * np.array([[1.0], [1e-9]] * 25)
    norms = np.linalg.norm(w, axis=1, keepdims=True)
    w = np.where(norms > 3.0, w * 3.0 / norms, w)  # log returns angles in [0, pi]
    w[-1] = [0.0, 0.0, np.pi - 1e-6]  # near the cut locus
    R = so3_exp(w)
    for wi, Ri in zip(w, R, strict=True):
        np.testing.assert_allclose(Ri, pin.exp3(wi), atol=1e-12)
        np.testing.assert_allclose(so3_log(Ri[None])[0], pin.log3(Ri), atol=1e-7)
    np.testing.assert_allclose(so3_log(R), w, atol=1e-7)


def test_quaternion_matrix():
    rng = np.random.default_rng(2)
    for _ in range(10):
        q = _random_q(rng)
        expected = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        np.testing.assert_allclose(quat_matrix(q[3:7]), expected, atol=1e-12)
        np.testing.assert_allclose(quat_matrix(3.0 * q[[6, 3, 4, 5]], "wxyz"), expected, atol=1e-12)
    quats = rng.normal(size=(4, 5, 4))  # batched, not unit
    batch = quat_matrix(quats)
    for idx in np.ndindex(4, 5):
        np.testing.assert_allclose(batch[idx], quat_matrix(quats[idx]), atol=1e-13)
    with pytest.raises(ValueError, match="order"):
        quat_matrix(quats, "zyxw")


def _integrate(q0, dq):
    R0 = quat_matrix(q0[3:7])
    R = R0 @ so3_exp(dq[3:6])
    return q0[:3] + R0 @ dq[:3], R, q0[7:] + dq[6:]


def test_rechart_describes_the_same_configuration():
    rng = np.random.default_rng(3)
    q_old, q_new = _random_q(rng), _random_q(rng)
    dq = rng.normal(size=(7, 18)) * 0.3
    out = rechart(q_old, q_new, dq)
    for a, b in zip(dq, out, strict=True):
        pa, Ra, ja = _integrate(q_old, a)
        pb, Rb, jb = _integrate(q_new, b)
        np.testing.assert_allclose(pa, pb, atol=1e-12)
        np.testing.assert_allclose(Ra, Rb, atol=1e-10)
        np.testing.assert_allclose(ja, jb, atol=1e-12)
    base_only = rechart(q_old, q_new, dq[:, :6])
    np.testing.assert_allclose(base_only, out[:, :6], atol=1e-12)


def _pin_quat(q):
    return pin.Quaternion(q[3], q[0], q[1], q[2])  # Quaternion(w, x, y, z)


def test_quaternion_algebra_against_pinocchio():
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=(2, 20, 4))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    ab = quat_mul(a, b)
    for ai, bi, abi in zip(a, b, ab, strict=True):
        expected = (_pin_quat(ai) * _pin_quat(bi)).coeffs()  # coeffs(): x, y, z, w
        np.testing.assert_allclose(abi, expected, atol=1e-14)
    np.testing.assert_allclose(quat_mul(a[0], b[0]), ab[0], atol=0)
    for scale in (0.0, 1e-10, 1e-4, 1.0, 3.0):
        w = rng.normal(size=(10, 3))
        w *= scale / np.maximum(np.linalg.norm(w, axis=1, keepdims=True), 1e-300)
        e = quat_exp(w)
        for wi, ei in zip(w, e, strict=True):
            np.testing.assert_allclose(quat_matrix(ei), pin.exp3(wi), atol=1e-14)
            np.testing.assert_allclose(ei, pin.exp3_quat(wi), atol=1e-14)
        np.testing.assert_allclose(quat_log(e), w, atol=1e-12)
        np.testing.assert_allclose(quat_log(-e), w, atol=1e-12)  # q and -q: the same rotation
        for ei in e:
            np.testing.assert_allclose(quat_log(ei), pin.log3(quat_matrix(ei)), atol=1e-9)
    v = rng.normal(size=(6, 3))
    np.testing.assert_allclose(hat(v) @ v[1], np.cross(v, v[1]), atol=1e-14)


def test_yaw_is_the_heading_of_the_x_axis():
    rng = np.random.default_rng(5)
    q = rng.normal(size=(30, 4))
    R = quat_matrix(q)
    np.testing.assert_allclose(yaw(q), np.arctan2(R[:, 1, 0], R[:, 0, 0]), atol=1e-12)
    np.testing.assert_allclose(yaw(q[:, [3, 0, 1, 2]], "wxyz"), yaw(q), atol=0)
    for qi, Ri in zip(q, R, strict=True):
        rpy = pin.rpy.matrixToRpy(Ri)
        np.testing.assert_allclose(yaw(qi), rpy[2], atol=1e-10)


def test_integrate_and_difference_sizes_are_checked():
    q0 = np.concatenate([np.zeros(3), [0.0, 0.0, 0.0, 1.0], np.zeros(12)])
    with pytest.raises(ProblemError, match="dq of size 6"):
        integrate(q0, np.zeros(19))
    with pytest.raises(ProblemError, match="q of size 7"):
        difference(q0, np.zeros(18))
    R0 = quat_matrix(q0[3:7])
    dq = np.arange(18) * 0.1
    np.testing.assert_array_equal(integrate(q0, dq, R0), integrate(q0, dq))


def test_quat_from_rpy_against_pinocchio():
    rng = np.random.default_rng(7)
    rpy = rng.uniform(-3.0, 3.0, size=(20, 3))
    rpy[:, 1] *= 0.5  # pitch in (-pi/2, pi/2)
    q = quat_from_rpy(rpy[:, 0], rpy[:, 1], rpy[:, 2])
    for qi, ri in zip(q, rpy, strict=True):
        np.testing.assert_allclose(quat_matrix(qi), pin.rpy.rpyToMatrix(ri), atol=1e-12)
        assert abs(np.linalg.norm(qi) - 1.0) < 1e-14
    np.testing.assert_allclose(quat_from_rpy(0.1, 0.2, rpy[:, 2])[3],
                               quat_from_rpy(0.1, 0.2, rpy[3, 2]), atol=0)  # broadcast


def test_wxyz_order_of_product_and_exp():
    rng = np.random.default_rng(8)
    a, b = rng.normal(size=(2, 7, 4))
    w = rng.normal(size=(7, 3))
    to_wxyz = [3, 0, 1, 2]
    np.testing.assert_array_equal(quat_mul(a[:, to_wxyz], b[:, to_wxyz], "wxyz"),
                                  quat_mul(a, b)[:, to_wxyz])
    np.testing.assert_array_equal(quat_mul(a[0, to_wxyz], b[0, to_wxyz], "wxyz"),
                                  quat_mul(a[0], b[0])[to_wxyz])
    np.testing.assert_array_equal(quat_exp(w, "wxyz"), quat_exp(w)[:, to_wxyz])
    with pytest.raises(ValueError, match="order"):
        quat_exp(w, "zyxw")
    with pytest.raises(ValueError, match="order"):
        quat_mul(a, b, "wzyx")


def test_matrix_quat_is_mujocos_mat2quat():
    """Every branch (positive trace, then x, y or z largest): the rotation of the result is
    the input's, and the quaternion is MuJoCo's, sign included."""
    mujoco = pytest.importorskip("mujoco")
    rng = np.random.default_rng(9)
    quats = rng.normal(size=(40, 4))
    quats[:4] = [[1.0, 0.0, 0.0, 0.0], [0.01, 1.0, 0.1, 0.0], [0.0, -0.1, 1.0, 0.2],
                 [0.02, 0.1, 0.2, -1.0]]  # wxyz: w, x, y, z largest in turn
    R = quat_matrix(quats, "wxyz")
    got = matrix_quat(R, "wxyz")
    for Ri, gi in zip(R, got, strict=True):
        ref = np.zeros(4)
        mujoco.mju_mat2Quat(ref, Ri.ravel())
        np.testing.assert_allclose(gi, ref, atol=1e-15)
    np.testing.assert_allclose(quat_matrix(got, "wxyz"), R, atol=1e-14)
    np.testing.assert_array_equal(matrix_quat(R), got[:, [1, 2, 3, 0]])
    np.testing.assert_array_equal(matrix_quat(R[5], "wxyz"), got[5])


def test_matrix_yaw_and_heading_frame_velocity():
    rng = np.random.default_rng(10)
    q = rng.normal(size=(20, 4))  # not normalized
    R = quat_matrix(q)
    psi = matrix_yaw(R)
    np.testing.assert_allclose(psi, yaw(q), atol=1e-12)
    assert matrix_yaw(R[0]) == psi[0]
    for qi, Ri, vi in zip(q, R, rng.normal(size=(20, 3)), strict=True):
        c, s = np.cos(matrix_yaw(Ri)), np.sin(matrix_yaw(Ri))
        vw = Ri @ vi
        np.testing.assert_allclose(heading_xy(qi, vi), [c * vw[0] + s * vw[1],
                                                        -s * vw[0] + c * vw[1]], atol=1e-14)
