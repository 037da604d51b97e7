"""Compiled step of the virtual client (facility/client/virtual.py has the maths and its proofs).

One state vector ``x`` (float64, ``STATE_SIZE``) holds everything a step reads and writes,
so a step is one compiled call with five arguments and no allocation:

====== ===== ==============================================================
slice  size  content (inertial frame and axes unless said)
====== ===== ==============================================================
0:3    3     COM position [m]
3:6    3     COM velocity [m/s]
6:10   4     attitude quaternion wxyz (client body -> inertial)
10:13  3     angular momentum about the COM [N m s]
13:16  3     angular velocity [rad/s]
16:25  9     rotation matrix R (client body -> inertial), row-major
25     1     last step: port work of the force, F . dx [J]
26     1     last step: port work of the torque along the rendered rotation, tau . theta [J]
27     1     last step: translational kinetic energy change [J]
28     1     last step: rotational kinetic energy change [J]
29     1     last step: derived energy excess (the closed form of the integrator) [J]
30     1     last step: energy the passive correction removed [J] (>= 0)
31     1     last step: fixed-point iterations of the implicit midpoint
32     1     since reset: port work, sum of 25 + 26 [J]
33     1     since reset: derived excess, sum of 29 [J] (what the passive correction would remove, and more)
34     1     since reset: energy the passive correction removed, sum of 30 [J]
====== ===== ==============================================================

``p`` (float64, 7): mass [kg], principal inertia (3) [kg m^2], its inverse (3).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["STATE_SIZE", "MIDPOINT", "PASSIVE", "EULER", "step_into", "wrench_to_com_into",
           "quat_to_rot_into", "set_state_into", "rotational_excess_J"]

STATE_SIZE = 35
MIDPOINT, PASSIVE, EULER = 0, 1, 2
_MAX_ITER = 60


@njit(cache=True)
def quat_to_rot_into(q, R9):
    """R9 (9,) row-major = rotation of the unit quaternion q (wxyz)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    R9[0] = 1.0 - 2.0 * (y * y + z * z)
    R9[1] = 2.0 * (x * y - z * w)
    R9[2] = 2.0 * (x * z + y * w)
    R9[3] = 2.0 * (x * y + z * w)
    R9[4] = 1.0 - 2.0 * (x * x + z * z)
    R9[5] = 2.0 * (y * z - x * w)
    R9[6] = 2.0 * (x * z - y * w)
    R9[7] = 2.0 * (y * z + x * w)
    R9[8] = 1.0 - 2.0 * (x * x + y * y)


@njit(cache=True)
def _angvel_from_momentum(x, p):
    """x[13:16] = R I^-1 R^T L (inertial), with R = x[16:25]."""
    for i in range(3):
        s = 0.0
        for j in range(3):
            s += x[16 + 3 * j + i] * x[10 + j]  # (R^T L)_i
        x[13 + i] = s * p[4 + i]  # I^-1, body
    b0, b1, b2 = x[13], x[14], x[15]
    for i in range(3):
        x[13 + i] = x[16 + 3 * i] * b0 + x[17 + 3 * i] * b1 + x[18 + 3 * i] * b2


@njit(cache=True)
def set_state_into(x, p, pos, quat, linvel, angvel):
    """Fill ``x`` from a pose and twist (inertial); L = R I R^T w. Clears the step diagnostics."""
    n = math.sqrt(quat[0] ** 2 + quat[1] ** 2 + quat[2] ** 2 + quat[3] ** 2)
    for i in range(3):
        x[i] = pos[i]
        x[3 + i] = linvel[i]
    for i in range(4):
        x[6 + i] = quat[i] / n
    quat_to_rot_into(x[6:10], x[16:25])
    for i in range(3):
        s = 0.0
        for j in range(3):
            s += x[16 + 3 * j + i] * angvel[j]
        x[13 + i] = s * p[1 + i]  # I w_body, stored here for a moment
    b0, b1, b2 = x[13], x[14], x[15]
    for i in range(3):
        x[10 + i] = x[16 + 3 * i] * b0 + x[17 + 3 * i] * b1 + x[18 + 3 * i] * b2
    _angvel_from_momentum(x, p)
    for i in range(25, STATE_SIZE):
        x[i] = 0.0


@njit(cache=True)
def rotational_excess_J(tau0, tau1, tau2, th0, th1, th2):
    """(tau . theta_hat)(2 tan(|theta|/2) - |theta|): the implicit midpoint's rotational excess [J]
    for a held inertial torque and the rendered rotation vector theta (virtual.py, "Energy")."""
    a = math.sqrt(th0 * th0 + th1 * th1 + th2 * th2)
    if a == 0.0:
        return 0.0
    if a < 0.05:
        # 2 tan(a/2) - a by its series (the difference cancels ~|a|^2/12 of the digits):
        # 2 (x^3/3 + 2 x^5/15 + 17 x^7/315 + 62 x^9/2835), x = a/2; next term < 5e-15 relative.
        x = 0.5 * a
        x2 = x * x
        d = 2.0 * x * x2 * (1.0 / 3.0 + x2 * (2.0 / 15.0 + x2 * (17.0 / 315.0 + x2 * 62.0 / 2835.0)))
    else:
        d = 2.0 * math.tan(0.5 * a) - a
    return (tau0 * th0 + tau1 * th1 + tau2 * th2) / a * d


