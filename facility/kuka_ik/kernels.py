"""The KUKA's kinematics and its damped least-squares IK, compiled (numba), for any KukaRig.

The readable solver (facility.kuka_ik.ik.KukaIK) iterates on Pinocchio's kinematics of
``kuka.xml``; each call costs 35-90 us of Python (boost.python calls, SE3 temporaries). Here
the same iteration runs in nopython code on the same kinematic parameters, read once from
that Pinocchio model (``pack_kuka``): the chain's joint placements, joint axes and the
flange frame's placement, the joint limits and the solver's settings. Every KukaRig (the
servicer's, the client's) has its own ``KukaKinematics``; ``pack_kuka(rig.kin, rig.ik.settings)``
packs one rig's parameters into a float64 array ``P``, and every kernel takes ``P`` first,
so one compiled function serves both rigs: for a second rig, pack its own ``P``.

    P = pack_kuka(rig.kin, rig.ik.settings)      # once per rig
    code = ik_solve_into(P, R_target, p_target, q_warm, q_out, stats)

``stats``: (iterations, position error [m], orientation error [rad], the failing joint's
index). Codes: ``IK_OK``; ``IK_NOT_CONVERGED`` (no convergence within the iteration cap or a
non-finite error: the readable ``kuka_ik_unreachable`` SafetyStop); ``IK_POSITION_LIMIT``
(the solution outside a joint range: ``kuka_joint_position_command``); ``rig_command_into``
adds ``IK_SPEED_LIMIT`` (``kuka_joint_velocity_command``). The caller turns a code into the
readable SafetyStop (facility.kuka_ik.ik.KukaIK.solve, KukaRig.solve_command: the
messages are the readable checks' own).

Numerics. The forward kinematics is Pinocchio's: per joint T_parent_joint = placement * M(q)
(M(q) a rotation about the joint axis: Pinocchio's ``toRotationMatrix`` for an unaligned
axis, the exact (c, s) rotation for an axis-aligned RX/RY/RZ joint), chained from the base;
the flange frame's placement after the last joint. The LOCAL Jacobian is the flange twist
in the flange frame, column j: R_f^T [z_j x (p_f - o_j); z_j]. The error is
log6(T_base_flange(q)^-1 T_target) with Pinocchio's log3 / log6 formulas (spatial/log.hxx: their
Taylor and near-pi branches). The summation order of the small products is not Eigen's, so a solution agrees
with the readable (Pinocchio) one to ~1e-15 rad, not bit for bit (tests/test_kuka_ik_kernels.py);
the readable KukaIK.solve therefore calls this kernel too, and KukaIK.solve_pinocchio is kept
as the reference it is tested against.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from facility.kernels import solve6

__all__ = ["pack_kuka", "fk_into", "flange_target_into", "jacobian_local_into", "log6_into", "ik_solve_into", "rig_command_into",
           "IK_OK", "IK_NOT_CONVERGED", "IK_POSITION_LIMIT", "IK_SPEED_LIMIT", "N_JOINTS"]

N_JOINTS = 6
IK_OK, IK_NOT_CONVERGED, IK_POSITION_LIMIT, IK_SPEED_LIMIT = 0, 1, 2, 3

# P layout, per joint j (0..5) at 16 j: placement rotation (9, row-major), placement translation (3),
# axis (3), axis kind (0: unaligned, 1/2/3: RX/RY/RZ); then the flange frame's placement (R 9, p 3),
# the position limits (lower 6, upper 6), the speed limits (6) [rad/s], the solver's settings (6).
_J = 16
O_FRAME = _J * N_JOINTS
O_LOWER = O_FRAME + 12
O_UPPER = O_LOWER + N_JOINTS
O_SPEED = O_UPPER + N_JOINTS
O_SET = O_SPEED + N_JOINTS
S_TOL_P, S_TOL_R, S_MAXIT, S_DFLOOR, S_DGAIN, S_MAXSTEP = range(6)
P_SIZE = O_SET + 6

# Pinocchio's TaylorSeriesExpansion<double>::precision<2>() = sqrt(eps): log3/log6's Taylor branches' switch
_EPS = float(np.finfo(float).eps)
_TAYLOR2 = math.sqrt(_EPS)


def pack_kuka(kin, settings) -> np.ndarray:
    """One rig's kinematic parameters, limits and IK settings as the kernels' ``P`` (float64).

    Args:
        kin: the rig's ``KukaKinematics`` (its Pinocchio model of kuka.xml: a serial chain of
            6 revolute joints, the flange frame on the last).
        settings: its ``IKSettings``.
    """
    from facility.errors import ModelError

    m = kin.model
    if m.njoints != N_JOINTS + 1 or m.nq != N_JOINTS:
        raise ModelError(f"pack_kuka: expected {N_JOINTS} joints, the model has {m.njoints - 1}")
    P = np.zeros(P_SIZE)
    for j in range(N_JOINTS):
        i = j + 1
        if m.parents[i] != j:
            raise ModelError("pack_kuka: the KUKA model is not a serial chain")
        e = m.joints[i].extract()
        kind = type(e).__name__
        if kind == "JointModelRevoluteUnaligned":
            axis, code = np.array(e.axis, float), 0
        elif kind in ("JointModelRX", "JointModelRY", "JointModelRZ"):
            code = 1 + "XYZ".index(kind[-1])
            axis = np.eye(3)[code - 1]
        else:
            raise ModelError(f"pack_kuka: joint {m.names[i]} is a {kind}, not a revolute joint")
        pl = m.jointPlacements[i]
        o = _J * j
        P[o:o + 9] = pl.rotation.ravel()
        P[o + 9:o + 12] = pl.translation
        P[o + 12:o + 15] = axis
        P[o + 15] = code
    f = m.frames[kin.frame_id]
    if f.parentJoint != N_JOINTS:
        raise ModelError("pack_kuka: the flange frame is not on the last joint")
    P[O_FRAME:O_FRAME + 9] = f.placement.rotation.ravel()
    P[O_FRAME + 9:O_FRAME + 12] = f.placement.translation
    P[O_LOWER:O_LOWER + N_JOINTS] = kin.limits.lower_rad
    P[O_UPPER:O_UPPER + N_JOINTS] = kin.limits.upper_rad
    P[O_SPEED:O_SPEED + N_JOINTS] = kin.limits.speed_radps
    s = P[O_SET:O_SET + 6]
    s[S_TOL_P], s[S_TOL_R], s[S_MAXIT] = settings.tol_position_m, settings.tol_orientation_rad, settings.max_iterations
    s[S_DFLOOR], s[S_DGAIN], s[S_MAXSTEP] = settings.damping_floor, settings.damping_gain, settings.max_step_rad
    return P


@njit(cache=True)
def _joint_rot(P, o, q, R):
    """M(q)'s rotation of the joint at P[o:] (Pinocchio's RevoluteUnaligned / RX / RY / RZ)."""
    c, s = math.cos(q), math.sin(q)
    kind = int(P[o + 15])
    if kind == 0:  # pinocchio toRotationMatrix(axis, cos, sin)
        x, y, z = P[o + 12], P[o + 13], P[o + 14]
        c1 = 1.0 - c
        sx, sy, sz = s * x, s * y, s * z
        c1x, c1y = c1 * x, c1 * y
        c1xy, c1xz, c1yz = c1x * y, c1x * z, c1y * z
        R[0, 0], R[0, 1], R[0, 2] = c + c1x * x, -sz + c1xy, sy + c1xz
        R[1, 0], R[1, 1], R[1, 2] = sz + c1xy, c + c1y * y, -sx + c1yz
        R[2, 0], R[2, 1], R[2, 2] = -sy + c1xz, sx + c1yz, c + c1 * z * z
        return
    for a in range(3):
        for b in range(3):
            R[a, b] = 0.0
    if kind == 1:
        R[0, 0], R[1, 1], R[1, 2], R[2, 1], R[2, 2] = 1.0, c, -s, s, c
    elif kind == 2:
        R[1, 1], R[0, 0], R[0, 2], R[2, 0], R[2, 2] = 1.0, c, s, -s, c
    else:
        R[2, 2], R[0, 0], R[0, 1], R[1, 0], R[1, 1] = 1.0, c, -s, s, c


@njit(cache=True)
def _compose(Ra, pa, Rb, pb, Rout, pout):
    """(Rout, pout) = (Ra, pa) * (Rb, pb); the outputs must not alias the inputs."""
    for i in range(3):
        for k in range(3):
            Rout[i, k] = Ra[i, 0] * Rb[0, k] + Ra[i, 1] * Rb[1, k] + Ra[i, 2] * Rb[2, k]
        pout[i] = pa[i] + (Ra[i, 0] * pb[0] + Ra[i, 1] * pb[1] + Ra[i, 2] * pb[2])


@njit(cache=True)
def _chain(P, q, Rj, pj, R_f, p_f):
    """Every joint's pose in the base frame (Rj (6,3,3), pj (6,3)) and the flange's (R_f, p_f)."""
    Rm = np.empty((3, 3))
    Rl = np.empty((3, 3))
    zero = np.zeros(3)
    for j in range(N_JOINTS):
        o = _J * j
        _joint_rot(P, o, q[j], Rm)
        Rpl = P[o:o + 9].reshape((3, 3))
        ppl = P[o + 9:o + 12]
        _compose(Rpl, ppl, Rm, zero, Rl, pj[j])  # T_parent_joint = placement * M(q): p = placement's p
        if j == 0:
            for a in range(3):
                for b in range(3):
                    Rj[0, a, b] = Rl[a, b]
        else:
            pl = np.empty(3)
            for a in range(3):
                pl[a] = pj[j, a]
            _compose(Rj[j - 1], pj[j - 1], Rl, pl, Rj[j], pj[j])
    _compose(Rj[N_JOINTS - 1], pj[N_JOINTS - 1], P[O_FRAME:O_FRAME + 9].reshape((3, 3)),
             P[O_FRAME + 9:O_FRAME + 12], R_f, p_f)


@njit(cache=True)
def fk_into(P, q, R_f, p_f):
    """T_base_flange at joint positions ``q`` [rad]: rotation R_f (3x3), position p_f [m]."""
    Rj = np.empty((N_JOINTS, 3, 3))
    pj = np.empty((N_JOINTS, 3))
    _chain(P, q, Rj, pj, R_f, p_f)


@njit(cache=True)
def _jac_local(P, Rj, pj, R_f, p_f, J):
    """The LOCAL flange Jacobian (6x6, rows [linear; angular] in the flange frame)."""
    z = np.empty(3)
    v = np.empty(3)
    for j in range(N_JOINTS):
        o = _J * j
        ax = P[o + 12:o + 15]
        for a in range(3):
            z[a] = Rj[j, a, 0] * ax[0] + Rj[j, a, 1] * ax[1] + Rj[j, a, 2] * ax[2]
        dx, dy, dz = p_f[0] - pj[j, 0], p_f[1] - pj[j, 1], p_f[2] - pj[j, 2]
        v[0] = z[1] * dz - z[2] * dy
        v[1] = z[2] * dx - z[0] * dz
        v[2] = z[0] * dy - z[1] * dx
        for a in range(3):
            J[a, j] = R_f[0, a] * v[0] + R_f[1, a] * v[1] + R_f[2, a] * v[2]
            J[3 + a, j] = R_f[0, a] * z[0] + R_f[1, a] * z[1] + R_f[2, a] * z[2]


@njit(cache=True)
def jacobian_local_into(P, q, J):
    """The 6x6 flange Jacobian at ``q``, LOCAL (flange twist in the flange frame; KukaKinematics.jacobian)."""
    Rj = np.empty((N_JOINTS, 3, 3))
    pj = np.empty((N_JOINTS, 3))
    R_f, p_f = np.empty((3, 3)), np.empty(3)
    _chain(P, q, Rj, pj, R_f, p_f)
    _jac_local(P, Rj, pj, R_f, p_f, J)


@njit(cache=True)
def _log3(R, w):
    """Pinocchio's log3 (spatial/log.hxx): R renormalised, theta from the trace (its Taylor and
    near-pi branches at sqrt(eps)), the axis from the skew part, or from the diagonal near pi.
    Returns |skew part|^2 (log6's t2) and theta [rad]."""
    eps = _EPS
    Rn = np.empty((3, 3))  # renormalize_rotation_matrix
    n0 = math.sqrt(R[0, 0] * R[0, 0] + R[1, 0] * R[1, 0] + R[2, 0] * R[2, 0])
    n1 = math.sqrt(R[0, 1] * R[0, 1] + R[1, 1] * R[1, 1] + R[2, 1] * R[2, 1])
    for a in range(3):
        Rn[a, 0] = R[a, 0] / n0
        Rn[a, 1] = R[a, 1] / n1
    Rn[0, 2] = Rn[1, 0] * Rn[2, 1] - Rn[2, 0] * Rn[1, 1]
    Rn[1, 2] = Rn[2, 0] * Rn[0, 1] - Rn[0, 0] * Rn[2, 1]
    Rn[2, 2] = Rn[0, 0] * Rn[1, 1] - Rn[1, 0] * Rn[0, 1]
    Rn[0, 0] = Rn[1, 1] * Rn[2, 2] - Rn[2, 1] * Rn[1, 2]
    Rn[1, 0] = Rn[2, 1] * Rn[0, 2] - Rn[0, 1] * Rn[2, 2]
    Rn[2, 0] = Rn[0, 1] * Rn[1, 2] - Rn[1, 1] * Rn[0, 2]
    tr = Rn[0, 0] + Rn[1, 1] + Rn[2, 2]
    cos_value = (tr - 1.0) / 2.0
    prec = _TAYLOR2
    ax, ay, az = 0.5 * (Rn[2, 1] - Rn[1, 2]), 0.5 * (Rn[0, 2] - Rn[2, 0]), 0.5 * (Rn[1, 0] - Rn[0, 1])
    n2 = ax * ax + ay * ay + az * az
    if cos_value >= -1.0 + prec:
        acos_expansion = math.sqrt(2.0 * (1.0 - cos_value) + eps * eps)
        if tr <= 3.0 - prec:
            theta = math.acos(cos_value) if tr >= -1.0 + prec else math.pi - acos_expansion
        else:
            theta = acos_expansion
        t = theta / math.sin(theta) if theta >= prec else 1.0 + n2 / 6.0 + n2 * n2 * 3.0 / 40.0
        w[0], w[1], w[2] = t * ax, t * ay, t * az
        return n2, theta
    # near pi: the axis from the largest of 2 diag - tr + 1 (compute_theta_axis)
    best, i0 = -1e300, 0
    for a in range(3):
        val = 2.0 * Rn[a, a] - tr + 1.0
        if val > best:
            best, i0 = val, a
    i1, i2 = (i0 + 1) % 3, (i0 + 2) % 3
    s = math.sqrt(best + eps + eps * eps) * (1.0 if Rn[i2, i1] >= Rn[i1, i2] else -1.0)
    v = np.empty(3)
    v[i0] = s / 2.0
    v[i1] = 1.0 / (2.0 * s) * (Rn[i1, i0] + Rn[i0, i1])
    v[i2] = 1.0 / (2.0 * s) * (Rn[i2, i0] + Rn[i0, i2])
    wq = 1.0 / (2.0 * s) * (Rn[i2, i1] - Rn[i1, i2])
    vn = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    theta = 2.0 * math.atan2(vn, wq)
    for a in range(3):
        w[a] = theta * (v[a] / vn)
    return n2, theta


@njit(cache=True)
def log6_into(R, p, e):
    """e = log6(T(R, p)) (6,): [linear; angular], Pinocchio's log6 (its Taylor branch for
    tr(R) >= 3 - sqrt(eps))."""
    w = e[3:]
    theta = _log3(R, w)[1]
    ax, ay, az = 0.5 * (R[2, 1] - R[1, 2]), 0.5 * (R[0, 2] - R[2, 0]), 0.5 * (R[1, 0] - R[0, 1])  # unSkew(R)
    t2 = ax * ax + ay * ay + az * az
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr >= 3.0 - _TAYLOR2:
        alpha = 1.0 - t2 / 12.0 - t2 * t2 / 720.0
        beta = 1.0 / 12.0 + t2 / 720.0
    else:
        st, ct = math.sin(theta), math.cos(theta)
        alpha = theta * st / (2.0 * (1.0 - ct))
        beta = 1.0 / (theta * theta) - st / (2.0 * theta * (1.0 - ct))
    wp = w[0] * p[0] + w[1] * p[1] + w[2] * p[2]
    cx = w[1] * p[2] - w[2] * p[1]
    cy = w[2] * p[0] - w[0] * p[2]
    cz = w[0] * p[1] - w[1] * p[0]
    bw = beta * wp
    e[0] = alpha * p[0] - 0.5 * cx + bw * w[0]
    e[1] = alpha * p[1] - 0.5 * cy + bw * w[1]
    e[2] = alpha * p[2] - 0.5 * cz + bw * w[2]


@njit(cache=True)
def ik_solve_into(P, R_t, p_t, q_warm, q_out, stats):
    """KukaIK.solve: the flange at (R_t, p_t) (T_base_flange), damped least squares from ``q_warm``.

    Each step solves (J^T J + (floor + gain |e|^2) I) dq = J^T e with e = log6(T(q)^-1 T_target)
    and J the LOCAL Jacobian, the step scaled to at most ``max_step_rad``. ``q_out``: the solution
    (written also on failure: the last iterate). ``stats``: (iterations, position error [m],
    orientation error [rad], failing joint). Returns IK_OK, IK_NOT_CONVERGED or IK_POSITION_LIMIT.
    """
    n = N_JOINTS
    s = P[O_SET:O_SET + 6]
    tol_p, tol_r, max_it = s[S_TOL_P], s[S_TOL_R], int(s[S_MAXIT])
    Rj = np.empty((n, 3, 3))
    pj = np.empty((n, 3))
    R_f, p_f = np.empty((3, 3)), np.empty(3)
    Re, pe = np.empty((3, 3)), np.empty(3)
    e = np.empty(6)
    J = np.empty((6, n))
    A = np.empty((n, n))
    b = np.empty(n)
    dq = np.empty(n)
    for i in range(n):
        q_out[i] = q_warm[i]
    stats[3] = -1.0
    pos_err = rot_err = 0.0
    it = 0
    while True:
        _chain(P, q_out, Rj, pj, R_f, p_f)
        for a in range(3):  # T_f^-1 T_target
            for c in range(3):
                Re[a, c] = R_f[0, a] * R_t[0, c] + R_f[1, a] * R_t[1, c] + R_f[2, a] * R_t[2, c]
        dx, dy, dz = p_t[0] - p_f[0], p_t[1] - p_f[1], p_t[2] - p_f[2]
        for a in range(3):
            pe[a] = R_f[0, a] * dx + R_f[1, a] * dy + R_f[2, a] * dz
        pos_err = math.sqrt(pe[0] * pe[0] + pe[1] * pe[1] + pe[2] * pe[2])
        log6_into(Re, pe, e)
        rot_err = math.sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5])
        if pos_err <= tol_p and rot_err <= tol_r:
            break
        if it == max_it or not math.isfinite(pos_err + rot_err):
            stats[0], stats[1], stats[2] = it, pos_err, rot_err
            return IK_NOT_CONVERGED
        _jac_local(P, Rj, pj, R_f, p_f, J)
        damp = s[S_DFLOOR] + s[S_DGAIN] * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2] + e[3] * e[3] + e[4] * e[4]
                                           + e[5] * e[5])
        for a in range(n):
            acc = 0.0
            for r in range(6):
                acc += J[r, a] * e[r]
            b[a] = acc
            for c in range(n):
                acc = 0.0
                for r in range(6):
                    acc += J[r, a] * J[r, c]
                A[a, c] = acc
            A[a, a] += damp
        solve6(A, b, dq)  # the readable solver's compiled 6x6 solve
        step = 0.0
        for a in range(n):
            step = max(step, abs(dq[a]))
        if step > s[S_MAXSTEP]:
            scale = s[S_MAXSTEP] / step
            for a in range(n):
                dq[a] *= scale
        for a in range(n):
            q_out[a] += dq[a]
        it += 1
    stats[0], stats[1], stats[2] = it, pos_err, rot_err
    for a in range(n):  # JointLimits.check_position ("not inside" catches a NaN)
        if not (q_out[a] >= P[O_LOWER + a] and q_out[a] <= P[O_UPPER + a]):
            stats[3] = a
            return IK_POSITION_LIMIT
    return IK_OK


