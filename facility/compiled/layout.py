"""The compiled cycle's workspace: one float64 buffer and one int64 table (facility.compiled.kernels)."""

from __future__ import annotations

import numpy as np

from facility.compiled import kernels as K

__all__ = ["Workspace"]


def _sizes(n: int, nv: int, ncol: int, ng: int) -> list[int]:
    """Block sizes in kernels.B_* order (n joints, nv = n + 6, ncol trace columns, ng derived checks)."""
    return [n, n, n, n, n, n, n,          # q, qd, theta, thetad, tau_s, tau_s', K_m
            3, 4, 3, 3, 9,                 # base pos, quat wxyz, lin, ang, MuJoCo's rotation (9)
            nv + 1, nv, 9,                 # Pinocchio q (quaternion: nv + 1), v, base rotation
            nv * nv, 6 * n, 6 * n, n * n, n, 36, n * n,  # M, X, J*, H*, C*, L_b, L_s
            3, 9, 6, 6, n,                 # ee pos, ee rot, ee twist, pose error, tau
            6, 6, n, 6, n, 2, n, n,        # kp, kd, D_n, M^-1, torque limit, (k_t, d_t), tau_m, last tau
            ncol, ncol, ng, ng, 4]         # supervisor: lo, hi, group limits, group gains, info


class Workspace:
    """``ws`` and ``ix`` for one run, with numpy views of its blocks by name.

    Args:
        n: joints; ncol: trace columns; ng: the supervisor's derived checks; groups (ng, 4).
    """

    def __init__(self, n: int, ncol: int, groups: np.ndarray) -> None:
        ng = int(groups.shape[0])
        sizes = _sizes(n, n + 6, ncol, ng)
        offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.ws = np.zeros(int(offsets[-1]))
        self.ix = np.zeros(K.I_BLOCKS + len(sizes) + 4 * ng, dtype=np.int64)
        self.ix[K.I_BLOCKS:K.I_BLOCKS + len(sizes)] = offsets[:-1]
        og = K.I_BLOCKS + len(sizes)
        self.ix[K.I_GROUPS] = og
        self.ix[og:] = np.asarray(groups, dtype=np.int64).ravel()
        self.ix[K.I_NCOL], self.ix[K.I_NG] = ncol, ng
        self._offsets, self._sizes = offsets, sizes

    def block(self, b: int) -> np.ndarray:
        """The numpy view of block ``b`` (kernels.B_*), 1-D."""
        o = int(self._offsets[b])
        return self.ws[o:o + self._sizes[b]]
