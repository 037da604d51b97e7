"""The facility plant: the lab in MuJoCo, the virtual base, the KUKA following it (Fig. 8).

Per 1 ms cycle (the loop calls the stages in this order):
    sense      LWR link/motor encoders, joint torque sensors, KUKA encoders; with
               arm.tool the wrist F/T sensor, compensated for the tool (facility.tool);
               with a client the client KUKA and its flange F/T sensor, compensated for
               the mockup (facility.client_robot).
    base_state the virtual satellite base, integrated from the measured q, qd
               (facility.base_integrator) and, with the wrist F/T sensor and
               wrench feedback, the measured tool wrench (eq. 1 with F_e); the
               controller sees it with q, qd; with a client the virtual client
               (facility.client.virtual) from the flange wrench, and the gripper.
    actuate    controller torque + ground gravity compensation g(q, R_lab_base)
               -> LWR joint torque loop (flexible) -> motor torques.
    command    every KUKA period: virtual base pose -> flange pose in the lab ->
               KUKA IK -> command interface (period, delay, interpolation);
               every cycle: the KUKA joint servo tracks the delivered command; with a
               client the same for the client KUKA from the virtual client (both KUKAs
               are facility.kuka_ik.rig.KukaRig instances).
    step       mj_step of the lab.

Inertial-to-lab mapping (documented in docs/architecture.md): at t = 0 the LWR base
of the virtual servicer (satellite pose x mount) is mapped onto the LWR base in the lab
with the KUKA at home, so T_lab_inertial = T_lab_lwrbase(0) T_inertial_lwrbase(0)^-1;
from then on the KUKA must place the LWR base at T_lab_inertial T_inertial_lwrbase(t),
and, with a client, the client KUKA the mockup at T_lab_inertial T_inertial_client(t)
(one map for both: their relative pose in the lab is the orbit's; docs/contact.md).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin

from controllers.free_floating import ServicerState
from facility.base_integrator import VirtualBaseIntegrator
from facility.errors import ModelError, SafetyStop
from facility.faults.injector import make_injector
from facility.gravity_comp import GravityCompensation
from facility.kuka_ik.kernels import flange_target_into
from facility.kuka_ik.rig import KukaRig, se3 as _se3
from facility.friction import make_stribeck
from facility.models import (
    KUKA_PREFIX,
    LWR_BASE_BODY,
    LWR_PREFIX,
    N_JOINTS,
    TOOL_BODY,
    TOOL_SITE,
    JointParams,
    MountPose,
    SatelliteParams,
    ToolParams,
    compile_spec,
    lab_spec,
    pinocchio_lwr,
    pinocchio_servicer,
)
from facility.kernels import pose_chain_into
from facility.plants.base import Measurement, MujocoPlant
from facility.plants.lwr_io import LwrIO
from facility.client_robot.rig import CLIENT_FACILITY_CHANNELS
from facility.passivity.port import record_beta
from facility.tool.ft_sensor import FT_CHANNELS, WristFT

__all__ = ["FacilityPlant", "KUKA_JOINTS"]

KUKA_JOINTS = tuple(f"kuka_a{i}" for i in range(1, 7))
# With a client, the servicer KUKA's default start: kuka.xml's keyframe home with A6 at
# -90 deg, so the servicer's x axis (where issue 12's clients lie, ahead of the arm) is
# the lab's +y, horizontal, instead of -z (into the floor); docs/contact.md.
KUKA_HOME_CLIENT_DEG = (0.0, -80.0, 110.0, 0.0, -30.0, -90.0)


def led_state(state: ServicerState, lead_s: float) -> ServicerState:
    """The virtual base ``lead_s`` [s] ahead at its current twist (inertial): p + lead v,
    R exp(lead w) (the rotation's exact constant-rate step, w inertial); joints as given."""
    q = state.base_quat_wxyz
    R = pin.exp3(lead_s * np.asarray(state.base_ang_vel_radps, float)) @ pin.Quaternion(q[0], q[1], q[2], q[3]).normalized().matrix()
    qn = pin.Quaternion(R)
    return ServicerState(np.asarray(state.base_pos_m, float) + lead_s * np.asarray(state.base_lin_vel_mps, float),
                         np.array([qn.w, qn.x, qn.y, qn.z]), state.base_lin_vel_mps, state.base_ang_vel_radps,
                         state.q_rad, state.qd_radps)


class FacilityPlant(MujocoPlant):
    """The emulated OOS-SIM facility, driven by the same loop and controller as orbit."""

    name = "facility"

    def __init__(self, satellite: SatelliteParams, mount: MountPose, joints: JointParams,
                 q0_rad: np.ndarray, torque_loop_gains: tuple[float, float] | None, cfg,
                 dt_s: float = 0.001, faults: tuple = (), seed: int = 0, tool: ToolParams | None = None,
                 wrench_feedback: bool = False, initial_momentum=None, client=None) -> None:
        self.joints = joints.kind
        self.flexible = joints.kind == "flexible"
        self.cfg = cfg
        self.dt_s = dt_s
        self.tool = tool
        self.spec = lab_spec(joints, tool=tool)
        self.client_cfg = client
        if client is not None:  # the client's KUKA, the mockup and its F/T sensor (facility.client_robot)
            from facility.client_robot.mockup import add_client_robot

            add_client_robot(self.spec, cfg.client_robot, client.params(), tool,
                             None if client.gripper is None else client.gripper.grasp_point_m)
        self.spec.option.timestep = dt_s
        self.model = compile_spec(self.spec)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.lwr = LwrIO(m, self.flexible, torque_loop_gains if self.flexible else None)
        self.tau_limit_Nm = self.lwr.tau_limit_Nm
        self._friction = make_stribeck(m, self.lwr, joints, dt_s)
        self._lwr_base_id = m.body(LWR_PREFIX + LWR_BASE_BODY).id
        # --- the servicer's KUKA (facility.kuka_ik.rig): addresses, servo, IK, command interface
        max_extra_delay = sum(f.extra_periods for f in faults if f.type == "kuka_command_delay")
        self.kuka = KukaRig(m, KUKA_PREFIX, cfg, dt_s, self._kuka_home(), max_extra_delay_periods=max_extra_delay)
        self.kin, self.ik, self.cmd = self.kuka.kin, self.kuka.ik, self.kuka.cmd
        self._q_kuka_home = self.kuka.q_home
        self.kuka_lead_s = float(cfg.kuka_lead_s)  # issue 13: the command path's latency compensation (flange_target)
        self.servicer_model = pinocchio_servicer(satellite, mount, tool)
        self.integrator = VirtualBaseIntegrator(self.servicer_model, dt_s, mode=cfg.base_integrator,
                                                initial_momentum=np.asarray(cfg.initial_momentum if initial_momentum is None
                                                                            else initial_momentum, float))
        self.gravity = GravityCompensation(pinocchio_lwr(tool)) if cfg.gravity_compensation else None
        # The wrist F/T sensor (facility.tool.ft_sensor) and, with wrench feedback, its
        # compensated wrench in inertial axes for the base integrator (eq. 1 with F_e).
        self.ft = WristFT(m, tool) if tool is not None and tool.ft_sensor else None
        if wrench_feedback and self.ft is None:
            raise ModelError("wrench feedback needs the wrist F/T sensor (arm.tool with ft_sensor: true)")
        self.wrench_feedback = bool(wrench_feedback)
        self._wrench_i = np.zeros(6) if self.wrench_feedback else None
        w, x, y, z = mount.quat_wxyz
        self.T_sat_mount = _se3(mount.pos_m, pin.Quaternion(w, x, y, z).normalized().matrix())
        self.meas = Measurement(N_JOINTS)
        self.kuka_q, self.kuka_q_cmd, self.kuka_qd = self.kuka.q, self.kuka.q_cmd, self.kuka.qd
        self._tau_d = np.zeros(N_JOINTS)
        self._lab_pos = np.zeros(3)
        self._lab_rot = np.eye(3)
        self._state: ServicerState | None = None
        self._flange_pos = self.kuka.flange_pos
        self.client = None
        self.bumper = None
        if client is not None:
            from facility.client_robot.rig import ClientSide

            self.client = ClientSide(m, self.data, client, cfg.client_robot, cfg, dt_s)
        self.reset(q0_rad)
        if client is not None and client.bumper is not None:  # issue 13: the bumper fixed in the lab
            from facility.client.bumper import Bumper

            # Its face is given in the inertial frame; T_lab_inertial is fixed, so it stands still in the lab.
            self.bumper = Bumper(m, client.bumper, dt_s, (self.T_lab_inertial.rotation, self.T_lab_inertial.translation),
                                 stale_steps=1)
        self._port = None if self.client is None else self.client.passivity  # issue 13: the client F/T port
        # issue 13 item 3: facility.passivity.integrator -> columns passivity_beta_J, passivity_beta
        self._passive_integrator = self.client is not None and self.client.virtual.integrator == "passive"
        # When the contact is between the two virtual bodies (no bumper fixed in inertial space) the
        # port is a two-body one: the relative velocity at the servicer's tool point, the delay
        # controller's force an equal and opposite pair there, its servicer half applied to the
        # base integrator's momentum in the same cycle, so the virtual total momentum is conserved
        # to rounding (docs/passivity.md section 7c). It needs the wrist wrench's tool point.
        self._pc_react = (self._port is not None and self.bumper is None
                          and self._wrench_i is not None and self.ft is not None)
        if self._pc_react:
            self._port.bind_pair(self.client.virtual, self.client.lab_pos, self.client.lab_rot)
            self._tool_site_id = m.site(LWR_PREFIX + TOOL_SITE).id
            self._p_tool_virtual = np.zeros(3)
            self._p_tool_lab = np.zeros(3)
        self._energy_rule_armed = True
        # Fault injection (facility.faults): None without runtime faults, and every hook is skipped.
        tool_site = m.site(LWR_PREFIX + TOOL_SITE).id
        # The tool wrench acts on the tool body if there is one, so the F/T sensor feels it.
        tool_body = m.body(LWR_PREFIX + TOOL_BODY).id if tool is not None else m.site_bodyid[tool_site]
        self.faults = make_injector(faults, seed=seed, dt_s=dt_s, model=m, lwr=self.lwr,
                                    tool_body=tool_body, tool_site=tool_site,
                                    R_world_inertial=self.T_lab_inertial.rotation)
        self._sensor_faults = self.faults if self.faults is not None and self.faults.has_sensor_faults else None
        self._step_faults = self.faults if self.faults is not None and self.faults.has_step_faults else None
        self._kuka_faults = self.faults if self.faults is not None and self.faults.has_kuka_faults else None
        self._ft_faults = self.faults if self.faults is not None and self.faults.has_ft_faults else None
        if self.client is not None and self.faults is not None:
            self.client.ft_faults = self.faults.client_ft  # None without faults of the flange sensor

    @classmethod
    def from_scenario(cls, scn, satellite, mount, joints, q0_rad):
        tl = scn.arm.torque_loop
        tool = None if scn.arm.tool is None else scn.arm.tool.params()
        return cls(satellite, mount, joints, q0_rad, (tl.kt, tl.dt_s), scn.facility, dt_s=scn.dt_s,
                   faults=scn.faults, seed=scn.seed, tool=tool, wrench_feedback=scn.wrench_feedback,
                   initial_momentum=scn.servicer_initial_momentum, client=scn.client)

    def _kuka_home(self) -> np.ndarray:
        if self.cfg.kuka_home_deg is not None:
            return np.deg2rad(np.asarray(self.cfg.kuka_home_deg, float))
        if self.client_cfg is not None:
            return np.deg2rad(KUKA_HOME_CLIENT_DEG)
        from facility.kuka_ik import KUKA_HOME_Q_RAD

        return KUKA_HOME_Q_RAD.copy()

    # ----------------------------------------------------------------- set-up
    def reset(self, q0_rad: np.ndarray) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        if getattr(self, "bumper", None) is not None:
            self.bumper.reset()
        self.kuka.place(d)
        self.lwr.place(d, q0_rad)
        self.kuka.servo_gains(m, d)
        # Start in static equilibrium: with gravity compensation on, the motors already
        # hold the arm, and on flexible joints the springs are pre-loaded by g(q0).
        mujoco.mj_forward(m, d)
        rot0 = d.xmat[self._lwr_base_id].reshape(3, 3)
        if self.flexible and self.gravity is not None:
            self.lwr.place(d, q0_rad, spring_torque_Nm=self.gravity(q0_rad, rot0))
            mujoco.mj_forward(m, d)
        self.kuka.reset(d)
        self.T_lab_kukabase = self.kuka.T_lab_base
        if not self.kuka._base_at_origin:
            # The recorded flange position (and the workspace box) are in the KUKA base frame.
            raise ModelError("kuka_lwr_target.xml: the KUKA base must sit at the lab origin, axes aligned")
        T_lab_base0 = _se3(d.xpos[self._lwr_base_id], d.xmat[self._lwr_base_id])
        fs = self.kuka.flange_site
        T_lab_flange0 = _se3(d.site_xpos[fs], d.site_xmat[fs])
        self.T_flange_lwrbase = T_lab_flange0.actInv(T_lab_base0)
        # The virtual satellite starts at the inertial origin, axes aligned.
        T_inertial_base0 = self.T_sat_mount
        self.T_lab_inertial = T_lab_base0 * T_inertial_base0.inverse()
        self.T_inertial_lab = self.T_lab_inertial.inverse()
        self._T_lab_kukabase_inv = self.kuka.T_base_lab
        self._T_mount_inv = self.T_sat_mount.inverse()
        self._R_il, self._p_il = self.T_inertial_lab.rotation.copy(), self.T_inertial_lab.translation.copy()
        self._R_mi, self._p_mi = self._T_mount_inv.rotation.copy(), self._T_mount_inv.translation.copy()
        self._T_lwrbase_flange = self.T_flange_lwrbase.inverse()
        ft_A, ft_B = self._T_lab_kukabase_inv * self.T_lab_inertial, self.T_sat_mount * self._T_lwrbase_flange
        self._ft_A_R, self._ft_A_p = ft_A.rotation.copy(), ft_A.translation.copy()  # flange_target's fixed ends
        self._ft_B_R, self._ft_B_p = ft_B.rotation.copy(), ft_B.translation.copy()
        self.integrator.reset(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), q0_rad, np.zeros(N_JOINTS))
        st = self.integrator.state
        if np.any(st.base_lin_vel_mps) or np.any(st.base_ang_vel_radps):
            self._start_moving(st)
        if self.client is not None:  # the client's KUKA where the mockup renders the client's start
            self.client.place(m, d, self.T_lab_inertial)
            self.client.servo_gains(m, d)
            mujoco.mj_forward(m, d)
            self.client.reset(m, d)
        if self.ft is not None or self.client is not None:
            self._held_sensors()

    def _held_sensors(self) -> None:
        """Row 0's F/T readings with the robots held at t = 0 (qacc = 0, through mj_inverse),
        not those of the reset's forward pass, which ran with ctrl = 0 (every axis falling)
        before any torque was commanded: the raw wrist and flange readings of row 0 then
        carry the tool's and the mockup's weight as every later row does. Only the sensors and
        the accelerations MuJoCo derives change; its warm start is restored, so step 0 (whose
        mj_step evaluates the state again with the commanded torques) is unchanged."""
        m, d = self.model, self.data
        warm = d.qacc_warmstart.copy()
        d.qacc[:] = 0.0
        mujoco.mj_inverse(m, d)
        d.qacc_warmstart[:] = warm

    def _start_moving(self, st: ServicerState) -> None:
        """A tumbling start: the KUKA moves from row 0 with the flange twist the virtual
        base's initial twist implies (through T_lab_inertial and the rigid flange-adapter-
        LWR base), its joints at the velocities J(q_home)^-1 of that twist, and its command
        interface ramping along them (without it the KUKA starts at rest under a turning
        base and its servo lags ~0.1 s: docs/contact.md)."""
        m, d = self.model, self.data
        R_li = self.T_lab_inertial.rotation
        w_lab = R_li @ st.base_ang_vel_radps
        v_com_lab = R_li @ st.base_lin_vel_mps  # the satellite COM (the inertial origin at t = 0)
        fs = self.kuka.flange_site
        p_com_lab = self.T_lab_inertial.translation  # satellite COM at t = 0, lab frame
        v_flange_lab = v_com_lab + np.cross(w_lab, d.site_xpos[fs] - p_com_lab)
        R_bl = self.kuka.T_base_lab.rotation
        qd0 = self.kuka.joint_velocity_for(R_bl @ v_flange_lab, R_bl @ w_lab)
        self.kuka.place(d, qd0)
        mujoco.mj_forward(m, d)
        self.kuka.reset(d, qd0)  # places the KUKA at its start command, (D + 1) T - dt behind (KukaRig.reset)
        mujoco.mj_forward(m, d)

    def _servo_gains(self) -> None:
        self.kuka.servo_gains(self.model, self.data)

    # ----------------------------------------------------------------- stages
    def sense(self) -> Measurement:
        d, meas = self.data, self.meas
        self.lwr.read(d, meas)
        if self._sensor_faults is not None:  # after the true values are read, before any use
            self._sensor_faults.sensors(meas, d.time)
        self.kuka.read(d)  # KUKA base = lab frame (reset checks)
        # The satellite pose implied by the LWR base in the lab, sampled with the sensors.
        pose_chain_into(self._R_il, self._p_il, d.xpos[self._lwr_base_id], d.xmat[self._lwr_base_id],
                        self._R_mi, self._p_mi, self._lab_pos, self._lab_rot)
        ft = self.ft
        if ft is not None:  # the wrist wrench of the interval just ended (facility.tool.ft_sensor)
            # With wrench feedback also the compensated wrench in inertial axes (sensor -> lab ->
            # inertial), about the tool point, for the base integrator.
            ft.read(self.model, d, self._ft_faults, self._R_il if self._wrench_i is not None else None,
                    self._wrench_i)
        if self.client is not None:  # the client KUKA, its flange F/T sensor, the mockup's pose
            self.client.sense(self.model, d)
        if self.bumper is not None:  # after every reading: the lab's contact of the step to come
            self.bumper.sample(self.model, d)
        return meas

    def base_state(self, meas: Measurement, t_s: float) -> ServicerState:
        self._state = self.integrator.step(meas.q_rad, meas.qd_radps, self._wrench_i)
        if self._pc_react:  # the two-body port's points: the virtual tool point and the lab's, inertial
            self._pair_points()
        if self.client is not None:  # the virtual client from the flange wrench; the gripper
            self.client.advance(self.model, self.data)
        if self._pc_react:  # the servicer's half of the controller's force pair, this same cycle
            j = self._port.reaction_impulse(self.integrator._com_i)
            if j is not None:
                self.integrator.apply_impulse(j)
        return self._state

    def _pair_points(self) -> None:
        """The servicer's tool point now: virtual (base pose and the integrator's tool point in the
        base frame at this sample) and rendered (the lab's tool site through T_inertial_lab)."""
        st, port = self._state, self._port
        mujoco.mju_rotVecQuat(self._p_tool_virtual, self.integrator._tool_b, st.base_quat_wxyz)
        self._p_tool_virtual += st.base_pos_m
        np.dot(self._R_il, self.data.site_xpos[self._tool_site_id], out=self._p_tool_lab)
        self._p_tool_lab += self._p_il
        port.set_points(self._p_tool_virtual, self._p_tool_lab)

    def actuate(self, tau_cmd_Nm: np.ndarray) -> None:
        d, meas = self.data, self.meas
        tau_d = self._tau_d
        tau_d[:] = tau_cmd_Nm
        if self.gravity is not None:
            tau_d += self.gravity(meas.q_rad, d.xmat[self._lwr_base_id].reshape(3, 3))
        self.lwr.drive(d, tau_d, meas)

    def flange_target(self, state: ServicerState) -> pin.SE3:
        """Where the KUKA flange must be (KUKA base frame) for the virtual base ``state``; with
        ``facility.kuka_lead_s`` > 0, for the base predicted that far ahead (``led_state``)."""
        if self.kuka_lead_s > 0.0:
            state = led_state(state, self.kuka_lead_s)
        # T_kukabase_lab T_lab_inertial T_inertial_sat T_sat_mount T_lwrbase_flange, compiled
        # (facility.kuka_ik.kernels.flange_target_into: the compiled cycle's send cycles call it too)
        R, p = np.empty((3, 3)), np.empty(3)
        flange_target_into(self._ft_A_R, self._ft_A_p, np.ascontiguousarray(state.base_pos_m, float),
                           np.ascontiguousarray(state.base_quat_wxyz, float), self._ft_B_R, self._ft_B_p, R, p)
        return pin.SE3(R, p)

    def hold(self) -> None:
        """Controlled stop: the KUKA holds where it is (no more IK, zero commanded speed)."""
        self.kuka.hold()
        if self.client is not None:
            self.client.hold()
        self._energy_rule_armed = False  # the stop is under way: the rule has spoken

    def command(self, k: int) -> None:
        self.kuka.command(k, self._servicer_flange_target, self.data, self._kuka_faults)
        if self.client is not None:
            self.client.command(k, self.data)
        if self._port is not None and self._port.max_emulation_energy_J is not None and self._energy_rule_armed:
            self._energy_rule(k)

    def servicer_state(self) -> ServicerState:
        """The virtual base state the last ``base_state`` returned (the instant being controlled)."""
        return self._state

    def gripper_closed(self) -> bool:
        """True once the lab's gripper has closed (False without one): the flight software's grasp signal."""
        g = None if self.client is None else self.client.gripper
        return g is not None and g.closed

    def handle_pose(self):
        """The client handle's pose and twist for the flight software (``relative_to:
        client_handle``): the virtual client's, as the facility computer knows it."""
        if self.client is None:
            raise ModelError("trajectory.relative_to needs a client (the scenario's client: block)")
        return self.client.handle_pose()

    def _energy_rule(self, k: int) -> None:
        """facility.passivity.max_emulation_energy_J: the observed energy the loop created, bounded."""
        created = self._port.violation()
        if created is not None:
            bound = self._port.max_emulation_energy_J
            raise SafetyStop(f"emulation energy: the client port's observer saw {created:.4g} J created by the "
                             f"loop, more than facility.passivity.max_emulation_energy_J = {bound:g} J",
                             rule="emulation_energy", channel="port_energy_J", value=-created, limit=-bound,
                             t_s=k * self.dt_s)

    def step(self) -> None:
        if self.bumper is not None:  # the bumper's wrench on the mockup, held over this step
            self.bumper.apply(self.data)
        super().step()

    def _servicer_flange_target(self) -> pin.SE3:
        return self.flange_target(self._state)

    # -------------------------------------------------------------- recording
    def extra_channels(self) -> list[str]:
        return ([f"kuka_q_{i}" for i in range(1, 7)] + [f"kuka_q_cmd_{i}" for i in range(1, 7)]
                + [f"lab_base_pos_{a}" for a in "xyz"] + [f"lab_base_quat_{a}" for a in "wxyz"]
                + [f"kuka_qd_{i}" for i in range(1, 7)] + [f"kuka_flange_pos_{a}" for a in "xyz"]
                + [f"tau_joint_cmd_{i}" for i in range(1, 8)] + (list(FT_CHANNELS) if self.ft is not None else [])
                + (list(CLIENT_FACILITY_CHANNELS) if self.client is not None else [])
                + (list(_bumper_channels()) if self.bumper is not None else [])
                + (list(_port_channels()) if self._port is not None else [])
                + (list(_beta_channels()) if self._passive_integrator else []))

    def lab_base_in_inertial(self) -> pin.SE3:
        """The satellite pose implied by where the KUKA physically put the LWR base."""
        d = self.data
        T_lab_lwrbase = _se3(d.xpos[self._lwr_base_id], d.xmat[self._lwr_base_id])
        return self.T_inertial_lab * T_lab_lwrbase * self._T_mount_inv

    def record_extra(self, out: np.ndarray) -> None:
        out[0:6] = self.kuka_q
        out[6:12] = self.kuka_q_cmd
        out[12:15] = self._lab_pos  # sampled in sense(), the same instant as the row
        mujoco.mju_mat2Quat(out[15:19], self._lab_rot.ravel())
        out[19:25] = self.kuka_qd
        out[25:28] = self._flange_pos
        out[28:35] = self._tau_d  # controller + gravity compensation: what the joint is asked for
        c = 35
        if self.ft is not None:
            self.ft.record(out[35:35 + len(FT_CHANNELS)])
            c += len(FT_CHANNELS)
        if self.client is not None:
            self.client.record(out[c:c + len(CLIENT_FACILITY_CHANNELS)])
            c += len(CLIENT_FACILITY_CHANNELS)
        if self.bumper is not None:
            self.bumper.record(out[c:c + 7], self._R_il, self._p_il)
            c += 7
        if self._port is not None:
            self._port.record(out[c:c + 4])
            c += 4
        if self._passive_integrator:
            record_beta(self.client.virtual, out[c:c + 2])

    def summary_extra(self, trace: dict) -> dict:
        from facility.summary import emulation_metrics

        out = {"emulation": emulation_metrics(trace), "kuka": {
            "period_cycles": self.cfg.kuka_period_cycles, "delay_periods": self.cfg.kuka_delay_periods,
            "interpolate": self.cfg.kuka_interpolate},
            "wrench_feedback": self.wrench_feedback}
        if self.client is not None:
            from facility.client_robot.metrics import client_summary

            client_summary(trace, self.client, out)
        if self.bumper is not None:
            from facility.passivity.energy import facility_bounce_energy_block

            out["energy"] = facility_bounce_energy_block(trace, self.client.mass_kg, self.client.params.inertia_kgm2,
                                                         self._R_il @ self.bumper.normal)
        return out

    def energy_extra(self) -> dict:
        """The client port's energy bound (facility.passivity.port.ClientPort.bound_block) from the
        loop's parameters, for the summary's ``energy`` block; {} without a port."""
        if self._port is None:
            return {}
        from facility.passivity.delay_id import loop_delay_bound_s

        return self._port.bound_block(loop_delay_bound_s(self.cfg, self.dt_s))



def _bumper_channels():
    from facility.client.bumper import BUMPER_CHANNELS

    return BUMPER_CHANNELS


def _port_channels():
    from facility.passivity.port import PORT_CHANNELS

    return PORT_CHANNELS


def _beta_channels():
    from facility.passivity.port import BETA_CHANNELS

    return BETA_CHANNELS
