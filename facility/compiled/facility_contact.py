"""The facility cycle's contact side: the readable stages a compiled contact run calls.

With a client (its KUKA, flange F/T sensor, virtual client, gripper, port), a wrist F/T
sensor (``arm.tool``), wrench feedback or a bumper, the compiled facility cycle
(facility.compiled.facility) keeps its compiled passes for the servicer (its LWR, KUKA
command interface and servo, the law, the row's first columns, the supervisor's check,
friction and mj_step) and calls the readable objects' own methods for the rest, in the
readable plant's order (facility.plants.facility.FacilityPlant):

* after the step's compiled sensing: the wrist F/T reading (and its inertial wrench for
  the base), the client side's sensing, the bumper's sample (``FacilityPlant.sense``'s tail);
* the virtual base: sample 0 is ``FacilityPlant.base_state`` itself; later samples are the
  integrator's step compiled (``facility_kernels.base_wrench_into``: the wrench impulse, the
  momentum form's advance, on the integrator's arrays bound to the workspace, so the readable
  objects and the compiled pass share them) with its Python tail (the tool lever's Pinocchio
  call), then the rest of ``base_state`` as readable calls (the two-body port's points, the
  virtual client's advance, the port's reaction impulse);
* after the servicer's IK: the client KUKA's command and the energy rule
  (``FacilityPlant.command``'s tail; a SafetyStop there is recorded as the readable loop's);
* the row's columns after the facility's 35 (``FacilityPlant.record_extra``'s tail), written
  before the compiled check reads the row;
* before the compiled step: the bumper's wrench (``FacilityPlant.step``'s head).

What these stages cost stays Python's (docs/architecture.md, the facility's compiled cycle);
what is compiled is every other stage of the cycle. The trace is the readable one bit for bit
(tests/test_compiled_facility_contact.py).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pinocchio as pin

from facility.client_robot.rig import CLIENT_FACILITY_CHANNELS
from facility.compiled import facility_kernels as FK
from facility.compiled import kernels as K
from facility.errors import SafetyStop
from facility.tool.ft_sensor import FT_CHANNELS

__all__ = ["ContactSide", "contact_why_not", "N_BASE_EXTRA"]

N_BASE_EXTRA = 35  # FacilityPlant.extra_channels without tool, client, bumper, port


def contact_why_not(plant) -> str | None:
    """Why a facility run with a contact side cannot take the compiled cycle, or None."""
    if plant.faults is not None:
        return "faults have no compiled form on the facility yet"
    if plant._passive_integrator:
        return "the client's passive integrator (beta columns) has no compiled form on the facility yet"
    return None


def has_contact_side(plant) -> bool:
    return (plant.client is not None or plant.ft is not None or plant.bumper is not None
            or plant.wrench_feedback or plant._port is not None)


class ContactSide:
    """The readable contact stages of one compiled facility run (``cycle``: its FacilityCycle)."""

    def __init__(self, plant, cycle) -> None:
        self.plant, self.cycle = plant, cycle
        b = cycle.w.block
        self._meas = SimpleNamespace(q_rad=b(K.B_Q), qd_radps=b(K.B_QD))  # what base_state reads
        self._pos, self._quat, self._lin, self._ang = b(K.B_BPOS), b(K.B_BQUAT), b(K.B_BLIN), b(K.B_BANG)
        self._sc = b(FK.F_SCAL)
        self._ws, self._ix, self._fx = cycle.w.ws, cycle.w.ix, cycle.fx
        self._com0 = plant.integrator.data.com[0]  # a view Pinocchio's computeCentroidalMap rewrites in place
        self._zeros6 = np.zeros(6)
        c = cycle.fx_c0 + N_BASE_EXTRA
        self._slices = []  # (kind, start, stop) of record_extra's tail in the row
        for kind, size in (("ft", len(FT_CHANNELS) if plant.ft is not None else 0),
                           ("client", len(CLIENT_FACILITY_CHANNELS) if plant.client is not None else 0),
                           ("bumper", 7 if plant.bumper is not None else 0),
                           ("port", 4 if plant._port is not None else 0)):
            if size:
                self._slices.append((kind, c, c + size))
                c += size

    def sense_tail(self) -> None:
        """FacilityPlant.sense after the LWR, KUKA and pose chain (the compiled pass's)."""
        p = self.plant
        m, d = p.model, p.data
        if p.ft is not None:
            p.ft.read(m, d, p._ft_faults, p._R_il if p._wrench_i is not None else None, p._wrench_i)
        if p.client is not None:
            p.client.sense(m, d)
        if p.bumper is not None:
            p.bumper.sample(m, d)

    def bind(self) -> None:
        """At the run's start (after the workspace is loaded): the integrator's state into the
        workspace, and the integrator's arrays rebound to those views, so its readable methods
        (sample 0, apply_impulse, the controlled stop) and the compiled step share one state."""
        integ, b = self.plant.integrator, self.cycle.w.block
        st = integ.state
        for name, blk in (("base_pos_m", K.B_BPOS), ("base_quat_wxyz", K.B_BQUAT), ("base_lin_vel_mps", K.B_BLIN),
                          ("base_ang_vel_radps", K.B_BANG)):
            view = b(blk)
            view[:] = getattr(st, name)
            setattr(st, name, view)
        for name, blk in (("_h", FK.F_H), ("_com_i", FK.F_COMI), ("_com_b", FK.F_COMB), ("_vb", FK.F_VB),
                          ("_vb_prev", FK.F_VBP), ("_quat_prev", FK.F_QUATP), ("_q_pin", FK.F_IQPIN)):
            view = b(blk)
            view[:] = getattr(integ, name)
            setattr(integ, name, view)
        self._sc[FK.S_HASH] = float(integ._has_momentum)

    def base_state(self, t_s: float) -> None:
        """FacilityPlant.base_state on the compiled sensing, its integrator step compiled after
        sample 0 (the state is the workspace's: ``bind``)."""
        p = self.plant
        integ = p.integrator
        if integ._k == 0:
            p.base_state(self._meas, t_s)
            self._sc[FK.S_HASH] = float(integ._has_momentum)
            return
        # VirtualBaseIntegrator.step, k > 0, momentum form
        q, qd = self._meas.q_rad, self._meas.qd_radps
        A = pin.computeCentroidalMap(integ.model, integ.data, integ._q_pin)  # _q_pin[7:] = q: the sensing's
        w = p._wrench_i
        on = w is not None
        integ._wrench_step = on
        FK.base_wrench_into(self._ws, self._ix, self._fx, A, self._com0, w if on else self._zeros6,
                            integ._lever_b, integ._tool_b, integ._J, integ._Fb, on)
        integ._has_momentum = self._sc[FK.S_HASH] != 0.0
        st = integ.state
        st.q_rad[:] = q
        st.qd_radps[:] = qd
        integ._q_prev[:] = q
        integ._qd_prev[:] = qd
        if on:
            integ._tool_lever(q)
        integ._k += 1
        p._state = st
        # the rest of FacilityPlant.base_state
        if p._pc_react:
            p._pair_points()
        if p.client is not None:
            p.client.advance(p.model, p.data)
        if p._pc_react:
            j = p._port.reaction_impulse(integ._com_i)
            if j is not None:
                integ.apply_impulse(j)
                self._sc[FK.S_HASH] = float(integ._has_momentum)

    def command(self, k: int) -> None:
        """FacilityPlant.command after the servicer's KUKA: the client KUKA, the energy rule.
        A SafetyStop is the cycle's ``refused`` (the servicer's servo still runs, as readable)."""
        p = self.plant
        try:
            if p.client is not None:
                p.client.command(k, p.data)
            if p._port is not None and p._port.max_emulation_energy_J is not None and p._energy_rule_armed:
                p._energy_rule(k)
        except SafetyStop as exc:
            self.cycle.refused = exc

    def record_tail(self, row) -> None:
        """FacilityPlant.record_extra after its first 35 columns."""
        p = self.plant
        for kind, a, b in self._slices:
            if kind == "ft":
                p.ft.record(row[a:b])
            elif kind == "client":
                p.client.record(row[a:b])
            elif kind == "bumper":
                p.bumper.record(row[a:b], p._R_il, p._p_il)
            else:
                p._port.record(row[a:b])

    def before_step(self) -> None:
        """FacilityPlant.step's head: the bumper's wrench on the mockup, held over this step."""
        if self.plant.bumper is not None:
            self.plant.bumper.apply(self.plant.data)
