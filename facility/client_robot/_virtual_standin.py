"""TEMPORARY stand-in for facility.client.virtual (the admittance engineer's), same API; replaced at the merge."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numba import njit


@njit(cache=True)
def wrench_to_com_into(ft_comp_sensor, R_i_s, r_i, out):
    for i in range(3):
        out[i] = R_i_s[i, 0] * ft_comp_sensor[0] + R_i_s[i, 1] * ft_comp_sensor[1] + R_i_s[i, 2] * ft_comp_sensor[2]
        out[3 + i] = R_i_s[i, 0] * ft_comp_sensor[3] + R_i_s[i, 1] * ft_comp_sensor[4] + R_i_s[i, 2] * ft_comp_sensor[5]
    out[3] += r_i[1] * out[2] - r_i[2] * out[1]
    out[4] += r_i[2] * out[0] - r_i[0] * out[2]
    out[5] += r_i[0] * out[1] - r_i[1] * out[0]


class VirtualClient:
    def __init__(self, params, dt_s: float) -> None:
        self.mass_kg = float(params.mass_kg)
        self.I_b = np.asarray(params.inertia_kgm2, float)
        self.dt_s = dt_s
        self.pos_m = np.zeros(3)
        self.quat_wxyz = np.array([1.0, 0, 0, 0])
        self.R = np.eye(3)
        self.linvel_mps = np.zeros(3)
        self.angvel_radps = np.zeros(3)
        self._L = np.zeros(3)

    def reset(self, pos_m, quat_wxyz, linvel_mps, angvel_radps) -> None:
        self.pos_m[:] = pos_m
        q = np.asarray(quat_wxyz, float)
        self.quat_wxyz[:] = q / np.linalg.norm(q)
        self.R[:] = pin.Quaternion(*self.quat_wxyz).matrix()
        self.linvel_mps[:] = linvel_mps
        self.angvel_radps[:] = angvel_radps
        self._L[:] = self.R @ (self.I_b * (self.R.T @ self.angvel_radps))

    def step(self, wrench_com_i) -> None:
        dt = self.dt_s
        self.linvel_mps += wrench_com_i[:3] / self.mass_kg * dt
        self.pos_m += self.linvel_mps * dt
        self._L += wrench_com_i[3:] * dt
        w = self.R @ ((self.R.T @ self._L) / self.I_b)
        self.R[:] = pin.exp3(w * dt) @ self.R
        # one correction with the new attitude (midpoint-like)
        w = self.R @ ((self.R.T @ self._L) / self.I_b)
        self.angvel_radps[:] = w
        qq = pin.Quaternion(self.R)
        self.quat_wxyz[:] = (qq.w, qq.x, qq.y, qq.z)

    def momentum(self) -> np.ndarray:
        return np.concatenate([self.mass_kg * self.linvel_mps, self._L])

    def kinetic_energy_J(self) -> float:
        wb = self.R.T @ self.angvel_radps
        return 0.5 * self.mass_kg * self.linvel_mps @ self.linvel_mps + 0.5 * wb @ (self.I_b * wb)
