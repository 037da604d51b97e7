"""The facility plant's 1 ms cycle as compiled calls around Pinocchio's (issue 15).

Per cycle (facility.compiled.facility.FacilityCycle.make_step), after Pinocchio's
centroidal map (the virtual base, momentum form) and the gravity torques g(q, R_lab_base):

* ``base_into``: the momentum form's sample (facility.kernels.momentum_form_advance and
  the readable integrator's ``_finish``: the base twist turned into inertial axes by
  MuJoCo's own mju_rotVecQuat), then Pinocchio's (q, v) of that state for the controller.
* Pinocchio's computeAllTerms, then ``law_into``: the tool frame's terms from Pinocchio's Data by
  address (facility.compiled.pin_frame), the free-floating reduction, ``task_into`` and the JT/FL law.
* At the KUKA period ``kuka_ik_into``: the flange target and the compiled IK
  (facility.kuka_ik.kernels, which the readable KukaRig.solve_command calls too).
* ``lab_finish_into`` (``lab_actuate_step_into`` on MjData's buffers and Pinocchio's g by address):
  tau_d = tau + g, the LWR's drive (joint-torque loop or saturation), the KUKA's RSI-like command
  interface (``_push``, ``_current``: KukaCommandInterface without faults) and joint servo, the trace
  row with the facility's 35 extra columns, the supervisor's check; if the row passes, the Stribeck
  friction (friction_kernels.friction_apply), mj_step (its C function) and the next cycle's sensing
  (``lab_sense_into``: the LWR's and the KUKA's encoders, the flange, the LWR base's pose, R^T g).

With a contact side (facility.compiled.facility_contact) ``lab_actuate_step_into`` returns
after the check (``fx[X_SPLIT]``), the contact side's Python stages run, and
``lab_step_into`` steps; ``base_wrench_into`` is the virtual base's step with the wrench
impulse; a reference sampled in Python takes ``task_given_into`` (facility.compiled.kernels).

Everything calls the readable stages' own kernels on the same numbers in the same order
(the MuJoCo helpers through their C functions), so the trace is the readable one bit for
bit (tests/test_compiled_facility.py). The floats live in the reference cycle's workspace
``ws`` (facility.compiled.layout, blocks F_* after the reference's B_*), the facility's
integers in a second table ``fx`` (X_* slots).
"""

from __future__ import annotations

import numpy as np
from numba import carray, farray, njit

from controllers.kernels import feedback_linearization_law, jacobian_transpose_law, load_servicer_state
from controllers.kernels import reduce_free_floating
from facility.compiled.kernels import B_BANG, B_BLIN, B_BPOS, B_BQUAT, B_BROT, B_EEP, B_EER, B_ERR
from facility.compiled.kernels import B_GGAIN, B_GLIM, B_HI, B_INFO, B_LAST, B_LO, B_Q, B_QD, B_QPIN, B_RPOS
from facility.compiled.kernels import B_CS, B_DN, B_EET, B_HS, B_JS, B_KD, B_KP, B_LB, B_LS, B_M, B_MINV
from facility.compiled.kernels import B_RACC, B_RTW, B_X
from facility.compiled.kernels import B_RROT, B_TAU, B_TH, B_TS, B_VPIN, I_FLEX, I_FRIC, I_GROUPS, I_NCOL
from facility.compiled.kernels import I_NG, _m, _v
from facility.compiled.kernels import lwr_drive_into, lwr_sense_into, task_given_into, task_into

from facility.compiled.cfunc import call_void, f64_ptr
from facility.compiled.friction_kernels import friction_apply
from facility.compiled.pin_frame import frame_classical_lwa_into, frame_jacobian_lwa_into, frame_placement_into
from facility.base_integrator.wrench import wrench_impulse_into
from facility.kernels import momentum_form_advance, pose_chain_into, record_row_into, rotate_t_into, servo_into
from facility.kuka_ik.kernels import P_SIZE, flange_target_into, rig_command_into
from facility.safety.supervisor import check_row

__all__ = ["lab_sense_into", "base_into", "law_into", "kuka_ik_into", "lab_finish_into", "lab_actuate_step_into", "lab_step_into", "task_given_into", "base_wrench_into",
           "N_FACILITY_BLOCKS"]

