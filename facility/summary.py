"""Summary metrics of a run, computed from its trace (the output contract)."""

from __future__ import annotations

import numpy as np

from controllers.free_floating import FreeFloatingModel, ServicerState

__all__ = ["tracking_metrics", "base_metrics", "momentum_metrics", "quat_angle_deg", "timing_metrics"]


def _cols(trace: dict, prefix: str, names) -> np.ndarray:
    return np.column_stack([trace[f"{prefix}_{a}"] for a in names])


def quat_angle_deg(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """Rotation angle between unit quaternions (rows, wxyz) [deg], short way.

    2 atan2(|vec(qa^-1 qb)|, |w(qa^-1 qb)|): unlike arccos of the dot product it keeps
    full precision for tiny angles.
    """
    wa, va = qa[:, :1], qa[:, 1:]
    wb, vb = qb[:, :1], qb[:, 1:]
    w = wa[:, 0] * wb[:, 0] + np.sum(va * vb, axis=1)
    v = wa * vb - wb * va - np.cross(va, vb)
    return np.rad2deg(2.0 * np.arctan2(np.linalg.norm(v, axis=1), np.abs(w)))


def quat_rows_to_matrices(qw, qx, qy, qz) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of unit quaternions given as four columns (wxyz): body -> frame."""
    qw, qx, qy, qz = (np.asarray(q, float) for q in (qw, qx, qy, qz))
    R = np.empty((len(qw), 3, 3))
    R[:, 0, 0] = 1 - 2 * (qy * qy + qz * qz)
    R[:, 0, 1] = 2 * (qx * qy - qz * qw)
    R[:, 0, 2] = 2 * (qx * qz + qy * qw)
    R[:, 1, 0] = 2 * (qx * qy + qz * qw)
    R[:, 1, 1] = 1 - 2 * (qx * qx + qz * qz)
    R[:, 1, 2] = 2 * (qy * qz - qx * qw)
    R[:, 2, 0] = 2 * (qx * qz - qy * qw)
    R[:, 2, 1] = 2 * (qy * qz + qx * qw)
    R[:, 2, 2] = 1 - 2 * (qx * qx + qy * qy)
    return R


def _window_max(t: np.ndarray, x: np.ndarray, lo: float, hi: float) -> float | None:
    sel = (t >= lo - 1e-12) & (t <= hi + 1e-12)
    return float(x[sel].max()) if sel.any() else None


def tracking_metrics(trace: dict, move_window_s: tuple[float, float], steady_window_s: tuple[float, float]) -> dict:
    """Max tool position / orientation error during the move and over the hold.

    The orientation error is the angle between the measured and reference tool
    quaternions, independent of the controller's own error formula.
    """
    t = trace["t_s"]
    pos_err = np.linalg.norm(_cols(trace, "ee_pos", "xyz") - _cols(trace, "ref_pos", "xyz"), axis=1)
    ori_err = quat_angle_deg(_cols(trace, "ee_quat", "wxyz"), _cols(trace, "ref_quat", "wxyz"))
    return {
        "max_position_error_m": _window_max(t, pos_err, *move_window_s),
        "max_orientation_error_deg": _window_max(t, ori_err, *move_window_s),
        "steady_position_error_m": _window_max(t, pos_err, *steady_window_s),
        "steady_orientation_error_deg": _window_max(t, ori_err, *steady_window_s),
        "move_window_s": list(move_window_s),
        "steady_window_s": list(steady_window_s),
    }


def base_metrics(trace: dict, prefix: str = "base") -> dict:
    """Satellite displacement and rotation from its start pose."""
    pos = _cols(trace, f"{prefix}_pos", "xyz")
    quat = _cols(trace, f"{prefix}_quat", "wxyz")
    if len(pos) == 0:
        return {"max_displacement_m": None, "max_rotation_deg": None}
    disp = np.linalg.norm(pos - pos[0], axis=1)
    rot = quat_angle_deg(quat, np.repeat(quat[:1], len(quat), axis=0))
    return {"max_displacement_m": float(disp.max()), "max_rotation_deg": float(rot.max())}


def momentum_metrics(trace: dict, model: FreeFloatingModel, max_samples: int = 60000) -> dict:
    """|h(t) - h(0)| of the whole system from the recorded state, through Pinocchio.

    Independent of any base integrator: it uses the plant's recorded base twist and
    joint velocities. ``peak_joint_momentum`` is the largest momentum the arm's joint
    motion alone would carry (A_G's joint columns times qd), the scale the drift is
    compared against. Runs longer than ``max_samples`` rows are sampled at a stride
    (reported as ``sample_stride``) to keep the summary quick.
    """
    stride = max(1, -(-len(trace["t_s"]) // max_samples))
    trace = {k: v[::stride] for k, v in trace.items()}
    n = len(trace["t_s"])
    if n == 0:
        return {"max_linear_drift_Ns": None, "max_angular_drift_Nms": None}
    pos = _cols(trace, "base_pos", "xyz")
    quat = _cols(trace, "base_quat", "wxyz")
    lin = _cols(trace, "base_linvel", "xyz")
    ang = _cols(trace, "base_angvel", "xyz")
    q = np.column_stack([trace[f"q_{i}"] for i in range(1, 8)])
    qd = np.column_stack([trace[f"qd_{i}"] for i in range(1, 8)])
    import pinocchio as pin

    h = np.zeros((n, 6))
    peak = np.zeros((n, 6))
    for i in range(n):
        st = ServicerState(pos[i], quat[i], lin[i], ang[i], q[i], qd[i])
        model.set_state(st)
        A = pin.computeCentroidalMap(model.model, model.data, model.q)  # h = A_G(q) v
        h[i] = A @ model.v
        peak[i] = A[:, 6:] @ qd[i]
    dh = h - h[0]
    lin_drift = float(np.linalg.norm(dh[:, :3], axis=1).max())
    ang_drift = float(np.linalg.norm(dh[:, 3:], axis=1).max())
    peak_lin = float(np.linalg.norm(peak[:, :3], axis=1).max())
    peak_ang = float(np.linalg.norm(peak[:, 3:], axis=1).max())
    return {
        "max_linear_drift_Ns": lin_drift,
        "max_angular_drift_Nms": ang_drift,
        "initial_linear_Ns": [float(x) for x in h[0, :3]],
        "initial_angular_Nms": [float(x) for x in h[0, 3:]],
        "peak_joint_linear_Ns": peak_lin,
        "peak_joint_angular_Nms": peak_ang,
        "relative_linear_drift": lin_drift / peak_lin if peak_lin > 0 else None,
        "relative_angular_drift": ang_drift / peak_ang if peak_ang > 0 else None,
        "sample_stride": stride,
    }


def timing_metrics(trace: dict, wall_s: float, sim_s: float) -> dict:
    cyc = trace["cycle_us"]
    return {
        "wall_s": float(wall_s),
        "real_time_factor": float(sim_s / wall_s) if wall_s > 0 else None,
        "cycle_us_p50": float(np.percentile(cyc, 50)) if len(cyc) else None,
        "cycle_us_p99": float(np.percentile(cyc, 99)) if len(cyc) else None,
    }


def emulation_metrics(trace: dict) -> dict:
    """How faithful the facility is: where the KUKA physically put the LWR base (mapped
    back to the inertial frame, as the satellite pose it implies) against the virtual
    satellite base of the integrator."""
    if len(trace["t_s"]) == 0:
        return {"max_base_position_error_m": None, "max_base_orientation_error_deg": None}
    dp = np.linalg.norm(_cols(trace, "lab_base_pos", "xyz") - _cols(trace, "base_pos", "xyz"), axis=1)
    da = quat_angle_deg(_cols(trace, "lab_base_quat", "wxyz"), _cols(trace, "base_quat", "wxyz"))
    return {
        "max_base_position_error_m": float(dp.max()),
        "max_base_orientation_error_deg": float(da.max()),
        "rms_base_position_error_m": float(np.sqrt(np.mean(dp * dp))),
        "rms_base_orientation_error_deg": float(np.sqrt(np.mean(da * da))),
    }
