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

from facility.passivity.observer import DelayPassivity, damper_axis, delay_pc_step

__all__ = ["ClientPort", "make_client_port", "port_step", "pair_port_step", "warm_up", "PORT_CHANNELS", "BETA_CHANNELS", "record_beta"]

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
def _peaks(peaks, F, v):
    f = (F[0] * F[0] + F[1] * F[1] + F[2] * F[2]) ** 0.5
    s = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) ** 0.5
    if f > peaks[0]:
        peaks[0] = f
    if s > peaks[1]:
        peaks[1] = s


@njit(cache=True)
def port_step(E, alpha, u, F, v_mps, lab_pos_m, p_prev, F_prev, v_c, p_r, b, h, alpha_max, v_floor, active, peaks):
    """``ClientPort.step`` without the in-flight reserve, after the first step, in one compiled call
    (the observer is on by default with a client: it has to cost a few us). The same floating-point
    operations in the same order as the numpy path (v_c = F b + v, P_r = dp (F_prev / h), the
    observer/controller, F += u), so its results are bit-identical to it. F is updated in place;
    ``peaks`` (2,) keeps the largest |F| [N] and |v_c| [m/s] (for the port energy's bound)."""
    for i in range(3):
        v_c[i] = F[i] * b + v_mps[i]
        p_r[i] = (lab_pos_m[i] - p_prev[i]) * (F_prev[i] / h)
        p_prev[i] = lab_pos_m[i]
        F_prev[i] = F[i]
    _peaks(peaks, F, v_c)
    delay_pc_step(E, alpha, u, F, v_c, p_r, b, h, alpha_max, v_floor, active)
    for i in range(3):
        F[i] += u[i]


IN_FLIGHT_MODES = {"none": 0, "reserve": 1, "net": 2}


