"""Compiled helpers of the facility's 1 ms cycle (numba), and index utilities.

Each replaces a handful of numpy calls whose Python overhead (0.4-2.5 us each) would
otherwise dominate the cycle. Tests compare them with the plain numpy formulas.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from controllers.kernels import quat_wxyz_from_matrix_into

__all__ = ["as_index", "torque_loop_into", "servo_into", "rotate_t_into", "pose_chain_into", "momentum_form_advance",
           "base_twist_from_momentum", "record_row_into", "solve6", "warm_up", "warm_up_lab"]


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
def _saturate(x, limit):
    return limit if x > limit else (-limit if x < -limit else x)


@njit(cache=True)
def torque_loop_into(tau_d, tau_s, tau_s_dot, kt, dt, limit, out):
    """tau_m = tau_d + k_t (tau_d - tau_s) - d_t tau_s', saturated at +-limit."""
    for i in range(tau_d.shape[0]):
        x = tau_d[i] + kt * (tau_d[i] - tau_s[i]) - dt * tau_s_dot[i]
        out[i] = _saturate(x, limit[i])


@njit(cache=True)
def servo_into(q_cmd, qd_cmd, q, qd, bias, kp, kd, ki, integral, dt, limit, out):
    """Joint position servo: kp e + kd e' + ki int(e) + model feed-forward, saturated.

    ``integral`` is updated in place (e integrated over dt).
    """
    for i in range(q.shape[0]):
        e = q_cmd[i] - q[i]
        integral[i] += e * dt
        x = kp[i] * e + kd[i] * (qd_cmd[i] - qd[i]) + ki[i] * integral[i] + bias[i]
        out[i] = _saturate(x, limit[i])


@njit(cache=True)
def rotate_t_into(R, v, out):
    """out = R^T v (3x3, 3): gravity in the LWR base frame (facility.gravity_comp); plain sums, so with
    lab gravity (0, 0, g_z) it is exactly numpy's R.T @ v (the zero terms add nothing)."""
    for i in range(3):
        out[i] = R[0, i] * v[0] + R[1, i] * v[1] + R[2, i] * v[2]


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


def warm_up(facility_plant: bool = True, flexible: bool = True, laws=None) -> None:
    """Compile (or load from numba's cache) the kernels a run uses, before its clock starts,
    so that no cycle pays for compilation.

    Args:
        facility_plant: compile the lab's kernels too (KUKA servo, IK solve, pose chain,
            momentum-form virtual base); the reference plant uses none of them.
        flexible: compile the joint-torque loop (flexible joints only).
        laws: control laws to compile (controllers.kernels.LAWS; None: all).
    """
    from controllers.kernels import LAWS
    from controllers.kernels import warm_up as warm_up_controllers

    warm_up_controllers(laws=LAWS if laws is None else tuple(laws))
    z = np.zeros(6)
    row = np.zeros(80)
    record_row_into(row, 0.0, np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(3), np.array([1.0, 0, 0, 0]),
                    np.zeros(3), np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3), np.eye(3), z)
    if flexible:
        torque_loop_into(z, z, z, 1.0, 0.01, z + 1, z.copy())
    if facility_plant:
        warm_up_lab()


def warm_up_lab() -> None:
    """The lab's kernels of ``warm_up`` (KUKA servo, pose chain, 6x6 solve, R^T g, momentum-form
    virtual base, the compiled KUKA IK): a part of their own, so that a cold start can compile them
    in a second process while this one compiles the controllers' (facility.warmup)."""
    z = np.zeros(6)
    servo_into(z, z, z, z, z, z, z, z, z.copy(), 0.001, z + 1, z.copy())
    pose_chain_into(np.eye(3), np.zeros(3), np.zeros(3), np.eye(3).ravel(), np.eye(3), np.zeros(3),
                    np.zeros(3), np.eye(3))
    solve6(np.eye(6), z, z.copy())
    rotate_t_into(np.eye(9)[0].reshape(3, 3), np.zeros(3), np.zeros(3))  # gravity_comp: an MjData xmat row's view
    A = np.hstack([np.eye(6), np.zeros((6, 7))])
    q1 = np.array([1.0, 0.0, 0.0, 0.0])
    momentum_form_advance(A, np.zeros(7), z, False, q1, z, np.zeros(3), np.zeros(3), 0.001, 1.0,
                          q1.copy(), z.copy(), np.zeros(3), np.zeros(3), np.zeros(3))
    from facility.kuka_ik.kernels import warm_up as warm_up_kuka_ik

    warm_up_kuka_ik()  # the compiled KUKA IK (facility.kuka_ik.kernels), which both cycles call


