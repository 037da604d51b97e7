"""Compiled small-matrix steps of the client's side of the 1 ms loop (facility.client_robot.rig)."""

from __future__ import annotations

import numpy as np
from numba import njit

from facility.client.virtual_kernels import wrench_to_com_into

__all__ = ["flange_wrench_to_com_into", "se3_product_into", "flange_target_rot_into", "warm_up"]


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


@njit(cache=True)
def se3_product_into(Ra, pa, Rb, pb, Rout, pout):
    """(Rout, pout) = (Ra, pa) * (Rb, pb), the products summed in Pinocchio's (Eigen's) order, so the
    result is pin.SE3's ``*`` bit for bit (tests/test_client_flange_target.py checks it against Pinocchio).

    Eigen evaluates the fixed-size 3x3 products (R Rb, R pb) with SSE2 packets over rows 0 and 1,
    summing a0 b0 + a1 b1 first, then + a2 b2; row 2 is a scalar reduction, a0 b0 + (a1 b1 + a2 b2)
    (measured on the installed Pinocchio wheel; another build could differ, and that test would say so).
    The outputs must not alias the inputs."""
    for i in range(3):
        for k in range(3):
            if i < 2:
                Rout[i, k] = (Ra[i, 0] * Rb[0, k] + Ra[i, 1] * Rb[1, k]) + Ra[i, 2] * Rb[2, k]
            else:
                Rout[i, k] = Ra[i, 0] * Rb[0, k] + (Ra[i, 1] * Rb[1, k] + Ra[i, 2] * Rb[2, k])
        if i < 2:
            pout[i] = pa[i] + ((Ra[i, 0] * pb[0] + Ra[i, 1] * pb[1]) + Ra[i, 2] * pb[2])
        else:
            pout[i] = pa[i] + (Ra[i, 0] * pb[0] + (Ra[i, 1] * pb[1] + Ra[i, 2] * pb[2]))


@njit(cache=True)
def flange_target_rot_into(A_R, A_p, pos, R, B_R, B_p, R_out, p_out):
    """T_base_flange = (A T(pos, R)) B for a body pose given by its rotation matrix: the client KUKA's
    flange target (ClientSide._flange_target_of: A = T_base2_lab T_lab_inertial, the body the virtual
    client at (pos [m], R, inertial), B = T_client_flange), as Pinocchio's left-to-right SE3 products
    (se3_product_into: bit for bit). The rotation-matrix variant of facility.kuka_ik.kernels.flange_target_into
    (the servicer's, from a quaternion)."""
    Rx, px = np.empty((3, 3)), np.empty(3)
    se3_product_into(A_R, A_p, R, pos, Rx, px)
    se3_product_into(Rx, px, B_R, B_p, R_out, p_out)


def warm_up() -> None:
    """Compile (or load) the kernels with the argument types the loop passes."""
    z3 = np.zeros(3)
    flange_wrench_to_com_into(np.eye(3), np.eye(3).ravel(), z3, np.zeros(6), 0.001, np.zeros((3, 3)), z3.copy(),
                              np.zeros(6), z3.copy())
