"""The reference plant: the free-floating servicer in zero gravity (paper Sec. 4)."""

from __future__ import annotations

import mujoco
import numpy as np

from controllers.free_floating import ServicerState
from facility.joint_torque_loop import JointTorqueLoop
from facility.models import (
    JOINT_NAMES,
    LWR_PREFIX,
    MOTOR_NAMES,
    N_JOINTS,
    SAT_BODY,
    SPRING_NAMES,
    JointParams,
    MountPose,
    SatelliteParams,
    compile_spec,
    servicer_spec,
)
from facility.kernels import as_index
from facility.plants.base import Measurement, Plant

__all__ = ["ReferencePlant"]


class ReferencePlant(Plant):
    """MuJoCo steps the free-floating scene at dt.

    Rigid joints take the commanded torque directly (saturated at the LWR's limits);
    flexible joints go through the joint-torque loop acting on the motor rotors.
    The base state handed to the controller is MuJoCo's own (the orbit's truth).
    """

    name = "reference"

    def __init__(
        self,
        satellite: SatelliteParams,
        mount: MountPose,
        joints: JointParams,
        q0_rad: np.ndarray,
        torque_loop: JointTorqueLoop | None = None,
        dt_s: float = 0.001,
    ) -> None:
        self.joints = joints.kind
        self.spec = servicer_spec(satellite, mount, joints)
        self.spec.option.timestep = dt_s
        self.model = compile_spec(self.spec)
        self.data = mujoco.MjData(self.model)
        m = self.model
        jid = [m.joint(LWR_PREFIX + n).id for n in JOINT_NAMES]
        self._q_adr = as_index([m.jnt_qposadr[j] for j in jid])
        self._v_adr = as_index([m.jnt_dofadr[j] for j in jid])
        self.flexible = joints.kind == "flexible"
        if self.flexible:
            mid = [m.joint(LWR_PREFIX + n).id for n in MOTOR_NAMES]
            self._th_adr = as_index([m.jnt_qposadr[j] for j in mid])
            self._thd_adr = as_index([m.jnt_dofadr[j] for j in mid])
            self._K = np.array([np.ravel(m.tendon_stiffness[m.tendon(LWR_PREFIX + n).id])[0] for n in SPRING_NAMES])
            self._D = np.array([np.ravel(m.tendon_damping[m.tendon(LWR_PREFIX + n).id])[0] for n in SPRING_NAMES])
            if torque_loop is None:
                raise ValueError("flexible joints need a JointTorqueLoop")
        self.torque_loop = torque_loop
        self.tau_limit_Nm = m.actuator_ctrlrange[:, 1].copy()
        sat = m.body(SAT_BODY)
        self._free_q = m.jnt_qposadr[sat.jntadr[0]]
        self._free_v = m.jnt_dofadr[sat.jntadr[0]]
        self.meas = Measurement(N_JOINTS)
        self._rot = np.zeros(9)
        self.reset(q0_rad)

    def reset(self, q0_rad: np.ndarray) -> None:
        """Satellite at the origin, at rest, arm at q0; rotors (if any) at theta = q0."""
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[self._q_adr] = q0_rad
        if self.flexible:
            d.qpos[self._th_adr] = q0_rad
        mujoco.mj_forward(self.model, d)

    # ----------------------------------------------------------------- stages
    def sense(self) -> Measurement:
        d, meas = self.data, self.meas
        meas.q_rad[:] = d.qpos[self._q_adr]
        meas.qd_radps[:] = d.qvel[self._v_adr]
        if self.flexible:
            meas.theta_rad[:] = d.qpos[self._th_adr]
            meas.thetad_radps[:] = d.qvel[self._thd_adr]
            np.subtract(meas.theta_rad, meas.q_rad, out=meas.tau_sensor_Nm)
            meas.tau_sensor_Nm *= self._K
            np.subtract(meas.thetad_radps, meas.qd_radps, out=meas.tau_sensor_dot)
            meas.tau_sensor_dot *= self._K
        else:
            meas.theta_rad[:] = meas.q_rad
            meas.thetad_radps[:] = meas.qd_radps
            meas.tau_sensor_Nm[:] = d.ctrl
        return meas

    def base_state(self, meas: Measurement, t_s: float) -> ServicerState:
        d = self.data
        qa, va = self._free_q, self._free_v
        quat = d.qpos[qa + 3 : qa + 7].copy()
        mujoco.mju_quat2Mat(self._rot, quat)
        rot = self._rot.reshape(3, 3)
        # MuJoCo's free joint: linear velocity in world axes, angular in body axes.
        return ServicerState(
            base_pos_m=d.qpos[qa : qa + 3].copy(),
            base_quat_wxyz=quat,
            base_lin_vel_mps=d.qvel[va : va + 3].copy(),
            base_ang_vel_radps=rot @ d.qvel[va + 3 : va + 6],
            q_rad=meas.q_rad,
            qd_radps=meas.qd_radps,
        )

    def actuate(self, tau_cmd_Nm: np.ndarray) -> None:
        d = self.data
        if self.flexible:
            meas = self.meas
            d.ctrl[:] = self.torque_loop(tau_cmd_Nm, meas.tau_sensor_Nm, meas.tau_sensor_dot)
        else:
            np.clip(tau_cmd_Nm, -self.tau_limit_Nm, self.tau_limit_Nm, out=d.ctrl)

    def step(self) -> None:
        mujoco.mj_step(self.model, self.data)

    def warnings(self) -> list[str]:
        """MuJoCo warnings raised so far, as readable strings."""
        out = []
        for i, w in enumerate(self.data.warning):
            if w.number > 0:
                out.append(f"{mujoco.mjtWarning(i).name} x{w.number}")
        return out
