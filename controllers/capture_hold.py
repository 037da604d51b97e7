"""Hold at capture: when the gripper reports closed, the reference freezes at the tool's measured pose.

After a grasp the flight software has no reason to keep pulling the tool towards a
reference a few millimetres away: the weld (the gripper) now fixes the tool to the
handle, so whatever tracking error the approach left (the JT law's lag behind a moving
handle, ~5 mm in capture_tumbling) is frozen into the stack, and the impedance (eq. 8,
11) turns it into a constant joint torque, an internal load of kp x 5 mm on the stack
that the gears' stiction then lets stick and slip. A flight program switches to "hold"
at grasp; ``HoldAtCapture`` is that switch, for any reference:

* at the first cycle the gripper reports closed (``closed()`` True, the plant's gripper
  state at the instant being controlled, passed in as a callable as the target pose is),
  it reads the tool's measured pose ``tool_pose()`` (p [m], R, inertial: what the flight
  software computes from its measured base state and joints) and holds it from that
  cycle on, with zero twist and acceleration relative to a measured frame ``frame()``
  (p_f, R_f, v_f, w_f, inertial): the held pose is p_r = R_f^T (p - p_f), R_r = R_f^T R,
  carried along by the frame's pose and twist with relative_trajectory's composition
  (zero relative twist and acceleration);
* the frame the flight software holds in is the servicer's own satellite frame (its
  measured base state; facility.build passes it): the arm then keeps the stack's shape,
  a rigid stack whose attitude the (here absent) attitude control would take over, and
  the stack keeps the angular momentum the client brought (a tumbling client's stack
  turns as a whole). The two other frames a reader might think of do not hold the stack:
  an inertial hold (``frame`` None, offered for a client at rest) would drag the tool
  against the turning stack, and a hold relative to the captured handle is no hold at
  all: tool and handle are welded, so the pose error relative to the handle is constant
  whatever the arm does and the impedance has no authority over the arm's shape (the
  JT law then only damps; measured in docs/contact.md).

At the latching cycle the pose error (eq. 5-7) is zero by construction, so the
impedance's spring term is zero and its damping acts on the tool's motion relative to
the held frame only; what remains of the joint torque is the law's feed-forward and null
space terms. This module imports nothing of the plant.
"""

from __future__ import annotations

import numpy as np

from controllers.relative_trajectory import compose_into
from controllers.trajectory import Reference

__all__ = ["HoldAtCapture"]


class HoldAtCapture:
    """``inner``'s reference until the gripper closes, then the tool's pose at closing, held.

    Args:
        inner: the reference before capture, an object with ``sample(t_s) -> Reference``
            (``MinimumJerkTrajectory`` or ``TargetRelativeTrajectory``).
        closed: callable returning True once the gripper is closed (at the instant being
            controlled).
        tool_pose: callable returning the tool's measured pose (p (3,) [m], R (3x3) tool ->
            inertial) at the instant being controlled; called once, at the latching cycle.
        frame: callable returning the pose and twist of the frame the hold is fixed in
            (p [m], R, v [m/s], w [rad/s], inertial, v the frame origin's velocity) at the
            instant being controlled; None: the inertial frame.

    Attributes:
        latched_t_s: the time of the latching cycle [s] (None before capture).
        held_pos_m, held_rot: the held pose in ``frame`` (inertial without one).
    """

    def __init__(self, inner, closed, tool_pose, frame=None) -> None:
        self.inner = inner
        self.closed = closed
        self.tool_pose = tool_pose
        self.frame = frame
        self.start_time_s = getattr(inner, "start_time_s", 0.0)
        self.end_time_s = getattr(inner, "end_time_s", 0.0)
        self.latched_t_s: float | None = None
        self.held_pos_m = np.zeros(3)
        self.held_rot = np.eye(3)
        self._zero6 = np.zeros(6)
        self._out = Reference(np.zeros(3), np.eye(3), np.zeros(6), np.zeros(6))

    def reset(self) -> None:
        """Open again (a plant reset)."""
        self.latched_t_s = None

    def __call__(self, t_s: float) -> Reference:
        ref = self.sample(t_s)
        return Reference(ref.pos_m.copy(), ref.rot.copy(), ref.twist.copy(), ref.accel.copy())

    def sample(self, t_s: float) -> Reference:
        """The reference at t_s, into one reused object (overwritten by the next call)."""
        if self.latched_t_s is None:
            if not self.closed():
                return self.inner.sample(t_s)
            self._latch(t_s)
        out = self._out
        if self.frame is None:
            return out  # the inertial hold: written once at latching, zero twist and acceleration
        p_f, R_f, v_f, w_f = self.frame()
        compose_into(np.ascontiguousarray(p_f, dtype=np.float64), np.ascontiguousarray(R_f, dtype=np.float64),
                     np.ascontiguousarray(v_f, dtype=np.float64), np.ascontiguousarray(w_f, dtype=np.float64),
                     self.held_pos_m, self.held_rot, self._zero6, self._zero6,
                     out.pos_m, out.rot, out.twist, out.accel)
        return out

    def _latch(self, t_s: float) -> None:
        p, R = self.tool_pose()
        p = np.asarray(p, dtype=np.float64)
        R = np.asarray(R, dtype=np.float64)
        if self.frame is None:
            self.held_pos_m[:] = p
            self.held_rot[:] = R
            out = self._out
            out.pos_m[:] = p
            out.rot[:] = R
            out.twist[:] = 0.0
            out.accel[:] = 0.0
        else:
            p_f, R_f, _, _ = self.frame()
            R_f = np.asarray(R_f, dtype=np.float64)
            self.held_pos_m[:] = R_f.T @ (p - np.asarray(p_f, dtype=np.float64))
            self.held_rot[:] = R_f.T @ R
        self.latched_t_s = round(float(t_s), 9)
