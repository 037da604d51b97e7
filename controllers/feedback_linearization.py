"""Feedback linearization of the free-floating dynamics, paper eq. 13 and 15."""

from __future__ import annotations

import numpy as np

from controllers.base import Controller
from controllers.kernels import feedback_linearization_law
from controllers.free_floating import FreeFloatingModel, ServicerState
from controllers.trajectory import Reference

__all__ = ["FeedbackLinearizationController"]


class FeedbackLinearizationController(Controller):
    """tau = H* J_bar (u - mu) + (I - J*^T J_bar^T) Gamma, with F_e = 0 (eq. 13).

    u = x_t'' - M^-1 (K_p dx + K_d dx') (eq. 15 written so that eq. 16,
    M dx'' + K_d dx' + K_p dx = 0, holds for any M; for the paper's M = I both agree).
    H* J_bar = J*^T Lambda, which is what is computed.

    Args:
        kp: K_p diagonal [1/s^2] (6,), kd: K_d diagonal [1/s] (6,), mass: M diagonal (6,).
        null_damping: D_n diagonal [Nm s/rad] (7,).
    """

    name = "feedback_linearization"

    def __init__(self, model: FreeFloatingModel, kp, kd, mass, null_damping) -> None:
        super().__init__(model, null_damping)
        self.K_p = np.asarray(kp, float)
        self.K_d = np.asarray(kd, float)
        self.M_inv = 1.0 / np.asarray(mass, float)

    def torque(self, m: FreeFloatingModel, state: ServicerState, ref: Reference, dx: np.ndarray,
               tau_out: np.ndarray) -> None:
        feedback_linearization_law(m.J_star, m.L_s, m.M, m.data.nle, m.J, m.drift_acceleration(),
                                   m.ee_twist, ref.twist, ref.accel, dx, self.K_p, self.K_d,
                                   self.M_inv, self.D_n, state.qd_radps, tau_out)
