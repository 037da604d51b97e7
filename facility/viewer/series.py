"""The time series the viewer plots, computed from blocks of trace rows (vectorised)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from facility.summary import quat_angle_deg

__all__ = ["Series", "series_for", "contact_series_for", "euler321_from_quat_wxyz"]

_XYZ = ("x", "y", "z")
_WXYZ = ("w", "x", "y", "z")


@dataclass(frozen=True)
class Series:
    """One plot: an entity of Scalars with one line per name.

    Attributes:
        entity: rerun entity path, unit last ("plots/tracking/err_pos_mm").
        title: the plot's title in the default blueprint.
        names: line names, one per column of ``compute``'s result.
        compute: trace rows (n, ncols) -> values (n, len(names)).
    """

    entity: str
    title: str
    names: tuple[str, ...]
    compute: Callable[[np.ndarray], np.ndarray]
    aggregation: str | None = None  # rerun's zoomed-out aggregation; None: the viewer's default (average)


def euler321_from_quat_wxyz(quat_wxyz: np.ndarray) -> np.ndarray:
    """Euler 3-2-1 angles (psi about z, theta about y, phi about x) [rad] of unit quaternions.

    Inverse of ``controllers.trajectory.euler321_to_matrix``: R = Rz(psi) Ry(theta) Rx(phi).
    ``quat_wxyz`` is (n, 4); returns (n, 3) as (psi, theta, phi).
    """
    w, x, y, z = quat_wxyz.T
    psi = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    theta = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    phi = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    return np.column_stack([psi, theta, phi])


def series_for(columns: list[str]) -> list[Series]:
    """The plots a trace with these columns supports (emulation error on the facility only)."""
    ix = {c: i for i, c in enumerate(columns)}

    def cols(*names: str) -> np.ndarray:
        return np.array([ix[n] for n in names])

    err_pos, err_ori = cols(*(f"err_pos_{a}" for a in _XYZ)), cols(*(f"err_ori_{a}" for a in _XYZ))
    base_pos, base_quat = cols(*(f"base_pos_{a}" for a in _XYZ)), cols(*(f"base_quat_{a}" for a in _WXYZ))
    tau = cols(*(f"tau_cmd_{i}" for i in range(1, 8)))
    out = [
        Series("plots/tracking/err_pos_mm", "Tracking error, position [mm]", _XYZ,
               lambda r: r[:, err_pos] * 1e3),
        Series("plots/tracking/err_ori_deg", "Tracking error, orientation (eq. 5) [deg]", _XYZ,
               lambda r: np.rad2deg(r[:, err_ori])),
        Series("plots/base/pos_mm", "Satellite base position [mm]", _XYZ,
               lambda r: r[:, base_pos] * 1e3),
        Series("plots/base/euler321_deg", "Satellite base attitude, Euler 3-2-1 [deg]",
               ("psi (z)", "theta (y)", "phi (x)"),
               lambda r: np.rad2deg(euler321_from_quat_wxyz(r[:, base_quat]))),
        Series("plots/joints/tau_cmd_Nm", "Commanded joint torques [N m]",
               tuple(f"tau_{i}" for i in range(1, 8)), lambda r: r[:, tau]),
    ]
    if "lab_base_pos_x" in ix:
        lab_pos, lab_quat = cols(*(f"lab_base_pos_{a}" for a in _XYZ)), cols(*(f"lab_base_quat_{a}" for a in _WXYZ))
        out += [
            Series("plots/emulation/base_pos_err_mm", "Emulation error, base position [mm]", ("|lab - virtual|",),
                   lambda r: np.linalg.norm(r[:, lab_pos] - r[:, base_pos], axis=1, keepdims=True) * 1e3),
            Series("plots/emulation/base_ori_err_deg", "Emulation error, base attitude [deg]", ("angle",),
                   lambda r: quat_angle_deg(r[:, lab_quat], r[:, base_quat])[:, None]),
        ]
    return out + contact_series_for(columns)


_W_F, _W_T = ("fx", "fy", "fz"), ("tx", "ty", "tz")
# F/T sensors and truth the trace may carry: column stem -> title
_WRENCHES = (
    ("ft_wrist", "Wrist F/T, raw reading (sensor frame)"),
    ("ft_comp", "Wrist F/T, tool compensated (sensor frame)"),
    ("contact", "Contact wrench on the tool, truth (tool frame)"),
    ("ft_client", "Client flange F/T, raw reading (sensor frame)"),
    ("ft_client_comp", "Client flange F/T, mockup compensated (sensor frame)"),
    ("contact_client", "Contact wrench on the client mockup, truth (sensor frame)"),
)


def contact_series_for(columns: list[str]) -> list[Series]:
    """The contact plots: one force and one torque panel per F/T sensor (and the truth),
    the contact and gripper state as 0/1 steps, the client's twist; none without them."""
    ix = {c: i for i, c in enumerate(columns)}

    def cols(*names: str) -> np.ndarray:
        return np.array([ix[n] for n in names])

    out: list[Series] = []
    for stem, title in _WRENCHES:
        if f"{stem}_fx" not in ix:
            continue
        f, t = cols(*(f"{stem}_{a}" for a in _W_F)), cols(*(f"{stem}_{a}" for a in _W_T))
        out += [Series(f"plots/ft/{stem}/force_N", f"{title}: force [N]", _W_F, lambda r, f=f: r[:, f]),
                Series(f"plots/ft/{stem}/torque_Nm", f"{title}: torque [N m]", _W_T, lambda r, t=t: r[:, t])]
    flags = tuple(n for n in ("in_contact", "gripper_closed") if n in ix)
    if flags:
        idx = cols(*flags)
        # MinMax: a chattering contact shows as a 0-1 band when zoomed out, not as an average of 0.5.
        out.append(Series("plots/contact/state", "Contact and gripper state [0/1]", flags, lambda r: r[:, idx],
                          aggregation="MinMax"))
    if "lab_client_pos_x" in ix:  # the client's emulation error, as the servicer base's (series_for)
        cp, cq = cols(*(f"client_pos_{a}" for a in _XYZ)), cols(*(f"client_quat_{a}" for a in _WXYZ))
        lp, lq = cols(*(f"lab_client_pos_{a}" for a in _XYZ)), cols(*(f"lab_client_quat_{a}" for a in _WXYZ))
        out += [Series("plots/client/emulation_pos_err_mm", "Client emulation error, position [mm]", ("|lab - virtual|",),
                       lambda r: np.linalg.norm(r[:, lp] - r[:, cp], axis=1, keepdims=True) * 1e3),
                Series("plots/client/emulation_ori_err_deg", "Client emulation error, attitude [deg]", ("angle",),
                       lambda r: quat_angle_deg(r[:, lq], r[:, cq])[:, None])]
    if "client_linvel_x" in ix:
        v, w = cols(*(f"client_linvel_{a}" for a in _XYZ)), cols(*(f"client_angvel_{a}" for a in _XYZ))
        out += [Series("plots/client/linvel_mmps", "Client velocity, inertial [mm/s]", _XYZ,
                       lambda r: r[:, v] * 1e3),
                Series("plots/client/angvel_degps", "Client angular velocity, inertial [deg/s]", _XYZ,
                       lambda r: np.rad2deg(r[:, w]))]
    return out
