"""Compile the compiled cycle's kernels before a run's clock starts (facility/warmup.py calls it).

Each kernel is called once with the argument types the run passes (MjData's 1-D arrays,
Pinocchio's Fortran-ordered mass matrix, MuJoCo's strided int32 warning counters, the
ctypes functions of facility.compiled.mjc), on a dummy workspace whose first trace
column breaks its bound, so the pass returns before it would step a model.
"""

from __future__ import annotations

import numpy as np

__all__ = ["warm_up", "dispatchers", "takes_compiled_cycle"]


def takes_compiled_cycle(scn) -> bool:
    """Whether ``scn``'s stages all have a compiled form (facility.compiled.reference's test, on the scenario)."""
    return (scn.plant == "reference" and getattr(scn, "client", None) is None and scn.arm.tool is None
            and not scn.faults and scn.arm.friction.model != "stribeck"
            and scn.controller.type in ("jacobian_transpose", "feedback_linearization")
            and getattr(scn.trajectory, "relative_to", None) is None)


def dispatchers() -> list:
    from facility.compiled import kernels as K

    return [K.sense_into, K.cycle_into, K.sample_into]


def warm_up(flexible: bool, law: str) -> None:
    """Compile sense_into and cycle_into (and what they call) for a run of ``law``."""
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
    M = np.asfortranarray(np.eye(13))
    J = np.zeros((6, 13))
    J[:, 6:12] = np.eye(6)  # J* of rank 6 on the identity inertia
    traj = np.array([0.0, 1.0, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1])
    warn = np.zeros(8, dtype=np.int32)[::2]
    q2m = mju_quat2mat_fn()
    K.sense_into(w.ws, w.ix, qpos, qvel, ctrl, q2m)
    code = K.cycle_into(w.ws, w.ix, qpos, qvel, ctrl, M, np.zeros(13), J, np.eye(4), np.zeros(6), np.zeros(ncol),
                        traj, warn, np.ones(4, dtype=np.bool_), 0.0, mj_step_fn(), q2m, 0, 0)
    if code != 0:
        raise RuntimeError(f"compiled cycle warm-up: expected the dummy row to fail its first bound, got {code}")
