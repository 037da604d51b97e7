"""The reference plant's contact stages in compiled form (issue 15): the client, the probe, the bumper,
the gripper's condition, the handle of a target-relative reference, the tool's columns.

They run around facility.compiled.kernels' cycle (``contact_step_into`` calls its
``actuate_step_into``) and do what the readable stages of facility/plants/reference.py do,
on the same numbers in the same order (tests/test_compiled_cycle.py compares the traces bit for bit):

* the row's extra columns (CLIENT_CHANNELS, BUMPER_CHANNELS; or, with ``arm.tool`` and no
  client, the tool's contact_* / in_contact truth columns, zero without faults);
* the bumper's wrench held over the step (``Bumper.apply``: the client body's xfrc_applied);
* after mj_step, ``mj_forward`` of the new state (MuJoCo's RK4 leaves its last stage's
  kinematics, ReferencePlant.sense) and ``client_sense_into``: the client's state columns,
  the bumper's next wrench (facility.client.bumper.bumper_wrench_into), the handle's twist,
  the gripper's capture condition (facility.client.capture.Gripper.update);
* ``contacts_into``, ClientIO.sample's loop over MuJoCo's contacts: called by the cycle's
  Python glue only when ``data.ncon`` > 0, with the bindings' views of the contact array
  (their layout is the bindings' business, not assumed here);
* ``task_held_into``: the hold at capture after its latching cycle (controllers/capture_hold.py
  HoldAtCapture.sample: the held pose composed with the satellite's measured pose and twist,
  zero relative twist and acceleration), then the tool's pose, twist and error as task_into.
  The latch itself (the tool's measured pose, once) is the readable HoldAtCapture's, called
  by the cycle's Python glue on the cycle the gripper closes (facility.compiled.contact);
* ``task_relative_into``: the target-relative reference (controllers/relative_trajectory.py:
  the relative minimum-jerk sample composed with the handle's pose and twist), the tool's
  pose and twist and the pose error, as kernels.task_into.

Closing the gripper (freezing the weld's relative pose and flipping ``eq_active``) happens
once: ``client_sense_into`` returns 1 when the condition holds and the Python glue calls
the readable ``Gripper.close``.

The state lives in a second workspace beside kernels' one: ``cws`` (float64, blocks CW_*)
and ``cix`` (int64, slots CX_*), laid out by facility.compiled.reference.contact_workspace.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from controllers.relative_trajectory import compose_into
from facility.client.bumper import bumper_wrench_into
from facility.compiled import kernels as K
from facility.compiled.cfunc import call_void

__all__ = ["contact_step_into", "client_sense_into", "contacts_into", "task_relative_into", "task_held_into",
           "quat_wxyz_to_matrix_into", "CW_SIZE", "CX_SIZE"]

# cix slots
(CX_NEXTRA, CX_COL0, CX_CLIENT, CX_QA, CX_VA, CX_PROBE, CX_PLATE, CX_TOOLSITE, CX_BUMPER, CX_BODY, CX_GRIPPER,
 CX_CLOSED, CX_S1, CX_S2, CX_HANDLE, CX_TOOLCOLS, CX_BYTIME, CX_BYDIST, CX_HOLD, CX_LATCHED, CX_SIZE) = range(21)
# CX_HOLD: the hold at capture (controllers/capture_hold.py): 0 none, HOLD_SATELLITE (held in the servicer's
# measured satellite frame), HOLD_INERTIAL (its ``frame`` None); CX_LATCHED: 1 from the latching cycle on
HOLD_SATELLITE, HOLD_INERTIAL = 1, 2
N_CLIENT = 21  # len(facility.client.client_io.CLIENT_CHANNELS): pos 3, quat 4, linvel 3, angvel 3, wrench 6, in_contact, gripper_closed
N_BUMPER = 7  # len(facility.client.bumper.BUMPER_CHANNELS)
# cws blocks (offsets; sizes in the comments)
CW_COLS = 0        # 21: the client's columns of the row (CLIENT_CHANNELS order)
CW_TOOL = 21       # 7: the tool's contact_* and in_contact (no client)
CW_FORCE = 28      # 3: ClientIO.force_on_client [N], inertial axes
CW_IMP = 31        # 3: ClientIO.contact_impulse_Ns
CW_ROT = 34        # 9: scratch rotation
CW_F6 = 43         # 6: scratch contact force (contact frame)
CW_DT = 49         # 1: the step [s]
CW_PFACE = 50      # 3: the bumper's face point (world)
CW_NORMAL = 53     # 3: its normal
CW_RC = 56         # 3: the client's contact point, body frame
CW_BPAR = 59       # 4: k [N/m], c [N s/m], lead [s], h [s]
CW_BWRENCH = 63    # 6: Bumper.wrench (world axes, about the COM)
CW_BPOINT = 69     # 3: Bumper.point
CW_BSTATE = 72     # 4: Bumper.state
CW_BVEL = 76       # 6: the body's mj_objectVelocity
CW_GPAR = 82       # 4: close_at_t_s (NaN: none), max_distance_m, max_speed_mps, after_t_s
CW_GV1 = 86        # 6: the grasp site's velocity
CW_GV2 = 92        # 6: the target site's
CW_HVEL = 98       # 6: the handle site's mj_objectVelocity [w, v]
CW_RPOS = 104      # 3: the relative reference: position (target axes)
CW_RROT = 107      # 9: rotation
CW_RTW = 116       # 6: twist
CW_RACC = 122      # 6: acceleration
CW_HPOS = 128      # 3: HoldAtCapture.held_pos_m (in the held frame)
CW_HROT = 131      # 9: HoldAtCapture.held_rot
CW_FROT = 140      # 9: the held frame's rotation (the satellite's, quat_wxyz_to_matrix of the measured quaternion)
CW_ZERO6 = 149     # 6: zeros (the held reference's relative twist and acceleration)
CW_SIZE = 155

_OBJ_XBODY, _OBJ_SITE = 2, 6  # mujoco.mjtObj.mjOBJ_XBODY, mjOBJ_SITE (checked in tests/test_compiled_cycle.py)


@njit(cache=True)
def client_sense_into(cws, cix, qpos, qvel, xpos, xmat, xipos, site_xpos, site_xmat, time_v, m_addr, d_addr,
                      objvel, quat2mat):
    """After mj_forward of the row's state: the client's state columns (ClientIO.record), the
    contact columns zeroed (ClientIO.sample's start; ``contacts_into`` fills them if MuJoCo has
    contacts), the bumper's wrench (Bumper.sample), the handle's twist (ReferencePlant.handle_pose)
    and the gripper's condition (Gripper.update). Returns 1 if the gripper is to close now, else 0.
    ``objvel``, ``quat2mat``: the addresses of mj_objectVelocity and mju_quat2Mat (facility.compiled.cfunc)."""
    cols = cws[CW_COLS:CW_COLS + N_CLIENT]
    qa, va = cix[CX_QA], cix[CX_VA]
    for i in range(7):
        cols[i] = qpos[qa + i]
    for i in range(3):
        cols[7 + i] = qvel[va + i]
    rot = cws[CW_ROT:CW_ROT + 9]
    call_void(quat2mat, rot.ctypes.data, qpos[qa + 3:qa + 7].ctypes.data)
    np.dot(rot.reshape((3, 3)), qvel[va + 3:va + 6], cols[10:13])  # BLAS dgemv, as the readable numpy matmul
    for i in range(13, 20):
        cols[i] = 0.0
    for i in range(3):
        cws[CW_FORCE + i] = 0.0
    cols[20] = 1.0 if cix[CX_CLOSED] else 0.0
    if cix[CX_BUMPER]:
        b = cix[CX_BODY]
        vel6 = cws[CW_BVEL:CW_BVEL + 6]
        call_void(objvel, m_addr, d_addr, np.int32(_OBJ_XBODY), np.int32(b), vel6.ctypes.data, np.int32(0))
        par = cws[CW_BPAR:CW_BPAR + 4]
        bumper_wrench_into(xpos[b], xmat[b], xipos[b], vel6, cws[CW_RC:CW_RC + 3], cws[CW_PFACE:CW_PFACE + 3],
                           cws[CW_NORMAL:CW_NORMAL + 3], par[0], par[1], par[2], par[3],
                           cws[CW_BWRENCH:CW_BWRENCH + 6], cws[CW_BPOINT:CW_BPOINT + 3], cws[CW_BSTATE:CW_BSTATE + 4])
    if cix[CX_HANDLE] >= 0:
        call_void(objvel, m_addr, d_addr, np.int32(_OBJ_SITE), np.int32(cix[CX_HANDLE]),
                  cws[CW_HVEL:CW_HVEL + 6].ctypes.data, np.int32(0))
    due = 0
    if cix[CX_GRIPPER] and not cix[CX_CLOSED]:
        t = time_v[0]
        g = cws[CW_GPAR:CW_GPAR + 4]
        if cix[CX_BYTIME] and t >= g[0] - 1e-12:
            due = 1
        if due == 0 and cix[CX_BYDIST] and t >= g[3] - 1e-12:
            s1, s2 = cix[CX_S1], cix[CX_S2]
            v1, v2 = cws[CW_GV1:CW_GV1 + 6], cws[CW_GV2:CW_GV2 + 6]
            call_void(objvel, m_addr, d_addr, np.int32(_OBJ_SITE), np.int32(s1), v1.ctypes.data, np.int32(0))
            call_void(objvel, m_addr, d_addr, np.int32(_OBJ_SITE), np.int32(s2), v2.ctypes.data, np.int32(0))
            dp = site_xpos[s1] - site_xpos[s2]
            dv = v1[3:6] - v2[3:6]
            dist = np.sqrt(np.dot(dp, dp))  # np.linalg.norm's 2-norm of a vector: sqrt(x . x)
            speed = np.sqrt(np.dot(dv, dv))
            if dist <= g[1] and speed <= g[2]:
                due = 1
    return due


@njit(cache=True)
def contacts_into(cws, cix, geom1, geom2, pos, frame, site_xpos, site_xmat, m_addr, d_addr, contact_force):
    """ClientIO.sample's loop over MuJoCo's ``ncon`` contacts (the bindings' views ``geom1``, ``geom2``,
    ``pos`` (ncon, 3), ``frame`` (ncon, 9)): the probe-plate wrench on the tool (about the tool site, tool
    axes) into the client columns, the force on the client (inertial) and its impulse. ``contact_force``: the
    address of mj_contactForce (facility.compiled.cfunc)."""
    probe, plate = cix[CX_PROBE], cix[CX_PLATE]
    if probe < 0:
        return
    ts = cix[CX_TOOLSITE]
    site_pos = site_xpos[ts]
    R = site_xmat[ts].reshape((3, 3))
    cols = cws[CW_COLS:CW_COLS + N_CLIENT]
    force = cws[CW_FORCE:CW_FORCE + 3]
    f6 = cws[CW_F6:CW_F6 + 6]
    f_tool = np.zeros(3)
    t_tool = np.zeros(3)
    fr = np.empty((3, 3))
    on_plate = np.empty(3)
    for i in range(geom1.shape[0]):
        if geom1[i] == probe and geom2[i] == plate:
            sign = 1.0  # MuJoCo: the contact force acts on geom2 along the normal (geom1 -> geom2)
        elif geom2[i] == probe and geom1[i] == plate:
            sign = -1.0
        else:
            continue
        cols[19] = 1.0
        call_void(contact_force, m_addr, d_addr, np.int32(i), f6.ctypes.data)
        for r in range(3):
            for c in range(3):
                fr[r, c] = frame[i, 3 * r + c]
        f_world = np.dot(fr.T, f6[0:3])  # BLAS, as the readable frame.T @ f
        for k in range(3):
            on_plate[k] = sign * f_world[k]
        for k in range(3):
            force[k] += on_plate[k]
        for k in range(3):
            f_tool[k] -= on_plate[k]
        a0, a1, a2 = pos[i, 0] - site_pos[0], pos[i, 1] - site_pos[1], pos[i, 2] - site_pos[2]
        b0, b1, b2 = -on_plate[0], -on_plate[1], -on_plate[2]
        t_tool[0] += a1 * b2 - a2 * b1  # np.cross's products and differences
        t_tool[1] += a2 * b0 - a0 * b2
        t_tool[2] += a0 * b1 - a1 * b0
    np.dot(R.T, f_tool, cols[13:16])
    np.dot(R.T, t_tool, cols[16:19])
    dt = cws[CW_DT]
    for k in range(3):
        cws[CW_IMP + k] += force[k] * dt


@njit(cache=True)
def task_relative_into(ws, ix, cws, cix, J, oMf, traj, t_s, site_xpos, site_xmat):
    """kernels.task_into with a target-relative reference: ``traj`` is the relative trajectory
    (target axes), composed with the handle's pose and twist (controllers.relative_trajectory.compose_into)."""
    r_pos, r_rot = cws[CW_RPOS:CW_RPOS + 3], cws[CW_RROT:CW_RROT + 9].reshape((3, 3))
    r_tw, r_acc = cws[CW_RTW:CW_RTW + 6], cws[CW_RACC:CW_RACC + 6]
    K.sample_into(traj, t_s, r_pos, r_rot, r_tw, r_acc)
    h = cix[CX_HANDLE]
    vel = cws[CW_HVEL:CW_HVEL + 6]
    ref_pos, ref_rot = K._v(ws, ix, K.B_RPOS, 3), K._m(ws, ix, K.B_RROT, 3, 3)
    compose_into(site_xpos[h], site_xmat[h].reshape((3, 3)), vel[3:6], vel[0:3], r_pos, r_rot, r_tw, r_acc,
                 ref_pos, ref_rot, K._v(ws, ix, K.B_RTW, 6), K._v(ws, ix, K.B_RACC, 6))
    K.task_given_into(ws, ix, J, oMf)


