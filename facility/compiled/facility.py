"""The facility plant's cycle in compiled form: which runs it takes, and its set-up.

``facility_cycle(plant, controller, trajectory, supervisor)`` returns a ``FacilityCycle``
when every stage of the run has a compiled form, else the reason it has not (the loop
then runs the readable stages; the summary's ``cycle`` block says which ran and why).
Compiled so far: the facility's free motion (paper_hil_jt, paper_hil_fl and their
variants): rigid or flexible joints, Stribeck friction (on the rotors; on rigid joints
with MuJoCo's mj_solveM called by address, as the readable apply calls it), gravity
compensation, the momentum-form virtual base, the KUKA's command interface and servo,
the built-in JT and FL laws, the minimum-jerk reference, the supervisor; with a contact
side (a client, its port and gripper, a wrist F/T sensor, wrench feedback, a bumper; the
handle-relative and hold-at-capture references) its own kernels between the compiled
passes, readable calls for its events (facility.compiled.facility_contact). Not yet: faults, the
acceleration-form integrator, the client's passive integrator.

The Pinocchio calls stay Python calls, the readable stages' own: the integrator's
computeCentroidalMap, GravityCompensation's computeGeneralizedGravity (its R^T g written into
the model's gravity Motion by the sensing pass), the controller's computeAllTerms; what the
readable controller then asks Pinocchio for (updateFramePlacement, getFrameJacobian; FL:
forwardKinematics + getFrameClassicalAcceleration) ``law_into`` computes from Pinocchio's Data
by address, bit for bit (facility.compiled.pin_frame). The KUKA IK at its period is
compiled (facility.kuka_ik.kernels, the kernel the readable KukaRig.solve_command calls).
Sample 0 of the virtual base is the readable integrator's own step (its first twist
comes from LAPACK's dgesv, not the compiled 6x6 solve of the later samples).
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from controllers.free_floating import ServicerState
from facility.compiled import facility_kernels as FK
from facility.compiled import kernels as K
from facility.compiled.facility_contact import ContactSide, contact_why_not, has_contact_side
from facility.compiled.kuka_workspace import load_kuka, sync_kuka
from facility.compiled.layout import Workspace, facility_sizes, pack_trajectory
from facility.compiled.cfunc import address_of
from facility.compiled.reference import ReferenceCycle, _CONTROLLER_STAGES, _PLANT_STAGES, _replaced, load_arm_and_law
from facility.errors import SafetyStop

__all__ = ["FacilityCycle", "facility_cycle"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_N_EXTRA = 35  # FacilityPlant.extra_channels without tool, client, bumper, port


def facility_cycle(plant, controller, trajectory, supervisor):
    """A ``FacilityCycle`` for this run, or a string saying why the run has none."""
    from controllers.feedback_linearization import FeedbackLinearizationController
    from controllers.jacobian_transpose import JacobianTransposeController
    from controllers.trajectory import MinimumJerkTrajectory

    if supervisor is None:
        return "no supervisor"
    if plant.faults is not None:
        return "faults have no compiled form on the facility yet"
    contact = has_contact_side(plant)
    if contact:
        why = contact_why_not(plant)
        if why is not None:
            return why
    if plant.kuka_lead_s > 0.0:  # issue 13 (cont3): FacilityPlant.flange_target / ClientSide._target's lead
        return "the KUKAs' lead (facility.kuka_lead_s) has no compiled form: the readable stages run it"
    if plant.integrator.mode != "momentum":
        return f"the {plant.integrator.mode} form of the virtual base has no compiled form (the momentum form has)"
    fr = plant._friction
    if type(controller) not in (JacobianTransposeController, FeedbackLinearizationController):
        return f"controller {getattr(controller, 'name', type(controller).__name__)!r} is not a built-in law (Python speed)"
    if type(trajectory) is not MinimumJerkTrajectory and not (contact and type(trajectory) in _python_references()):
        return f"reference {type(trajectory).__name__} has no compiled form yet"
    parts = [(plant, _PLANT_STAGES + ("flange_target", "hold")), (controller, _CONTROLLER_STAGES),
             (controller.model, ("update",)), (trajectory, ("sample",)), (plant.integrator, ("step",)),
             (plant.kuka, ("command", "solve_command", "read", "_servo")), (plant.lwr, ("read", "drive")),
             (plant.kuka.cmd, ("push", "current")), (plant.kuka.ik, ("solve",)),
             (plant.kuka.kin, ("check_velocity",)), (plant.kuka.kin.limits, ("check_velocity", "check_position"))]
    if plant.gravity is not None:
        parts.append((plant.gravity, ("__call__",)))
    if fr is not None:
        parts.append((fr, ("apply",)))
    for obj, names in parts:
        name = _replaced(obj, names)
        if name is not None:
            return f"{type(obj).__name__}.{name} is not its own (patched or overridden): the readable stages run it"
    if controller.model.n != 7 or controller.model.model.nv != 13 or plant.integrator.model.nv != 13:
        return "the compiled cycle is written for the 7-joint LWR on a free-flying base"
    fm = controller.model
    jid = fm.model.frames[fm.ee_frame_id].parentJoint
    rows = list(fm.data.parents_fromRow)  # a chain: each column's parent column is the one before it
    if jid != fm.model.njoints - 1 or rows != list(range(-1, len(rows) - 1)):
        return "the compiled cycle reads the tool frame's Jacobian for a tool on the last joint of a chain"
    if plant.kuka.cmd.max_extra_delay_periods:
        return "the KUKA command interface's extra delay (a fault) has no compiled form"
    if not contact and len(plant.extra_channels()) != _N_EXTRA:
        return "the facility's extra channels are not the free-motion ones"
    return FacilityCycle(plant, controller, trajectory, supervisor)


class FacilityCycle:
    """The compiled cycle of one facility-plant run (facility.compiled.facility_kernels).

    It reads and writes the plant's own MjData; the workspace holds what the readable
    stages keep in the plant (Measurement, the integrator's state, the KUKA's servo and
    command interface) and the controller: ``sync`` copies it back (before a controlled
    stop, which runs the readable stages). ``refused``: the SafetyStop a Python stage (the
    KUKA IK) raised in the last cycle, else None (the runner turns it into the violation).
    """

    path = "compiled"
    stages = ("pinocchio_base_gravity", "compiled_base", "pinocchio_controller", "compiled_law", "kuka_ik",
              "compiled_actuate_step", "viewer")
    contact = None  # the reference cycle's contact stages (ReferenceCycle.sync reads it): the facility's
    # contact side is ``side`` (facility.compiled.facility_contact)
    # With a contact side (facility.compiled.facility_contact) the same marks time other work:
    # the second stage is the contact side's base_state (the integrator's centroidal map, then
    # base_contact_into: integrator, tool lever, virtual client, port; events readable), the fifth
    # also the client KUKA's command and the row's contact columns, the sixth also the bumper
    # and the contact side's sensing.
    contact_stages = ("pinocchio_gravity", "base_state_client", "pinocchio_controller", "compiled_law",
                      "kuka_ik_client_command_row", "compiled_actuate_step_contact_sense", "viewer")

    def __init__(self, plant, controller, trajectory, supervisor) -> None:
        from controllers.feedback_linearization import FeedbackLinearizationController
        from controllers.trajectory import MinimumJerkTrajectory
        from facility.compiled.mjc import mj_forward_fn, mj_solvem_fn, mj_step_fn, mju_mat2quat_fn, mju_rotvecquat_fn

        self.plant, self.controller, self.trajectory, self.supervisor = plant, controller, trajectory, supervisor
        self.n_extra = len(plant.extra_channels())  # the runner's cycle_us column follows them
        self.fm = controller.model
        self.fl = isinstance(controller, FeedbackLinearizationController)
        self.w = Workspace(7, len(supervisor.columns), supervisor.groups, facility_sizes(plant.kuka.cmd._cap))
        self.fx = np.zeros(FK.X_TABLES + 3 * 6 + plant.kuka.cmd._cap, dtype=np.int64)
        self.friction = None  # the Stribeck friction's table (facility.compiled.friction_kernels), from _load
        self.q_pin, self.v_pin = self.w.block(K.B_QPIN), self.w.block(K.B_VPIN)
        self.M_pin, self.nle = self.fm.data.M, self.fm.data.nle
        self._fns = {FK.X_STEP: mj_step_fn(), FK.X_FORWARD: mj_forward_fn(), FK.X_MAT2QUAT: mju_mat2quat_fn(),
                     FK.X_ROTVEC: mju_rotvecquat_fn(), FK.X_SOLVEM: mj_solvem_fn()}
        # A client's references (the handle-relative one, the hold-at-capture latch) are sampled by
        # their own Python ``sample`` each cycle, after base_state as in the readable loop.
        self.ref_sample = None if type(trajectory) is MinimumJerkTrajectory else trajectory.sample
        self.traj = pack_trajectory(trajectory) if self.ref_sample is None else np.zeros(2)
        self.refused: SafetyStop | None = None
        self._k = 0
        b = self.w.block
        self.state_view = ServicerState(b(K.B_BPOS), b(K.B_BQUAT), b(K.B_BLIN), b(K.B_BANG), b(K.B_Q), b(K.B_QD))
        self.fx_c0 = 55 + (14 if plant.lwr.flexible else 0)
        self._no_gravity = np.zeros(7)  # lab_finish_into's g without gravity compensation (fx[X_PG])
        self.side = ContactSide(plant, self) if has_contact_side(plant) else None
        if self.side is not None:
            self.stages = self.contact_stages

    # ------------------------------------------------------------------ set-up
    def _load(self) -> None:
        """The readable objects' state at the start of the run into ``ws`` and ``fx``."""
        plant, controller, sv = self.plant, self.controller, self.supervisor
        w, fx = self.w, self.fx
        ix, b = w.ix, w.block
        lwr, kuka, cmd, integ = plant.lwr, plant.kuka, plant.kuka.cmd, plant.integrator
        load_arm_and_law(w, lwr, controller, self.fl, sv)
        # --- the KUKA (its addresses, servo and command interface: the same function as the client KUKA's)
        load_kuka(w, fx, kuka)
        # --- the facility's integers: ids, flags
        fx[FK.X_LBODY] = plant._lwr_base_id
        fx[FK.X_GRAV] = int(plant.gravity is not None)
        fr = plant._friction
        if fr is not None:  # the reference cycle's friction call by table (the same kernel, the same numbers)
            from facility.compiled.friction_kernels import FrictionTable

            self.friction = FrictionTable(fr, plant.model, plant.data)
        ix[K.I_FRIC] = 0 if fr is None else self.friction.address
        fx[FK.X_NV] = plant.model.nv
        fx[FK.X_C0] = self.fx_c0
        fx[FK.X_SPLIT] = int(self.side is not None)
        for slot, fn in self._fns.items():
            fx[slot] = address_of(fn)
        fx[FK.X_MADDR], fx[FK.X_DADDR] = plant.model._address, plant.data._address
        d = plant.data  # lab_finish_into's views of MjData's buffers (they stay put for its lifetime)
        for slot, arr in ((FK.X_AQPOS, d.qpos), (FK.X_AQVEL, d.qvel), (FK.X_ACTRL, d.ctrl), (FK.X_ABIAS, d.qfrc_bias),
                          (FK.X_APASS, d.qfrc_passive), (FK.X_AQM, d.M), (FK.X_AAPP, d.qfrc_applied),
                          (FK.X_AXPOS, d.xpos), (FK.X_AXMAT, d.xmat), (FK.X_ASITE, d.site_xpos)):
            if arr.dtype != np.float64 or not arr.flags.c_contiguous:
                raise RuntimeError("lab_finish_into expects MjData's float64 C-contiguous buffers")
            fx[slot] = arr.ctypes.data
        self._pin_addresses()
        fx[FK.X_NQ], fx[FK.X_NU], fx[FK.X_NM] = d.qpos.size, d.ctrl.size, d.M.size
        fx[FK.X_NBODY], fx[FK.X_NSITE] = d.xpos.shape[0], d.site_xpos.shape[0]
        # --- the facility's floats
        for blk, arr in ((FK.F_RIL, plant._R_il.ravel()), (FK.F_PIL, plant._p_il), (FK.F_RMI, plant._R_mi.ravel()),
                         (FK.F_PMI, plant._p_mi), (FK.F_H, integ._h), (FK.F_IQPIN, integ._q_pin)):
            b(blk)[:] = arr
        b(FK.F_IKP)[:], b(FK.F_IKWARM)[:], b(FK.F_IKPREV)[:] = kuka.ik.P, kuka._q_warm, kuka._q_prev_cmd
        b(FK.F_IKDT)[0] = cmd.period_cycles * kuka.dt_s  # KukaRig.solve_command's speed-check interval
        if plant.gravity is not None:
            b(FK.F_GLAB)[:] = plant.gravity.g_lab
        b(FK.F_TAR)[:], b(FK.F_TAP)[:] = plant._ft_A_R.ravel(), plant._ft_A_p
        b(FK.F_TBR)[:], b(FK.F_TBP)[:] = plant._ft_B_R.ravel(), plant._ft_B_p
        sc = b(FK.F_SCAL)
        sc[FK.S_DT], sc[FK.S_MASS], sc[FK.S_KDT] = integ.dt_s, integ.mass_kg, kuka.dt_s
        sc[FK.S_INVRAMP] = cmd._inv_ramp_s
        self._k = 0
        self.refused = None

    def _pin_addresses(self) -> None:
        """law_into's and lab_finish_into's Pinocchio inputs by address (fx[X_PM..X_PG]): the controller's
        Data.M, nle, J, the tool joint's oMi, v, a, the gravity model's gravity.linear and Data.g, each an
        eigenpy view of Pinocchio's own memory (checked: float64, contiguous as law_into reads it)."""
        fx, b, fm, gravity = self.fx, self.w.block, self.fm, self.plant.gravity
        pd, frame = fm.data, fm.model.frames[fm.ee_frame_id]
        jid = frame.parentJoint
        oMi, v, a = pd.oMi[jid], pd.v[jid], pd.a[jid]
        self._pin_views = views = [(FK.X_PM, pd.M, "F"), (FK.X_PNLE, pd.nle, "C"), (FK.X_PJ, pd.J, "F"),
                                   (FK.X_POR, oMi.rotation, "F"), (FK.X_POT, oMi.translation, "C"),
                                   (FK.X_PVL, v.linear, "C"), (FK.X_PVA, v.angular, "C"),
                                   (FK.X_PAL, a.linear, "C"), (FK.X_PAA, a.angular, "C")]
        if gravity is not None:
            views += [(FK.X_GLIN, gravity._gravity.linear, "C"), (FK.X_PG, gravity.data.g, "C")]
        for slot, arr, order in views:
            if arr.dtype != np.float64 or not arr.flags[f"{order}_CONTIGUOUS"] or arr.flags.owndata:
                raise RuntimeError("law_into expects views of Pinocchio's float64 Data, contiguous as it reads them")
            fx[slot] = arr.ctypes.data
        if gravity is None:
            fx[FK.X_PG] = self._no_gravity.ctypes.data
        b(FK.F_FPR)[:], b(FK.F_FPT)[:] = frame.placement.rotation.ravel(), frame.placement.translation

    def sense(self) -> None:
        """Load the run's state, then the first cycle's sensing (later ones end ``lab_actuate_step_into``)."""
        self._load()
        if self.side is not None:
            self.side.bind()
        d = self.plant.data
        FK.lab_sense_into(self.w.ws, self.w.ix, self.fx, d.qpos, d.qvel, d.ctrl, d.xpos, d.xmat, d.site_xpos)
        if self.side is not None:
            self.side.sense_tail()

    def _sample0(self) -> None:
        """Sample 0 of the virtual base: the readable integrator's step, copied into ``ws``."""
        integ, b = self.plant.integrator, self.w.block
        st = integ.step(b(K.B_Q), b(K.B_QD))
        b(K.B_BPOS)[:], b(K.B_BQUAT)[:] = st.base_pos_m, st.base_quat_wxyz
        b(K.B_BLIN)[:], b(K.B_BANG)[:] = st.base_lin_vel_mps, st.base_ang_vel_radps
        b(FK.F_VB)[:], b(FK.F_COMI)[:], b(FK.F_COMB)[:] = integ._vb, integ._com_i, integ._com_b
        b(FK.F_SCAL)[FK.S_HASH] = float(integ._has_momentum)

    def sync(self, row_code: int | None = None) -> None:
        """Copy the workspace back into the readable objects (the plant's Measurement, the
        integrator, the KUKA's servo and command interface, the controller, the supervisor's
        info of ``row_code``): the controlled stop then runs the readable stages from there.
        At the end of a run (the runner calls it too) the sensors' copies hold the reading
        after the last step (the compiled pass senses right after mj_step)."""
        ReferenceCycle.sync(self, row_code)  # the Measurement, the controller's output and model, the info
        plant, b, fx = self.plant, self.w.block, self.fx
        fm = self.fm  # what the readable update also leaves: its J and Data.oMf of the tool (law_into's)
        fm.J = b(FK.F_JLWA).reshape(6, fm.model.nv).copy()
        pin.updateFramePlacement(fm.model, fm.data, fm.ee_frame_id)
        integ, kuka = plant.integrator, plant.kuka
        if self.side is None:  # with a contact side the readable integrator ran every sample itself
            st = integ.state
            st.base_pos_m[:], st.base_quat_wxyz[:] = b(K.B_BPOS), b(K.B_BQUAT)
            st.base_lin_vel_mps[:], st.base_ang_vel_radps[:] = b(K.B_BLIN), b(K.B_BANG)
            st.q_rad[:], st.qd_radps[:] = b(K.B_Q), b(K.B_QD)
            integ._q_prev[:], integ._qd_prev[:] = b(K.B_Q), b(K.B_QD)
            integ._vb[:], integ._vb_prev[:], integ._quat_prev[:] = b(FK.F_VB), b(FK.F_VBP), b(FK.F_QUATP)
            integ._com_b[:], integ._com_i[:] = b(FK.F_COMB), b(FK.F_COMI)
            integ._k = self._k
            plant._state = st
        plant._tau_d[:], plant._lab_pos[:] = b(FK.F_TAUD), b(FK.F_LABPOS)
        plant._lab_rot[:] = b(FK.F_LABROT).reshape(3, 3)
        kuka.q[:], kuka.qd[:], kuka.q_cmd[:] = b(FK.F_KQ), b(FK.F_KQD), b(FK.F_KQC)
        kuka._q_warm[:], kuka._q_prev_cmd[:] = b(FK.F_IKWARM), b(FK.F_IKPREV)  # the IK's warm start
        kuka.ik._stats[:] = b(FK.F_IKSTAT)
        kuka.flange_pos[:], kuka.tau[:], kuka._integral[:] = b(FK.F_FLANGE), b(FK.F_STAU), b(FK.F_SINT)
        sync_kuka(self.w, fx, kuka, self._k)
        if self.friction is not None:  # what the table's calls changed (rigid joints: the rows of M^-1)
            fr, f = plant._friction, self.friction._f
            fr._minv[:] = f["minv"]
            fr._x[...] = f["x"].reshape(fr._x.shape)
        if self.side is not None:  # the contact side's compiled state (facility.compiled.facility_contact)
            self.side.sync()

    def _ik_refusal(self, code: int) -> SafetyStop:
        """The readable SafetyStop of the compiled IK's ``code`` (KukaRig.raise_for, on the
        workspace's warm start, last command and stats)."""
        kuka, b = self.plant.kuka, self.w.block
        kuka._q_warm[:], kuka._q_prev_cmd[:] = b(FK.F_IKWARM), b(FK.F_IKPREV)
        kuka.ik._stats[:] = b(FK.F_IKSTAT)
        try:
            kuka.raise_for(code, b(FK.F_PEND).copy())
        except SafetyStop as exc:
            return exc
        raise AssertionError(f"compiled KUKA IK code {code} without a SafetyStop")

    @property
    def last_tau(self) -> np.ndarray:
        return self.w.block(K.B_LAST)

    # ------------------------------------------------------------------ the cycle
    def make_step(self, marks: np.ndarray | None = None):
        """The per-cycle function: (t_s, row) -> the supervisor's code. With ``marks`` (int64,
        len(stages) - 2) it also writes the perf_counter_ns at the end of each stage but the last two."""
        plant, w, fx = self.plant, self.w, self.fx
        ws, ix, blk = w.ws, w.ix, w.block
        pm, pd = self.fm.model, self.fm.data
        q_pin, v_pin = self.q_pin, self.v_pin
        q, ref_twist = blk(K.B_Q), blk(K.B_RTW)
        sv = self.supervisor
        warn, warn_mask = sv.warn, sv.warn_mask
        traj = self.traj
        im, idata, iq = plant.integrator.model, plant.integrator.data, blk(FK.F_IQPIN)
        centroidal = pin.computeCentroidalMap
        com0 = idata.com[0]  # a view of Pinocchio's data.com[0], which computeCentroidalMap rewrites in place
        gravity = plant.gravity
        if gravity is not None:  # its gravity Motion holds R^T g already (lab_sense_into writes it)
            g_model, g_data, generalized_gravity = gravity.model, gravity.data, pin.computeGeneralizedGravity
        all_terms = pin.computeAllTerms
        base, law, finish = FK.base_into, FK.law_into, FK.lab_finish_into
        ref_sample = self.ref_sample
        sampled = ref_sample is not None
        rpos, rrot, racc = blk(K.B_RPOS), blk(K.B_RROT).reshape(3, 3), blk(K.B_RACC)
        period = plant.kuka.cmd.period
        kuka_ik = FK.kuka_ik_into
        fl = self.fl
        perf = time.perf_counter_ns
        cyc = self
        contact = self.side
        if contact is not None:
            c_base, c_command_record, c_step_sense = contact.base_state, contact.command_record, contact.step_sense

        def step(t_s, row):
            k = cyc._k
            if contact is None:
                A = centroidal(im, idata, iq)
            if gravity is not None:  # GravityCompensation.__call__ (R^T g set by the sensing pass) into Data.g
                generalized_gravity(g_model, g_data, q)
            if marks is not None:
                marks[0] = perf()
            if contact is not None:  # the contact side's base_state (its own Pinocchio calls), then (q, v)
                c_base(t_s, k)
            else:
                if k == 0:
                    cyc._sample0()
                base(ws, ix, fx, A, com0, k > 0)
            if marks is not None:
                marks[1] = perf()
            all_terms(pm, pd, q_pin, v_pin)  # law_into reads the tool's placement, J and J' v from its Data
            if marks is not None:
                marks[2] = perf()
            if sampled:  # a client's Python reference (it reads the plant, not the reduction)
                r = ref_sample(t_s)
                rpos[:], rrot[:], ref_twist[:], racc[:] = r.pos_m, r.rot, r.twist, r.accel
            law(ws, ix, fx, traj, t_s, fl, sampled)
            if marks is not None:
                marks[3] = perf()
            if k % period == 0:  # the KUKA IK at its period (KukaRig.command's send cycle), compiled
                ik_code = kuka_ik(ws, ix, fx)
                if ik_code:  # the KUKA cannot follow: recorded, then a controlled stop
                    cyc.refused = cyc._ik_refusal(ik_code)
            if contact is not None:  # the client KUKA (not after the servicer's refusal), the contact columns
                c_command_record(k, row)
            if marks is not None:
                marks[4] = perf()
            code = finish(ws, ix, fx, row, warn, warn_mask, t_s, k)
            if contact is not None and code < 0 and cyc.refused is None:
                c_step_sense()  # the bumper's wrench, the lab's step, the sensing (facility_contact)
            cyc._k = k + 1
            return code

        return step


def _python_references() -> tuple:
    from controllers.capture_hold import HoldAtCapture
    from controllers.relative_trajectory import TargetRelativeTrajectory

    return (HoldAtCapture, TargetRelativeTrajectory)

