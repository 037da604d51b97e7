"""Issue 13's port energy >= -1e-3 J on the ideal delayed loop: the in-flight reserve to first and second order.

    python scripts/passivity_reserve_bound.py

facility/passivity/loop.py's sampled 1 kHz loop (200 kg, c = 0, v0 = 50 mm/s; the body rendered N
steps late, the force sampled and held) with the delay's controller driving the port's E to a reserve
R of the energy in flight: R = max(-F d, 0) (``in_flight: reserve``, first order), or
R = max(-W2, 0), W2 the second-order in-flight work of facility/passivity/in_flight.py with the
bumper's k (the facility would estimate it: section 6d). Prints, per k and delay, the port energy's
minimum and the restitution (the truth's is 1) for: the net controller, the reserve, the reserve to
second order; and the closed form of the first order's residual, k (v0 tau)^2 / 2.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from facility.passivity.observer import ALPHA_MAX_NS_PER_M, V_FLOOR_MPS, delay_pc_step

M, V0, H = 200.0, 0.05, 1e-3


@njit(cache=True)
def _loop(m, k, v0, h, N, n_steps, mode, alpha_max, v_floor):
    """bounce_loop's step (facility/passivity/loop.py, c = 0) with E driven to R: mode 0 net (R = -F d),
    1 reserve (max(-F d, 0)), 2 reserve to second order (max(-W2, 0)). Returns (E min [J], e, the path the
    robot rendered in contact [m])."""
    x = np.zeros(n_steps + 1)
    v = np.zeros(n_steps + 1)
    v[0] = v0
    E = np.zeros(1)
    al = np.zeros(1)
    u = np.zeros(1)
    Fa = np.zeros(1)
    vc = np.zeros(1)
    pr = np.zeros(1)
    F_prev = 0.0
    vr_prev = 0.0
    e_min = 0.0
    path = 0.0
    touched = False
    free = 0
    for i in range(n_steps):
        j0 = i - N
        x0 = x[j0] if j0 >= 0 else v0 * j0 * h
        x1 = x[j0 + 1] if j0 + 1 >= 0 else v0 * (j0 + 1) * h
        F = -k * x0 if x0 > 0.0 else 0.0
        vc[0] = v[i] + F * h / (2.0 * m)
        vr_now = (x1 - x0) / h if N >= 1 else vc[0]
        pr[0] = 0.5 * (F + F_prev) * vr_prev
        Fa[0] = F
        d = x[i] + h * vc[0] - x0
        w = F * d
        if mode == 2 and F != 0.0:  # n = -1 (out of the bumper is -x): n . d = -d
            nd = -d
            f = -F
            w = F * F / (2.0 * k) if k * nd > f else F * d - 0.5 * k * nd * nd
        R = -w
        if mode >= 1 and R < 0.0:
            R = 0.0
        E[0] -= R
        delay_pc_step(E, al, u, Fa, vc, pr, h / (2.0 * m), h, alpha_max, v_floor, 1)
        E[0] += R
        if E[0] < e_min:
            e_min = E[0]
        Fp = F + u[0]
        x[i + 1] = x[i] + v[i] * h + Fp * h * h / (2.0 * m)
        v[i + 1] = v[i] + Fp * h / m
        F_prev = F
        vr_prev = vr_now
        if F != 0.0:
            path += abs(x1 - x0)
            touched = True
            free = 0
        elif touched:
            free += 1
            if free > N + 2 and v[i + 1] < 0.0:
                return e_min, -v[i + 1] / v0, path
    return e_min, np.nan, path


Q_F_N = 0.1  # a plausible 6-axis F/T resolution of the flange's size (F_FLOOR_N's value; not a datasheet's)


def main() -> None:
    print("| k [N/m] | N [steps] | tau [ms] | net: E min [mJ] / e | reserve: E min / e | reserve, 2nd order: E min / e | "
          "reserve, cap 2e5: E min / e | k (v0 tau)^2 / 2 [mJ] | q_F x path [mJ] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for k in (1e3, 1e4, 1e5):
        for N in (0, 1, 3, 4, 8, 12, 24, 36, 48):
            cells = []
            for mode, cap in ((0, ALPHA_MAX_NS_PER_M), (1, ALPHA_MAX_NS_PER_M), (2, ALPHA_MAX_NS_PER_M), (1, 2e5)):
                e_min, e, path = _loop(M, k, V0, H, N, 20000, mode, cap, V_FLOOR_MPS)
                cells.append(f"{e_min * 1e3:.3g} / {e:.4f}")
            tau = (N + 0.5) * H
            qp = "-" if N == 0 else f"{Q_F_N * path * 1e3:.3g}"  # N = 0: the rendered step is the one being commanded
            print(f"| {k:.0e} | {N} | {tau * 1e3:.1f} | {' | '.join(cells)} | {0.5 * k * (V0 * tau) ** 2 * 1e3:.3g} | "
                  f"{qp} |", flush=True)


if __name__ == "__main__":
    main()