# Float blocks after the reference cycle's 44 (layout.facility_sizes gives their sizes)
(F_KQ, F_KQD, F_KQC, F_FLANGE, F_LABPOS, F_LABROT, F_TAUD,
 F_VB, F_VBP, F_QUATP, F_H, F_COMB, F_COMI, F_IQPIN, F_SCAL,
 F_RIL, F_PIL, F_RMI, F_PMI,
 F_SKP, F_SKD, F_SKI, F_SINT, F_SLIM, F_STAU, F_SBIAS,
 F_CQ, F_CPREV, F_CLAST, F_CDELTA, F_CRAMP, F_COUT, F_CVEL, F_PEND,
 F_IKP, F_IKWARM, F_IKPREV, F_IKSTAT, F_IKDT, F_TAR, F_TAP, F_TBR, F_TBP, F_GLAB, F_GBASE,
 F_JLWA, F_OMF, F_DRIFT, F_FPR, F_FPT) = range(44, 44 + 50)
N_FACILITY_BLOCKS = 50
# F_IKP..F_TBP: the servicer KUKA's compiled IK (facility.kuka_ik.kernels): its P, warm start, last
# command, stats, command period [s], and flange_target_into's fixed transforms A (R, p) and B (R, p);
# F_GLAB, F_GBASE: gravity in the lab and in the LWR base frame (GravityCompensation's g_lab, R^T g_lab)
# F_JLWA, F_OMF, F_DRIFT: the tool frame's LOCAL_WORLD_ALIGNED Jacobian (6 x 13), placement (4 x 4) and (FL)
# classical acceleration J' v, computed by law_into from Pinocchio's Data (facility.compiled.pin_frame); F_FPR,
# F_FPT: the tool frame's fixed placement in its joint (rotation row-major, translation)
# F_SCAL: integrator dt [s], system mass [kg], h != 0 (1.0/0.0), KUKA servo dt [s], 1 / (period dt) [1/s], (unused)
S_DT, S_MASS, S_HASH, S_KDT, S_INVRAMP = range(5)

# fx slots: address tables (offsets into fx), ids, flags, the command interface's integer state
(X_KQ, X_KV, X_KACT, X_LBODY, X_FSITE, X_GRAV,
 X_PERIOD, X_DELAYC, X_INTERP, X_CAP, X_HEAD, X_COUNT, X_TLAST, X_HASLAST, X_PENDING, X_REFUSED, X_QT,
 X_C0, X_STEP, X_FORWARD, X_MAT2QUAT, X_ROTVEC, X_MADDR, X_DADDR, X_SOLVEM, X_NV, X_SPLIT,
 X_AQPOS, X_AQVEL, X_ACTRL, X_ABIAS, X_APASS, X_AQM, X_AAPP, X_AXPOS, X_AXMAT, X_ASITE,
 X_NQ, X_NU, X_NM, X_NBODY, X_NSITE,
 X_PM, X_PNLE, X_PJ, X_POR, X_POT, X_PVL, X_PVA, X_PAL, X_PAA, X_GLIN, X_PG) = range(53)
# X_AQPOS..X_ASITE: the addresses of MjData's qpos, qvel, ctrl, qfrc_bias, qfrc_passive, M, qfrc_applied,
# xpos, xmat, site_xpos (``lab_finish_into`` views them with cfunc.f64_ptr), X_NQ..X_NSITE their sizes
# X_STEP..X_ROTVEC, X_SOLVEM: the C addresses of mj_step, mj_forward, mju_mat2Quat, mju_rotVecQuat, mj_solveM
# (facility.compiled.cfunc.address_of; called through cfunc.call_void), X_MADDR/X_DADDR: mjModel*, mjData*
# X_SPLIT: 1 when the contact side's Python stages run between the check and the step (a client, a tool,
# a bumper: facility.compiled.facility's contact mode), so lab_actuate_step_into returns after the check
# and ``lab_step_into`` steps
# X_PM..X_PAA: the addresses of the controller's Pinocchio Data.M, nle, J (world frame), the tool joint's
# oMi rotation and translation, its v (linear, angular) and a (linear, angular): eigenpy's views of Data's
# own memory, which no algorithm reallocates (law_into reads them after computeAllTerms); X_GLIN: the
# gravity compensation model's gravity.linear (lab_sense_into writes R^T g there, as GravityCompensation's
# setter does), X_PG: its Data.g (computeGeneralizedGravity's result; without gravity compensation a
# zero vector of the cycle's)
X_TABLES = 53  # (>= the slots above) where the address tables and the queue's delivery cycles start
if X_NV >= X_TABLES:  # the slots would overlap the tables
    raise ImportError("facility_kernels: X_TABLES must follow the last fx slot")


