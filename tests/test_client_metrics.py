"""facility/client/metrics.py on synthetic traces whose answers are known by construction:
the client's emulation error (facility), the contact block with the facility's latency, and
the servicer + client momentum of a facility trace (action and reaction matched or not)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

from facility.build import servicer_models
from facility.client.metrics import contact_metrics, emulation_client_metrics, total_momentum_metrics
from facility.scenario import load_scenario
from helpers import SCENARIO_DIR

N_ROWS = 400
DT_S = 1e-3


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    x, y, z, w = pin.Quaternion(R).coeffs()
    return np.array([w, x, y, z])


def _put(trace: dict, prefix: str, axes: str, values: np.ndarray) -> None:
    for i, a in enumerate(axes):
        trace[f"{prefix}_{a}"] = np.ascontiguousarray(values[:, i])


def _client_trace(rng) -> tuple[dict, np.ndarray, np.ndarray]:
    """A tumbling, drifting virtual client; returns (trace, positions, rotations)."""
    t = np.arange(N_ROWS) * DT_S
    pos = np.array([1.2, 0.1, 0.8]) + np.outer(t, [0.01, -0.002, 0.0])
    w = np.array([0.02, -0.01, 0.05])
    R0 = pin.exp3(rng.normal(size=3))
    rots = np.array([pin.exp3(w * tk) @ R0 for tk in t])
    trace = {"t_s": t}
    _put(trace, "client_pos", "xyz", pos)
    _put(trace, "client_quat", "wxyz", np.array([_quat_wxyz(R) for R in rots]))
    return trace, pos, rots


def test_client_emulation_error_is_the_known_offset():
    rng = np.random.default_rng(5)
    trace, pos, rots = _client_trace(rng)
    # The lab mockup lags: a position error ramping to 2 mm at row 300 and back, an attitude
    # error of up to 0.3 deg about a random axis, peaking at row 120.
    k = np.arange(N_ROWS)
    e_pos = 0.002 * np.clip(1 - np.abs(k - 300) / 100.0, 0, None)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    direction = np.array([0.6, 0.0, -0.8])
    e_ang_deg = 0.3 * np.clip(1 - np.abs(k - 120) / 80.0, 0, None)
    lab_q = np.array([_quat_wxyz(pin.exp3(axis * np.radians(a)) @ R) for a, R in zip(e_ang_deg, rots)])
    lab_q[::7] *= -1.0  # the same rotation with the other sign: no error
    _put(trace, "lab_client_pos", "xyz", pos + np.outer(e_pos, direction))
    _put(trace, "lab_client_quat", "wxyz", lab_q)
    m = emulation_client_metrics(trace)
    assert m["max_client_position_error_m"] == pytest.approx(0.002, rel=1e-12)
    assert m["max_client_orientation_error_deg"] == pytest.approx(0.3, rel=1e-9)
    assert m["rms_client_position_error_m"] == pytest.approx(np.sqrt(np.mean(e_pos ** 2)), rel=1e-12)
    assert m["rms_client_orientation_error_deg"] == pytest.approx(np.sqrt(np.mean(e_ang_deg ** 2)), rel=1e-7)


def test_client_emulation_error_without_lab_columns_or_rows_is_null():
    trace, _, _ = _client_trace(np.random.default_rng(1))
    assert set(emulation_client_metrics(trace).values()) == {None}
    assert set(emulation_client_metrics({"t_s": np.zeros(0)}).values()) == {None}


def _contact_trace(step_row: int) -> dict:
    """Contact on rows 100-119 (force 10 N along x); the client's velocity takes the impulse
    at ``step_row`` (where a late F/T sample and integrator step put it)."""
    t = np.arange(N_ROWS) * DT_S
    tr = {"t_s": t, "in_contact": np.zeros(N_ROWS)}
    tr["in_contact"][100:120] = 1.0
    f = np.zeros((N_ROWS, 6))
    f[100:120, 0] = 10.0
    f[110, 1] = -3.0
    _put(tr, "contact", ("fx", "fy", "fz", "tx", "ty", "tz"), f)
    v = np.zeros((N_ROWS, 3))
    v[step_row:] = [0.2 / 200.0, 0.0, 0.0]  # 20 rows x 10 N x 1 ms = 0.2 N s on 200 kg
    w = np.zeros((N_ROWS, 3))
    w[step_row:] = [0.0, 0.0, 0.001]
    _put(tr, "client_linvel", "xyz", v)
    _put(tr, "client_angvel", "xyz", w)
    return tr


def test_contact_block_of_a_facility_trace_waits_for_the_latency():
    trace = _contact_trace(step_row=122)  # last contact row 119, state complete 2 rows later than on the reference
    client = SimpleNamespace(mass_kg=200.0)  # the facility's client has no sampled contact-impulse sum
    m = contact_metrics(trace, client, None, lag_rows=2)
    assert m["first_contact_t_s"] == pytest.approx(0.100)
    assert m["peak_force_N"] == pytest.approx(np.hypot(10.0, 3.0))
    assert m["impulse_Ns"] == pytest.approx(0.2, rel=1e-12)
    assert m["client_linvel_after_mps"] == pytest.approx([0.001, 0.0, 0.0])
    assert m["client_angvel_after_radps"] == pytest.approx([0.0, 0.0, 0.001])
    assert m["contact_force_sum_Ns"] is None and m["captured"] is False and m["capture_t_s"] is None
    # Without the latency the row read is before the impulse arrived: the figure would be 0.
    assert contact_metrics(trace, client, None)["impulse_Ns"] == 0.0
    # The reference plant's convention is unchanged: state complete on the row after the last contact.
    ref = contact_metrics(_contact_trace(step_row=120), SimpleNamespace(mass_kg=200.0, contact_impulse_Ns=np.ones(3)),
                          SimpleNamespace(closed=True, capture_t_s=0.3))
    assert ref["impulse_Ns"] == pytest.approx(0.2) and ref["contact_force_sum_Ns"] == [1.0, 1.0, 1.0]
    assert ref["captured"] is True and ref["capture_t_s"] == 0.3


@pytest.fixture(scope="module")
def servicer():
    model, _ = servicer_models(load_scenario(SCENARIO_DIR / "contact_push_sim.yaml"))
    return model


def _two_body_trace(model, J: np.ndarray, servicer_takes_reaction: bool) -> tuple[dict, np.ndarray, float]:
    """Servicer (arm fixed at q0) and client, both at rest until row 150, when the client takes
    the impulse J and, if ``servicer_takes_reaction``, the servicer -J (a pure base translation);
    positions move consistently with the velocities."""
    q0 = np.deg2rad([0.0, -40.0, 0.0, 90.0, 0.0, -40.0, 0.0])
    pm = model.model
    m_s = float(pin.computeTotalMass(pm))
    m_c = 200.0
    t = np.arange(N_ROWS) * DT_S
    after = np.clip(t - 0.150, 0.0, None)
    tr = {"t_s": t}
    v_s = -J / m_s if servicer_takes_reaction else np.zeros(3)
    _put(tr, "base_pos", "xyz", np.outer(after, v_s))
    _put(tr, "base_quat", "wxyz", np.tile([1.0, 0, 0, 0], (N_ROWS, 1)))
    _put(tr, "base_linvel", "xyz", np.outer(t >= 0.150, v_s))
    _put(tr, "base_angvel", "xyz", np.zeros((N_ROWS, 3)))
    for i in range(7):
        tr[f"q_{i + 1}"] = np.full(N_ROWS, q0[i])
        tr[f"qd_{i + 1}"] = np.zeros(N_ROWS)
    c0 = np.array([1.2, 0.0, 0.78])
    _put(tr, "client_pos", "xyz", c0 + np.outer(after, J / m_c))
    _put(tr, "client_quat", "wxyz", np.tile([1.0, 0, 0, 0], (N_ROWS, 1)))
    _put(tr, "client_linvel", "xyz", np.outer(t >= 0.150, J / m_c))
    _put(tr, "client_angvel", "xyz", np.zeros((N_ROWS, 3)))
    q_pin = pin.neutral(pm)
    q_pin[7:] = q0
    c_s = pin.centerOfMass(pm, pm.createData(), q_pin)  # the servicer's COM with the base at the origin
    return tr, c0 - c_s, m_s


def test_total_momentum_of_a_facility_trace_with_matched_action_and_reaction_is_conserved(servicer):
    _, lever, _ = _two_body_trace(servicer, np.zeros(3), True)
    J = 1.5 * lever / np.linalg.norm(lever)  # along the line of the two COMs: no moment either
    trace, _, _ = _two_body_trace(servicer, J, True)
    m = total_momentum_metrics(trace, servicer, 200.0, (40.0, 45.0, 35.0))
    assert m["peak_exchanged_momentum_Ns"] == pytest.approx(1.5, rel=1e-12)
    assert m["max_linear_drift_Ns"] < 1e-12 and m["max_angular_drift_Nms"] < 1e-12


def test_total_momentum_of_a_facility_trace_without_the_reaction_drifts_by_the_impulse(servicer):
    """wrench_feedback false: the servicer never feels the contact, the total gains J, and
    about the common COM J's moment (m_s / M) (c_client - c_servicer) x J."""
    J = np.array([1.5, 0.2, -0.1])
    trace, lever, m_s = _two_body_trace(servicer, J, False)
    m = total_momentum_metrics(trace, servicer, 200.0, (40.0, 45.0, 35.0))
    assert m["max_linear_drift_Ns"] == pytest.approx(np.linalg.norm(J), rel=1e-12)
    assert m["relative_linear_drift"] == pytest.approx(1.0, rel=1e-12)
    expected = m_s / (m_s + 200.0) * np.linalg.norm(np.cross(lever, J))
    assert m["max_angular_drift_Nms"] == pytest.approx(expected, rel=1e-9)
