"""Port-energy bookkeeping from trace columns, and the summary ``energy`` block (issue 13).

A port is a force F [N] and the velocity v [m/s] (or displacement) of the point it acts
on. Its discrete energy is E(k) = sum_{j<k} F(j)^T v(j) dt (``port_work_from_velocity_J``,
the issue's formula) or, for a force held over each step, the exact work of the held force
sum_{j<k} F(j)^T (p(j+1) - p(j)) (``port_work_J``). On a facility the sum is taken twice:
on the velocity the virtual system commands and on the velocity the robot renders; their
difference is the energy the emulation's loop created (facility.passivity.observer).

The summary ``energy`` block (``truth_energy_block`` for the orbit truth's bounce;
``emulation_energy_J`` compares a facility run with its truth):

* ``port_energy_min_J``: the smallest energy the port has absorbed. In orbit the port is
  the bumper's: E_b(k) = -sum F.(dp) >= 0 (the bumper is passive; its spring's energy plus
  what its damper dissipated). On a facility, the emulation's two-port (``port_energy_J``).
* ``emulation_energy_J``: energy the facility created; null for the truth itself. Here the
  observer's estimate; where the facility run's orbit truth ran beside it (facility/truth,
  ``facility run`` and sweep cases by default) it becomes facility minus truth, the virtual
  systems' kinetic energy at the common end (facility.truth.block.energy_block), and the
  observer's estimate moves to ``observer_emulation_energy_J``.
* ``restitution``: exit over entry normal speed of the client's COM along the bumper normal.
* ``identified_loop_delay_s``: the facility's effective loop delay (facility.passivity.delay_id);
  null in orbit (no loop).
"""

from __future__ import annotations

import numpy as np

from facility.summary import quat_rows_to_matrices

__all__ = ["port_work_J", "port_work_from_velocity_J", "client_kinetic_energy_J", "restitution",
           "truth_energy_block", "emulation_energy_J", "contact_rows", "facility_energy_block",
           "facility_bounce_energy_block"]


def _cols(trace: dict, prefix: str, axes: str = "xyz") -> np.ndarray:
    return np.column_stack([np.asarray(trace[f"{prefix}{a}"], float) for a in axes])


def port_work_J(force_N: np.ndarray, point_m: np.ndarray) -> np.ndarray:
    """Cumulative work of a force held over each step: W[k] = sum_{j<k} F(j).(p(j+1) - p(j)) [J] (n,)."""
    F = np.asarray(force_N, float)
    p = np.asarray(point_m, float)
    dw = np.einsum("ij,ij->i", F[:-1], np.diff(p, axis=0))
    return np.concatenate([[0.0], np.cumsum(dw)])


def port_work_from_velocity_J(force_N: np.ndarray, vel_mps: np.ndarray, dt_s: float) -> np.ndarray:
    """E(k) = sum_{j<k} F(j).v(j) dt [J] (n,), F and v (n, axes)."""
    P = np.einsum("ij,ij->i", np.asarray(force_N, float), np.asarray(vel_mps, float))
    return np.concatenate([[0.0], np.cumsum(P[:-1]) * dt_s])


def client_kinetic_energy_J(trace: dict, mass_kg: float, inertia_kgm2) -> np.ndarray:
    """The client's kinetic energy per row [J]: m |v|^2 / 2 + w_b^T I w_b / 2 (w_b in body axes)."""
    v = _cols(trace, "client_linvel_")
    w = _cols(trace, "client_angvel_")
    R = quat_rows_to_matrices(*(trace[f"client_quat_{a}"] for a in "wxyz"))  # client -> inertial
    w_b = np.einsum("nji,nj->ni", R, w)
    I = np.asarray(inertia_kgm2, float)
    return 0.5 * mass_kg * np.einsum("ij,ij->i", v, v) + 0.5 * np.einsum("ij,ij->i", w_b * I, w_b)


def contact_rows(trace: dict, prefix: str = "bumper_f") -> np.ndarray:
    """Indices of the rows whose bumper force is non-zero."""
    return np.flatnonzero(np.linalg.norm(_cols(trace, prefix), axis=1) > 0.0)


def restitution(trace: dict, normal) -> float | None:
    """Exit over entry normal speed of the client's COM [-]: the row before the first contact and
    the row after the last (null without a contact, or if the contact lasts to the end)."""
    idx = contact_rows(trace)
    n = np.asarray(normal, float)
    if len(idx) == 0 or idx[-1] + 1 >= len(trace["t_s"]):
        return None
    v = _cols(trace, "client_linvel_")
    v_in = -float(v[max(idx[0] - 1, 0)] @ n)
    v_out = float(v[idx[-1] + 1] @ n)
    return v_out / v_in if v_in > 0 else None


def truth_energy_block(trace: dict, mass_kg: float, inertia_kgm2, normal) -> dict:
    """summary.json ``energy`` of the orbit truth's bounce (module docstring), with its checks:
    ``bumper_energy_final_J`` (what the bumper kept: its damper's dissipation once released),
    ``energy_balance_error_J`` (kinetic energy change minus the bumper's work: the integrator's
    error, 0 in exact arithmetic)."""
    out = {"port_energy_min_J": None, "emulation_energy_J": None, "restitution": restitution(trace, normal),
           "identified_loop_delay_s": None}
    if len(trace["t_s"]) < 2:
        return out
    F = _cols(trace, "bumper_f")
    W = port_work_J(F, _cols(trace, "bumper_point_"))
    ke = client_kinetic_energy_J(trace, mass_kg, inertia_kgm2)
    E_b = -W
    out.update({"port_energy_min_J": float(E_b.min()), "bumper_energy_final_J": float(E_b[-1]),
                "kinetic_energy_in_J": float(ke[0]), "kinetic_energy_out_J": float(ke[-1]),
                "energy_balance_error_J": float((ke[-1] - ke[0]) - W[-1]),
                "peak_force_N": float(np.linalg.norm(F, axis=1).max())})
    return out