@njit(cache=True)
def rig_command_into(P, R_t, p_t, q_warm, q_prev_cmd, period_s, q_out, stats):
    """KukaRig.solve_command: the IK from ``q_warm``, the joint speeds against ``q_prev_cmd`` over
    ``period_s`` (JointLimits.check_velocity), then the next warm start 2 q - q_prev and
    q_prev = q (only when everything passed, as the readable method, which raises first).
    Returns the IK's code or IK_SPEED_LIMIT (stats[3]: the joint)."""
    code = ik_solve_into(P, R_t, p_t, q_warm, q_out, stats)
    if code != IK_OK:
        return code
    for a in range(N_JOINTS):
        if not (abs(q_out[a] - q_prev_cmd[a]) <= P[O_SPEED + a] * (1.0 * period_s)):
            stats[3] = a
            return IK_SPEED_LIMIT
    for a in range(N_JOINTS):
        q_warm[a] = q_out[a] * 2.0
        q_warm[a] -= q_prev_cmd[a]
        q_prev_cmd[a] = q_out[a]
    return IK_OK


@njit(cache=True)
def flange_target_into(A_R, A_p, pos, quat_wxyz, B_R, B_p, R_out, p_out):
    """T_base_flange = A T(pos, quat_wxyz) B: a rig's flange target for a body pose (pos [m], unit
    quaternion wxyz, normalised here as pin.Quaternion.normalized) through two fixed transforms.

    The servicer's KUKA (FacilityPlant.flange_target): A = T_kukabase_lab T_lab_inertial,
    the body the virtual satellite, B = T_sat_mount T_lwrbase_flange. The quaternion's matrix
    is Eigen's toRotationMatrix formula."""
    w, x, y, z = quat_wxyz[0], quat_wxyz[1], quat_wxyz[2], quat_wxyz[3]
    nq = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / nq, x / nq, y / nq, z / nq
    tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    Rs = np.empty((3, 3))
    Rs[0, 0], Rs[0, 1], Rs[0, 2] = 1.0 - (tyy + tzz), txy - twz, txz + twy
    Rs[1, 0], Rs[1, 1], Rs[1, 2] = txy + twz, 1.0 - (txx + tzz), tyz - twx
    Rs[2, 0], Rs[2, 1], Rs[2, 2] = txz - twy, tyz + twx, 1.0 - (txx + tyy)
    Rx, px = np.empty((3, 3)), np.empty(3)
    _compose(A_R, A_p, Rs, pos, Rx, px)
    _compose(Rx, px, B_R, B_p, R_out, p_out)


