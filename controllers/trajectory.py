"""Reference trajectories in the inertial frame: minimum-jerk between waypoints."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

__all__ = ["Reference", "Waypoint", "MinimumJerkTrajectory", "euler321_to_matrix"]


@dataclass(frozen=True)
class Reference:
    """The desired tool motion at one instant, all in the inertial frame.

    Attributes:
        pos_m: desired tool position [m] (3,).
        rot: desired tool orientation, tool -> inertial (3x3).
        twist: desired [v (m/s), w (rad/s)] (6,).
        accel: desired [p'' (m/s^2), w' (rad/s^2)] (6,).
    """

    pos_m: np.ndarray
    rot: np.ndarray
    twist: np.ndarray
    accel: np.ndarray


@dataclass(frozen=True)
class Waypoint:
    """A pose to reach at ``t_s``, as offsets from the start pose.

    Attributes:
        t_s: time at which the pose is reached [s].
        pos_offset_m: position offset from the start tool position, inertial frame [m].
        euler321_deg: [psi, theta, phi] (yaw z, pitch y, roll x) of the rotation applied,
            in the inertial frame, to the start tool orientation [deg].
    """

    t_s: float
    pos_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    euler321_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)


def euler321_to_matrix(psi: float, theta: float, phi: float) -> np.ndarray:
    """R = Rz(psi) Ry(theta) Rx(phi), angles in rad."""
    cz, sz = np.cos(psi), np.sin(psi)
    cy, sy = np.cos(theta), np.sin(theta)
    cx, sx = np.cos(phi), np.sin(phi)
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1.0]])
    ry = np.array([[cy, 0, sy], [0, 1.0, 0], [-sy, 0, cy]])
    rx = np.array([[1.0, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return rz @ ry @ rx


def _min_jerk(tau: float) -> tuple[float, float, float]:
    """s, ds/dtau, d2s/dtau2 of 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1]."""
    t2 = tau * tau
    s = t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2)
    ds = 30.0 * t2 * (1.0 - 2.0 * tau + t2)
    dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2)
    return s, ds, dds


class MinimumJerkTrajectory:
    """Rest-to-rest minimum-jerk segments between waypoints.

    Position follows the straight line, orientation the geodesic (constant rotation
    axis), both with the same minimum-jerk time law, so every segment starts and ends
    at rest with zero acceleration. Before the first and after the last waypoint the
    reference holds still.
    """

    def __init__(self, start_pos_m: np.ndarray, start_rot: np.ndarray, waypoints: list[Waypoint]) -> None:
        times = [w.t_s for w in waypoints]
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ValueError(f"waypoint times must increase strictly, got {times}")
        self.start_time_s = times[0] if times else 0.0
        self.end_time_s = times[-1] if times else 0.0
        self._t = np.array(times, dtype=float)
        self._pos = [np.asarray(start_pos_m, float) + np.asarray(w.pos_offset_m, float) for w in waypoints]
        self._rot = [euler321_to_matrix(*np.deg2rad(w.euler321_deg)) @ start_rot for w in waypoints]
        self._axis = [pin.log3(a.T @ b) for a, b in zip(self._rot, self._rot[1:])]
        if not waypoints:
            self._pos, self._rot = [np.asarray(start_pos_m, float)], [np.asarray(start_rot, float)]

    def __call__(self, t_s: float) -> Reference:
        zero6 = np.zeros(6)
        if len(self._t) < 2 or t_s <= self._t[0]:
            return Reference(self._pos[0].copy(), self._rot[0].copy(), zero6, zero6.copy())
        if t_s >= self._t[-1]:
            return Reference(self._pos[-1].copy(), self._rot[-1].copy(), zero6, zero6.copy())
        k = int(np.searchsorted(self._t, t_s, side="right")) - 1
        t0, t1 = self._t[k], self._t[k + 1]
        dur = t1 - t0
        s, ds, dds = _min_jerk((t_s - t0) / dur)
        ds /= dur
        dds /= dur * dur
        dp = self._pos[k + 1] - self._pos[k]
        r0, axis = self._rot[k], self._axis[k]
        twist = np.empty(6)
        accel = np.empty(6)
        twist[:3], accel[:3] = dp * ds, dp * dds
        axis_world = r0 @ axis  # exp(s axis) turns about a fixed axis: w = R0 axis s'
        twist[3:], accel[3:] = axis_world * ds, axis_world * dds
        return Reference(self._pos[k] + dp * s, r0 @ pin.exp3(axis * s), twist, accel)