@njit(cache=True)
def _kinetic_rot(x):
    return 0.5 * (x[10] * x[13] + x[11] * x[14] + x[12] * x[15])


@njit(cache=True)
def step_into(x, p, w, mode, h):
    """Advance the state ``x`` by one step h [s] under the wrench ``w`` held over it.

    Args:
        x: state (module docstring), updated in place.
        p: [mass, I (3), I^-1 (3)].
        w: [f (N); tau (Nm) about the COM], inertial axes (6,).
        mode: MIDPOINT, PASSIVE or EULER.
        h: the step [s].
    """
    m = p[0]
    tk_lin = 0.5 * m * (x[3] ** 2 + x[4] ** 2 + x[5] ** 2)
    tk_rot = _kinetic_rot(x)
    # ---------------------------------------------------------------- translation
    work_lin = 0.0
    for i in range(3):
        a = w[i] / m
        if mode == EULER:
            dx = h * x[3 + i]
        else:
            dx = h * x[3 + i] + 0.5 * h * h * a  # exact for a held force
        x[i] += dx
        x[3 + i] += h * a
        work_lin += w[i] * dx
    # ------------------------------------------------------------------- rotation
    # Body-frame quantities at the start: a0 = Pi_k = R^T L_k, tb = R^T tau.
    a00 = a01 = a02 = 0.0
    t0 = t1 = t2 = 0.0
    for j in range(3):
        a00 += x[16 + 3 * j] * x[10 + j]
        a01 += x[17 + 3 * j] * x[10 + j]
        a02 += x[18 + 3 * j] * x[10 + j]
        t0 += x[16 + 3 * j] * w[3 + j]
        t1 += x[17 + 3 * j] * w[3 + j]
        t2 += x[18 + 3 * j] * w[3 + j]
    i0, i1, i2 = p[4], p[5], p[6]
    iters = 0
    if mode == EULER:
        # Explicit Euler on Euler's equations (body axes), exp map on the attitude.
        u0, u1, u2 = h * a00 * i0, h * a01 * i1, h * a02 * i2  # h w_k (body)
        w0, w1, w2 = a00 * i0, a01 * i1, a02 * i2
        n0 = a00 + h * (a01 * w2 - a02 * w1 + t0)  # Pi + h (Pi x w + tau_b)
        n1 = a01 + h * (a02 * w0 - a00 * w2 + t1)
        n2 = a02 + h * (a00 * w1 - a01 * w0 + t2)
        ang = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        c = math.cos(0.5 * ang)
        s = 0.5 if ang == 0.0 else math.sin(0.5 * ang) / ang
        qw, qx, qy, qz = c, s * u0, s * u1, s * u2
    else:
        # Implicit midpoint on Euler's equations with the Cayley map on the attitude:
        # solve w_m = I^-1 (Pi_k + cay(-h w_m) R_k^T L_k+1) / 2 by fixed point.
        b0 = a00 + h * t0  # R_k^T L_k+1, L_k+1 = L_k + h tau (exact impulse)
        b1 = a01 + h * t1
        b2 = a02 + h * t2
        w0, w1, w2 = 0.5 * (a00 + b0) * i0, 0.5 * (a01 + b1) * i1, 0.5 * (a02 + b2) * i2
        n0 = n1 = n2 = 0.0
        for it in range(_MAX_ITER):
            iters = it + 1
            u0, u1, u2 = h * w0, h * w1, h * w2
            k = 4.0 / (4.0 + u0 * u0 + u1 * u1 + u2 * u2)
            c0 = u1 * b2 - u2 * b1  # u x b
            c1 = u2 * b0 - u0 * b2
            c2 = u0 * b1 - u1 * b0
            d0 = u1 * c2 - u2 * c1  # u x (u x b)
            d1 = u2 * c0 - u0 * c2
            d2 = u0 * c1 - u1 * c0
            n0 = b0 + k * (-c0 + 0.5 * d0)  # cay(-u) b
            n1 = b1 + k * (-c1 + 0.5 * d1)
            n2 = b2 + k * (-c2 + 0.5 * d2)
            v0, v1, v2 = 0.5 * (a00 + n0) * i0, 0.5 * (a01 + n1) * i1, 0.5 * (a02 + n2) * i2
            dw = abs(v0 - w0) + abs(v1 - w1) + abs(v2 - w2)
            w0, w1, w2 = v0, v1, v2
            if dw <= 1e-16 * (abs(w0) + abs(w1) + abs(w2)) or dw == 0.0:
                break
        u0, u1, u2 = h * w0, h * w1, h * w2
        k = 1.0 / math.sqrt(1.0 + 0.25 * (u0 * u0 + u1 * u1 + u2 * u2))
        qw, qx, qy, qz = k, 0.5 * k * u0, 0.5 * k * u1, 0.5 * k * u2
    # Rendered rotation vector, inertial axes: theta = R_k (angle * axis of the body increment).
    half = math.sqrt(qx * qx + qy * qy + qz * qz)
    ang = 2.0 * math.atan2(half, qw)
    sc = 0.0 if half == 0.0 else ang / half
    th0 = sc * (x[16] * qx + x[17] * qy + x[18] * qz)
    th1 = sc * (x[19] * qx + x[20] * qy + x[21] * qz)
    th2 = sc * (x[22] * qx + x[23] * qy + x[24] * qz)
    # q_k+1 = q_k (x) dq, normalized against rounding.
    aw, ax, ay, az = x[6], x[7], x[8], x[9]
    rw = aw * qw - ax * qx - ay * qy - az * qz
    rx = aw * qx + ax * qw + ay * qz - az * qy
    ry = aw * qy - ax * qz + ay * qw + az * qx
    rz = aw * qz + ax * qy - ay * qx + az * qw
    nq = math.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
    x[6], x[7], x[8], x[9] = rw / nq, rx / nq, ry / nq, rz / nq
    quat_to_rot_into(x[6:10], x[16:25])
    # L_k+1 = R_k+1 Pi_k+1 (midpoint: = L_k + h tau up to the solver's rounding; set exactly).
    if mode == EULER:
        for i in range(3):
            x[10 + i] = x[16 + 3 * i] * n0 + x[17 + 3 * i] * n1 + x[18 + 3 * i] * n2
    else:
        for i in range(3):
            x[10 + i] += h * w[3 + i]
    _angvel_from_momentum(x, p)
    work_rot = w[3] * th0 + w[4] * th1 + w[5] * th2
    if mode == EULER:
        # h^2/2 [F^T F / m + g^T I^-1 g], g = Pi_k x w_k + tau_b (virtual.py, "Energy").
        g0 = a01 * (a02 * i2) - a02 * (a01 * i1) + t0
        g1 = a02 * (a00 * i0) - a00 * (a02 * i2) + t1
        g2 = a00 * (a01 * i1) - a01 * (a00 * i0) + t2
        excess = 0.5 * h * h * ((w[0] ** 2 + w[1] ** 2 + w[2] ** 2) / m
                                + g0 * g0 * i0 + g1 * g1 * i1 + g2 * g2 * i2)
    else:
        excess = rotational_excess_J(w[3], w[4], w[5], th0, th1, th2)
    removed = 0.0
    if mode == PASSIVE and excess > 0.0:
        # Pay the excess back: scale L (and w) so the rotational energy drops by exactly it.
        t_rot = _kinetic_rot(x)
        s2 = 1.0 - excess / t_rot if t_rot > 0.0 else 1.0
        s = math.sqrt(s2) if s2 > 0.0 else 0.0
        for i in range(3):
            x[10 + i] *= s
            x[13 + i] *= s
        removed = excess
    x[25] = work_lin
    x[26] = work_rot
    x[27] = 0.5 * m * (x[3] ** 2 + x[4] ** 2 + x[5] ** 2) - tk_lin
    x[28] = _kinetic_rot(x) - tk_rot
    x[29] = excess
    x[30] = removed
    x[31] = iters
    x[32] += work_lin + work_rot
    x[33] += excess
    x[34] += removed


