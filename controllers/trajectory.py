"""Reference trajectories in the inertial frame: minimum-jerk between waypoints."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from controllers.kernels import min_jerk_segment_into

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
        self._dp = [b - a for a, b in zip(self._pos, self._pos[1:])]
        self._out = Reference(np.zeros(3), np.eye(3), np.zeros(6), np.zeros(6))

    def __call__(self, t_s: float) -> Reference:
        """The reference at t_s, as a new object."""
        ref = self.sample(t_s)
        return Reference(ref.pos_m.copy(), ref.rot.copy(), ref.twist.copy(), ref.accel.copy())

    def sample(self, t_s: float) -> Reference:
        """The reference at t_s, written into one reused object (the 1 ms loop's path).

        The returned arrays are overwritten by the next call: copy what must outlive it.
        """
        out = self._out
        t = self._t
        if len(t) < 2 or t_s <= t[0] or t_s >= t[-1]:
            k = 0 if (len(t) < 2 or t_s <= t[0]) else -1
            out.pos_m[:] = self._pos[k]
            out.rot[:] = self._rot[k]
            out.twist[:] = 0.0
            out.accel[:] = 0.0
            return out
        k = int(np.searchsorted(t, t_s, side="right")) - 1
        dur = t[k + 1] - t[k]
        min_jerk_segment_into((t_s - t[k]) / dur, dur, self._pos[k], self._dp[k],
                              self._rot[k], self._axis[k], out.pos_m, out.rot, out.twist, out.accel)
        return out
