"""The reference plant: the free-floating servicer in zero gravity (paper Sec. 4)."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np

from controllers.free_floating import ServicerState
from facility.client.bumper import BUMPER_CHANNELS, Bumper
from facility.client.capture import Gripper
from facility.client.client_io import CLIENT_CHANNELS, ClientIO
from facility.client.model import HANDLE_SITE, add_client
from facility.faults.injector import make_injector
from facility.friction import make_stribeck
from facility.models import (
    LWR_PREFIX,
    N_JOINTS,
    PROBE_GEOM,
    SAT_BODY,
    TOOL_BODY,
    TOOL_SITE,
    JointParams,
    MountPose,
    SatelliteParams,
    ToolParams,
    compile_spec,
    servicer_spec,
)
from facility.plants.base import Measurement, MujocoPlant
from facility.plants.lwr_io import LwrIO
from facility.tool.ft_sensor import FT_CHANNELS

__all__ = ["ReferencePlant"]


class ReferencePlant(MujocoPlant):
    """MuJoCo steps the free-floating scene at dt.

    Rigid joints take the commanded torque directly (saturated at the LWR's limits);
    flexible joints go through the joint-torque loop acting on the motor rotors.
    The base state handed to the controller is MuJoCo's own (the orbit's truth).
    ``faults`` (the scenario's list) and ``seed`` drive the fault injector, if any.

    ``client`` (a facility.client.config.ClientCfg, or None): the client satellite as a
    free body, the probe-plate contact (contacts are switched on only then) and the
    gripper; its columns are CLIENT_CHANNELS. ``initial_momentum`` [P (N s), L (N m s)]
    (6,): the servicer's momentum about its COM, inertial axes, at t = 0, given by the
    satellite's initial twist with the arm at rest (None or zeros: at rest).
    """

    name = "reference"

    def __init__(
        self,
        satellite: SatelliteParams,
        mount: MountPose,
        joints: JointParams,
        q0_rad: np.ndarray,
        torque_loop_gains: tuple[float, float] | None = (2.0, 0.012),
        dt_s: float = 0.001,
        faults: tuple = (),
        seed: int = 0,
        tool: ToolParams | None = None,
        client=None,
        initial_momentum: np.ndarray | None = None,
    ) -> None:
        self.joints = joints.kind
        # The tool's mass is the orbit's truth; the wrist F/T sensor is the facility's
        # instrument (read in the lab), so the orbit's scene carries the tool without it.
        self.tool = None if tool is None else replace(tool, ft_sensor=False)
        self.spec = servicer_spec(satellite, mount, joints, self.tool)
        self.spec.option.timestep = dt_s
        self.client_cfg = client
        if client is not None:
            _add_client(self.spec, client, self.tool)
        self.model = compile_spec(self.spec)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.flexible = joints.kind == "flexible"
        self.lwr = LwrIO(m, self.flexible, torque_loop_gains if self.flexible else None)
        self.tau_limit_Nm = self.lwr.tau_limit_Nm
        self._friction = make_stribeck(m, self.lwr, joints, dt_s)
        sat = m.body(SAT_BODY)
        self._free_q = m.jnt_qposadr[sat.jntadr[0]]
        self._free_v = m.jnt_dofadr[sat.jntadr[0]]
        self.meas = Measurement(N_JOINTS)
        self._rot = np.zeros(9)
        self.client = None
        self.gripper = None
        self._state: ServicerState | None = None  # the last base_state (servicer_state)
        self.bumper = None
        self.initial_momentum = None if initial_momentum is None or not np.any(initial_momentum) \
            else np.asarray(initial_momentum, float)
        if client is not None:
            probe = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, LWR_PREFIX + PROBE_GEOM)
            self.client = ClientIO(m, m.site(LWR_PREFIX + TOOL_SITE).id, int(probe), dt_s)
            self._handle_site = m.site(HANDLE_SITE).id
            self._handle_vel = np.zeros(6)
            if client.bumper is not None:
                self.bumper = Bumper(m, client.bumper, dt_s)
        self.reset(q0_rad)
        if client is not None and client.gripper is not None:
            g = client.gripper
            self.gripper = Gripper(m, self.data, _grasp_body(self.tool), GRASP_SITE, g.target, g.close_at_t_s,
                                   g.max_distance_m, g.max_speed_mps, g.after_t_s)
        # Fault injection (facility.faults): None without runtime faults, and every hook is skipped.
        tool_site = m.site(LWR_PREFIX + TOOL_SITE).id
        # The tool wrench acts on the tool body if there is one (the same rigid assembly as link 7).
        tool_body = m.body(LWR_PREFIX + TOOL_BODY).id if self.tool is not None else m.site_bodyid[tool_site]
        self.faults = make_injector(faults, seed=seed, dt_s=dt_s, model=m, lwr=self.lwr,
                                    tool_body=tool_body, tool_site=tool_site)
        self._sensor_faults = self.faults if self.faults is not None and self.faults.has_sensor_faults else None
        self._step_faults = self.faults if self.faults is not None and self.faults.has_step_faults else None
        # With a tool, the truth columns contact_* / in_contact (as on the facility; no F/T
        # sensor in orbit): the applied tool wrench of the step just taken, flange axes.
        self._tool_site = tool_site
        self._contact = np.zeros(7) if self.tool is not None else None
        self._f_w, self._t_w = np.zeros(3), np.zeros(3)

    def reset(self, q0_rad: np.ndarray) -> None:
        """Satellite at the origin, at rest, arm at q0; rotors (if any) at theta = q0."""
        d = self.data
        mujoco.mj_resetData(self.model, d)
        self.lwr.place(d, q0_rad)
        if self.client_cfg is not None:
            c = self.client_cfg
            qa, va = self.client.qadr, self.client.vadr
            d.qpos[qa:qa + 3] = c.pos_m
            d.qpos[qa + 3:qa + 7] = c.quat_wxyz
            d.qvel[va:va + 3] = c.linvel_mps
            mujoco.mju_quat2Mat(self._rot, np.asarray(c.quat_wxyz, float))
            d.qvel[va + 3:va + 6] = self._rot.reshape(3, 3).T @ np.asarray(c.angvel_radps, float)  # body axes
        if self.initial_momentum is not None:
            d.qvel[self._free_v:self._free_v + 6] = servicer_twist_for_momentum(self.model, d, self._free_v,
                                                                               self.initial_momentum)
        mujoco.mj_forward(self.model, d)
        if self.gripper is not None:
            self.gripper.reopen(d)
        if self.bumper is not None:
            self.bumper.reset()

    # ----------------------------------------------------------------- stages
    def sense(self) -> Measurement:
        if self.client is not None:
            # The contact and the gripper's condition at this row's state. mj_step's RK4
            # leaves the derived quantities of its last stage, so evaluate the state here;
            # mj_step's own forward pass repeats the same deterministic computation.
            m, d = self.model, self.data
            mujoco.mj_forward(m, d)
            self.client.sample(m, d)
            if self.bumper is not None:
                self.bumper.sample(m, d)
            if self.gripper is not None:
                self.gripper.update(m, d, d.time)
        meas = self.lwr.read(self.data, self.meas)
        if self._sensor_faults is not None:  # after the true values are read, before any use
            self._sensor_faults.sensors(meas, self.data.time)
        if self._contact is not None and self.client is None:  # with a client, its contact columns instead
            self._applied_tool_wrench()
        return meas

    def _applied_tool_wrench(self) -> None:
        """contact_*: the ee_wrench applied over the step that ended at this row (the facility's
        timing: row k holds t_k-1), in the flange axes of this row's pose (RK4 leaves the
        poses of its last stage in data: within one step of the row). Contacts are disabled
        in orbit, so in_contact is 0 and the wrench is the applied one only."""
        c = self._contact
        if self.faults is None or not self.faults.has_step_faults:
            return
        k = self.faults.cycle(self.data.time) - 1
        self.faults.applied_wrench_into(k, self._f_w, self._t_w)
        R = self.data.site_xmat[self._tool_site].reshape(3, 3)
        c[0:3] = R.T @ self._f_w
        c[3:6] = R.T @ self._t_w

    def base_state(self, meas: Measurement, t_s: float) -> ServicerState:
        d = self.data
        qa, va = self._free_q, self._free_v
        quat = d.qpos[qa + 3 : qa + 7].copy()
        mujoco.mju_quat2Mat(self._rot, quat)
        rot = self._rot.reshape(3, 3)
        # MuJoCo's free joint: linear velocity in world axes, angular in body axes.
        self._state = ServicerState(
            base_pos_m=d.qpos[qa : qa + 3].copy(),
            base_quat_wxyz=quat,
            base_lin_vel_mps=d.qvel[va : va + 3].copy(),
            base_ang_vel_radps=rot @ d.qvel[va + 3 : va + 6],
            q_rad=meas.q_rad,
            qd_radps=meas.qd_radps,
        )
        return self._state

    def servicer_state(self) -> ServicerState:
        """The state the last ``base_state`` returned (the instant being controlled)."""
        return self._state

    def gripper_closed(self) -> bool:
        """True once the gripper has closed (False without one): the flight software's grasp signal."""
        return self.gripper is not None and self.gripper.closed

    def actuate(self, tau_cmd_Nm: np.ndarray) -> None:
        self.lwr.drive(self.data, tau_cmd_Nm, self.meas)

    def step(self) -> None:
        if self.bumper is not None:  # the wrench sampled in sense, held over this step
            self.bumper.apply(self.data)
        super().step()

    def handle_pose(self):
        """The client handle's pose and twist, inertial (p [m], R, v [m/s], w [rad/s]): what a
        camera and its filter would give the flight software (here the truth, of the state
        ``sense`` evaluated; no measurement error modelled)."""
        m, d = self.model, self.data
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, self._handle_site, self._handle_vel, 0)
        return (d.site_xpos[self._handle_site], d.site_xmat[self._handle_site].reshape(3, 3),
                self._handle_vel[3:], self._handle_vel[:3])

    # -------------------------------------------------------------- recording
    def extra_channels(self) -> list[str]:
        """With a client its columns (facility.client: contact_* there are the probe-plate
        contact); else, with a tool, contact_* (the applied tool wrench) and in_contact."""
        if self.client is not None:
            return list(CLIENT_CHANNELS) + (list(BUMPER_CHANNELS) if self.bumper is not None else [])
        if self._contact is not None:
            return [n for n in FT_CHANNELS if n.startswith("contact_")] + ["in_contact"]
        return []

    def record_extra(self, out: np.ndarray) -> None:
        if self.client is not None:
            self.client.record(self.data, self.gripper is not None and self.gripper.closed, out)
            if self.bumper is not None:
                self.bumper.record(out[len(CLIENT_CHANNELS):])
        elif self._contact is not None:
            out[:] = self._contact

    def summary_extra(self, trace: dict) -> dict:
        if self.client is None:
            return {}
        from facility.client.metrics import contact_metrics

        out = {"contact": contact_metrics(trace, self.client, self.gripper)}
        if self.bumper is not None:
            from facility.passivity.energy import truth_energy_block

            out["energy"] = truth_energy_block(trace, self.client.mass_kg, self.client.inertia, self.bumper.normal)
        return out