@njit(cache=True)
def lab_sense_into(ws, ix, fx, qpos, qvel, ctrl, xpos, xmat, site_xpos):
    """The facility's sensing (FacilityPlant.sense without faults, tool or client): the LWR
    (facility.plants.lwr_io.LwrIO.read), the KUKA's encoders and flange (KukaRig.read; its base
    is the lab's origin, reset checks), the LWR base's pose in inertial axes (pose_chain_into),
    and the joints into the integrator's Pinocchio q for the next centroidal map; with gravity
    compensation, the lab's gravity in the LWR base frame for the next cycle's g(q)."""
    n = 7
    lwr_sense_into(ws, ix, qpos, qvel, ctrl)
    kq, kqd = _v(ws, ix, F_KQ, 6), _v(ws, ix, F_KQD, 6)
    oq, ov = fx[X_KQ], fx[X_KV]
    for i in range(6):
        kq[i] = qpos[fx[oq + i]]
        kqd[i] = qvel[fx[ov + i]]
    fl = _v(ws, ix, F_FLANGE, 3)
    fs = fx[X_FSITE]
    for i in range(3):
        fl[i] = site_xpos[fs, i]
    lb = fx[X_LBODY]
    pose_chain_into(_m(ws, ix, F_RIL, 3, 3), _v(ws, ix, F_PIL, 3), xpos[lb], xmat[lb], _m(ws, ix, F_RMI, 3, 3),
                    _v(ws, ix, F_PMI, 3), _v(ws, ix, F_LABPOS, 3), _m(ws, ix, F_LABROT, 3, 3))
    iq, q = _v(ws, ix, F_IQPIN, 7 + n), _v(ws, ix, B_Q, n)
    for i in range(n):
        iq[7 + i] = q[i]
    if fx[X_GRAV]:  # gravity in the LWR base frame at this instant (GravityCompensation.__call__'s R^T g)
        gb = _v(ws, ix, F_GBASE, 3)
        rotate_t_into(xmat[lb].reshape((3, 3)), _v(ws, ix, F_GLAB, 3), gb)
        if fx[X_GLIN] != 0:  # into the gravity model's own Motion (its ``.linear = `` setter's copy)
            gl = carray(f64_ptr(fx[X_GLIN]), 3)
            for i in range(3):
                gl[i] = gb[i]


@njit(cache=True)
def base_into(ws, ix, fx, A, com0, advance):
    """The virtual base at this sample (VirtualBaseIntegrator.step, momentum form, F_e = 0) when
    ``advance`` (sample 0 is the readable integrator's), then Pinocchio's (q, v) of the state.

    ``A``: Pinocchio's centroidal map at this sample's joints (6 x 13), ``com0`` its system COM
    in the base frame; the twist into inertial axes by MuJoCo's mju_rotVecQuat (the readable ``_finish``)."""
    n = 7
    pos, quat = _v(ws, ix, B_BPOS, 3), _v(ws, ix, B_BQUAT, 4)
    lin, ang = _v(ws, ix, B_BLIN, 3), _v(ws, ix, B_BANG, 3)
    q, qd = _v(ws, ix, B_Q, n), _v(ws, ix, B_QD, n)
    if advance:
        quat_prev, vb, vb_prev = _v(ws, ix, F_QUATP, 4), _v(ws, ix, F_VB, 6), _v(ws, ix, F_VBP, 6)
        com_b, sc = _v(ws, ix, F_COMB, 3), _v(ws, ix, F_SCAL, 6)
        for i in range(4):
            quat_prev[i] = quat[i]
        for i in range(6):
            vb_prev[i] = vb[i]
        for i in range(3):
            com_b[i] = com0[i]
        momentum_form_advance(A, qd, _v(ws, ix, F_H, 6), sc[S_HASH] != 0.0, quat_prev, vb_prev, com_b,
                              _v(ws, ix, F_COMI, 3), sc[S_DT], sc[S_MASS], quat, vb, pos, lin, ang)
        call_void(fx[X_ROTVEC], lin.ctypes.data, vb[:3].ctypes.data, quat.ctypes.data)
        call_void(fx[X_ROTVEC], ang.ctypes.data, vb[3:].ctypes.data, quat.ctypes.data)
    load_servicer_state(pos, quat, lin, ang, q, qd, _v(ws, ix, B_QPIN, 7 + n), _v(ws, ix, B_VPIN, 6 + n),
                        _m(ws, ix, B_BROT, 3, 3))


