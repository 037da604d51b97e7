"""The reference plant's cycle in compiled form: which runs it takes, and its set-up.

``reference_cycle(plant, controller, trajectory, supervisor)`` returns a
``ReferenceCycle`` when every stage of the run has a compiled form, else the reason it
has not (the loop then runs the readable stages; the summary's ``cycle`` block says
which ran and why). Compiled so far: the reference plant without faults, with or without
the LWR's Stribeck friction (facility.compiled.friction_kernels), rigid or flexible joints, the built-in JT and FL laws, the minimum-jerk
reference (and the hold at capture around it), the supervisor; with ``arm.tool``, a client (its body, the probe's contact,
the bumper, the gripper) and a target-relative reference through the contact stages
(facility.compiled.contact). The Pinocchio calls stay Python calls, the readable
controller's: computeAllTerms, updateFramePlacement, getFrameJacobian (and, for FL,
forwardKinematics + getFrameClassicalAcceleration for J' v).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from facility.compiled import kernels as K
from facility.compiled.layout import Workspace, pack_trajectory

__all__ = ["ReferenceCycle", "reference_cycle", "load_arm_and_law"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _replaced(obj, names: tuple[str, ...]) -> str | None:
    """The first of ``names`` whose method on ``obj`` is not its class hierarchy's own
    definition (patched on the instance or the class, e.g. a test's monkeypatch, or a
    subclass's override): the compiled cycle does not run it, so such a run stays readable."""
    for name in names:
        if name in vars(obj) if hasattr(obj, "__dict__") else False:
            return name
        fn = getattr(type(obj), name, None)
        owner = next((c for c in type(obj).__mro__ if name in vars(c)), None)
        if fn is None or owner is None or getattr(fn, "__qualname__", "") != f"{owner.__name__}.{name}" \
                or getattr(fn, "__module__", "") != owner.__module__:
            return name
    return None


_PLANT_STAGES = ("sense", "base_state", "actuate", "command", "step", "record_extra", "extra_channels")
_CONTROLLER_STAGES = ("__call__", "torque")


def reference_cycle(plant, controller, trajectory, supervisor):
    """A ``ReferenceCycle`` for this run, or a string saying why the run has none."""
    from controllers.feedback_linearization import FeedbackLinearizationController
    from controllers.jacobian_transpose import JacobianTransposeController
    from controllers.trajectory import MinimumJerkTrajectory
    from facility.plants.reference import ReferencePlant

    if not isinstance(plant, ReferencePlant):
        return f"the {plant.name} plant has no compiled cycle yet"
    if supervisor is None:
        return "no supervisor"
    if plant.faults is not None:
        return "faults has no compiled form yet"
    if plant._friction is not None:
        from facility.friction import StribeckFriction

        if type(plant._friction) is not StribeckFriction or _replaced(plant._friction, ("apply",)) is not None:
            return "the Stribeck friction's apply is not its own (patched or overridden): the readable stages run it"
    if type(controller) not in (JacobianTransposeController, FeedbackLinearizationController):
        return f"controller {getattr(controller, 'name', type(controller).__name__)!r} is not a built-in law (Python speed)"
    from controllers.capture_hold import HoldAtCapture
    from controllers.relative_trajectory import TargetRelativeTrajectory
    from facility.compiled.contact import contact_reason, hold_reason

    hold_stages = ()
    if type(trajectory) is HoldAtCapture:  # the hold at capture around the waypoints' reference
        why = hold_reason(plant, trajectory, _replaced)
        if why is not None:
            return why
        hold_stages = ((trajectory, ("sample", "_latch")), (plant, ("gripper_closed", "servicer_state")))
        inner = trajectory.inner
    else:
        inner = trajectory
    if type(inner) not in (MinimumJerkTrajectory, TargetRelativeTrajectory):
        return f"reference {type(inner).__name__} has no compiled form yet"
    why = contact_reason(plant, inner, _replaced)
    if why is not None:
        return why
    for obj, names in ((plant, _PLANT_STAGES), (controller, _CONTROLLER_STAGES), (controller.model, ("update",)),
                       (inner, ("sample",))) + hold_stages:
        name = _replaced(obj, names)
        if name is not None:
            return f"{type(obj).__name__}.{name} is not its own (patched or overridden): the readable stages run it"
    if controller.model.n != 7 or controller.model.model.nv != 13:
        return "the compiled cycle is written for the 7-joint LWR on a free-flying base"
    return ReferenceCycle(plant, controller, trajectory, supervisor)


def load_arm_and_law(w: Workspace, lwr, controller, fl: bool, supervisor) -> None:
    """The parts of the workspace both plants' cycles fill alike: the LWR's MjData addresses,
    joint kind and torque loop (or torque limits), the law's gains (JT eq. 11, FL eq. 15) and
    null-space damping, the supervisor's row bounds and group limits."""
    ix, b = w.ix, w.block
    w.set_addresses(K.I_QQ, lwr.q_adr)
    w.set_addresses(K.I_QV, lwr.v_adr)
    w.set_addresses(K.I_ACT, lwr.act)
    ix[K.I_FLEX] = int(lwr.flexible)
    ix[K.I_LAW] = K.LAW_FL if fl else K.LAW_JT
    if lwr.flexible:
        w.set_addresses(K.I_TQ, lwr.th_adr)
        w.set_addresses(K.I_TV, lwr.thd_adr)
        b(K.B_K)[:] = lwr.K
        tl = lwr.torque_loop
        b(K.B_KTDT)[:] = (tl.kt, tl.dt_s)
        b(K.B_LIM)[:] = tl.limit_Nm
    else:
        b(K.B_LIM)[:] = lwr.tau_limit_Nm
    if fl:
        b(K.B_KP)[:], b(K.B_KD)[:], b(K.B_MINV)[:] = controller.K_p, controller.K_d, controller.M_inv
    else:
        b(K.B_KP)[:], b(K.B_KD)[:] = controller.K_P, controller.K_D
    b(K.B_DN)[:] = controller.D_n
    b(K.B_LO)[:], b(K.B_HI)[:] = supervisor.lo, supervisor.hi
    b(K.B_GLIM)[:], b(K.B_GGAIN)[:] = supervisor.group_limits, supervisor.group_gains


class ReferenceCycle:
    """The compiled cycle of one reference-plant run (facility.compiled.kernels).

    It reads and writes the plant's own MjData, and the workspace holds what the readable
    stages keep in the plant's Measurement, the controller's model and output: ``sync``
    copies those back (before a controlled stop, which runs the readable stages).
    """

    path = "compiled"
    stages = ("python_glue", "pinocchio", "compiled_passes", "viewer")

    def __init__(self, plant, controller, trajectory, supervisor) -> None:
        from controllers.feedback_linearization import FeedbackLinearizationController
        from facility.compiled.mjc import mj_step_fn, mju_quat2mat_fn

        self.plant, self.controller, self.trajectory, self.supervisor = plant, controller, trajectory, supervisor
        m, d = plant.model, plant.data
        lwr = plant.lwr
        fm = controller.model
        self.fm = fm
        self.fl = isinstance(controller, FeedbackLinearizationController)
        w = Workspace(7, len(supervisor.columns), supervisor.groups)
        self.w = w
        ix, b = w.ix, w.block
        load_arm_and_law(w, lwr, controller, self.fl, supervisor)
        ix[K.I_FQ], ix[K.I_FV] = plant._free_q, plant._free_v
        self.friction = None  # facility.compiled.friction_kernels: the arm's Stribeck friction, by its table's address
        if plant._friction is not None:
            from facility.compiled.friction_kernels import FrictionTable

            self.friction = FrictionTable(plant._friction, m, d)
            ix[K.I_FRIC] = self.friction.address
        self.q_pin, self.v_pin = b(K.B_QPIN), b(K.B_VPIN)
        self.M_pin, self.nle = fm.data.M, fm.data.nle  # views Pinocchio writes in place (checked in tests)
        self.qpos, self.qvel, self.ctrl = d.qpos, d.qvel, d.ctrl
        from facility.compiled.cfunc import address_of

        # by address (facility.compiled.cfunc): a ctypes function object as an argument costs ~2 us of dispatch
        self.step_fn, self.quat2mat = address_of(mj_step_fn()), address_of(mju_quat2mat_fn())
        self.m_addr, self.d_addr = m._address, d._address
        # the hold at capture (controllers.capture_hold.HoldAtCapture): its inner reference runs until the latch
        self.hold = trajectory if hasattr(trajectory, "inner") else None
        inner = trajectory if self.hold is None else trajectory.inner
        self.relative = hasattr(inner, "relative")  # controllers.relative_trajectory.TargetRelativeTrajectory
        self.traj = pack_trajectory(inner.relative if self.relative else inner)
        self._zeros_nv = np.zeros(fm.model.nv)
        self._zeros6 = np.zeros(6)  # the JT law's unused J' v (reference_pass.free_pass's drift argument)
        self.fx, self.px, self.fx_addr = None, None, 0  # reference_pass's tables and fx's address (make_step)
        self.cycle_us_column = 55 + (14 if lwr.flexible else 0)  # the row's first column after the readable ones
        self.contact = None  # facility.compiled.contact: a client, arm.tool or a target-relative reference
        if plant.client is not None or plant.tool is not None or self.relative:
            from facility.compiled.contact import ContactStages

            self.contact = ContactStages(plant, self.cycle_us_column, self.relative)
            if self.hold is not None and plant.gripper is not None:  # without a gripper the hold never latches
                self.contact.set_hold(self.hold)
            self.cycle_us_column += self.contact.n_extra
        self.n_extra = 0 if self.contact is None else self.contact.n_extra

    def sense(self) -> None:
        """The first cycle's sensing (later ones are the end of the compiled pass)."""
        K.sense_into(self.w.ws, self.w.ix, self.qpos, self.qvel, self.ctrl, self.quat2mat)
        if self.contact is not None:
            self.contact.sense()

    def sync(self, row_code: int | None = None) -> None:
        """Copy the workspace back into the readable objects: the plant's Measurement, the
        controller's output and model (M, J*, ...), the supervisor's info of ``row_code``."""
        b, meas, out, fm = self.w.block, self.plant.meas, self.controller.out, self.fm
        meas.q_rad[:], meas.qd_radps[:] = b(K.B_Q), b(K.B_QD)
        meas.theta_rad[:], meas.thetad_radps[:] = b(K.B_TH), b(K.B_THD)
        meas.tau_sensor_Nm[:], meas.tau_sensor_dot[:] = b(K.B_TS), b(K.B_TSD)
        out.tau_Nm[:], out.error[:] = b(K.B_TAU), b(K.B_ERR)
        out.ee_pos_m[:], out.ee_rot[:] = b(K.B_EEP), b(K.B_EER).reshape(3, 3)
        fm.q[:], fm.v[:] = self.q_pin, self.v_pin
        for name, blk in (("M", K.B_M), ("X", K.B_X), ("J_star", K.B_JS), ("H_star", K.B_HS), ("C_star", K.B_CS),
                          ("L_b", K.B_LB), ("L_s", K.B_LS), ("ee_pos_m", K.B_EEP), ("ee_rot", K.B_EER),
                          ("ee_twist", K.B_EET), ("base_rot", K.B_BROT)):
            arr = getattr(fm, name)
            arr[...] = b(blk).reshape(arr.shape)
        fm._Lambda = None
        if self.contact is not None:
            self.contact.sync()
        if row_code is not None:
            self.supervisor.info[:] = b(K.B_INFO)

    def latch(self, t_s: float) -> None:
        """The hold at capture's latching cycle (the gripper closed at this cycle's sensing): the readable
        HoldAtCapture.sample at ``t_s``, on this cycle's state as the readable base_state leaves it for
        ``plant.servicer_state`` (the tool's measured pose, once), then its held pose into the contact workspace."""
        from controllers.free_floating import ServicerState

        b = self.w.block
        self.plant._state = ServicerState(base_pos_m=b(K.B_BPOS).copy(), base_quat_wxyz=b(K.B_BQUAT).copy(),
                                          base_lin_vel_mps=b(K.B_BLIN).copy(), base_ang_vel_radps=b(K.B_BANG).copy(),
                                          q_rad=b(K.B_Q).copy(), qd_radps=b(K.B_QD).copy())
        self.hold.sample(t_s)
        self.contact.latched(self.hold)

    @property
    def last_tau(self) -> np.ndarray:
        return self.w.block(K.B_LAST)

    def _pass_table(self) -> np.ndarray:
        """facility.compiled.reference_pass's ``fx`` for this run: the machine code of every kernel the pass calls,
        for the argument types the Python stages pass them (Pinocchio's own outputs, the workspace's views,
        MjData's arrays: the types the pass passes), and MjData's arrays."""
        from controllers.kernels import feedback_linearization_law, jacobian_transpose_law, reduce_free_floating
        from facility.compiled import contact_kernels as CK
        from facility.compiled import reference_pass as RP
        from facility.compiled.cfunc import jitted_address as at

        blk, pm, pd, fid = self.w.block, self.fm.model, self.fm.data, self.fm.ee_frame_id
        ws, ix, nv, n = self.w.ws, self.w.ix, pm.nv, self.fm.n
        self.px = px = np.zeros(RP.PX_SIZE)  # the pass's tool Jacobian and pose (reference_pass._frame_terms)
        J = px[RP.PX_J:RP.PX_J + 6 * nv].reshape(6, nv)  # the views the pass passes (C-ordered 6 x nv, 4 x 4)
        H = px[RP.PX_H:RP.PX_H + 16].reshape(4, 4)
        M, J_star, L_s = blk(K.B_M).reshape(nv, nv), blk(K.B_JS).reshape(6, n), blk(K.B_LS).reshape(n, n)
        v = {b: blk(b) for b in (K.B_EET, K.B_RTW, K.B_RACC, K.B_ERR, K.B_KP, K.B_KD, K.B_MINV, K.B_DN, K.B_QD, K.B_TAU)}
        sv, d = self.supervisor, self.plant.data
        row = np.zeros(self.cycle_us_column + 1)
        ints = (self.step_fn, self.quat2mat, self.m_addr, self.d_addr)
        kern = {RP.X_REDUCE: at(reduce_free_floating, (self.M_pin, self.nle, J, M, blk(K.B_X).reshape(6, n), J_star,
                                                       blk(K.B_HS).reshape(n, n), blk(K.B_CS),
                                                       blk(K.B_LB).reshape(6, 6), L_s)),
                RP.X_TASK: at(K.task_into, (ws, ix, J, H, self.traj, 0.0))}
        if self.fl:
            kern[RP.X_LAW] = at(feedback_linearization_law, (
                J_star, L_s, M, self.nle, J, self._zeros6, v[K.B_EET], v[K.B_RTW], v[K.B_RACC], v[K.B_ERR],
                v[K.B_KP], v[K.B_KD], v[K.B_MINV], v[K.B_DN], v[K.B_QD], v[K.B_TAU]))
        else:
            kern[RP.X_LAW] = at(jacobian_transpose_law, (J_star, L_s, v[K.B_EET], v[K.B_RTW], v[K.B_ERR], v[K.B_KP],
                                                         v[K.B_KD], v[K.B_DN], v[K.B_QD], v[K.B_TAU]))
        cs = self.contact
        if cs is None:
            kern[RP.X_ACT] = at(K.actuate_step_into, (ws, ix, self.qpos, self.qvel, self.ctrl, row, sv.warn,
                                                      sv.warn_mask, 0.0) + ints, "int64")
            fx = RP.pass_table(self.plant.model, d, sv.warn, sv.warn_mask, kern, self.step_fn, self.quat2mat,
                               self.traj)
            RP.bind_tables(fx, px, pm, pd, fid, ws, ix)
            return fx
        cws, cix = cs.cws, cs.cix
        if self.relative:
            kern[RP.X_TASKREL] = at(CK.task_relative_into, (ws, ix, cws, cix, J, H, self.traj, 0.0, cs.site_xpos,
                                                           cs.site_xmat))
        if self.hold is not None:
            kern[RP.X_TASKHELD] = at(CK.task_held_into, (ws, ix, cws, cix, J, H))
        kern[RP.X_CSTEP] = at(CK.contact_step_into, (
            ws, ix, cws, cix, self.qpos, self.qvel, self.ctrl, row, sv.warn, sv.warn_mask, 0.0) + ints + (
            cs.xfrc, cs.xpos, cs.xmat, cs.xipos, cs.site_xpos, cs.site_xmat, cs.time_v, cs.cfn), "int64")
        fx = RP.pass_table(self.plant.model, d, sv.warn, sv.warn_mask, kern, self.step_fn, self.quat2mat,
                           self.traj, (cs.fwd, cs.objvel), cs.time_v)
        RP.bind_tables(fx, px, pm, pd, fid, ws, ix, cws, cix)
        return fx

    def make_step(self, marks: np.ndarray | None = None):
        """The per-cycle function: (t_s, row) -> the supervisor's code. With ``marks`` (int64 (2,))
        it also writes the perf_counter_ns after the reference sample and after the Pinocchio calls.

        One Pinocchio call (computeAllTerms; FL adds the frame placement, forwardKinematics and the classical
        acceleration for J' v), then one compiled call (facility.compiled.reference_pass) on the tables at
        ``fx_addr``: ``free_pass``, or ``contact_pass`` with the Python glue of the contact stages
        (ContactStages.after) on the cycles that need it. The tool frame's placement and Jacobian are the pass's
        (reference_pass._frame_terms, from Data.oMi and Data.J), not two more Python calls."""
        from facility.compiled import reference_pass as RP

        self.fx = fx = self._pass_table()
        self.fx_addr = fxa = int(fx.ctypes.data)  # fx and px live as long as the cycle (self.fx, self.px)
        pm, pd, fid = self.fm.model, self.fm.data, self.fm.ee_frame_id
        q_pin, v_pin = self.q_pin, self.v_pin
        all_terms, placement = pin.computeAllTerms, pin.updateFramePlacement
        fk, acc = pin.forwardKinematics, pin.getFrameClassicalAcceleration
        zeros_nv, zeros6 = self._zeros_nv, self._zeros6
        perf = __import__("time").perf_counter_ns
        cs = self.contact
        fl = self.fl
        if cs is None:
            run = RP.free_pass

            def free_step(t_s, row):
                if marks is not None:
                    marks[0] = perf()
                all_terms(pm, pd, q_pin, v_pin)
                drift = zeros6
                if fl:  # J' v (FreeFloatingModel.drift_acceleration), which reads Data.oMf: placed first
                    placement(pm, pd, fid)
                    fk(pm, pd, q_pin, v_pin, zeros_nv)
                    drift = acc(pm, pd, fid, _LWA).vector
                if marks is not None:
                    marks[1] = perf()
                return run(fxa, drift, row, t_s)

            return free_step
        run = RP.contact_pass
        latch = self.latch
        data, probe = cs.d, cs.probe

        def contact_step(t_s, row):
            if cs.pending:  # this cycle's contacts or the gripper's closing (ContactStages.defer)
                cs.after()
                if cs.latch_due:  # the gripper closed now: the hold at capture latches (HoldAtCapture._latch)
                    latch(t_s)
            if marks is not None:
                marks[0] = perf()
            all_terms(pm, pd, q_pin, v_pin)
            drift = zeros6
            if fl:  # as free_step
                placement(pm, pd, fid)
                fk(pm, pd, q_pin, v_pin, zeros_nv)
                drift = acc(pm, pd, fid, _LWA).vector
            if marks is not None:
                marks[1] = perf()
            code = run(fxa, drift, row, t_s)
            if code < -1 or (code == -1 and probe and data.ncon):
                cs.defer(code)
                return -1
            return code

        return contact_step
