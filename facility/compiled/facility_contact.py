"""The facility cycle's contact side: its kernels' set-up and the readable calls left for events.

With a client (its KUKA, flange F/T sensor, virtual client, gripper, port), a wrist F/T
sensor (``arm.tool``), wrench feedback or a bumper, the compiled facility cycle
(facility.compiled.facility) keeps its compiled passes for the servicer and calls
``ContactSide``'s stages, in the readable plant's order (facility.plants.facility.FacilityPlant),
which run facility.compiled.facility_contact_kernels:

* ``base_state``: sample 0 is ``FacilityPlant.base_state`` itself; later samples Pinocchio's
  centroidal map and the tool frame's placement (the integrator's tool lever), then one kernel,
  ``base_contact_into`` (the integrator's step: ``facility_kernels.base_wrench_into`` by address;
  the tool lever; the state's joints; the two-body port's points, the virtual client's advance
  with the port's step, the open gripper's condition; Pinocchio's (q, v) of the state); readable
  on their cycle only: a port's first step or a port without the pair, the reaction impulse,
  ``Gripper.close``;
* ``command_record`` after the servicer's IK: ``contact_command_record_into`` (the client KUKA:
  at its period the flange target and the compiled IK, then the servicer's command-interface
  kernels on a second facility workspace, ``load_kuka``; then the F/T, client and port columns);
  a refusal is the readable KukaRig.raise_for's SafetyStop; the readable energy rule (a
  SafetyStop there is the readable loop's) and the bumper's record;
* ``step_sense`` for a row that passed: the bumper's wrench (readable), ``contact_step_sense_into``
  (``facility_kernels.lab_step_into`` by address: friction, mj_step, the servicer's sensing; then
  ``contact_sense_into``: both F/T sensors, the client KUKA's encoders and flange, the mockup's
  pose), the wrist's ``in_contact`` (only when MuJoCo has contacts), the bumper's readable sample
  (``sense_tail`` is the same sensing after the run's first, readable-loaded state).

``bind`` (the run's start) rebinds the readable objects' arrays to views of the contact side's
workspace ``cw`` and the second KUKA workspace, so their own methods (the controlled stop, the
summary) read the compiled state; ``sync`` returns the rest. The trace is the readable one bit
for bit (tests/test_compiled_facility_contact.py).
"""

from __future__ import annotations

from types import SimpleNamespace

import mujoco
import numpy as np
import pinocchio as pin