@njit(cache=True)
def law_into(ws, ix, fx, traj, t_s, fl, sampled):
    """After Pinocchio's computeAllTerms, in one call: the tool frame's placement, LOCAL_WORLD_ALIGNED
    Jacobian and (FL) classical acceleration J' v from Pinocchio's Data by address (fx[X_PM..X_PAA];
    facility.compiled.pin_frame: updateFramePlacement's, getFrameJacobian's and forwardKinematics +
    getFrameClassicalAcceleration's numbers, bit for bit), the free-floating reduction (eq. 2-3,
    controllers.kernels.reduce_free_floating), the task (the reference at ``t_s`` from ``traj``,
    or, ``sampled``, the one a Python reference wrote into the workspace; the tool pose and
    twist, the pose error: task_into / task_given_into) and the law, FL (eq. 13, 15) when ``fl``,
    else JT (eq. 8, 11): the controller's own kernels, called here instead of from Python."""
    n = 7
    nv = n + 6
    M_pin, nle = farray(f64_ptr(fx[X_PM]), (nv, nv)), carray(f64_ptr(fx[X_PNLE]), nv)  # Data.M is column-major
    R_i, p_f = farray(f64_ptr(fx[X_POR]), (3, 3)), _v(ws, ix, F_FPT, 3)
    oMf, J, drift = _m(ws, ix, F_OMF, 4, 4), _m(ws, ix, F_JLWA, 6, nv), _v(ws, ix, F_DRIFT, 6)
    frame_placement_into(R_i, carray(f64_ptr(fx[X_POT]), 3), _m(ws, ix, F_FPR, 3, 3), p_f, oMf)
    frame_jacobian_lwa_into(farray(f64_ptr(fx[X_PJ]), (6, nv)), oMf, J)
    if fl:
        frame_classical_lwa_into(R_i, carray(f64_ptr(fx[X_PVL]), 3), carray(f64_ptr(fx[X_PVA]), 3),
                                 carray(f64_ptr(fx[X_PAL]), 3), carray(f64_ptr(fx[X_PAA]), 3), p_f, drift)
    M, L_s, J_star = _m(ws, ix, B_M, nv, nv), _m(ws, ix, B_LS, n, n), _m(ws, ix, B_JS, 6, n)
    reduce_free_floating(M_pin, nle, J, M, _m(ws, ix, B_X, 6, n), J_star, _m(ws, ix, B_HS, n, n),
                         _v(ws, ix, B_CS, n), _m(ws, ix, B_LB, 6, 6), L_s)
    if sampled:
        task_given_into(ws, ix, J, oMf)
    else:
        task_into(ws, ix, J, oMf, traj, t_s)
    ee_twist, ref_twist, err = _v(ws, ix, B_EET, 6), _v(ws, ix, B_RTW, 6), _v(ws, ix, B_ERR, 6)
    kp, kd, dn, qd, tau = _v(ws, ix, B_KP, 6), _v(ws, ix, B_KD, 6), _v(ws, ix, B_DN, n), _v(ws, ix, B_QD, n), \
        _v(ws, ix, B_TAU, n)
    if fl:
        feedback_linearization_law(J_star, L_s, M, nle, J, drift, ee_twist, ref_twist, _v(ws, ix, B_RACC, 6), err,
                                   kp, kd, _v(ws, ix, B_MINV, 6), dn, qd, tau)
    else:
        jacobian_transpose_law(J_star, L_s, ee_twist, ref_twist, err, kp, kd, dn, qd, tau)


