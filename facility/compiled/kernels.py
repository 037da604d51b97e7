"""The reference plant's 1 ms cycle as compiled calls around Pinocchio's (issue 15).

Per cycle, after Pinocchio's terms: the free-floating reduction (eq. 1-3,
controllers.kernels.reduce_free_floating), ``task_into`` (the reference, the tool pose
and twist, the pose error, eq. 5-7), the JT (eq. 8, 11) or FL (eq. 13, 15) law
(controllers.kernels), then ``actuate_step_into``: the actuators (saturation, or the
joint-torque loop of flexible joints), the trace row, the supervisor's row check and, if
the row passes, the Stribeck friction (facility.compiled.friction_kernels, when the arm has it) and MuJoCo's mj_step (through its C function, facility.compiled.mjc) and the
next cycle's sensing (``sense_into``: the readable ``sense`` + ``base_state`` + the
state's load into Pinocchio's (q, v)).

The reduction and the laws are called as they are, not from inside a fused kernel: numba
re-optimises every kernel a kernel calls together with it, and those two are the largest
(a fused pass doubled a cold start's compile time, 16 s -> 28 s CPU; docs/architecture.md).

They call the readable stages' own kernels (controllers.kernels, facility.kernels,
the supervisor's check_row) on the same numbers in the same order, so the trace is
bit-identical to the readable stages' (tests/test_compiled_cycle.py). Everything the
cycle owns lives in one float64 workspace ``ws`` and one int64 table ``ix`` (offsets and
flags, facility.compiled.layout): a numba call costs ~0.15 us per array argument.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from controllers.kernels import load_servicer_state, min_jerk_segment_into, pose_error_into
from facility.kernels import record_row_into, torque_loop_into
from facility.compiled.cfunc import call_void
from facility.compiled.friction_kernels import friction_apply
from facility.safety.supervisor import check_row

__all__ = ["sense_into", "task_into", "actuate_step_into", "sample_into", "LAW_JT", "LAW_FL"]

LAW_JT, LAW_FL = 0, 1

# ix slots: where the LWR's address tables start in ix (qpos of q, qvel of qd, actuators,
# qpos/qvel of the rotors; n each), the free joint's qpos/qvel addresses, flags, then the
# workspace's block offsets (layout._sizes order)
I_QQ, I_QV, I_ACT, I_FQ, I_FV, I_TQ, I_TV, I_FLEX, I_LAW, I_NCOL, I_NG, I_GROUPS, I_FRIC = range(13)
# I_FRIC: the address of the Stribeck friction's table (facility.compiled.friction_kernels; 0: none)
I_BLOCKS = 16
(B_Q, B_QD, B_TH, B_THD, B_TS, B_TSD, B_K, B_BPOS, B_BQUAT, B_BLIN, B_BANG, B_ROT9, B_QPIN, B_VPIN, B_BROT,
 B_M, B_X, B_JS, B_HS, B_CS, B_LB, B_LS, B_EEP, B_EER, B_EET, B_ERR, B_TAU, B_KP, B_KD, B_DN, B_MINV, B_LIM,
 B_KTDT, B_TAUM, B_LAST, B_LO, B_HI, B_GLIM, B_GGAIN, B_INFO, B_RPOS, B_RROT, B_RTW, B_RACC) = range(44)


@njit(cache=True)
def _v(ws, ix, b, n):
    o = ix[I_BLOCKS + b]
    return ws[o:o + n]


@njit(cache=True)
def _m(ws, ix, b, r, c):
    o = ix[I_BLOCKS + b]
    return ws[o:o + r * c].reshape((r, c))


@njit(cache=True)
def sample_into(traj, t_s, pos, rot, twist, accel):
    """controllers.trajectory.MinimumJerkTrajectory.sample on its arrays packed by
    facility.compiled.layout.pack_trajectory: [n_t, n_p, t (n_t), pos (n_p x 3),
    rot (n_p x 9), dp ((n_t - 1) x 3), axis ((n_t - 1) x 3)]."""
    nt, npt = int(traj[0]), int(traj[1])
    t = traj[2:2 + nt]
    op = 2 + nt
    orot = op + 3 * npt
    odp = orot + 9 * npt
    oax = odp + 3 * max(nt - 1, 0)
    if nt < 2 or t_s <= t[0] or t_s >= t[nt - 1]:
        k = 0 if (nt < 2 or t_s <= t[0]) else npt - 1
        for i in range(3):
            pos[i] = traj[op + 3 * k + i]
            for j in range(3):
                rot[i, j] = traj[orot + 9 * k + 3 * i + j]
        for i in range(6):
            twist[i] = 0.0
            accel[i] = 0.0
        return
    k = 0  # np.searchsorted(t, t_s, side="right") - 1
    while k + 1 < nt and t[k + 1] <= t_s:
        k += 1
    dur = t[k + 1] - t[k]
    min_jerk_segment_into((t_s - t[k]) / dur, dur, traj[op + 3 * k:op + 3 * k + 3], traj[odp + 3 * k:odp + 3 * k + 3],
                          traj[orot + 9 * k:orot + 9 * k + 9].reshape((3, 3)), traj[oax + 3 * k:oax + 3 * k + 3],
                          pos, rot, twist, accel)


@njit(cache=True)
def lwr_sense_into(ws, ix, qpos, qvel, ctrl):
    """The LWR's joint sensors into ``ws`` (both plants: facility.plants.lwr_io.LwrIO.read):
    link positions and rates, and with flexible joints the motor side and the joint torque
    sensors tau_s = K_m (theta - q) (eq. 18); with rigid joints the motor side is the link
    side and the torque sensors read the actuators' torque."""
    n = 7
    q, qd = _v(ws, ix, B_Q, n), _v(ws, ix, B_QD, n)
    th, thd = _v(ws, ix, B_TH, n), _v(ws, ix, B_THD, n)
    ts, tsd = _v(ws, ix, B_TS, n), _v(ws, ix, B_TSD, n)
    qq, qv = ix[I_QQ], ix[I_QV]
    for i in range(n):
        q[i] = qpos[ix[qq + i]]
        qd[i] = qvel[ix[qv + i]]
    if ix[I_FLEX]:
        K = _v(ws, ix, B_K, n)
        tq, tv = ix[I_TQ], ix[I_TV]
        for i in range(n):
            th[i] = qpos[ix[tq + i]]
            thd[i] = qvel[ix[tv + i]]
            ts[i] = (th[i] - q[i]) * K[i]  # tau_s = K_m (theta - q), eq. 18
            tsd[i] = (thd[i] - qd[i]) * K[i]
    else:
        a = ix[I_ACT]
        for i in range(n):
            th[i] = q[i]
            thd[i] = qd[i]
            ts[i] = ctrl[ix[a + i]]


