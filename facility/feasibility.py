"""Before a facility run: will the KUKA be able to follow the base motion the trajectory implies?

The base motion is predicted kinematically from the free-floating model: the tool
follows the reference exactly (resolved-rate motion with the generalized Jacobian J*,
eq. 3-4, with a small pose-error feedback against drift), the system momentum stays at
its initial value, and the base twist follows from it. Every ``check_every_s`` the
implied flange pose goes through the KUKA's IK with its joint position and velocity
limits; the first violation refuses the run with a message naming the joint, the limit
and the time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from controllers.free_floating import FreeFloatingModel, ServicerState
from controllers.pose_error import pose_error
from facility.errors import SafetyStop

__all__ = ["predict_base_motion", "check_kuka_feasibility", "BasePrediction", "check_client_kuka_feasibility"]


@dataclass
class BasePrediction:
    t_s: np.ndarray
    states: list[ServicerState]


def predict_base_motion(model: FreeFloatingModel, trajectory, initial: ServicerState, duration_s: float,
                        step_s: float = 0.005, initial_momentum=None, keep_every_s: float = 0.02) -> BasePrediction:
    """Servicer states along the trajectory if the tool followed it exactly.

    Integrated every ``step_s``; a state is kept every ``keep_every_s`` (the IK check's
    spacing), so a long run's prediction stays small (~2 MB per simulated minute).
    """
    h0 = np.zeros(6) if initial_momentum is None else np.asarray(initial_momentum, float)
    pm, pd = model.model, model.data
    model.set_state(initial)
    q = model.q.copy()
    v = np.zeros(pm.nv)
    times = np.arange(0.0, duration_s + 0.5 * step_s, step_s)
    keep = max(1, int(round(keep_every_s / step_s)))
    states = []
    gain = 0.2 / step_s  # closes 20 % of the pose error per step: no drift, no chatter
    for i, t in enumerate(times):
        ref = trajectory(float(t))
        state = _state_from_pin(pm, q, v)
        model.update(state)
        err = pose_error(model.ee_pos_m, model.ee_rot, ref.pos_m, ref.rot)
        xdot = ref.twist - gain * err
        # With momentum h0 the tool twist is J* qd + J_b v_b0, v_b0 the base twist at qd = 0.
        A = pin.computeCentroidalMap(pm, pd, q)
        vb0 = np.linalg.solve(A[:, :6], h0)
        qd = np.linalg.lstsq(model.J_star, xdot - model.J_b @ vb0, rcond=None)[0]
        v[6:] = qd
        v[:6] = np.linalg.solve(A[:, :6], h0 - A[:, 6:] @ qd)
        if i % keep == 0:
            states.append(_state_from_pin(pm, q, v))
        q = pin.integrate(pm, q, v * step_s)
    return BasePrediction(times[::keep], states)


def _state_from_pin(pm: pin.Model, q: np.ndarray, v: np.ndarray) -> ServicerState:
    x, y, z, w = q[3:7]
    quat = np.array([w, x, y, z])
    rot = pin.Quaternion(w, x, y, z).normalized().matrix()
    return ServicerState(q[:3].copy(), quat, rot @ v[:3], rot @ v[3:6], q[7:].copy(), v[6:].copy())


def check_kuka_feasibility(plant, prediction: BasePrediction, check_every_s: float = 0.02) -> dict:
    """IK along the predicted base motion; raise SafetyStop at the first violation.

    Returns the predicted extremes (base displacement, rotation, KUKA joint ranges used).
    """
    ik, kin = plant.ik, plant.kin
    q_warm = plant._q_kuka_home.copy()
    q_prev = q_warm.copy()
    stride = max(1, int(round(check_every_s / (prediction.t_s[1] - prediction.t_s[0])))) if len(prediction.t_s) > 1 else 1
    q_min = q_warm.copy()
    q_max = q_warm.copy()
    for i in range(0, len(prediction.t_s), stride):
        t = prediction.t_s[i]
        try:
            q = ik.solve(plant.flange_target(prediction.states[i]), q_warm)
            kin.check_velocity(q_prev, q, check_every_s)
        except SafetyStop as exc:
            raise SafetyStop(f"feasibility check refused the run: at t={t:.2f} s the predicted base motion "
                             f"needs the KUKA beyond a limit: {exc}", rule="kuka_feasibility",
                             channel=exc.channel, value=exc.value, limit=exc.limit, t_s=float(t)) from None
        q_warm, q_prev = q, q
        np.minimum(q_min, q, out=q_min)
        np.maximum(q_max, q, out=q_max)
    base0 = prediction.states[0].base_pos_m
    disp = max(float(np.linalg.norm(s.base_pos_m - base0)) for s in prediction.states)
    return {"predicted_max_base_displacement_m": disp,
            "kuka_q_min_deg": np.rad2deg(q_min).tolist(), "kuka_q_max_deg": np.rad2deg(q_max).tolist()}


def check_client_kuka_feasibility(plant, duration_s: float, check_every_s: float = 0.02) -> dict:
    """The client KUKA's IK and limits along the client's predicted free motion.

    The prediction is the torque-free rigid body from the client's initial twist
    (facility.client.virtual.VirtualClient with zero wrench, at the loop's step); contact
    and capture change it during the run, which no pre-run prediction knows, so the
    supervisor's workspace, speed and position rules still watch the client KUKA then.
    Raises SafetyStop (rule kuka_feasibility) naming the client KUKA, the joint or the
    reach, the limit and the time of the first violation.
    """
    from facility.client.virtual import VirtualClient

    side = plant.client
    cfg = side.cfg
    kr = side.kuka

    def refuse(exc: SafetyStop, t: float):
        return SafetyStop(f"feasibility check refused the run: at t={t:.2f} s the client's predicted motion needs "
                          f"the client KUKA (base at {list(side.robot_cfg.base_pos_m)} m, yaw "
                          f"{side.robot_cfg.base_yaw_deg:g} deg, facility.client_robot) beyond a limit: {exc}",
                          rule="kuka_feasibility", channel=f"client_{exc.channel}" if exc.channel else "client_kuka",
                          value=exc.value, limit=exc.limit, t_s=float(t))

    if side.start_error is not None:
        raise refuse(side.start_error, 0.0) from None
    dt = plant.dt_s
    vc = VirtualClient(side.params, dt)
    vc.reset(np.asarray(cfg.pos_m, float), np.asarray(cfg.quat_wxyz, float), np.asarray(cfg.linvel_mps, float),
             np.asarray(cfg.angvel_radps, float))
    zero = np.zeros(6)
    stride = max(1, int(round(check_every_s / dt)))
    steps = int(round(duration_s / dt))
    q_warm = kr.q_home.copy()
    q_prev = q_warm.copy()
    q_min, q_max = q_warm.copy(), q_warm.copy()
    for k in range(steps + 1):
        if k % stride == 0:
            t = k * dt
            try:
                q = kr.ik.solve(side.flange_target_of(pin.SE3(vc.R.copy(), vc.pos_m.copy())), q_warm)
                if k:
                    kr.kin.check_velocity(q_prev, q, stride * dt)
            except SafetyStop as exc:
                raise refuse(exc, t) from None
            q_warm, q_prev = q, q
            np.minimum(q_min, q, out=q_min)
            np.maximum(q_max, q, out=q_max)
        vc.step(zero)
    return {"client_kuka_q_min_deg": np.rad2deg(q_min).tolist(), "client_kuka_q_max_deg": np.rad2deg(q_max).tolist()}
