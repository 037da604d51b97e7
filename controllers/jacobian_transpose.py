"""Generalized-Jacobian-transpose impedance controller, paper eq. 8 and 11."""

from __future__ import annotations

import numpy as np

from controllers.base import Controller
from controllers.kernels import jacobian_transpose_law
from controllers.free_floating import FreeFloatingModel, ServicerState
from controllers.trajectory import Reference

__all__ = ["JacobianTransposeController"]


class JacobianTransposeController(Controller):
    """tau = J*^T F + (I - J*^T J_bar^T) Gamma, F = -(K_P dx + K_D dx').

    dx and dx' are current minus target (see ``pose_error``), so the paper's eq. 11
    appears with a minus sign: F pulls the tool toward the target. No feedforward of
    the reference acceleration: a regulation law used for tracking, as in the paper.

    Args:
        kp: K_P diagonal, [N/m] x3 then [Nm/rad] x3.
        kd: K_D diagonal, [N s/m] x3 then [Nm s/rad] x3.
        null_damping: D_n diagonal [Nm s/rad] (7,).
    """

    name = "jacobian_transpose"

    def __init__(self, model: FreeFloatingModel, kp, kd, null_damping) -> None:
        super().__init__(model, null_damping)
        self.K_P = np.asarray(kp, float)
        self.K_D = np.asarray(kd, float)

    def torque(self, m: FreeFloatingModel, state: ServicerState, ref: Reference, dx: np.ndarray,
               tau_out: np.ndarray) -> None:
        jacobian_transpose_law(m.J_star, m.L_s, m.ee_twist, ref.twist, dx, self.K_P, self.K_D,
                               self.D_n, state.qd_radps, tau_out)
