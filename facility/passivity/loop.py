"""The facility's contact loop in one dimension, sampled: a virtual body rendered late against a bumper.

Each step k of h [s] (numba, ``bounce_loop``):

1. The robot is where the body was N steps ago: x_r(k) = x_v(k - N) (before t = 0 the body
   was approaching at v0); it moves over the step at v_r(k) = (x_r(k+1) - x_r(k)) / h,
   which for N >= 1 is already known (the commands are in flight).
2. The bumper's force on the robot, sampled at the step's start and held (an F/T sample):
   F(k) = -max(0, k x_r + c v_r) while x_r > 0 (x > 0 is penetration).
3. The passivity observer/controller of the delay (facility.passivity.observer) on
   (F, v_c, P_r), v_c the step's mean velocity the body would command, P_r the bumper's
   power into the robot over the interval just rendered, (F(k-1) + F(k)) / 2 v_r(k-1):
   the force u it adds to the body (optional).
4. The body integrates F' = F + u held over the step exactly: x += v h + F' h^2 / 2m,
   v += F' h / m, so its kinetic energy changes by exactly F' v_c h and the integrator
   adds no energy of its own (the commanded mean velocity answers u with mobility h / 2m).

The sample-and-hold of step 2 is half a step of delay on top of N h: the bounce of this
loop is the delayed bounce of facility.passivity.analysis with tau = (N + 1/2) h, to first
order in h (tests/test_passivity_observer.py measures it).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from facility.passivity.observer import ALPHA_MAX_NS_PER_M, V_FLOOR_MPS, delay_pc_step

__all__ = ["BounceResult", "bounce_loop", "simulate_bounce"]


class BounceResult(NamedTuple):
    """A sampled bounce. Arrays per step; energies [J], forces [N], velocities [m/s]."""

    restitution: float  # exit over entry speed (nan: the body had not left by the end)
    peak_force_N: float
    port_energy_min_J: float  # the delay observer's minimum E (after the controller)
    emulation_energy_J: float  # the body's kinetic energy gained plus the bumper's dissipation [J]
    work_commanded_J: np.ndarray  # sum F v_c h
    work_rendered_J: np.ndarray  # sum F v_r h
    port_energy_J: np.ndarray
    alpha: np.ndarray
    force_N: np.ndarray
    x_body_m: np.ndarray
    v_body_mps: np.ndarray


@njit(cache=True)
def bounce_loop(m, k, c, v0, h, N, n_steps, compensate, alpha_max, v_floor, out, in_flight=0):
    """The loop of the module docstring; ``out`` (8, n_steps) gets rows F, u, alpha, E, x_v, v_v,
    W_commanded, W_rendered. Returns the number of steps run (it stops once the body has left).
    ``in_flight`` 2 (net): E is driven to -F d, d = x_v + h v_c - x_r the displacement commanded and
    not rendered yet (facility.passivity.port); 1 (reserve): to max(-F d, 0); 0: to 0."""
    x = np.zeros(n_steps + 1)
    v = np.zeros(n_steps + 1)
    x[0] = 0.0
    v[0] = v0
    E = np.zeros(1)
    al = np.zeros(1)
    u = np.zeros(1)
    Fa = np.zeros(1)
    vc = np.zeros(1)
    vr = np.zeros(1)
    wc = 0.0
    wr = 0.0
    touched = False
    free = 0
    F_prev = 0.0
    vr_prev = 0.0
    for i in range(n_steps):
        j0 = i - N
        x0 = x[j0] if j0 >= 0 else v0 * j0 * h
        x1 = x[j0 + 1] if j0 + 1 >= 0 else v0 * (j0 + 1) * h
        v_p = v[i]  # the step's mean velocity without the controller (the force is not known yet)
        p = 0.0
        if x0 > 0.0:
            vr_i = (x1 - x0) / h if N >= 1 else v_p
            p = k * x0 + c * vr_i
        F = -p if (x0 > 0.0 and p > 0.0) else 0.0
        vc[0] = v[i] + F * h / (2.0 * m)
        vr_now = (x1 - x0) / h if N >= 1 else vc[0]
        vr[0] = 0.5 * (F + F_prev) * vr_prev  # P_r of the interval just rendered
        Fa[0] = F
        shift = -F * (x[i] + h * vc[0] - x0) if in_flight != 0 else 0.0
        if in_flight == 1 and shift < 0.0:  # reserve: only the energy owed to the environment
            shift = 0.0
        E[0] -= shift
        delay_pc_step(E, al, u, Fa, vc, vr, h / (2.0 * m), h, alpha_max, v_floor, compensate)
        E[0] += shift
        Fp = F + u[0]
        x[i + 1] = x[i] + v[i] * h + Fp * h * h / (2.0 * m)
        v[i + 1] = v[i] + Fp * h / m
        wc += F * (vc[0] + h / (2.0 * m) * u[0]) * h
        wr += F * vr_now * h
        F_prev = F
        vr_prev = vr_now
        out[0, i] = F
        out[1, i] = u[0]
        out[2, i] = al[0]
        out[3, i] = E[0]
        out[4, i] = x[i + 1]
        out[5, i] = v[i + 1]
        out[6, i] = wc
        out[7, i] = wr
        if F != 0.0:
            touched = True
            free = 0
        elif touched:
            free += 1
            if free > N + 2 and v[i + 1] < 0.0:
                return i + 1
    return n_steps


def simulate_bounce(m: float, k: float, c: float, v0_mps: float, dt_s: float, delay_steps: int,
                    compensate: bool = False, alpha_max: float = ALPHA_MAX_NS_PER_M,
                    v_floor_mps: float = V_FLOOR_MPS, max_time_s: float | None = None,
                    in_flight: str = "none") -> BounceResult:
    """Run the sampled delayed bounce (module docstring).

    Args:
        m: body mass [kg]. k: bumper stiffness [N/m]. c: bumper damping [N s/m].
        v0_mps: approach speed [m/s] (> 0). dt_s: step h [s]. delay_steps: N.
        compensate: the delay's passivity controller on. alpha_max, v_floor_mps: its limits.
        in_flight: "none" (E driven to 0, the textbook controller), "reserve" (to max(-F d, 0): the energy
            owed to the environment paid early) or "net" (to -F d: only the net energy the loop creates is
            dissipated; docs/passivity.md section 2b).
        max_time_s: give up after this long (default 20 contact periods).
    """
    if not (m > 0 and k > 0 and c >= 0 and v0_mps > 0 and dt_s > 0 and delay_steps >= 0):
        raise ValueError(f"bad bounce: m={m}, k={k}, c={c}, v0={v0_mps}, dt={dt_s}, N={delay_steps}")
    T = 2 * np.pi * np.sqrt(m / k)
    n = int(np.ceil((max_time_s or 20.0 * T + 4 * delay_steps * dt_s) / dt_s))
    out = np.zeros((8, n))
    steps = bounce_loop(m, k, c, v0_mps, dt_s, int(delay_steps), n, 1 if compensate else 0, alpha_max, v_floor_mps,
                        out, {"none": 0, "reserve": 1, "net": 2}[in_flight])
    o = out[:, :steps]
    left = steps < n
    e = float(-o[5, -1] / v0_mps) if left else float("nan")
    ke0 = 0.5 * m * v0_mps ** 2
    ke1 = 0.5 * m * o[5, -1] ** 2
    # The bumper's own dissipation is -W_rendered at the end (it is released, its spring empty):
    # energy out of nothing = (KE1 - KE0) + dissipated = KE1 - KE0 - W_rendered.
    gen = float(ke1 - ke0 - o[7, -1]) if left else float("nan")
    return BounceResult(e, float(np.abs(o[0]).max()), float(o[3].min()), gen, o[6].copy(), o[7].copy(),
                        o[3].copy(), o[2].copy(), o[0].copy(), o[4].copy(), o[5].copy())