@njit(cache=True)
def kuka_ik_into(ws, ix, fx):
    """A send cycle of the servicer's KUKA (KukaRig.command's IK, with FacilityPlant.flange_target):
    the flange target of this sample's virtual base, the compiled IK and speed check
    (facility.kuka_ik.kernels.rig_command_into) into the pending command (F_PEND, fx[X_PENDING]),
    or fx[X_REFUSED] with the IK's code returned (the caller raises the readable SafetyStop)."""
    R, p = np.empty((3, 3)), np.empty(3)
    flange_target_into(_m(ws, ix, F_TAR, 3, 3), _v(ws, ix, F_TAP, 3), _v(ws, ix, B_BPOS, 3), _v(ws, ix, B_BQUAT, 4),
                       _m(ws, ix, F_TBR, 3, 3), _v(ws, ix, F_TBP, 3), R, p)
    code = rig_command_into(_v(ws, ix, F_IKP, P_SIZE), R, p, _v(ws, ix, F_IKWARM, 6), _v(ws, ix, F_IKPREV, 6),
                            _v(ws, ix, F_IKDT, 1)[0], _v(ws, ix, F_PEND, 6), _v(ws, ix, F_IKSTAT, 4))
    if code == 0:
        fx[X_PENDING] = 1
    else:
        fx[X_REFUSED] = 1
    return code


@njit(cache=True)
def _advance(ws, ix, fx, k):
    """KukaCommandInterface._advance: deliver what is due by cycle k (no lost packets)."""
    qt = fx[X_QT]
    cap = fx[X_CAP]
    q_all = _v(ws, ix, F_CQ, 6 * cap)
    prev, last = _v(ws, ix, F_CPREV, 6), _v(ws, ix, F_CLAST, 6)
    delta, ramp = _v(ws, ix, F_CDELTA, 6), _v(ws, ix, F_CRAMP, 6)
    inv = _v(ws, ix, F_SCAL, 6)[S_INVRAMP]
    while fx[X_COUNT] and fx[qt + fx[X_HEAD]] <= k:
        h = fx[X_HEAD]
        for i in range(6):
            prev[i] = last[i]
            last[i] = q_all[6 * h + i]
        fx[X_TLAST] = fx[qt + h]
        fx[X_HASLAST] = 1
        fx[X_HEAD] = (h + 1) % cap
        fx[X_COUNT] -= 1
        for i in range(6):
            delta[i] = last[i] - prev[i]
            ramp[i] = delta[i] * inv


@njit(cache=True)
def _push(ws, ix, fx, k, q_cmd):
    """KukaCommandInterface.push at a send cycle k (no extra delay, not lost)."""
    _advance(ws, ix, fx, k)
    cap = fx[X_CAP]
    slot = (fx[X_HEAD] + fx[X_COUNT]) % cap
    fx[X_COUNT] += 1
    fx[fx[X_QT] + slot] = k + fx[X_DELAYC]
    q_all = _v(ws, ix, F_CQ, 6 * cap)
    for i in range(6):
        q_all[6 * slot + i] = q_cmd[i]


@njit(cache=True)
def _current(ws, ix, fx, k):
    """KukaCommandInterface.current: the servo's command (F_COUT, F_CVEL) at cycle k."""
    _advance(ws, ix, fx, k)
    out, vel = _v(ws, ix, F_COUT, 6), _v(ws, ix, F_CVEL, 6)
    last = _v(ws, ix, F_CLAST, 6)
    if not fx[X_INTERP] or not fx[X_HASLAST]:
        for i in range(6):
            out[i] = last[i]
            vel[i] = 0.0
        return
    period = fx[X_PERIOD]
    s = k - fx[X_TLAST] + 1
    if s < period:
        r = s / period
        prev, delta = _v(ws, ix, F_CPREV, 6), _v(ws, ix, F_CDELTA, 6)
        for i in range(6):
            out[i] = delta[i] * r
            out[i] += prev[i]
    else:
        for i in range(6):
            out[i] = last[i]
    ramp = _v(ws, ix, F_CRAMP, 6)
    for i in range(6):
        vel[i] = ramp[i] if s <= period else 0.0


