"""Figures of one or more runs, laid out like the paper's (De Stefano et al.).

* ``reference_trajectory.png`` (Figs. 2, 9): reference tool position [m] and the
  reference rotation from its start, Euler 3-2-1 [deg], of R_ref(t) R_ref(0)^T (the
  rotation applied in the inertial frame, as in a scenario's ``euler321_deg``).
* ``tracking_error.png`` (Figs. 3, 5, 7, 10): tool position error p_ee - p_ref [mm] and
  orientation error, Euler 3-2-1 [deg] of R_ee R_ref^T (current - target, the sense of
  the trace's ``err_*`` columns).
* ``base_motion.png`` (Figs. 4, 6, 11): satellite displacement from its start [mm] and
  rotation from its start, Euler 3-2-1 [deg] of R_base(t) R_base(0)^T.
* ``joint_torques.png``: per LWR joint, the commanded torque (solid; on the facility
  ``tau_joint_cmd``, the controller's plus the gravity compensation, which is what the
  sensor should read; on the reference plant ``tau_cmd``) and the sensed one (dashed,
  ``tau_sensor``; flexible joints only) [N m].
* ``emulation_error.png`` (facility runs only): where the KUKA physically held the LWR
  base against the virtual base, |p_lab - p_virtual| [mm] and the angle of
  R_lab R_virtual^T [deg] (the summary's ``emulation`` block is their maximum and RMS).
* ``kuka_joints.png`` (facility runs only): KUKA axis positions (solid) and the command
  the servo tracks (dashed) [deg].
* ``contact.png`` (runs with a tool or a client only): contact force and F/T readings,
  the client's velocity, the contact and gripper flags (facility/report_contact.py).

A run that ended in a safety stop shows a vertical marker at the stop's time in every
panel, and the rule in the legend (summary.json ``safety_stop``). Every figure has one
legend per window, one entry per run (and one per line style where styles mean
quantities); ``write_report`` saves PNG, PDF or SVG (vector: the curves stay paths).

Euler 3-2-1 is [psi, theta, phi]: R = Rz(psi) Ry(theta) Rx(phi), as in the paper.
Figures are built on ``matplotlib.figure.Figure`` without pyplot, so no GUI backend is
touched and nothing global is configured.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from scipy.spatial.transform import Rotation

from facility.compare import RunData, RunDirError, load_run
from facility.report_contact import contact_figure, has_contact

__all__ = ["FIGURE_NAMES", "FORMATS", "euler321_deg", "reference_series", "tracking_series", "base_series",
           "torque_series", "emulation_series", "kuka_series", "build_figures", "write_report"]

FIGURE_NAMES = ("reference_trajectory", "tracking_error", "base_motion", "joint_torques", "emulation_error",
                "kuka_joints")  # then "contact" for runs with contact columns (facility/report_contact.py)
FORMATS = ("png", "pdf", "svg")
_STOP_STYLE = dict(ls=(0, (5, 2, 1, 2)), lw=1.8, alpha=0.9)  # dash-dot, apart from the runs' styles
_XYZ = ("x", "y", "z")
_WXYZ = ("w", "x", "y", "z")
_EULER = ("ψ (yaw, z)", "θ (pitch, y)", "φ (roll, x)")
_EULER_SHORT = ("ψ", "θ", "φ")
_STYLES = ("-", "--", ":", "-.")
Series = tuple[np.ndarray, np.ndarray, np.ndarray]  # t_s (n,), top row (n, 3), bottom row (n, 3)


def _rotations(trace: dict, prefix: str) -> tuple[Rotation, np.ndarray]:
    """Rotations of ``prefix_quat_{w,x,y,z}``, one per row, and the mask of usable rows
    (a diverged run's NaN rows are replaced by the identity and masked)."""
    q_wxyz = np.column_stack([trace[f"{prefix}_quat_{a}"] for a in _WXYZ])
    ok = np.all(np.isfinite(q_wxyz), axis=1) & (np.linalg.norm(q_wxyz, axis=1) > 0.5)
    q_wxyz[~ok] = (1.0, 0.0, 0.0, 0.0)
    return Rotation.from_quat(q_wxyz[:, [1, 2, 3, 0]]), ok  # scipy wants xyzw


def euler321_deg(rot: Rotation, valid: np.ndarray) -> np.ndarray:
    """[psi, theta, phi] [deg] of R = Rz(psi) Ry(theta) Rx(phi), unwrapped in time; NaN
    where ``valid`` is False."""
    out = np.degrees(np.unwrap(rot.as_euler("ZYX"), axis=0))  # intrinsic z-y'-x''
    out[~valid] = np.nan
    return out


def _xyz(trace: dict, prefix: str) -> np.ndarray:
    return np.column_stack([trace[f"{prefix}_{a}"] for a in _XYZ])


def reference_series(run: RunData) -> Series:
    """Reference position [m]; Euler 3-2-1 [deg] of R_ref(t) R_ref(0)^T."""
    r, ok = _rotations(run.trace, "ref")
    return run.trace["t_s"], _xyz(run.trace, "ref_pos"), euler321_deg(r * r[0].inv(), ok)


def tracking_series(run: RunData) -> Series:
    """Position error p_ee - p_ref [mm]; Euler 3-2-1 [deg] of R_ee R_ref^T."""
    r_ee, ok_ee = _rotations(run.trace, "ee")
    r_ref, ok_ref = _rotations(run.trace, "ref")
    pos_mm = 1e3 * (_xyz(run.trace, "ee_pos") - _xyz(run.trace, "ref_pos"))
    return run.trace["t_s"], pos_mm, euler321_deg(r_ee * r_ref.inv(), ok_ee & ok_ref)


def base_series(run: RunData) -> Series:
    """Satellite displacement from its start [mm]; Euler 3-2-1 [deg] of R_base(t) R_base(0)^T."""
    pos = _xyz(run.trace, "base_pos")
    r, ok = _rotations(run.trace, "base")
    return run.trace["t_s"], 1e3 * (pos - pos[0]), euler321_deg(r * r[0].inv(), ok)


def _labels(runs: list[RunData]) -> list[str]:
    labels = [r.label for r in runs]
    return [f"{lab} [{r.path.name}]" if labels.count(lab) > 1 else lab for lab, r in zip(labels, runs)]


def _move_windows(runs: list[RunData]) -> list[tuple[float, float]]:
    windows = []
    for r in runs:
        w = (r.summary.get("tracking") or {}).get("move_window_s")
        if w and len(w) == 2 and tuple(w) not in windows:
            windows.append((float(w[0]), float(w[1])))
    return windows


def _figure(runs: list[RunData], series: Callable[[RunData], Series], title: str,
            top: tuple[str, str], bottom: tuple[str, str]) -> Figure:
    """2 x 3 panels: top row x, y, z; bottom row psi, theta, phi; one line per run.

    ``top`` / ``bottom``: (panel title prefix, unit) of each row.
    """
    fig = Figure(figsize=(13, 7.2), dpi=110, layout="constrained")
    axes = fig.subplots(2, 3, sharex=True)
    labels = _labels(runs)
    for i, (run, label) in enumerate(zip(runs, labels)):
        t, upper, lower = series(run)
        style = dict(color=f"C{i % 10}", ls=_STYLES[i % len(_STYLES)], lw=1.4, label=label)
        for k in range(3):
            axes[0, k].plot(t, upper[:, k], **style)
            axes[1, k].plot(t, lower[:, k], **style)
    for (name, unit), row, comps in ((top, axes[0], _XYZ), (bottom, axes[1], _EULER)):
        for k, ax in enumerate(row):
            ax.set_title(f"{name} {comps[k]}", fontsize=11)
            short = _XYZ[k] if comps is _XYZ else _EULER_SHORT[k]
            ax.set_ylabel(f"{short} [{unit}]")
            ax.grid(True, alpha=0.4)
            ax.ticklabel_format(axis="y", style="sci", scilimits=(-5, 5), useOffset=False)  # decimals, no offset text
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    windows = _move_windows(runs)
    for ax in axes.flat:
        for lo, hi in windows:
            for x in (lo, hi):
                ax.axvline(x, color="0.35", ls="--", lw=0.9, label="_move window")
    handles = [Line2D([], [], color=f"C{i % 10}", ls=_STYLES[i % len(_STYLES)], lw=1.4) for i in range(len(runs))]
    names = list(labels)
    if windows:
        handles.append(Line2D([], [], color="0.35", ls="--", lw=0.9))
        names.append("move window (first to last waypoint)")
    _finish(fig, axes.flat, runs, list(range(len(runs))), handles, names, title)
    return fig


def _safety_stop(run: RunData) -> tuple[float, str] | None:
    """(t_s, rule) of the run's safety stop (summary.json ``safety_stop``), or None."""
    stop = run.summary.get("safety_stop")
    if not stop or stop.get("t_s") is None:
        return None
    return float(stop["t_s"]), str(stop.get("rule", "?"))


def _finish(fig: Figure, axes, runs: list[RunData], colors: list[int], handles: list, names: list[str],
            title: str) -> None:
    """Safety-stop markers on every panel, then the one legend of the window and the title.

    ``colors``: the color index of each run in ``runs`` (its lines' color).
    """
    labels = _labels(runs)
    for run, label, c in zip(runs, labels, colors):
        stop = _safety_stop(run)
        if stop is None:
            continue
        t_s, rule = stop
        for ax in axes:
            ax.axvline(t_s, color=f"C{c % 10}", label="_safety stop", **_STOP_STYLE)
        handles.append(Line2D([], [], color=f"C{c % 10}", **_STOP_STYLE))
        names.append(f"safety stop [{rule}] at {t_s:.3f} s ({label})")
    # As many columns as fit the figure's width (~11 characters an inch at 10 pt).
    fit = max(1, int(11 * fig.get_figwidth()) // max(len(n) + 6 for n in names))
    fig.legend(handles, names, loc="outside lower center", ncol=min(len(names), 4, fit), frameon=False, fontsize=10)
    fig.suptitle(title, fontsize=13)


def _has(run: RunData, *columns: str) -> bool:
    return all(c in run.trace for c in columns)


def torque_series(run: RunData) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """t_s, commanded joint torques (n, 7) [N m] (``tau_joint_cmd`` where the plant records
    it, else ``tau_cmd``), sensed ones (n, 7) or None (rigid joints have no sensor)."""
    cmd = "tau_joint_cmd" if _has(run, "tau_joint_cmd_1") else "tau_cmd"
    commanded = np.column_stack([run.trace[f"{cmd}_{i}"] for i in range(1, 8)])
    sensed = (np.column_stack([run.trace[f"tau_sensor_{i}"] for i in range(1, 8)])
              if _has(run, "tau_sensor_1") else None)
    return run.trace["t_s"], commanded, sensed


def emulation_series(run: RunData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t_s, |p_lab - p_virtual| [mm], angle of R_lab R_virtual^T [deg] (facility runs)."""
    dp_mm = 1e3 * np.linalg.norm(_xyz(run.trace, "lab_base_pos") - _xyz(run.trace, "base_pos"), axis=1)
    r_lab, ok_lab = _rotations(run.trace, "lab_base")
    r_virtual, ok_virtual = _rotations(run.trace, "base")
    angle_deg = np.degrees((r_lab * r_virtual.inv()).magnitude())
    angle_deg[~(ok_lab & ok_virtual)] = np.nan
    return run.trace["t_s"], dp_mm, angle_deg


def kuka_series(run: RunData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t_s, KUKA axis positions (n, 6) and the servo's commands (n, 6) [deg] (facility runs)."""
    q = np.column_stack([run.trace[f"kuka_q_{i}"] for i in range(1, 7)])
    q_cmd = np.column_stack([run.trace[f"kuka_q_cmd_{i}"] for i in range(1, 7)])
    return run.trace["t_s"], np.degrees(q), np.degrees(q_cmd)


def _pair_figure(runs: list[RunData], colors: list[int], series, shape: tuple[int, int], panel_titles: list[str],
                 ylabel: str, styles: tuple[str, str], title: str, figsize: tuple[float, float]) -> Figure:
    """Panels of two quantities per run: the first solid, the second dashed; color = run.

    ``series(run)`` gives (t_s, first (n, p), second (n, p) or None), p panels.
    """
    fig = Figure(figsize=figsize, dpi=110, layout="constrained")
    grid = fig.subplots(*shape, sharex=True, squeeze=False)
    axes = list(grid.flat)[:len(panel_titles)]
    for ax in list(grid.flat)[len(panel_titles):]:
        ax.set_visible(False)
    labels = _labels(runs)
    any_second = False
    for run, label, c in zip(runs, labels, colors):
        t, first, second = series(run)
        for k, ax in enumerate(axes):
            ax.plot(t, first[:, k], color=f"C{c % 10}", ls="-", lw=1.3,
                    label=f"{label}: {styles[0]}" if styles[0] else label)
            if second is not None and not np.all(np.isnan(second[:, k])):
                any_second = True
                ax.plot(t, second[:, k], color=f"C{c % 10}", ls="--", lw=1.1, label=f"{label}: {styles[1]}")
    for k, ax in enumerate(axes):
        ax.set_title(panel_titles[k], fontsize=11)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.4)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-5, 5), useOffset=False)
    for ax in grid[-1]:
        ax.set_xlabel("time [s]")
    for ax in axes:  # a hidden panel below leaves its neighbour above without a time axis
        ax.xaxis.set_tick_params(labelbottom=True)
    handles = [Line2D([], [], color=f"C{c % 10}", lw=2.5) for c in colors]
    names = list(labels)
    if styles[0]:  # what the line styles mean, once
        handles.append(Line2D([], [], color="0.2", ls="-", lw=1.3))
        names.append(styles[0])
    if any_second:
        handles.append(Line2D([], [], color="0.2", ls="--", lw=1.1))
        names.append(styles[1])
    _finish(fig, axes, runs, colors, handles, names, title)
    return fig


