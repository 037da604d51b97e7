"""controllers.free_floating: eq. 1-4, 9, 10, 12 against independent computations.

Independent references used here: finite differences of the tool pose along Pinocchio's
own configuration integration (pin.integrate), MuJoCo's tool velocity / acceleration
and subtree momentum on the same state, and dense numpy linear algebra on the full mass
matrix (block inverse) instead of the model's Cholesky path.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from helpers import N, load_mj_state, mj_momentum, mj_tool_acceleration, mj_tool_twist, random_state

from controllers.free_floating import FreeFloatingModel, ServicerState
from facility.models import JointParams, MountPose, SatelliteParams, pinocchio_servicer
from facility.plants.reference import ReferencePlant

N_STATES = 10


@pytest.fixture
def states(rng, rigid_mj):
    return [random_state(rng, rigid_mj) for _ in range(N_STATES)]


def _tool_pose(ff: FreeFloatingModel, q: np.ndarray) -> pin.SE3:
    pin.framesForwardKinematics(ff.model, ff.data, q)
    return ff.data.oMf[ff.ee_frame_id].copy()


def _fd_twist(ff: FreeFloatingModel, q: np.ndarray, v: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """[p' ; w] of the tool (world axes) by central differences along q (+) v t."""
    plus = _tool_pose(ff, pin.integrate(ff.model, q, v * h))
    minus = _tool_pose(ff, pin.integrate(ff.model, q, -v * h))
    lin = (plus.translation - minus.translation) / (2 * h)
    # R(-h)^T R(+h) = exp(2h w_local); map the local rotation vector to world axes.
    ang = minus.rotation @ pin.log3(minus.rotation.T @ plus.rotation) / (2 * h)
    return np.concatenate([lin, ang])


def _zero_momentum(ff: FreeFloatingModel, st: ServicerState) -> ServicerState:
    """``st`` with the base twist that makes the system momentum zero: v_b = -H_b^-1 H_bm qd."""
    ff.update(st)
    v_b = -np.linalg.solve(ff.H_b, ff.H_bm @ st.qd_radps)  # local (satellite) axes
    rot = pin.Quaternion(*st.base_quat_wxyz).normalized().matrix()
    return ServicerState(st.base_pos_m, st.base_quat_wxyz, rot @ v_b[:3], rot @ v_b[3:], st.q_rad, st.qd_radps)


# ------------------------------------------------------------------ Jacobians
@pytest.mark.parametrize("which", ["base", "joints", "both"])
def test_ee_jacobians_match_finite_differences(ff, states, which):
    # Central differences: O(h^2) truncation (~1e-12 here), O(eps/h) round-off (~1e-10).
    for st in states:
        ff.update(st)
        v = ff.v.copy()
        if which == "base":
            v[6:] = 0.0
        elif which == "joints":
            v[:6] = 0.0
        expected = ff.J_b @ v[:6] + ff.J_m @ v[6:]
        np.testing.assert_allclose(_fd_twist(ff, ff.q.copy(), v), expected, rtol=0, atol=1e-8)
        if which == "both":
            np.testing.assert_allclose(ff.ee_twist, expected, rtol=0, atol=1e-12)


def test_ee_twist_matches_mujoco(ff, states, rigid_mj):
    # The conversion ServicerState -> Pinocchio v against MuJoCo's own site velocity.
    d = mujoco.MjData(rigid_mj)
    for st in states:
        ff.update(st)
        load_mj_state(rigid_mj, d, st)
        np.testing.assert_allclose(ff.ee_twist, mj_tool_twist(rigid_mj, d), rtol=0, atol=1e-12)
        np.testing.assert_allclose(ff.ee_pos_m, d.site("lwr/tool").xpos, rtol=0, atol=1e-12)


def test_generalized_jacobian_at_zero_momentum(ff, states, rigid_mj):
    """eq. 3-4: with P = L = 0, x_e' = J* q'."""
    d = mujoco.MjData(rigid_mj)
    for st in states:
        st0 = _zero_momentum(ff, st)
        ff.update(st0)
        scale = np.abs(ff.ee_twist).max()
        assert scale > 1e-2
        np.testing.assert_allclose(ff.ee_twist, ff.J_star @ st0.qd_radps, rtol=0, atol=1e-12 * max(1, scale))
        # The base twist chosen really zeroes the momentum: checked through MuJoCo, to
        # 1e-9 of the momentum the joint motion alone carries (the rotor placeholders
        # Pinocchio keeps differ by 7e-9 kg, see test_models).
        at_rest = ServicerState(st.base_pos_m, st.base_quat_wxyz, np.zeros(3), np.zeros(3), st.q_rad, st.qd_radps)
        load_mj_state(rigid_mj, d, at_rest)
        joint_momentum = np.abs(mj_momentum(rigid_mj, d)).max()
        assert joint_momentum > 0.1
        load_mj_state(rigid_mj, d, st0)
        np.testing.assert_allclose(mj_momentum(rigid_mj, d), 0.0, atol=1e-9 * joint_momentum)
        np.testing.assert_allclose(ff.momentum(), 0.0, atol=1e-12)


def test_momentum_matches_mujoco(ff, states, rigid_mj):
    # 1e-9 relative: the 7e-9 kg rotor placeholders Pinocchio keeps (see test_models).
    d = mujoco.MjData(rigid_mj)
    for st in states:
        ff.update(st)
        load_mj_state(rigid_mj, d, st)
        h_mj = mj_momentum(rigid_mj, d)
        assert np.abs(ff.momentum() - h_mj).max() <= 1e-9 * max(1.0, np.abs(h_mj).max())


# ------------------------------------------------------- generalized inertia
def test_generalized_inertia_is_the_schur_complement(ff, states):
    """H* = H_m - H_bm^T H_b^-1 H_bm is SPD and equals ((M^-1)_mm)^-1 (block inverse)."""
    for st in states:
        ff.update(st)
        H = ff.H_star
        np.testing.assert_allclose(H, H.T, rtol=0, atol=1e-12 * np.abs(H).max())
        assert np.linalg.eigvalsh(0.5 * (H + H.T)).min() > 0.0
        M = ff.M
        np.testing.assert_allclose(ff.M, M.T, rtol=0, atol=0)
        H_indep = np.linalg.inv(np.linalg.inv(M)[6:, 6:])
        np.testing.assert_allclose(H, H_indep, rtol=0, atol=1e-8 * np.abs(H).max())
        # C*: the joint rows of eq. 1 with the base acceleration eliminated, q'' = H*^-1 (tau - C*).
        a = np.linalg.solve(M, -np.concatenate([ff.c_b, ff.c_m]))
        np.testing.assert_allclose(H @ a[6:], -ff.C_star, rtol=0, atol=1e-8 * max(1, np.abs(ff.C_star).max()))


def test_operational_space_block_inverse_identity(ff, states):
    """Lambda^-1 + Lambda_b^-1 = J M^-1 J^T (eq. 10, 12), J = [J_b J_m]."""
    for st in states:
        ff.update(st)
        J = np.hstack([ff.J_b, ff.J_m])
        mobility = J @ np.linalg.solve(ff.M, J.T)
        lhs = np.linalg.inv(ff.Lambda) + np.linalg.inv(ff.Lambda_b)
        np.testing.assert_allclose(lhs, mobility, rtol=0, atol=1e-7 * np.abs(mobility).max())
        np.testing.assert_allclose(ff.Lambda, ff.Lambda.T, rtol=0, atol=0)
        assert np.linalg.eigvalsh(ff.Lambda).min() > 0.0


def test_dynamically_consistent_inverse(ff, states):
    """eq. 9: J_bar = H*^-1 J*^T Lambda is a right inverse of J*, and N^T kills J_bar^T."""
    for st in states:
        ff.update(st)
        J_bar = ff.J_bar
        np.testing.assert_allclose(ff.J_star @ J_bar, np.eye(6), rtol=0, atol=1e-8)
        # Independent formula with dense inverses.
        Hinv = np.linalg.inv(ff.H_star)
        lam = np.linalg.inv(ff.J_star @ Hinv @ ff.J_star.T)
        np.testing.assert_allclose(J_bar, Hinv @ ff.J_star.T @ lam, rtol=1e-7, atol=1e-10 * np.abs(J_bar).max())
        P = ff.null_space_projector_T()
        np.testing.assert_allclose(J_bar.T @ P, 0.0, atol=1e-8 * np.abs(J_bar).max())
        np.testing.assert_allclose(P @ P, P, atol=1e-8)


# ---------------------------------------------------------------- eq. 12
def test_mu_is_the_zero_torque_acceleration_in_mujoco(ff, states, rigid_mj):
    # MuJoCo forward dynamics on the same state; 1e-8 relative: the 1e-10 rotor-placeholder
    # model difference (see test_models) measured ~1e-10 on the tool acceleration.
    d = mujoco.MjData(rigid_mj)
    for st in states:
        ff.update(st)
        load_mj_state(rigid_mj, d, st)
        acc = mj_tool_acceleration(rigid_mj, d, np.zeros(N))
        mu = ff.mu()
        assert np.abs(mu - acc).max() <= 1e-8 * max(1.0, np.abs(acc).max())


def test_mu_is_the_derivative_of_the_ee_twist(ff, states, pin_model):
    """mu against central differences of the tool twist along the tau = 0 motion."""
    data = pin_model.createData()
    fid = ff.ee_frame_id
    h = 1e-5
    for st in states[:4]:
        ff.update(st)
        q0, v0 = ff.q.copy(), ff.v.copy()
        a0 = pin.aba(pin_model, data, q0, v0, np.zeros(pin_model.nv)).copy()

        def twist_at(s):
            # Second-order Taylor of the free motion: q(s) = q0 + v0 s + a0 s^2 / 2 on the
            # manifold; its error is O(s^3), so the central difference stays O(h^2).
            q = pin.integrate(pin_model, q0, v0 * s + 0.5 * a0 * s * s)
            pin.computeJointJacobians(pin_model, data, q)
            pin.updateFramePlacements(pin_model, data)
            J = pin.getFrameJacobian(pin_model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            return J @ (v0 + a0 * s)

        fd = (twist_at(h) - twist_at(-h)) / (2 * h)
        np.testing.assert_allclose(ff.mu(), fd, rtol=0, atol=1e-6 * max(1.0, np.abs(fd).max()))


def test_ee_acceleration_is_affine_in_tau_with_eq12_gain(ff, states, rng):
    """x_e'' = J* H*^-1 tau + mu (eq. 12 with F_e = 0), for any momentum."""
    for st in states:
        ff.update(st)
        tau = 10.0 * rng.normal(size=N)
        expected = ff.J_star @ ff.H_star_inv(tau) + ff.mu()
        got = ff.ee_acceleration(tau)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-8 * max(1.0, np.abs(got).max()))


def test_derived_terms_do_not_disturb_the_cached_state(ff, states):
    # mu() and ee_acceleration() reuse model.data; the cached eq. 1-3 terms must survive.
    st = states[0]
    ff.update(st)
    before = {k: np.copy(getattr(ff, k)) for k in ("J_star", "H_star", "ee_pos_m", "ee_rot", "ee_twist", "v", "q")}
    ff.mu()
    ff.ee_acceleration(np.ones(N))
    ff.momentum()
    for k, val in before.items():
        np.testing.assert_array_equal(getattr(ff, k), val, err_msg=k)


# ------------------------------------------------------------- conventions
def test_servicer_state_round_trips_to_pinocchio(ff, states):
    for st in states:
        ff.set_state(st)
        x, y, z, w = ff.q[3:7]
        assert np.allclose([w, x, y, z], st.base_quat_wxyz, atol=1e-15)
        rot = pin.Quaternion(*st.base_quat_wxyz).matrix()
        np.testing.assert_allclose(rot @ ff.v[:3], st.base_lin_vel_mps, atol=1e-14)
        np.testing.assert_allclose(rot @ ff.v[3:6], st.base_ang_vel_radps, atol=1e-14)
        np.testing.assert_array_equal(ff.q[7:], st.q_rad)
        np.testing.assert_array_equal(ff.v[6:], st.qd_radps)
        np.testing.assert_array_equal(ff.q[:3], st.base_pos_m)


def test_reference_plant_base_state_conversion(rng, rigid_mj):
    """The plant's MuJoCo -> ServicerState conversion, fed to the model, gives MuJoCo's
    own tool twist: any frame slip in base_state shows up as a wrong twist."""
    plant = ReferencePlant(SatelliteParams(), MountPose(), JointParams(), np.zeros(N))
    ff = FreeFloatingModel(pinocchio_servicer(SatelliteParams(), MountPose()))
    m, d = plant.model, plant.data
    for _ in range(5):
        st = random_state(rng, m)
        d.qpos[:] = np.concatenate([st.base_pos_m, st.base_quat_wxyz, st.q_rad])
        d.qvel[:] = rng.normal(size=m.nv)
        mujoco.mj_forward(m, d)
        got = plant.base_state(plant.sense(), 0.0)
        ff.update(got)
        np.testing.assert_allclose(ff.ee_twist, mj_tool_twist(m, d), rtol=0, atol=1e-12)
        # world-frame angular velocity: MuJoCo's body-axes value rotated by the attitude
        np.testing.assert_allclose(got.base_ang_vel_radps, d.xmat[1].reshape(3, 3) @ d.qvel[3:6], atol=1e-14)
        np.testing.assert_allclose(got.base_lin_vel_mps, d.qvel[:3], atol=0)
