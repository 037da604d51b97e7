"""Compiled small-matrix steps of the client's side of the 1 ms loop (facility.client_robot.rig)."""

from __future__ import annotations

import numpy as np
from numba import njit

from facility.client.virtual_kernels import wrench_to_com_into
from facility.eigen_products import se3_product_into  # Pinocchio's SE3 product, bit for bit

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
