"""summary.json on the facility with a client: ``contact`` and the client's emulation error.

``contact`` is facility.client.metrics.contact_metrics on the facility's columns (the
virtual client's twist, the wrist sensor's true contact wrench and contact flag); its
``contact_force_sum_Ns`` is the sum of the client flange sensor's compensated force
(inertial axes) x dt, what the virtual client was given. The client's emulation error
(``emulation.max_client_position_error_m``, ``max_client_orientation_error_deg``) compares
the virtual client (client_pos_*, client_quat_*) with the client pose implied by where
the client KUKA put the mockup (lab_client_pos_*, lab_client_quat_*), as the servicer's
compares base_* with lab_base_*.
"""

from __future__ import annotations

import numpy as np

__all__ = ["client_summary", "client_emulation_metrics"]


def _cols(trace: dict, prefix: str, axes: str) -> np.ndarray:
    return np.column_stack([trace[f"{prefix}_{a}"] for a in axes])


def client_emulation_metrics(trace: dict) -> dict:
    """Max and RMS distance [m] and angle [deg] between the virtual and the lab-rendered client."""
    from facility.summary import quat_angle_deg

    if len(trace["t_s"]) == 0:
        return {"max_client_position_error_m": None, "max_client_orientation_error_deg": None}
    dp = np.linalg.norm(_cols(trace, "lab_client_pos", "xyz") - _cols(trace, "client_pos", "xyz"), axis=1)
    da = quat_angle_deg(_cols(trace, "lab_client_quat", "wxyz"), _cols(trace, "client_quat", "wxyz"))
    return {"max_client_position_error_m": float(dp.max()), "rms_client_position_error_m": float(np.sqrt(np.mean(dp ** 2))),
            "max_client_orientation_error_deg": float(da.max()),
            "rms_client_orientation_error_deg": float(np.sqrt(np.mean(da ** 2)))}


def client_summary(trace: dict, client_side, out: dict) -> None:
    """Add ``contact`` and the client's emulation figures to the facility's summary ``out`` (in place)."""
    from facility.client.metrics import contact_metrics

    out["contact"] = contact_metrics(trace, client_side, client_side.gripper)
    out["emulation"].update(client_emulation_metrics(trace))