@njit(cache=True)
def sense_into(ws, ix, qpos, qvel, ctrl, quat2mat):
    """The reference plant's sensors and base state (MuJoCo's free body) into ``ws``, and
    Pinocchio's (q, v) of that state (controllers.kernels.load_servicer_state)."""
    n = 7
    lwr_sense_into(ws, ix, qpos, qvel, ctrl)
    q, qd = _v(ws, ix, B_Q, n), _v(ws, ix, B_QD, n)
    fq, fv = ix[I_FQ], ix[I_FV]
    pos, quat = _v(ws, ix, B_BPOS, 3), _v(ws, ix, B_BQUAT, 4)
    lin, ang = _v(ws, ix, B_BLIN, 3), _v(ws, ix, B_BANG, 3)
    rot9 = _v(ws, ix, B_ROT9, 9)
    for i in range(3):
        pos[i] = qpos[fq + i]
        lin[i] = qvel[fv + i]
    for i in range(4):
        quat[i] = qpos[fq + 3 + i]
    call_void(quat2mat, rot9.ctypes.data, quat.ctypes.data)  # MuJoCo's mju_quat2Mat (by address), as the readable
    # Angular velocity (MuJoCo's free joint has it in body axes). np.dot is BLAS's dgemv, as
    # numpy's matmul in the readable stage: a plain loop differs in the last bit (summation order).
    np.dot(rot9.reshape((3, 3)), qvel[fv + 3:fv + 6], ang)
    load_servicer_state(pos, quat, lin, ang, q, qd, _v(ws, ix, B_QPIN, 7 + n), _v(ws, ix, B_VPIN, 6 + n),
                        _m(ws, ix, B_BROT, 3, 3))


@njit(cache=True)
def task_given_into(ws, ix, J, oMf):
    """The task's tail with the reference already in ws (B_RPOS, B_RROT, B_RTW, B_RACC: task_into's
    sample, a target-relative or held reference, a Python reference's sample): the tool pose
    (``oMf`` 4x4), its twist x_e' = J v and the pose error (eq. 5-7)."""
    ee_pos, ee_rot = _v(ws, ix, B_EEP, 3), _m(ws, ix, B_EER, 3, 3)
    for i in range(3):
        ee_pos[i] = oMf[i, 3]
        for k in range(3):
            ee_rot[i, k] = oMf[i, k]
    np.dot(J, _v(ws, ix, B_VPIN, J.shape[1]), _v(ws, ix, B_EET, 6))  # BLAS, as the readable np.dot
    pose_error_into(ee_pos, ee_rot, _v(ws, ix, B_RPOS, 3), _m(ws, ix, B_RROT, 3, 3), _v(ws, ix, B_ERR, 6))


