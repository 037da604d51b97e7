"""Pose error with quaternions, paper eq. 5-7."""

from __future__ import annotations

import numpy as np

from controllers.kernels import quat_wxyz_from_matrix_into

__all__ = ["pose_error", "orientation_error", "quat_wxyz_from_matrix"]


def quat_wxyz_from_matrix(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (Shepperd's method)."""
    q = np.empty(4)
    quat_wxyz_from_matrix_into(np.ascontiguousarray(rot, dtype=float), q)
    return q


def orientation_error(rot_current: np.ndarray, rot_target: np.ndarray) -> np.ndarray:
    """Orientation error Delta phi = 2 E^T eps, eq. 5, in the inertial frame [rad] (3,).

    Sign convention: the paper's eq. 6 takes position error as current - target but
    eq. 5 builds the quaternion of R_phi = R_t R_c^T (target relative to current), the
    opposite sense. We use current - target for both, i.e. the quaternion (eta, eps)
    of R_c R_t^T, so that the gains of eq. 11 and 15 act with one sign on all six axes.
    With E = eta I - skew(eps), E^T eps = eta eps, so Delta phi = 2 eta eps
    (= sin(angle) * axis; ~ angle * axis for small errors). eta >= 0 picks the short way.
    """
    q = quat_wxyz_from_matrix(rot_current @ rot_target.T)
    eta, eps = q[0], q[1:]
    skew = np.array([[0.0, -eps[2], eps[1]], [eps[2], 0.0, -eps[0]], [-eps[1], eps[0], 0.0]])
    E = eta * np.eye(3) - skew
    return 2.0 * E.T @ eps


def pose_error(
    pos_current_m: np.ndarray,
    rot_current: np.ndarray,
    pos_target_m: np.ndarray,
    rot_target: np.ndarray,
) -> np.ndarray:
    """Delta x = [Delta p; Delta phi], eq. 7, current minus target, inertial frame (6,)."""
    out = np.empty(6)
    out[:3] = pos_current_m - pos_target_m  # eq. 6
    out[3:] = orientation_error(rot_current, rot_target)
    return out
