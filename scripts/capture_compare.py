"""Post-capture facility vs orbit: the settled stack, from two run folders' traces.

    python scripts/capture_compare.py RUN_ORBIT RUN_FACILITY [--window-s 2.0]

Prints, for the last ``--window-s`` seconds of each run (the stack settled after the
grasp) and their difference: the client's pose relative to the servicer's satellite
frame (position [mm], the relative rotation's angle [deg]) and its rate of change
(finite differences of that relative pose [mm/s]); the client's own velocity (inertial,
mean over the window: issue 13's "client's post-contact velocity" for a capture); the base's
position and velocity at the end (the drift) and its largest displacement (the summary's); the tool's pose error and the commanded joint torques (mean over the
window: the impedance's steady load); and the summary's total momentum drift. Also the
causes of docs/contact.md's "What capture_tumbling's 2 % is made of": each LWR joint's drift
over the window (a linear fit of q [mrad/s]: the held arm creeping); on a facility run the
flange sensor's oscillation (the rms of its compensated z force over the last 1 s, a cubic
trend removed [N]) and how late each KUKA renders its virtual body (the least-squares lag of
the lab's attitude behind the virtual one over the window, lab = exp(-lag w) virtual [ms]).
Both traces are read as written (docs/trace_schema.md); beyond those fits nothing is fitted.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from facility.summary import quat_rows_to_matrices  # noqa: E402
from facility.trace import read_trace  # noqa: E402


def _cols(tr, prefix, axes="xyz"):
    return np.stack([tr[f"{prefix}_{a}"] for a in axes], axis=1)


def _render_lag_s(tr, lab: str, vir: str, w) -> float:
    """Least-squares lag [s] of the ``lab`` attitude behind the ``vir`` one over the rows ``w``:
    lab = exp(e) vir with e ~ -lag w_vir (inertial), fitted on e . w."""
    Rl = quat_rows_to_matrices(*(tr[f"{lab}_quat_{a}"][w] for a in "wxyz"))
    Rv = quat_rows_to_matrices(*(tr[f"{vir}_quat_{a}"][w] for a in "wxyz"))
    dR = np.einsum("kij,klj->kil", Rl, Rv)
    e = 0.5 * np.stack([dR[:, 2, 1] - dR[:, 1, 2], dR[:, 0, 2] - dR[:, 2, 0], dR[:, 1, 0] - dR[:, 0, 1]], axis=1)
    om = _cols(tr, f"{vir}_angvel")[w]
    return float(-np.sum(e * om) / np.sum(om * om))


def settled(run: Path, window_s: float) -> dict:
    """The settled quantities of one run (module docstring)."""
    tr, _ = read_trace(run)
    t = tr["t_s"]
    R_b = quat_rows_to_matrices(*(tr[f"base_quat_{a}"] for a in "wxyz"))
    R_c = quat_rows_to_matrices(*(tr[f"client_quat_{a}"] for a in "wxyz"))
    p_rel = np.einsum("kji,kj->ki", R_b, _cols(tr, "client_pos") - _cols(tr, "base_pos"))
    R_rel = np.einsum("kji,kjl->kil", R_b, R_c)
    w = t >= t[-1] - window_s
    R0 = R_rel[w][0]
    ang = np.degrees(np.arccos(np.clip((np.einsum("ij,kij->k", R0, R_rel[w]) - 1.0) / 2.0, -1.0, 1.0)))
    dt = float(t[1] - t[0])
    v_rel = np.gradient(p_rel[w], dt, axis=0)
    closed = tr.get("gripper_closed")
    k_close = int(np.argmax(closed > 0.5)) if closed is not None and closed.max() > 0.5 else None
    summ = json.loads((run / "summary.json").read_text())
    tot = summ.get("momentum", {}).get("total", {})
    extra = {"q_drift_mradps": 1e3 * np.array([np.polyfit(t[w], tr[f"q_{i}"][w], 1)[0] for i in range(1, 8)])}
    if "ft_client_comp_fz" in tr:
        last = t >= t[-1] - 1.0
        f = tr["ft_client_comp_fz"][last]
        extra["weld_force_rms_last_1s_N"] = float(np.std(f - np.polyval(np.polyfit(t[last], f, 3), t[last])))
        for side, lab, vir in (("client", "lab_client", "client"), ("servicer", "lab_base", "base")):
            extra[f"{side}_render_lag_ms"] = 1e3 * _render_lag_s(tr, lab, vir, w)
    return extra | {
        "capture_t_s": None if k_close is None else float(t[k_close]),
        "p_rel_mm": 1e3 * p_rel[w].mean(axis=0),
        "R_rel_end": R_rel[-1],
        "rel_rot_in_window_deg": float(ang.max()),
        "v_rel_mmps": 1e3 * v_rel.mean(axis=0),
        "v_rel_rms_mmps": 1e3 * float(np.sqrt((v_rel ** 2).sum(axis=1).mean())),
        "client_linvel_mmps": 1e3 * _cols(tr, "client_linvel")[w].mean(axis=0),
        "base_pos_end_mm": 1e3 * _cols(tr, "base_pos")[-1],
        "base_max_displacement_mm": 1e3 * summ["base"]["max_displacement_m"],
        "base_linvel_mmps": 1e3 * _cols(tr, "base_linvel")[w].mean(axis=0),
        "base_angvel_degps": np.degrees(_cols(tr, "base_angvel")[w].mean(axis=0)),
        "err_pos_mm": 1e3 * _cols(tr, "err_pos")[w].mean(axis=0),
        "tau_cmd_Nm": np.stack([tr[f"tau_cmd_{i}"] for i in range(1, 8)], axis=1)[w].mean(axis=0),
        "total_L_drift_Nms": tot.get("max_angular_drift_Nms"),
        "total_P_drift_Ns": tot.get("max_linear_drift_Ns"),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("orbit", type=Path)
    ap.add_argument("facility", type=Path)
    ap.add_argument("--window-s", type=float, default=2.0)
    a = ap.parse_args(argv)
    o, f = settled(a.orbit, a.window_s), settled(a.facility, a.window_s)
    np.set_printoptions(precision=4, suppress=True)
    for key in list(o) + [k for k in f if k not in o]:
        o.setdefault(key, None)
        if key == "R_rel_end":
            dR = o[key].T @ f[key]
            print(f"{'rel_rot_end_diff_deg':24s} {np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1))):.4g}")
            continue
        ov, fv = o[key], f[key]
        diff = "" if ov is None or fv is None else np.asarray(fv) - np.asarray(ov)
        norm = "" if isinstance(diff, str) else f"  |d| {np.linalg.norm(np.atleast_1d(diff)):.4g}"
        print(f"{key:24s} orbit {ov}  facility {fv}{norm}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