@njit(cache=True)
def task_into(ws, ix, J, oMf, traj, t_s):
    """Between Pinocchio's terms and the law: the reference at ``t_s`` (``traj``,
    sample_into), the tool pose (``oMf`` 4x4) and twist x_e' = J v, the pose error (eq. 5-7)."""
    ref_pos, ref_rot = _v(ws, ix, B_RPOS, 3), _m(ws, ix, B_RROT, 3, 3)
    sample_into(traj, t_s, ref_pos, ref_rot, _v(ws, ix, B_RTW, 6), _v(ws, ix, B_RACC, 6))
    task_given_into(ws, ix, J, oMf)


@njit(cache=True)
def lwr_drive_into(ws, ix, tau_d, ctrl):
    """The LWR's actuators (both plants: facility.plants.lwr_io.LwrIO.drive): with flexible
    joints the joint-torque loop from the desired torque ``tau_d`` and the torque sensors,
    else ``tau_d`` saturated at the limits, into MuJoCo's ``ctrl``."""
    n = 7
    lim = _v(ws, ix, B_LIM, n)
    a = ix[I_ACT]
    if ix[I_FLEX]:
        kt_dt = _v(ws, ix, B_KTDT, 2)
        tau_m = _v(ws, ix, B_TAUM, n)
        torque_loop_into(tau_d, _v(ws, ix, B_TS, n), _v(ws, ix, B_TSD, n), kt_dt[0], kt_dt[1], lim, tau_m)
        for i in range(n):
            ctrl[ix[a + i]] = tau_m[i]
    else:
        for i in range(n):
            x = tau_d[i]  # np.clip's result, NaN passing through
            if x < -lim[i]:
                x = -lim[i]
            if x > lim[i]:
                x = lim[i]
            ctrl[ix[a + i]] = x


@njit(cache=True)
def actuate_step_into(ws, ix, qpos, qvel, ctrl, row, warn, warn_mask, t_s, step_fn, quat2mat, m_addr, d_addr):
    """After the law: the actuators (saturation, or the joint-torque loop of flexible joints),
    the trace row, the supervisor's check; if the row passes, mj_step and the next sensing.

    Returns the supervisor's code (-1: passed, stepped).
    """
    n = 7
    tau = _v(ws, ix, B_TAU, n)
    lwr_drive_into(ws, ix, tau, ctrl)
    ts = _v(ws, ix, B_TS, n)
    # the row (facility.rt_loop.loop._fill_row)
    record_row_into(row, t_s, _v(ws, ix, B_Q, n), _v(ws, ix, B_QD, n), tau, _v(ws, ix, B_BPOS, 3),
                    _v(ws, ix, B_BQUAT, 4), _v(ws, ix, B_BLIN, 3), _v(ws, ix, B_BANG, 3), _v(ws, ix, B_EEP, 3),
                    _m(ws, ix, B_EER, 3, 3), _v(ws, ix, B_RPOS, 3), _m(ws, ix, B_RROT, 3, 3), _v(ws, ix, B_ERR, 6))
    if ix[I_FLEX]:
        th = _v(ws, ix, B_TH, n)
        for i in range(n):
            row[55 + i] = th[i]
            row[62 + i] = ts[i]
    ncol, ng = ix[I_NCOL], ix[I_NG]
    og = ix[I_GROUPS]
    groups = ix[og:og + 4 * ng].reshape((ng, 4))
    code = check_row(row, _v(ws, ix, B_LO, ncol), _v(ws, ix, B_HI, ncol), groups, _v(ws, ix, B_GLIM, ng),
                     _v(ws, ix, B_GGAIN, ng), warn, warn_mask, _v(ws, ix, B_INFO, 4))
    if code >= 0:
        return code
    if ix[I_FRIC] != 0:  # the Stribeck friction right before the step (facility.plants.base.BasePlant.step)
        friction_apply(ix[I_FRIC])
    call_void(step_fn, m_addr, d_addr)  # mj_step, by its address (facility.compiled.cfunc)
    last = _v(ws, ix, B_LAST, n)
    for i in range(n):
        last[i] = tau[i]
    sense_into(ws, ix, qpos, qvel, ctrl, quat2mat)
    return code
