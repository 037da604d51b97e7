"""The facility cycle's contact side in compiled form (issue 15): the F/T sensors, the client KUKA, the row.

Called by facility.compiled.facility_contact.ContactSide between the facility cycle's
compiled passes (facility.compiled.facility_kernels), on the same numbers in the same
order as the readable stages (facility.plants.facility.FacilityPlant), so the trace is the
readable one bit for bit (tests/test_compiled_facility_contact.py):

* ``contact_sense_into`` (FacilityPlant.sense's tail): the wrist F/T sensor
  (facility.tool.ft_sensor.FTSensor.read without faults: MuJoCo's force and torque
  sensordata by address, the sensor frame's motion by mj_objectAcceleration and
  mj_objectVelocity called through their C addresses, the readable ``process_into``;
  with wrench feedback its compensated wrench in inertial axes for the base), then the
  client side (facility.client_robot.rig.ClientSide.sense): the client KUKA's encoders and
  flange (KukaRig.read), the flange F/T sensor, the mockup's pose in inertial axes
  (pose_chain_into). The wrist sensor's ``in_contact`` is the Python glue's (a loop over
  MuJoCo's contacts, only when there are any).
* ``client_command_into`` (KukaRig.command for the client KUKA): at the KUKA period its
  flange target (facility.client_robot.kernels.flange_target_rot_into: ClientSide._target's
  Pinocchio SE3 products bit for bit) and the compiled IK the servicer's KUKA runs
  (facility.kuka_ik.kernels.rig_command_into), then the SAME command-interface kernels
  (facility_kernels._push, _current) and servo kernel (facility.kernels.servo_into), on a
  second facility workspace (``ws2``, ``ix2``, ``fx2``: facility.compiled.layout.Workspace
  with the facility's blocks, the client KUKA's numbers at the servicer's block ids).
* ``contact_record_into`` (FacilityPlant.record_extra's tail): the FT_CHANNELS,
  CLIENT_FACILITY_CHANNELS and PORT_CHANNELS columns.

The contact side's floats live in ``cw`` (blocks: the wrist sensor, the flange sensor, the
client's pose chain; offsets below), its integers in ``cx`` (CX_* slots); the readable
objects' arrays are rebound to views of ``cw`` and ``ws2`` (ContactSide.bind), so their own
methods (the controlled stop, the summary) read the same state.
"""

from __future__ import annotations

import numpy as np
from numba import carray, njit

from facility.compiled.cfunc import call_jitted, call_jitted_i64, call_void, f64_ptr
from facility.compiled.facility_kernels import (F_COMB, F_COUT, F_CVEL, F_FLANGE, F_IKDT, F_IKP, F_IKPREV,
                                                F_IKSTAT, F_IKWARM, F_KQ, F_KQC, F_KQD, F_PEND, F_SBIAS, F_SCAL,
                                                F_SINT, F_SKD, F_SKI, F_SKP, F_SLIM, F_STAU, F_TAP, F_TAR, F_TBP,
                                                F_TBR, S_KDT, X_AAPP, X_ABIAS, X_ACTRL, X_APASS, X_AQM, X_AQPOS,
                                                X_AQVEL, X_ASITE, X_AXMAT, X_AXPOS, X_FSITE, X_KACT, X_KQ, X_KV,
                                                X_NBODY, X_NM, X_NQ, X_NSITE, X_NU, X_NV, X_PENDING, X_PERIOD,
                                                X_REFUSED, _current, _push)