@njit(cache=True)
def contact_step_into(ws, ix, cws, cix, qpos, qvel, ctrl, row, warn, warn_mask, t_s, step_fn, quat2mat, m_addr,
                      d_addr, xfrc, xpos, xmat, xipos, site_xpos, site_xmat, time_v, cfn):
    """kernels.actuate_step_into with the contact stages: the extra columns into the row before the
    check, the bumper's wrench onto the client before the step, after it mj_forward and
    ``client_sense_into``. Returns the supervisor's code (>= 0: the row failed, nothing stepped),
    -1 (stepped) or -2 (stepped, and the gripper's condition holds: the caller closes it). ``cfn`` (int64 (3,)):
    the addresses of mj_forward, mj_objectVelocity and mju_quat2Mat (facility.compiled.cfunc)."""
    c = cix[CX_COL0]
    if cix[CX_CLIENT]:
        for i in range(N_CLIENT):
            row[c + i] = cws[CW_COLS + i]
        if cix[CX_BUMPER]:
            o = c + N_CLIENT
            for i in range(3):
                row[o + i] = cws[CW_BWRENCH + i]
                row[o + 3 + i] = cws[CW_BPOINT + i]
            row[o + 6] = cws[CW_BSTATE]
            b = cix[CX_BODY]
            for i in range(6):  # Bumper.apply: held over the step. Written before the row's check: if it
                xfrc[b, i] = cws[CW_BWRENCH + i]  # fails, the controlled stop's first step applies the same wrench
    elif cix[CX_TOOLCOLS]:
        for i in range(7):
            row[c + i] = cws[CW_TOOL + i]
    code = K.actuate_step_into(ws, ix, qpos, qvel, ctrl, row, warn, warn_mask, t_s, step_fn, quat2mat, m_addr,
                               d_addr)
    if code >= 0 or not cix[CX_CLIENT]:
        return code
    call_void(cfn[0], m_addr, d_addr)  # mj_forward
    due = client_sense_into(cws, cix, qpos, qvel, xpos, xmat, xipos, site_xpos, site_xmat, time_v, m_addr, d_addr,
                            cfn[1], cfn[2])
    return -1 - due


