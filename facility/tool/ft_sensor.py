"""The facility's 6-axis force/torque sensors and their compensation of the load they carry.

One sensor model, two instances: the LWR's wrist sensor (between link 7 and the tool,
``WristFT``) and, with a client, the client KUKA's flange sensor under the client mockup
(facility.client_robot, built as ``FTSensor``). What follows is written for the wrist;
for the flange sensor read "mockup" for "tool" and "the KUKA flange" for "link 7".

The sensor (facility.models.add_tool) is a MuJoCo force + torque sensor pair on site
``ft_sensor`` at the origin of the tool body, between link 7 and the tool. MuJoCo gives
the interaction wrench between the site's body and its parent: the wrench link 7 exerts
on the tool, in the site frame, torque about the site (a 2 kg tool held still with the
flange up: MuJoCo's force sensor gives +19.62 N along z, link 7 holding the tool up). A
real 6-axis sensor reports the load the tool puts on it, so the reading here is the
negative (-19.62 N in that case; tests/test_tool.py checks it and the torque c x m g):

    ft = [f; tau] = wrench the tool exerts on the wrist, sensor frame, about its origin.

Newton-Euler for the tool (mass m, COM c and inertia I about it, all in the sensor
frame; external wrench [f_e; tau_e] on the tool about the sensor origin):

    ft_f   = f_e - m (a_c - g)
    ft_tau = tau_e - c x m (a_c - g) - I alpha - w x I w

so the facility compensates the tool's gravity and inertia with the tool's model
(arm.tool: m, c, I) and the sensor frame's motion:

    F_e = ft + [m s_c; c x m s_c + I alpha + w x I w],  s_c = s_o + alpha x c + w x (w x c),

where s_o = a_o - g is the specific force at the sensor origin (what an accelerometer
there reads) and [w, alpha] the angular velocity and acceleration, all in sensor axes.
What the facility compensates with, and why: the tool's model is the scenario's (the
same numbers the plant uses, unless a fault says otherwise); the motion is MuJoCo's
``mj_objectVelocity`` / ``mj_objectAcceleration`` of the sensor site, i.e. the true
motion of the flange. A real facility obtains it from the LWR's and the KUKA's
kinematics and differentiated encoders (or an IMU on the flange); the error of that
estimate is not modelled here (it would add to the sensor noise).

Timing: MuJoCo evaluates sensors, accelerations and ``cfrc_ext`` in the forward pass of
``mj_step``, before it integrates; the lab's integrator (implicitfast) evaluates them
once, at the state the step starts from. So the reading available at cycle k+1 is the
wrench of the interval [t_k, t_k+1] as the lab's integrator applied it: the F/T columns
of row k+1 describe t_k (one cycle of latency, as a sampled sensor has), and the truth
columns (``contact_*``, ``in_contact``) the same instant.

Truth (``contact_*``): MuJoCo's external wrench on the tool body (``cfrc_ext``: every
contact on the tool and ``xfrc_applied``, the ee_wrench fault), moved to the sensor
origin and sensor axes: the wrench the compensated reading estimates.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numba import njit

from controllers.kernels import cross_into as _cross
from facility.models import FT_FORCE, FT_SITE, FT_TORQUE, LWR_PREFIX, PROBE_GEOM, TOOL_BODY, ToolParams

__all__ = ["FTSensor", "WristFT", "FT_CHANNELS", "compensate_into", "external_wrench_into"]

_W = ("fx", "fy", "fz", "tx", "ty", "tz")
FT_CHANNELS = ([f"ft_wrist_{a}" for a in _W] + [f"ft_comp_{a}" for a in _W] + [f"contact_{a}" for a in _W]
               + ["in_contact"])


@njit(cache=True)
def compensate_into(ft, acc, vel, mass, com, inertia, out):
    """F_e = ft + the tool's gravity and inertia wrench (module docstring), sensor frame.

    Args:
        ft: the reading (6,): wrench the tool exerts on the wrist [N, Nm], sensor frame.
        acc: [alpha (rad/s^2), a_o - g (m/s^2)] of the sensor frame in its own axes (6,).
        vel: [w (rad/s), v_o (m/s)] of the sensor frame in its own axes (6,).
        mass, com, inertia: the load model: kg, COM (3,) [m], inertia about the COM in
            sensor axes (3x3) [kg m^2] (the tool's is diagonal: its principal axes are the tool axes).
        out: the external wrench on the tool about the sensor origin (6,) [N, Nm].
    """
    t1 = np.empty(3)
    t2 = np.empty(3)
    s = np.empty(3)
    w = vel[:3]
    al = acc[:3]
    _cross(al, com, t1)
    _cross(w, com, t2)
    _cross(w, t2, s)
    for i in range(3):
        s[i] = mass * (acc[3 + i] + t1[i] + s[i])  # m s_c
        out[i] = ft[i] + s[i]
    _cross(com, s, t1)
    for i in range(3):
        t2[i] = inertia[i, 0] * w[0] + inertia[i, 1] * w[1] + inertia[i, 2] * w[2]
    _cross(w, t2, s)
    for i in range(3):
        out[3 + i] = ft[3 + i] + t1[i] + (inertia[i, 0] * al[0] + inertia[i, 1] * al[1] + inertia[i, 2] * al[2]) + s[i]


@njit(cache=True)
def external_wrench_into(cfrc, ref, site_pos, site_mat, out):
    """MuJoCo's com-based external wrench [tau_ref; f] (world axes, about ``ref``) as
    [f; tau about site_pos] in the site's axes (site_mat row-major 9,)."""
    f = cfrc[3:]
    t = np.empty(3)
    r = np.empty(3)
    for i in range(3):
        r[i] = ref[i] - site_pos[i]
    _cross(r, f, t)
    for i in range(3):
        t[i] += cfrc[i]
    for i in range(3):  # R^T x: column i of R
        out[i] = site_mat[i] * f[0] + site_mat[3 + i] * f[1] + site_mat[6 + i] * f[2]
        out[3 + i] = site_mat[i] * t[0] + site_mat[3 + i] * t[1] + site_mat[6 + i] * t[2]


@njit(cache=True)
def process_into(raw, acc, vel, mass, com, inertia, cfrc, ref, site_pos, site_mat, R_a_w, want_a,
                 comp, truth, comp_a):
    """One call per cycle: ``compensate_into``, ``external_wrench_into`` and, if ``want_a``,
    the compensated wrench in axes a (``rotate_wrench_into`` with R_a_w, world -> a)."""
    compensate_into(raw, acc, vel, mass, com, inertia, comp)
    external_wrench_into(cfrc, ref, site_pos, site_mat, truth)
    if want_a:
        rotate_wrench_into(R_a_w, site_mat, comp, comp_a)


@njit(cache=True)
def rotate_wrench_into(R_a_b, site_mat, w_s, out):
    """out = [R w_f; R w_tau], R = R_a_b @ site_mat (3x3 and row-major 9,): sensor axes to axes a."""
    for i in range(3):
        a0 = R_a_b[i, 0] * site_mat[0] + R_a_b[i, 1] * site_mat[3] + R_a_b[i, 2] * site_mat[6]
        a1 = R_a_b[i, 0] * site_mat[1] + R_a_b[i, 1] * site_mat[4] + R_a_b[i, 2] * site_mat[7]
        a2 = R_a_b[i, 0] * site_mat[2] + R_a_b[i, 1] * site_mat[5] + R_a_b[i, 2] * site_mat[8]
        out[i] = a0 * w_s[0] + a1 * w_s[1] + a2 * w_s[2]
        out[3 + i] = a0 * w_s[3] + a1 * w_s[4] + a2 * w_s[5]


def warm_up() -> None:
    """Compile (or load) ``process_into`` with the argument types ``FTSensor.read`` passes."""
    z6, z3 = np.zeros(6), np.zeros(3)
    process_into(z6, z6.copy(), z6.copy(), 1.0, z3, np.eye(3), z6.copy(), z3.copy(), z3.copy(), np.eye(3).ravel(),
                 np.eye(3), False, np.zeros(6), np.zeros(6), np.zeros(6))


class FTSensor:
    """A MuJoCo force + torque sensor pair between a load body and its parent, and its compensation.

    Each ``read`` fills, all preallocated (6,):
        raw: the reading, the wrench the load exerts on the parent, sensor frame (faults applied);
        compensated: the external wrench on the load, estimated from ``raw`` and the load model;
        truth: MuJoCo's external wrench on the load, same frame and point;
    and ``in_contact`` (any contact on ``contact_geom``).

    Args:
        model: the compiled scene.
        site, body: the sensor's site (its frame is the sensor frame) and the load body.
        force_sensor, torque_sensor: names of the MuJoCo sensors on ``site``.
        mass_kg, com_m, inertia_kgm2: the load model the facility compensates with: mass,
            COM in the sensor frame [m], inertia about the COM in sensor axes (3x3) [kg m^2].
        contact_geom: the geom whose contacts set ``in_contact`` (None: never in contact).
    """

    def __init__(self, model: mujoco.MjModel, site: str, body: str, force_sensor: str, torque_sensor: str,
                 mass_kg: float, com_m, inertia_kgm2, contact_geom: str | None = None) -> None:
        m = model
        self.site = m.site(site).id
        self.body = m.body(body).id
        self.root = int(m.body_rootid[self.body])
        fs, ts = m.sensor(force_sensor), m.sensor(torque_sensor)
        self._f_adr, self._t_adr = int(m.sensor_adr[fs.id]), int(m.sensor_adr[ts.id])
        geom = -1 if contact_geom is None else mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, contact_geom)
        self.probe_geom = int(geom)  # -1: no contact geometry
        self.mass_kg = float(mass_kg)
        self.com_m = np.asarray(com_m, float).copy()
        self.inertia = np.ascontiguousarray(np.asarray(inertia_kgm2, float).reshape(3, 3))
        self.raw = np.zeros(6)
        self.compensated = np.zeros(6)
        self.truth = np.zeros(6)
        self.in_contact = 0.0
        self._acc = np.zeros(6)
        self._vel = np.zeros(6)
        self._site_obj = int(mujoco.mjtObj.mjOBJ_SITE)
        self._eye = np.eye(3)
        self._scratch = np.zeros(6)
        self._bound = None

    def _bind(self, d: mujoco.MjData) -> None:
        sd = d.sensordata
        self._sd_f = sd[self._f_adr:self._f_adr + 3]
        self._sd_t = sd[self._t_adr:self._t_adr + 3]
        self._cfrc = d.cfrc_ext[self.body]
        self._ref = d.subtree_com[self.root]
        self._spos = d.site_xpos[self.site]
        self._smat = d.site_xmat[self.site]
        self._bound = d

    def read(self, m: mujoco.MjModel, d: mujoco.MjData, faults=None, R_a_world: np.ndarray | None = None,
             out_a: np.ndarray | None = None) -> None:
        """Sample the sensor and the truth (of the instant MuJoCo last evaluated: see the module
        docstring); with ``R_a_world`` (3x3, world -> axes a) also write the compensated wrench
        in axes a into ``out_a`` (6,). ``faults``: an object whose ``ft(raw, t_s)`` faults
        the reading in place (the injector's, for the wrist), or None."""
        if d is not self._bound:  # views into d's buffers (they stay put for d's lifetime)
            self._bind(d)
        raw = self.raw
        raw[:3] = self._sd_f
        raw[3:] = self._sd_t
        raw *= -1.0
        if faults is not None:
            faults.ft(raw, d.time)
        mujoco.mj_objectAcceleration(m, d, self._site_obj, self.site, self._acc, 1)
        mujoco.mj_objectVelocity(m, d, self._site_obj, self.site, self._vel, 1)
        want = R_a_world is not None
        process_into(raw, self._acc, self._vel, self.mass_kg, self.com_m, self.inertia, self._cfrc,
                     self._ref, self._spos, self._smat, R_a_world if want else self._eye, want, self.compensated,
                     self.truth, out_a if want else self._scratch)
        self.in_contact = 0.0
        n = d.ncon
        if self.probe_geom >= 0 and n:
            # A loop over the few contacts: numpy's vector test on MuJoCo's contact arrays
            # costs ~20 us a cycle, this ~3 us.
            g, pg = d.contact.geom, self.probe_geom
            for i in range(n):
                if g[i, 0] == pg or g[i, 1] == pg:
                    self.in_contact = 1.0
                    break

    def record(self, out: np.ndarray) -> None:
        """The 19 trace values (FT_CHANNELS order)."""
        out[0:6] = self.raw
        out[6:12] = self.compensated
        out[12:18] = self.truth
        out[18] = self.in_contact


class WristFT(FTSensor):
    """The wrist F/T sensor of a compiled scene that has ``arm.tool`` with a sensor.

    Args:
        model: the compiled scene (LWR under ``lwr/``).
        tool: the tool model the facility compensates with.
        prefix: the LWR's name prefix in the scene ("" for lwr_spec on its own).
    """

    def __init__(self, model: mujoco.MjModel, tool: ToolParams, prefix: str = LWR_PREFIX) -> None:
        super().__init__(model, prefix + FT_SITE, prefix + TOOL_BODY, prefix + FT_FORCE, prefix + FT_TORQUE,
                         tool.mass_kg, tool.com_m, np.diag(np.asarray(tool.inertia_kgm2, float)),
                         contact_geom=prefix + PROBE_GEOM)
