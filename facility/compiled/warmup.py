"""Compile the compiled cycle's kernels before a run's clock starts (facility/warmup.py calls it).

The reference cycle's passes (facility.compiled.reference_pass) are compiled for the
argument types the run passes, not run (they call the readable reduction and law by
address); the facility's kernels and the contact stages' Python-called ones are called once
on a dummy workspace whose first trace column breaks its bound, so the pass returns before
it would step a model.

Cold start. Compiling these kernels costs ~8 s of CPU on top of the readable ones (numba
re-optimises every kernel a kernel calls with it). So that the first run after a fresh
install starts no later than before, a run that finds them missing from numba's cache
(``prepare``) takes the readable stages and compiles them in a detached, niced
background process for the runs after it (one at a time: a lock file beside the
cache); ``--cycle compiled`` compiles them in the foreground instead.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["warm_up", "warm_up_facility", "warm_up_facility_contact", "warm_up_contact", "uses_contact_stages", "dispatchers", "takes_compiled_cycle", "prepare", "warmed", "ensure_warm"]

_STATE = {"warmed": False}
_LOCK_STALE_S = 900.0  # a background compile takes ~10-30 s on 2 shared cores; older locks are abandoned ones


def takes_compiled_cycle(scn) -> bool:
    """Whether ``scn``'s stages all have a compiled form (facility.compiled.reference's and
    facility.compiled.facility's tests, on the scenario)."""
    law = not scn.faults and scn.controller.type in ("jacobian_transpose", "feedback_linearization")
    if scn.plant == "facility":  # a client, a tool, wrench feedback: the contact side (facility_contact)
        pas = getattr(scn.facility, "passivity", None)
        passive = scn.client is not None and pas is not None and bool(pas.integrator)
        return law and scn.facility.base_integrator == "momentum" and not passive
    return law and scn.plant == "reference"  # Stribeck friction too (facility.compiled.friction_kernels)


def uses_contact_stages(scn) -> bool:
    """Whether ``scn``'s compiled cycle has contact stages: the reference plant's (facility.compiled.contact:
    a client, arm.tool or a target-relative reference) or the facility's contact side
    (facility.compiled.facility_contact: a client, or a wrist F/T sensor), whose kernels only such runs load."""
    if scn.plant == "facility":
        tool = scn.arm.tool
        return getattr(scn, "client", None) is not None or (tool is not None and bool(tool.ft_sensor))
    return scn.plant == "reference" and (getattr(scn, "client", None) is not None or scn.arm.tool is not None
                                         or getattr(scn.trajectory, "relative_to", None) is not None)


def _kind(scn) -> str:
    return "facility" if scn.plant == "facility" else "reference"


def dispatchers(kind: str = "reference", contact: bool = False) -> list:
    """The kernels of ``kind``'s compiled cycle ("reference" or "facility") whose cache decides a warm
    start; ``contact``: the contact stages' too."""
    from facility.compiled import kernels as K

    if kind == "facility":
        from facility.compiled import facility_kernels as FK

        from facility.compiled import facility_contact_kernels as FCK

        out = [FK.lab_sense_into, FK.base_into, FK.lab_actuate_step_into, FK.lab_step_into, FK.task_given_into,
               FK.base_wrench_into, FK.kuka_ik_into, FK.law_into, FK.lab_finish_into, K.task_into, K.sample_into]
        if contact:  # the contact side's (facility.compiled.facility_contact_kernels)
            out += [FCK.contact_sense_into, FCK.client_command_into, FCK.contact_record_into, FCK.base_contact_into,
                    FCK.probe_in_contact, FCK.contact_command_record_into, FCK.contact_step_sense_into]
        return out
    from facility.compiled import reference_pass as RP

    out = [K.sense_into, K.task_into, K.actuate_step_into, K.sample_into, RP.free_pass]
    if contact:
        from facility.compiled import contact_kernels as CK

        out += [CK.contact_step_into, CK.client_sense_into, CK.contacts_into, CK.task_relative_into, CK.task_held_into,
                RP.contact_pass]
    return out


