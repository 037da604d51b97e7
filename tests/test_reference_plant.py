"""The rigid reference plant along the first 4 s of paper_sim_jt (hold, then part of the move).

What is checked: the recorded state is self-consistent across the MuJoCo / Pinocchio /
ServicerState boundary (recorded velocities are the time derivatives of recorded poses),
the zero initial momentum stays zero, and the plant's own warnings channel works.

Finite-difference tolerance: central differences of the 1 kHz samples have truncation
dt^2/6 |x'''| (~2e-7 |x'''|, the jerks here are < 0.1) plus dt/4 times the per-step jump
of the acceleration that the 1 ms torque hold causes (~1e-8 here); the signals
are 2e-3 (base) to 7e-2 (tool) in size. A frame error in any velocity (world vs body
axes, a transposed attitude) is of the size of the velocity times the base rotation
(>1e-5) and fails the 1e-7 bound.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from helpers import SCENARIO_DIR, WXYZ, XYZ, columns, joint_columns, mj_momentum, quat_wxyz_to_rot

from controllers.free_floating import ServicerState
from facility.models import JointParams, MountPose, SatelliteParams
from facility.plants.reference import ReferencePlant
from facility.run import summarize
from facility.scenario import load_scenario

FD_ATOL = 1e-7


@pytest.fixture(scope="module")
def jt_run(traced_run):
    scn = load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml").model_copy(update={"duration_s": 4.0})
    assert scn.trajectory.waypoints[0].t_s == 1.0  # the move starts at 1 s
    run = traced_run(scn)
    assert run.result.status == "ok"
    assert run.result.steps_done == 4000
    return run


def _sample(n):
    return np.arange(1, n - 1, 5)  # every 5th interior sample: enough, and quick


def _fd_pose(pos, quat, idx, dt):
    """Central-difference [p' ; w] (world axes) of a sampled pose track."""
    lin = (pos[idx + 1] - pos[idx - 1]) / (2 * dt)
    ang = np.empty((len(idx), 3))
    for j, i in enumerate(idx):
        r0, r1 = quat_wxyz_to_rot(quat[i - 1]), quat_wxyz_to_rot(quat[i + 1])
        ang[j] = r0 @ pin.log3(r0.T @ r1) / (2 * dt)
    return lin, ang


def _states(tr, idx):
    pos, quat = columns(tr, "base_pos", XYZ), columns(tr, "base_quat", WXYZ)
    lin, ang = columns(tr, "base_linvel", XYZ), columns(tr, "base_angvel", XYZ)
    q, qd = joint_columns(tr, "q"), joint_columns(tr, "qd")
    return [ServicerState(pos[i], quat[i], lin[i], ang[i], q[i], qd[i]) for i in idx]


def test_ee_twist_is_the_derivative_of_the_recorded_tool_pose(jt_run):
    tr, ff = jt_run.trace, jt_run.setup.model
    dt = jt_run.setup.scenario.dt_s
    idx = _sample(len(tr["t_s"]))
    twist = np.array([ff.update(st).ee_twist.copy() for st in _states(tr, idx)])  # updated in place
    assert np.abs(twist[:, :3]).max() > 1e-2 and np.abs(twist[:, 3:]).max() > 1e-2  # the move is on
    lin, ang = _fd_pose(columns(tr, "ee_pos", XYZ), columns(tr, "ee_quat", WXYZ), idx, dt)
    np.testing.assert_allclose(twist[:, :3], lin, rtol=0, atol=FD_ATOL)
    np.testing.assert_allclose(twist[:, 3:], ang, rtol=0, atol=FD_ATOL)


def test_recorded_base_twist_is_the_derivative_of_the_base_pose(jt_run):
    tr = jt_run.trace
    dt = jt_run.setup.scenario.dt_s
    idx = _sample(len(tr["t_s"]))
    lin, ang = _fd_pose(columns(tr, "base_pos", XYZ), columns(tr, "base_quat", WXYZ), idx, dt)
    base_lin, base_ang = columns(tr, "base_linvel", XYZ)[idx], columns(tr, "base_angvel", XYZ)[idx]
    assert np.abs(base_lin).max() > 1e-3 and np.abs(base_ang).max() > 1e-3  # the base does move
    np.testing.assert_allclose(base_lin, lin, rtol=0, atol=FD_ATOL)
    np.testing.assert_allclose(base_ang, ang, rtol=0, atol=FD_ATOL)


def test_recorded_joint_velocity_is_the_derivative_of_q(jt_run):
    # Joint accelerations jump by more per step than the tool's (the null-space damping
    # acts on them): measured 3e-8, hence twice FD_ATOL.
    tr = jt_run.trace
    dt = jt_run.setup.scenario.dt_s
    idx = _sample(len(tr["t_s"]))
    q, qd = joint_columns(tr, "q"), joint_columns(tr, "qd")
    np.testing.assert_allclose(qd[idx], (q[idx + 1] - q[idx - 1]) / (2 * dt), rtol=0, atol=2 * FD_ATOL)


def test_ee_twist_is_generalized_jacobian_times_qd(jt_run):
    """Zero initial momentum stays zero, so eq. 4 reduces to x_e' = J* q'."""
    tr, ff = jt_run.trace, jt_run.setup.model
    idx = _sample(len(tr["t_s"]))
    for st in _states(tr, idx):
        ff.update(st)
        np.testing.assert_allclose(ff.ee_twist, ff.J_star @ st.qd_radps, rtol=0, atol=1e-10)


def test_momentum_is_conserved(jt_run):
    run = jt_run
    summary = summarize(run.setup.scenario, run.setup, run.trace, run.result)
    mom = summary["momentum"]
    assert mom["peak_joint_linear_Ns"] > 0.1 and mom["peak_joint_angular_Nms"] > 0.1
    assert mom["relative_linear_drift"] < 1e-6
    assert mom["relative_angular_drift"] < 1e-6
    assert summary["mujoco_warnings"] == []
    # Independently of the trace and of Pinocchio: MuJoCo's own momentum at the end.
    plant = run.setup.plant
    mujoco.mj_forward(plant.model, plant.data)
    h = mj_momentum(plant.model, plant.data)
    assert np.abs(h).max() < 1e-6 * max(mom["peak_joint_linear_Ns"], mom["peak_joint_angular_Nms"])


def test_rigid_plant_applies_saturated_torque():
    plant = ReferencePlant(SatelliteParams(), MountPose(), JointParams(), np.zeros(7))
    limits = np.array([176, 176, 100, 100, 100, 38, 38.0])  # the LWR's torque limits
    np.testing.assert_allclose(plant.tau_limit_Nm, limits)
    cmd = np.array([200, -200, 50, -150, 0, 40, -1.0])
    plant.actuate(cmd)
    np.testing.assert_allclose(plant.data.ctrl, np.clip(cmd, -limits, limits))
    meas = plant.sense()
    np.testing.assert_allclose(meas.tau_sensor_Nm, np.clip(cmd, -limits, limits))
    # and the torque really acts on the link joints: q'' = M^-1 (tau - c) in MuJoCo
    mujoco.mj_forward(plant.model, plant.data)
    M = np.zeros((plant.model.nv, plant.model.nv))
    mujoco.mj_fullM(plant.model, plant.data, M)
    f = np.concatenate([np.zeros(6), plant.data.ctrl]) - plant.data.qfrc_bias
    np.testing.assert_allclose(plant.data.qacc, np.linalg.solve(M, f), rtol=1e-9, atol=1e-9)


def test_reset_puts_the_servicer_at_rest_at_q0():
    q0 = np.deg2rad([10, -40, 5, 90, -5, -40, 20.0])
    plant = ReferencePlant(SatelliteParams(), MountPose(), JointParams(), q0)
    plant.data.qvel[:] = 1.0
    plant.reset(q0)
    st = plant.base_state(plant.sense(), 0.0)
    np.testing.assert_array_equal(st.q_rad, q0)
    np.testing.assert_array_equal(st.qd_radps, 0.0)
    np.testing.assert_array_equal(st.base_pos_m, 0.0)
    np.testing.assert_array_equal(st.base_quat_wxyz, [1, 0, 0, 0])
    np.testing.assert_array_equal(np.concatenate([st.base_lin_vel_mps, st.base_ang_vel_radps]), 0.0)


def test_warnings_channel_reports_a_blow_up(tmp_path, monkeypatch):
    # The smoke tests rely on plant.warnings(); show that it can report something.
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
    plant = ReferencePlant(SatelliteParams(), MountPose(), JointParams(), np.zeros(7))
    assert plant.warnings() == []
    plant.data.qvel[6] = 1e12  # beyond MuJoCo's mjMAXVAL: a bad-qvel warning and reset
    plant.step()
    assert any("BADQVEL" in w for w in plant.warnings()), plant.warnings()