from facility.client.virtual_kernels import step_into
from facility.client_robot.kernels import flange_target_rot_into, flange_wrench_to_com_into
from facility.compiled.kernels import B_BANG, B_BLIN, B_BPOS, B_BQUAT, B_BROT, B_Q, B_QD, B_QPIN, B_VPIN, _m, _v
from controllers.kernels import load_servicer_state
from facility.kuka_ik.kernels import P_SIZE
from facility.passivity.pair import pair_port_step
from facility.kernels import pose_chain_into, servo_into
from facility.tool.ft_sensor import process_into
from facility.compiled.facility_contact_layout import (  # noqa: F401 - the layout, re-exported as before
    CL_CLOSED, CL_EYE, CL_LABPOS, CL_LABROT, CL_PIL, CL_PLB, CL_RBL, CL_RIL, CL_SIZE, CL_TMP, CL_ZERO, CP_ALPHA,
    CP_AUX, CP_DPEND, CP_E, CP_FB, CP_FORCE, CP_FPREV, CP_GPAR, CP_GV1, CP_GV2, CP_IJ, CP_IMP, CP_INVI, CP_LEVER,
    CP_PEAKS, CP_PIL, CP_POINT, CP_PSCOM, CP_PSNOW, CP_PSPREV, CP_PTL, CP_PTV, CP_QDPREV, CP_QLABNOW, CP_QPREV,
    CP_RBPREV, CP_RI, CP_RIS, CP_SCAL, CP_SIZE, CP_SQ, CP_SQD, CP_TOOLB, CP_VC, CP_WCOM, CP_Z6, CW_CL, CW_CP, CW_FT0,
    CW_FT1, CW_SIZE, CX_ACC, CX_ACTIVE, CX_BWRENCH, CX_CBODY, CX_CCL, CX_CFT, CX_CLIENT, CX_CORIGIN, CX_CPORT,
    CX_CMDFN, CX_RECFN, CX_SENSEFN,
    CX_DADDR, CX_FT, CX_GBYDIST, CX_GBYTIME, CX_GRIP, CX_GS1, CX_GS2, CX_INFLIGHT, CX_LABSTEP, CX_MADDR, CX_MAT2QUAT,
    CX_OBJVEL, CX_PORT, CX_RIGCMD, CX_ROTVEC, CX_SITEOBJ, CX_SIZE, CX_TOOLSITE, CX_VEL, CX_VMODE, CX_WON, CX_WRIST,
    FT_ACC, FT_COM, FT_COMP, FT_INC, FT_INER, FT_MASS, FT_OUTA, FT_RA, FT_RAW, FT_SCR, FT_SIZE, FT_SLOTS, FT_TRUTH,
    FT_VEL, SC_AMAX, SC_DT, SC_FFLOOR, SC_H, SC_MASS, SC_VDT, SC_VFLOOR)

__all__ = ["contact_sense_into", "client_command_into", "contact_record_into", "base_contact_into", "probe_in_contact",
           "contact_command_record_into", "contact_step_sense_into", "CX_SIZE", "CW_SIZE",
           "FT_SIZE", "CL_SIZE"]


@njit(cache=True)
def _ft_read(cw, cx, s, sensordata, cfrc_ext, subtree_com, site_xpos, site_xmat):
    """FTSensor.read without faults for sensor ``s`` (0 wrist, 1 flange), its block at cw[FT_SIZE * s:]."""
    o = FT_SIZE * s
    b = CX_FT + FT_SLOTS * s
    site, body, root, fa, ta, want = cx[b], cx[b + 1], cx[b + 2], cx[b + 3], cx[b + 4], cx[b + 5]
    raw = cw[o + FT_RAW:o + FT_RAW + 6]
    for i in range(3):
        raw[i] = sensordata[fa + i]
        raw[3 + i] = sensordata[ta + i]
    for i in range(6):
        raw[i] *= -1.0
    acc, vel = cw[o + FT_ACC:o + FT_ACC + 6], cw[o + FT_VEL:o + FT_VEL + 6]
    call_void(cx[CX_ACC], cx[CX_MADDR], cx[CX_DADDR], np.int32(cx[CX_SITEOBJ]), np.int32(site), acc.ctypes.data,
              np.int32(1))  # mj_objectAcceleration(m, d, mjOBJ_SITE, site, acc, 1)
    call_void(cx[CX_VEL], cx[CX_MADDR], cx[CX_DADDR], np.int32(cx[CX_SITEOBJ]), np.int32(site), vel.ctypes.data,
              np.int32(1))  # mj_objectVelocity(m, d, mjOBJ_SITE, site, vel, 1)
    out_a = cw[o + FT_OUTA:o + FT_OUTA + 6] if want else cw[o + FT_SCR:o + FT_SCR + 6]
    process_into(raw, acc, vel, cw[o + FT_MASS], cw[o + FT_COM:o + FT_COM + 3],
                 cw[o + FT_INER:o + FT_INER + 9].reshape((3, 3)), cfrc_ext[body], subtree_com[root], site_xpos[site],
                 site_xmat[site], cw[o + FT_RA:o + FT_RA + 9].reshape((3, 3)), want != 0,
                 cw[o + FT_COMP:o + FT_COMP + 6], cw[o + FT_TRUTH:o + FT_TRUTH + 6], out_a)