def _key(kind: str) -> str:
    return "warmed" if kind == "reference" else kind


def _contact_key(kind: str) -> str:
    return "contact" if kind == "reference" else f"{kind}_contact"


def warmed(kind: str = "reference", contact: bool = False) -> bool:
    """Whether this process has ``kind``'s compiled cycle's kernels loaded (the cycle may be taken);
    ``contact``: the contact stages' too (the reference's: their own pass, facility.compiled.reference_pass)."""
    return _STATE.get(_key(kind), False) and (not contact or _STATE.get(_contact_key(kind), False))


def _lock_path(kind: str = "reference") -> Path:
    from facility.compiled import kernels as K

    try:
        folder = Path(K.sense_into._cache._cache_path)
    except AttributeError:  # numba's internals moved: beside the sources
        folder = Path(K.__file__).parent / "__pycache__"
    return folder / ("facility_compiled_warmup.lock" if kind == "reference" else f"facility_compiled_{kind}.lock")


def _lock_of(kind: str, contact: bool) -> Path:
    """One background compile at a time per set of kernels (the contact stages' have their own)."""
    lock = _lock_path(kind)
    return lock.with_name(lock.stem + "_contact.lock") if contact else lock


def _cache_missing(kind: str = "reference", contact: bool = False) -> bool:
    from facility.warmup import _cache_missing as missing

    return missing(dispatchers(kind, contact))


def prepare(scn) -> None:
    """Before a run of ``scn`` that would take the compiled cycle: load its kernels if they
    are cached (fast), else leave the run on the readable stages and compile them in the background."""
    kind = _kind(scn)
    contact = uses_contact_stages(scn)
    if warmed(kind, contact):
        return
    if not _cache_missing(kind, contact):
        ensure_warm(kind, contact)
        return
    _compile_in_background(kind, contact)


def ensure_warm(kind: str = "reference", contact: bool = False) -> None:
    """Compile (or load) ``kind``'s kernels in this process (only those: a run compiles what it uses);
    ``contact``: the reference's contact stages' too (only the runs that have them pay for them)."""
    if not warmed(kind):
        if kind == "facility":
            warm_up_facility()
        else:
            warm_up(False, "jacobian_transpose")  # one specialization serves every law and joint kind (ix flags)
        _STATE[_key(kind)] = True
    if contact and not _STATE.get(_contact_key(kind), False):
        warm_up_facility_contact() if kind == "facility" else warm_up_contact()
        _STATE[_contact_key(kind)] = True


def _compile_in_background(kind: str = "reference", contact: bool = False) -> None:
    lock = _lock_of(kind, contact)
    try:
        lock.parent.mkdir(parents=True, exist_ok=True)
        if lock.exists() and time.time() - lock.stat().st_mtime > _LOCK_STALE_S:
            lock.unlink(missing_ok=True)
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except OSError:  # another run is compiling them (or the folder is read-only): nothing to do
        return
    os.close(fd)
    code = ("import os\ntry:\n    os.nice(10)\nexcept OSError:\n    pass\n"
            "from facility.compiled.warmup import ensure_warm\n"
            f"try:\n    ensure_warm({kind!r}, {bool(contact)!r})\nfinally:\n    os.unlink({str(lock)!r})\n")
    try:
        subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True, env=dict(os.environ))
    except OSError:
        lock.unlink(missing_ok=True)


def _pass_types(contact: bool) -> tuple:
    """numba types of reference_pass.free_pass's (or contact_pass's) arguments as the cycle passes them
    (reference_pass.pass_arg_types: its tables' address, J' v, the trace row and t_s)."""
    from facility.compiled import reference_pass as RP

    return RP.pass_arg_types(contact)


