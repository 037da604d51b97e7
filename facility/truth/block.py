"""The summary's ``truth`` block: a facility run held against its orbit truth (docs/truth.md).

From the two finished run folders (the facility run and ``RUN/truth``):

* ``quantities``: for each figure the facility scenario's acceptance reads (servicer base
  displacement and rotation, tracking error; with a client first contact, impulse, the
  client's velocity and angular velocity after the contact, capture time, total momentum
  drift; with a bumper the restitution) ``facility``, ``truth`` and ``difference``
  (facility minus truth; for a vector also ``difference_norm``), from the two summaries;
* ``compare``: what ``facility compare RUN/truth RUN`` computes (facility.compare), one
  line per group (its norm row, or its one channel), the overall ``passed``;
* ``energy``: the virtual systems' kinetic energy (the servicer, satellite and arm, through
  Pinocchio from the trace's base twist and joint rates; plus the client's, from its
  columns) in both runs at the last instant both traces hold, and facility minus truth:
  the energy the emulation created (issue 13's ``emulation_energy_J``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["QUANTITIES", "quantities", "compare_block", "kinetic_energy_at", "energy_block"]

# (name in the block, path in summary.json, needs a client); the facility scenario's acceptance
# figures (docs/contact.md, the facility vs orbit table; docs/passivity.md for the restitution).
QUANTITIES: tuple[tuple[str, tuple[str, ...], bool], ...] = (
    ("base_max_displacement_m", ("base", "max_displacement_m"), False),
    ("base_max_rotation_deg", ("base", "max_rotation_deg"), False),
    ("tracking_max_position_error_m", ("tracking", "max_position_error_m"), False),
    ("tracking_max_orientation_error_deg", ("tracking", "max_orientation_error_deg"), False),
    ("tracking_steady_position_error_m", ("tracking", "steady_position_error_m"), False),
    ("tracking_steady_orientation_error_deg", ("tracking", "steady_orientation_error_deg"), False),
    ("first_contact_t_s", ("contact", "first_contact_t_s"), True),
    ("impulse_Ns", ("contact", "impulse_Ns"), True),
    ("client_linvel_after_mps", ("contact", "client_linvel_after_mps"), True),
    ("client_angvel_after_radps", ("contact", "client_angvel_after_radps"), True),
    ("capture_t_s", ("contact", "capture_t_s"), True),
    ("total_momentum_max_linear_drift_Ns", ("momentum", "total", "max_linear_drift_Ns"), True),
    ("total_momentum_max_angular_drift_Nms", ("momentum", "total", "max_angular_drift_Nms"), True),
    ("restitution", ("energy", "restitution"), True),
)


def _get(summary: dict, path: tuple[str, ...]):
    node = summary
    for key in path:
        if not isinstance(node, dict):
            return None
        node = node.get(key)
    return node


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _difference(f, t) -> dict:
    """{facility, truth, difference[, difference_norm]}; the difference null unless both are numbers."""
    out = {"facility": f, "truth": t, "difference": None}
    if _number(f) and _number(t):
        out["difference"] = float(f - t)
    elif isinstance(f, (list, tuple)) and isinstance(t, (list, tuple)) and len(f) == len(t) and f \
            and all(_number(a) for a in f) and all(_number(b) for b in t):
        d = [float(a - b) for a, b in zip(f, t)]
        out.update(difference=d, difference_norm=float(np.linalg.norm(d)))
    return out


def quantities(facility_summary: dict, truth_summary: dict, with_client: bool) -> dict:
    """The acceptance figures of both runs and facility minus truth (module docstring)."""
    out = {}
    for name, path, needs_client in QUANTITIES:
        if needs_client and not with_client:
            continue
        f, t = _get(facility_summary, path), _get(truth_summary, path)
        if name == "restitution" and f is None and t is None:
            continue  # no bumper
        out[name] = _difference(f, t)
    return out


def compare_block(comparison) -> dict:
    """``facility compare RUN/truth RUN`` (a facility.compare.Comparison) as one entry per group."""
    from facility.compare import NORM

    groups: dict[str, dict] = {}
    for r in comparison.rows:
        if r.channel == NORM or r.group not in groups:  # a group's norm row wins over its first channel
            groups[r.group] = {"channel": r.channel, "max_abs": _finite(r.max_abs), "rms": _finite(r.rms),
                               "tolerance": r.tolerance, "unit": r.unit, "passed": r.passed}
    return {"passed": comparison.passed, "t_start_s": comparison.t_start_s, "t_end_s": comparison.t_end_s,
            "samples": comparison.samples,
            "failures": [r.channel if r.channel != NORM else f"{r.group} norm" for r in comparison.failures],
            "not_compared": [n.group for n in comparison.not_compared], "groups": groups}


def _finite(x: float):
    return float(x) if math.isfinite(x) else None


def _row(trace: dict, t_s: float) -> int:
    """Index of the last row at or before ``t_s``."""
    return max(0, int(np.searchsorted(trace["t_s"], t_s + 1e-9)) - 1)


def kinetic_energy_at(trace: dict, k: int, model, client=None) -> dict:
    """Kinetic energy of the virtual systems at row ``k`` [J]: {servicer_J, client_J, total_J}.

    The servicer's (satellite and arm; paper eq. 1's H(q) with the base twist) through
    Pinocchio's ``computeKineticEnergy`` on the recorded base pose, twist and joint rates
    (inertial axes, as the trace holds them); the client's m |v|^2 / 2 + w_b^T I w_b / 2 from
    its columns (facility.passivity.energy.client_kinetic_energy_J). ``client`` is the
    scenario's ClientCfg or None.
    """
    import pinocchio as pin

    from controllers.free_floating import ServicerState

    def c(prefix, axes):
        return np.array([trace[f"{prefix}{a}"][k] for a in axes], float)

    state = ServicerState(c("base_pos_", "xyz"), c("base_quat_", "wxyz"), c("base_linvel_", "xyz"),
                          c("base_angvel_", "xyz"), c("q_", range(1, 8)), c("qd_", range(1, 8)))
    model.set_state(state)
    servicer = float(pin.computeKineticEnergy(model.model, model.data, model.q, model.v))
    out = {"servicer_J": servicer, "client_J": None, "total_J": servicer}
    if client is not None and "client_linvel_x" in trace:
        from facility.passivity.energy import client_kinetic_energy_J

        row = {key: trace[key][k:k + 1] for key in trace if key.startswith("client_")}
        ke = float(client_kinetic_energy_J(row, client.mass_kg, client.inertia_kgm2)[0])
        out.update(client_J=ke, total_J=servicer + ke)
    return out


def energy_block(facility_trace: dict, truth_trace: dict, model, client=None) -> dict:
    """Kinetic energy of both runs' virtual systems at the last instant both traces hold, and
    facility minus truth (``difference_J``: the energy the emulation created, issue 13)."""
    t_end = float(min(facility_trace["t_s"][-1], truth_trace["t_s"][-1]))
    fac = kinetic_energy_at(facility_trace, _row(facility_trace, t_end), model, client)
    tru = kinetic_energy_at(truth_trace, _row(truth_trace, t_end), model, client)
    out = {"t_s": t_end, "facility": fac, "truth": tru, "difference_J": fac["total_J"] - tru["total_J"],
           "servicer_difference_J": fac["servicer_J"] - tru["servicer_J"], "client_difference_J": None}
    if fac["client_J"] is not None and tru["client_J"] is not None:
        out["client_difference_J"] = fac["client_J"] - tru["client_J"]
    return out
