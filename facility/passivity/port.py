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

That is the port against a bumper fixed in inertial space. A contact between the servicer's tool
and the client is a two-body port (``bind_pair``, facility.passivity.pair): the relative velocity
at the servicer's tool point, the controller's force an equal and opposite pair there, the
servicer's half applied by the plant in the same cycle (docs/passivity.md section 7c). Both take
the ``in_flight`` modes (docs/passivity.md section 2b) and keep the peaks of the port energy's
bound (``bound_block``).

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

from facility.passivity.in_flight import StiffnessEstimate
from facility.passivity.in_flight import stiffness_update as _stiffness_update
from facility.passivity.in_flight import work_kernel as _work
from facility.passivity.observer import F_FLOOR_N, DelayPassivity, delay_pc_step, port_peaks as _peaks
from facility.passivity.pair import pair_port_step
from facility.passivity.pair_normal import pair_port_step_normal, pair_port_step_velocity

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
                 max_emulation_energy_J: float | None, reserve_in_flight: bool = False, in_flight: str = "none",
                 f_floor_N: float = F_FLOOR_N, axes: str = "inertial", rule_in_flight: str = "first_order") -> None:
        self.h = float(dt_s)
        if rule_in_flight not in ("first_order", "second_order"):
            raise ValueError(f"ClientPort: rule_in_flight must be first_order or second_order, got {rule_in_flight!r}")
        # the energy rule's second-order estimate (in_flight.py): k from the force's rate over the rendered
        # motion's, the least rendered step the KUKA resolves (v_floor over a step); None: first order
        self.stiffness = (StiffnessEstimate(float(v_floor_mps) * self.h, float(f_floor_N))
                          if rule_in_flight == "second_order" else None)
        if self.stiffness is not None:  # its two kernels compiled (or loaded) here, not at the first rule call
            from facility.passivity.in_flight import warm_up as warm_in_flight

            warm_in_flight()
        kernels = {"inertial": pair_port_step, "normal": pair_port_step_normal, "velocity": pair_port_step_velocity}
        if axes not in kernels:
            raise ValueError(f"ClientPort: axes must be one of {sorted(kernels)}, got {axes!r}")
        # the two-body port's controller per inertial axis, or directed: the contact normal or the
        # relative velocity (pair_normal.py)
        self._pair_kernel = kernels[axes]
        if reserve_in_flight:
            in_flight = "reserve"
        self.f_floor_N = float(f_floor_N)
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
        if self.stiffness is not None:
            from facility.errors import ModelError

            raise ModelError("facility.passivity.rule_in_flight: second_order needs a port against a bumper "
                             "(client.bumper); this contact is between the servicer's tool and the client")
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
        if self.stiffness is not None:
            self.stiffness.reset()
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
        self._pair_kernel(pc.energy_J, pc.alpha, pc.force_N, wrench_com_i, vc.pos_m, vc.linvel_mps, vc.angvel_radps,
                       vc.R, inv_I, vc.mass_kg, p_s_m, self._p_s_prev, q_lab_m, lab_pos, lab_rot, self._r_b_prev,
                       self._F_prev, self.d_pending, self.h, pc.alpha_max, pc.v_floor_mps, pc.active, self.in_flight,
                       self.peaks, self._v_c, self._aux, self.f_floor_N)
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
            if self.max_emulation_energy_J is not None and pos_m is not None:
                self._pending_into(pos_m, lab_pos_m)  # the energy rule reads the net estimate (violation)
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
        if self.in_flight == 0 and self.max_emulation_energy_J is not None and pos_m is not None:
            self._pending_into(pos_m, lab_pos_m)  # the energy rule reads the net estimate (violation)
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

    def _pending_into(self, pos_m: np.ndarray, lab_pos_m: np.ndarray) -> None:
        """d = x + h v_c - x_r into ``d_pending``: the displacement commanded this step and not yet
        rendered (the ``in_flight`` modes compute it themselves; the two-body kernel always does)."""
        d = self.d_pending
        np.multiply(self._v_c, self.h, out=d)
        d += pos_m
        d -= lab_pos_m

    def net_created_J(self) -> float:
        """The energy the loop has really created so far [J]: -(E + F . d) (docs/passivity.md 2b).

        E(k) is exact bookkeeping, but during a contact it also holds the energy in flight: the
        displacement d the virtual client has commanded and the KUKA has not rendered yet will, against
        the force F, bring F . d into E whatever is done now (first order; on a linear spring exactly
        F . d - k |d|^2 / 2). So E + F . d is what E will be once the loop has rendered what it was
        told. F is this step's measured force (before the controller's), d this step's pending
        displacement (``d_pending``); F is 0 outside contact, where this is -E. The first order is a lower
        bound of the created energy for any unilateral spring (facility/passivity/in_flight.py); with
        ``rule_in_flight="second_order"`` W = F . d - k (n . d)^2 / 2 (in_flight_work_J), k estimated from
        this step's force and rendered position against the last's: call it once a cycle (the rule does)."""
        F, d = self._F_prev, self.d_pending
        if self.stiffness is not None:  # rule_in_flight: second_order (in_flight.py)
            if self._p_prev is None:
                return -self.energy_J
            st = self.stiffness
            k = _stiffness_update(st.state, F, self._p_prev, st.dx_floor2, st.f_floor2)
            return -(self.energy_J + _work(F, d, k))
        return -(self.energy_J + float(F[0] * d[0] + F[1] * d[1] + F[2] * d[2]))

    def violation(self) -> float | None:
        """The net energy the loop created [J] (``net_created_J``) if it exceeds the bound, else None.

        The rule reads the net estimate, not -E: with the energy in flight in it, -E dips by up to
        F_peak v_peak (tau + 2 h) during a contact that creates nothing (stable compensated bounces dip
        0.1 J at 48 ms on 1e4 N/m, 0.3 J at 36 ms on 1e5 N/m: docs/passivity.md 6c), and a rule on -E
        stops them."""
        if self.max_emulation_energy_J is None:
            return None
        created = self.net_created_J()
        return created if created > self.max_emulation_energy_J else None

    def record(self, out: np.ndarray) -> None:
        out[0] = self.pc.energy_J.sum()
        out[1:4] = self.pc.alpha


