"""The one controller interface: (state, reference) -> joint torques."""

from __future__ import annotations

import abc

import numpy as np

from controllers.free_floating import FreeFloatingModel, ServicerState
from controllers.kernels import pose_error_into
from controllers.trajectory import Reference

__all__ = ["Controller", "ControlOutput"]


class ControlOutput:
    """What one control step computed, kept for recording (no allocation per cycle)."""

    __slots__ = ("tau_Nm", "error", "ee_pos_m", "ee_rot")

    def __init__(self, n: int) -> None:
        self.tau_Nm = np.zeros(n)
        self.error = np.zeros(6)  # [Delta p (m); Delta phi (rad)], current - target
        self.ee_pos_m = np.zeros(3)
        self.ee_rot = np.eye(3)


class Controller(abc.ABC):
    """Flight software under test. Knows the free-floating model, never the plant.

    Subclasses implement ``torque``; the base class updates the model and computes the
    pose error (eq. 5-7) once, so both controllers see the same numbers.
    """

    name: str = "controller"

    def __init__(self, model: FreeFloatingModel, null_damping_Nms_per_rad: np.ndarray) -> None:
        self.model = model
        self.D_n = np.asarray(null_damping_Nms_per_rad, float)
        self.out = ControlOutput(model.n)

    def __call__(self, state: ServicerState, ref: Reference) -> ControlOutput:
        m = self.model.update(state)
        out = self.out
        pose_error_into(m.ee_pos_m, m.ee_rot, ref.pos_m, ref.rot, out.error)
        out.ee_pos_m[:] = m.ee_pos_m
        out.ee_rot[:] = m.ee_rot
        self.torque(m, state, ref, out.error, out.tau_Nm)
        return out

    @abc.abstractmethod
    def torque(self, m: FreeFloatingModel, state: ServicerState, ref: Reference, dx: np.ndarray,
               tau_out: np.ndarray) -> None:
        """Write the joint torques [Nm] (n,) for the updated model and pose error dx."""

    def null_space_torque(self, m: FreeFloatingModel, qd: np.ndarray) -> np.ndarray:
        """(I - J*^T J_bar^T) Gamma with Gamma = -D_n qd (eq. 8): joint damping that
        produces no end-effector acceleration (readable form; the laws fuse it)."""
        gamma = -self.D_n * qd
        return gamma - m.J_star.T @ (m.J_bar.T @ gamma)
