"""The tool frame's placement, LOCAL_WORLD_ALIGNED Jacobian and classical acceleration from Pinocchio's
Data, in compiled code, bit for bit Pinocchio's (the facility's compiled cycle, issue 15).

After ``computeAllTerms`` Pinocchio's Data already holds what the controller's three further calls
(updateFramePlacement, getFrameJacobian; FL: forwardKinematics with zero acceleration and
getFrameClassicalAcceleration) compute from: the joints' placements ``data.oMi``, the world-frame joint
Jacobian ``data.J``, the joints' spatial velocities ``data.v`` and accelerations ``data.a``
(computeAllTerms' ``a`` is forwardKinematics(q, v, 0)'s, the same expression without the zero
S * ddq term: checked in ``check_against_pinocchio``). eigenpy hands these out as views of Data's own
memory, which no algorithm reallocates, so a kernel reads them by address every cycle
(facility.compiled.facility_kernels.law_into).

The formulas are Pinocchio's (frames.hxx, details::translateJointJacobian): oMf = oMi * placement,
J_LWA column = [v - p_f x w; w], classical acceleration = a_LWA + w_LWA x v_LWA with
v_LWA = R_i (v + w x p), and the sums in Eigen's order for a fixed 3x3 times a 3-vector on this
build (facility.eigen_products: rows 0-1 ((a0 + a1) + a2), row 2 a0 + (a1 + a2)).
That order is a property of the Pinocchio build, not of the maths, so ``check_against_pinocchio``
compares the kernels with Pinocchio's own calls on random states (tests/test_compiled_facility.py runs
it, beside the traces' bit-identity tests, on the installed build).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from facility.eigen_products import mat3_vec_into  # Eigen's summation order (that module)

__all__ = ["frame_placement_into", "frame_jacobian_lwa_into", "frame_classical_lwa_into",
           "check_against_pinocchio"]


@njit(cache=True)
def _cross_into(a, b, out):
    """out = a x b (Eigen's cross: a_y b_z - a_z b_y, ...)."""
    x = a[1] * b[2] - a[2] * b[1]
    y = a[2] * b[0] - a[0] * b[2]
    z = a[0] * b[1] - a[1] * b[0]
    out[0], out[1], out[2] = x, y, z


@njit(cache=True)
def frame_placement_into(R_i, p_i, R_f, p_f, oMf):
    """oMf (4x4) = oMi (R_i, p_i) * placement (R_f, p_f): SE3Tpl::operator*, Eigen's order."""
    col = np.empty(3)
    for j in range(3):
        mat3_vec_into(R_i, R_f[:, j], col)
        for i in range(3):
            oMf[i, j] = col[i]
    mat3_vec_into(R_i, p_f, col)
    for i in range(3):
        oMf[i, 3] = p_i[i] + col[i]
        oMf[3, i] = 0.0
    oMf[3, 3] = 1.0


@njit(cache=True)
def frame_jacobian_lwa_into(J_world, oMf, J):
    """getFrameJacobian(LOCAL_WORLD_ALIGNED) of a frame whose joint is supported by every column:
    each column [v; w] of the world Jacobian (data.J) becomes [v - p x w; w], p the frame's origin."""
    for j in range(J_world.shape[1]):
        wx, wy, wz = J_world[3, j], J_world[4, j], J_world[5, j]
        J[0, j] = J_world[0, j] - (oMf[1, 3] * wz - oMf[2, 3] * wy)
        J[1, j] = J_world[1, j] - (oMf[2, 3] * wx - oMf[0, 3] * wz)
        J[2, j] = J_world[2, j] - (oMf[0, 3] * wy - oMf[1, 3] * wx)
        J[3, j], J[4, j], J[5, j] = wx, wy, wz


@njit(cache=True)
def frame_classical_lwa_into(R_i, v_lin, v_ang, a_lin, a_ang, p_f, out):
    """getFrameClassicalAcceleration(LOCAL_WORLD_ALIGNED) from the parent joint's placement rotation R_i,
    its spatial velocity (v_lin, v_ang) and acceleration (a_lin, a_ang) in the joint frame (data.v, data.a)
    and the frame's translation p_f in it: [R_i (a + a_w x p_f) + w_LWA x v_LWA; R_i a_w]."""
    t, x = np.empty(3), np.empty(3)
    v_l, v_a = np.empty(3), np.empty(3)
    _cross_into(v_ang, p_f, t)
    for i in range(3):
        x[i] = v_lin[i] + t[i]
    mat3_vec_into(R_i, x, v_l)
    mat3_vec_into(R_i, v_ang, v_a)
    _cross_into(a_ang, p_f, t)
    for i in range(3):
        x[i] = a_lin[i] + t[i]
    mat3_vec_into(R_i, x, out[:3])
    mat3_vec_into(R_i, a_ang, out[3:])
    _cross_into(v_a, v_l, t)
    for i in range(3):
        out[i] += t[i]


def _kernels_of(model, data, fid):
    """(oMf, J_LWA, classical acceleration) from the kernels on ``data`` after computeAllTerms."""
    f = model.frames[fid]
    jid = f.parentJoint
    oMf, J, acc = np.zeros((4, 4)), np.zeros((6, model.nv)), np.zeros(6)
    frame_placement_into(data.oMi[jid].rotation, data.oMi[jid].translation, f.placement.rotation,
                         f.placement.translation, oMf)
    frame_jacobian_lwa_into(data.J, oMf, J)
    v, a = data.v[jid], data.a[jid]
    frame_classical_lwa_into(data.oMi[jid].rotation, v.linear, v.angular, a.linear, a.angular,
                             f.placement.translation, acc)
    return oMf, J, acc


def check_against_pinocchio(model, fid: int, trials: int = 50, seed: int = 0) -> str | None:
    """None if the kernels give Pinocchio's own results bit for bit on ``trials`` random states of
    ``model`` (a copy; the frame's own placement, then random ones), else what differed."""
    import pinocchio as pin

    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    rng = np.random.default_rng(seed)
    m = pin.Model(model)
    d = m.createData()
    lo, hi = -np.pi * np.ones(m.nq), np.pi * np.ones(m.nq)
    for k in range(trials):
        if k >= trials // 2:  # a random tool placement (the order of every product shows)
            m.frames[fid].placement = pin.SE3.Random()
        q, v = pin.randomConfiguration(m, lo, hi), rng.normal(size=m.nv)
        pin.computeAllTerms(m, d, q, v)
        oMf, J, acc = _kernels_of(m, d, fid)
        if not np.array_equal(oMf, pin.updateFramePlacement(m, d, fid).homogeneous):
            return "the frame placement"
        if not np.array_equal(J, pin.getFrameJacobian(m, d, fid, lwa)):
            return "the LOCAL_WORLD_ALIGNED frame Jacobian"
        pin.forwardKinematics(m, d, q, v, np.zeros(m.nv))
        if not np.array_equal(acc, pin.getFrameClassicalAcceleration(m, d, fid, lwa).vector):
            return "the classical acceleration (computeAllTerms' data.a against forwardKinematics')"
    return None