@njit(cache=True)
def quat_wxyz_to_matrix_into(quat, rot):
    """controllers.free_floating.quat_wxyz_to_matrix (``pin.Quaternion(w, x, y, z).normalized().matrix()``) in
    Eigen's own operations and order: the squared norm as its 2-wide packets sum it, (x^2 + z^2) + (y^2 + w^2),
    each coefficient divided by its square root, then Quaternion::toRotationMatrix. ``rot`` (3x3) receives R.
    (tests/test_compiled_cycle.py checks it bit for bit against Pinocchio on random quaternions.)"""
    w0, x0, y0, z0 = quat[0], quat[1], quat[2], quat[3]
    nrm = np.sqrt((x0 * x0 + z0 * z0) + (y0 * y0 + w0 * w0))
    w, x, y, z = w0 / nrm, x0 / nrm, y0 / nrm, z0 / nrm
    tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    rot[0, 0] = 1.0 - (tyy + tzz)
    rot[0, 1] = txy - twz
    rot[0, 2] = txz + twy
    rot[1, 0] = txy + twz
    rot[1, 1] = 1.0 - (txx + tzz)
    rot[1, 2] = tyz - twx
    rot[2, 0] = txz - twy
    rot[2, 1] = tyz + twx
    rot[2, 2] = 1.0 - (txx + tyy)