@njit(cache=True)
def wrench_to_com_into(ft_comp_sensor, R_i_s, r_i, out):
    """The client F/T sensor's compensated wrench moved to the client COM, inertial axes.

    Args:
        ft_comp_sensor: [f (N); tau (Nm) about the sensor origin], sensor axes (6,): the
            external wrench on the client mockup (the reading with the mockup's gravity and
            inertia removed; facility.tool.ft_sensor's convention).
        R_i_s: sensor axes in inertial axes (3, 3).
        r_i: client COM -> sensor origin, inertial axes [m] (3,).
        out: [f; tau about the COM], inertial axes (6,).

    tau_com = R tau_s + r x (R f_s): a force f at the sensor origin p_s has the moment
    (p_s - c) x f about the COM c.
    """
    for i in range(3):
        out[i] = R_i_s[i, 0] * ft_comp_sensor[0] + R_i_s[i, 1] * ft_comp_sensor[1] + R_i_s[i, 2] * ft_comp_sensor[2]
        out[3 + i] = (R_i_s[i, 0] * ft_comp_sensor[3] + R_i_s[i, 1] * ft_comp_sensor[4]
                      + R_i_s[i, 2] * ft_comp_sensor[5])
    out[3] += r_i[1] * out[2] - r_i[2] * out[1]
    out[4] += r_i[2] * out[0] - r_i[0] * out[2]
    out[5] += r_i[0] * out[1] - r_i[1] * out[0]


def warm_up() -> None:
    """Compile (or load) the kernels with the argument types the facility's loop passes."""
    x = np.zeros(STATE_SIZE)
    p = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    q = np.array([1.0, 0.0, 0.0, 0.0])
    z3 = np.zeros(3)
    set_state_into(x, p, z3, q, z3, z3)
    step_into(x, p, np.zeros(6), MIDPOINT, 0.001)
    wrench_to_com_into(np.zeros(6), np.eye(3), z3, np.zeros(6))