def warm_up(flexible: bool, law: str) -> None:
    """Compile the compiled cycle's own kernels (and what they call), each standalone, and
    reference_pass.free_pass, which calls them (and the readable law and reduction, warmed by
    facility.kernels.warm_up) by address."""
    from facility.compiled import kernels as K
    from facility.compiled.layout import Workspace
    from facility.compiled.mjc import mj_step_fn, mju_quat2mat_fn

    ncol = 70  # the first 55 columns, 14 of flexible joints, cycle_us (record_row_into writes them unchecked)
    w = Workspace(7, ncol, np.zeros((0, 4), dtype=np.int64))
    for slot in (K.I_QQ, K.I_QV, K.I_ACT, K.I_TQ, K.I_TV):
        w.set_addresses(slot, np.arange(7))
    w.ix[K.I_FLEX] = int(flexible)
    w.ix[K.I_LAW] = K.LAW_FL if law == "feedback_linearization" else K.LAW_JT
    w.block(K.B_BQUAT)[0] = 1.0
    w.block(K.B_LO)[0] = 1.0  # row[0] = t_s = 0 < 1: the check fails, nothing is stepped
    w.block(K.B_HI)[:] = np.inf
    w.block(K.B_LIM)[:] = 1.0
    qpos, qvel, ctrl = np.zeros(21), np.zeros(20), np.zeros(7)
    qpos[3] = 1.0
    J = np.zeros((6, 13))
    J[:, 6:12] = np.eye(6)  # J* of rank 6 on the identity inertia
    traj = np.array([0.0, 1.0, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1])
    warn = np.zeros(8, dtype=np.int32)[::2]
    from facility.compiled.cfunc import address_of

    q2m = address_of(mju_quat2mat_fn())
    K.sense_into(w.ws, w.ix, qpos, qvel, ctrl, q2m)
    K.task_into(w.ws, w.ix, J, np.eye(4), traj, 0.0)
    code = K.actuate_step_into(w.ws, w.ix, qpos, qvel, ctrl, np.zeros(ncol), warn, np.ones(4, dtype=np.bool_), 0.0,
                               address_of(mj_step_fn()), q2m, 0, 0)
    if code != 0:
        raise RuntimeError(f"compiled cycle warm-up: expected the dummy row to fail its first bound, got {code}")
    from facility.compiled import reference_pass as RP

    RP.free_pass.compile(_pass_types(False))  # compiled, not run: it calls the kernels above by address


