"""The compiled cycle's workspace: one float64 buffer and one int64 table (facility.compiled.kernels)."""

from __future__ import annotations

import numpy as np

from facility.compiled import kernels as K
from facility.kuka_ik.kernels import P_SIZE

__all__ = ["Workspace", "pack_trajectory", "facility_sizes"]


def pack_trajectory(traj) -> np.ndarray:
    """A controllers.trajectory.MinimumJerkTrajectory's arrays in kernels.sample_into's layout."""
    t = np.asarray(traj._t, float)
    parts = [np.array([len(t), len(traj._pos)], float), t]
    parts += [np.asarray(p, float).ravel() for p in traj._pos]
    parts += [np.asarray(r, float).ravel() for r in traj._rot]
    parts += [np.asarray(x, float).ravel() for x in traj._dp]
    parts += [np.asarray(x, float).ravel() for x in traj._axis]
    return np.concatenate(parts)


def _sizes(n: int, nv: int, ncol: int, ng: int) -> list[int]:
    """Block sizes in kernels.B_* order (n joints, nv = n + 6, ncol trace columns, ng derived checks)."""
    return [n, n, n, n, n, n, n,          # q, qd, theta, thetad, tau_s, tau_s', K_m
            3, 4, 3, 3, 9,                 # base pos, quat wxyz, lin, ang, MuJoCo's rotation (9)
            nv + 1, nv, 9,                 # Pinocchio q (quaternion: nv + 1), v, base rotation
            nv * nv, 6 * n, 6 * n, n * n, n, 36, n * n,  # M, X, J*, H*, C*, L_b, L_s
            3, 9, 6, 6, n,                 # ee pos, ee rot, ee twist, pose error, tau
            6, 6, n, 6, n, 2, n, n,        # kp, kd, D_n, M^-1, torque limit, (k_t, d_t), tau_m, last tau
            ncol, ncol, ng, ng, 4,         # supervisor: lo, hi, group limits, group gains, info
            3, 9, 6, 6]                    # the reference: pos, rot, twist, accel


def facility_sizes(queue_cap: int) -> list[int]:
    """The facility cycle's extra blocks (facility.compiled.facility_kernels.F_* order; the Stribeck
    friction's arrays live in its own table, facility.compiled.friction_kernels.FrictionTable)."""
    n = 7
    return [6, 6, 6, 3, 3, 9, n,               # KUKA q, qd, q_cmd, flange, lab base pos, rot, tau_d
            6, 6, 4, 6, 3, 3, n + 7, 6,        # integrator: v_b, v_b prev, quat prev, h, com_b, com_i, q_pin, scalars
            9, 3, 9, 3,                        # the pose chain's T_inertial_lab and T_mount^-1
            6, 6, 6, 6, 6, 6, 6,               # KUKA servo: kp, kd, ki, integral, limit, tau, bias
            6 * queue_cap, 6, 6, 6, 6, 6, 6, 6,  # command interface: queue, prev, last, delta, ramp, out, vel, pending
            P_SIZE, 6, 6, 4, 1, 9, 3, 9, 3,    # the KUKA IK: P, warm start, last command, stats, period, A, B
            3, 3,                              # gravity: in the lab, in the LWR base frame
            6 * (n + 6), 16, 6, 9, 3]          # the tool frame: J (LWA), oMf, J' v, its placement in its joint (R, p)


class Workspace:
    """``ws`` and ``ix`` for one run, with numpy views of its blocks by name.

    Args:
        n: joints; ncol: trace columns; ng: the supervisor's derived checks; groups (ng, 4);
        extra_sizes: blocks after the reference cycle's (the facility's: facility_sizes).
    """

    def __init__(self, n: int, ncol: int, groups: np.ndarray, extra_sizes: tuple | list = ()) -> None:
        ng = int(groups.shape[0])
        sizes = _sizes(n, n + 6, ncol, ng) + list(extra_sizes)  # extra: the facility's blocks (facility_sizes)
        offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.ws = np.zeros(int(offsets[-1]))
        self.n = n
        og = K.I_BLOCKS + len(sizes)
        self._tables = og + 4 * ng  # the address tables (set_addresses)
        self.ix = np.zeros(self._tables + 5 * n, dtype=np.int64)
        self.ix[K.I_BLOCKS:K.I_BLOCKS + len(sizes)] = offsets[:-1]
        self.ix[K.I_GROUPS] = og
        self.ix[og:og + 4 * ng] = np.asarray(groups, dtype=np.int64).ravel()
        self.ix[K.I_NCOL], self.ix[K.I_NG] = ncol, ng
        self._offsets, self._sizes = offsets, sizes

    def set_addresses(self, slot: int, addresses) -> None:
        """The LWR's n addresses for ix slot ``slot`` (kernels.I_QQ, I_QV, I_ACT, I_TQ, I_TV):
        a slice or an index array (facility.kernels.as_index)."""
        k = (K.I_QQ, K.I_QV, K.I_ACT, K.I_TQ, K.I_TV).index(slot)
        o = self._tables + k * self.n
        if isinstance(addresses, slice):
            addresses = np.arange(addresses.start, addresses.stop, addresses.step or 1)
        addresses = np.asarray(addresses, dtype=np.int64)
        if addresses.shape != (self.n,):
            raise ValueError(f"expected {self.n} addresses, got {addresses.shape}")
        self.ix[o:o + self.n] = addresses
        self.ix[slot] = o

    def block(self, b: int) -> np.ndarray:
        """The numpy view of block ``b`` (kernels.B_*), 1-D."""
        o = int(self._offsets[b])
        return self.ws[o:o + self._sizes[b]]
