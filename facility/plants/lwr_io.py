"""The LWR as the plants see it inside a compiled MuJoCo scene: encoders, torque sensors,
actuators and the joint-torque loop, whichever scene (orbit or lab) it is mounted in."""

from __future__ import annotations

import mujoco
import numpy as np

from facility.joint_torque_loop import JointTorqueLoop
from facility.kernels import as_index
from facility.models import JOINT_NAMES, LWR_PREFIX, MOTOR_NAMES, SPRING_NAMES
from facility.plants.base import Measurement

__all__ = ["LwrIO"]


class LwrIO:
    """Reads the LWR's sensors and drives its actuators in MuJoCo data.

    Rigid joints: the actuators drive the link joints directly (saturated at the LWR's
    torque limits), and the "torque sensor" reads the applied torque. Flexible joints:
    the actuators drive the motor rotors through ``torque_loop``; the torque sensor
    reads the spring, tau_s = K_m (theta - q) (eq. 18), and its rate K_m (theta' - q').

    Args:
        model: the compiled scene holding the LWR under prefix ``lwr/``.
        flexible: joint variant of the scene.
        torque_loop: kt and d_t of the joint-torque loop (flexible joints only); its
            saturation is set to the actuators' ranges here.
    """

    def __init__(self, model: mujoco.MjModel, flexible: bool, torque_loop_gains: tuple[float, float] | None) -> None:
        m = model
        self.flexible = flexible
        jid = [m.joint(LWR_PREFIX + n).id for n in JOINT_NAMES]
        self.q_adr = as_index([m.jnt_qposadr[j] for j in jid])
        self.v_adr = as_index([m.jnt_dofadr[j] for j in jid])
        self.act = as_index([m.actuator(LWR_PREFIX + n).id for n in MOTOR_NAMES])
        self.tau_limit_Nm = m.actuator_ctrlrange[self.act, 1].copy()
        self.torque_loop = None
        if flexible:
            if torque_loop_gains is None:
                raise ValueError("flexible joints need the joint-torque loop's gains (kt, dt_s)")
            mid = [m.joint(LWR_PREFIX + n).id for n in MOTOR_NAMES]
            self.th_adr = as_index([m.jnt_qposadr[j] for j in mid])
            self.thd_adr = as_index([m.jnt_dofadr[j] for j in mid])
            self.K = np.array([np.ravel(m.tendon_stiffness[m.tendon(LWR_PREFIX + n).id])[0] for n in SPRING_NAMES])
            kt, dt_s = torque_loop_gains
            self.torque_loop = JointTorqueLoop(kt, dt_s, self.tau_limit_Nm)
        self._clipped = np.zeros(len(JOINT_NAMES))

    def place(self, d: mujoco.MjData, q_rad: np.ndarray, spring_torque_Nm: np.ndarray | None = None) -> None:
        """Put the links at q; rotors at theta = q + tau/K_m (pre-loaded springs) if flexible."""
        d.qpos[self.q_adr] = q_rad
        if self.flexible:
            d.qpos[self.th_adr] = q_rad if spring_torque_Nm is None else q_rad + spring_torque_Nm / self.K

    def read(self, d: mujoco.MjData, meas: Measurement) -> Measurement:
        meas.q_rad[:] = d.qpos[self.q_adr]
        meas.qd_radps[:] = d.qvel[self.v_adr]
        if self.flexible:
            meas.theta_rad[:] = d.qpos[self.th_adr]
            meas.thetad_radps[:] = d.qvel[self.thd_adr]
            np.subtract(meas.theta_rad, meas.q_rad, out=meas.tau_sensor_Nm)
            meas.tau_sensor_Nm *= self.K
            np.subtract(meas.thetad_radps, meas.qd_radps, out=meas.tau_sensor_dot)
            meas.tau_sensor_dot *= self.K
        else:
            meas.theta_rad[:] = meas.q_rad
            meas.thetad_radps[:] = meas.qd_radps
            meas.tau_sensor_Nm[:] = d.ctrl[self.act]
        return meas

    def drive(self, d: mujoco.MjData, tau_d_Nm: np.ndarray, meas: Measurement) -> None:
        """Apply desired link torques: through the torque loop (flexible) or directly."""
        if self.flexible:
            d.ctrl[self.act] = self.torque_loop(tau_d_Nm, meas.tau_sensor_Nm, meas.tau_sensor_dot)
        else:
            np.clip(tau_d_Nm, -self.tau_limit_Nm, self.tau_limit_Nm, out=self._clipped)
            d.ctrl[self.act] = self._clipped