def warm_up() -> None:
    """Compile (or load) the IK kernels the readable stages call from Python, for the types a run
    passes (float64 C arrays): ``ik_solve_into`` (KukaIK.solve: the send cycles and the feasibility
    check) and ``flange_target_into`` (FacilityPlant.flange_target).

    Not here, on purpose (cold start, issue 15): ``rig_command_into``, which only the compiled
    cycle calls, from inside facility.compiled.facility_kernels.kuka_ik_into (compiled with it,
    in the background on a cold cache: facility.compiled.warmup), and ``fk_into`` /
    ``jacobian_local_into``, which no run calls (tests do): each compiled eagerly here cost the
    first run ~2-4 s of CPU (numba's compile events) for code it never ran.
    """
    from facility.kuka_ik.ik import KUKA_HOME_Q_RAD, IKSettings, KukaKinematics

    kin = KukaKinematics()
    P = pack_kuka(kin, IKSettings())
    T = kin.fk(KUKA_HOME_Q_RAD)
    R, p = np.ascontiguousarray(T.rotation), np.ascontiguousarray(T.translation)
    q, st = np.empty(N_JOINTS), np.empty(4)
    ik_solve_into(P, R, p, KUKA_HOME_Q_RAD.copy(), q, st)
    e3 = np.eye(3)
    flange_target_into(e3, np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), e3, np.zeros(3), e3.copy(),
                       np.zeros(3))
