"""The energy in flight at a contact port, to second order: what the pending displacement will exchange.

At the client F/T port (facility.passivity.port) the virtual client has commanded a displacement the
KUKA has not rendered yet, d = x_c - x_r (the position commanded this step minus the mockup's sensed
one). It is committed: the RSI periods, the interpolation and the servo render it whatever is done
now. Once it is rendered the port's observed energy will have moved by the contact force's work over
it, W = integral of F(x_r + s d) . d ds, s from 0 to 1 (E(k) counts F . dx_r on the rendered side), so

    created = -(E + W)

is the energy the loop has really created (docs/passivity.md section 2b): the virtual client's kinetic
energy plus the energy the environment would hold at the commanded position, minus the start's.

**First order** (``ClientPort.net_created_J``'s default, W1 = F . d): the force held at its sampled
value over d. **Second order**, a unilateral linear spring of stiffness k along the measured force's
direction n = F / |F| (a bumper, a contact face): the force's magnitude along the path is
f(s) = |F| - k (n . d) s while positive (moving along n, out of the contact, unloads it), so

    W2 = F . d - k (n . d)^2 / 2        while k (n . d) <= |F|   (compression, or a partial unloading)
    W2 = |F|^2 / (2 k)                  when k (n . d) > |F|     (the contact opens within d: it gives
                                                                  back what it holds, no more)

which is exactly U(x_r) - U(x_c) for U = k max(p, 0)^2 / 2, p the penetration (``in_flight_work_J``;
``tests/test_passivity_in_flight.py`` checks it against U on the ideal delayed loop).

**The first order is a lower bound of the created energy** for any unilateral spring whose force
does not fall as it is compressed (k >= 0, linear or not): along the pending path the force's
magnitude grows when d compresses (so W <= F . d < 0) and shrinks when d unloads (so W <= F . d),
hence W <= W1 and -(E + W1) <= -(E + W) in both directions. It never reads more created energy than
a passive spring lets the loop hold; the second order, which is exact for a linear spring, always
reads at least as much (W1 - W2 = k (n . d)^2 / 2 >= 0 in the first case, and |F| (n . d) - |F|^2/(2k)
>= |F|^2 / (2k) > 0 in the second).

**k** is estimated from the force's rate over the rendered motion's (``StiffnessEstimate``): between
two consecutive samples of the force F and the mockup's sensed position x_r, dF = -K dx for a spring
K = k n n^T, so dF . dx = -k (n . dx)^2 and |dF|^2 = k^2 (n . dx)^2:

    k_est = |dF|^2 / (-dF . dx)

exact for such a spring whatever the direction of motion (the tangential part loads nothing). It is
taken only while both samples are in contact (|F| at least the port's f_floor_N), the step rendered
at least ``dx_floor_m`` (below, the KUKA's motion is not resolved: the port's v_floor over a step) and
-dF . dx > 0 (the force grew as the mockup went in, or fell as it came out); otherwise the last
estimate of the contact stands (0 before the first: W2 = W1 then). A bumper damper (c d') adds c (d dp') to dF: k_est is then off by the
damper's share of the force's rate; the map's facility bounce has c = 0.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["in_flight_work_J", "StiffnessEstimate", "work_kernel", "stiffness_update", "warm_up"]


@njit(cache=True)
def work_kernel(F, d, k):
    """``in_flight_work_J``'s arithmetic, compiled (the rule calls it once a cycle)."""
    f2 = F[0] * F[0] + F[1] * F[1] + F[2] * F[2]
    fd = F[0] * d[0] + F[1] * d[1] + F[2] * d[2]
    if f2 == 0.0 or k <= 0.0:
        return fd
    f = math.sqrt(f2)
    nd = fd / f  # n . d, n = F / |F| (out of the contact)
    if k * nd > f:  # the contact opens within d: it gives back what it holds
        return f2 / (2.0 * k)
    return fd - 0.5 * k * nd * nd


@njit(cache=True)
def stiffness_update(st, F, x, dx_floor2, f_floor2):
    """``StiffnessEstimate.update`` compiled; ``st`` (8,): [k_est, F_last (3), x_last (3), have]."""
    f2 = F[0] * F[0] + F[1] * F[1] + F[2] * F[2]
    if f2 == 0.0 or f2 < f_floor2:
        st[0] = 0.0  # out of contact: a new contact estimates anew
        st[7] = 0.0
        return 0.0
    if st[7] != 0.0:
        df0, df1, df2 = F[0] - st[1], F[1] - st[2], F[2] - st[3]
        dx0, dx1, dx2 = x[0] - st[4], x[1] - st[5], x[2] - st[6]
        den = -(df0 * dx0 + df1 * dx1 + df2 * dx2)
        if den > 0.0 and dx0 * dx0 + dx1 * dx1 + dx2 * dx2 >= dx_floor2:
            st[0] = (df0 * df0 + df1 * df1 + df2 * df2) / den
    for i in range(3):
        st[1 + i] = F[i]
        st[4 + i] = x[i]
    st[7] = 1.0
    return st[0]


def in_flight_work_J(F_N: np.ndarray, d_m: np.ndarray, k_N_per_m: float) -> float:
    """W2, the contact force's work over the pending displacement, second order (module docstring) [J].

    Args:
        F_N: the measured contact force on the robot (the mockup) now, inertial (3,) [N].
        d_m: the displacement commanded and not yet rendered, x_c - x_r, inertial (3,) [m].
        k_N_per_m: the contact's stiffness along F (>= 0; 0: the first order, F . d).
    """
    return float(work_kernel(np.asarray(F_N, dtype=float), np.asarray(d_m, dtype=float), float(k_N_per_m)))


class StiffnessEstimate:
    """k_est = |dF|^2 / (-dF . dx) from consecutive (force, rendered position) samples in contact.

    Args:
        dx_floor_m: the least rendered step that counts [m] (the port passes v_floor_mps x h).
        f_floor_N: a sample is in contact when |F| is at least this [N] (the port's f_floor_N, a
            plausible F/T resolution: the lab's reading without contact is 1e-13 N, not 0).
    """

    def __init__(self, dx_floor_m: float, f_floor_N: float) -> None:
        if not (dx_floor_m >= 0.0 and f_floor_N >= 0.0):
            raise ValueError(f"StiffnessEstimate: need dx_floor_m, f_floor_N >= 0, got {dx_floor_m}, {f_floor_N}")
        self.dx_floor2 = float(dx_floor_m) ** 2
        self.f_floor2 = float(f_floor_N) ** 2
        self.state = np.zeros(8)  # k_est, the last force (3) and position (3), 1 once a sample in contact

    @property
    def k_N_per_m(self) -> float:
        return float(self.state[0])

    def reset(self) -> None:
        self.state[:] = 0.0

    def update(self, F_N: np.ndarray, x_r_m: np.ndarray) -> float:
        """Take this step's force and the rendered position it was measured at; returns k_est [N/m]."""
        return float(stiffness_update(self.state, np.asarray(F_N, dtype=float), np.asarray(x_r_m, dtype=float),
                                      self.dx_floor2, self.f_floor2))


def warm_up() -> None:
    """Compile both kernels for the port's argument types (float64 arrays, floats)."""
    z = np.zeros(3)
    work_kernel(z, z, 1.0)
    stiffness_update(np.zeros(8), z, z, 0.0, 0.0)
