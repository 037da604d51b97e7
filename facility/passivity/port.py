"""The delay's passivity observer/controller at the facility's client F/T port (issue 13 item 2).

Per 1 ms cycle, in facility.client_robot.rig.ClientSide.advance, before the virtual client
integrates the flange wrench mapped to its COM (inertial axes), ``ClientPort.step``:

* F: the measured force on the client [N] (wrench_com_i[:3]), held over the step to come;
* v_c: the virtual client's commanded mean velocity of that step, v + h F / 2m (its
  "midpoint" integrator renders exactly x + h v + h^2 F / 2m), mobility b = h / 2m;
* P_r: the power the contact put into the mockup over the last rendered interval: the force
  held over it (this port's previous F) times the mockup's displacement over it / h (the
  mockup pose the lab sensed, ``lab_pos``, one step old like the force: the pair matches);
* the observer/controller (facility.passivity.observer.DelayPassivity) returns the damping
  force u, added to wrench_com_i[:3]; E(k) per axis is kept for the trace and the energy rule.

Trace columns (``PORT_CHANNELS``, only with ``facility.passivity.observe`` or ``delay``):
``port_energy_J`` (the port's E summed over its axes), ``passivity_alpha_{x,y,z}`` [N s/m].

The passive integrator's correction (``BETA_CHANNELS``, only with ``facility.passivity.integrator``;
``record_beta``): ``passivity_beta_J`` the energy the step's correction removed [J] (>= 0: the
midpoint rule's positive rotational excess, docs/passivity.md section 8) and ``passivity_beta``
the factor it scaled the angular momentum by (1: nothing removed; sqrt(1 - e / T_rot)).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from facility.passivity.observer import DelayPassivity, delay_pc_step

__all__ = ["ClientPort", "make_client_port", "port_step", "warm_up", "PORT_CHANNELS", "BETA_CHANNELS", "record_beta"]

PORT_CHANNELS = ["port_energy_J"] + [f"passivity_alpha_{a}" for a in "xyz"]
BETA_CHANNELS = ["passivity_beta_J", "passivity_beta"]


def record_beta(virtual, out: np.ndarray) -> None:
    """The passive integrator's correction of the last step into ``out`` (2,): [removed J, L scale].

    The correction scaled L from the midpoint's T_rot to T_rot - e (virtual.py), so the factor
    is sqrt(T_after / (T_after + e)), T_after = L . w / 2 of the state after the step.
    """
    e = virtual._x[30]  # StepEnergy.removed_J (virtual.last_step without the tuple)
    out[0] = e
    if e > 0.0:
        t_after = 0.5 * float(virtual._L @ virtual.angvel_radps)
        out[1] = np.sqrt(t_after / (t_after + e))
    else:
        out[1] = 1.0


@njit(cache=True)
def port_step(E, alpha, u, F, v_mps, lab_pos_m, p_prev, F_prev, v_c, p_r, b, h, alpha_max, v_floor, active):
    """``ClientPort.step`` without the in-flight reserve, after the first step, in one compiled call
    (the observer is on by default with a client: it has to cost a few us). The same floating-point
    operations in the same order as the numpy path (v_c = F b + v, P_r = dp (F_prev / h), the
    observer/controller, F += u), so its results are bit-identical to it. F is updated in place."""
    for i in range(3):
        v_c[i] = F[i] * b + v_mps[i]
        p_r[i] = (lab_pos_m[i] - p_prev[i]) * (F_prev[i] / h)
        p_prev[i] = lab_pos_m[i]
        F_prev[i] = F[i]
    delay_pc_step(E, alpha, u, F, v_c, p_r, b, h, alpha_max, v_floor, active)
    for i in range(3):
        F[i] += u[i]


class ClientPort:
    """The client F/T port's observer (and controller if ``active``), preallocated."""

    def __init__(self, mass_kg: float, dt_s: float, active: bool, alpha_max: float, v_floor_mps: float,
                 max_emulation_energy_J: float | None, reserve_in_flight: bool = False) -> None:
        self.h = float(dt_s)
        self.reserve_in_flight = bool(reserve_in_flight)
        self._reserve = np.zeros(3)
        self.b = self.h / (2.0 * mass_kg)
        self.pc = DelayPassivity(3, dt_s, self.b, alpha_max, v_floor_mps, active)
        self.max_emulation_energy_J = max_emulation_energy_J
        self._F_prev = np.zeros(3)
        self._p_prev = None
        self._v_c = np.zeros(3)
        self._p_r = np.zeros(3)

    def reset(self) -> None:
        self.pc.reset()
        self._F_prev[:] = 0.0
        self._p_prev = None

    @property
    def energy_J(self) -> float:
        return float(self.pc.energy_J.sum())

    def step(self, wrench_com_i: np.ndarray, v_mps: np.ndarray, lab_pos_m: np.ndarray,
             pos_m: np.ndarray | None = None) -> None:
        """One cycle: observe, act (module docstring); ``pos_m`` the virtual client's position
        (inertial, before this step), needed only with ``reserve_in_flight``."""
        F = wrench_com_i[:3]
        if not self.reserve_in_flight and self._p_prev is not None:
            pc = self.pc
            port_step(pc.energy_J, pc.alpha, pc.force_N, F, v_mps, lab_pos_m, self._p_prev, self._F_prev,
                      self._v_c, self._p_r, self.b, self.h, pc.alpha_max, pc.v_floor_mps, pc.active)
            return
        np.multiply(F, self.b, out=self._v_c)
        self._v_c += v_mps
        if self._p_prev is None:
            self._p_prev = lab_pos_m.copy()
            self._p_r[:] = 0.0
        else:
            np.subtract(lab_pos_m, self._p_prev, out=self._p_r)
            self._p_r *= self._F_prev / self.h
            self._p_prev[:] = lab_pos_m
        self._F_prev[:] = F
        if self.reserve_in_flight:
            # The energy in flight (docs/passivity.md, section 2b): the displacement the virtual
            # client has commanded and the KUKA has not rendered yet, x_c - x_r, is committed
            # (RSI delay periods, interpolation, servo); against F it will put F (x_c - x_r) into
            # the port's E. Where that is negative (energy owed to the environment) the
            # controller keeps it in reserve: it drives E to R = max(-F (x_c - x_r), 0), not to 0.
            R = self._reserve
            np.subtract(pos_m, lab_pos_m, out=R)
            R *= F
            np.negative(R, out=R)
            np.maximum(R, 0.0, out=R)
            E = self.pc.energy_J
            E -= R
            u = self.pc.step(F, self._v_c, self._p_r)
            E += R
        else:
            u = self.pc.step(F, self._v_c, self._p_r)
        F += u

    def violation(self) -> float | None:
        """The observed energy created [J] if it exceeds the bound, else None."""
        if self.max_emulation_energy_J is None:
            return None
        created = -self.energy_J
        return created if created > self.max_emulation_energy_J else None

    def record(self, out: np.ndarray) -> None:
        out[0] = self.pc.energy_J.sum()
        out[1:4] = self.pc.alpha


def make_client_port(cfg, mass_kg: float, dt_s: float) -> ClientPort | None:
    """The port of a ``facility.passivity`` block, or None when it asks for nothing."""
    if cfg is None or not (cfg.observe or cfg.delay):
        return None
    return ClientPort(mass_kg, dt_s, cfg.delay, cfg.alpha_max_Ns_per_m, cfg.v_floor_mps, cfg.max_emulation_energy_J,
                      cfg.reserve_in_flight)


def warm_up() -> None:
    """Compile ``port_step`` for the argument types the rig passes (float64 arrays, C views, floats, int)."""
    w = np.zeros(6)
    z = np.zeros(3)
    port_step(z.copy(), z.copy(), z.copy(), w[:3], z, z, z.copy(), z.copy(), z.copy(), z.copy(),
              1e-6, 1e-3, 1.0, 1e-5, 0)