@njit(cache=True)
def contact_sense_into(ws2, ix2, fx2, cw, cx, qpos, qvel, sensordata, cfrc_ext, subtree_com, site_xpos, site_xmat,
                       xpos, xmat):
    """FacilityPlant.sense after the servicer's LWR, KUKA and pose chain: the wrist F/T sensor (if any),
    then ClientSide.sense (if a client): its KUKA's KukaRig.read (into ws2), the flange sensor, the
    mockup's pose chain (module docstring)."""
    if cx[CX_WRIST]:
        _ft_read(cw, cx, 0, sensordata, cfrc_ext, subtree_com, site_xpos, site_xmat)
    if not cx[CX_CLIENT]:
        return
    kq, kqd = _v(ws2, ix2, F_KQ, 6), _v(ws2, ix2, F_KQD, 6)
    oq, ov = fx2[X_KQ], fx2[X_KV]
    for i in range(6):
        kq[i] = qpos[fx2[oq + i]]
        kqd[i] = qvel[fx2[ov + i]]
    fl = _v(ws2, ix2, F_FLANGE, 3)
    fs = fx2[X_FSITE]
    c = CW_CL
    if cx[CX_CORIGIN]:
        for i in range(3):
            fl[i] = site_xpos[fs, i]
    else:  # np.dot as the readable's (BLAS dgemv: the same last bit)
        tmp = cw[c + CL_TMP:c + CL_TMP + 3]
        for i in range(3):
            tmp[i] = site_xpos[fs, i] - cw[c + CL_PLB + i]
        np.dot(cw[c + CL_RBL:c + CL_RBL + 9].reshape((3, 3)), tmp, fl)
    _ft_read(cw, cx, 1, sensordata, cfrc_ext, subtree_com, site_xpos, site_xmat)
    body = cx[CX_CBODY]
    pose_chain_into(cw[c + CL_RIL:c + CL_RIL + 9].reshape((3, 3)), cw[c + CL_PIL:c + CL_PIL + 3], xpos[body],
                    xmat[body], cw[c + CL_EYE:c + CL_EYE + 9].reshape((3, 3)), cw[c + CL_ZERO:c + CL_ZERO + 3],
                    cw[c + CL_LABPOS:c + CL_LABPOS + 3], cw[c + CL_LABROT:c + CL_LABROT + 9].reshape((3, 3)))


@njit(cache=True)
def client_command_into(ws2, ix2, fx2, cx, vx, k, qfrc_bias, ctrl):
    """KukaRig.command of the client KUKA at cycle k: on a send cycle (k % period == 0) its flange target
    from the virtual client's pose (``vx``: its state, facility.client.virtual_kernels' layout) through
    ws2's fixed transforms F_TAR/F_TAP (T_base2_lab T_lab_inertial) and F_TBR/F_TBP (T_client_flange)
    (flange_target_rot_into: ClientSide._target's SE3 products bit for bit), the compiled IK and speed check
    (facility.kuka_ik.kernels.rig_command_into, KukaRig.solve_command's steps, called by its address
    cx[CX_RIGCMD]) into the pending command; then the command
    interface's push and current and the joint servo (KukaRig._servo).

    Returns 0, or the IK's code (facility.kuka_ik.kernels) with fx2[X_REFUSED] set: the readable
    solve_command raises there, before the push and the servo (the caller raises its SafetyStop)."""
    if k % fx2[X_PERIOD] == 0:
        R, p = np.empty((3, 3)), np.empty(3)
        flange_target_rot_into(_m(ws2, ix2, F_TAR, 3, 3), _v(ws2, ix2, F_TAP, 3), vx[0:3], vx[16:25].reshape((3, 3)),
                               _m(ws2, ix2, F_TBR, 3, 3), _v(ws2, ix2, F_TBP, 3), R, p)
        code = call_jitted_i64(cx[CX_RIGCMD], (_v(ws2, ix2, F_IKP, P_SIZE), R, p, _v(ws2, ix2, F_IKWARM, 6),
                                               _v(ws2, ix2, F_IKPREV, 6), _v(ws2, ix2, F_IKDT, 1)[0],
                                               _v(ws2, ix2, F_PEND, 6), _v(ws2, ix2, F_IKSTAT, 4)))
        if code != 0:
            fx2[X_REFUSED] = 1
            return code
        fx2[X_PENDING] = 1
    if fx2[X_PENDING]:
        _push(ws2, ix2, fx2, k, _v(ws2, ix2, F_PEND, 6))
        fx2[X_PENDING] = 0
    _current(ws2, ix2, fx2, k)
    out, vel = _v(ws2, ix2, F_COUT, 6), _v(ws2, ix2, F_CVEL, 6)
    kqc, bias, ktau = _v(ws2, ix2, F_KQC, 6), _v(ws2, ix2, F_SBIAS, 6), _v(ws2, ix2, F_STAU, 6)
    ov, oa = fx2[X_KV], fx2[X_KACT]
    for i in range(6):
        kqc[i] = out[i]
        bias[i] = qfrc_bias[fx2[ov + i]]
    servo_into(out, vel, _v(ws2, ix2, F_KQ, 6), _v(ws2, ix2, F_KQD, 6), bias, _v(ws2, ix2, F_SKP, 6),
               _v(ws2, ix2, F_SKD, 6), _v(ws2, ix2, F_SKI, 6), _v(ws2, ix2, F_SINT, 6), _v(ws2, ix2, F_SCAL, 6)[S_KDT],
               _v(ws2, ix2, F_SLIM, 6), ktau)
    for i in range(6):
        ctrl[fx2[oa + i]] = ktau[i]
    return 0