@njit(cache=True)
def pair_port_step(E, alpha, u, wrench, c, v, w, R, inv_I_b, m, p_s, p_s_prev, q_lab, lab_pos, lab_rot, r_b_prev,
                   F_prev, d_pending, h, alpha_max, v_floor, active, in_flight, peaks, v_rel, aux):
    """The port of a contact between the two virtual bodies (servicer tool and client), one step, in place.

    The port's velocity is the relative one at the servicer's tool point p_s (inertial, the point
    the wrist wrench is taken about): the client's material point there minus the tool point.
    The controller's force is a pair: +u on the client at p_s (``wrench`` about the client COM
    gets u and the torque (p_s - c - v h/2) x u), -u on the servicer at p_s (the plant applies
    it to the base integrator's momentum in the same cycle), so the pair's linear and angular
    momentum cancel to rounding (docs/passivity.md section 7c).

    Args:
        E, alpha, u: the observer's energy per axis [J], the damping [N s/m], the client's force [N] (3,).
        wrench: the client's wrench about its COM, inertial [N, N m] (6,), updated in place.
        c, v, w, R, inv_I_b, m: the virtual client before its step: COM [m], velocity [m/s],
            angular velocity [rad/s], attitude (client -> inertial), 1 / body inertia [1/(kg m^2)], mass [kg].
        p_s: the servicer's virtual tool point now [m]; p_s_prev: at the last step (updated).
        q_lab: the lab tool point now, inertial [m]; lab_pos, lab_rot: the mockup's sensed pose, inertial.
        r_b_prev: the mockup's material point at the lab tool point at the last step, mockup axes (updated).
        F_prev: the force held over the last interval (updated). d_pending: out, the pending
            relative displacement (commanded minus rendered) [m] (3,).
        in_flight: 0 E to 0; 1 E to max(-F d, 0) (the reserve); 2 E to -F d (the net: energy in
            flight is neither paid early nor owed; docs/passivity.md section 2b).
        peaks: the largest |F| [N] and |v_rel| [m/s] so far (updated); v_rel: out, the relative
            commanded velocity of this step before the controller [m/s] (3,).
    """
    F = wrench[:3]
    r = np.empty(3)
    for i in range(3):
        r[i] = p_s[i] - c[i]
    # The client's material point at p_s: commanded mean velocity over the step (the midpoint
    # integrator's translation, the angular velocity at the step's start); the tool point's
    # virtual velocity over the interval just ended.
    wr = np.empty(3)
    wr[0] = w[1] * r[2] - w[2] * r[1]
    wr[1] = w[2] * r[0] - w[0] * r[2]
    wr[2] = w[0] * r[1] - w[1] * r[0]
    # Rendered: the mockup's point that was at the lab tool point last step, where it is now,
    # relative to the lab tool point now (the relative displacement over the interval).
    rb = np.empty(3)
    for i in range(3):
        rb[i] = lab_pos[i] - q_lab[i] + lab_rot[i, 0] * r_b_prev[0] + lab_rot[i, 1] * r_b_prev[1] \
            + lab_rot[i, 2] * r_b_prev[2]
    rl = np.empty(3)
    for i in range(3):
        rl[i] = q_lab[i] - lab_pos[i]
    for i in range(3):  # this step's material point, mockup axes (R^T (q_lab - lab_pos))
        r_b_prev[i] = lab_rot[0, i] * rl[0] + lab_rot[1, i] * rl[1] + lab_rot[2, i] * rl[2]
    # Pending: the same client point (virtual body axes) rendered, minus the tool rendered:
    # commanded relative position 0 now (the point is at p_s), d = 0 - rendered relative position,
    # plus the relative displacement this step commands (below).
    rv = np.empty(3)
    for i in range(3):
        rv[i] = R[0, i] * r[0] + R[1, i] * r[1] + R[2, i] * r[2]
    for i in range(3):
        d_pending[i] = rl[i] - (lab_rot[i, 0] * rv[0] + lab_rot[i, 1] * rv[1] + lab_rot[i, 2] * rv[2])
    # The mobility of the client's point per axis: h/2 (1/m + ([r]x^T I^-1 [r]x)_ii), I^-1 = R diag R^T.
    Iw = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            Iw[i, j] = R[i, 0] * inv_I_b[0] * R[j, 0] + R[i, 1] * inv_I_b[1] * R[j, 1] + R[i, 2] * inv_I_b[2] * R[j, 2]
    for i in range(3):
        # ([r]x^T Iw [r]x)_ii = k^T Iw k, k = r x e_i (the client point's response to a force at r)
        k0 = 0.0 if i == 0 else (-r[2] if i == 1 else r[1])
        k1 = (r[2] if i == 0 else (0.0 if i == 1 else -r[0]))
        k2 = (-r[1] if i == 0 else (r[0] if i == 1 else 0.0))
        kk = (k0 * (Iw[0, 0] * k0 + Iw[0, 1] * k1 + Iw[0, 2] * k2) + k1 * (Iw[1, 0] * k0 + Iw[1, 1] * k1 + Iw[1, 2] * k2)
              + k2 * (Iw[2, 0] * k0 + Iw[2, 1] * k1 + Iw[2, 2] * k2))
        # The servicer takes its half of the pair as an impulse at the sample (apply_impulse): its
        # work is at the tool point's velocity at the sample, the mean of the intervals' either side.
        # Known a step late: booked with an estimate (the interval just ended, extrapolated half a
        # step), then made exact (this step's interval gives last sample's velocity).
        vs_act = (p_s[i] - p_s_prev[i]) / h  # over the interval just ended
        if aux[9] >= 2.0:
            E[i] += aux[i] * (0.5 * (aux[6 + i] + vs_act) - aux[3 + i]) * h
            vs_est = 1.5 * vs_act - 0.5 * aux[6 + i]
        else:
            vs_est = vs_act
        aux[6 + i] = vs_act
        aux[3 + i] = vs_est
        vc = v[i] + F[i] * (h / (2.0 * m)) + wr[i] - vs_est
        v_rel[i] = vc
        pr = rb[i] * (F_prev[i] / h)
        d_pending[i] += h * vc  # to the relative position this step commands
        shift = 0.0
        if in_flight != 0:
            shift = -F[i] * d_pending[i]
            if in_flight == 1 and shift < 0.0:
                shift = 0.0
        b = 0.5 * h * (1.0 / m + kk)
        G = (E[i] - shift) / h + pr
        a, ui = 0.0, 0.0
        if active != 0:
            a, ui = damper_axis(G, F[i], vc, b, alpha_max, v_floor)
        alpha[i] = a
        u[i] = ui
        E[i] = h * (G - (F[i] + ui) * (vc + b * ui)) + shift
        aux[i] = F[i] + ui
        F_prev[i] = F[i]
        p_s_prev[i] = p_s[i]
    _peaks(peaks, F, v_rel)
    aux[9] += 1.0
    # the pair: +u on the client at p_s, about its COM with the lever the exact held-force
    # translation needs (the client's c x u integrates to h (c + v h/2) x u over the step)
    for i in range(3):
        r[i] = p_s[i] - c[i] - 0.5 * h * v[i]
    wrench[3] += r[1] * u[2] - r[2] * u[1]
    wrench[4] += r[2] * u[0] - r[0] * u[2]
    wrench[5] += r[0] * u[1] - r[1] * u[0]
    for i in range(3):
        F[i] += u[i]


