"""The facility-vs-truth lines of ``facility run``'s final table (facility/truth)."""

from __future__ import annotations

__all__ = ["truth_rows"]


def _num(x, unit: str, scale: float = 1.0) -> str:
    return "-" if x is None else f"{x * scale:.4g}{unit}"


def _diff(q: dict | None, unit: str, scale: float = 1.0) -> str:
    """``facility / truth  (difference)`` of one quantity of the block (a vector: norms, |difference|)."""
    if not q:
        return "-"
    f, t = _scalar(q["facility"]), _scalar(q["truth"])
    if "difference_norm" in q:
        d = f"|diff| {_num(q['difference_norm'], unit, scale)}"
    else:
        d = "-" if q.get("difference") is None else f"{q['difference'] * scale:+.3g}{unit}"
    return f"{_num(f, unit, scale)} / {_num(t, unit, scale)}  ({d})"


def _scalar(x):
    """A number, or the norm of a vector of numbers, or None."""
    if isinstance(x, (list, tuple)):
        return sum(v * v for v in x) ** 0.5 if x and all(isinstance(v, (int, float)) for v in x) else None
    return x


def truth_rows(s: dict) -> list[tuple[str, str]]:
    """(label, text) rows of the ``truth`` block of a facility summary: status, then facility /
    truth (difference) for the base motion, the tracking error, the contact and the energy."""
    t = s["truth"]
    status = t.get("status")
    head = f"{status}  ({t.get('folder')}/, {t.get('scenario')}, {t.get('wall_s', 0):.1f} s)"
    if t.get("error"):
        head += f"  {t['error']}"
    rows = [("orbit truth", head)]
    q = t.get("quantities")
    if not q:
        return rows
    rows.append(("  base motion: facility / truth", _diff(q.get("base_max_displacement_m"), " mm", 1e3)
                 + "   " + _diff(q.get("base_max_rotation_deg"), " deg")))
    rows.append(("  tracking (move): facility / truth", _diff(q.get("tracking_max_position_error_m"), " mm", 1e3)))
    first = q.get("first_contact_t_s") or {}
    if first.get("facility") is not None or first.get("truth") is not None:  # a probe contact
        rows.append(("  first contact: facility / truth", _diff(first, " s")))
        rows.append(("  impulse: facility / truth", _diff(q["impulse_Ns"], " N s")))
        rows.append(("  client velocity after", _diff(q.get("client_linvel_after_mps"), " mm/s", 1e3)))
    cap = q.get("capture_t_s") or {}
    if cap.get("facility") is not None or cap.get("truth") is not None:
        rows.append(("  capture: facility / truth", _diff(cap, " s")))
    if "restitution" in q:
        rows.append(("  restitution", _diff(q["restitution"], "")))
    e = t.get("energy")
    if e:
        rows.append(("  emulation energy (fac. - truth)", f"{e['difference_J'] * 1e3:.4g} mJ at t = {e['t_s']:g} s"))
    c = t.get("compare")
    if c:
        fails = c.get("failures") or []
        # compare's default tolerances are an ideal facility's (facility/compare.py): beyond them is
        # a figure of the emulation, not a failed run (the run's status is its own line)
        rows.append(("  vs compare's default tolerances", "all channels within" if c["passed"] else
                     f"{len(fails)} beyond: {', '.join(fails[:4])}{' ...' if len(fails) > 4 else ''}"))
    return rows