@njit(cache=True)
def contact_command_record_into(ws2, ix2, fx2, fx, cw, cx, vx, k, row):
    """FacilityPlant.command's client part and record_extra's contact columns in one call: with a client and
    unless the servicer's KUKA refused this cycle (fx[X_REFUSED]: the readable command raised before it),
    client_command_into on the lab's qfrc_bias and ctrl (viewed from fx's addresses); then
    contact_record_into (both by their addresses cx[CX_CMDFN], cx[CX_RECFN]) at the columns cx[CX_CFT],
    cx[CX_CCL], cx[CX_CPORT], the port's energy and damping
    from cw. Returns client_command_into's code (0, or the client IK's refusal)."""
    code = 0
    if cx[CX_CLIENT] and not fx[X_REFUSED]:
        code = call_jitted_i64(cx[CX_CMDFN], (ws2, ix2, fx2, cx, vx, k, carray(f64_ptr(fx[X_ABIAS]), fx[X_NV]),
                                              carray(f64_ptr(fx[X_ACTRL]), fx[X_NU])))  # client_command_into
    o = CW_CP
    call_jitted(cx[CX_RECFN], (ws2, ix2, cw, cx, row, cx[CX_CFT], cx[CX_CCL], cx[CX_CPORT], vx,
                               cw[o + CP_E:o + CP_E + 3], cw[o + CP_ALPHA:o + CP_ALPHA + 3]))  # contact_record_into
    return code


@njit(cache=True)
def contact_step_sense_into(ws, ix, fx, ws2, ix2, fx2, cw, cx, sensordata, cfrc_ext, subtree_com, site_xmat):
    """FacilityPlant.step after the bumper's wrench and the next cycle's sensing: facility_kernels.lab_step_into
    (the friction, mj_step, the servicer's sensing; by its address cx[CX_LABSTEP], on MjData's buffers viewed
    from fx's addresses), then contact_sense_into (by its address cx[CX_SENSEFN]: the F/T sensors, the client
    KUKA, the mockup's pose)."""
    nv, nb, ns = fx[X_NV], fx[X_NBODY], fx[X_NSITE]
    qpos, qvel = carray(f64_ptr(fx[X_AQPOS]), fx[X_NQ]), carray(f64_ptr(fx[X_AQVEL]), nv)
    xpos, xmat = carray(f64_ptr(fx[X_AXPOS]), (nb, 3)), carray(f64_ptr(fx[X_AXMAT]), (nb, 9))
    site_xpos = carray(f64_ptr(fx[X_ASITE]), (ns, 3))
    call_jitted(cx[CX_LABSTEP], (ws, ix, fx, qpos, qvel, carray(f64_ptr(fx[X_ACTRL]), fx[X_NU]),
                                 carray(f64_ptr(fx[X_ABIAS]), nv), carray(f64_ptr(fx[X_APASS]), nv),
                                 carray(f64_ptr(fx[X_AQM]), fx[X_NM]), carray(f64_ptr(fx[X_AAPP]), nv), xpos, xmat,
                                 site_xpos))
    call_jitted(cx[CX_SENSEFN], (ws2, ix2, fx2, cw, cx, qpos, qvel, sensordata, cfrc_ext, subtree_com, site_xpos,
                                 site_xmat, xpos, xmat))  # contact_sense_into


