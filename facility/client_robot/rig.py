"""The client's side of the facility, every cycle: its KUKA, its flange F/T sensor, the virtual client.

The facility plant (facility.plants.facility) owns one ``ClientSide`` when the scenario
has a client, and calls it in its own stages:

    sense      ``sense``: the client KUKA's encoders, the flange F/T sensor (compensated for
               the mockup's gravity and inertia with the mockup model, as the wrist sensor
               is for the tool), the client pose implied by where the KUKA put the mockup.
    base_state ``advance``: the virtual client (facility.client.virtual) one step on, from the
               compensated flange wrench of the interval just ended, mapped to the client COM
               in inertial axes; the gripper's condition, on the lab's geometry.
    command    ``command``: the client KUKA's flange target from the virtual client's pose
               through the same T_lab_inertial as the servicer's, IK, command interface, servo.

The inertial-to-lab mapping (docs/contact.md): both virtual satellites are rendered through
the one fixed T_lab_inertial the servicer's start defines, so the relative pose of servicer
and client in the lab is the orbit's at every instant: T_lab_client(t) = T_lab_inertial
T_inertial_client(t), and the client KUKA's flange must be at
T_base2_flange = T_base2_lab T_lab_client(t) T_client_flange.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin

from controllers.kernels import cross_into
from facility.client.capture import Gripper
from facility.client.model import CLIENT_BODY
from facility.client_robot.mockup import (CLIENT_FT_FORCE, CLIENT_FT_SITE, CLIENT_FT_TORQUE, CLIENT_KUKA_PREFIX,
                                          GRASP_SITE, mockup_inertia)
from facility.errors import SafetyStop
from facility.kernels import pose_chain_into
from facility.kuka_ik import KUKA_HOME_Q_RAD
from facility.kuka_ik.rig import KukaRig, se3
from facility.models import LWR_PREFIX, TOOL_BODY

from facility.client.virtual import VirtualClient
from facility.client_robot.kernels import flange_wrench_to_com_into

__all__ = ["ClientSide", "CLIENT_FACILITY_CHANNELS"]

_W = ("fx", "fy", "fz", "tx", "ty", "tz")
CLIENT_FACILITY_CHANNELS = tuple(
    [f"client_pos_{a}" for a in "xyz"] + [f"client_quat_{a}" for a in "wxyz"]
    + [f"client_linvel_{a}" for a in "xyz"] + [f"client_angvel_{a}" for a in "xyz"] + ["gripper_closed"]
    + [f"ft_client_{a}" for a in _W] + [f"ft_client_comp_{a}" for a in _W] + [f"contact_client_{a}" for a in _W]
    + [f"lab_client_pos_{a}" for a in "xyz"] + [f"lab_client_quat_{a}" for a in "wxyz"]
    + [f"client_kuka_q_{i}" for i in range(1, 7)] + [f"client_kuka_q_cmd_{i}" for i in range(1, 7)]
    + [f"client_kuka_qd_{i}" for i in range(1, 7)] + [f"client_kuka_flange_pos_{a}" for a in "xyz"])


class ClientSide:
    """The second KUKA with the mockup, its F/T sensor and the virtual client.

    Args:
        model, data: the compiled lab with facility.client_robot.mockup's additions, its data.
        client_cfg: the scenario's ``client:`` block (facility.client.config.ClientCfg).
        robot_cfg: ``facility.client_robot`` (facility.client_robot.config.ClientRobotCfg).
        facility_cfg: the facility block (the command interface's settings, shared by both KUKAs).
        dt_s: the loop period [s].
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, client_cfg, robot_cfg, facility_cfg,
                 dt_s: float) -> None:
        from facility.tool.ft_sensor import FTSensor

        m = model
        self.cfg, self.robot_cfg, self.dt_s = client_cfg, robot_cfg, dt_s
        self.lead_s = float(getattr(facility_cfg, "kuka_lead_s", 0.0))  # facility.kuka_lead_s
        self.params = client_cfg.params()
        # The start configuration is the IK solution for the client's initial pose from this
        # warm start (which picks the branch: e.g. A6's turn).
        self._warm_start = KUKA_HOME_Q_RAD.copy() if robot_cfg.kuka_home_deg is None \
            else np.deg2rad(np.asarray(robot_cfg.kuka_home_deg, float))
        self.kuka = KukaRig(m, CLIENT_KUKA_PREFIX, facility_cfg, dt_s, self._warm_start, name="client KUKA")
        self.body = m.body(CLIENT_BODY).id
        mk = robot_cfg.mockup
        # The mockup model in the sensor (flange) frame: COM and inertia rotated from client axes.
        T_fc = se3(robot_cfg.mount_pos_m, pin.Quaternion(*robot_cfg.mount_quat_wxyz).normalized().matrix())
        self.T_flange_client = T_fc
        self.T_client_flange = T_fc.inverse()
        com_s = T_fc.act(np.asarray(mk.com_m, float))
        R = T_fc.rotation
        I_s = R @ np.diag(mockup_inertia(robot_cfg, self.params)) @ R.T
        self.ft = FTSensor(m, CLIENT_FT_SITE, CLIENT_BODY, CLIENT_FT_FORCE, CLIENT_FT_TORQUE, mk.mass_kg, com_s, I_s)
        self._p_s_com = np.asarray(robot_cfg.mount_pos_m, float).copy()  # client COM (frame origin) in sensor axes
        pas = getattr(facility_cfg, "passivity", None)
        self.virtual = VirtualClient(self.params, dt_s,
                                     integrator="passive" if pas is not None and pas.integrator else "midpoint")
        # issue 13: the delay's passivity observer/controller at this F/T port (None: off)
        from facility.passivity.port import make_client_port

        self.passivity = make_client_port(pas, self.params.mass_kg, dt_s)
        self.mass_kg = self.params.mass_kg
        self._handle_c = np.asarray(self.params.handle_pos_m, float)
        self.gripper = None
        g = client_cfg.gripper
        if g is not None:
            self.gripper = Gripper(m, data, LWR_PREFIX + TOOL_BODY, GRASP_SITE, g.target, g.close_at_t_s,
                                   g.max_distance_m, g.max_speed_mps, g.after_t_s)
        self.ft_faults = None  # set by the plant: the injector's faults of this sensor (facility.faults)
        self.lab_pos = np.zeros(3)
        self.lab_rot = np.eye(3)
        self.wrench_com_i = np.zeros(6)
        self.contact_impulse_Ns = np.zeros(3)  # sum of the compensated flange force (inertial axes) x dt
        self._R_is = np.zeros((3, 3))
        self._r_i = np.zeros(3)
        self._eye = np.eye(3)
        self._zero3 = np.zeros(3)
        self._k = 0
        self._h_p = np.zeros(3)
        self._h_v = np.zeros(3)
        self._tmp3 = np.zeros(3)

    # ----------------------------------------------------------------- set-up
    def place(self, m: mujoco.MjModel, d: mujoco.MjData, T_lab_inertial: pin.SE3) -> None:
        """Put the client KUKA where the mockup is the client's initial pose (after the servicer's
        side fixed T_lab_inertial): IK from kuka.xml's keyframe home (or from facility.
        client_robot.kuka_home_deg), joints moving with the client's initial twist. ``d`` must hold
        a forward pass of the lab (the robot's base pose is read from it).

        If the client's initial pose is out of the client KUKA's reach, the robot starts at
        its keyframe home and ``start_error`` holds the SafetyStop (rule kuka_feasibility)
        that the pre-run feasibility check raises (without that check the first command
        stops the run).
        """
        c = self.cfg
        self.T_lab_inertial = T_lab_inertial
        self.T_inertial_lab = T_lab_inertial.inverse()
        self._R_il = self.T_inertial_lab.rotation.copy()
        self._p_il = self.T_inertial_lab.translation.copy()
        kr = self.kuka
        kr.reset(d)
        T_i_c0 = se3(c.pos_m, pin.Quaternion(*c.quat_wxyz).normalized().matrix())
        if self.lead_s > 0.0:  # the start command is cycle 0's: the initial pose lead_s ahead (_target)
            T_i_c0 = se3(T_i_c0.translation + self.lead_s * np.asarray(c.linvel_mps, float),
                         pin.exp3(self.lead_s * np.asarray(c.angvel_radps, float)) @ T_i_c0.rotation)
        self.start_error = None
        warm = self._warm_start
        try:
            kr.q_home = kr.ik.solve(self._flange_target_of(T_i_c0), warm)
        except SafetyStop as exc:
            kr.q_home = warm.copy()
            self.start_error = exc
        # The flange's initial twist from the client's (rigid mockup), in the robot's base axes.
        w_i = np.asarray(c.angvel_radps, float)
        v_i = np.asarray(c.linvel_mps, float)
        qd0 = None
        if np.any(w_i) or np.any(v_i):
            T_i_f = T_i_c0 * self.T_client_flange
            v_f = v_i + np.cross(w_i, T_i_f.translation - T_i_c0.translation)
            R_bi = (kr.T_base_lab * T_lab_inertial).rotation
            qd0 = kr.joint_velocity_for(R_bi @ v_f, R_bi @ w_i)
        kr.place(d, qd0)
        self._qd0 = qd0

    def servo_gains(self, m: mujoco.MjModel, d: mujoco.MjData, M: np.ndarray | None = None) -> None:
        self.kuka.servo_gains(m, d, M)

    def reset(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """After ``place`` and a forward pass: command path, virtual client, gripper back to the start."""
        c = self.cfg
        self.kuka.reset(d, self._qd0)
        if self._qd0 is not None:  # the KUKA was placed at its start command (KukaRig.reset): the kinematics again
            mujoco.mj_forward(m, d)
        self.virtual.reset(np.asarray(c.pos_m, float), np.asarray(c.quat_wxyz, float),
                           np.asarray(c.linvel_mps, float), np.asarray(c.angvel_radps, float))
        self.contact_impulse_Ns[:] = 0.0
        self._k = 0
        if self.passivity is not None:
            self.passivity.reset()
        # Views into d's buffers (they stay put for d's lifetime).
        self._d_xpos, self._d_xmat = d.xpos[self.body], d.xmat[self.body]
        self._d_site_mat = d.site_xmat[self.ft.site]
        if self.gripper is not None:
            self.gripper.reopen(d)

    def flange_target_of(self, T_inertial_client: pin.SE3) -> pin.SE3:
        """Where the client KUKA's flange must be (its base frame) for the client at ``T_inertial_client``."""
        return self._flange_target_of(T_inertial_client)

    def _flange_target_of(self, T_inertial_client: pin.SE3) -> pin.SE3:
        return self.kuka.T_base_lab * self.T_lab_inertial * T_inertial_client * self.T_client_flange

    # ----------------------------------------------------------------- stages
    def sense(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        self.kuka.read(d)
        self.ft.read(m, d, self.ft_faults)
        # The client pose implied by where the client KUKA put the mockup, inertial.
        pose_chain_into(self._R_il, self._p_il, self._d_xpos, self._d_xmat, self._eye, self._zero3,
                        self.lab_pos, self.lab_rot)

    def advance(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """The virtual client over the interval just ended (none before the first), then the gripper."""
        if self._k > 0:
            # Sensor axes in inertial axes (the measured flange attitude), the lever COM ->
            # sensor origin from the mount, the wrench about the COM (wrench_to_com_into).
            flange_wrench_to_com_into(self._R_il, self._d_site_mat, self._p_s_com, self.ft.compensated, self.dt_s,
                                      self._R_is, self._r_i, self.wrench_com_i, self.contact_impulse_Ns)
            if self.passivity is not None:  # adds the damping force to wrench_com_i[:3]
                self.passivity.step(self.wrench_com_i, self.virtual.linvel_mps, self.lab_pos, self.virtual.pos_m)
            self.virtual.step(self.wrench_com_i)
        self._k += 1
        if self.gripper is not None:
            self.gripper.update(m, d, d.time)

    def command(self, k: int, d: mujoco.MjData) -> None:
        self.kuka.command(k, self._target, d)

    def _target(self) -> pin.SE3:
        v = self.virtual
        if self.lead_s > 0.0:  # facility.kuka_lead_s: the pose lead_s ahead at the current twist
            return self._flange_target_of(se3(v.pos_m + self.lead_s * v.linvel_mps,
                                              pin.exp3(self.lead_s * v.angvel_radps) @ v.R))
        return self._flange_target_of(se3(v.pos_m, v.R))

    def hold(self) -> None:
        self.kuka.hold()

    def handle_pose(self):
        """The handle's pose and twist as the facility computer knows it: the virtual client's
        (p [m], R, v [m/s], w [rad/s], inertial), the hook of ReferencePlant.handle_pose."""
        v = self.virtual
        np.dot(v.R, self._handle_c, out=self._tmp3)
        np.add(v.pos_m, self._tmp3, out=self._h_p)
        cross_into(v.angvel_radps, self._tmp3, self._h_v)
        self._h_v += v.linvel_mps
        return self._h_p, v.R, self._h_v, v.angvel_radps

    # -------------------------------------------------------------- recording
    def record(self, out: np.ndarray) -> None:
        """The values of CLIENT_FACILITY_CHANNELS."""
        v = self.virtual
        out[0:3] = v.pos_m
        out[3:7] = v.quat_wxyz
        out[7:10] = v.linvel_mps
        out[10:13] = v.angvel_radps
        out[13] = 1.0 if self.gripper is not None and self.gripper.closed else 0.0
        out[14:20] = self.ft.raw
        out[20:26] = self.ft.compensated
        out[26:32] = self.ft.truth
        out[32:35] = self.lab_pos
        mujoco.mju_mat2Quat(out[35:39], self.lab_rot.ravel())
        kr = self.kuka
        out[39:45] = kr.q
        out[45:51] = kr.q_cmd
        out[51:57] = kr.qd
        out[57:60] = kr.flange_pos