def _emulation_panels(run: RunData) -> tuple[np.ndarray, np.ndarray, None]:
    t, dp_mm, angle_deg = emulation_series(run)
    return t, np.column_stack([dp_mm, angle_deg]), None


def _kuka_panels(run: RunData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Axes A1..A6: measured and command; then A1..A6: measured - command (no second line)."""
    t, q_deg, q_cmd_deg = kuka_series(run)
    return t, np.hstack([q_deg, q_deg - q_cmd_deg]), np.hstack([q_cmd_deg, np.full_like(q_deg, np.nan)])


def _extra_figures(runs: list[RunData]) -> dict[str, Figure]:
    """Joint torques (every run); emulation error and KUKA joints (the facility runs, each
    in its color of the paper figures)."""
    every = list(range(len(runs)))
    figs = {"joint_torques": _pair_figure(
        runs, every, torque_series, (2, 4), [f"joint {i}" for i in range(1, 8)], "torque [N m]",
        ("commanded", "sensed"), "LWR joint torques: commanded (facility: controller + gravity compensation) "
        "and sensed", (15, 7.2))}
    fac = [i for i, r in enumerate(runs) if _has(r, "lab_base_pos_x", "kuka_q_1", "kuka_q_cmd_1")]
    if fac:
        sub = [runs[i] for i in fac]
        figs["emulation_error"] = _pair_figure(
            sub, fac, _emulation_panels,
            (1, 2), ["base position error |p_lab − p_virtual| [mm]", "base attitude error ∠(R_lab R_virtualᵀ) [deg]"],
            "error", ("", ""), "Emulation error: LWR base where the KUKA held it vs the virtual "
            "satellite base", (13, 4.8))
        for ax, unit in zip(figs["emulation_error"].axes, ("mm", "deg")):
            ax.set_ylabel(f"error [{unit}]")
        figs["kuka_joints"] = _pair_figure(
            sub, fac, _kuka_panels, (2, 6), [f"axis A{i}" for i in range(1, 7)]
            + [f"A{i} servo error q − q_cmd" for i in range(1, 7)], "position [deg]",
            ("measured", "command"), "KUKA axis positions vs the commands its servo tracks (bottom: the difference)",
            (19, 7.2))
        for ax in figs["kuka_joints"].axes[6:12]:
            ax.set_ylabel("error [deg]")
    contact = [i for i, r in enumerate(runs) if has_contact(r)]
    if contact:  # facility/report_contact.py
        figs["contact"] = contact_figure([runs[i] for i in contact], [_labels(runs)[i] for i in contact], contact)
    return figs


def build_figures(runs: list[RunData]) -> dict[str, Figure]:
    """The figures of ``runs`` overlaid, keyed by FIGURE_NAMES (in that order; emulation
    error and KUKA joints only when a facility run is among them), then "contact" when a
    run has contact columns."""
    return {
        "reference_trajectory": _figure(
            runs, reference_series,
            "Reference tool trajectory, inertial frame (rotation: Euler 3-2-1 of R_ref(t) R_ref(0)ᵀ)",
            ("reference position", "m"), ("reference rotation", "deg")),
        "tracking_error": _figure(
            runs, tracking_series,
            "Tool tracking error, current − target (position p_ee − p_ref; orientation: Euler 3-2-1 of R_ee R_refᵀ)",
            ("position error", "mm"), ("orientation error", "deg")),
        "base_motion": _figure(
            runs, base_series,
            "Satellite base motion from its start, inertial frame (rotation: Euler 3-2-1 of R_b(t) R_b(0)ᵀ)",
            ("displacement", "mm"), ("rotation", "deg")),
        **_extra_figures(runs),
    }


def write_report(run_dirs: list[str | Path], out_dir: str | Path | None = None, fmt: str = "png",
                 dpi: float | None = None) -> list[Path]:
    """Write the figures of ``run_dirs`` (overlaid) into ``out_dir`` (default: the first
    run's folder) as ``fmt`` (png, or pdf / svg: vector); returns their paths.

    ``dpi``: PNG resolution [dots per inch] (default 110, the figures' own); in PDF/SVG
    only raster elements would use it (there are none: curves, text and markers are paths).
    """
    if fmt not in FORMATS:
        raise RunDirError(f"report format {fmt!r} is unknown; choose one of {list(FORMATS)}")
    if dpi is not None and not (np.isfinite(dpi) and 10 <= dpi <= 2400):
        raise RunDirError(f"report --dpi {dpi:g}: expected 10..2400 dots per inch")
    runs = [load_run(d) for d in run_dirs]
    out = Path(out_dir) if out_dir is not None else runs[0].path
    paths = []
    try:
        out.mkdir(parents=True, exist_ok=True)
        for name, fig in build_figures(runs).items():
            paths.append(out / f"{name}.{fmt}")
            fig.savefig(paths[-1], format=fmt, dpi=dpi if dpi is not None else "figure",
                        metadata={"Creator": "facility report"} if fmt != "png" else None)
    except OSError as exc:
        raise RunDirError(f"{paths[-1] if paths else out}: cannot write ({exc.strerror or exc})") from None
    return paths
