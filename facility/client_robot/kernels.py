"""Compiled small-matrix steps of the client's side of the 1 ms loop (facility.client_robot.rig)."""

from __future__ import annotations

import numpy as np
from numba import njit

from facility.client.virtual_kernels import wrench_to_com_into

__all__ = ["flange_wrench_to_com_into", "warm_up"]


@njit(cache=True)
def flange_wrench_to_com_into(R_il, site_mat9, p_s_com, ft_comp, dt, R_is, r_i, out, impulse):
    """The flange sensor's compensated wrench as the virtual client's input, and its impulse.

    Args:
        R_il: lab axes in inertial axes (3, 3) (T_inertial_lab's rotation).
        site_mat9: the sensor site's orientation in the lab, MuJoCo's row-major (9,).
        p_s_com: the client COM in the sensor frame [m] (3,) (the mount: fixed).
        ft_comp: [f; tau about the sensor origin], sensor axes (6,).
        dt: the step [s].
        R_is, r_i: scratch (3, 3), (3,): sensor axes in inertial, COM -> sensor origin (inertial).
        out: [f; tau about the COM], inertial axes (6,) (wrench_to_com_into).
        impulse: sum of f dt, inertial axes (3,), updated in place.
    """
    for i in range(3):
        for j in range(3):
            R_is[i, j] = R_il[i, 0] * site_mat9[j] + R_il[i, 1] * site_mat9[3 + j] + R_il[i, 2] * site_mat9[6 + j]
    for i in range(3):
        r_i[i] = -(R_is[i, 0] * p_s_com[0] + R_is[i, 1] * p_s_com[1] + R_is[i, 2] * p_s_com[2])
    wrench_to_com_into(ft_comp, R_is, r_i, out)
    for i in range(3):
        impulse[i] += out[i] * dt


def warm_up() -> None:
    """Compile (or load) the kernels with the argument types the loop passes."""
    z3 = np.zeros(3)
    flange_wrench_to_com_into(np.eye(3), np.eye(3).ravel(), z3, np.zeros(6), 0.001, np.zeros((3, 3)), z3.copy(),
                              np.zeros(6), z3.copy())
