"""The report's contact figure (``contact.png``): forces, F/T readings and the client's motion.

Made when a run's trace has the contact columns (a tool: ``contact_*``; a client:
``client_linvel_*``; issue 12's output contract, docs/trace_schema.md). Panels, one
colour per run:

* contact force and torque on the tool, norms [N], [N m]: the truth ``contact_*``
  (solid) and, on the facility, the wrist sensor's reading compensated for the tool
  ``ft_comp_*`` (dashed), the facility's estimate of the same wrench;
* the raw F/T readings' force norms [N]: the wrist sensor ``ft_wrist_*`` (solid; it
  carries the tool's weight) and the client flange's ``ft_client_*`` (dashed; the mockup's);
* the client's linear [mm/s] and angular [deg/s] velocity, inertial axes, x y z as
  solid, dashed, dotted;
* the contact flag ``in_contact`` (solid) and ``gripper_closed`` (dashed), 0/1, offset
  by 0.05 per run so overlaid runs stay apart.

Grey bands: where the first run with a contact flag is in contact (gaps under
``_MERGE_GAP_S`` merged: a contact that chatters is one band).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

__all__ = ["has_contact", "contact_figure", "contact_intervals"]

_F, _T = ("fx", "fy", "fz"), ("tx", "ty", "tz")
_COMP_STYLES = ("-", "--", ":")
_MERGE_GAP_S = 0.05  # contact gaps shorter than this are drawn as one band (display only)


def has_contact(run) -> bool:
    """True if the run's trace has a contact wrench or a client."""
    return "contact_fx" in run.trace or "client_linvel_x" in run.trace


def _norm(trace: dict, stem: str, comps) -> np.ndarray | None:
    if f"{stem}_{comps[0]}" not in trace:
        return None
    return np.linalg.norm(np.column_stack([trace[f"{stem}_{a}"] for a in comps]), axis=1)


def contact_intervals(t_s: np.ndarray, flag: np.ndarray, merge_gap_s: float = _MERGE_GAP_S) -> list[tuple[float, float]]:
    """[start, end] [s] of the runs of ``flag > 0.5``, gaps shorter than ``merge_gap_s`` merged."""
    on = np.asarray(flag) > 0.5
    if not on.any():
        return []
    edges = np.diff(np.concatenate([[0], on.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    out: list[list[float]] = []
    for a, b in zip(starts, ends):
        if out and t_s[a] - out[-1][1] < merge_gap_s:
            out[-1][1] = float(t_s[b])
        else:
            out.append([float(t_s[a]), float(t_s[b])])
    return [(a, b) for a, b in out]


def contact_figure(runs: list, labels: list[str], colors: list[int]) -> Figure:
    """The contact figure of ``runs`` (those with contact columns), one colour each."""
    fig = Figure(figsize=(15, 7.6), dpi=110, layout="constrained")
    axes = fig.subplots(2, 3, sharex=True)
    (a_f, a_t, a_raw), (a_v, a_w, a_flag) = axes
    for n, (run, label, c) in enumerate(zip(runs, labels, colors)):
        tr, col = run.trace, f"C{c % 10}"
        t = tr["t_s"]
        for ax, comps in ((a_f, _F), (a_t, _T)):
            for stem, ls in (("contact", "-"), ("ft_comp", "--")):
                v = _norm(tr, stem, comps)
                if v is not None:
                    ax.plot(t, v, color=col, ls=ls, lw=1.2, label=f"{label}: {stem}")
        for stem, ls in (("ft_wrist", "-"), ("ft_client", "--")):
            v = _norm(tr, stem, _F)
            if v is not None:
                a_raw.plot(t, v, color=col, ls=ls, lw=1.2, label=f"{label}: {stem}")
        if "client_linvel_x" in tr:
            for k, a in enumerate("xyz"):
                a_v.plot(t, 1e3 * tr[f"client_linvel_{a}"], color=col, ls=_COMP_STYLES[k], lw=1.2)
                a_w.plot(t, np.degrees(tr[f"client_angvel_{a}"]), color=col, ls=_COMP_STYLES[k], lw=1.2)
        for flag, ls in (("in_contact", "-"), ("gripper_closed", "--")):
            if flag in tr:
                a_flag.step(t, tr[flag] + 0.05 * n, where="post", color=col, ls=ls, lw=1.2)
    first = next((r for r in runs if "in_contact" in r.trace), None)
    if first is not None:
        for lo, hi in contact_intervals(first.trace["t_s"], first.trace["in_contact"]):
            for ax in axes.flat:
                ax.axvspan(lo, hi, color="0.85", lw=0, zorder=0)
    titles = ("contact force |F| on the tool [N]", "contact torque |τ| about the tool frame [N m]",
              "raw F/T force |F| [N]", "client velocity, inertial [mm/s]", "client angular velocity, inertial [deg/s]",
              "in_contact, gripper_closed [0/1]")
    for ax, title in zip(axes.flat, titles):
        ax.set_title(title, fontsize=11)
        ax.grid(True, alpha=0.4)
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    for ax, what in ((a_raw, "no F/T sensor in these runs (the reference plant has none)"),
                     (a_v, "no client in these runs"), (a_w, "no client in these runs")):
        if not ax.lines:
            ax.text(0.5, 0.5, what, transform=ax.transAxes, ha="center", va="center", color="0.4")
    handles = [Line2D([], [], color=f"C{c % 10}", lw=2.5) for c in colors]
    names = list(labels)
    for ls, text in (("-", "solid: truth contact_* | wrist F/T | x | in_contact"),
                     ("--", "dashed: compensated ft_comp | client flange F/T | y | gripper_closed"), (":", "dotted: z")):
        handles.append(Line2D([], [], color="0.2", ls=ls, lw=1.2))
        names.append(text)
    handles.append(Line2D([], [], color="0.85", lw=8))
    names.append("in contact (first run)")
    fig.legend(handles, names, loc="outside lower center", ncol=min(len(names), 4), frameon=False, fontsize=10)
    fig.suptitle("Contact: force on the tool (truth and F/T), raw F/T readings, the client's motion", fontsize=13)
    return fig