def warm_up_facility() -> None:
    """Compile the facility cycle's kernels (facility.compiled.facility_kernels) for the types a
    run passes: MjData's arrays (1-D, and xpos/xmat/site_xpos 2-D), Pinocchio's centroidal map
    (C-ordered 6 x 13) and COM, the ctypes functions of facility.compiled.mjc; the dummy row
    fails its first bound, so nothing is stepped. The reference cycle's task_into and
    sample_into come with it (the facility calls them too)."""
    from facility.compiled import facility_kernels as FK
    from facility.compiled import kernels as K
    from facility.compiled.layout import Workspace, facility_sizes
    from facility.compiled.cfunc import address_of
    from facility.compiled.mjc import mju_mat2quat_fn, mju_rotvecquat_fn

    ncol = 105  # 55 + 14 of flexible joints + the facility's 35 + cycle_us
    w = Workspace(7, ncol, np.zeros((0, 4), dtype=np.int64), facility_sizes(1))
    for slot in (K.I_QQ, K.I_QV, K.I_ACT, K.I_TQ, K.I_TV):
        w.set_addresses(slot, np.arange(7))
    w.block(K.B_BQUAT)[0] = 1.0
    w.block(K.B_LO)[0] = 1.0  # row[0] = t_s = 0 < 1: the check fails, nothing is stepped
    w.block(K.B_HI)[:] = np.inf
    w.block(K.B_LIM)[:] = 1.0
    fx = np.zeros(FK.X_TABLES + 31, dtype=np.int64)
    o0 = FK.X_TABLES
    for slot, o in ((FK.X_KQ, o0), (FK.X_KV, o0 + 6), (FK.X_KACT, o0 + 12), (FK.X_QT, o0 + 25)):
        fx[slot] = o
    fx[FK.X_CAP], fx[FK.X_PERIOD], fx[FK.X_C0] = 1, 1, 55
    fx[FK.X_ROTVEC], fx[FK.X_MAT2QUAT] = address_of(mju_rotvecquat_fn()), address_of(mju_mat2quat_fn())  # both run here
    qpos, qvel, ctrl, nv = np.zeros(40), np.zeros(40), np.zeros(20), 40
    xpos, xmat, site = np.zeros((4, 3)), np.tile(np.eye(3).ravel(), (4, 1)), np.zeros((4, 3))
    FK.lab_sense_into(w.ws, w.ix, fx, qpos, qvel, ctrl, xpos, xmat, site)
    A = np.zeros((6, 13))
    A[:, :6] = np.eye(6)
    FK.base_into(w.ws, w.ix, fx, A, np.zeros(3), True)
    J = np.zeros((6, 13))
    J[:, 6:12] = np.eye(6)
    traj = np.array([0.0, 1.0, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1])
    K.task_into(w.ws, w.ix, J, np.eye(4), traj, 0.0)
    FK.task_given_into(w.ws, w.ix, J, np.eye(4))  # a client's Python reference (facility.compiled.facility)
    # law_into reads Pinocchio's Data by address (facility.compiled.facility._pin_addresses): dummy buffers in
    # its layouts (M and J column-major), the tool on the joint's origin (J's columns as above, oMf = I)
    pin_bufs = (np.asfortranarray(np.eye(13)), np.zeros(13), np.asfortranarray(J), np.asfortranarray(np.eye(3)),
                np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(7))
    for slot, arr in zip((FK.X_PM, FK.X_PNLE, FK.X_PJ, FK.X_POR, FK.X_POT, FK.X_PVL, FK.X_PVA, FK.X_PAL, FK.X_PAA,
                          FK.X_GLIN, FK.X_PG), pin_bufs):
        fx[slot] = arr.ctypes.data
    w.block(FK.F_FPR)[:] = np.eye(3).ravel()
    FK.law_into(w.ws, w.ix, fx, traj, 0.0, False, False)
    warn = np.zeros(8, dtype=np.int32)[::2]
    code = FK.lab_actuate_step_into(w.ws, w.ix, fx, qpos, qvel, ctrl, np.zeros(nv), np.zeros(nv), np.ones(nv),
                                    np.zeros(nv), xpos, xmat, site, np.zeros(7), np.zeros(ncol), warn,
                                    np.ones(4, dtype=np.bool_), 0.0, 0)
    if code != 0:
        raise RuntimeError(f"facility compiled cycle warm-up: expected the dummy row to fail its first bound, got {code}")
    bufs = (qpos, qvel, ctrl, np.zeros(nv), np.zeros(nv), np.ones(nv), np.zeros(nv), xpos, xmat, site)
    for slot, arr in zip((FK.X_AQPOS, FK.X_AQVEL, FK.X_ACTRL, FK.X_ABIAS, FK.X_APASS, FK.X_AQM, FK.X_AAPP,
                          FK.X_AXPOS, FK.X_AXMAT, FK.X_ASITE), bufs):
        fx[slot] = arr.ctypes.data
    fx[FK.X_NQ], fx[FK.X_NU], fx[FK.X_NM], fx[FK.X_NV], fx[FK.X_NBODY], fx[FK.X_NSITE] = 40, 20, nv, nv, 4, 4
    code = FK.lab_finish_into(w.ws, w.ix, fx, np.zeros(ncol), warn, np.ones(4, dtype=np.bool_), 0.0, 0)
    if code != 0:
        raise RuntimeError(f"facility compiled cycle warm-up: lab_finish_into's dummy row passed ({code})")
    from facility.kuka_ik.ik import KUKA_HOME_Q_RAD, IKSettings, KukaKinematics
    from facility.kuka_ik.kernels import pack_kuka

    w.block(FK.F_IKP)[:] = pack_kuka(KukaKinematics(), IKSettings())  # the KUKA's send cycle, from home
    w.block(FK.F_IKWARM)[:] = w.block(FK.F_IKPREV)[:] = KUKA_HOME_Q_RAD
    w.block(FK.F_IKDT)[0] = 0.004
    w.block(FK.F_TAR)[:] = w.block(FK.F_TBR)[:] = np.eye(3).ravel()
    FK.kuka_ik_into(w.ws, w.ix, fx)
    z3, z6 = np.zeros(3), np.zeros(6)
    w.block(FK.F_SCAL)[FK.S_MASS] = 1.0  # the impulse divides by the system mass
    FK.base_wrench_into(w.ws, w.ix, fx, A, z3, z6, z3, z3.copy(), z6.copy(), z6.copy(), True)  # the contact side's base
    # The contact mode's step (mj_step on these dummy arrays would need a real model): typed, not run.
    import numba

    FK.lab_step_into.compile(tuple(numba.typeof(a) for a in (
        w.ws, w.ix, fx, qpos, qvel, ctrl, np.zeros(nv), np.zeros(nv), np.ones(nv), np.zeros(nv), xpos, xmat, site)))


