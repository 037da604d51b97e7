"""The compiled helpers of the 1 ms cycle against independent computations."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin

from facility.kernels import (
    _integrate_quat,
    _rotate,
    _solve6,
    as_index,
    pose_chain_into,
    servo_into,
    torque_loop_into,
)


def _unit_quat(rng):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def test_quaternion_helpers_match_mujoco(rng):
    for _ in range(20):
        q, v, w = _unit_quat(rng), rng.normal(size=3), rng.normal(size=3)
        ref, out = np.zeros(3), np.zeros(3)
        mujoco.mju_rotVecQuat(ref, v, q)
        _rotate(q, v, out)
        np.testing.assert_allclose(out, ref, atol=1e-14)
        ref4, out4 = q.copy(), np.zeros(4)
        mujoco.mju_quatIntegrate(ref4, w, 0.01)
        _integrate_quat(q, w, 0.01, out4)
        np.testing.assert_allclose(out4, ref4, atol=1e-14)


def test_solve6_matches_lapack(rng):
    for _ in range(20):
        A, b, out = rng.normal(size=(6, 6)), rng.normal(size=6), np.zeros(6)
        _solve6(A, b, out)
        np.testing.assert_allclose(out, np.linalg.solve(A, b), rtol=1e-9, atol=1e-10)


def test_torque_loop_and_servo_laws(rng):
    tau_d, tau_s, dts = rng.normal(size=7) * 50, rng.normal(size=7) * 50, rng.normal(size=7) * 100
    limit = np.full(7, 60.0)
    out = np.zeros(7)
    torque_loop_into(tau_d, tau_s, dts, 2.0, 0.012, limit, out)
    np.testing.assert_allclose(out, np.clip(tau_d + 2.0 * (tau_d - tau_s) - 0.012 * dts, -limit, limit))
    q_c, qd_c, q, qd, bias = (rng.normal(size=6) for _ in range(5))
    kp, kd, ki = rng.uniform(1, 10, size=(3, 6))
    integral, out6 = rng.normal(size=6), np.zeros(6)
    expected_int = integral + (q_c - q) * 0.001
    expected = np.clip(kp * (q_c - q) + kd * (qd_c - qd) + ki * expected_int + bias, -5, 5)
    servo_into(q_c, qd_c, q, qd, bias, kp, kd, ki, integral, 0.001, np.full(6, 5.0), out6)
    np.testing.assert_allclose(integral, expected_int)
    np.testing.assert_allclose(out6, expected)


def test_pose_chain_matches_se3_products(rng):
    A, X, B = (pin.SE3.Random() for _ in range(3))
    pos, rot = np.zeros(3), np.zeros((3, 3))
    pose_chain_into(A.rotation, A.translation, X.translation, X.rotation.ravel(), B.rotation, B.translation,
                    pos, rot)
    T = A * X * B
    np.testing.assert_allclose(pos, T.translation, atol=1e-12)
    np.testing.assert_allclose(rot, T.rotation, atol=1e-12)


def test_as_index_gives_views_only_for_even_spacing():
    data = np.arange(20.0)
    assert isinstance(as_index([3, 5, 7, 9]), slice)
    np.testing.assert_array_equal(data[as_index([3, 5, 7, 9])], [3, 5, 7, 9])
    np.testing.assert_array_equal(data[as_index([1, 2, 4])], [1, 2, 4])
    np.testing.assert_array_equal(data[as_index([6])], [6])


def test_compiled_pose_error_matches_the_readable_eq5(rng):
    from controllers.kernels import pose_error_into
    from controllers.pose_error import pose_error

    for _ in range(50):
        Rc, Rt = pin.SE3.Random().rotation, pin.SE3.Random().rotation
        pc, pt = rng.normal(size=3), rng.normal(size=3)
        out = np.zeros(6)
        pose_error_into(pc, Rc, pt, Rt, out)
        np.testing.assert_allclose(out, pose_error(pc, Rc, pt, Rt), atol=1e-13)
