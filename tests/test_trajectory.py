"""controllers.trajectory: minimum-jerk references, checked by finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from controllers.trajectory import MinimumJerkTrajectory, Waypoint, euler321_to_matrix

START_POS = np.array([0.4, -0.1, 1.3])
START_ROT = pin.exp3(np.array([0.3, -2.0, 0.4]))
WAYPOINTS = [
    Waypoint(1.0),
    Waypoint(3.0, (0.10, 0.10, -0.10), (0.0, 20.0, 0.0)),
    Waypoint(4.5, (-0.05, 0.2, 0.0), (30.0, -10.0, 15.0)),
]
H = 1e-5  # central differences: O(H^2 x''') ~ 1e-10, round-off O(eps / H) ~ 1e-11


@pytest.fixture
def traj() -> MinimumJerkTrajectory:
    return MinimumJerkTrajectory(START_POS, START_ROT, WAYPOINTS)


def _times():
    return np.concatenate([np.linspace(1.01, 2.99, 23), np.linspace(3.01, 4.49, 17)])


def test_euler321_is_z_y_x_intrinsic():
    for angles in [(0.1, 0.2, 0.3), (-1.0, 0.5, 2.0), (3.0, -1.4, -0.2)]:
        expected = Rotation.from_euler("ZYX", angles).as_matrix()  # Rz(psi) Ry(theta) Rx(phi)
        np.testing.assert_allclose(euler321_to_matrix(*angles), expected, atol=1e-15)


def test_twist_is_the_derivative_of_the_pose(traj):
    for t in _times():
        a, b, r = traj(t - H), traj(t + H), traj(t)
        np.testing.assert_allclose(r.twist[:3], (b.pos_m - a.pos_m) / (2 * H), atol=1e-8)
        # R(t-h)^T R(t+h) = exp(2h w_body): map to world axes with R(t-h) (O(h) apart from R(t))
        w = a.rot @ pin.log3(a.rot.T @ b.rot) / (2 * H)
        np.testing.assert_allclose(r.twist[3:], w, atol=1e-8)


def test_accel_is_the_derivative_of_the_twist(traj):
    for t in _times():
        a, b, r = traj(t - H), traj(t + H), traj(t)
        np.testing.assert_allclose(r.accel, (b.twist - a.twist) / (2 * H), atol=1e-7)


def test_rotation_is_orthonormal(traj):
    for t in _times():
        rot = traj(t).rot
        np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-14)
        assert np.linalg.det(rot) == pytest.approx(1.0, abs=1e-14)


def test_reaches_every_waypoint_at_rest(traj):
    for w in WAYPOINTS:
        for t in (w.t_s, w.t_s - 1e-9, w.t_s + 1e-9):
            r = traj(t)
            np.testing.assert_allclose(r.pos_m, START_POS + np.array(w.pos_offset_m), atol=1e-9)
            expected_rot = Rotation.from_euler("ZYX", np.deg2rad(w.euler321_deg)).as_matrix() @ START_ROT
            np.testing.assert_allclose(r.rot, expected_rot, atol=1e-9)
            np.testing.assert_allclose(r.twist, 0.0, atol=1e-9)
            np.testing.assert_allclose(r.accel, 0.0, atol=1e-6)


def test_holds_before_the_first_and_after_the_last_waypoint(traj):
    first, last = traj(WAYPOINTS[0].t_s), traj(WAYPOINTS[-1].t_s)
    for t, ref in ((0.0, first), (0.5, first), (5.0, last), (100.0, last)):
        r = traj(t)
        np.testing.assert_allclose(r.pos_m, ref.pos_m, atol=1e-15)
        np.testing.assert_allclose(r.rot, ref.rot, atol=1e-15)
        np.testing.assert_array_equal(r.twist, 0.0)
        np.testing.assert_array_equal(r.accel, 0.0)


def test_minimum_jerk_time_law():
    # Straight line in position, peak speed 15/8 D / T at mid-segment (s' = 30 tau^2 (1-tau)^2).
    traj = MinimumJerkTrajectory(START_POS, START_ROT, [Waypoint(0.0), Waypoint(2.0, (0.3, 0.0, -0.4))])
    mid = traj(1.0)
    np.testing.assert_allclose(mid.pos_m, START_POS + 0.5 * np.array([0.3, 0.0, -0.4]), atol=1e-15)
    np.testing.assert_allclose(mid.twist[:3], 15 / 8 * np.array([0.3, 0.0, -0.4]) / 2.0, atol=1e-14)
    np.testing.assert_allclose(mid.accel, 0.0, atol=1e-14)
    np.testing.assert_allclose(mid.rot, START_ROT, atol=1e-15)
    for t in np.linspace(0.05, 1.95, 11):
        d = traj(t).pos_m - START_POS
        assert abs(np.cross(d, [0.3, 0.0, -0.4])).max() < 1e-15  # on the line


def test_orientation_follows_a_fixed_axis():
    rot_goal_offset = (40.0, 0.0, 0.0)  # yaw 40 deg applied in the inertial frame
    traj = MinimumJerkTrajectory(START_POS, START_ROT, [Waypoint(0.0), Waypoint(1.0, euler321_deg=rot_goal_offset)])
    for t in np.linspace(0.1, 0.9, 9):
        r = traj(t)
        w = r.twist[3:]
        np.testing.assert_allclose(np.cross(w / np.linalg.norm(w), [0, 0, 1]), 0.0, atol=1e-12)
        angle = np.linalg.norm(pin.log3(r.rot @ START_ROT.T))
        tau = t
        assert angle == pytest.approx(np.deg2rad(40.0) * (10 * tau**3 - 15 * tau**4 + 6 * tau**5), abs=1e-12)


@pytest.mark.parametrize("times", [(1.0, 1.0), (2.0, 1.0), (0.0, 3.0, 3.0)])
def test_rejects_non_increasing_times(times):
    with pytest.raises(ValueError, match="increase"):
        MinimumJerkTrajectory(START_POS, START_ROT, [Waypoint(t) for t in times])


def test_single_waypoint_is_a_constant_reference():
    traj = MinimumJerkTrajectory(START_POS, START_ROT, [Waypoint(0.0, (0.01, 0.0, 0.0))])
    for t in (0.0, 1.0, 10.0):
        r = traj(t)
        np.testing.assert_allclose(r.pos_m, START_POS + [0.01, 0.0, 0.0], atol=1e-15)
        np.testing.assert_array_equal(r.twist, 0.0)