@njit(cache=True)
def task_held_into(ws, ix, cws, cix, J, oMf):
    """kernels.task_into with the hold at capture latched (HoldAtCapture.sample after ``_latch``): the held pose
    (CW_HPOS, CW_HROT) composed with the satellite's measured pose and twist (its ``frame``: base position,
    quat_wxyz_to_matrix of the base quaternion, linear and angular velocity, inertial) at zero relative twist and
    acceleration (controllers.relative_trajectory.compose_into), or held inertial (HOLD_INERTIAL)."""
    ref_pos, ref_rot = K._v(ws, ix, K.B_RPOS, 3), K._m(ws, ix, K.B_RROT, 3, 3)
    ref_tw, ref_acc = K._v(ws, ix, K.B_RTW, 6), K._v(ws, ix, K.B_RACC, 6)
    h_pos, h_rot = cws[CW_HPOS:CW_HPOS + 3], cws[CW_HROT:CW_HROT + 9].reshape((3, 3))
    if cix[CX_HOLD] == HOLD_INERTIAL:
        for i in range(3):
            ref_pos[i] = h_pos[i]
            for k in range(3):
                ref_rot[i, k] = h_rot[i, k]
        for i in range(6):
            ref_tw[i] = 0.0
            ref_acc[i] = 0.0
    else:
        R_f = cws[CW_FROT:CW_FROT + 9].reshape((3, 3))
        quat_wxyz_to_matrix_into(K._v(ws, ix, K.B_BQUAT, 4), R_f)
        zero6 = cws[CW_ZERO6:CW_ZERO6 + 6]
        compose_into(K._v(ws, ix, K.B_BPOS, 3), R_f, K._v(ws, ix, K.B_BLIN, 3), K._v(ws, ix, K.B_BANG, 3), h_pos,
                     h_rot, zero6, zero6, ref_pos, ref_rot, ref_tw, ref_acc)
    K.task_given_into(ws, ix, J, oMf)
