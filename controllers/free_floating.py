"""The free-floating dynamics of the servicer (paper eq. 1-4, 9, 10, 12), once.

A thin wrapper over a Pinocchio model whose root is a free-flyer joint at the satellite
centre of mass (built by ``facility.models.pinocchio_servicer`` from ``lwr.xml``).

Conventions (the boundary every caller meets):
    * Base pose: position of the satellite COM in the inertial frame [m] and attitude
      quaternion **wxyz** (satellite frame -> inertial).
    * Base twist (``ServicerState``): linear velocity of the satellite COM and angular
      velocity, **both in the inertial frame** [m/s, rad/s].
    * Inside, Pinocchio's free-flyer convention is used: v_b = [v_local, w_local], i.e.
      the satellite twist in the satellite frame. eq. 1's H_b, H_bm, c_b, J_b are
      therefore expressed in those local coordinates; J*, H*, C* (eq. 2-3) do not
      depend on that choice.
    * End-effector twist x_e' = [v_tool (inertial), w_tool (inertial)]: the velocity of
      the tool point and the angular velocity, both in inertial axes (Pinocchio's
      LOCAL_WORLD_ALIGNED), so J_b, J_m, J* map onto that.
    * Momentum: about the system centre of mass, inertial axes [N s, N m s].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg import cho_solve

from controllers.kernels import load_servicer_state, reduce_free_floating

__all__ = ["ServicerState", "FreeFloatingModel"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass
class ServicerState:
    """What the flight software knows about the servicer at one instant.

    Attributes:
        base_pos_m: satellite COM position, inertial frame [m] (3,).
        base_quat_wxyz: satellite attitude, satellite -> inertial, wxyz (4,).
        base_lin_vel_mps: satellite COM velocity, inertial frame [m/s] (3,).
        base_ang_vel_radps: satellite angular velocity, inertial frame [rad/s] (3,).
        q_rad: LWR link-side joint positions [rad] (7,).
        qd_radps: LWR link-side joint velocities [rad/s] (7,).
    """

    base_pos_m: np.ndarray
    base_quat_wxyz: np.ndarray
    base_lin_vel_mps: np.ndarray
    base_ang_vel_radps: np.ndarray
    q_rad: np.ndarray
    qd_radps: np.ndarray


def quat_wxyz_to_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion given as wxyz."""
    w, x, y, z = quat_wxyz
    return pin.Quaternion(w, x, y, z).normalized().matrix()


