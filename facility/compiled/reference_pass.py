"""The reference plant's cycle after Pinocchio's calls as one compiled call (issue 15).

One cycle of facility.compiled.reference was four numba calls after Pinocchio's
(the reduction, ``task_into``, the law, ``actuate_step_into`` or ``contact_step_into``) with
39 array arguments (47 with contact), each unboxed on every call (~0.1-0.15 us each, plus
~0.2 us a dispatch). Here they are one call, ``free_pass`` or ``contact_pass``, whose
arguments are the workspace, an int64 table ``fx`` and what Pinocchio returns this cycle.

Every kernel it runs is called by its machine code's address (facility.compiled.cfunc.call_jitted):
the readable reduction (eq. 1-3) and laws (JT eq. 8, 11; FL eq. 13, 15) of controllers.kernels and
the cycle's own kernels (facility.compiled.kernels' task_into and actuate_step_into,
contact_kernels' task_held_into, task_relative_into and contact_step_into), each compiled once,
standalone, as the Python stages call them. So the trace is bit-identical to the four calls', and
numba does not compile those kernels again into this pass: a kernel a kernel calls directly is
compiled (and LLVM-optimised) again inside it, which raised a cold start's CPU 16 -> 28 s for a
fused reduction and law (docs/architecture.md), and 14 -> 21 s for a first version of this pass.

MjData's arrays (qpos, qvel, ctrl, the warning counters, the bodies' and sites' poses,
xfrc_applied, time) are views made in nopython code from their addresses in ``fx`` (numba.carray;
the arena of one MjData does not move while it lives, and the cycle holds it). Every address is an
argument (in ``fx``), not a constant in the machine code, so numba's on-disk cache stays valid across
processes. The types each address was taken for (reference.ReferenceCycle._pass_table) are the types
the pass passes; tests/test_compiled_cycle.py runs every branch bit for bit against the readable stages.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import carray, farray, njit, types
from numba.extending import intrinsic

from facility.compiled import contact_kernels as CK
from facility.compiled import kernels as K
from facility.compiled.cfunc import call_jitted, call_jitted_i64
from facility.compiled.friction_kernels import _f64_ptr, _i64_ptr
from facility.eigen_products import sum3  # Eigen's summation order of a 3x3 product's row

__all__ = ["free_pass", "contact_pass", "pass_table", "pass_arg_types", "X_SIZE", "PX_SIZE"]

# fx slots: the reduction's and the law's machine code; MjData's arrays (address, sizes); the supervisor's
# warning mask; MuJoCo's C functions and structs; the packed reference; the contact stages' MjData arrays
(X_REDUCE, X_LAW, X_QPOS, X_NQ, X_QVEL, X_NV, X_CTRL, X_NU, X_WARN, X_NWARN, X_WSTRIDE, X_MASK, X_STEP, X_Q2M,
 X_MADDR, X_DADDR, X_TRAJ, X_NTRAJ, X_XFRC, X_XPOS, X_XMAT, X_XIPOS, X_NBODY, X_SXPOS, X_SXMAT, X_NSITE, X_TIME,
 X_FWD, X_OBJVEL, X_Q2M_C, X_TASK, X_ACT, X_TASKREL, X_TASKHELD, X_CSTEP,
 X_WS, X_NWS, X_IX, X_NIX, X_CWS, X_NCWS, X_CIX, X_NCIX, X_MPIN, X_NLE, X_PJ, X_OMI, X_OMF, X_PX,
 X_BLOCKS) = range(50)
# X_WS ... X_NCIX: the workspaces and their int tables (address, size); X_MPIN, X_NLE: Pinocchio's Data.M
# (Fortran-ordered nv x nv) and Data.nle; X_PJ: Data.J (Fortran-ordered 6 x nv, WORLD, computeAllTerms');
# X_OMI, X_OMF: Data.oMi[the tool frame's joint] and Data.oMf[the tool frame] (Eigen's SE3: the rotation
# column-major, then the translation); X_PX: the pass's own scratch (PX_*); X_SUPPORT (after the block ids):
# nv flags, the columns of the tool frame's Jacobian in its joint's support (getFrameJacobian zeroes the others)
NV = 13  # the cycle is written for the 7-joint LWR on a free-flying base (reference.reference_cycle checks it)
PX_J, PX_H, PX_FR, PX_FP = 0, 6 * NV, 6 * NV + 16, 6 * NV + 25  # J (6 x nv, C), H (4 x 4, C), the frame's placement
PX_SIZE = PX_FP + 3
# X_BLOCKS: the ids of the workspace blocks the reduction and the laws take (BLOCKS), read at run time
BLOCKS = (K.B_M, K.B_X, K.B_JS, K.B_HS, K.B_CS, K.B_LB, K.B_LS, K.B_EET, K.B_RTW, K.B_ERR, K.B_KP, K.B_KD, K.B_DN,
          K.B_QD, K.B_TAU, K.B_RACC, K.B_MINV)
N_BLOCKS = len(BLOCKS)
X_SUPPORT = X_BLOCKS + N_BLOCKS
X_SIZE = X_SUPPORT + NV
# X_TASK ... X_CSTEP: the machine code of kernels.task_into, actuate_step_into, contact_kernels.task_relative_into,
# task_held_into, contact_step_into (0: not taken, the run has no such stage)
# X_FWD, X_OBJVEL, X_Q2M_C: contact_step_into's ``cfn`` (mj_forward, mj_objectVelocity, mju_quat2Mat), in its order


@intrinsic
def _i32_ptr(typingctx, addr):
    """The int64 ``addr`` as an int32* (for numba.carray)."""
    if not isinstance(addr, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], ir.IntType(32).as_pointer())

    return types.CPointer(types.int32)(addr), codegen


@intrinsic
def _bool_ptr(typingctx, addr):
    """The int64 ``addr`` as a bool* (numpy's bool array)."""
    if not isinstance(addr, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_data_type(types.boolean).as_pointer())

    return types.CPointer(types.boolean)(addr), codegen


@njit(cache=True)
def _mj(fx):
    """MjData's qpos, qvel, ctrl, warning counters (``warning[i].number``: strided) and the warning mask."""
    qpos = carray(_f64_ptr(fx[X_QPOS]), (fx[X_NQ],))
    qvel = carray(_f64_ptr(fx[X_QVEL]), (fx[X_NV],))
    ctrl = carray(_f64_ptr(fx[X_CTRL]), (fx[X_NU],))
    warn = carray(_i32_ptr(fx[X_WARN]), (fx[X_NWARN], fx[X_WSTRIDE]))[:, 0]
    mask = carray(_bool_ptr(fx[X_MASK]), (fx[X_NWARN],))
    return qpos, qvel, ctrl, warn, mask


@njit(cache=True)
def _blk(ws, ix, b, size):
    """Block ``b`` of ``ws`` (kernels' layout), 1-D. ``b`` is read from an array, so numba does not specialise
    this (or its callers) on each literal block index, as it does kernels._v: a compile each (~0.15 s)."""
    o = ix[K.I_BLOCKS + b]
    return ws[o:o + size]


@njit(cache=True)
def _reduce(ws, ix, fx, M_pin, nle, J, bl):
    """controllers.kernels.reduce_free_floating (eq. 1-3) into the workspace, by its address. ``bl``: the block
    ids (pass_table's BLOCKS)."""
    nv, n = 13, 7
    call_jitted(fx[X_REDUCE], (M_pin, nle, J, _blk(ws, ix, bl[0], nv * nv).reshape((nv, nv)),
                               _blk(ws, ix, bl[1], 6 * n).reshape((6, n)), _blk(ws, ix, bl[2], 6 * n).reshape((6, n)),
                               _blk(ws, ix, bl[3], n * n).reshape((n, n)), _blk(ws, ix, bl[4], n),
                               _blk(ws, ix, bl[5], 36).reshape((6, 6)), _blk(ws, ix, bl[6], n * n).reshape((n, n))))


@njit(cache=True)
def _law(ws, ix, fx, nle, J, drift, bl):
    """The JT law (eq. 8, 11) or the FL law (eq. 13, 15) of controllers.kernels, by its address."""
    nv, n = 13, 7
    J_star, L_s = _blk(ws, ix, bl[2], 6 * n).reshape((6, n)), _blk(ws, ix, bl[6], n * n).reshape((n, n))
    ee_twist, ref_twist, err = _blk(ws, ix, bl[7], 6), _blk(ws, ix, bl[8], 6), _blk(ws, ix, bl[9], 6)
    kp, kd, dn = _blk(ws, ix, bl[10], 6), _blk(ws, ix, bl[11], 6), _blk(ws, ix, bl[12], n)
    qd, tau = _blk(ws, ix, bl[13], n), _blk(ws, ix, bl[14], n)
    if ix[K.I_LAW] == K.LAW_FL:
        call_jitted(fx[X_LAW], (J_star, L_s, _blk(ws, ix, bl[0], nv * nv).reshape((nv, nv)), nle, J, drift,
                                ee_twist, ref_twist, _blk(ws, ix, bl[15], 6), err, kp, kd, _blk(ws, ix, bl[16], 6),
                                dn, qd, tau))
    else:
        call_jitted(fx[X_LAW], (J_star, L_s, ee_twist, ref_twist, err, kp, kd, dn, qd, tau))


@njit(cache=True)
def _frame_terms(fx, px):
    """Pinocchio's updateFramePlacement and getFrameJacobian(LOCAL_WORLD_ALIGNED) of the tool frame, from what
    computeAllTerms left in Data (oMi of the frame's joint, the WORLD Jacobian J), in Pinocchio's operations and
    their order (frames.hxx: oMf = oMi * placement; details::translateJointJacobian: each column of the joint's
    support copied, its linear part minus oMf.translation x its angular part; Eigen's cross, its small
    products' order (sum3), no FMA): into ``px`` (J, H = oMf.homogeneous) and Data.oMf[frame], as the two calls
    leave it. tests/test_compiled_cycle.py checks the traces bit for bit against the readable stages."""
    o = carray(_f64_ptr(fx[X_OMI]), (12,))  # Eigen's SE3: R column-major (R[i, k] = o[i + 3 k]), then p
    f = carray(_f64_ptr(fx[X_OMF]), (12,))
    fr, fp, H = px[PX_FR:PX_FR + 9], px[PX_FP:PX_FP + 3], px[PX_H:PX_H + 16]
    for i in range(3):
        for k in range(3):
            r = sum3(i, o[i] * fr[3 * k], o[i + 3] * fr[1 + 3 * k], o[i + 6] * fr[2 + 3 * k])
            f[i + 3 * k] = r
            H[4 * i + k] = r
        p = o[9 + i] + sum3(i, o[i] * fp[0], o[i + 3] * fp[1], o[i + 6] * fp[2])
        f[9 + i] = p
        H[4 * i + 3] = p
    H[12], H[13], H[14], H[15] = 0.0, 0.0, 0.0, 1.0
    Jw = farray(_f64_ptr(fx[X_PJ]), (6, NV))
    J = px[PX_J:PX_J + 6 * NV]
    p0, p1, p2 = f[9], f[10], f[11]
    for j in range(NV):
        if fx[X_SUPPORT + j]:
            a0, a1, a2 = Jw[3, j], Jw[4, j], Jw[5, j]
            J[j] = Jw[0, j] - (p1 * a2 - p2 * a1)
            J[NV + j] = Jw[1, j] - (p2 * a0 - p0 * a2)
            J[2 * NV + j] = Jw[2, j] - (p0 * a1 - p1 * a0)
            J[3 * NV + j], J[4 * NV + j], J[5 * NV + j] = a0, a1, a2
        else:
            for r in range(6):
                J[r * NV + j] = 0.0


@njit(cache=True)
def _tables(fxa):
    """``fx`` (at ``fxa``), the workspace and its table, Pinocchio's M and nle, the tool's J and pose, as views."""
    fx = carray(_i64_ptr(fxa), (X_SIZE,))
    ws, ix = carray(_f64_ptr(fx[X_WS]), (fx[X_NWS],)), carray(_i64_ptr(fx[X_IX]), (fx[X_NIX],))
    px = carray(_f64_ptr(fx[X_PX]), (PX_SIZE,))
    _frame_terms(fx, px)
    M_pin, nle = farray(_f64_ptr(fx[X_MPIN]), (NV, NV)), carray(_f64_ptr(fx[X_NLE]), (NV,))
    return fx, ws, ix, M_pin, nle, px[PX_J:PX_J + 6 * NV].reshape((6, NV)), px[PX_H:PX_H + 16].reshape((4, 4))


@njit(cache=True)
def free_pass(fxa, drift, row, t_s):
    """After Pinocchio's computeAllTerms (FL: and its J' v ``drift``), on the tables at ``fxa`` (pass_table):
    the tool frame's placement and Jacobian, the reduction, kernels.task_into, the law,
    kernels.actuate_step_into. Returns the supervisor's code (-1: stepped)."""
    fx, ws, ix, M_pin, nle, J, oMf = _tables(fxa)
    bl = fx[X_BLOCKS:X_BLOCKS + N_BLOCKS]
    _reduce(ws, ix, fx, M_pin, nle, J, bl)
    call_jitted(fx[X_TASK], (ws, ix, J, oMf, carray(_f64_ptr(fx[X_TRAJ]), (fx[X_NTRAJ],)), t_s))
    _law(ws, ix, fx, nle, J, drift, bl)
    qpos, qvel, ctrl, warn, mask = _mj(fx)
    return call_jitted_i64(fx[X_ACT], (ws, ix, qpos, qvel, ctrl, row, warn, mask, t_s, fx[X_STEP], fx[X_Q2M],
                                       fx[X_MADDR], fx[X_DADDR]))


@njit(cache=True)
def contact_pass(fxa, drift, row, t_s):
    """free_pass with the contact stages (their ``cws``/``cix`` in ``fx``): the held (contact_kernels.task_held_into,
    once latched), target-relative (task_relative_into) or plain task, and contact_kernels.contact_step_into.
    Returns its code."""
    fx, ws, ix, M_pin, nle, J, oMf = _tables(fxa)
    cws, cix = carray(_f64_ptr(fx[X_CWS]), (fx[X_NCWS],)), carray(_i64_ptr(fx[X_CIX]), (fx[X_NCIX],))
    bl = fx[X_BLOCKS:X_BLOCKS + N_BLOCKS]
    _reduce(ws, ix, fx, M_pin, nle, J, bl)
    ns, nb = fx[X_NSITE], fx[X_NBODY]
    site_xpos, site_xmat = carray(_f64_ptr(fx[X_SXPOS]), (ns, 3)), carray(_f64_ptr(fx[X_SXMAT]), (ns, 9))
    if cix[CK.CX_LATCHED]:
        call_jitted(fx[X_TASKHELD], (ws, ix, cws, cix, J, oMf))
    elif cix[CK.CX_HANDLE] >= 0:
        call_jitted(fx[X_TASKREL], (ws, ix, cws, cix, J, oMf, carray(_f64_ptr(fx[X_TRAJ]), (fx[X_NTRAJ],)), t_s,
                                    site_xpos, site_xmat))
    else:
        call_jitted(fx[X_TASK], (ws, ix, J, oMf, carray(_f64_ptr(fx[X_TRAJ]), (fx[X_NTRAJ],)), t_s))
    _law(ws, ix, fx, nle, J, drift, bl)
    qpos, qvel, ctrl, warn, mask = _mj(fx)
    return call_jitted_i64(fx[X_CSTEP], (
        ws, ix, cws, cix, qpos, qvel, ctrl, row, warn, mask, t_s, fx[X_STEP], fx[X_Q2M], fx[X_MADDR], fx[X_DADDR],
        carray(_f64_ptr(fx[X_XFRC]), (nb, 6)), carray(_f64_ptr(fx[X_XPOS]), (nb, 3)),
        carray(_f64_ptr(fx[X_XMAT]), (nb, 9)), carray(_f64_ptr(fx[X_XIPOS]), (nb, 3)), site_xpos, site_xmat,
        carray(_f64_ptr(fx[X_TIME]), (1,)), fx[X_FWD:X_FWD + 3]))


def pass_arg_types(contact: bool) -> tuple:
    """numba types of free_pass's (contact_pass's) arguments as the cycle passes them: fx's address, J' v, the
    trace row, t_s (facility.compiled.warmup compiles the pass for them)."""
    import numba

    return (numba.int64, numba.typeof(np.zeros(6)), numba.typeof(np.zeros(2)), numba.float64)


def _address(arr, name: str, shape=None) -> int:
    if arr.dtype != np.float64 or not arr.flags.c_contiguous or (shape is not None and arr.shape != shape):
        raise ValueError(f"MjData.{name} is not a C-contiguous float64 array of shape {shape} in this MuJoCo build")
    return int(arr.ctypes.data)


def pass_table(model, data, warn, warn_mask, kernels: dict, step_fn: int, quat2mat: int, traj,
               contact_fns: tuple[int, int] | None = None, time_v=None) -> np.ndarray:
    """``fx`` for one run: ``model``, ``data`` the plant's MjModel and MjData (kept alive by the caller), ``warn``/``warn_mask`` the
    supervisor's (``data.warning.number``, strided, and its bool mask), the addresses of the reduction's and
    the law's machine code (cfunc.jitted_address) and of mj_step, mju_quat2Mat, ``traj`` the packed reference
    (kept alive by the caller); with contact stages, ``contact_fns`` (mj_forward, mj_objectVelocity) and
    mjData.time's view ``time_v``."""
    fx = np.zeros(X_SIZE, dtype=np.int64)
    for slot, addr in kernels.items():
        fx[slot] = addr
    fx[X_BLOCKS:X_BLOCKS + N_BLOCKS] = BLOCKS
    fx[X_STEP], fx[X_Q2M] = step_fn, quat2mat
    fx[X_MADDR], fx[X_DADDR] = model._address, data._address
    for slot, n_slot, name in ((X_QPOS, X_NQ, "qpos"), (X_QVEL, X_NV, "qvel"), (X_CTRL, X_NU, "ctrl")):
        arr = getattr(data, name)
        fx[slot], fx[n_slot] = _address(arr, name), arr.size
    if warn.dtype != np.int32 or warn.ndim != 1 or warn.strides[0] % 4 or warn.shape != warn_mask.shape \
            or warn_mask.dtype != np.bool_ or not warn_mask.flags.c_contiguous:
        raise ValueError("the supervisor's warning counters are not an int32 view with a bool mask of its size")
    fx[X_WARN], fx[X_NWARN], fx[X_WSTRIDE] = warn.ctypes.data, warn.size, warn.strides[0] // 4
    fx[X_MASK] = warn_mask.ctypes.data
    fx[X_TRAJ], fx[X_NTRAJ] = _address(traj, "(the packed reference)"), traj.size
    if contact_fns is not None:
        nb, ns = data.xpos.shape[0], data.site_xpos.shape[0]
        fx[X_XFRC] = _address(data.xfrc_applied, "xfrc_applied", (nb, 6))
        fx[X_XPOS], fx[X_XMAT] = _address(data.xpos, "xpos", (nb, 3)), _address(data.xmat, "xmat", (nb, 9))
        fx[X_XIPOS], fx[X_NBODY] = _address(data.xipos, "xipos", (nb, 3)), nb
        fx[X_SXPOS] = _address(data.site_xpos, "site_xpos", (ns, 3))
        fx[X_SXMAT], fx[X_NSITE] = _address(data.site_xmat, "site_xmat", (ns, 9)), ns
        fx[X_TIME] = _address(time_v, "time", (1,))
        fx[X_FWD], fx[X_OBJVEL], fx[X_Q2M_C] = contact_fns[0], contact_fns[1], quat2mat
    return fx


def _array_address(arr, name: str, dtype, order: str = "C") -> int:
    ok = arr.flags.c_contiguous if order == "C" else arr.flags.f_contiguous
    if arr.dtype != dtype or not ok or not arr.flags.writeable:
        raise ValueError(f"{name} is not a writeable {order}-ordered {np.dtype(dtype)} array")
    return int(arr.ctypes.data)


def bind_tables(fx: np.ndarray, px: np.ndarray, pin_model, pin_data, frame_id: int, ws, ix, cws=None, cix=None) -> None:
    """The rest of ``fx``: the workspaces (``ws``/``ix``, the contact stages' ``cws``/``cix``), the pass's scratch
    ``px`` (PX_SIZE floats) and Pinocchio's Data the pass reads in place (M, nle, J, oMi of the tool frame's
    joint, oMf of the tool frame: Eigen's storage, which the bindings' views expose and which does not move while
    ``pin_data`` lives; the caller keeps all of them alive). The tool frame's placement and support go into
    ``px`` and ``fx``."""
    if pin_model.nv != NV or px.shape != (PX_SIZE,):
        raise ValueError(f"the pass is written for nv = {NV} and a scratch of {PX_SIZE} floats")
    for slot, n_slot, arr, dt, name in ((X_WS, X_NWS, ws, np.float64, "ws"), (X_IX, X_NIX, ix, np.int64, "ix"),
                                        (X_CWS, X_NCWS, cws, np.float64, "cws"), (X_CIX, X_NCIX, cix, np.int64, "cix")):
        if arr is not None:
            fx[slot], fx[n_slot] = _array_address(arr, name, dt), arr.size
    fx[X_PX] = _array_address(px, "the pass's scratch", np.float64)
    fx[X_MPIN] = _array_address(pin_data.M, "pinocchio Data.M", np.float64, "F")
    fx[X_NLE] = _array_address(pin_data.nle, "pinocchio Data.nle", np.float64)
    if pin_data.J.shape != (6, NV):
        raise ValueError("pinocchio Data.J is not 6 x nv")
    fx[X_PJ] = _array_address(pin_data.J, "pinocchio Data.J", np.float64, "F")
    frame = pin_model.frames[frame_id]
    joint = frame.parentJoint
    for slot, se3, name in ((X_OMI, pin_data.oMi[joint], "oMi"), (X_OMF, pin_data.oMf[frame_id], "oMf")):
        rot, trans = se3.rotation, se3.translation  # views of the SE3 in Data's vector (checked: not copies)
        addr = _array_address(rot, f"pinocchio Data.{name}'s rotation", np.float64, "F")
        if int(trans.ctypes.data) != addr + 72 or rot.flags.owndata:
            raise ValueError(f"pinocchio Data.{name} is not stored as Eigen's SE3 (rotation, then translation)")
        fx[slot] = addr
    px[PX_FR:PX_FR + 9] = frame.placement.rotation.ravel(order="F")
    px[PX_FP:PX_FP + 3] = frame.placement.translation
    fx[X_SUPPORT:X_SUPPORT + NV] = 0
    j = pin_model.joints[joint]
    col, parents = j.idx_v + j.nv - 1, list(pin_data.parents_fromRow)
    while col >= 0:  # details::translateJointJacobian's columns
        fx[X_SUPPORT + col] = 1
        col = parents[col]