def emulation_energy_J(facility_energy: dict, truth_energy: dict) -> float | None:
    """Energy the facility created: its client's kinetic energy after the contact minus the truth's [J]."""
    a, b = facility_energy.get("kinetic_energy_out_J"), truth_energy.get("kinetic_energy_out_J")
    return None if a is None or b is None else float(a - b)


def facility_energy_block(trace: dict, client_mass_kg: float | None = None, client_inertia_kgm2=None) -> dict:
    """summary.json ``energy`` of a facility run without a bumper: the identified loop delay
    (facility.passivity.delay_id) and, when the client port's observer ran (``port_energy_J``
    in the trace: every client run unless ``facility.passivity.observe: false``), its
    bookkeeping: ``port_energy_min_J`` the smallest E(k) of the emulation two-port (section 2
    of docs/passivity.md), ``emulation_energy_J`` the observer's estimate of the energy the
    loop created, -E at the end, and (given the client's mass and inertia) the virtual
    client's kinetic energy at the first and last row. Without the observer the port keys are null."""
    from facility.passivity.delay_id import identify_loop_delay

    est = identify_loop_delay(trace)
    out = {"port_energy_min_J": None, "emulation_energy_J": None, "restitution": None,
           "identified_loop_delay_s": None if est is None else est.tau_s,
           "loop_delay_fit_rms_m": None if est is None else est.rms_m}
    if "port_energy_J" in trace and len(trace["t_s"]) > 0:
        E = np.asarray(trace["port_energy_J"], float)
        out.update({"port_energy_min_J": float(E.min()), "emulation_energy_J": float(-E[-1]),
                    "energy_estimate": "observer (-E at the end); facility minus truth needs the orbit truth (facility/truth)"})
        if client_mass_kg is not None and "client_linvel_x" in trace:
            ke = client_kinetic_energy_J(trace, client_mass_kg, client_inertia_kgm2)
            out.update({"kinetic_energy_in_J": float(ke[0]), "kinetic_energy_out_J": float(ke[-1])})
    return out


def facility_bounce_energy_block(trace: dict, mass_kg: float, inertia_kgm2, normal_inertial) -> dict:
    """summary.json ``energy`` of a facility run with the bumper in the lab (bounce_1d_hil).

    ``restitution``: the *virtual* client's exit over entry normal speed (``client_linvel_*``,
    what the facility renders the orbit from). ``port_energy_min_J``: the emulation two-port's
    smallest E(k) = sum F_bar.(dp_rendered) - sum F.(dp_commanded) (facility.passivity.observer,
    computed here from the trace: F the bumper's force on the mockup, inertial, F_bar its
    trapezoid over the rendered interval, p_rendered the mockup's contact point, p_commanded
    the virtual client's COM), offline; with the port's observer on (facility.passivity) its
    recorded ``port_energy_J`` instead (the controller's force included).
    ``emulation_energy_J``: the observer's estimate of the energy the loop created, -E at the
    end (the truth's is known only to a caller with the orbit run: ``emulation_energy_J``).
    """
    from facility.passivity.delay_id import identify_loop_delay

    # The client's loop: the virtual client against the pose its KUKA gave the mockup, over the
    # whole run (before the contact the drift is a ramp, whose delay a constant offset hides:
    # the bounce's reversal is what identifies it).
    est = identify_loop_delay(trace, virtual="client_pos_", rendered="lab_client_pos_", max_delay_s=0.06)
    out = {"port_energy_min_J": None, "emulation_energy_J": None, "restitution": restitution(trace, normal_inertial),
           "identified_loop_delay_s": None if est is None else est.tau_s}
    if len(trace["t_s"]) < 3:
        return out
    F = _cols(trace, "bumper_f")
    p_r = _cols(trace, "bumper_point_")
    p_c = _cols(trace, "client_pos_")
    F_bar = 0.5 * (F[:-1] + F[1:])
    E = np.concatenate([[0.0], np.cumsum(np.einsum("ij,ij->i", F_bar, np.diff(p_r, axis=0))
                                         - np.einsum("ij,ij->i", F[:-1], np.diff(p_c, axis=0)))])
    if "port_energy_J" in trace:  # the observer ran (facility.passivity): its own E, controller included
        E = np.asarray(trace["port_energy_J"], float)
    ke = client_kinetic_energy_J(trace, mass_kg, inertia_kgm2)
    out.update({"port_energy_min_J": float(E.min()), "emulation_energy_J": float(-E[-1]),
                "kinetic_energy_in_J": float(ke[0]), "kinetic_energy_out_J": float(ke[-1]),
                "peak_force_N": float(np.linalg.norm(F, axis=1).max()),
                "energy_estimate": "observer (-E at the end); facility minus truth needs the orbit truth (facility/truth)"})
    return out