def warm_up_facility_contact() -> None:
    """Compile the facility's contact side's kernels (facility.compiled.facility_contact_kernels; they
    call MuJoCo by address): typed with what ContactSide passes (MjData's 1-D and 2-D C arrays, the
    workspaces, Python ints), not run; probe_in_contact run on the bindings' contact views' two types."""
    import numba

    from facility.compiled import facility_contact_kernels as FCK

    f1, i1, f2, ty = np.zeros(3), np.zeros(3, dtype=np.int64), np.zeros((3, 3)), numba.typeof
    FCK.contact_sense_into.compile((ty(f1), ty(i1), ty(i1), ty(f1), ty(i1)) + (ty(f1),) * 3 + (ty(f2),) * 6)
    FCK.client_command_into.compile((ty(f1), ty(i1), ty(i1), ty(i1), ty(f1), ty(0), ty(f1), ty(f1)))
    FCK.contact_record_into.compile((ty(f1), ty(i1), ty(f1), ty(i1), ty(f1), ty(0), ty(0), ty(0), ty(f1), ty(f1),
                                     ty(f1)))
    geom = np.zeros((2, 80), dtype=np.int32)[:, :2]  # the bindings' contact geom pairs: strided, C for one row
    for g in (geom, geom[:1]):
        FCK.probe_in_contact(g, -1)
    FCK.contact_command_record_into.compile((ty(f1), ty(i1), ty(i1), ty(i1), ty(f1), ty(i1), ty(f1), ty(0), ty(f1)))
    FCK.contact_step_sense_into.compile((ty(f1), ty(i1), ty(i1), ty(f1), ty(i1), ty(i1), ty(f1), ty(i1), ty(f1),
                                         ty(f2), ty(f2), ty(f2)))
    FCK.base_contact_into.compile((ty(f1), ty(i1), ty(i1), ty(f1), ty(i1), ty(f2)) + (ty(f1),) * 4
                                  + (ty(f2), ty(f2), ty(f1), ty(True)))
    # The client KUKA's IK, called by its address from client_command_into: compiled here for the types
    # kuka_workspace.bind_client_kuka passes (the workspace's views), not by the readable warm-up
    # (facility.kuka_ik.kernels.warm_up leaves it to the compiled cycle, cold start).
    from facility.kuka_ik.kernels import rig_command_into

    rig_command_into.compile((ty(f1), ty(f2), ty(f1), ty(f1), ty(f1), ty(0.0), ty(f1), ty(f1)))


