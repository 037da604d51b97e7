"""Figures of one or more runs, laid out like the paper's (De Stefano et al.).

* ``reference_trajectory.png`` (Figs. 2, 9): reference tool position [m] and the
  reference rotation from its start, Euler 3-2-1 [deg], of R_ref(t) R_ref(0)^T (the
  rotation applied in the inertial frame, as in a scenario's ``euler321_deg``).
* ``tracking_error.png`` (Figs. 3, 5, 7, 10): tool position error p_ee - p_ref [mm] and
  orientation error, Euler 3-2-1 [deg] of R_ee R_ref^T (current - target, the sense of
  the trace's ``err_*`` columns).
* ``base_motion.png`` (Figs. 4, 6, 11): satellite displacement from its start [mm] and
  rotation from its start, Euler 3-2-1 [deg] of R_base(t) R_base(0)^T.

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

__all__ = ["FIGURE_NAMES", "euler321_deg", "reference_series", "tracking_series", "base_series",
           "build_figures", "write_report"]

FIGURE_NAMES = ("reference_trajectory", "tracking_error", "base_motion")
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
    fig.legend(handles, names, loc="outside lower center", ncol=min(len(names), 4), frameon=False, fontsize=10)
    fig.suptitle(title, fontsize=13)
    return fig


def build_figures(runs: list[RunData]) -> dict[str, Figure]:
    """The three figures of ``runs`` overlaid, keyed by FIGURE_NAMES."""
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
    }


def write_report(run_dirs: list[str | Path], out_dir: str | Path | None = None) -> list[Path]:
    """Write the three PNGs of ``run_dirs`` (overlaid) into ``out_dir`` (default: the first
    run's folder); returns their paths."""
    runs = [load_run(d) for d in run_dirs]
    out = Path(out_dir) if out_dir is not None else runs[0].path
    paths = []
    try:
        out.mkdir(parents=True, exist_ok=True)
        for name, fig in build_figures(runs).items():
            paths.append(out / f"{name}.png")
            fig.savefig(paths[-1])
    except OSError as exc:
        raise RunDirError(f"{paths[-1] if paths else out}: cannot write ({exc.strerror or exc})") from None
    return paths
