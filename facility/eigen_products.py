"""Small products summed in the order of the installed Pinocchio's Eigen, so that compiled kernels
give Pinocchio's SE3 products, frame placements and frame Jacobians bit for bit (issue 15).

Eigen evaluates a fixed-size 3x3 matrix times a 3-vector with SSE2 packets over rows 0 and 1,
summing ``(a0 + a1) + a2``, and row 2 by the scalar reduction, ``a0 + (a1 + a2)`` (a_k the
row's three products). Found by experiment on thousands of random products against Pinocchio's
own (the other orders differ in the last bit in about 30 % of rows). The order is a property of
the Pinocchio build, not of the maths: tests/test_client_flange_target.py,
tests/test_compiled_facility.py (facility.compiled.pin_frame.check_against_pinocchio) and
tests/test_compiled_cycle.py compare the kernels built on these with Pinocchio's calls on the
installed build, so a build that sums otherwise fails them instead of moving traces silently.

Users: facility.compiled.pin_frame (the servicer's tool frame), facility.compiled.reference_pass
(the reference cycle's tool frame), facility.client_robot.kernels (the client KUKA's flange target).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["sum3", "mat3_vec_into", "se3_product_into"]


@njit(cache=True)
def sum3(i, a0, a1, a2):
    """Row ``i``'s sum of its three products a0, a1, a2 in Eigen's order (module docstring)."""
    if i < 2:
        return (a0 + a1) + a2
    return a0 + (a1 + a2)


@njit(cache=True)
def mat3_vec_into(R, x, out):
    """out = R x for a 3x3 R, in Eigen's order. ``out`` must not alias ``x``."""
    for i in range(3):
        out[i] = sum3(i, R[i, 0] * x[0], R[i, 1] * x[1], R[i, 2] * x[2])


@njit(cache=True)
def se3_product_into(Ra, pa, Rb, pb, Rout, pout):
    """(Rout, pout) = (Ra, pa) * (Rb, pb): pin.SE3's ``*`` (R = Ra Rb, p = pa + Ra pb), bit for bit.
    The outputs must not alias the inputs."""
    for i in range(3):
        for k in range(3):
            Rout[i, k] = sum3(i, Ra[i, 0] * Rb[0, k], Ra[i, 1] * Rb[1, k], Ra[i, 2] * Rb[2, k])
        pout[i] = pa[i] + sum3(i, Ra[i, 0] * pb[0], Ra[i, 1] * pb[1], Ra[i, 2] * pb[2])
