"""The final table a run prints (``print_summary``) and its progress line (``Progress``)."""

from __future__ import annotations

import sys
import time

from facility.cli_support import _why_no_steady

__all__ = ["print_summary", "Progress"]


def _fmt(x, unit="", scale=1.0, digits=3):
    if x is None:
        return "-"
    return f"{x * scale:.{digits}g}{unit}"


def _momentum_rows(s: dict, mom: dict) -> list[tuple[str, str]]:
    """The momentum lines of the table: "drift" only where the momentum should be constant.

    With a client, the servicer's momentum changes by contact and capture by design: the
    conserved quantity is servicer + client (``momentum.total``), shown as the drift, and
    the servicer's own change beside it. A tool wrench (the ``ee_wrench`` fault) changes
    the momentum by its impulse: the line says so instead of calling it drift.
    """
    def pair(m):
        return f"{_fmt(m.get('max_linear_drift_Ns'), ' Ns')}  {_fmt(m.get('max_angular_drift_Nms'), ' Nms')}"

    pushed = "ee_wrench" in ((s.get("faults") or {}).get("injected") or [])
    total = mom.get("total")
    if total is not None:
        label = "momentum change (servicer + client, external wrench)" if pushed else "momentum drift (servicer + client)"
        return [(label, pair(total)), ("servicer momentum change (by the client)", pair(mom))]
    if pushed:
        return [("momentum change (external wrench)", pair(mom))]
    return [("momentum drift", pair(mom))]


def print_summary(s: dict, out=None) -> None:
    out = out or sys.stdout  # looked up now: a caller may have redirected it
    stop = s.get("safety_stop")
    if stop:
        print(f"  SAFETY STOP at t={stop['t_s']:.3f} s  [{stop['rule']}]  {stop['message']}", file=out)
    if "summary_error" in s or "tracking" not in s:
        print(f"  status  {s['status']}", file=out)
        if "summary_error" in s:
            print(f"  the summary could not be computed: {s['summary_error']}", file=out)
        return
    tr, base, mom, tm = s["tracking"], s["base"], s.get("momentum") or {}, s["timing"]
    rows = [
        ("scenario", f"{s['scenario']}  ({s['plant']}, {s['controller']}, {s['joints']} joints)"),
        ("status", s["status"]),
        ("steps", f"{s['steps']} x {s['dt_s'] * 1e3:g} ms"),
        ("max tracking error (move)", f"{_fmt(tr['max_position_error_m'], ' mm', 1e3)}  {_fmt(tr['max_orientation_error_deg'], ' deg')}"),
        ("max error (steady hold)", f"{_fmt(tr['steady_position_error_m'], ' mm', 1e3)}  {_fmt(tr['steady_orientation_error_deg'], ' deg')}"),
        ("base motion", f"{_fmt(base['max_displacement_m'], ' mm', 1e3)}  {_fmt(base['max_rotation_deg'], ' deg')}"),
        *_momentum_rows(s, mom),
        ("cycle p50 / p99", f"{_fmt(tm['cycle_us_p50'], ' us')} / {_fmt(tm['cycle_us_p99'], ' us')}   (x{_fmt(tm['real_time_factor'])} real time)"),
    ]
    clock = s.get("clock") or {}
    if clock.get("clock") == "paced":  # the figures the progress line showed, for the whole run
        rows.append(("paced overruns", f"{clock['overruns']}  (cycles late by > {_fmt(clock['overrun_threshold_us'], ' us')} "
                                       f"or past their deadline; {clock['strategy']})"))
        rows.append(("lateness p50 / p99 / max", f"{_fmt(clock['lateness_us_p50'], ' us')} / "
                     f"{_fmt(clock['lateness_us_p99'], ' us')} / {_fmt(clock['lateness_us_max'], ' us')}"))
    emu = s.get("emulation")
    if emu:
        rows.append(("emulation error", f"{_fmt(emu.get('max_base_position_error_m'), ' mm', 1e3)}  {_fmt(emu.get('max_base_orientation_error_deg'), ' deg')}"))
    if s.get("truth"):  # facility vs its orbit truth (facility/truth)
        from facility.truth.report import truth_rows

        rows += truth_rows(s)
    width = max(len(r[0]) for r in rows)
    for k, v in rows:
        print(f"  {k:<{width}}  {v}", file=out)
    why = _why_no_steady(s)
    if why:
        print(f"  {why}", file=out)


class Progress:
    """A one-line progress display on stderr for runs longer than a couple of seconds.

    Only on a terminal; in paced mode it also shows the overrun count and the live
    tracking error.
    """

    def __init__(self, duration_s: float, paced: bool, stream=None, delay_s: float = 2.0) -> None:
        stream = stream or sys.stderr
        self.duration_s = duration_s
        self.paced = paced
        self.stream = stream
        self.enabled = stream.isatty()
        self.t0 = time.monotonic()
        self.delay_s = delay_s
        self._last = 0.0
        self.shown = False

    def __call__(self, k: int, steps: int, info: dict) -> None:
        now = time.monotonic()
        if not self.enabled or now - self.t0 < self.delay_s or now - self._last < 0.2:
            return
        self._last = now
        frac = k / steps
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        wall_s = info.get("wall_s", now - self.t0)  # from the loop's start (run.py): as the final table
        rate = info["t_s"] / max(wall_s, 1e-9)
        line = f"\r  [{bar}] {info['t_s']:7.2f}/{self.duration_s:g} s  x{rate:4.1f} real time  err {info['err_pos_mm']:7.3f} mm"
        if self.paced:
            line += f"  overruns {info['overruns']}"
        self.stream.write(line)
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