@njit(cache=True)
def contact_record_into(ws2, ix2, cw, cx, row, c_ft, c_client, c_port, vx, energy, alpha):
    """FacilityPlant.record_extra's contact columns: FT_CHANNELS at ``c_ft``, CLIENT_FACILITY_CHANNELS at
    ``c_client`` (``vx``: the virtual client's state, facility.client.virtual_kernels' layout), PORT_CHANNELS
    at ``c_port`` (the port's energy (3,) and damping (3,)); a start < 0: no such columns."""
    if c_ft >= 0:
        c = c_ft
        for i in range(18):
            row[c + i] = cw[FT_RAW + i]  # raw, compensated, truth are consecutive
        row[c + 18] = cw[FT_INC]
    if c_client >= 0:
        c = c_client
        for i in range(3):
            row[c + i] = vx[i]
            row[c + 7 + i] = vx[3 + i]
            row[c + 10 + i] = vx[13 + i]
        for i in range(4):
            row[c + 3 + i] = vx[6 + i]
        o = CW_CL
        row[c + 13] = cw[o + CL_CLOSED]
        for i in range(18):
            row[c + 14 + i] = cw[CW_FT1 + FT_RAW + i]
        for i in range(3):
            row[c + 32 + i] = cw[o + CL_LABPOS + i]
        call_void(cx[CX_MAT2QUAT], row[c + 35:c + 39].ctypes.data, cw[o + CL_LABROT:o + CL_LABROT + 9].ctypes.data)
        kq, kqc, kqd, fl = _v(ws2, ix2, F_KQ, 6), _v(ws2, ix2, F_KQC, 6), _v(ws2, ix2, F_KQD, 6), \
            _v(ws2, ix2, F_FLANGE, 3)
        for i in range(6):
            row[c + 39 + i] = kq[i]
            row[c + 45 + i] = kqc[i]
            row[c + 51 + i] = kqd[i]
        for i in range(3):
            row[c + 57 + i] = fl[i]
    if c_port >= 0:
        row[c_port] = (energy[0] + energy[1]) + energy[2]  # numpy's sum of 3: sequential
        for i in range(3):
            row[c_port + 1 + i] = alpha[i]



