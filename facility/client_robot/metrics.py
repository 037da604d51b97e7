"""summary.json on the facility with a client: ``contact`` and the client's emulation error.

Both from facility.client.metrics (one set of metric functions for both plants):
``contact`` is ``contact_metrics`` on the facility's columns (the virtual client's twist,
the wrist sensor's true contact wrench and contact flag); its ``contact_force_sum_Ns`` is
the sum of the client flange sensor's compensated force (inertial axes) x dt, what the
virtual client was given. ``lag_rows`` is 0: row k's contact flag, the flange reading that
drives the virtual client and the virtual client's state recorded in row k all include the
lab step that ended at t_k (the virtual client is advanced in the plant's base_state, before
the row is recorded). The client's emulation error (``emulation.max_client_position_error_m``,
``max_client_orientation_error_deg``, ``rms_*``) is ``emulation_client_metrics``.
"""

from __future__ import annotations

__all__ = ["client_summary"]


def client_summary(trace: dict, client_side, out: dict) -> None:
    """Add ``contact`` and the client's emulation figures to the facility's summary ``out`` (in place)."""
    from facility.client.metrics import contact_metrics, emulation_client_metrics

    out["contact"] = contact_metrics(trace, client_side, client_side.gripper, lag_rows=0)
    out["emulation"].update(emulation_client_metrics(trace))
