"""facility.summary on synthetic traces whose metrics are known in closed form."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from helpers import N, WXYZ, XYZ

from controllers.free_floating import FreeFloatingModel
from facility.models import MountPose, SatelliteParams, pinocchio_servicer
from facility.summary import base_metrics, momentum_metrics, quat_angle_deg, timing_metrics, tracking_metrics
from facility.trace import trace_columns

T = np.arange(0.0, 10.0, 0.01)


def _wxyz(rot_vec):
    q = pin.Quaternion(pin.exp3(np.asarray(rot_vec, float)))
    return np.array([q.w, q.x, q.y, q.z])


def _trace(n=len(T)):
    tr = {c: np.zeros(n) for c in trace_columns(False, [])}
    tr["t_s"] = T[:n].copy()
    for p in ("base_quat", "ee_quat", "ref_quat"):
        tr[f"{p}_w"][:] = 1.0
    return tr


def _set_quat(tr, prefix, i, quat):
    for a, v in zip(WXYZ, quat):
        tr[f"{prefix}_{a}"][i] = v


def test_quat_angle_is_the_rotation_angle_either_sign():
    rng = np.random.default_rng(3)
    for angle in (1e-4, 0.01, 1.0, 3.0):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        rot_a = pin.exp3(rng.normal(size=3))
        qa = _wxyz(pin.log3(rot_a))
        qb = _wxyz(pin.log3(pin.exp3(angle * axis) @ rot_a))
        for sign in (1.0, -1.0):  # q and -q are the same rotation
            got = quat_angle_deg(qa[None], sign * qb[None])[0]
            assert got == pytest.approx(np.rad2deg(angle), rel=1e-6, abs=1e-6)


def test_tracking_metrics_windows():
    tr = _trace()
    # position error 2 mm peak at t = 5 s (inside the move), 0.1 mm at t = 9.5 (steady)
    tr["ee_pos_x"][T == 5.0] = 0.002
    i_late = np.argmin(abs(T - 9.5))
    tr["ref_pos_y"][i_late] = 1e-4
    # a large error outside both windows (t = 0.5) must not count
    tr["ee_pos_z"][np.argmin(abs(T - 0.5))] = 1.0
    # orientation: 0.5 deg at t = 3, 0.01 deg at t = 9.2
    _set_quat(tr, "ee_quat", np.argmin(abs(T - 3.0)), _wxyz([0, 0, np.deg2rad(0.5)]))
    _set_quat(tr, "ref_quat", np.argmin(abs(T - 9.2)), _wxyz([np.deg2rad(0.01), 0, 0]))
    m = tracking_metrics(tr, (1.0, 8.0), (9.0, 10.0))
    assert m["max_position_error_m"] == pytest.approx(0.002, abs=1e-15)
    assert m["max_orientation_error_deg"] == pytest.approx(0.5, rel=1e-9)
    assert m["steady_position_error_m"] == pytest.approx(1e-4, abs=1e-15)
    assert m["steady_orientation_error_deg"] == pytest.approx(0.01, rel=1e-6)


def test_base_metrics():
    tr = _trace()
    tr["base_pos_x"][:] = 1.0  # a constant offset is not a displacement
    tr["base_pos_y"][500] = 0.03
    tr["base_pos_z"][500] = 0.04
    _set_quat(tr, "base_quat", 700, _wxyz([0, np.deg2rad(2.0), 0]))
    m = base_metrics(tr)
    assert m["max_displacement_m"] == pytest.approx(0.05, abs=1e-15)
    assert m["max_rotation_deg"] == pytest.approx(2.0, rel=1e-9)


def test_momentum_metrics_against_rigid_body_motion(rigid_mj):
    """With the joints still, the servicer moves as one rigid body. A kick dv of the base
    velocity at one row adds p = m_total dv and no angular momentum about the system COM;
    a kick dw of the base rate adds L = I_com dw and p = m_total dw x (c - r_base),
    with I_com the composite inertia about the system COM (summed here from MuJoCo's bodies)."""
    model = FreeFloatingModel(pinocchio_servicer(SatelliteParams(), MountPose()))
    n, row = 50, 30
    tr = _trace(n)
    q0 = np.deg2rad([0, -40, 0, 90, 0, -40, 0.0])
    for i in range(N):
        tr[f"q_{i + 1}"][:] = q0[i]
    tr["base_linvel_x"][:] = 0.01
    tr["base_pos_x"][:] = 0.01 * tr["t_s"]
    m = momentum_metrics(tr, model)
    assert m["max_linear_drift_Ns"] < 1e-14 and m["max_angular_drift_Nms"] < 1e-14
    total = rigid_mj.body_mass.sum()
    assert m["initial_linear_Ns"] == pytest.approx([0.01 * total, 0.0, 0.0], rel=1e-9)

    dv = np.array([0.0, 2e-3, 0.0])
    kicked = {k: v.copy() for k, v in tr.items()}
    kicked["base_linvel_y"][row] += dv[1]
    m = momentum_metrics(kicked, model)
    assert m["max_linear_drift_Ns"] == pytest.approx(total * np.linalg.norm(dv), rel=1e-9)
    assert m["max_angular_drift_Nms"] < 1e-12

    dw = np.array([1e-3, -2e-3, 3e-3])
    kicked = {k: v.copy() for k, v in tr.items()}
    for a, v in zip(XYZ, dw):
        kicked[f"base_angvel_{a}"][row] += v
    m = momentum_metrics(kicked, model)
    d = mujoco.MjData(rigid_mj)
    d.qpos[:] = np.concatenate([[tr["base_pos_x"][row], 0, 0], [1, 0, 0, 0], q0])
    mujoco.mj_forward(rigid_mj, d)
    c = (rigid_mj.body_mass[:, None] * d.xipos).sum(axis=0) / total
    I_com = np.zeros((3, 3))
    for b in range(1, rigid_mj.nbody):
        R = d.ximat[b].reshape(3, 3)
        r = d.xipos[b] - c
        I_com += R @ np.diag(rigid_mj.body_inertia[b]) @ R.T + rigid_mj.body_mass[b] * (r @ r * np.eye(3) - np.outer(r, r))
    r_base = d.xpos[rigid_mj.body("satellite").id]
    assert m["max_angular_drift_Nms"] == pytest.approx(np.linalg.norm(I_com @ dw), rel=1e-8)
    assert m["max_linear_drift_Ns"] == pytest.approx(np.linalg.norm(total * np.cross(dw, c - r_base)), rel=1e-8)


def test_timing_metrics():
    tr = {"cycle_us": np.arange(1.0, 101.0)}
    m = timing_metrics(tr, wall_s=0.05, sim_s=0.1)
    assert m["real_time_factor"] == pytest.approx(2.0)
    assert m["cycle_us_p50"] == pytest.approx(50.5)
    assert m["cycle_us_p99"] == pytest.approx(99.01)


def test_quaternion_rows_give_mujocos_rotation_matrices():
    import mujoco

    from facility.summary import quat_rows_to_matrices

    rng = np.random.default_rng(3)
    q = rng.normal(size=(20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R = quat_rows_to_matrices(*q.T)
    for qi, Ri in zip(q, R):
        ref = np.zeros(9)
        mujoco.mju_quat2Mat(ref, qi)
        assert np.allclose(Ri, ref.reshape(3, 3), atol=1e-15)