class ClientPort:
    """The client F/T port's observer (and controller if ``active``), preallocated.

    Two kinds of port: against a bumper fixed in inertial space (``step``: the client's COM
    velocity, the force at its COM), and, after ``bind_pair``, a contact between the two
    virtual bodies (``step_pair``: the relative velocity at the servicer's tool point, the
    controller's force as an equal and opposite pair there; ``reaction_impulse`` is the
    servicer's half).

    Args:
        in_flight: "none" (E driven to 0), "reserve" (to max(-F d, 0)) or "net" (to -F d): the
            energy the commanded, not yet rendered displacement d will exchange (docs/passivity.md 2b).
    """

    def __init__(self, mass_kg: float, dt_s: float, active: bool, alpha_max: float, v_floor_mps: float,
                 max_emulation_energy_J: float | None, reserve_in_flight: bool = False, in_flight: str = "none") -> None:
        self.h = float(dt_s)
        if reserve_in_flight:
            in_flight = "reserve"
        self.in_flight = IN_FLIGHT_MODES[in_flight]
        self.reserve_in_flight = self.in_flight == 1
        self._reserve = np.zeros(3)
        self.b = self.h / (2.0 * mass_kg)
        self.pc = DelayPassivity(3, dt_s, self.b, alpha_max, v_floor_mps, active)
        self.max_emulation_energy_J = max_emulation_energy_J
        self._F_prev = np.zeros(3)
        self._p_prev = None
        self._v_c = np.zeros(3)
        self._p_r = np.zeros(3)
        self.pair = None  # bind_pair: (virtual client, lab_pos, lab_rot)
        self.d_pending = np.zeros(3)
        self.peaks = np.zeros(2)  # largest |F| [N], |v_c| [m/s] at the port (the bound, bound_block)

    def bind_pair(self, virtual, lab_pos_m: np.ndarray, lab_rot: np.ndarray) -> None:
        """Make this a port between the two virtual bodies: ``step_pair`` reads the virtual
        client and the mockup's sensed pose (arrays updated in place by the client side)."""
        self.pair = (virtual, lab_pos_m, lab_rot, 1.0 / np.asarray(virtual.inertia_kgm2, float))
        self._p_s_prev = np.zeros(3)
        self._r_b_prev = np.zeros(3)
        self._first = True
        self.point_m = np.zeros(3)  # the pair's point (the servicer's tool point) of the last step
        self._p_s_now = np.zeros(3)
        self._q_lab_now = np.zeros(3)
        self._impulse = np.zeros(6)
        self._aux = np.zeros(10)  # last step's F', its servicer velocity estimate, the interval velocity before

    def set_points(self, p_s_m: np.ndarray, q_lab_m: np.ndarray) -> None:
        """The servicer's tool point for this cycle's ``step``: virtual and rendered (lab), inertial [m]."""
        self._p_s_now[:] = p_s_m
        self._q_lab_now[:] = q_lab_m

    def reset(self) -> None:
        self.pc.reset()
        self.peaks[:] = 0.0
        self._F_prev[:] = 0.0
        self._p_prev = None
        if self.pair is not None:
            self._first = True

    @property
    def energy_J(self) -> float:
        return float(self.pc.energy_J.sum())

    def step_pair(self, wrench_com_i: np.ndarray, p_s_m: np.ndarray, q_lab_m: np.ndarray) -> None:
        """One cycle of the two-body port (``pair_port_step``), before the virtual client integrates.

        Args:
            wrench_com_i: the client's wrench about its COM, inertial (6,), the pair's force added.
            p_s_m: the servicer's virtual tool point now, inertial [m].
            q_lab_m: the lab tool point now, mapped to inertial [m].
        """
        vc, lab_pos, lab_rot, inv_I = self.pair
        if self._first:  # nothing rendered yet: the rendered interval starts here
            self._first = False
            self._p_s_prev[:] = p_s_m
            self._F_prev[:] = 0.0
            self._r_b_prev[:] = lab_rot.T @ (q_lab_m - lab_pos)
            self._aux[:] = 0.0
        pc = self.pc
        pair_port_step(pc.energy_J, pc.alpha, pc.force_N, wrench_com_i, vc.pos_m, vc.linvel_mps, vc.angvel_radps,
                       vc.R, inv_I, vc.mass_kg, p_s_m, self._p_s_prev, q_lab_m, lab_pos, lab_rot, self._r_b_prev,
                       self._F_prev, self.d_pending, self.h, pc.alpha_max, pc.v_floor_mps, pc.active, self.in_flight,
                       self.peaks, self._v_c, self._aux)
        self.point_m[:] = p_s_m

    def reaction_impulse(self, com_i_m: np.ndarray) -> np.ndarray | None:
        """The servicer's half of the last ``step_pair``'s force pair: -u h at the tool point, as an
        impulse about the system COM ``com_i_m`` (inertial) [N s, N m s] (6,); None when u = 0."""
        u = self.pc.force_N
        if not (u[0] != 0.0 or u[1] != 0.0 or u[2] != 0.0):
            return None
        j = self._impulse
        j[:3] = u
        j[:3] *= -self.h
        j[3:] = np.cross(self.point_m - com_i_m, j[:3])
        return j

    def step(self, wrench_com_i: np.ndarray, v_mps: np.ndarray, lab_pos_m: np.ndarray,
             pos_m: np.ndarray | None = None) -> None:
        """One cycle: observe, act (module docstring); ``pos_m`` the virtual client's position
        (inertial, before this step), needed only with an ``in_flight`` mode. A bound pair
        port runs ``step_pair`` on the points of the last ``set_points``."""
        if self.pair is not None:
            self.step_pair(wrench_com_i, self._p_s_now, self._q_lab_now)
            return
        F = wrench_com_i[:3]
        if self.in_flight == 0 and self._p_prev is not None:
            pc = self.pc
            port_step(pc.energy_J, pc.alpha, pc.force_N, F, v_mps, lab_pos_m, self._p_prev, self._F_prev,
                      self._v_c, self._p_r, self.b, self.h, pc.alpha_max, pc.v_floor_mps, pc.active, self.peaks)
            return
        np.multiply(F, self.b, out=self._v_c)
        self._v_c += v_mps
        _peaks(self.peaks, F, self._v_c)
        if self._p_prev is None:
            self._p_prev = lab_pos_m.copy()
            self._p_r[:] = 0.0
        else:
            np.subtract(lab_pos_m, self._p_prev, out=self._p_r)
            self._p_r *= self._F_prev / self.h
            self._p_prev[:] = lab_pos_m
        self._F_prev[:] = F
        if self.in_flight != 0:
            # The energy in flight (docs/passivity.md, section 2b): the displacement the virtual
            # client has commanded and the KUKA has not rendered yet, d = x_c - x_r, is committed
            # (RSI delay periods, interpolation, servo); against F it will put F d into the
            # port's E. "reserve": where that is negative (energy owed to the environment) the
            # controller keeps it in reserve, E driven to R = max(-F d, 0); "net": E driven to
            # R = -F d, both signs (what comes back is not paid for: only the net is dissipated).
            # d runs from what E has rendered (lab_pos, one step old) to what it has commanded
            # (the position this step commands, x + h v_c): the displacement E has not seen rendered.
            R = self._reserve
            d = self.d_pending
            np.multiply(self._v_c, self.h, out=d)
            d += pos_m
            d -= lab_pos_m
            np.multiply(d, F, out=R)
            np.negative(R, out=R)
            if self.in_flight == 1:
                np.maximum(R, 0.0, out=R)
            E = self.pc.energy_J
            E -= R
            u = self.pc.step(F, self._v_c, self._p_r)
            E += R
        else:
            u = self.pc.step(F, self._v_c, self._p_r)
        F += u

    def bound_block(self, loop_delay_s: float) -> dict:
        """The port energy's bound from the loop's parameters (docs/passivity.md section 2b):

            E(k) >= -B,  B = F_peak v_peak (tau + 2 h)

        F_peak, v_peak the largest force and commanded speed the port saw, tau the loop's delay
        (``loop_delay_s``: (D + 1) P h, plus the servo's lag bound without interpolation): the
        displacement commanded and not yet rendered is at most v_peak (tau + h) long (the loop's
        delay and the step just commanded), its work against the force at most F_peak times that,
        and the observer learns the rendered power a step late (F_peak v_peak h). It holds for the
        compensated port while the damping is below its cap and the speed above its floor; the
        uncompensated port has no bound (E falls by all the energy the loop creates)."""
        f, v = float(self.peaks[0]), float(self.peaks[1])
        return {"port_energy_bound_J": f * v * (loop_delay_s + 2.0 * self.h), "port_peak_force_N": f,
                "port_peak_speed_mps": v, "port_loop_delay_bound_s": float(loop_delay_s)}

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
                      in_flight=cfg.in_flight if cfg.delay else "none")


def warm_up() -> None:
    """Compile ``port_step`` and ``pair_port_step`` for the argument types the rig passes (float64
    arrays, C views, floats, ints)."""
    w = np.zeros(6)
    z = np.zeros(3)
    port_step(z.copy(), z.copy(), z.copy(), w[:3], z, z, z.copy(), z.copy(), z.copy(), z.copy(),
              1e-6, 1e-3, 1.0, 1e-5, 0, np.zeros(2))
    x = np.zeros(25)
    pair_port_step(z.copy(), z.copy(), z.copy(), w, z, z, z, x[16:25].reshape(3, 3), np.ones(3), 1.0, z,
                   z.copy(), z, z, np.eye(3), z.copy(), z.copy(), z.copy(), 1e-3, 1.0, 1e-5, 0, 0, np.zeros(2), z.copy(), np.zeros(10))