GRASP_SITE = LWR_PREFIX + "gripper_grasp"


def _grasp_body(tool: ToolParams | None) -> str:
    return LWR_PREFIX + TOOL_BODY if tool is not None else LWR_PREFIX + "link_7"


def _add_client(spec: mujoco.MjSpec, client, tool: ToolParams | None) -> None:
    """The client (facility.client.model) in the orbit's scene, with contacts switched on."""
    spec.option.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    probe = LWR_PREFIX + PROBE_GEOM if tool is not None and tool.probe_radius_m > 0.0 else None
    grasp = None
    if client.gripper is not None:
        grasp = _grasp_body(tool)
        site = spec.site(LWR_PREFIX + TOOL_SITE)
        point = np.asarray(client.gripper.grasp_point_m, float)
        if tool is not None:  # the tool body's frame is the tool (flange) frame
            spec.body(grasp).add_site(name=GRASP_SITE, pos=list(point))
        else:  # on link 7, at the flange's tool site
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, np.asarray(site.quat, float))
            site.parent.add_site(name=GRASP_SITE, pos=list(np.asarray(site.pos) + R.reshape(3, 3) @ point))
    add_client(spec, client.params(), client.pos_m, client.quat_wxyz, probe_geom=probe, grasp_body=grasp)


def servicer_twist_for_momentum(model: mujoco.MjModel, data: mujoco.MjData, free_v: int,
                                momentum: np.ndarray, sat: int | None = None) -> np.ndarray:
    """The satellite's free-joint velocity (MuJoCo's: linear world axes, angular body axes)
    that gives the servicer (satellite + arm at rest) ``momentum`` [P; L about its COM,
    inertial axes]: the momentum is linear in that velocity; its 6x6 map is read column
    by column from MuJoCo's own subtree momenta (mj_subtreeVel), then solved."""
    d = data
    qvel0 = d.qvel.copy()
    sat = int(model.dof_bodyid[free_v]) if sat is None else sat
    A = np.zeros((6, 6))
    mass = float(model.body_subtreemass[sat])
    for j in range(6):
        d.qvel[:] = 0.0
        d.qvel[free_v + j] = 1.0
        mujoco.mj_forward(model, d)
        mujoco.mj_subtreeVel(model, d)
        A[:3, j] = mass * d.subtree_linvel[sat]
        A[3:, j] = d.subtree_angmom[sat]
    d.qvel[:] = qvel0
    return np.linalg.solve(A, np.asarray(momentum, float))


