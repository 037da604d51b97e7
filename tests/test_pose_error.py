"""controllers.pose_error: eq. 5-7 with the current-minus-target sign."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from controllers.pose_error import orientation_error, pose_error, quat_wxyz_from_matrix


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


@pytest.fixture
def rotations(rng):
    return [pin.exp3(rng.normal(size=3)) for _ in range(20)]


def test_zero_at_equality(rotations, rng):
    for rot in rotations:
        p = rng.normal(size=3)
        np.testing.assert_allclose(pose_error(p, rot, p.copy(), rot.copy()), 0.0, atol=1e-15)


@pytest.mark.parametrize("angle", [1e-4, 1e-2, 0.3, 1.5, 2.5, np.pi - 1e-3, np.pi + 1e-3, 4.0, 6.0])
def test_rotation_about_an_axis_gives_sin_angle_axis(rotations, rng, angle):
    """R_c = exp(angle axis) R_t => Delta phi = 2 eta eps = sin(angle) axis (world axes).

    For angles above pi the quaternion of R_c R_t^T has eta < 0 unless its sign is
    flipped; 2 eta eps is invariant under (eta, eps) -> (-eta, -eps), so the formula must
    hold across pi, i.e. the error is symmetric under the quaternion's sign flip.
    """
    for rot_t in rotations[:5]:
        axis = _unit(rng.normal(size=3))
        rot_c = pin.exp3(angle * axis) @ rot_t
        np.testing.assert_allclose(orientation_error(rot_c, rot_t), np.sin(angle) * axis, atol=1e-12)


def test_small_rotation_is_angle_times_axis_current_minus_target(rotations):
    axis = _unit([0.3, -1.0, 0.5])
    angle = 1e-3
    for rot_t in rotations[:5]:
        rot_c = pin.exp3(angle * axis) @ rot_t  # current is rotated by +angle from target
        err = orientation_error(rot_c, rot_t)
        np.testing.assert_allclose(err, angle * axis, atol=angle**3)
        # swapping current and target flips the sign, like Delta p = p_c - p_t
        np.testing.assert_allclose(orientation_error(rot_t, rot_c), -err, atol=1e-15)


def test_position_part_is_current_minus_target(rng):
    rot = np.eye(3)
    p_c, p_t = rng.normal(size=3), rng.normal(size=3)
    err = pose_error(p_c, rot, p_t, rot)
    np.testing.assert_allclose(err[:3], p_c - p_t, atol=0)
    np.testing.assert_allclose(err[3:], 0.0, atol=0)


@pytest.mark.parametrize("axis", [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (0, 1, 1)])
@pytest.mark.parametrize("angle", [0.0, 0.5, 3.0, np.pi])
def test_quaternion_matches_mujoco_on_every_branch(axis, angle):
    # Rotations near pi about each axis exercise every branch of Shepperd's method.
    rot = pin.exp3(angle * _unit(axis))
    q = quat_wxyz_from_matrix(rot)
    ref = np.zeros(4)
    mujoco.mju_mat2Quat(ref, rot.ravel())
    ref *= np.sign(ref[0]) if ref[0] != 0 else 1.0
    assert q[0] >= 0.0
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-15)
    # equal up to the sign of the whole quaternion (w = 0 at exactly pi is ambiguous)
    assert min(np.abs(q - ref).max(), np.abs(q + ref).max()) < 1e-12


def test_quaternion_of_random_rotations(rotations):
    for rot in rotations:
        q = quat_wxyz_from_matrix(rot)
        x, y, z, w = Rotation.from_matrix(rot).as_quat()  # scipy: xyzw
        ref = np.array([w, x, y, z]) * (1 if w >= 0 else -1)
        np.testing.assert_allclose(q, ref, atol=1e-12)
