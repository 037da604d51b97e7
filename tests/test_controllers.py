"""The controllers (eq. 8, 11, 13, 15): torques checked through forward dynamics.

Every expected torque or acceleration here is rebuilt from dense numpy algebra on the
model's mass matrix (not its Cholesky path), and the end-effector effect of a torque is
checked both with Pinocchio's ABA and with MuJoCo's forward dynamics on the same state.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from helpers import N, load_mj_state, mj_tool_acceleration, random_state

from controllers.base import Controller
from controllers.feedback_linearization import FeedbackLinearizationController
from controllers.jacobian_transpose import JacobianTransposeController
from controllers.trajectory import Reference

KP_JT = np.array([1000, 1000, 1000, 200, 200, 200.0])
KD_JT = np.array([25, 25, 25, 4, 4, 4.0])
KP_FL = np.array([40.0] * 6)
KD_FL = np.array([13.0] * 6)


@pytest.fixture
def states(rng, rigid_mj):
    return [random_state(rng, rigid_mj, speed=0.5) for _ in range(8)]


def _dense_terms(ff):
    """J*, H*, J_bar from the full mass matrix with dense inverses (independent path)."""
    M = ff.M
    H_star = np.linalg.inv(np.linalg.inv(M)[6:, 6:])
    J_star = ff.J_m - ff.J_b @ np.linalg.solve(M[:6, :6], M[:6, 6:])
    Hinv = np.linalg.inv(H_star)
    lam = np.linalg.inv(J_star @ Hinv @ J_star.T)
    return J_star, H_star, Hinv @ J_star.T @ lam, lam


def _random_reference(rng, ff, pos_scale=0.02, ang_scale=0.05) -> Reference:
    return Reference(
        pos_m=ff.ee_pos_m + pos_scale * rng.normal(size=3),
        rot=pin.exp3(ang_scale * rng.normal(size=3)) @ ff.ee_rot,
        twist=0.1 * rng.normal(size=6),
        accel=0.2 * rng.normal(size=6),
    )


def _sin_axis_error(rot_c, rot_t):
    """Delta phi = sin(angle) axis of R_c R_t^T (what eq. 5 gives, current - target)."""
    w = pin.log3(rot_c @ rot_t.T)
    angle = np.linalg.norm(w)
    return np.zeros(3) if angle == 0 else np.sin(angle) * w / angle


# ------------------------------------------------------------- null space
@pytest.mark.parametrize("cls", ["jt", "fl"])
def test_null_space_torque_gives_no_ee_acceleration(ff, states, rng, rigid_mj, cls):
    d = mujoco.MjData(rigid_mj)
    D_n = rng.uniform(1.0, 5.0, size=N)
    ctrl = (JacobianTransposeController(ff, KP_JT, KD_JT, D_n) if cls == "jt"
            else FeedbackLinearizationController(ff, KP_FL, KD_FL, np.ones(6), D_n))
    for st in states:
        ff.update(st)
        tau_null = ctrl.null_space_torque(ff, st.qd_radps)
        # Expected: (I - J*^T J_bar^T) Gamma with Gamma = -D_n qd, dense path.
        J_star, _, J_bar, _ = _dense_terms(ff)
        gamma = -D_n * st.qd_radps
        np.testing.assert_allclose(tau_null, gamma - J_star.T @ (J_bar.T @ gamma), rtol=0,
                                   atol=1e-9 * np.abs(gamma).max())
        assert np.abs(tau_null).max() > 0.1 * np.abs(gamma).max()  # not trivially zero
        # A generic torque of the same size moves the tool by this much:
        tau_any = rng.normal(size=N)
        tau_any *= np.linalg.norm(tau_null) / np.linalg.norm(tau_any)
        a0 = ff.ee_acceleration(np.zeros(N))
        scale = np.abs(ff.ee_acceleration(tau_any) - a0).max()
        assert scale > 1e-3
        np.testing.assert_allclose(ff.ee_acceleration(tau_null) - a0, 0.0, atol=1e-9 * scale)
        # ... and independently in MuJoCo (1e-9: the 1e-10 model difference, see
        # test_models; a leak of the projector would be O(1) of scale).
        load_mj_state(rigid_mj, d, st)
        a0_mj = mj_tool_acceleration(rigid_mj, d, np.zeros(N))
        np.testing.assert_allclose(mj_tool_acceleration(rigid_mj, d, tau_null) - a0_mj, 0.0, atol=1e-9 * scale)


# ------------------------------------------------------------ JT (eq. 8, 11)
def test_jt_torque_is_generalized_jacobian_transpose_law(ff, states, rng):
    D_n = rng.uniform(0.5, 2.0, size=N)
    ctrl = JacobianTransposeController(ff, KP_JT, KD_JT, D_n)
    for st in states:
        ff.update(st)
        ref = _random_reference(rng, ff)
        out = ctrl(st, ref)
        J_star, _, J_bar, _ = _dense_terms(ff)
        dx = np.concatenate([ff.ee_pos_m - ref.pos_m, _sin_axis_error(ff.ee_rot, ref.rot)])
        twist = ff.J_b @ ff.v[:6] + ff.J_m @ st.qd_radps
        F = -(KP_JT * dx + KD_JT * (twist - ref.twist))
        gamma = -D_n * st.qd_radps
        expected = J_star.T @ F + gamma - J_star.T @ (J_bar.T @ gamma)
        np.testing.assert_allclose(out.tau_Nm, expected, rtol=0, atol=1e-9 * np.abs(expected).max())
        np.testing.assert_allclose(out.error, dx, atol=1e-12)


def test_jt_force_pulls_toward_the_target(ff, rng, rigid_mj):
    ctrl = JacobianTransposeController(ff, KP_JT, KD_JT, np.ones(N))
    for _ in range(5):
        st = random_state(rng, rigid_mj, speed=0.0)  # at rest: only the stiffness acts
        ff.update(st)
        offset = 0.01 * rng.normal(size=3)
        ref = Reference(ff.ee_pos_m + offset, ff.ee_rot.copy(), np.zeros(6), np.zeros(6))
        out = ctrl(st, ref)
        dx = out.error
        np.testing.assert_allclose(dx, np.concatenate([-offset, np.zeros(3)]), atol=1e-15)
        F = np.linalg.lstsq(ff.J_star.T, out.tau_Nm, rcond=None)[0]  # tau = J*^T F at rest
        np.testing.assert_allclose(F, -KP_JT * dx, rtol=1e-8, atol=1e-9)
        assert F[:3] @ dx[:3] < 0.0  # the virtual spring's power is negative: it pulls
        acc = ff.ee_acceleration(out.tau_Nm) - ff.ee_acceleration(np.zeros(N))
        assert acc[:3] @ offset > 0.0  # the tool starts moving toward the target


# ------------------------------------------------------------ FL (eq. 13, 15)
@pytest.mark.parametrize("null_damping", [0.0, 3.0])
def test_fl_linearizes_the_ee_dynamics(ff, states, rng, rigid_mj, null_damping):
    """x_e'' = u = x_t'' - M^-1 (K_p dx + K_d dx') (eq. 14-15), for any reference and state.

    With D_n > 0 the null-space term must not change that (it is projected out).
    """
    mass = np.array([1.0, 2.0, 0.5, 1.0, 1.5, 3.0])
    ctrl = FeedbackLinearizationController(ff, KP_FL, KD_FL, mass, null_damping * np.ones(N))
    d = mujoco.MjData(rigid_mj)
    for st in states:
        ff.update(st)
        ref = _random_reference(rng, ff)
        out = ctrl(st, ref)
        dx = np.concatenate([ff.ee_pos_m - ref.pos_m, _sin_axis_error(ff.ee_rot, ref.rot)])
        twist = ff.J_b @ ff.v[:6] + ff.J_m @ st.qd_radps
        u = ref.accel - (KP_FL * dx + KD_FL * (twist - ref.twist)) / mass
        got = ff.ee_acceleration(out.tau_Nm)
        np.testing.assert_allclose(got, u, rtol=0, atol=1e-8 * max(1.0, np.abs(u).max()))
        load_mj_state(rigid_mj, d, st)
        got_mj = mj_tool_acceleration(rigid_mj, d, out.tau_Nm)
        # 1e-8: the 1e-10 MuJoCo / Pinocchio model difference (see test_models; measured
        # ~1e-10 relative on the tool acceleration), with margin.
        np.testing.assert_allclose(got_mj, u, rtol=0, atol=1e-8 * max(1.0, np.abs(u).max()))


def test_controller_output_reports_model_pose(ff, states, rng):
    ctrl = FeedbackLinearizationController(ff, KP_FL, KD_FL, np.ones(6), np.ones(N))
    st = states[0]
    out = ctrl(st, _random_reference(rng, ff.update(st)))
    np.testing.assert_array_equal(out.ee_pos_m, ff.ee_pos_m)
    np.testing.assert_array_equal(out.ee_rot, ff.ee_rot)
    assert issubclass(FeedbackLinearizationController, Controller)
