"""The LWR joint-torque loop: commanded link torque tracked with torque-sensor feedback.

On a flexible joint (eq. 17-18) the motor drives the rotor, and the link only feels the
spring torque tau_s = K_m (theta - q) (+ D_m (theta' - q')). The LWR's joint controller
closes a loop on the measured tau_s so the arm behaves as a torque source:

    tau_m = tau_d + k_t (tau_d - tau_s) - d_t tau_s'

This is the torque-feedback part of Albu-Schaeffer, Ott, Hirzinger (2007), the paper's
[16]: it scales the apparent rotor inertia down by (1 + k_t) and damps the joint mode.
The controller under test still does not model the joint: its torques arrive filtered
through this loop and the spring, the unmodelled dynamics of the paper's Sec. 4.3.
"""

from __future__ import annotations

import numpy as np

from facility.kernels import torque_loop_into

__all__ = ["JointTorqueLoop"]


class JointTorqueLoop:
    """Per-joint torque controller, motor-side torque out.

    Args:
        kt: torque feedback gain k_t [-].
        dt_s: torque-derivative gain d_t [s].
        limit_Nm: motor torque saturation per joint [Nm] (7,).
    """

    def __init__(self, kt: float, dt_s: float, limit_Nm: np.ndarray) -> None:
        self.kt = float(kt)
        self.dt_s = float(dt_s)
        self.limit_Nm = np.asarray(limit_Nm, float)
        self.tau_m = np.zeros_like(self.limit_Nm)

    def __call__(self, tau_d: np.ndarray, tau_s: np.ndarray, tau_s_dot: np.ndarray) -> np.ndarray:
        """Motor torque [Nm] for desired link torque tau_d and sensor torque tau_s."""
        torque_loop_into(tau_d, tau_s, tau_s_dot, self.kt, self.dt_s, self.limit_Nm, self.tau_m)
        return self.tau_m
