"""A KukaRig's servo and command interface in a facility workspace's KUKA blocks (facility_kernels' F_K*, F_S*,
F_C* blocks and X_* slots), and back: how the client KUKA gets its second set of blocks, on which the
servicer's own command-interface kernels run (facility.compiled.facility_contact_kernels.client_command_into).
FacilityCycle._load / sync call the same two functions for the servicer's KUKA (and add its IK blocks)."""

from __future__ import annotations

import numpy as np

from facility.compiled import facility_kernels as FK
from facility.compiled.layout import Workspace

__all__ = ["load_kuka", "sync_kuka", "bind_client_kuka"]


def load_kuka(w: Workspace, fx: np.ndarray, kuka) -> None:
    """A KukaRig's addresses, servo and command interface (no faults) into a facility workspace's
    KUKA blocks and ``fx`` slots (facility.compiled.facility_kernels: F_K*, F_S*, F_C*, X_*): the
    servicer's KUKA in FacilityCycle._load, the client KUKA's in its second set of blocks."""
    cmd, b = kuka.cmd, w.block
    if any(cmd._queue_lost):
        raise RuntimeError("the compiled command interface has no lost packets (faults keep the readable stages)")
    o = FK.X_TABLES
    for slot, adr in ((FK.X_KQ, kuka.q_adr), (FK.X_KV, kuka.v_adr), (FK.X_KACT, kuka.act)):
        fx[slot] = o
        fx[o:o + 6] = _indices(adr, 6)
        o += 6
    fx[FK.X_FSITE] = kuka.flange_site
    fx[FK.X_PERIOD], fx[FK.X_DELAYC], fx[FK.X_INTERP] = cmd.period, cmd.delay_cycles, int(cmd.interpolate)
    fx[FK.X_CAP], fx[FK.X_HEAD], fx[FK.X_COUNT] = cmd._cap, cmd._head, cmd._count
    fx[FK.X_HASLAST] = int(cmd._t_last is not None)
    fx[FK.X_TLAST] = 0 if cmd._t_last is None else cmd._t_last
    fx[FK.X_QT] = o
    fx[o:o + cmd._cap] = cmd._queue_t
    fx[FK.X_PENDING] = fx[FK.X_REFUSED] = 0
    b(FK.F_CQ)[:] = cmd._queue_q.ravel()
    for blk, arr in ((FK.F_CPREV, cmd._prev), (FK.F_CLAST, cmd._last), (FK.F_CDELTA, cmd._delta),
                     (FK.F_CRAMP, cmd._ramp_vel), (FK.F_COUT, cmd._out), (FK.F_CVEL, cmd._vel),
                     (FK.F_KQC, kuka.q_cmd), (FK.F_SKP, kuka.kp), (FK.F_SKD, kuka.kd), (FK.F_SKI, kuka.ki),
                     (FK.F_SINT, kuka._integral), (FK.F_SLIM, kuka.tau_limit), (FK.F_STAU, kuka.tau)):
        b(blk)[:] = arr
    sc = b(FK.F_SCAL)
    sc[FK.S_KDT], sc[FK.S_INVRAMP] = kuka.dt_s, cmd._inv_ramp_s


def sync_kuka(w: Workspace, fx: np.ndarray, kuka, k: int) -> None:
    """``load_kuka`` backwards: the command interface's state (after cycle k - 1) into the readable
    KukaCommandInterface (its q, qd, q_cmd, flange, tau and integral are views of ``w``: ContactSide.bind)."""
    cmd, b = kuka.cmd, w.block
    cmd._queue_q[...] = b(FK.F_CQ).reshape(cmd._queue_q.shape)
    cmd._queue_t[:] = [int(x) for x in fx[fx[FK.X_QT]:fx[FK.X_QT] + cmd._cap]]
    cmd._head, cmd._count = int(fx[FK.X_HEAD]), int(fx[FK.X_COUNT])
    cmd._t_last = int(fx[FK.X_TLAST]) if fx[FK.X_HASLAST] else None
    for blk, arr in ((FK.F_CPREV, cmd._prev), (FK.F_CLAST, cmd._last), (FK.F_CDELTA, cmd._delta),
                     (FK.F_CRAMP, cmd._ramp_vel), (FK.F_COUT, cmd._out), (FK.F_CVEL, cmd._vel)):
        arr[:] = b(blk)
    cmd._k_now = max(cmd._k_now, k - 1)


def bind_client_kuka(w: Workspace, fx: np.ndarray, kuka, A, B) -> int:
    """The client KUKA for facility.compiled.facility_contact_kernels.client_command_into: ``load_kuka``, its
    state, IK warm start, last command and stats rebound to views of ``w`` (the readable KukaRig's methods read
    the compiled state), its flange target's fixed ends A = T_base2_lab T_lab_inertial (Pinocchio's product,
    the readable chain's first) and B = T_client_flange (pin.SE3), the IK's P and speed-check interval
    (KukaRig.solve_command's). Returns the machine code's address of the IK (kuka_ik.kernels.rig_command_into,
    cfunc.jitted_address) for the argument types the kernel passes."""
    from facility.compiled.cfunc import jitted_address
    from facility.kuka_ik.kernels import rig_command_into

    load_kuka(w, fx, kuka)
    b = w.block
    for obj, name, blk in ((kuka, "q", FK.F_KQ), (kuka, "qd", FK.F_KQD), (kuka, "q_cmd", FK.F_KQC),
                           (kuka, "flange_pos", FK.F_FLANGE), (kuka, "tau", FK.F_STAU), (kuka, "_integral", FK.F_SINT),
                           (kuka, "_q_warm", FK.F_IKWARM), (kuka, "_q_prev_cmd", FK.F_IKPREV),
                           (kuka.ik, "_stats", FK.F_IKSTAT)):
        view = b(blk)
        view[:] = getattr(obj, name)
        setattr(obj, name, view)
    b(FK.F_TAR)[:], b(FK.F_TAP)[:] = A.rotation.ravel(), A.translation
    b(FK.F_TBR)[:], b(FK.F_TBP)[:] = B.rotation.ravel(), B.translation
    b(FK.F_IKP)[:] = kuka.ik.P
    b(FK.F_IKDT)[0] = kuka.cmd.period_cycles * kuka.dt_s
    return jitted_address(rig_command_into, (b(FK.F_IKP), np.empty((3, 3)), np.empty(3), b(FK.F_IKWARM),
                                             b(FK.F_IKPREV), float(b(FK.F_IKDT)[0]), b(FK.F_PEND), b(FK.F_IKSTAT)),
                          returns="int64")


def _indices(adr, size: int) -> np.ndarray:
    if isinstance(adr, slice):
        adr = np.arange(adr.start, adr.stop, adr.step or 1)
    adr = np.asarray(adr, dtype=np.int64)
    if adr.shape != (size,):
        raise ValueError(f"expected {size} addresses, got {adr.shape}")
    return adr