@njit(cache=True)
def lab_actuate_step_into(ws, ix, fx, qpos, qvel, ctrl, qfrc_bias, qfrc_passive, qM, qfrc_applied, xpos, xmat,
                          site_xpos, g, row, warn, warn_mask, t_s, k):
    """After the law: actuate (FacilityPlant.actuate), command (KukaRig.command without faults),
    the row (the loop's _fill_row with FacilityPlant.record_extra), the supervisor's check;
    if the row passes and no stage refused (fx[X_REFUSED]), the friction, mj_step and the next
    sensing. ``g``: the gravity torques of this cycle (unused without gravity compensation).

    Returns the supervisor's code (-1: passed; stepped unless refused).
    """
    n = 7
    tau, taud = _v(ws, ix, B_TAU, n), _v(ws, ix, F_TAUD, n)
    for i in range(n):
        taud[i] = tau[i]
    if fx[X_GRAV]:
        for i in range(n):
            taud[i] += g[i]
    lwr_drive_into(ws, ix, taud, ctrl)
    kq, kqd, kqc = _v(ws, ix, F_KQ, 6), _v(ws, ix, F_KQD, 6), _v(ws, ix, F_KQC, 6)
    if not fx[X_REFUSED]:  # the readable command raised before its servo: nothing of it ran
        if fx[X_PENDING]:
            _push(ws, ix, fx, k, _v(ws, ix, F_PEND, 6))
            fx[X_PENDING] = 0
        _current(ws, ix, fx, k)
        out, vel = _v(ws, ix, F_COUT, 6), _v(ws, ix, F_CVEL, 6)
        bias, ktau = _v(ws, ix, F_SBIAS, 6), _v(ws, ix, F_STAU, 6)
        ov, oa = fx[X_KV], fx[X_KACT]
        for i in range(6):
            kqc[i] = out[i]
            bias[i] = qfrc_bias[fx[ov + i]]
        servo_into(out, vel, kq, kqd, bias, _v(ws, ix, F_SKP, 6), _v(ws, ix, F_SKD, 6), _v(ws, ix, F_SKI, 6),
                   _v(ws, ix, F_SINT, 6), _v(ws, ix, F_SCAL, 6)[S_KDT], _v(ws, ix, F_SLIM, 6), ktau)
        for i in range(6):
            ctrl[fx[oa + i]] = ktau[i]
    record_row_into(row, t_s, _v(ws, ix, B_Q, n), _v(ws, ix, B_QD, n), tau, _v(ws, ix, B_BPOS, 3),
                    _v(ws, ix, B_BQUAT, 4), _v(ws, ix, B_BLIN, 3), _v(ws, ix, B_BANG, 3), _v(ws, ix, B_EEP, 3),
                    _m(ws, ix, B_EER, 3, 3), _v(ws, ix, B_RPOS, 3), _m(ws, ix, B_RROT, 3, 3), _v(ws, ix, B_ERR, 6))
    if ix[I_FLEX]:
        th, ts = _v(ws, ix, B_TH, n), _v(ws, ix, B_TS, n)
        for i in range(n):
            row[55 + i] = th[i]
            row[62 + i] = ts[i]
    c = fx[X_C0]  # FacilityPlant.record_extra
    labpos, fl = _v(ws, ix, F_LABPOS, 3), _v(ws, ix, F_FLANGE, 3)
    for i in range(6):
        row[c + i] = kq[i]
        row[c + 6 + i] = kqc[i]
        row[c + 19 + i] = kqd[i]
    for i in range(3):
        row[c + 12 + i] = labpos[i]
        row[c + 25 + i] = fl[i]
    call_void(fx[X_MAT2QUAT], row[c + 15:c + 19].ctypes.data, _v(ws, ix, F_LABROT, 9).ctypes.data)  # mju_mat2Quat
    for i in range(n):
        row[c + 28 + i] = taud[i]
    ncol, ng = ix[I_NCOL], ix[I_NG]
    og = ix[I_GROUPS]
    groups = ix[og:og + 4 * ng].reshape((ng, 4))
    code = check_row(row, _v(ws, ix, B_LO, ncol), _v(ws, ix, B_HI, ncol), groups, _v(ws, ix, B_GLIM, ng),
                     _v(ws, ix, B_GGAIN, ng), warn, warn_mask, _v(ws, ix, B_INFO, 4))
    if code >= 0 or fx[X_REFUSED] or fx[X_SPLIT]:
        return code
    lab_step_into(ws, ix, fx, qpos, qvel, ctrl, qfrc_bias, qfrc_passive, qM, qfrc_applied, xpos, xmat, site_xpos)
    return code


