"""The facility's effective loop delay, identified from a trace (issue 13 item 4).

The facility renders the virtual base (``base_pos_*``, what the integrator computed) with
the KUKA (``lab_base_pos_*``, the satellite pose implied by where the KUKA physically put
the LWR base, sampled with the sensors). The effective delay tau is the shift that best
maps one onto the other: least squares over tau of |p_lab(t) - p_virtual(t - tau) - b|^2
on the rows where the base moves (b a constant offset, removed), a grid search at the
cycle then a golden-section refinement with linear interpolation between rows.

What to expect (derived in docs/passivity.md, measured there for period 1, 4, 12 and
delay 0..3): with interpolation (the default) the command the servo sees at cycle k is
the ramp of the commands sent (D + 1) P - 1 cycles earlier, and the servo's torque of
cycle k shows in the pose sensed at k + 1: tau = (D + 1) P h; the servo, with velocity
and model feed-forward, adds no first-order lag. With the zero-order hold: tau = (D P +
(P - 1) / 2 + 1) h plus the servo's lag without velocity feed-forward,
(k_d / k_p) w^2 T_i^2 / (1 + w^2 T_i^2) at the motion's frequency w (0 at DC, up to
2 zeta / (2 pi f_bw) above the integral corner 1 / T_i).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["DelayEstimate", "identify_delay", "identify_loop_delay", "expected_loop_delay_s", "loop_delay_bound_s"]


class DelayEstimate(NamedTuple):
    """tau_s: the identified delay [s]; rms_m: the fit's residual [m]; rows: rows used."""

    tau_s: float
    rms_m: float
    rows: int


def _cost(t, x, y, sel, tau):
    shifted = np.column_stack([np.interp(t - tau, t, x[:, i]) for i in range(x.shape[1])])
    r = y[sel] - shifted[sel]
    r -= r.mean(axis=0)
    return float(np.sum(r * r))


def identify_delay(t_s: np.ndarray, source: np.ndarray, delayed: np.ndarray, max_delay_s: float = 0.1,
                   select: np.ndarray | None = None) -> DelayEstimate:
    """The delay tau [s] with delayed(t) ~ source(t - tau) + b, least squares (module docstring).

    Args:
        t_s: sample times [s] (n,), uniform.
        source, delayed: the signals (n, axes) [m].
        max_delay_s: the largest delay searched [s].
        select: rows the fit uses (bool (n,)); default all rows past max_delay_s.
    """
    t = np.asarray(t_s, float)
    x = np.atleast_2d(np.asarray(source, float).T).T
    y = np.atleast_2d(np.asarray(delayed, float).T).T
    if len(t) < 3:
        raise ValueError("identify_delay: need at least 3 samples")
    h = float(t[1] - t[0])
    sel = (t >= t[0] + max_delay_s) if select is None else np.asarray(select, bool) & (t >= t[0] + max_delay_s)
    if sel.sum() < 3:
        raise ValueError("identify_delay: fewer than 3 rows to fit")
    grid = np.arange(0.0, max_delay_s + 0.5 * h, h)
    costs = [_cost(t, x, y, sel, tau) for tau in grid]
    i = int(np.argmin(costs))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    g = (np.sqrt(5.0) - 1.0) / 2.0
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = _cost(t, x, y, sel, c), _cost(t, x, y, sel, d)
    for _ in range(40):  # to ~1e-9 of a cycle
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = _cost(t, x, y, sel, c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = _cost(t, x, y, sel, d)
    tau = 0.5 * (a + b)
    return DelayEstimate(float(tau), float(np.sqrt(_cost(t, x, y, sel, tau) / sel.sum())), int(sel.sum()))


def identify_loop_delay(trace: dict, max_delay_s: float = 0.1, min_speed_mps: float = 1e-5,
                        virtual: str = "base_pos_", rendered: str = "lab_base_pos_") -> DelayEstimate | None:
    """The facility's loop delay from a facility trace: the rendered base (``lab_base_pos_*``)
    against the virtual one (``base_pos_*``), on the rows where the virtual base moves faster
    than ``min_speed_mps`` (default 0.01 mm/s: where a delay shows above the IK's residual).
    None for a trace without the lab columns (the reference plant) or without motion.
    ``virtual="client_pos_", rendered="lab_client_pos_"``: the client's loop (virtual client
    against the pose its KUKA gave the mockup)."""
    if f"{rendered}x" not in trace or len(trace["t_s"]) < 3:
        return None
    t = np.asarray(trace["t_s"], float)
    src = np.column_stack([trace[f"{virtual}{a}"] for a in "xyz"])
    dst = np.column_stack([trace[f"{rendered}{a}"] for a in "xyz"])
    speed = np.linalg.norm(np.gradient(src, t, axis=0), axis=1)
    moving = speed > min_speed_mps
    if moving.sum() < 10:
        return None
    return identify_delay(t, src, dst, max_delay_s, moving)


def expected_loop_delay_s(period_cycles: int, delay_periods: int, interpolate: bool, dt_s: float) -> float:
    """The delay the command chain alone gives (module docstring), servo lag not included [s]."""
    P, D = period_cycles, delay_periods
    return ((D + 1) * P if interpolate else D * P + (P - 1) / 2 + 1) * dt_s


def loop_delay_bound_s(facility_cfg, dt_s: float) -> float:
    """An upper bound of the loop's delay from the facility block's parameters [s]: the command
    chain's (``expected_loop_delay_s``) plus, without interpolation, the servo's largest group delay
    k_d / k_p = 2 zeta / (2 pi f_bw) (module docstring; 0 with interpolation: the velocity
    feed-forward cancels it, measured to 0.05 ms in docs/passivity.md section 5)."""
    c = facility_cfg
    tau = expected_loop_delay_s(c.kuka_period_cycles, c.kuka_delay_periods, c.kuka_interpolate, dt_s)
    if not c.kuka_interpolate:
        sv = c.kuka_servo
        tau += 2.0 * sv.damping_ratio / (2.0 * np.pi * sv.bandwidth_hz)
    return tau