def warm_up_contact() -> None:
    """Compile the contact stages' kernels (facility.compiled.contact_kernels) for the types the cycle
    passes: MjData's 2-D rows, the ctypes functions, and the bindings' contact views, C-typed for one
    contact and strided for more (numba types a one-row view as contiguous)."""
    from facility.compiled import contact_kernels as CK
    from facility.compiled import kernels as K
    from facility.compiled.layout import Workspace
    from facility.compiled.mjc import (mj_contact_force_fn, mj_forward_fn, mj_object_velocity_fn, mj_step_fn,
                                       mju_quat2mat_fn)

    ncol = 80
    w = Workspace(7, ncol, np.zeros((0, 4), dtype=np.int64))
    for slot in (K.I_QQ, K.I_QV, K.I_ACT, K.I_TQ, K.I_TV):
        w.set_addresses(slot, np.arange(7))
    w.block(K.B_BQUAT)[0] = 1.0
    w.block(K.B_LO)[0] = 1.0  # the dummy row fails its first bound: nothing is stepped
    w.block(K.B_HI)[:] = np.inf
    w.block(K.B_LIM)[:] = 1.0
    cws, cix = np.zeros(CK.CW_SIZE), np.zeros(CK.CX_SIZE, dtype=np.int64)
    cix[CK.CX_COL0], cix[CK.CX_PROBE], cix[CK.CX_HANDLE] = 55, -1, -1
    qpos, qvel, ctrl = np.zeros(28), np.zeros(26), np.zeros(7)
    qpos[3] = qpos[24] = 1.0
    rows = np.zeros((3, 3)), np.zeros((3, 9)), np.zeros((3, 6))  # (n, 3), (n, 9), (n, 6) rows of MjData
    xpos, xmat, xfrc = rows
    xmat[:, 0] = xmat[:, 4] = xmat[:, 8] = 1.0
    site_xpos, site_xmat = xpos.copy(), xmat.copy()
    time_v = np.zeros(1)
    from facility.compiled.cfunc import address_of

    q2m_addr = address_of(mju_quat2mat_fn())
    objvel, fwd = address_of(mj_object_velocity_fn()), address_of(mj_forward_fn())
    cfn = np.array([fwd, objvel, q2m_addr], dtype=np.int64)
    warn = np.zeros(8, dtype=np.int32)[::2]
    code = CK.contact_step_into(w.ws, w.ix, cws, cix, qpos, qvel, ctrl, np.zeros(ncol), warn,
                                np.ones(4, dtype=np.bool_), 0.0, address_of(mj_step_fn()), q2m_addr, 0, 0, xfrc, xpos, xmat, xpos.copy(),
                                site_xpos, site_xmat, time_v, cfn)
    if code != 0:
        raise RuntimeError(f"contact cycle warm-up: expected the dummy row to fail its first bound, got {code}")
    CK.client_sense_into(cws, cix, qpos, qvel, xpos, xmat, xpos.copy(), site_xpos, site_xmat, time_v, 0, 0, objvel,
                         q2m_addr)  # only its quat2mat is called, on the dummy qpos
    cf = address_of(mj_contact_force_fn())
    for n in (1, 2):  # one contact: C-typed views; more: strided (the probe's pair is filtered out by ids here)
        con = np.zeros((n, 40))
        geom = np.full((n, 2), -7, dtype=np.int32)
        CK.contacts_into(cws, cix, geom[:, 0], geom[:, 1], con[:, 0:3], con[:, 3:12], site_xpos, site_xmat, 0, 0, cf)
    J = np.zeros((6, 13))
    J[:, 6:12] = np.eye(6)
    traj = np.array([0.0, 1.0, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1])
    cix[CK.CX_HANDLE] = 0
    CK.task_relative_into(w.ws, w.ix, cws, cix, J, np.eye(4), traj, 0.0, site_xpos, site_xmat)
    cws[CK.CW_HROT:CK.CW_HROT + 9] = np.eye(3).ravel()
    for mode in (CK.HOLD_SATELLITE, CK.HOLD_INERTIAL):  # the hold at capture after its latch (one specialization)
        cix[CK.CX_HOLD] = mode
        CK.task_held_into(w.ws, w.ix, cws, cix, J, np.eye(4))
    from facility.compiled import reference_pass as RP

    RP.contact_pass.compile(_pass_types(True))  # compiled, not run (it calls the kernels above by address)
