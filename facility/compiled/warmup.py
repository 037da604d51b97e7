"""Compile the compiled cycle's kernels before a run's clock starts (facility/warmup.py calls it).

Each kernel is called once with the argument types the run passes (MjData's 1-D arrays,
MuJoCo's strided int32 warning counters, the ctypes functions of facility.compiled.mjc),
on a dummy workspace whose first trace column breaks its bound, so the pass returns
before it would step a model.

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

__all__ = ["warm_up", "dispatchers", "takes_compiled_cycle", "prepare", "warmed", "ensure_warm"]

_STATE = {"warmed": False}
_LOCK_STALE_S = 900.0  # a background compile takes ~10-30 s on 2 shared cores; older locks are abandoned ones


def takes_compiled_cycle(scn) -> bool:
    """Whether ``scn``'s stages all have a compiled form (facility.compiled.reference's test, on the scenario)."""
    return (scn.plant == "reference" and not scn.faults and scn.arm.friction.model != "stribeck"
            and scn.controller.type in ("jacobian_transpose", "feedback_linearization"))


def uses_contact_stages(scn) -> bool:
    """Whether ``scn``'s compiled cycle has the contact stages (facility.compiled.contact): a client,
    arm.tool or a target-relative reference."""
    return (getattr(scn, "client", None) is not None or scn.arm.tool is not None
            or getattr(scn.trajectory, "relative_to", None) is not None)


def dispatchers(contact: bool = False) -> list:
    from facility.compiled import kernels as K

    out = [K.sense_into, K.task_into, K.actuate_step_into, K.sample_into]
    if contact:
        from facility.compiled import contact_kernels as CK

        out += [CK.contact_step_into, CK.client_sense_into, CK.contacts_into, CK.task_relative_into]
    return out


def warmed(contact: bool = False) -> bool:
    """Whether this process has the compiled cycle's kernels loaded (the cycle may be taken); ``contact``:
    the contact stages' too."""
    return _STATE["warmed"] and (not contact or _STATE.get("contact", False))


def _lock_path() -> Path:
    from facility.compiled import kernels as K

    try:
        folder = Path(K.sense_into._cache._cache_path)
    except AttributeError:  # numba's internals moved: beside the sources
        folder = Path(K.__file__).parent / "__pycache__"
    return folder / "facility_compiled_warmup.lock"


def _cache_missing(contact: bool = False) -> bool:
    from facility.warmup import _cache_missing as missing

    return missing(dispatchers(contact))


def prepare(scn) -> None:
    """Before a run of ``scn`` that would take the compiled cycle: load its kernels if they
    are cached (fast), else leave the run on the readable stages and compile them in the background."""
    contact = uses_contact_stages(scn)
    if warmed(contact):
        return
    if not _cache_missing(contact):
        ensure_warm(contact)
        return
    _compile_in_background(contact)


def ensure_warm(contact: bool = False) -> None:
    """Compile (or load) the kernels in this process; ``contact``: the contact stages' too (only the
    runs that have them pay for them)."""
    if not _STATE["warmed"]:
        warm_up(False, "jacobian_transpose")  # one specialization serves every law and joint kind (ix flags)
        _STATE["warmed"] = True
    if contact and not _STATE.get("contact", False):
        warm_up_contact()
        _STATE["contact"] = True


def _compile_in_background(contact: bool = False) -> None:
    lock = _lock_path()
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
            f"try:\n    ensure_warm({bool(contact)!r})\nfinally:\n    os.unlink({str(lock)!r})\n")
    try:
        subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True, env=dict(os.environ))
    except OSError:
        lock.unlink(missing_ok=True)


def warm_up(flexible: bool, law: str) -> None:
    """Compile the compiled cycle's own kernels (and what they call); the law and the reduction
    are the readable ones, warmed by facility.kernels.warm_up."""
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
