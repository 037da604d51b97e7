"""The client's virtual rigid body on the facility computer (admittance rendering).

On the facility the client satellite does not exist either: the second KUKA carries its
mockup, the flange F/T sensor measures the wrench the servicer's tool puts on it, and this
integrator turns that wrench into the free-floating client's motion, which the robot then
renders (De Stefano, Balachandran, Secchi, "A passivity-based approach for simulating
satellite dynamics with robots", IEEE T-RO 36(1) 2020). Every 1 ms cycle:

    w = wrench_to_com_into(ft_comp, R_i_s, r_i, w)   # F/T reading -> [f; tau about the COM], inertial
    client.step(w)                                   # the wrench held over the step just ended

Frames: inertial frame and axes for every input and output (``pos_m`` the COM, ``quat_wxyz``
and ``R`` client body -> inertial, body axes = the principal axes of ``ClientParams``).

Integrators (``integrator=``), with h = dt_s and the wrench [F; tau] held over the step:

``"midpoint"`` (default). Translation: the exact solution for a held force,
    x+ = x + h v + h^2 F / 2m,  v+ = v + h F / m  (no truncation error: exact for the held
    wrench it is given; how well a held sample stands for a force that varies within the
    step is the sampling's error, not the integrator's).
    Rotation: the inertial angular momentum takes the impulse exactly, L+ = L + h tau;
    the attitude by the implicit midpoint rule on Euler's equations in body axes
    (Pi = I w_b, Pi' = Pi x w_b + tau_b, the gyroscopic term included) with the Cayley map
    as the Lie-group update, R+ = R cay(h w_m), w_m = I^-1 (Pi + Pi+) / 2, Pi+ = R+^T L+;
    solved by fixed point on w_m to rounding (contraction factor ~ h|w| I_max / 2 I_min:
    4 iterations at 3 deg/s, 7 at the schema's 10 rad/s; capped at 60, the count is in
    ``last_step``). Quaternion update q+ = q (x) [1, h w_m / 2] / sqrt(1 + h^2|w_m|^2/4):
    a rotation, so the quaternion stays unit (renormalized against rounding only).
    Second order, symmetric (time-reversible). Torque-free it conserves L (hence |L|)
    and the kinetic energy exactly (both are quadratic invariants, which the implicit
    midpoint rule preserves), so capture_tumbling's 10 s tumble keeps |L| and energy to
    rounding; its only error is a phase error O(h^2) along the exact orbit.
``"passive"``: ``"midpoint"`` plus the energy correction below (non-positive excess).
``"euler"``: explicit Euler (x+ = x + h v, v+ = v + h F/m; Pi+ = Pi + h (Pi x w + tau_b),
    q+ = q (x) exp(h w_b)), first order: the T-RO paper's baseline, kept for the energy
    analysis (its excess is the issue's lead formula) and as a foil in the tests.

Energy (issue 13 item 3). The port work of a step is what the held wrench does along the
displacement the integrator renders: W = F . (x+ - x) + tau . theta, theta the rotation
vector of R+ R^T (inertial axes: a robot moving along that geodesic at a constant rate does
exactly this work against a held torque). The excess of a step is dT - W, dT the change of
the kinetic energy T = m|v|^2/2 + L . w / 2:

* translation, midpoint and passive: dT = F . h (v + v+)/2 = F . (h v + h^2 F/2m) = F . dx,
  excess exactly 0;
* rotation, midpoint: with Pi+ - Pi = h(Pi_m x w_m + tau_b) the exact identity
  dT = (Pi+ - Pi) . w_m holds (T is quadratic in Pi), the gyroscopic term does no work,
  and the torque the scheme applies in body axes is tau_b = (1 - (h/2) [w_m]x) R^T tau
  ([.]x the cross-product matrix; this is
  what makes L+ = L + h tau exact), so dT = h tau . (R w_m) = tau . u with u the Cayley
  vector of the rendered rotation; its rotation vector is theta = 2 atan(|u|/2) u/|u|, so
  the excess is (tau . theta_hat)(2 tan(|theta|/2) - |theta|) ~ (tau . theta_hat)|theta|^3/12:
  third order, positive while the torque speeds the spin up, negative while it brakes;
* explicit Euler: dT - W = h^2/2 (F^T F/m + g^T I^-1 g), g = Pi x w_b + tau_b (body axes),
  >= 0 always: the lead formula h^2 F^T M^-1 F/2 with the gyroscopic term in the
  rotational "force".

``"passive"`` pays the rotational excess back when it is positive: after the midpoint step
it scales L (and w) by sqrt(1 - e/T_rot), which removes exactly e from the kinetic energy,
so the step's excess is min(e, 0) <= 0 (up to rounding); L then takes the impulse minus a
relative e / 2T_rot (third order in h), only on steps where the torque speeds the spin up. This is
the T-RO paper's energy-based velocity correction applied to the one term the integrator
still generates. ``last_step`` reports W, dT, the derived excess and what was removed;
``energy_since_reset`` their sums (for a run's energy budget: the integrator's share).

Cost: one compiled call per step (facility/client/virtual_kernels.py), no allocation.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from facility.client.model import ClientParams
from facility.client.virtual_kernels import (EULER, MIDPOINT, PASSIVE, STATE_SIZE, rotational_excess_J,
                                             set_state_into, step_into, wrench_to_com_into)
from facility.errors import ModelError

__all__ = ["VirtualClient", "INTEGRATORS", "StepEnergy", "EnergyTotals", "wrench_to_com_into", "step_energy_excess_J"]

INTEGRATORS = {"midpoint": MIDPOINT, "passive": PASSIVE, "euler": EULER}


class StepEnergy(NamedTuple):
    """Energy of the last step [J] (virtual.py's "Energy"): port work of force and torque,
    kinetic energy changes, the derived excess, the energy the passive correction removed,
    and the implicit midpoint's fixed-point iterations."""

    work_force_J: float
    work_torque_J: float
    dT_translation_J: float
    dT_rotation_J: float
    derived_excess_J: float
    removed_J: float
    iterations: int

    @property
    def observed_excess_J(self) -> float:
        """dT - W of the step, as the states before and after it say (after the passive
        correction, if any: derived_excess_J - removed_J, to rounding)."""
        return (self.dT_translation_J + self.dT_rotation_J) - (self.work_force_J + self.work_torque_J)


class EnergyTotals(NamedTuple):
    """Sums over the steps since ``reset`` [J]: the port work W of the held wrenches, the
    derived excess (the energy the integrator generated beyond W, before any correction) and
    the energy the passive correction removed. The kinetic energy since reset is
    W + derived - removed (to rounding)."""

    port_work_J: float
    derived_excess_J: float
    removed_J: float


def _vec(name: str, value, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.isfinite(arr).all():
        raise ModelError(f"virtual client: {name} expected {n} finite numbers, got {value!r}")
    return arr


class VirtualClient:
    """The client satellite as a free rigid body integrated from the wrench on it.

    Args:
        params: the client's mass and principal inertia (facility.client.model.ClientParams).
        dt_s: the step [s] (the facility's cycle).
        integrator: "midpoint" (default), "passive" or "euler" (module docstring).

    ``pos_m`` (3,), ``quat_wxyz`` (4,), ``R`` (3, 3), ``linvel_mps`` (3,), ``angvel_radps``
    (3,) are views into one preallocated state, inertial, updated in place by ``step``.
    """

    def __init__(self, params: ClientParams, dt_s: float, integrator: str = "midpoint") -> None:
        if integrator not in INTEGRATORS:
            raise ModelError(f"virtual client: {integrator=} is unknown; choose one of {sorted(INTEGRATORS)}")
        if not (np.isfinite(dt_s) and dt_s > 0.0):
            raise ModelError(f"virtual client: {dt_s=} is not a positive step [s]")
        inertia = np.asarray(params.inertia_kgm2, float)
        self.params = params
        self.dt_s = float(dt_s)
        self.integrator = integrator
        self.mass_kg = float(params.mass_kg)
        self.inertia_kgm2 = inertia.copy()
        self._mode = INTEGRATORS[integrator]
        self._p = np.r_[params.mass_kg, inertia, 1.0 / inertia]
        self._x = np.zeros(STATE_SIZE)
        x = self._x
        self.pos_m = x[0:3]
        self.linvel_mps = x[3:6]
        self.quat_wxyz = x[6:10]
        self._L = x[10:13]
        self.angvel_radps = x[13:16]
        self.R = x[16:25].reshape(3, 3)
        self.reset(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), np.zeros(3))

    def reset(self, pos_m, quat_wxyz, linvel_mps, angvel_radps) -> None:
        """Put the client at a pose and twist (COM, inertial frame and axes)."""
        quat = _vec("quat_wxyz", quat_wxyz, 4)
        norm = float(np.linalg.norm(quat))
        if abs(norm - 1.0) > 1e-6:
            raise ModelError(f"virtual client: quat_wxyz={quat_wxyz!r} is not a unit quaternion (norm {norm:.6g})")
        set_state_into(self._x, self._p, _vec("pos_m", pos_m, 3), quat, _vec("linvel_mps", linvel_mps, 3),
                       _vec("angvel_radps", angvel_radps, 3))

    def step(self, wrench_com_i: np.ndarray) -> None:
        """Advance one dt_s under [f (N); tau (Nm) about the COM], inertial axes (6,), held over the step.

        No checks here (the 1 ms loop); the wrench must be a float64 array of 6.
        """
        step_into(self._x, self._p, wrench_com_i, self._mode, self.dt_s)

    def momentum(self) -> np.ndarray:
        """[P (N s); L about the COM (N m s)], inertial axes (6,), a new array."""
        return np.r_[self.mass_kg * self.linvel_mps, self._L]

    def kinetic_energy_J(self) -> float:
        """m |v|^2 / 2 + L . w / 2 [J]."""
        return float(0.5 * self.mass_kg * self.linvel_mps @ self.linvel_mps + 0.5 * self._L @ self.angvel_radps)

    @property
    def last_step(self) -> StepEnergy:
        """The energy figures of the last ``step`` (zeros after ``reset``)."""
        e = self._x[25:32]
        return StepEnergy(*(float(v) for v in e[:6]), int(e[6]))

    @property
    def energy_since_reset(self) -> EnergyTotals:
        """Port work, derived excess and removed energy summed over the steps since ``reset`` [J]."""
        return EnergyTotals(float(self._x[32]), float(self._x[33]), float(self._x[34]))


def step_energy_excess_J(integrator: str, wrench_com_i, theta_i, *, dt_s: float = 0.0, mass_kg: float = 1.0,
                         inertia_kgm2=(1.0, 1.0, 1.0), quat_wxyz=(1.0, 0.0, 0.0, 0.0),
                         angvel_radps=(0.0, 0.0, 0.0)) -> float:
    """The energy a step generates beyond the port work, dT - W [J], from the derived formulas.

    Args:
        integrator: "midpoint", "passive" or "euler".
        wrench_com_i: [F; tau about the COM] held over the step, inertial axes (6,).
        theta_i: the rotation vector of the rendered rotation R+ R^T, inertial axes (3,) [rad]
            (midpoint and passive).
        dt_s, mass_kg, inertia_kgm2, quat_wxyz, angvel_radps: the step and the state it
            starts from (explicit Euler's formula needs them).

    Returns:
        midpoint: (tau . theta_hat)(2 tan(|theta|/2) - |theta|) (translation: 0);
        passive: min(that, 0); euler: h^2/2 (F^T F/m + g^T I^-1 g), g = Pi x w_b + tau_b.
    """
    w = _vec("wrench_com_i", wrench_com_i, 6)
    if integrator in ("midpoint", "passive"):
        th = _vec("theta_i", theta_i, 3)
        e = float(rotational_excess_J(w[3], w[4], w[5], th[0], th[1], th[2]))
        return min(e, 0.0) if integrator == "passive" else e
    if integrator != "euler":
        raise ModelError(f"{integrator=} is unknown; choose one of {sorted(INTEGRATORS)}")
    inertia = _vec("inertia_kgm2", inertia_kgm2, 3)
    q = _vec("quat_wxyz", quat_wxyz, 4)
    R = np.zeros(9)
    from facility.client.virtual_kernels import quat_to_rot_into

    quat_to_rot_into(q / np.linalg.norm(q), R)
    R = R.reshape(3, 3)
    w_b = R.T @ _vec("angvel_radps", angvel_radps, 3)
    g = np.cross(inertia * w_b, w_b) + R.T @ w[3:]
    return float(0.5 * dt_s ** 2 * (w[:3] @ w[:3] / mass_kg + g @ (g / inertia)))