@njit(cache=True)
def lab_finish_into(ws, ix, fx, row, warn, warn_mask, t_s, k):
    """``lab_actuate_step_into`` on the plant's MjData buffers viewed from their addresses (fx[X_AQPOS..])
    and the gravity torques from Pinocchio's Data.g (fx[X_PG]): the free-motion cycle's last call with 8
    arguments instead of 19."""
    nv, nb = fx[X_NV], fx[X_NBODY]
    g = carray(f64_ptr(fx[X_PG]), 7)
    return lab_actuate_step_into(
        ws, ix, fx, carray(f64_ptr(fx[X_AQPOS]), fx[X_NQ]), carray(f64_ptr(fx[X_AQVEL]), nv),
        carray(f64_ptr(fx[X_ACTRL]), fx[X_NU]), carray(f64_ptr(fx[X_ABIAS]), nv), carray(f64_ptr(fx[X_APASS]), nv),
        carray(f64_ptr(fx[X_AQM]), fx[X_NM]), carray(f64_ptr(fx[X_AAPP]), nv), carray(f64_ptr(fx[X_AXPOS]), (nb, 3)),
        carray(f64_ptr(fx[X_AXMAT]), (nb, 9)), carray(f64_ptr(fx[X_ASITE]), (fx[X_NSITE], 3)), g, row, warn,
        warn_mask, t_s, k)


@njit(cache=True)
def lab_step_into(ws, ix, fx, qpos, qvel, ctrl, qfrc_bias, qfrc_passive, qM, qfrc_applied, xpos, xmat, site_xpos):
    """The physics step of a row that passed (FacilityPlant.step without faults and bumper): the
    Stribeck friction (facility.compiled.friction_kernels.friction_apply, by its table), mj_step, the applied torques kept (B_LAST), the next cycle's sensing."""
    n = 7
    tau = _v(ws, ix, B_TAU, n)
    if ix[I_FRIC] != 0:  # facility.friction.StribeckFriction.apply, the reference cycle's own call by table
        friction_apply(ix[I_FRIC])
    call_void(fx[X_STEP], fx[X_MADDR], fx[X_DADDR])  # mj_step
    last = _v(ws, ix, B_LAST, n)
    for i in range(n):
        last[i] = tau[i]
    lab_sense_into(ws, ix, fx, qpos, qvel, ctrl, xpos, xmat, site_xpos)


@njit(cache=True)
def base_wrench_into(ws, ix, fx, A, com0, wrench, lever_b, tool_b, J, Fb, wrench_on):
    """VirtualBaseIntegrator.step at a sample k > 0, momentum form, on the integrator's arrays bound
    to ``ws`` (facility.compiled.facility_contact): the wrench impulse over the interval just ended
    (facility.base_integrator.wrench.wrench_impulse_into, when ``wrench_on``; ``lever_b``, ``tool_b``:
    the previous sample's tool lever and point, base frame), then ``momentum_form_advance`` and the
    twist into inertial axes (mju_rotVecQuat), as ``_advance_momentum`` and ``_finish``. The
    caller does the rest of ``step`` (q copies, the tool lever, k)."""
    n = 7
    pos, quat = _v(ws, ix, B_BPOS, 3), _v(ws, ix, B_BQUAT, 4)
    lin, ang = _v(ws, ix, B_BLIN, 3), _v(ws, ix, B_BANG, 3)
    qd = _v(ws, ix, B_QD, n)
    quat_prev, vb, vb_prev = _v(ws, ix, F_QUATP, 4), _v(ws, ix, F_VB, 6), _v(ws, ix, F_VBP, 6)
    com_b, com_i, h, sc = _v(ws, ix, F_COMB, 3), _v(ws, ix, F_COMI, 3), _v(ws, ix, F_H, 6), _v(ws, ix, F_SCAL, 6)
    for i in range(4):
        quat_prev[i] = quat[i]
    for i in range(6):
        vb_prev[i] = vb[i]
    if wrench_on:
        has = wrench_impulse_into(wrench, lever_b, tool_b, quat_prev, sc[S_DT], J, Fb, False, h, com_i, sc[S_MASS])
        sc[S_HASH] = 1.0 if has else 0.0
    for i in range(3):
        com_b[i] = com0[i]
    momentum_form_advance(A, qd, h, sc[S_HASH] != 0.0, quat_prev, vb_prev, com_b, com_i, sc[S_DT], sc[S_MASS],
                          quat, vb, pos, lin, ang)
    call_void(fx[X_ROTVEC], lin.ctypes.data, vb[:3].ctypes.data, quat.ctypes.data)
    call_void(fx[X_ROTVEC], ang.ctypes.data, vb[3:].ctypes.data, quat.ctypes.data)