@njit(cache=True)
def base_contact_into(ws, ix, fx, cw, cx, A, com0, tool_p, vx, vp, site_xpos, site_xmat, time_v, fast):
    """FacilityPlant.base_state at a sample k > 0 after Pinocchio's two calls (``A``: the centroidal map
    at this sample's joints, ``com0`` its COM in the base frame; ``tool_p``: the integrator's tool frame's
    updateFramePlacement translation, base frame, with wrench feedback): the integrator's compiled step
    (facility_kernels.base_wrench_into, called by its address cx[CX_BWRENCH], the wrist's compensated
    wrench or zeros), its tool lever (VirtualBaseIntegrator._tool_lever: tool_b = tool_p, lever_b = tool_b -
    com_b), the rest of VirtualBaseIntegrator.step (the state's joints); then, when ``fast`` and with a
    client, the two-body port's points (FacilityPlant._pair_points) and ClientSide.advance without its
    gripper: the flange wrench at the client COM (flange_wrench_to_com_into), the port's step
    (pair_port_step), the virtual client's step (step_into; ``vx``, ``vp``: its state and parameters).
    Then the open gripper's condition (Gripper.update without its ``close``; ``time_v``: mjData.time).
    Last, when nothing readable follows (no flag), Pinocchio's (q, v) of the state (facility_kernels.base_into
    without its advance: load_servicer_state).

    Returns a sum of flags: 1 when the port's controller force is not zero (the servicer's half of the
    pair is then the readable ``reaction_impulse`` + ``apply_impulse``), 2 when the gripper is due to
    close (the readable ``Gripper.close`` then freezes the weld), 4 when not ``fast`` (the caller runs the
    rest of base_state readable); with a flag the caller loads the state (base_into) after its events."""
    o = CW_CP
    won = cx[CX_WON] != 0
    wrench = cw[CW_FT0 + FT_OUTA:CW_FT0 + FT_OUTA + 6] if won else cw[o + CP_Z6:o + CP_Z6 + 6]
    lever_b, tool_b = cw[o + CP_LEVER:o + CP_LEVER + 3], cw[o + CP_TOOLB:o + CP_TOOLB + 3]
    call_jitted(cx[CX_BWRENCH], (ws, ix, fx, A, com0, wrench, lever_b, tool_b, cw[o + CP_IJ:o + CP_IJ + 6],
                                 cw[o + CP_FB:o + CP_FB + 6], won))
    if won:  # VirtualBaseIntegrator._tool_lever (momentum form: this sample's COM, com_b)
        com_b = _v(ws, ix, F_COMB, 3)
        for i in range(3):
            tool_b[i] = tool_p[i]
        for i in range(3):
            lever_b[i] = tool_b[i] - com_b[i]
    flags = 0 if fast else 4
    if fast:
        flags = _contact_advance(ws, ix, cw, cx, vx, vp, site_xpos, site_xmat, time_v)
    else:
        _joints(ws, ix, cw)
    if flags == 0:
        n = 7
        load_servicer_state(_v(ws, ix, B_BPOS, 3), _v(ws, ix, B_BQUAT, 4), _v(ws, ix, B_BLIN, 3),
                            _v(ws, ix, B_BANG, 3), _v(ws, ix, B_Q, n), _v(ws, ix, B_QD, n), _v(ws, ix, B_QPIN, 7 + n),
                            _v(ws, ix, B_VPIN, 6 + n), _m(ws, ix, B_BROT, 3, 3))
    return flags


@njit(cache=True)
def _joints(ws, ix, cw):
    """The rest of VirtualBaseIntegrator.step: the state's joints and the previous sample's (q, qd)."""
    n = 7
    o = CW_CP
    q, qd = _v(ws, ix, B_Q, n), _v(ws, ix, B_QD, n)
    for i in range(n):
        cw[o + CP_SQ + i] = q[i]
        cw[o + CP_SQD + i] = qd[i]
        cw[o + CP_QPREV + i] = q[i]
        cw[o + CP_QDPREV + i] = qd[i]