from facility.client_robot.rig import CLIENT_FACILITY_CHANNELS
from facility.compiled import facility_contact_kernels as CK
from facility.compiled import facility_kernels as FK
from facility.compiled import kernels as K
from facility.compiled.cfunc import address_of, jitted_address
from facility.compiled.kuka_workspace import bind_client_kuka, sync_kuka
from facility.compiled.layout import Workspace, facility_sizes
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
    from facility.compiled.reference import _replaced

    parts = [] if plant.ft is None else [(plant.ft, ("read", "record"))]
    c = plant.client
    if c is not None:  # what the contact kernels do in the readable objects' place
        kuka = c.kuka
        parts += [(c, ("sense", "advance", "command", "record", "flange_target_of", "_flange_target_of", "_target")),
                  (c.virtual, ("step",)),
                  (c.ft, ("read", "record")), (kuka, ("command", "solve_command", "read", "_servo")),
                  (kuka.cmd, ("push", "current")), (kuka.ik, ("solve",)), (kuka.kin, ("check_velocity",)),
                  (kuka.kin.limits, ("check_velocity", "check_position"))]
    if plant._port is not None:
        parts.append((plant._port, ("step_pair", "step", "record")))
    for obj, names in parts:
        name = _replaced(obj, names)
        if name is not None:
            return f"{type(obj).__name__}.{name} is not its own (patched or overridden): the readable stages run it"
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
        self._A_unused = np.zeros((6, plant.integrator.model.nv))  # base_into's map when it only loads (q, v)
        c = cycle.fx_c0 + N_BASE_EXTRA
        self._cols = {"ft": -1, "client": -1, "bumper": -1, "port": -1}  # record_extra's tail: where each starts
        for kind, size in (("ft", len(FT_CHANNELS) if plant.ft is not None else 0),
                           ("client", len(CLIENT_FACILITY_CHANNELS) if plant.client is not None else 0),
                           ("bumper", 7 if plant.bumper is not None else 0),
                           ("port", 4 if plant._port is not None else 0)):
            if size:
                self._cols[kind] = c
                c += size
        # The contact side's own state (facility.compiled.facility_contact_kernels): cw, cx, and the client
        # KUKA's second facility workspace (its numbers at the servicer's block ids: the same kernels run it)
        self.cw = np.zeros(CK.CW_SIZE)
        self.cx = np.zeros(CK.CX_SIZE, dtype=np.int64)
        kr = None if plant.client is None else plant.client.kuka
        cap = 1 if kr is None else kr.cmd._cap
        self.w2 = Workspace(7, 1, np.zeros((0, 4), dtype=np.int64), facility_sizes(cap))
        self.fx2 = np.zeros(FK.X_TABLES + 3 * 6 + 3 + cap, dtype=np.int64)

    def sense_tail(self) -> None:
        """FacilityPlant.sense after the LWR, KUKA and pose chain (the compiled pass's): the F/T sensors and
        the client KUKA compiled (contact_sense_into), the wrist's in_contact and the bumper's sample here."""
        CK.contact_sense_into(self._ws2, self._ix2, self.fx2, self.cw, self.cx, self._qpos, self._qvel, self._sd,
                              self._cfrc, self._subtree, self._site_xpos, self._site_xmat, self._xpos, self._xmat)
        self._sense_events()

    def _sense_events(self) -> None:
        """The sensing's readable tail: the wrist's in_contact (only when MuJoCo has contacts), the bumper's sample."""
        d = self._d
        if self._has_ft:  # FTSensor.read's test of the contacts, only when MuJoCo has any
            self.cw[CK.FT_INC] = CK.probe_in_contact(d.contact.geom, self._probe) if d.ncon and self._probe >= 0 else 0.0
        if self._bumper is not None:
            self._bumper.sample(self._model, d)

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
        self._bind_contact()

    def _bind_contact(self) -> None:
        """The F/T sensors', the client KUKA's and the mockup pose's state into cw, cx and the second
        workspace, and the readable objects' arrays rebound to those views (their own methods read them)."""
        from facility.compiled.mjc import (mj_object_acceleration_fn, mj_object_velocity_fn, mju_mat2quat_fn,
                                           mju_rotvecquat_fn, time_view)

        p, cw, cx = self.plant, self.cw, self.cx
        m, d = p.model, p.data
        self._d = d
        self._qpos, self._qvel, self._sd, self._cfrc = d.qpos, d.qvel, d.sensordata, d.cfrc_ext
        self._subtree, self._site_xpos, self._site_xmat, self._xpos, self._xmat = (d.subtree_com, d.site_xpos,
                                                                                   d.site_xmat, d.xpos, d.xmat)
        self._ws2, self._ix2 = self.w2.ws, self.w2.ix
        self._time = time_view(d)  # mjData.time, as the readable Gripper.update reads it
        cx[CK.CX_SITEOBJ] = int(mujoco.mjtObj.mjOBJ_SITE)
        cx[CK.CX_ACC], cx[CK.CX_VEL] = address_of(mj_object_acceleration_fn()), address_of(mj_object_velocity_fn())
        cx[CK.CX_MAT2QUAT] = address_of(mju_mat2quat_fn())
        cx[CK.CX_MADDR], cx[CK.CX_DADDR] = m._address, d._address
        cx[CK.CX_WRIST] = int(p.ft is not None)
        cx[CK.CX_CLIENT] = int(p.client is not None)
        self._probe = -1 if p.ft is None else p.ft.probe_geom
        if p.ft is not None:
            want = p._wrench_i is not None
            self._bind_ft(p.ft, 0, p._R_il if want else None)
            if want:
                o = CK.CW_FT0 + CK.FT_OUTA
                cw[o:o + 6] = p._wrench_i
                p._wrench_i = cw[o:o + 6]
        o = CK.CW_CP
        integ = p.integrator
        for obj, name, off, size in ((integ.state, "q_rad", CK.CP_SQ, 7), (integ.state, "qd_radps", CK.CP_SQD, 7),
                                     (integ, "_q_prev", CK.CP_QPREV, 7), (integ, "_qd_prev", CK.CP_QDPREV, 7),
                                     (integ, "_tool_b", CK.CP_TOOLB, 3), (integ, "_lever_b", CK.CP_LEVER, 3),
                                     (integ, "_J", CK.CP_IJ, 6), (integ, "_Fb", CK.CP_FB, 6)):
            _rebind(obj, name, cw[o + off:o + off + size])
        # base_contact_into's integrator step: base_wrench_into by address, with the wrist's wrench or zeros
        self._won = p._wrench_i is not None
        cx[CK.CX_WON] = int(self._won)
        self._tool_fid = integ._tool_fid
        self._im, self._idata, self._iq = integ.model, integ.data, integ._q_pin  # _q_pin: a ws view (bind)
        self._centroidal, self._placement = pin.computeCentroidalMap, pin.updateFramePlacement
        cx[CK.CX_CFT], cx[CK.CX_CCL], cx[CK.CX_CPORT] = self._cols["ft"], self._cols["client"], self._cols["port"]
        cx[CK.CX_LABSTEP] = jitted_address(FK.lab_step_into, (self._ws, self._ix, self._fx, d.qpos, d.qvel, d.ctrl,
                                                              d.qfrc_bias, d.qfrc_passive, d.M, d.qfrc_applied, d.xpos,
                                                              d.xmat, d.site_xpos))
        self._bumper, self._has_ft, self._model = p.bumper, p.ft is not None, m
        ws2, ix2, fx2 = self.w2.ws, self.w2.ix, self.fx2  # the combined kernels' callees, by address
        cx[CK.CX_SENSEFN] = jitted_address(CK.contact_sense_into, (
            ws2, ix2, fx2, cw, cx, d.qpos, d.qvel, d.sensordata, d.cfrc_ext, d.subtree_com, d.site_xpos, d.site_xmat,
            d.xpos, d.xmat))
        vx = np.zeros(6) if p.client is None else p.client.virtual._x
        cx[CK.CX_CMDFN] = jitted_address(CK.client_command_into, (ws2, ix2, fx2, cx, vx, 0, d.qfrc_bias, d.ctrl),
                                         returns="int64")
        cx[CK.CX_RECFN] = jitted_address(CK.contact_record_into, (ws2, ix2, cw, cx, np.zeros(1), 0, 0, 0, vx, cw[:3],
                                                                  cw[:3]))
        self._energy_rule = p._port is not None and p._port.max_emulation_energy_J is not None
        self._tool_zero = np.zeros(3)
        w = cw[CK.CW_FT0 + CK.FT_OUTA:CK.CW_FT0 + CK.FT_OUTA + 6]
        cx[CK.CX_BWRENCH] = jitted_address(FK.base_wrench_into, (
            self._ws, self._ix, self._fx, np.zeros((6, integ.model.nv)), self._com0, w, w[:3], w[:3], w, w, True))
        integ._wrench_step = self._won
        p._state = integ.state
        self._pc_react = p._pc_react
        cl = p.client
        self._fast_advance = not p._pc_react  # no client: the joints only (base_contact_into), compiled
        if cl is None:
            self._vx = self._vp = self._energy = self._alpha = self._zeros6
            return
        self._bind_ft(cl.ft, 1, None)
        o = CK.CW_CL
        for off, size, name in ((CK.CL_LABPOS, 3, "lab_pos"), (CK.CL_LABROT, 9, "lab_rot")):
            view = cw[o + off:o + off + size]
            view[:] = getattr(cl, name).ravel()
            setattr(cl, name, view if size == 3 else view.reshape(3, 3))
        if getattr(cl.passivity, "pair", None) is not None:  # the two-body port reads the mockup's pose
            vc, _, _, inv_I = cl.passivity.pair
            cl.passivity.pair = (vc, cl.lab_pos, cl.lab_rot, inv_I)
        cw[o + CK.CL_RIL:o + CK.CL_RIL + 9] = cl._R_il.ravel()
        cw[o + CK.CL_PIL:o + CK.CL_PIL + 3] = cl._p_il
        cw[o + CK.CL_EYE:o + CK.CL_EYE + 9] = cl._eye.ravel()
        cw[o + CK.CL_ZERO:o + CK.CL_ZERO + 3] = cl._zero3
        kr = cl.kuka
        cx[CK.CX_CBODY] = cl.body
        cx[CK.CX_CORIGIN] = int(kr._base_at_origin)
        cw[o + CK.CL_RBL:o + CK.CL_RBL + 9] = kr._R_base_lab.ravel()
        cw[o + CK.CL_PLB:o + CK.CL_PLB + 3] = kr._p_lab_base
        cw[o + CK.CL_CLOSED] = 1.0 if cl.gripper is not None and cl.gripper.closed else 0.0
        # the client KUKA on the second workspace: its state, IK and flange target's fixed ends (kuka_workspace)
        cx[CK.CX_RIGCMD] = bind_client_kuka(self.w2, self.fx2, kr, kr.T_base_lab * cl.T_lab_inertial,
                                            cl.T_client_flange)
        self._pend2 = self.w2.block(FK.F_PEND)
        self._vx, self._vp = cl.virtual._x, cl.virtual._p
        g = cl.gripper
        if g is not None:  # its condition in base_contact_into while open; Gripper.close stays readable
            cx[CK.CX_GRIP] = int(not g.closed)
            cx[CK.CX_GBYTIME], cx[CK.CX_GBYDIST] = int(g.close_at_t_s is not None), int(g.max_distance_m is not None)
            cx[CK.CX_GS1], cx[CK.CX_GS2] = g.s1, g.s2
            cx[CK.CX_OBJVEL] = address_of(mj_object_velocity_fn())
            o = CK.CW_CP + CK.CP_GPAR
            cw[o:o + 4] = [np.nan if g.close_at_t_s is None else g.close_at_t_s,
                           np.nan if g.max_distance_m is None else g.max_distance_m,
                           np.nan if g.max_speed_mps is None else g.max_speed_mps, g.after_t_s]
        port = cl.passivity
        # ClientSide.advance compiled (base_contact_into): without a port, or with the two-body one
        pair = port is not None and getattr(port, "pair", None) is not None
        self._fast_advance = port is None or (pair and p._pc_react)
        o = CK.CW_CP
        for obj, name, off, size in ((cl, "wrench_com_i", CK.CP_WCOM, 6), (cl, "contact_impulse_Ns", CK.CP_IMP, 3),
                                     (cl, "_R_is", CK.CP_RIS, 9), (cl, "_r_i", CK.CP_RI, 3),
                                     (cl, "_p_s_com", CK.CP_PSCOM, 3)):
            _rebind(obj, name, cw[o + off:o + off + size])
        sc = cw[o + CK.CP_SCAL:o + CK.CP_SCAL + 7]
        sc[CK.SC_DT], sc[CK.SC_VDT], sc[CK.SC_MASS] = cl.dt_s, cl.virtual.dt_s, cl.virtual.mass_kg
        cx[CK.CX_VMODE] = cl.virtual._mode
        if port is not None:
            pc = port.pc
            for obj, name, off, size in ((pc, "energy_J", CK.CP_E, 3), (pc, "alpha", CK.CP_ALPHA, 3),
                                         (pc, "force_N", CK.CP_FORCE, 3)):
                _rebind(obj, name, cw[o + off:o + off + size])
        if pair:
            pc = port.pc
            cx[CK.CX_PORT] = 1
            cx[CK.CX_ROTVEC] = address_of(mju_rotvecquat_fn())
            cx[CK.CX_TOOLSITE] = p._tool_site_id
            cx[CK.CX_ACTIVE], cx[CK.CX_INFLIGHT] = int(pc.active), int(port.in_flight)
            sc[CK.SC_H], sc[CK.SC_AMAX], sc[CK.SC_VFLOOR], sc[CK.SC_FFLOOR] = (port.h, pc.alpha_max, pc.v_floor_mps,
                                                                              port.f_floor_N)
            for obj, name, off, size in ((port, "_p_s_prev", CK.CP_PSPREV, 3), (port, "_r_b_prev", CK.CP_RBPREV, 3),
                                         (port, "_F_prev", CK.CP_FPREV, 3), (port, "d_pending", CK.CP_DPEND, 3),
                                         (port, "peaks", CK.CP_PEAKS, 2), (port, "_v_c", CK.CP_VC, 3),
                                         (port, "_aux", CK.CP_AUX, 10), (port, "point_m", CK.CP_POINT, 3),
                                         (port, "_p_s_now", CK.CP_PSNOW, 3), (port, "_q_lab_now", CK.CP_QLABNOW, 3),
                                         (p, "_p_tool_virtual", CK.CP_PTV, 3), (p, "_p_tool_lab", CK.CP_PTL, 3)):
                _rebind(obj, name, cw[o + off:o + off + size])
            vc, lab_pos, lab_rot, inv_I = port.pair
            cw[o + CK.CP_INVI:o + CK.CP_INVI + 3] = inv_I
            port.pair = (vc, lab_pos, lab_rot, cw[o + CK.CP_INVI:o + CK.CP_INVI + 3])
            cw[o + CK.CP_PIL:o + CK.CP_PIL + 3] = p._p_il
        self._energy, self._alpha = (port.pc.energy_J, port.pc.alpha) if port is not None else (self._zeros6,
                                                                                              self._zeros6)

    def _bind_ft(self, ft, s: int, R_a) -> None:
        """F/T sensor ``s`` (0 wrist, 1 flange): its numbers into cw, cx; raw, compensated, truth and its
        motion rebound to cw's views."""
        cw, cx = self.cw, self.cx
        o = CK.FT_SIZE * s
        b = CK.CX_FT + CK.FT_SLOTS * s
        cx[b:b + 6] = (ft.site, ft.body, ft.root, ft._f_adr, ft._t_adr, int(R_a is not None))
        cw[o + CK.FT_COM:o + CK.FT_COM + 3] = ft.com_m
        cw[o + CK.FT_INER:o + CK.FT_INER + 9] = ft.inertia.ravel()
        cw[o + CK.FT_MASS] = ft.mass_kg
        cw[o + CK.FT_RA:o + CK.FT_RA + 9] = (np.eye(3) if R_a is None else R_a).ravel()
        cw[o + CK.FT_INC] = ft.in_contact
        for name, off in (("raw", CK.FT_RAW), ("compensated", CK.FT_COMP), ("truth", CK.FT_TRUTH),
                          ("_acc", CK.FT_ACC), ("_vel", CK.FT_VEL)):
            view = cw[o + off:o + off + 6]
            view[:] = getattr(ft, name)
            setattr(ft, name, view)

    def sync(self) -> None:
        """Before a controlled stop and at the run's end: what only the compiled side holds back into the
        readable objects (the client KUKA's command interface, the wrist's in_contact)."""
        p = self.plant
        integ, k = p.integrator, self.cycle._k
        if k > 0:  # one base_state a cycle (the readable step counts theirs)
            integ._k = k
            integ._has_momentum = self._sc[FK.S_HASH] != 0.0
            if p.client is not None:
                p.client._k = k
        if p.ft is not None:
            p.ft.in_contact = float(self.cw[CK.FT_INC])
        if p.client is not None:
            sync_kuka(self.w2, self.fx2, p.client.kuka, self.cycle._k)

    def base_state(self, t_s: float, k: int) -> None:
        """FacilityPlant.base_state on the compiled sensing, then Pinocchio's (q, v) of the state
        (facility_kernels.base_into): sample 0 is the readable one; later samples Pinocchio's centroidal map
        and (with wrench feedback) the tool frame's placement, then base_contact_into (the integrator's step
        and tool lever, the joints, the client's compiled advance), readable on their cycles only: the
        port's first step or a port without the pair, the reaction impulse, Gripper.close. The integrator's
        and the client's step counts are the cycle's (set here before a readable call, and in ``sync``)."""
        p = self.plant
        integ = p.integrator
        if k == 0:
            p.base_state(self._meas, t_s)
            self._sc[FK.S_HASH] = float(integ._has_momentum)
            FK.base_into(self._ws, self._ix, self._fx, self._A_unused, self._com0, False)
            return
        # VirtualBaseIntegrator.step, k > 0, momentum form: Pinocchio's two calls, then compiled
        im, idata = self._im, self._idata
        A = self._centroidal(im, idata, self._iq)  # pin.computeCentroidalMap; _q_pin[7:] = q: the sensing's
        tool = self._placement(im, idata, self._tool_fid).translation if self._won \
            else self._tool_zero  # VirtualBaseIntegrator._tool_lever's Pinocchio call (the rest compiled)
        cl = p.client
        port = p._port
        fast = self._fast_advance and not (self._pc_react and port._first)
        flags = CK.base_contact_into(self._ws, self._ix, self._fx, self.cw, self.cx, A, self._com0, tool, self._vx,
                                     self._vp, self._site_xpos, self._site_xmat, self._time, fast)
        if flags & 4:  # the rest of FacilityPlant.base_state readable
            integ._k = k + 1
            if p._pc_react:
                p._pair_points()
            if cl is not None:
                cl._k = k
                cl.advance(p.model, p.data)
                self._closed_slot(cl)
                if cl.gripper is not None and cl.gripper.closed:
                    self.cx[CK.CX_GRIP] = 0
            if p._pc_react:
                integ._has_momentum = self._sc[FK.S_HASH] != 0.0
                j = port.reaction_impulse(integ._com_i)
                if j is not None:
                    integ.apply_impulse(j)
                    self._sc[FK.S_HASH] = float(integ._has_momentum)
        else:
            if flags & 2:  # the gripper closes: the readable Gripper.close freezes the weld (once)
                cl.gripper.close(p.model, p.data, p.data.time)
                self.cx[CK.CX_GRIP] = 0
                self._closed_slot(cl)
            if flags & 1:  # the servicer's half of the port controller's force pair (FacilityPlant.base_state)
                integ._k = k + 1
                integ._has_momentum = self._sc[FK.S_HASH] != 0.0
                integ.apply_impulse(port.reaction_impulse(integ._com_i))
                self._sc[FK.S_HASH] = float(integ._has_momentum)
        if flags:  # after the events (an impulse moves the base's twist): Pinocchio's (q, v) of the state
            FK.base_into(self._ws, self._ix, self._fx, self._A_unused, self._com0, False)

    def _closed_slot(self, cl) -> None:
        g = cl.gripper
        if g is not None:  # gripper_closed, for contact_record_into
            self.cw[CK.CW_CL + CK.CL_CLOSED] = 1.0 if g.closed else 0.0

    def command_record(self, k: int, row) -> None:
        """``command`` and ``record_tail`` in one compiled call (contact_command_record_into: the client KUKA
        unless the servicer's refused, then the contact columns); the refusal's SafetyStop, the readable energy
        rule and the bumper's record here."""
        code = CK.contact_command_record_into(self._ws2, self._ix2, self.fx2, self._fx, self.cw, self.cx, self._vx,
                                              k, row)
        p = self.plant
        try:
            if code:  # the readable solve_command's SafetyStop (KukaRig.raise_for on the compiled IK's state)
                p.client.kuka.raise_for(code, self._pend2.copy())
                raise AssertionError(f"compiled client KUKA IK code {code} without a SafetyStop")
            if self._energy_rule and p._energy_rule_armed and not self._fx[FK.X_REFUSED]:
                p._energy_rule(k)
        except SafetyStop as exc:
            self.cycle.refused = exc
        if self._bumper is not None:
            a = self._cols["bumper"]
            self._bumper.record(row[a:a + 7], p._R_il, p._p_il)

    def step_sense(self) -> None:
        """``before_step``, the lab's step and ``sense_tail`` in one compiled call (contact_step_sense_into)
        between the bumper's readable apply and its sample."""
        b = self._bumper
        if b is not None:
            b.apply(self._d)
        CK.contact_step_sense_into(self._ws, self._ix, self._fx, self._ws2, self._ix2, self.fx2, self.cw, self.cx,
                                   self._sd, self._cfrc, self._subtree, self._site_xmat)
        self._sense_events()

def _rebind(obj, name: str, view: np.ndarray) -> None:
    """``obj.name``'s values into ``view`` (a slice of the contact side's cw), and ``obj.name`` = that view."""
    arr = getattr(obj, name)
    view[:] = np.asarray(arr).ravel()
    setattr(obj, name, view.reshape(arr.shape) if arr.ndim > 1 else view)