# ------------------------------------------------------------ virtual base (momentum form)
@njit(cache=True)
def _rotate(q, v, out):
    """out = R(q) v for a unit quaternion q (wxyz)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    tx = 2.0 * (y * v[2] - z * v[1])
    ty = 2.0 * (z * v[0] - x * v[2])
    tz = 2.0 * (x * v[1] - y * v[0])
    out[0] = v[0] + w * tx + (y * tz - z * ty)
    out[1] = v[1] + w * ty + (z * tx - x * tz)
    out[2] = v[2] + w * tz + (x * ty - y * tx)


@njit(cache=True)
def _integrate_quat(q_prev, w_body, dt, out):
    """out = q_prev * exp(w_body dt) (body rates), normalized."""
    th = np.sqrt(w_body[0] ** 2 + w_body[1] ** 2 + w_body[2] ** 2) * dt
    if th > 1e-15:
        s = np.sin(0.5 * th) / (th / dt)
        c = np.cos(0.5 * th)
    else:
        s = 0.5 * dt
        c = 1.0
    bw, bx, by, bz = c, w_body[0] * s, w_body[1] * s, w_body[2] * s
    aw, ax, ay, az = q_prev[0], q_prev[1], q_prev[2], q_prev[3]
    out[0] = aw * bw - ax * bx - ay * by - az * bz
    out[1] = aw * bx + ax * bw + ay * bz - az * by
    out[2] = aw * by - ax * bz + ay * bw + az * bx
    out[3] = aw * bz + ax * by - ay * bx + az * bw
    n = np.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2 + out[3] ** 2)
    for i in range(4):
        out[i] /= n


@njit(cache=True)
def _solve6(A, b, out):
    """out = A^-1 b for a 6x6 A (Gaussian elimination with partial pivoting)."""
    M = A.copy()
    x = b.copy()
    n = 6
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(M[r, c]) > abs(M[p, c]):
                p = r
        if p != c:
            for k in range(n):
                M[c, k], M[p, k] = M[p, k], M[c, k]
            x[c], x[p] = x[p], x[c]
        for r in range(c + 1, n):
            f = M[r, c] / M[c, c]
            for k in range(c, n):
                M[r, k] -= f * M[c, k]
            x[r] -= f * x[c]
    for r in range(n - 1, -1, -1):
        s = x[r]
        for k in range(r + 1, n):
            s -= M[r, k] * x[k]
        x[r] = s / M[r, r]
    out[:] = x


@njit(cache=True)
def solve6(A, b, out):
    """out = A^-1 b for a 6x6 A (public name of the 6x6 solver)."""
    _solve6(A, b, out)


@njit(cache=True)
def base_twist_from_momentum(A, qd, h, quat, out):
    """v_b (base axes) from A_G[:, :6] v_b = R^T h - A_G[:, 6:] qd at attitude ``quat``."""
    rhs = np.empty(6)
    qc = np.empty(4)
    qc[0], qc[1], qc[2], qc[3] = quat[0], -quat[1], -quat[2], -quat[3]  # inertial -> base
    _rotate(qc, h[:3], rhs[:3])
    _rotate(qc, h[3:], rhs[3:])
    for r in range(6):
        s = rhs[r]
        for c in range(qd.shape[0]):
            s -= A[r, 6 + c] * qd[c]
        rhs[r] = s
    _solve6(A[:, :6], rhs, out)


@njit(cache=True)
def momentum_form_advance(A, qd, h, has_h, quat_prev, vb_prev, com_b, com_i, dt, mass,
                          quat, vb, pos, lin, ang):
    """One sample of the momentum form: attitude by the trapezoid on SO(3) (Heun's scheme
    when the momentum is not zero, since the twist then depends on the attitude), the
    position exact from the uniformly moving system COM, the twist in inertial axes."""
    w_sum = np.empty(3)
    if has_h:
        _integrate_quat(quat_prev, vb_prev[3:], dt, quat)  # Euler-predicted attitude
        base_twist_from_momentum(A, qd, h, quat, vb)
        for i in range(3):
            w_sum[i] = 0.5 * (vb_prev[3 + i] + vb[3 + i])
        _integrate_quat(quat_prev, w_sum, dt, quat)
        base_twist_from_momentum(A, qd, h, quat, vb)
        for i in range(3):
            com_i[i] += dt / mass * h[i]
    else:
        base_twist_from_momentum(A, qd, h, quat_prev, vb)  # h = 0: independent of the attitude
        for i in range(3):
            w_sum[i] = 0.5 * (vb_prev[3 + i] + vb[3 + i])
        _integrate_quat(quat_prev, w_sum, dt, quat)
    tmp = np.empty(3)
    _rotate(quat, com_b, tmp)
    for i in range(3):
        pos[i] = com_i[i] - tmp[i]
    _rotate(quat, vb[:3], lin)
    _rotate(quat, vb[3:], ang)


@njit(cache=True)
def record_row_into(row, t_s, q, qd, tau, base_pos, base_quat, base_lin, base_ang, ee_pos, ee_rot,
                    ref_pos, ref_rot, err):
    """The first 55 columns of a trace row (facility.trace.trace_columns order)."""
    row[0] = t_s
    for i in range(7):
        row[1 + i] = q[i]
        row[8 + i] = qd[i]
        row[15 + i] = tau[i]
    for i in range(3):
        row[22 + i] = base_pos[i]
        row[29 + i] = base_lin[i]
        row[32 + i] = base_ang[i]
        row[35 + i] = ee_pos[i]
        row[42 + i] = ref_pos[i]
    for i in range(4):
        row[25 + i] = base_quat[i]
    quat_wxyz_from_matrix_into(ee_rot, row[38:42])
    quat_wxyz_from_matrix_into(ref_rot, row[45:49])
    for i in range(6):
        row[49 + i] = err[i]