@njit(cache=True)
def _contact_advance(ws, ix, cw, cx, vx, vp, site_xpos, site_xmat, time_v):
    """base_contact_into's joints, port points, ClientSide.advance and gripper condition (its flags 1, 2)."""
    _joints(ws, ix, cw)
    o = CW_CP
    if not cx[CX_CLIENT]:
        return 0
    pair = cx[CX_PORT] != 0
    sc = cw[o + CP_SCAL:o + CP_SCAL + 7]
    psn, qln = cw[o + CP_PSNOW:o + CP_PSNOW + 3], cw[o + CP_QLABNOW:o + CP_QLABNOW + 3]
    if pair:  # FacilityPlant._pair_points, then ClientPort.set_points
        ptv, ptl = cw[o + CP_PTV:o + CP_PTV + 3], cw[o + CP_PTL:o + CP_PTL + 3]
        pos = _v(ws, ix, B_BPOS, 3)
        call_void(cx[CX_ROTVEC], ptv.ctypes.data, cw[o + CP_TOOLB:o + CP_TOOLB + 3].ctypes.data,
                  _v(ws, ix, B_BQUAT, 4).ctypes.data)  # mju_rotVecQuat
        for i in range(3):
            ptv[i] += pos[i]
        np.dot(cw[CW_FT0 + FT_RA:CW_FT0 + FT_RA + 9].reshape((3, 3)), site_xpos[cx[CX_TOOLSITE]], ptl)  # R_il (BLAS)
        for i in range(3):
            ptl[i] += cw[o + CP_PIL + i]
        for i in range(3):
            psn[i] = ptv[i]
            qln[i] = ptl[i]
    # ClientSide.advance, k > 0, without the gripper
    c = CW_CL
    wcom = cw[o + CP_WCOM:o + CP_WCOM + 6]
    flange_wrench_to_com_into(cw[c + CL_RIL:c + CL_RIL + 9].reshape((3, 3)), site_xmat[cx[CX_FT + FT_SLOTS]],
                              cw[o + CP_PSCOM:o + CP_PSCOM + 3], cw[CW_FT1 + FT_COMP:CW_FT1 + FT_COMP + 6], sc[SC_DT],
                              cw[o + CP_RIS:o + CP_RIS + 9].reshape((3, 3)), cw[o + CP_RI:o + CP_RI + 3], wcom,
                              cw[o + CP_IMP:o + CP_IMP + 3])
    if pair:  # ClientPort.step_pair after its first call
        lab_pos = cw[c + CL_LABPOS:c + CL_LABPOS + 3]
        lab_rot = cw[c + CL_LABROT:c + CL_LABROT + 9].reshape((3, 3))
        pair_port_step(cw[o + CP_E:o + CP_E + 3], cw[o + CP_ALPHA:o + CP_ALPHA + 3], cw[o + CP_FORCE:o + CP_FORCE + 3],
                       wcom, vx[0:3], vx[3:6], vx[13:16], vx[16:25].reshape((3, 3)), cw[o + CP_INVI:o + CP_INVI + 3],
                       sc[SC_MASS], psn, cw[o + CP_PSPREV:o + CP_PSPREV + 3], qln, lab_pos, lab_rot,
                       cw[o + CP_RBPREV:o + CP_RBPREV + 3], cw[o + CP_FPREV:o + CP_FPREV + 3],
                       cw[o + CP_DPEND:o + CP_DPEND + 3], sc[SC_H], sc[SC_AMAX], sc[SC_VFLOOR], cx[CX_ACTIVE],
                       cx[CX_INFLIGHT], cw[o + CP_PEAKS:o + CP_PEAKS + 2], cw[o + CP_VC:o + CP_VC + 3],
                       cw[o + CP_AUX:o + CP_AUX + 10], sc[SC_FFLOOR])
        for i in range(3):
            cw[o + CP_POINT + i] = psn[i]
    step_into(vx, vp, wcom, cx[CX_VMODE], sc[SC_VDT])
    flags = 0
    if pair:
        u = cw[o + CP_FORCE:o + CP_FORCE + 3]
        if u[0] != 0.0 or u[1] != 0.0 or u[2] != 0.0:
            flags += 1
    if cx[CX_GRIP] and _gripper_due(cw, cx, site_xpos, time_v[0]):
        flags += 2
    return flags


@njit(cache=True)
def _gripper_due(cw, cx, site_xpos, t):
    """Gripper.update's condition at t [s] (the state MuJoCo last evaluated): by time, or by the distance
    and relative speed of its two sites (np.linalg.norm of a vector: sqrt(x . x))."""
    g = cw[CW_CP + CP_GPAR:CW_CP + CP_GPAR + 4]
    if cx[CX_GBYTIME] and t >= g[0] - 1e-12:
        return True
    if cx[CX_GBYDIST] and t >= g[3] - 1e-12:
        s1, s2 = cx[CX_GS1], cx[CX_GS2]
        v1, v2 = cw[CW_CP + CP_GV1:CW_CP + CP_GV1 + 6], cw[CW_CP + CP_GV2:CW_CP + CP_GV2 + 6]
        call_void(cx[CX_OBJVEL], cx[CX_MADDR], cx[CX_DADDR], np.int32(cx[CX_SITEOBJ]), np.int32(s1), v1.ctypes.data,
                  np.int32(0))
        call_void(cx[CX_OBJVEL], cx[CX_MADDR], cx[CX_DADDR], np.int32(cx[CX_SITEOBJ]), np.int32(s2), v2.ctypes.data,
                  np.int32(0))
        dp = site_xpos[s1] - site_xpos[s2]
        dv = v1[3:6] - v2[3:6]
        dist = np.sqrt(np.dot(dp, dp))
        speed = np.sqrt(np.dot(dv, dv))
        return dist <= g[1] and speed <= g[2]
    return False


@njit(cache=True)
def probe_in_contact(geom, probe):
    """FTSensor.read's ``in_contact``: 1.0 if any of MuJoCo's contacts (``geom``: the bindings' (ncon, 2)
    view of the contact array's geom pairs, int32) has the geom ``probe``, else 0.0."""
    for i in range(geom.shape[0]):
        if geom[i, 0] == probe or geom[i, 1] == probe:
            return 1.0
    return 0.0
