"""Compiled helpers of the facility's 1 ms cycle (numba), and index utilities.

Each replaces a handful of numpy calls whose Python overhead (0.4-2.5 us each) would
otherwise dominate the cycle. Tests compare them with the plain numpy formulas.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["as_index", "torque_loop_into", "servo_into", "pose_chain_into"]


def as_index(addresses) -> slice | np.ndarray:
    """A basic slice (a view, no copy) for evenly spaced addresses, else the index array."""
    adr = np.asarray(addresses, dtype=int)
    if len(adr) >= 2:
        step = adr[1] - adr[0]
        if step > 0 and np.all(np.diff(adr) == step):
            return slice(int(adr[0]), int(adr[-1]) + 1, int(step))
    elif len(adr) == 1:
        return slice(int(adr[0]), int(adr[0]) + 1)
    return adr


@njit(cache=True)
def torque_loop_into(tau_d, tau_s, tau_s_dot, kt, dt, limit, out):
    """tau_m = tau_d + k_t (tau_d - tau_s) - d_t tau_s', saturated at +-limit."""
    for i in range(tau_d.shape[0]):
        x = tau_d[i] + kt * (tau_d[i] - tau_s[i]) - dt * tau_s_dot[i]
        if x > limit[i]:
            x = limit[i]
        elif x < -limit[i]:
            x = -limit[i]
        out[i] = x


@njit(cache=True)
def servo_into(q_cmd, qd_cmd, q, qd, bias, kp, kd, ki, integral, dt, limit, out):
    """Joint position servo: kp e + kd e' + ki int(e) + model feed-forward, saturated.

    ``integral`` is updated in place (e integrated over dt).
    """
    for i in range(q.shape[0]):
        e = q_cmd[i] - q[i]
        integral[i] += e * dt
        x = kp[i] * e + kd[i] * (qd_cmd[i] - qd[i]) + ki[i] * integral[i] + bias[i]
        if x > limit[i]:
            x = limit[i]
        elif x < -limit[i]:
            x = -limit[i]
        out[i] = x


@njit(cache=True)
def pose_chain_into(R_a, p_a, xpos, xmat9, R_b, p_b, out_pos, out_rot):
    """T_out = T_a * T(xpos, xmat) * T_b, rotations 3x3, MuJoCo's row-major xmat (9,)."""
    R = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            R[i, j] = xmat9[3 * i + j]
    R_ax = R_a @ R
    out_rot[:, :] = R_ax @ R_b
    for i in range(3):
        s = p_a[i]
        for k in range(3):
            s += R_a[i, k] * xpos[k] + R_ax[i, k] * p_b[k]
        out_pos[i] = s


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel of this module and of the
    controllers before a timed loop starts, so no cycle pays for compilation."""
    from controllers.kernels import warm_up as warm_up_controllers

    warm_up_controllers()
    z = np.zeros(6)
    torque_loop_into(z, z, z, 1.0, 0.01, z + 1, z.copy())
    servo_into(z, z, z, z, z, z, z, z, z.copy(), 0.001, z + 1, z.copy())
    pose_chain_into(np.eye(3), np.zeros(3), np.zeros(3), np.eye(3).ravel(), np.eye(3), np.zeros(3),
                    np.zeros(3), np.eye(3))
