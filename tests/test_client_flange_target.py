"""The client KUKA's flange target in compiled form (facility.client_robot.kernels) against Pinocchio's SE3
products, the readable ClientSide's own computation, bit for bit."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from facility.client_robot.kernels import flange_target_rot_into, se3_product_into


def _random_se3(rng) -> pin.SE3:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    R = pin.Quaternion(*q).normalized().matrix()
    return pin.SE3(R, rng.uniform(-3.0, 3.0, size=3))


def test_se3_product_is_pinocchios_bit_for_bit():
    rng = np.random.default_rng(15)
    R, p = np.empty((3, 3)), np.empty(3)
    for _ in range(3000):
        a, b = _random_se3(rng), _random_se3(rng)
        ref = a * b
        se3_product_into(a.rotation, a.translation, b.rotation, b.translation, R, p)
        assert np.array_equal(R, ref.rotation) and np.array_equal(p, ref.translation)


def test_flange_target_is_the_readable_chain_bit_for_bit():
    """((T_base_lab T_lab_inertial) T_inertial_client) T_client_flange, as ClientSide._flange_target_of
    evaluates it (Python's left-to-right ``*``), with A = the first product computed once by Pinocchio;
    the client's rotation off orthonormal by rounding as an integrated state is."""
    rng = np.random.default_rng(16)
    R, p = np.empty((3, 3)), np.empty(3)
    for _ in range(2000):
        base_lab, lab_inertial, client_flange = _random_se3(rng), _random_se3(rng), _random_se3(rng)
        c = _random_se3(rng)
        R_c = c.rotation + rng.normal(scale=1e-13, size=(3, 3))
        ref = base_lab * lab_inertial * pin.SE3(R_c, c.translation) * client_flange
        A = base_lab * lab_inertial
        flange_target_rot_into(A.rotation, A.translation, np.ascontiguousarray(c.translation),
                               np.ascontiguousarray(R_c), client_flange.rotation, client_flange.translation, R, p)
        assert np.array_equal(R, ref.rotation) and np.array_equal(p, ref.translation)