class FreeFloatingModel:
    """Free-floating servicer dynamics at one state: call ``update`` then read attributes.

    After ``update(state)`` these hold (n = 7 joints):
        H_b (6x6), H_bm (6xn), H_m (nxn), c_b (6), c_m (n): eq. 1, local base coordinates.
        J_b (6x6), J_m (6xn): end-effector Jacobians of eq. 1 (x_e' = J_b v_b + J_m qd).
        J_star (6xn): generalized Jacobian, eq. 3.
        H_star (nxn), C_star (n): generalized inertia and bias, eq. 2.
        ee_pos_m (3), ee_rot (3x3): tool pose in the inertial frame.
        ee_twist (6): x_e' (inertial axes).
        v (n+6): Pinocchio generalized velocity [v_local, w_local, qd].
    Derived quantities (``Lambda``, ``J_bar``, ``Lambda_b``, ``mu``, ``momentum``) are
    computed on demand from the cached factorizations.
    """

    def __init__(self, model: pin.Model, ee_frame: str = "tool") -> None:
        if not model.existFrame(ee_frame):
            raise ValueError(f"{ee_frame=} is not a frame of the Pinocchio model")
        self.model = model
        self.data = model.createData()
        self.ee_frame_id = model.getFrameId(ee_frame)
        self.n = model.nv - 6
        self.q = pin.neutral(model)
        self.v = np.zeros(model.nv)
        self._zeros_nv = np.zeros(model.nv)
        nv, n = model.nv, self.n
        self.M = np.zeros((nv, nv))
        self.X = np.zeros((6, n))
        self.J_star = np.zeros((6, n))
        self.H_star = np.zeros((n, n))
        self.C_star = np.zeros(n)
        self.L_b = np.zeros((6, 6))  # Cholesky factor of H_b
        self.L_s = np.zeros((n, n))  # Cholesky factor of H*
        self.ee_pos_m = np.zeros(3)
        self.ee_rot = np.eye(3)
        self.ee_twist = np.zeros(6)
        self.base_rot = np.eye(3)  # satellite -> inertial, from the last set_state

    # ------------------------------------------------------------------ state in
    def set_state(self, state: ServicerState) -> None:
        """Load a state (inertial-frame base twist) into Pinocchio coordinates."""
        load_servicer_state(state.base_pos_m, state.base_quat_wxyz, state.base_lin_vel_mps,
                            state.base_ang_vel_radps, state.q_rad, state.qd_radps, self.q, self.v,
                            self.base_rot)

    def update(self, state: ServicerState) -> "FreeFloatingModel":
        """Compute eq. 1-3 quantities at ``state``; returns self."""
        self.set_state(state)
        model, data = self.model, self.data
        pin.computeAllTerms(model, data, self.q, self.v)
        oMf = pin.updateFramePlacement(model, data, self.ee_frame_id)
        J = pin.getFrameJacobian(model, data, self.ee_frame_id, _LWA)
        self.J = J
        reduce_free_floating(data.M, data.nle, J, self.M, self.X, self.J_star, self.H_star,
                             self.C_star, self.L_b, self.L_s)
        self.ee_pos_m[:] = oMf.translation
        self.ee_rot[:] = oMf.rotation
        np.dot(J, self.v, out=self.ee_twist)
        self._Lambda = None
        return self

    # eq. 1 blocks, as views of the full mass matrix and bias vector (local base coordinates)
    @property
    def H_b(self) -> np.ndarray:
        return self.M[:6, :6]

    @property
    def H_bm(self) -> np.ndarray:
        return self.M[:6, 6:]

    @property
    def H_m(self) -> np.ndarray:
        return self.M[6:, 6:]

    @property
    def c_b(self) -> np.ndarray:
        return self.data.nle[:6]

    @property
    def c_m(self) -> np.ndarray:
        return self.data.nle[6:]

    @property
    def J_b(self) -> np.ndarray:
        return self.J[:, :6]

    @property
    def J_m(self) -> np.ndarray:
        return self.J[:, 6:]

    # ------------------------------------------------------------- derived terms
    def H_star_inv(self, rhs: np.ndarray) -> np.ndarray:
        """H*^-1 rhs through the cached Cholesky factor."""
        return cho_solve((self.L_s, True), rhs)

    @property
    def Lambda(self) -> np.ndarray:
        """Operational-space inertia, eq. 10: (J* H*^-1 J*^T)^-1 (6x6)."""
        if self._Lambda is None:
            lam_inv = self.J_star @ self.H_star_inv(self.J_star.T)
            self._Lambda = np.linalg.inv(lam_inv)
            self._Lambda = 0.5 * (self._Lambda + self._Lambda.T)
        return self._Lambda

    @property
    def J_bar(self) -> np.ndarray:
        """Dynamically consistent generalized inverse, eq. 9: H*^-1 J*^T Lambda (nx6)."""
        return self.H_star_inv(self.J_star.T) @ self.Lambda

    @property
    def Lambda_b(self) -> np.ndarray:
        """Base contribution of eq. 12: (J_b H_b^-1 J_b^T)^-1 (6x6).

        With it, Lambda^-1 + Lambda_b^-1 = J M^-1 J^T, the whole system's end-effector
        mobility (block inverse of eq. 1's mass matrix).
        """
        return np.linalg.inv(self.J_b @ cho_solve((self.L_b, True), self.J_b.T))

    def null_space_projector_T(self) -> np.ndarray:
        """(I - J*^T J_bar^T), the torque null-space projector of eq. 8 (nxn)."""
        return np.eye(self.n) - self.J_star.T @ self.J_bar.T

    def mu(self) -> np.ndarray:
        """eq. 12's mu: end-effector acceleration with tau = 0 and F_e = 0 (6,).

        Computed as the classical acceleration [p_tool'' ; w'] (inertial axes) of the
        free-floating system's forward dynamics with zero joint torque.
        """
        model, data = self.model, self.data
        a0 = pin.aba(model, data, self.q, self.v, self._zeros_nv)
        pin.forwardKinematics(model, data, self.q, self.v, a0)
        acc = pin.getFrameClassicalAcceleration(model, data, self.ee_frame_id, _LWA)
        return acc.vector.copy()

    def drift_acceleration(self) -> np.ndarray:
        """J' v: the tool's classical acceleration at zero generalized acceleration (6,)."""
        pin.forwardKinematics(self.model, self.data, self.q, self.v, self._zeros_nv)
        return pin.getFrameClassicalAcceleration(self.model, self.data, self.ee_frame_id, _LWA).vector

    def ee_acceleration(self, tau: np.ndarray) -> np.ndarray:
        """End-effector classical acceleration for joint torques ``tau`` (forward dynamics)."""
        model, data = self.model, self.data
        full = np.concatenate([np.zeros(6), tau])
        a = pin.aba(model, data, self.q, self.v, full)
        pin.forwardKinematics(model, data, self.q, self.v, a)
        return pin.getFrameClassicalAcceleration(model, data, self.ee_frame_id, _LWA).vector.copy()

    def momentum(self) -> np.ndarray:
        """System linear and angular momentum about the system COM, inertial axes (6,)."""
        h = pin.computeCentroidalMomentum(self.model, self.data, self.q, self.v)
        return np.concatenate([h.linear, h.angular])
