"""The facility cycle's contact side: the readable stages a compiled contact run calls.

With a client (its KUKA, flange F/T sensor, virtual client, gripper, port), a wrist F/T
sensor (``arm.tool``), wrench feedback or a bumper, the compiled facility cycle
(facility.compiled.facility) keeps its compiled passes for the servicer (its LWR, KUKA
command interface and servo, the law, the row's first columns, the supervisor's check,
friction and mj_step) and calls the readable objects' own methods for the rest, in the
readable plant's order (facility.plants.facility.FacilityPlant):

* after the step's compiled sensing: the wrist F/T reading (and its inertial wrench for
  the base), the client side's sensing, the bumper's sample (``FacilityPlant.sense``'s tail);
* the virtual base: ``FacilityPlant.base_state`` itself (the integrator with the wrench
  impulse, the two-body port's points, the virtual client's advance, the reaction impulse),
  its state copied into the workspace;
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

from facility.client_robot.rig import CLIENT_FACILITY_CHANNELS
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

    def base_state(self, t_s: float) -> None:
        """FacilityPlant.base_state on the compiled sensing; the state into the workspace."""
        st = self.plant.base_state(self._meas, t_s)
        self._pos[:], self._quat[:] = st.base_pos_m, st.base_quat_wxyz
        self._lin[:], self._ang[:] = st.base_lin_vel_mps, st.base_ang_vel_radps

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
