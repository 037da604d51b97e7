"""The facility contact side's state layout (facility.compiled.facility_contact_kernels): the slots of its int64
table ``cx`` and the blocks and offsets of its float64 workspace ``cw`` (facility.compiled.facility_contact's
ContactSide fills them at the run's start, the kernels read and write them)."""

from __future__ import annotations

# cx slots: flags, MuJoCo's addresses, the client KUKA's flange frame, then per F/T sensor s (0 the wrist,
# 1 the client's flange) FT_SLOTS slots from CX_FT + FT_SLOTS * s: site, body, root body, force and torque
# sensordata addresses, want the wrench in axes a (the wrist with wrench feedback)
(CX_WRIST, CX_CLIENT, CX_SITEOBJ, CX_ACC, CX_VEL, CX_MADDR, CX_DADDR, CX_MAT2QUAT, CX_CBODY, CX_CORIGIN,
 CX_PORT, CX_ROTVEC, CX_TOOLSITE, CX_ACTIVE, CX_INFLIGHT, CX_VMODE, CX_GRIP, CX_GBYTIME, CX_GBYDIST, CX_GS1, CX_GS2,
 CX_OBJVEL, CX_FT) = range(23)
# CX_PORT: 1 with the two-body port (ClientPort.bind_pair), 0 without a port; CX_ROTVEC: mju_rotVecQuat's
# address; CX_TOOLSITE: the LWR's tool site; CX_ACTIVE, CX_INFLIGHT: the port's controller flags;
# CX_VMODE: the virtual client's integrator (facility.client.virtual_kernels); CX_GRIP: 1 while a gripper is
# open (its condition is evaluated), CX_GBYTIME / CX_GBYDIST: its conditions, CX_GS1 / CX_GS2: its sites;
# CX_OBJVEL: mj_objectVelocity's address
FT_SLOTS = 6
# After the sensors' slots: the machine code of facility.kuka_ik.kernels.rig_command_into (cfunc.jitted_address),
# which client_command_into calls by address (numba does not compile the IK again into it)
CX_RIGCMD = CX_FT + 2 * FT_SLOTS
# facility_kernels.base_wrench_into's machine code (called by address from base_contact_into), the wrist's
# compensated wrench drives the base (wrench feedback: 1), the integrator's tool frame in Pinocchio (unused here)
CX_BWRENCH, CX_WON = CX_RIGCMD + 1, CX_RIGCMD + 2
# contact_record_into's first columns (FT, client, port; -1: none), facility_kernels.lab_step_into's machine code
CX_CFT, CX_CCL, CX_CPORT, CX_LABSTEP = CX_RIGCMD + 3, CX_RIGCMD + 4, CX_RIGCMD + 5, CX_RIGCMD + 6
# the machine code of client_command_into, contact_record_into and contact_sense_into (the combined kernels call
# them by address: numba does not compile them again inside those)
CX_CMDFN, CX_RECFN, CX_SENSEFN = CX_RIGCMD + 7, CX_RIGCMD + 8, CX_RIGCMD + 9
CX_SIZE = CX_RIGCMD + 10

# One F/T sensor's block of cw (offsets in it): raw, compensated, truth, the sensor frame's acceleration
# and velocity (mj_object*: [angular; linear], local axes), the load's COM, inertia (3x3), mass, a scratch
# wrench, R_a_world (3x3), the wrench in axes a, in_contact
(FT_RAW, FT_COMP, FT_TRUTH, FT_ACC, FT_VEL, FT_COM, FT_INER, FT_MASS, FT_SCR, FT_RA, FT_OUTA,
 FT_INC) = (0, 6, 12, 18, 24, 30, 33, 42, 43, 49, 58, 64)
FT_SIZE = 65
# The client's block (after the two sensors'): T_inertial_lab (R 3x3, p), the mockup's pose chain's identity
# mount (eye, zero), the mockup's pose in inertial axes (lab_pos, lab_rot), the client KUKA's base (R_base_lab,
# p_lab_base), a scratch 3-vector, gripper_closed (1.0/0.0)
(CL_RIL, CL_PIL, CL_EYE, CL_ZERO, CL_LABPOS, CL_LABROT, CL_RBL, CL_PLB, CL_TMP, CL_CLOSED) = (
    0, 9, 12, 21, 24, 27, 36, 45, 48, 51)
CL_SIZE = 52
# The virtual base's tail and the client's advance (after the client's block): the integrator state's joints
# (state q, qd; the previous sample's q, qd), the two-body port (facility.passivity.port.ClientPort: the
# observer's E, alpha, u; p_s_prev, r_b_prev, F_prev, d_pending, peaks, v_c, aux, point, the points now
# (p_s, q_lab), 1 / the client's body inertia), the plant's tool points (virtual, lab), T_inertial_lab's p,
# the client's wrench about its COM, its contact impulse, R_is, r_i, p_s_com, scalars (SC_*)
(CP_SQ, CP_SQD, CP_QPREV, CP_QDPREV, CP_E, CP_ALPHA, CP_FORCE, CP_PSPREV, CP_RBPREV, CP_FPREV, CP_DPEND, CP_PEAKS,
 CP_VC, CP_AUX, CP_POINT, CP_PSNOW, CP_QLABNOW, CP_INVI, CP_PTV, CP_PTL, CP_PIL, CP_WCOM, CP_IMP, CP_RIS, CP_RI,
 CP_PSCOM, CP_SCAL) = (0, 7, 14, 21, 28, 31, 34, 37, 40, 43, 46, 49, 51, 54, 64, 67, 70, 73, 76, 79, 82, 85, 91, 94,
                       103, 106, 109)
CP_TOOLB = 116  # the integrator's tool point in the base frame (VirtualBaseIntegrator._tool_b) (3,)
# the gripper (facility.client.capture.Gripper): close_at_t_s, max_distance_m, max_speed_mps, after_t_s,
# the two sites' velocities (mj_objectVelocity, world axes)
CP_GPAR, CP_GV1, CP_GV2 = 119, 123, 129
# the integrator's wrench-step arrays (VirtualBaseIntegrator._lever_b (3,), _J (6,), _Fb (6,)), zeros for no
# wrench (6,)
CP_LEVER, CP_IJ, CP_FB, CP_Z6 = 135, 138, 144, 150
CP_SIZE = 156
# CP_SCAL: the port's h [s], alpha_max [N s/m], v_floor [m/s], f_floor [N]; the virtual client's mass [kg],
# the client side's dt [s] (ClientSide.dt_s), the virtual client's step [s] (VirtualClient.dt_s)
SC_H, SC_AMAX, SC_VFLOOR, SC_FFLOOR, SC_MASS, SC_DT, SC_VDT = range(7)
CW_FT0, CW_FT1, CW_CL = 0, FT_SIZE, 2 * FT_SIZE
CW_CP = 2 * FT_SIZE + CL_SIZE
CW_SIZE = CW_CP + CP_SIZE
