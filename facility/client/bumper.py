"""The bumper: a unilateral linear spring-damper acting on the client body as an applied wrench.

Each cycle, from the state the row describes (t_k), the bumper's force on the client is

    d  = (p_face - p_mid) . n          penetration of the contact point [m] (> 0: in contact)
    d' = -v_p . n                      its rate [m/s]
    f  = n max(0, k d + c d')          while d > 0, else 0 [N]

with p_mid = p + v_p h / 2 the contact point predicted half a step ahead (and the damper's
rate d' of the mid-step velocity, v_p + a h / 2 with the acceleration of the last step's
force along n): the force is held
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

from facility.client.model import CLIENT_BODY, CLIENT_FREE

__all__ = ["Bumper", "BUMPER_CHANNELS", "bumper_wrench_into"]

BUMPER_CHANNELS = [f"bumper_f{a}" for a in "xyz"] + [f"bumper_point_{a}" for a in "xyz"] + ["bumper_penetration_m"]


@njit(cache=True)
def bumper_wrench_into(com, R9, v_lin, w_body, r_c, p_face, n, k, c, h, inv_mass, wrench, point):
    """The bumper's wrench on the body (world axes, about the COM) into ``wrench`` (6,), the
    contact point into ``point`` (3,); returns the penetration of the predicted midpoint [m].

    com: body COM (= body frame origin) [m]; R9: MuJoCo's row-major rotation (9,); v_lin:
    COM velocity, world [m/s]; w_body: angular velocity, body axes [rad/s]; r_c: contact
    point, body frame [m]; p_face, n: the face's point and unit normal; k [N/m], c [N s/m]; h [s].
    """
    r = np.empty(3)
    w = np.empty(3)
    for i in range(3):
        r[i] = R9[3 * i] * r_c[0] + R9[3 * i + 1] * r_c[1] + R9[3 * i + 2] * r_c[2]
        w[i] = R9[3 * i] * w_body[0] + R9[3 * i + 1] * w_body[1] + R9[3 * i + 2] * w_body[2]
    vp0 = v_lin[0] + w[1] * r[2] - w[2] * r[1]
    vp1 = v_lin[1] + w[2] * r[0] - w[0] * r[2]
    vp2 = v_lin[2] + w[0] * r[1] - w[1] * r[0]
    point[0] = com[0] + r[0]
    point[1] = com[1] + r[1]
    point[2] = com[2] + r[2]
    d = ((p_face[0] - point[0] - 0.5 * h * vp0) * n[0] + (p_face[1] - point[1] - 0.5 * h * vp1) * n[1]
         + (p_face[2] - point[2] - 0.5 * h * vp2) * n[2])
    fn_prev = wrench[0] * n[0] + wrench[1] * n[1] + wrench[2] * n[2]
    dd = -(vp0 * n[0] + vp1 * n[1] + vp2 * n[2]) - 0.5 * h * inv_mass * fn_prev
    p = k * d + c * dd
    f = p if (d > 0.0 and p > 0.0) else 0.0
    for i in range(3):
        wrench[i] = f * n[i]
    wrench[3] = r[1] * wrench[2] - r[2] * wrench[1]
    wrench[4] = r[2] * wrench[0] - r[0] * wrench[2]
    wrench[5] = r[0] * wrench[1] - r[1] * wrench[0]
    return d


class Bumper:
    """The bumper of a ``client.bumper`` block in a compiled scene with the client (preallocated).

    Args:
        model: the scene. cfg: facility.client.bumper_config.BumperCfg. dt_s: the step [s].
    """

    def __init__(self, model: mujoco.MjModel, cfg, dt_s: float) -> None:
        self.body = model.body(CLIENT_BODY).id
        jnt = model.joint(CLIENT_FREE).id
        self.vadr = int(model.jnt_dofadr[jnt])
        self.k = float(cfg.stiffness_N_per_m)
        self.c = float(cfg.damping_Ns_per_m)
        self.h = float(dt_s)
        self.inv_mass = 1.0 / float(model.body_mass[self.body])
        self.p_face = np.asarray(cfg.face_point_m, float)
        self.normal = np.asarray(cfg.normal, float)
        self.r_c = np.asarray(cfg.contact_point_m, float)
        self.wrench = np.zeros(6)
        self.point = np.zeros(3)
        self.penetration_m = 0.0

    def sample(self, d: mujoco.MjData) -> None:
        """The wrench of the step that starts at the state of ``d`` (positions and velocities)."""
        va = self.vadr
        self.penetration_m = bumper_wrench_into(d.xpos[self.body], d.xmat[self.body], d.qvel[va:va + 3],
                                                d.qvel[va + 3:va + 6], self.r_c, self.p_face, self.normal,
                                                self.k, self.c, self.h, self.inv_mass, self.wrench, self.point)

    def apply(self, d: mujoco.MjData) -> None:
        """Hold the sampled wrench over the next step (the client's row of ``xfrc_applied``)."""
        d.xfrc_applied[self.body] = self.wrench

    def record(self, out: np.ndarray) -> None:
        out[0:3] = self.wrench[:3]
        out[3:6] = self.point
        out[6] = self.penetration_m


def warm_up() -> None:
    """Compile ``bumper_wrench_into`` for the argument types the reference plant passes (MjData rows)."""
    z3 = np.zeros(3)
    bumper_wrench_into(z3, np.eye(3).ravel(), z3, z3, z3, z3, np.array([1.0, 0.0, 0.0]), 1.0, 0.0, 1e-3, 1.0,
                       np.zeros(6), np.zeros(3))
