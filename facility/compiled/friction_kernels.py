"""The Stribeck friction (facility.friction.StribeckFriction.apply) as one compiled call by table.

The reference plant's compiled cycle (facility.compiled.kernels.actuate_step_into) applies
the LWR's Stribeck friction right before mj_step, as the readable ``BasePlant.step`` does,
with the readable kernel itself (facility.friction._friction_into: the discrete-time stick
and the Stribeck slip, the same function the facility's compiled cycle calls). Everything
it needs is reached through one int64 table whose address the cycle keeps in its ``ix``
(kernels.I_FRIC; 0: no friction), so the free-motion cycle's kernels take no argument more:

* MjData's arrays (qvel, ctrl, qfrc_passive, qfrc_bias, M, qfrc_applied) by their addresses
  (the arena of one MjData does not move while it lives; the cycle holds the MjData);
* the friction's own arrays (dofs, actuators, diagonal addresses; gear, M^-1 diagonal,
  F_c, F_s, v_s, and for rigid joints mj_solveM's x and unit rows) by theirs, held by
  ``FrictionTable``;
* mj_forward (fresh data) and mj_solveM (rigid joints: the rows of M^-1) by address.

The numbers and their order are StribeckFriction.apply's, so the trace stays the readable
one bit for bit (tests/test_compiled_cycle.py, paper_sim_jt with Stribeck friction, rigid
and flexible joints).
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import carray, njit, types
from numba.extending import intrinsic

from facility.compiled.cfunc import call_void
from facility.friction import _friction_into

__all__ = ["FrictionTable", "friction_apply", "T_SIZE"]

# table slots: counts and flags, C addresses (mjModel*, mjData*, mj_forward, mj_solveM), MjData arrays'
# addresses, the friction's own arrays' addresses
(T_NF, T_NV, T_NM, T_NU, T_DIAG, T_MADDR, T_DADDR, T_FORWARD, T_SOLVEM,
 T_QVEL, T_CTRL, T_PASSIVE, T_BIAS, T_M, T_APPLIED,
 T_DOFS, T_ACT, T_MADR, T_GEAR, T_MINV, T_FC, T_FS, T_FVS, T_X, T_UNIT, T_DT, T_SIZE) = range(27)


@intrinsic
def _f64_ptr(typingctx, addr):
    """The int64 ``addr`` as a float64* (for numba.carray)."""
    if not isinstance(addr, types.Integer):
        return None
    sig = types.CPointer(types.float64)(addr)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], ir.DoubleType().as_pointer())

    return sig, codegen


@intrinsic
def _i64_ptr(typingctx, addr):
    """The int64 ``addr`` as an int64* (for numba.carray)."""
    if not isinstance(addr, types.Integer):
        return None
    sig = types.CPointer(types.int64)(addr)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], ir.IntType(64).as_pointer())

    return sig, codegen


@njit(cache=True)
def friction_apply(table_addr):
    """StribeckFriction.apply through the table at ``table_addr`` (FrictionTable.address)."""
    t = carray(_i64_ptr(table_addr), (T_SIZE,))
    nf, nv = t[T_NF], t[T_NV]
    qvel = carray(_f64_ptr(t[T_QVEL]), (nv,))
    ctrl = carray(_f64_ptr(t[T_CTRL]), (t[T_NU],))
    qM = carray(_f64_ptr(t[T_M]), (t[T_NM],))
    madr = carray(_i64_ptr(t[T_MADR]), (nf,))
    dofs = carray(_i64_ptr(t[T_DOFS]), (nf,))
    minv = carray(_f64_ptr(t[T_MINV]), (nf,))
    if qM[madr[0]] <= 0.0:
        call_void(t[T_FORWARD], t[T_MADDR], t[T_DADDR])  # fresh data: no mass matrix computed yet
    diag = t[T_DIAG] != 0
    if not diag:  # rigid joints: the rows of M^-1 for the dofs (mj_solveM on unit rows)
        call_void(t[T_SOLVEM], t[T_MADDR], t[T_DADDR], t[T_X], t[T_UNIT], np.int32(nf))  # mj_solveM: n a C int
        x = carray(_f64_ptr(t[T_X]), (nf * nv,))
        for i in range(nf):
            minv[i] = x[i * nv + dofs[i]]
    dt = carray(_f64_ptr(t[T_DT]), (1,))
    _friction_into(qvel, ctrl, carray(_f64_ptr(t[T_PASSIVE]), (nv,)), carray(_f64_ptr(t[T_BIAS]), (nv,)), qM, madr,
                   diag, dofs, carray(_i64_ptr(t[T_ACT]), (nf,)), carray(_f64_ptr(t[T_GEAR]), (nf,)), minv,
                   carray(_f64_ptr(t[T_FC]), (nf,)), carray(_f64_ptr(t[T_FS]), (nf,)),
                   carray(_f64_ptr(t[T_FVS]), (nf,)), dt[0], carray(_f64_ptr(t[T_APPLIED]), (nv,)))


class FrictionTable:
    """The table ``friction_apply`` reads for one StribeckFriction on one MjData (it keeps both alive).

    Args:
        friction: the plant's facility.friction.StribeckFriction (its parameters, copied).
        model, data: the plant's MjModel and MjData (the friction acts on ``data``).
    """

    def __init__(self, friction, model, data) -> None:
        from facility.compiled.cfunc import address_of
        from facility.compiled.mjc import mj_forward_fn, mj_solvem_fn

        fr = friction
        self.model, self.data = model, data
        nf, nv = int(fr.dofs.size), int(model.nv)
        c = np.ascontiguousarray
        self._i = {"dofs": c(fr.dofs, dtype=np.int64), "act": c(fr.act, dtype=np.int64),
                   "madr": c(fr._madr, dtype=np.int64)}
        self._f = {"gear": c(fr.gear, dtype=float), "minv": c(fr._minv, dtype=float).copy(),
                   "fc": c(fr.fc, dtype=float), "fs": c(fr.fs, dtype=float), "vs": c(fr.vs, dtype=float),
                   "x": np.zeros(nf * nv), "unit": c(fr._unit, dtype=float).ravel().copy(),
                   "dt": np.array([fr.dt_s])}
        for name, arr in (("qvel", data.qvel), ("ctrl", data.ctrl), ("qfrc_passive", data.qfrc_passive),
                          ("qfrc_bias", data.qfrc_bias), ("M", data.M), ("qfrc_applied", data.qfrc_applied)):
            if arr.dtype != np.float64 or not arr.flags.c_contiguous:
                raise ValueError(f"MjData.{name} is not a C-contiguous float64 array in this MuJoCo build")
        t = np.zeros(T_SIZE, dtype=np.int64)
        t[T_NF], t[T_NV], t[T_NM], t[T_NU], t[T_DIAG] = nf, nv, data.M.size, data.ctrl.size, int(fr._decoupled)
        t[T_MADDR], t[T_DADDR] = model._address, data._address
        t[T_FORWARD], t[T_SOLVEM] = address_of(mj_forward_fn()), address_of(mj_solvem_fn())
        for slot, arr in ((T_QVEL, data.qvel), (T_CTRL, data.ctrl), (T_PASSIVE, data.qfrc_passive),
                          (T_BIAS, data.qfrc_bias), (T_M, data.M), (T_APPLIED, data.qfrc_applied),
                          (T_DOFS, self._i["dofs"]), (T_ACT, self._i["act"]), (T_MADR, self._i["madr"]),
                          (T_GEAR, self._f["gear"]), (T_MINV, self._f["minv"]), (T_FC, self._f["fc"]),
                          (T_FS, self._f["fs"]), (T_FVS, self._f["vs"]), (T_X, self._f["x"]),
                          (T_UNIT, self._f["unit"]), (T_DT, self._f["dt"])):
            t[slot] = arr.ctypes.data
        self.table = t

    @property
    def address(self) -> int:
        """The table's address (what the cycle keeps in ix[kernels.I_FRIC])."""
        return int(self.table.ctypes.data)