def make_client_port(cfg, mass_kg: float, dt_s: float) -> ClientPort | None:
    """The port of a ``facility.passivity`` block, or None when it asks for nothing."""
    if cfg is None or not (cfg.observe or cfg.delay):
        return None
    return ClientPort(mass_kg, dt_s, cfg.delay, cfg.alpha_max_Ns_per_m, cfg.v_floor_mps, cfg.max_emulation_energy_J,
                      in_flight=cfg.in_flight if cfg.delay else "none", f_floor_N=cfg.f_floor_N, axes=cfg.port_axes,
                      rule_in_flight=cfg.rule_in_flight)


def warm_up() -> None:
    """Compile ``port_step`` and ``pair_port_step`` for the argument types the rig passes (float64
    arrays, C views, floats, ints)."""
    w = np.zeros(6)
    z = np.zeros(3)
    port_step(z.copy(), z.copy(), z.copy(), w[:3], z, z, z.copy(), z.copy(), z.copy(), z.copy(),
              1e-6, 1e-3, 1.0, 1e-5, 0, np.zeros(2))
    _peaks(np.zeros(2), w[:3], z)  # the numpy path (an in_flight mode on a bumper) calls it from Python
    x = np.zeros(25)
    for kernel in (pair_port_step, pair_port_step_normal, pair_port_step_velocity):
        kernel(z.copy(), z.copy(), z.copy(), w, z, z, z, x[16:25].reshape(3, 3), np.ones(3), 1.0, z,
               z.copy(), z, z, np.eye(3), z.copy(), z.copy(), z.copy(), 1e-3, 1.0, 1e-5, 0, 0, np.zeros(2), z.copy(),
               np.zeros(10), 0.1)
