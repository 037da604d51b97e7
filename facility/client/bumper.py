"""The bumper: a unilateral linear spring-damper acting on the client body as an applied wrench.

Each cycle, from the state the row describes (t_k), the bumper's force on the client is

    d  = (p_face - p_mid) . n          penetration of the contact point [m] (> 0: in contact)
    d' = -v_p . n                      its rate [m/s]
    f  = n max(0, k d + c d')          while d > 0, else 0 [N]

with p_mid = p + v_p h / 2 the contact point predicted half a step ahead (and the damper's
rate d' of the mid-step velocity, with the normal acceleration of the last step): the force is held
over the step (MuJoCo's ``xfrc_applied``), so evaluating it at the step's start would be a
zero-order hold, half a step of delay, and even the orbit truth would gain energy
(e ~ 1 + pi w h / 4: 1.8 % at k = 1e5 N/m on 200 kg; docs/passivity.md measures it). At the
predicted midpoint the work of the held spring force is the midpoint rule of its integral:
the bounce's energy error is second order in h. The force acts at the contact point:
``xfrc_applied`` of the client body gets f and (p - com) x f (world axes, about the COM).

Works in any MuJoCo scene with the client body (the reference plant's; the lab's later,
with the bumper fixed in the lab and acting on the mockup). Trace columns
(``BUMPER_CHANNELS``): ``bumper_f{x,y,z}`` the force on the client [N] inertial axes,
``bumper_point_{x,y,z}`` the contact point at t_k [m], ``bumper_penetration_m`` d (of the
predicted midpoint; negative: the gap).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numba import njit

from facility.client.model import CLIENT_BODY

__all__ = ["Bumper", "BUMPER_CHANNELS", "bumper_wrench_into"]

BUMPER_CHANNELS = [f"bumper_f{a}" for a in "xyz"] + [f"bumper_point_{a}" for a in "xyz"] + ["bumper_penetration_m"]


@njit(cache=True)
def bumper_wrench_into(origin, R9, com, vel6, r_c, p_face, n, k, c, lead_s, h, wrench, point, state):
    """The bumper's wrench on the body (world axes, about its COM) into ``wrench`` (6,), the contact
    point into ``point`` (3,); ``state`` (4,): [penetration of the predicted point [m], the point's
    normal rate [m/s], the body origin's normal velocity of the last call [m/s], 1 once called].

    origin: body frame origin [m]; R9: MuJoCo's row-major body rotation (9,); com: the body's
    COM (xipos) [m]; vel6: mj_objectVelocity of the body frame, world axes [w (3), v (3)];
    r_c: contact point, body frame [m]; p_face, n: the face's point and unit normal (world);
    k [N/m], c [N s/m]; lead_s: how far ahead of the state the force is evaluated [s]; h: the
    step [s]. The damper's rate is predicted with the body origin's normal acceleration, the
    difference of this call's and the last call's normal velocity over h (the lever's rotation
    neglected: second order in the damper's rate).
    """
    vo = vel6[3] * n[0] + vel6[4] * n[1] + vel6[5] * n[2]
    accel_n = (vo - state[2]) / h if state[3] > 0.0 else 0.0
    state[2] = vo
    state[3] = 1.0
    r = np.empty(3)
    for i in range(3):
        r[i] = R9[3 * i] * r_c[0] + R9[3 * i + 1] * r_c[1] + R9[3 * i + 2] * r_c[2]
    vp0 = vel6[3] + vel6[1] * r[2] - vel6[2] * r[1]
    vp1 = vel6[4] + vel6[2] * r[0] - vel6[0] * r[2]
    vp2 = vel6[5] + vel6[0] * r[1] - vel6[1] * r[0]
    for i in range(3):
        point[i] = origin[i] + r[i]
    d = ((p_face[0] - point[0] - lead_s * vp0) * n[0] + (p_face[1] - point[1] - lead_s * vp1) * n[1]
         + (p_face[2] - point[2] - lead_s * vp2) * n[2])
    vn = vp0 * n[0] + vp1 * n[1] + vp2 * n[2]
    dd = -vn - lead_s * accel_n
    p = k * d + c * dd
    f = p if (d > 0.0 and p > 0.0) else 0.0
    for i in range(3):
        wrench[i] = f * n[i]
    l0, l1, l2 = point[0] - com[0], point[1] - com[1], point[2] - com[2]
    wrench[3] = l1 * wrench[2] - l2 * wrench[1]
    wrench[4] = l2 * wrench[0] - l0 * wrench[2]
    wrench[5] = l0 * wrench[1] - l1 * wrench[0]
    state[0] = d
    state[1] = vn


class Bumper:
    """The bumper of a ``client.bumper`` block in a compiled scene with the client body (preallocated).

    Args:
        model: the scene. cfg: facility.client.bumper_config.BumperCfg. dt_s: the step [s].
        T_world_inertial: (R (3, 3), p (3,)) mapping the block's inertial-frame face into the
            scene's world (the lab: T_lab_inertial); None: the world is the inertial frame.
        stale_steps: how many steps old the kinematics in ``data`` are when ``sample`` runs
            (0 after an mj_forward of the current state, as the reference plant's sense;
            1 in the facility's lab, whose sense reads the forward pass of the last mj_step).
            The force is evaluated at the middle of the step it is held over: lead
            (stale_steps + 1/2) dt.
    """

    def __init__(self, model: mujoco.MjModel, cfg, dt_s: float, T_world_inertial=None, stale_steps: int = 0) -> None:
        self.body = model.body(CLIENT_BODY).id
        self.k = float(cfg.stiffness_N_per_m)
        self.c = float(cfg.damping_Ns_per_m)
        self.h = float(dt_s)
        self.lead_s = (stale_steps + 0.5) * self.h
        p, n = np.asarray(cfg.face_point_m, float), np.asarray(cfg.normal, float)
        if T_world_inertial is not None:
            R, t = T_world_inertial
            p, n = R @ p + t, R @ n
        self.p_face = np.ascontiguousarray(p)
        self.normal = np.ascontiguousarray(n)
        self.r_c = np.asarray(cfg.contact_point_m, float)
        self.wrench = np.zeros(6)
        self.point = np.zeros(3)
        self.state = np.zeros(4)  # bumper_wrench_into's
        self._vel6 = np.zeros(6)
        self._views = None  # MjData rows of the body, cached at the first sample (they stay put)

    def reset(self) -> None:
        self.wrench[:] = 0.0
        self.state[:] = 0.0
        self._views = None

    @property
    def penetration_m(self) -> float:
        return float(self.state[0])

    def sample(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """The wrench of the step to come, from the kinematics in ``d`` (positions and cvel)."""
        if self._views is None:
            b = self.body
            self._views = (d.xpos[b], d.xmat[b], d.xipos[b], d.xfrc_applied[b])
        xpos, xmat, xipos, _ = self._views
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, self.body, self._vel6, 0)
        bumper_wrench_into(xpos, xmat, xipos, self._vel6, self.r_c, self.p_face, self.normal,
                           self.k, self.c, self.lead_s, self.h, self.wrench, self.point, self.state)

    def apply(self, d: mujoco.MjData) -> None:
        """Hold the sampled wrench over the next step (the client body's row of ``xfrc_applied``)."""
        if self._views is None:
            d.xfrc_applied[self.body] = self.wrench
        else:
            self._views[3][:] = self.wrench

    def record(self, out: np.ndarray, R_inertial_world=None, p_inertial_world=None) -> None:
        """BUMPER_CHANNELS, in the inertial frame (rotated from the scene's world if given)."""
        if R_inertial_world is None:
            out[0:3] = self.wrench[:3]
            out[3:6] = self.point
        else:
            out[0:3] = R_inertial_world @ self.wrench[:3]
            out[3:6] = R_inertial_world @ self.point + p_inertial_world
        out[6] = self.state[0]


def warm_up() -> None:
    """Compile ``bumper_wrench_into`` for the argument types the plants pass (MjData rows)."""
    z3 = np.zeros(3)
    bumper_wrench_into(z3, np.eye(3).ravel(), z3, np.zeros(6), z3, z3, np.array([1.0, 0.0, 0.0]), 1.0, 0.0, 1e-3,
                       1e-3, np.zeros(6), np.zeros(3), np.zeros(4))
